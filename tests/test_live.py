"""The live machinery without Blender: hand-over, worker thread, preview, timeline, jobs.

The worker runs over real video files written from a studio take, through the real frame
sources; cameras are played from those files through the sources' capture injection.
"""

from __future__ import annotations

import threading
import time
import types

import cv2
import numpy as np
import pytest

from golem_addon.errors import GolemError, SourceError
from golem_addon.live.handover import Newest
from golem_addon.live.jobs import Cancelled, Job
from golem_addon.live.preview import compose_preview, side_by_side, to_blender_pixels
from golem_addon.live.timeline import fill_missing, resample_indices, take_frames
from golem_addon.live.worker import LiveWorker, Processed, WorkerState
from golem_addon.tracking.sources import open_stereo
from golem_addon.tracking.types import N_PARTS, BodyPoints

SIZE = (320, 240)


@pytest.fixture(scope="module")
def take():
    from golem_addon.studio import StudioConfig, render_take

    return render_take("wave", 1.0, StudioConfig(size=SIZE, keep_labels=False))


@pytest.fixture(scope="module")
def written(take, tmp_path_factory):
    """The take as the studio writes it: left.avi, right.avi (lossless), calib_points.json."""
    from golem_addon.studio.take import write_take

    return write_take(take, tmp_path_factory.mktemp("take"))


@pytest.fixture(scope="module")
def videos(written):
    return [written["left"], written["right"]]


def mean_brightness(pair, want_overlay):
    """A real per-frame measurement: the mean of each view (lets tests check frame order)."""
    v = np.array([pair.left.mean(), pair.right.mean()])
    pts = BodyPoints(index=pair.index, timestamp=pair.timestamp,
                     positions=np.tile(np.r_[v, pair.index][None], (N_PARTS, 1)),
                     states=np.zeros(N_PARTS, dtype=np.int8))
    return Processed(points=pts, pose=None,
                     overlays=(pair.left, pair.right) if want_overlay else None)


# --- hand-over ---------------------------------------------------------------------------------
def test_newest_keeps_only_the_newest_and_counts_drops():
    box: Newest[int] = Newest()
    assert box.take() is None
    assert box.put(1) is False
    assert box.put(2) is True  # 1 was never read: dropped
    assert box.take() == 2 and box.take() is None
    assert (box.put_count, box.taken, box.dropped) == (2, 1, 1)


def test_newest_between_threads_never_goes_back_in_time():
    box: Newest[int] = Newest()
    n = 20000

    def produce():
        for i in range(n):
            box.put(i)

    t = threading.Thread(target=produce)
    t.start()
    seen = []
    while t.is_alive() or box.peek_full():
        x = box.take()
        if x is not None:
            seen.append(x)
    t.join()
    assert seen == sorted(seen) and seen[-1] == n - 1
    assert box.taken + box.dropped == n


# --- worker ------------------------------------------------------------------------------------
def test_worker_processes_every_frame_in_order_and_ends(videos, take):
    worker = LiveWorker(lambda: open_stereo(*videos), mean_brightness, preview_width=160)
    worker.start()
    assert worker.join(30)
    assert worker.state == WorkerState.ENDED and worker.error is None
    assert worker.processed == take.n_frames
    last = worker.frames.take()
    assert last.index == take.n_frames - 1
    np.testing.assert_allclose(last.points.positions[0, :2],
                               [take.left[-1].mean(), take.right[-1].mean()], atol=2.0)
    assert worker.source_size == SIZE and "left.avi" in worker.source_info
    p = worker.previews.take()
    assert p is not None and (p.width, p.height) == (2 * 160 + 4, 120)


def test_worker_records_every_frame_while_main_thread_sees_the_newest(videos, take, tmp_path):
    from golem_addon.live.journal import JournalWriter, read_journal

    worker = LiveWorker(lambda: open_stereo(*videos, realtime=True), mean_brightness)
    journal = JournalWriter(tmp_path / "t.golemtake", "t")
    worker.start_recording("t", journal)
    worker.start()
    applied = []
    while not worker.finished:
        f = worker.frames.take()
        if f is not None:
            applied.append(f.index)
        time.sleep(0.05)  # a slow main thread: it must skip frames, never lag behind
    rec = worker.stop_recording()
    journal.close()
    assert [p.index for p in rec.points] == list(range(take.n_frames))
    assert worker.frames.dropped > 0 and applied == sorted(applied)
    assert [p.index for p in read_journal(journal.path).points] == list(range(take.n_frames))
    # Real-time pacing: never faster than the video's 30 fps (how much slower depends on
    # the machine's load: a busy 2-core runner has measured below 20)
    assert 5 < worker.fps < 40


