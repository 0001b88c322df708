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


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux)")
def test_a_full_disk_breaks_the_journal_never_the_recording(tmp_path):
    """The disk fills up mid-take (/dev/full refuses every write, as a full disk does):
    appends never raise, the journal says it is broken and since which frame, takes no
    more frames, and closes without an end record; what reached the disk before reads
    back whole."""
    rng = np.random.default_rng(4)
    path = tmp_path / "full.golemtake"
    w = JournalWriter(path, "Full")
    for i in range(20):
        w.append(_points(i, rng))
    w.sync()
    w._fh.close()
    w._fh = open("/dev/full", "w", encoding="utf-8")  # noqa: SIM115 (closed by the writer)
    for i in range(20, 400):  # enough to overflow the write buffer
        w.append(_points(i, rng))
    assert w.broken is not None and w.frames < 400 and w.synced == 20
    assert str(w.broken).startswith(f"the take journal {path} could not be written (No "
                                    "space left on device) after 20 frames: the take goes "
                                    "on in memory only")
    assert "Fix: Free disk space" in str(w.broken)
    n = w.frames
    w.append(_points(400, rng))
    w.sync()
    assert w.frames == n  # nothing more after the break
    w.close(finished=True)
    assert w.closed
    j = read_journal(path)
    assert not j.finished and [p.index for p in j.points] == list(range(20))


def test_a_full_disk_at_the_start_is_refused_and_leaves_no_file(tmp_path, monkeypatch):
    import errno

    from golem_addon.live import journal as journal_mod

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(journal_mod.os, "fsync", full)
    path = tmp_path / "start.golemtake"
    with pytest.raises(TakeError, match=r"cannot write the take journal .*start.golemtake: No "
                                        r"space left on device\. Fix: Free disk space in the "
                                        r"user data folder, then press Record again"):
        JournalWriter(path, "Start")
    assert not path.exists()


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


def test_any_damaged_line_is_skipped_and_a_damaged_last_line_counts_once(tmp_path):
    """Lines that are JSON but not frame records (a number, null, an index of 1e999,
    which is inf in Python's JSON) are damage like any other; a complete last line that
    does not parse is the torn write, counted once."""
    path = tmp_path / "e.golemtake"
    w = JournalWriter(path, "t")
    for i in range(6):
        w.append(_points(i, np.random.default_rng(i)))
    w.sync()
    lines = path.read_bytes().split(b"\n")
    lines[2], lines[3] = b"5", b"null"
    lines[4] = lines[4].replace(b'"i":3', b'"i":1e999')
    lines[6] = b'{"i": 5, "t": 0.1'
    path.write_bytes(b"\n".join(lines))
    j = read_journal(path)
    assert (j.skipped, j.torn) == (3, True) and [p.index for p in j.points] == [0, 4]


def test_header_values_that_are_not_a_frame_rate_or_a_body_are_named(tmp_path):
    """A damaged header's fps (1e5, NaN, text) is no frame rate: the journal has none and
    the take is recovered at the scene's; body settings out of range are refused with
    what to repair, not solved into a crash."""
    from golem_addon.body.stage import BodySettings
    from golem_addon.errors import BodyError

    for fps, want in ((30.0, 30.0), (1e5, None), (float("nan"), None), ("fast", None),
                      (0.5, None), (None, None)):
        path = tmp_path / f"f{len(list(tmp_path.iterdir()))}.golemtake"
        JournalWriter(path, "t", fps=fps if fps != "fast" else None).close()
        if fps == "fast":
            lines = path.read_text().splitlines(keepends=True)
            lines[0] = lines[0].replace('"fps":null', '"fps":"fast"')
            path.write_text("".join(lines))
        assert read_journal(path).fps == want, fps
    assert BodySettings.from_header({"height": 1.7}).height == 1.7
    for header in ({"height": 0.2}, {"height": "tall"}, {"height": 1.7, "smoothing": [1]},
                   {"height": 1.7, "smoothing": {"min_cutoff": -1}}):
        with pytest.raises(BodyError, match="no usable body settings.*Fix: the file is "
                                            "damaged"):
            BodySettings.from_header(header)


def test_not_a_journal_says_so(tmp_path):
    bad = tmp_path / "x.golemtake"
    bad.write_text("hello\n")
    with pytest.raises(TakeError, match="not a Golem take journal"):
        read_journal(bad)
    with pytest.raises(TakeError, match="cannot read"):
        read_journal(tmp_path / "missing.golemtake")
    bad.write_text('{"golem_journal": "one"}\n')
    with pytest.raises(TakeError, match="not a Golem take journal.*not a number"):
        read_journal(bad)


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


