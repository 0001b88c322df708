"""The take journal: durable appends, torn-write tolerance, recovery after SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from golem_addon.errors import TakeError
from golem_addon.live.journal import (
    JournalWriter,
    journal_path,
    list_journals,
    mark_recovered,
    read_journal,
)
from golem_addon.tracking.types import N_PARTS, BodyPoints, PartState

ROOT = Path(__file__).resolve().parents[1]


def _points(i: int, rng: np.random.Generator) -> BodyPoints:
    pos = rng.normal(size=(N_PARTS, 3))
    states = rng.integers(0, 3, size=N_PARTS).astype(np.int8)
    pos[states == PartState.LOST] = np.nan
    return BodyPoints(index=i, timestamp=i / 30.0, positions=pos, states=states)


def test_round_trip_keeps_every_frame(tmp_path):
    rng = np.random.default_rng(1)
    written = [_points(i, rng) for i in range(200)]
    with JournalWriter(tmp_path / "a.golemtake", "Take 1", height=1.72, fps=30.0,
                       smoothing={"min_cutoff": 1.0, "beta": 0.02}, armature="Golem") as w:
        for p in written:
            w.append(p)
    j = read_journal(tmp_path / "a.golemtake")
    assert j.finished and not j.torn and j.skipped == 0
    assert (j.take, j.height, j.fps) == ("Take 1", 1.72, 30.0)
    assert j.header["smoothing"] == {"min_cutoff": 1.0, "beta": 0.02}
    assert j.header["armature"] == "Golem"
    assert [p.index for p in j.points] == list(range(200))
    np.testing.assert_allclose(j.positions(), np.stack([p.positions for p in written]),
                               atol=1e-6)
    np.testing.assert_array_equal(j.states(), np.stack([p.states for p in written]))


def test_sync_interval_bounds_what_a_crash_can_lose(tmp_path):
    clock = [0.0]
    w = JournalWriter(tmp_path / "b.golemtake", "t", sync_interval=0.5, clock=lambda: clock[0])
    syncs0 = w.syncs
    for i in range(60):  # 2 s of frames at 30 fps on a fake clock
        clock[0] = i / 30.0
        w.append(_points(i, np.random.default_rng(i)))
    # One sync per half second of frames: at 0.5, 1.0, 1.5 s (+ the header's).
    assert w.syncs - syncs0 == 3
    w.close()


def test_torn_last_line_is_dropped_not_an_error(tmp_path):
    path = tmp_path / "c.golemtake"
    w = JournalWriter(path, "t")
    for i in range(10):
        w.append(_points(i, np.random.default_rng(i)))
    w.sync()
    data = path.read_bytes()
    path.write_bytes(data[:-17])  # cut the last record in the middle
    j = read_journal(path)
    assert j.torn and not j.finished
    assert [p.index for p in j.points] == list(range(9))
    mark_recovered(path, len(j.points))
    j2 = read_journal(path)
    assert j2.finished and j2.recovered and [p.index for p in j2.points] == list(range(9))
    assert list_journals(tmp_path, unfinished_only=True) == []


def test_damaged_middle_line_is_skipped_and_counted(tmp_path):
    path = tmp_path / "d.golemtake"
    with JournalWriter(path, "t") as w:
        for i in range(5):
            w.append(_points(i, np.random.default_rng(i)))
    lines = path.read_bytes().split(b"\n")
    lines[3] = b'{"i": 2, "t": garbage'
    path.write_bytes(b"\n".join(lines))
    j = read_journal(path)
    assert j.skipped == 1 and j.finished and [p.index for p in j.points] == [0, 1, 3, 4]


def test_not_a_journal_says_so(tmp_path):
    bad = tmp_path / "x.golemtake"
    bad.write_text("hello\n")
    with pytest.raises(TakeError, match="not a Golem take journal"):
        read_journal(bad)
    with pytest.raises(TakeError, match="cannot read"):
        read_journal(tmp_path / "missing.golemtake")


def test_never_overwrites_and_lists_newest_first(tmp_path):
    p1 = journal_path(tmp_path, "My take!")
    assert p1.name.startswith("My_take-") and p1.suffix == ".golemtake"
    JournalWriter(p1, "My take!").close()
    with pytest.raises(TakeError, match="cannot create"):
        JournalWriter(p1, "again")
    p2 = journal_path(tmp_path, "My take!")
    assert p2 != p1
    w = JournalWriter(p2, "second")
    w.append(_points(0, np.random.default_rng(0)))
    w.sync()
    os.utime(p1, (time.time() - 100, time.time() - 100))
    infos = list_journals(tmp_path)
    assert [i.take for i in infos] == ["second", "My take!"]
    assert [i.finished for i in infos] == [False, True]
    assert [i.take for i in list_journals(tmp_path, unfinished_only=True)] == ["second"]
    w.close()


# A recording process: journals frames as fast as a 30 fps take arrives, printing each
# frame's index once appended, until it is killed.
RECORDER = r"""
import sys, time
import numpy as np
from golem_addon.live.journal import JournalWriter
from golem_addon.tracking.types import BodyPoints
w = JournalWriter(sys.argv[1], "killed take", height=1.7, fps=30.0)
print("ready", flush=True)
i = 0
while True:
    rng = np.random.default_rng(i)
    w.append(BodyPoints(index=i, timestamp=i / 30.0, positions=rng.normal(size=(5, 3)),
                        states=np.zeros(5, dtype=np.int8)))
    print(i, flush=True)
    i += 1
    time.sleep(1 / 30.0)
"""


def test_sigkill_mid_take_loses_at_most_one_second(tmp_path):
    path = tmp_path / "k.golemtake"
    proc = subprocess.Popen([sys.executable, "-c", RECORDER, str(path)], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    appended = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.3:
        appended.append(int(proc.stdout.readline()))
    proc.send_signal(signal.SIGKILL)
    rest, _ = proc.communicate()
    appended += [int(x) for x in rest.split()]
    j = read_journal(path)
    assert not j.finished
    got = [p.index for p in j.points]
    assert got == list(range(len(got)))  # a clean prefix of what was appended
    lost = len(appended) - len(got)
    assert 0 <= lost <= 30, f"lost {lost} frames (more than one second at 30 fps)"
    for p in j.points[:: max(1, len(got) // 7)]:
        truth = np.random.default_rng(p.index).normal(size=(5, 3))
        np.testing.assert_allclose(p.positions, truth, atol=1e-6)
    assert json.loads(path.read_text().splitlines()[0])["take"] == "killed take"