def test_worker_shows_a_background_that_no_longer_matches(videos, take):
    """The processing says from frame 10 that a view's background no longer matches its
    scene (``FrameProcessor.scene_problem``): the worker's last event, which the panel
    shows, says so; when it matches again (frame 20), the event says that."""
    from golem_addon.live.worker import BACKGROUND_MATCHES

    class Watched:
        scene_problem = ""
        seen: list = []

        def __call__(self, pair, want_overlay):
            if pair.index in (10, self.until):
                self.scene_problem = "" if pair.index == self.until else "left camera: ..."
            if pair.index > 0:  # (what the worker shows after the frame before)
                self.seen.append(worker.last_event)
            return mean_brightness(pair, want_overlay)

    for until in (None, 20):
        Watched.until, Watched.seen = until, []
        worker = LiveWorker(lambda: open_stereo(*videos), Watched())
        worker.start()
        assert worker.join(30) and worker.error is None
        shown = Watched.seen
        assert set(shown[:10]) == {""} and shown[10] == "left camera: ..."
        if until is None:
            assert worker.last_event == "left camera: ..."
        else:  # the light came back: the panel says so
            assert shown[19] == "left camera: ..." and shown[20] == BACKGROUND_MATCHES
            assert worker.last_event == BACKGROUND_MATCHES


def test_worker_stops_promptly_on_stop(videos):
    worker = LiveWorker(lambda: open_stereo(*videos, realtime=True), mean_brightness).start()
    time.sleep(0.3)
    t0 = time.monotonic()
    assert worker.stop(5.0)
    assert time.monotonic() - t0 < 1.0
    assert worker.state == WorkerState.STOPPED and not worker.alive


def test_missing_video_fails_with_the_side_and_the_fix(videos, tmp_path):
    worker = LiveWorker(lambda: open_stereo(videos[0], tmp_path / "nope.avi"),
                        mean_brightness).start()
    assert worker.join(10)
    assert worker.state == WorkerState.FAILED
    assert isinstance(worker.error, SourceError) and worker.error.side == "right"
    assert "Fix:" in str(worker.error)


class FileCamera:
    """A ``cv2.VideoCapture``-like camera playing a video file in a loop at about 30 fps; it
    can refuse to open, or die after N grabs (a camera unplugged mid-take)."""

    def __init__(self, path, die_after=None, opens=True):
        self.cap = cv2.VideoCapture(str(path)) if opens else None
        self.die_after = die_after
        self.grabs = 0

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self.cap is not None and self.cap.isOpened()

    def set(self, prop, value):
        return False

    def get(self, prop):
        return self.cap.get(prop)

    def grab(self):
        self.grabs += 1
        if self.die_after is not None and self.grabs > self.die_after:
            return False
        time.sleep(1 / 30)
        if not self.cap.grab():  # loop the file like an endless camera
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            return self.cap.grab()
        return True

    def retrieve(self):
        return self.cap.retrieve()

    def release(self):
        if self.cap is not None:
            self.cap.release()


def test_camera_that_stops_mid_take_names_the_camera(videos):
    def factory(index):
        return FileCamera(videos[index % 2], die_after=15 if index == 1 else None)

    worker = LiveWorker(lambda: open_stereo(0, 1, capture_factory=factory, timeout=1.0),
                        mean_brightness).start()
    assert worker.join(15)
    assert worker.state == WorkerState.FAILED
    assert worker.error.side == "right" and "stopped delivering" in worker.error.problem
    assert 5 <= worker.processed <= 15


def test_a_bug_in_processing_is_reported_not_raised(videos):
    def broken(pair, want_overlay):
        raise ZeroDivisionError("boom")

    worker = LiveWorker(lambda: open_stereo(*videos), broken).start()
    assert worker.join(10)
    assert worker.state == WorkerState.FAILED and "internal error" in worker.error.problem


# --- preview -----------------------------------------------------------------------------------
def test_preview_pixels_are_rgba_bottom_row_first():
    left = np.zeros((48, 64, 3), np.uint8)
    left[0, 0] = (255, 0, 0)  # top-left pixel pure blue (BGR)
    right = np.full((48, 64, 3), 255, np.uint8)
    img = side_by_side(left, right, width=64)
    assert img.shape == (48, 132, 3)
    p = compose_preview(left, right, width=64)
    px = p.pixels.reshape(p.height, p.width, 4)
    assert p.pixels.dtype == np.float32
    np.testing.assert_allclose(px[-1, 0], [0, 0, 1, 1])  # Blender's last row is the top
    np.testing.assert_allclose(px[0, -1], [1, 1, 1, 1])
    assert np.all(px[:, 64:68, :3] == 0)  # the gutter
    assert to_blender_pixels(left).size == 48 * 64 * 4


