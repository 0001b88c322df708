"""``golem``'s progress output (``cli.progress``): plain lines when the stream is not a
terminal (logs), a redrawn bar on one."""

import io

from golem_addon.cli import progress
from golem_addon.cli.progress import Progress


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_plain_lines_every_ten_percent_and_a_done_line():
    out = io.StringIO()
    with Progress(50, "tracking", stream=out, unit="frame pairs") as p:
        for _ in range(50):
            p.update()
    lines = out.getvalue().splitlines()
    assert [ln.split(" frame pairs")[0] for ln in lines[:-1]] == [
        f"tracking: {n}/50" for n in (1, *range(5, 55, 5))]  # 0 %, 10 %, ... 100 %
    assert lines[-1].startswith("tracking: done, 50 frame pairs in ")
    assert "\r" not in out.getvalue()


def test_an_unknown_total_still_reports_now_and_then(monkeypatch):
    """Cameras have no frame count: without a terminal a line comes every PLAIN_INTERVAL
    seconds (here 0: every update), and the done line at the end."""
    quiet = io.StringIO()
    p = Progress(None, "tracking", stream=quiet)  # the default interval: nothing yet
    p.update()
    assert quiet.getvalue() == ""
    out = io.StringIO()
    monkeypatch.setattr(progress, "PLAIN_INTERVAL", 0.0)
    p = Progress(None, "tracking", stream=out)
    for _ in range(3):
        p.update()
    p.finish(ok=False)
    lines = out.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines[:3]] == [f"tracking: {n} frames" for n in (1, 2, 3)]
    assert lines[3].startswith("tracking: stopped, 3 frames")


def test_a_terminal_gets_a_bar_with_the_rate():
    out = _Tty()
    p = Progress(10, "tracking", stream=out, unit="frame pairs")
    p.update(10)
    p.finish()
    text = out.getvalue()
    assert text.startswith("\rtracking [" + "#" * 30 + "] 10/10") and "frame pairs/s" in text
    assert text.splitlines()[-1].startswith("tracking: done, 10 frame pairs")