# --- a real recording, killed mid-take, recovered in Blender ----------------------------------
RECORDING = r"""
import json, sys, time
from golem_addon.live.journal import JournalWriter
from golem_addon.live.process import FrameProcessor, load_models
from golem_addon.body.stage import BodySettings
from golem_addon.live.worker import LiveWorker
from golem_addon.tracking.sources import open_stereo

import cv2

left, right, bg, pf, calib, height, path = sys.argv[1:8]


class VideoCamera:
    # Two "cameras" playing the take's videos in a loop at 30 fps: a take that never ends.
    def __init__(self, file):
        self.cap = cv2.VideoCapture(file)

    def isOpened(self):
        return self.cap.isOpened()

    def set(self, prop, value):
        return False

    def get(self, prop):
        return self.cap.get(prop)

    def grab(self):
        time.sleep(1 / 30)
        if not self.cap.grab():
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            return self.cap.grab()
        return True

    def retrieve(self):
        return self.cap.retrieve()

    def release(self):
        self.cap.release()


models = load_models(bg, pf, calib, float(height))
proc = FrameProcessor(models, BodySettings(height=models.height))
files = (left, right)
worker = LiveWorker(lambda: open_stereo(0, 1, capture_factory=lambda i: VideoCamera(files[i])),
                    proc, preview_interval=None)
journal = JournalWriter(path, "Killed take", fps=30.0, armature="Golem_HAnim",
                        **proc.body.settings.header())
rec = worker.start_recording("Killed take", journal)
worker.start()
seen = 0
while not worker.finished:
    n = len(rec.points)
    for p, pose in zip(rec.points[seen:n], rec.poses[seen:n]):
        print(json.dumps({"i": p.index, "t": time.monotonic(),
                          "root": pose.root_translation.tolist()}), flush=True)
    seen = n
    time.sleep(0.005)
print("FINISHED", worker.state, worker.error, flush=True)
"""


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """A studio take's videos and the models learned from them (as the panel saves them)."""
    from golem_addon.live.jobs import Job
    from golem_addon.live.steps import background_job, performer_job, points_calibration
    from golem_addon.studio import StudioConfig, render_take
    from golem_addon.studio.take import write_take
    from golem_addon.tracking.sources import open_stereo

    take = render_take("wave", 1.0, StudioConfig(keep_labels=False))
    d = tmp_path_factory.mktemp("killed")
    paths = write_take(take, d / "take")

    def opener():
        return open_stereo(paths["left"], paths["right"])

    bg = Job(background_job(opener, take.ranges["background"][1], d)).run_inline()
    size = (take.config.size, take.config.size)
    calib = points_calibration(paths["calib_points"], "projective", d, size)
    pf = Job(performer_job(opener, str(bg.result.stem), str(calib.path), 15, d,
                           start=take.ranges["reference"][0])).run_inline()
    assert bg.error is None and pf.error is None, (bg.error, pf.error)
    return take, paths, bg.result.stem, pf.result, calib.path, d


@pytest.mark.bpy
@pytest.mark.slow
def test_killed_recording_is_recovered_to_the_last_second(learned, blank_addon):
    import bpy

    from golem_addon.blender.bake import action_frame_range

    take, paths, bg, pf, calib, d = learned
    path = d / "killed.golemtake"
    proc = subprocess.Popen(
        [sys.executable, "-c", RECORDING, str(paths["left"]), str(paths["right"]), str(bg),
         str(pf.stem), str(calib), str(pf.height), str(path)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True)
    written = []
    for line in proc.stdout:
        if line.startswith("FINISHED"):
            break
        written.append(json.loads(line))
        if len(written) >= 75:  # a few seconds into the take: pull the plug
            break
    proc.send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    rest, _ = proc.communicate()
    assert not rest.startswith("FINISHED"), "the take ended before the kill"
    written += [json.loads(x) for x in rest.splitlines() if x.startswith("{")]
    j = read_journal(path)
    assert not j.finished
    got = [p.index for p in j.points]
    assert got == [w["i"] for w in written[:len(got)]]  # a prefix of what was recorded
    lost = written[len(got):]
    assert all(t_kill - w["t"] <= 1.0 for w in lost), "more than one second was lost"
    assert len(got) >= 40
    # each frame keeps what hindsight needs (Recover Take applies it)
    assert all(f is not None and f.pairs is not None for f in j.labels)

    # Recover it in Blender and compare the take with the poses the recording made.
    assert bpy.ops.golem.recover_take(filepath=str(path)) == {"FINISHED"}
    s = bpy.context.scene.golem
    ob = s.armature
    action = bpy.data.actions[s.export_action]
    assert action.name == "Killed take"
    lo, hi = action_frame_range(action, ob)
    duration = j.points[-1].timestamp - j.points[0].timestamp
    assert lo == 1.0 and abs(hi - (1 + round(duration * 30.0))) <= 1
    # The take is resampled to 30 fps from the capture times: frame f shows the capture
    # nearest to t0 + f / 30, whose pose the recording process solved live.
    from golem_addon.live.timeline import resample_indices

    nearest = resample_indices([p.timestamp for p in j.points], 30.0)
    for frame in (0, len(nearest) // 2, len(nearest) - 1):
        bpy.context.scene.frame_set(1 + frame)
        root = np.array(ob.matrix_world @ ob.pose.bones["humanoid_root"].head)
        np.testing.assert_allclose(root, written[nearest[frame]]["root"], atol=1e-4)
    assert read_journal(path).recovered