# --- timeline ----------------------------------------------------------------------------------
def test_resampling_puts_each_capture_on_its_frame():
    t = np.array([0.0, 1 / 30, 3 / 30, 4 / 30, 7 / 30])  # two and three frames dropped
    idx = resample_indices(t, 30.0)
    assert list(idx) == [0, 1, 1, 2, 3, 3, 4, 4] or list(idx) == [0, 1, 2, 2, 3, 4, 4, 4]
    assert len(idx) == 8
    assert list(resample_indices(np.arange(5) / 30.0, 30.0)) == [0, 1, 2, 3, 4]
    assert list(fill_missing([None, "a", None, "b", None])) == ["a", "a", "a", "b", "b"]
    assert take_frames([None, None], [0.0, 0.1], 30.0) == []


def test_bad_timestamps_neither_blow_up_nor_fold_a_take():
    """A capture clock that jumps (a laptop that slept, a damaged journal: 10,000 s) holds
    the pose for MAX_GAP (1 s) instead of making 300,000 frames; one that steps back, or a
    timestamp that is not a number, counts as a usual frame interval instead of folding
    the take onto one frame."""
    from golem_addon.live.timeline import MAX_GAP

    jump = resample_indices([0.0, 1 / 30, 1e4, 1e4 + 1 / 30], 30.0)
    assert len(jump) == 1 + 1 + int(MAX_GAP * 30) + 1
    assert list(jump[:2]) == [0, 1] and list(jump[-1:]) == [3]
    back = resample_indices([5.0 + k / 30 for k in range(30)] + [1.0 + k / 30 for k in range(30)],
                            30.0)
    assert len(back) == 60 and list(back) == list(range(60))
    nan = resample_indices([0.0, 1 / 30, float("nan"), 3 / 30, 4 / 30], 30.0)
    assert list(nan) == [0, 1, 2, 3, 4]
    for fps in (0.0, -30.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="fps must be a positive number"):
            resample_indices([0.0, 0.1], fps)


# --- jobs --------------------------------------------------------------------------------------
def test_job_progress_result_cancel_and_errors():
    def work(ctl):
        for i in range(5):
            ctl.progress((i + 1) / 5, f"step {i}")
        return 42

    job = Job(work).start()
    assert job.join(5) and job.result == 42 and job.fraction == 1.0 and job.message == "step 4"

    def slow(ctl):
        ctl.sleep(30)

    job = Job(slow).start()
    t0 = time.monotonic()
    assert job.cancel(5) and job.cancelled and time.monotonic() - t0 < 1.0

    def bad(ctl):
        raise GolemError("no cameras.", "plug them in")

    job = Job(bad).run_inline()
    assert job.error is not None and "plug them in" in str(job.error)
    with pytest.raises(Cancelled):
        j = Job(lambda c: None)
        j.ctl.cancel()
        j.ctl.check()


def test_recording_hindsight_solves_only_the_corrected_stretches_again(monkeypatch):
    """The poses solved again after hindsight: each corrected stretch (two less than 15
    frames apart are one) from 10 frames before it to 15 after, by a fresh body stage
    continued from the pose shown just before, if a part was seen there (nothing was on
    frames 60-69: the stretch from 70 starts afresh); the other frames keep the poses shown
    live."""
    from golem_addon.live import worker as wk

    n = 100
    seen, unseen = np.zeros((N_PARTS, 3)), np.full((N_PARTS, 3), np.nan)
    bodies = [BodyPoints(index=i, timestamp=i / 30, positions=unseen if 60 <= i < 70 else seen)
              for i in range(n)]
    stereo = [types.SimpleNamespace(body=b) for b in bodies]
    fixed = {*range(20, 25), 30, 31, 80}
    monkeypatch.setattr(wk, "correct_labels", lambda res: (
        [BodyPoints(index=r.body.index, timestamp=r.body.timestamp) if i in fixed else r.body
         for i, r in enumerate(res)], len(fixed)))
    calls, stages, seeds = [], [], []

    def new_stage():
        stages.append(len(calls))

        def stage(body, previous=None):
            if previous is not None:
                seeds.append((body.index, previous))
            calls.append(body.index)
            return ("again", body.index)
        return stage

    rec = wk.Recording("t", None, points=list(bodies), poses=[("live", i) for i in range(n)],
                       stereo=stereo)
    assert rec.hindsight(new_stage) == len(fixed)
    assert calls == list(range(10, 47)) + list(range(70, 96)) and len(stages) == 2
    assert seeds == [(10, ("live", 9))]
    again = {*range(20, 47), *range(80, 96)}
    assert rec.poses == [("again", i) if i in again else ("live", i) for i in range(n)]
    assert [i for i, p in enumerate(rec.points) if p is not bodies[i]] == sorted(fixed)


def _walk(name: str = "mocap_07_01", noise: float = 0.01):
    """A real walk (CMU 07_01) as noisy tracks: bodies, truth headings, height."""
    from golem_addon.body.ik import heading_of_joints
    from golem_addon.body.skeleton import part_centres
    from golem_addon.studio import StudioConfig, motion_truth

    mt = motion_truth(name, config=StudioConfig(background_frames=0, reference_frames=10))
    parts = part_centres(mt.joints, mt.height)
    parts = parts + np.random.default_rng(0).normal(0, noise, parts.shape)
    bodies = [BodyPoints(index=i, timestamp=i / mt.fps, positions=p,
                         states=np.zeros(N_PARTS, np.int8), residuals=np.zeros(N_PARTS))
              for i, p in enumerate(parts)]
    return bodies, heading_of_joints(mt.joints), mt.height


def _heading_errors(poses, truth):
    from golem_addon.body.ik import heading_of_joints

    d = heading_of_joints(np.array([p.joints for p in poses])) - truth
    return np.degrees(np.abs((d + np.pi) % (2 * np.pi) - np.pi))


def test_a_hindsight_stretch_mid_walk_is_solved_facing_the_way_the_performer_walks(
        monkeypatch):
    """A corrected stretch of a real walk solved again (``Recording.hindsight``) from any
    frame: its stage starts from the pose shown live before it, so it faces the way the
    live poses did and joins them again at its end (before: a stage started cold there
    could lock onto a backwards heading, 39 cm off the live pose at the join)."""
    from golem_addon.body.stage import BodySettings, BodyStage
    from golem_addon.live import worker as wk

    bodies, truth, height = _walk()
    settings = BodySettings(height=height)
    live = BodyStage(settings)
    shown = [live(b) for b in bodies]
    worst_heading, worst_join = 0.0, 0.0
    for a in range(25, len(bodies) - 40, 3):
        stretch = set(range(a, a + 5))
        stereo = [types.SimpleNamespace(body=b) for b in bodies]
        monkeypatch.setattr(wk, "correct_labels", lambda res, s=stretch: (
            [BodyPoints(index=r.body.index, timestamp=r.body.timestamp,
                        positions=r.body.positions, states=r.body.states,
                        residuals=r.body.residuals) if i in s else r.body
             for i, r in enumerate(res)], len(s)))
        rec = wk.Recording("t", None, points=list(bodies), poses=list(shown), stereo=stereo)
        assert rec.hindsight(lambda: BodyStage(settings)) == 5
        stop = a + 5 + 15
        worse = (_heading_errors(rec.poses[a:stop], truth[a:stop])
                 - _heading_errors(shown[a:stop], truth[a:stop]))
        worst_heading = max(worst_heading, worse.max())
        worst_join = max(worst_join, np.linalg.norm(
            rec.poses[stop - 1].joints - shown[stop - 1].joints, axis=-1).max())
    # (degrees further from the truth's heading than the live poses, metres at the join)
    assert worst_heading < 15.0 and worst_join < 0.1, (worst_heading, worst_join)


def test_a_warm_started_stage_faces_the_right_way_from_a_take_begun_mid_walk():
    """*Recover Take* solves a journal from its first frame, which may be mid-stride:
    ``BodyStage.warm_start`` starts it from the state a stage reaches at that frame
    running back over the first frames, so it faces the right way from the start."""
    from golem_addon.body.stage import BodySettings, BodyStage

    bodies, truth, height = _walk()
    worst = 0.0
    for start in range(10, len(bodies) - 45, 3):
        stage = BodyStage(BodySettings(height=height))
        stage.warm_start(bodies[start:])
        poses = [stage(b) for b in bodies[start:start + 30]]
        worst = max(worst, _heading_errors(poses, truth[start:start + 30]).max())
    assert worst < 45.0, worst
