"""Finding the empty-scene and reference ranges by themselves (``detect_ranges``) on studio
frames edited into a walk-in, a view that sees the performer first and a motion that
starts after the reference pose; and the learning ranges' frames kept in memory."""

import cv2
import numpy as np
import pytest

from golem_addon.errors import LearningError
from golem_addon.studio import StudioConfig, render_take
from golem_addon.tracking.pipeline import LEARN_FRAMES, _read_range, detect_ranges, learn_models
from golem_addon.tracking.types import FramePair

CONFIG = StudioConfig(size=(160, 120), background_frames=12, reference_frames=20,
                      transition_frames=4)


class _Frames:
    """A stereo source over two lists of frames (30 fps)."""

    def __init__(self, left, right):
        self.left, self.right = left, right
        self.frame_count = len(left)
        self.size = (left[0].shape[1], left[0].shape[0])
        self.read = 0

    def frames(self, start=0, stop=None):
        stop = self.frame_count if stop is None else min(stop, self.frame_count)
        for i in range(start, stop):
            self.read += 1
            yield FramePair(i, self.left[i], self.right[i], i / 30, i / 30)


TAKE_TRUTH = None


@pytest.fixture(scope="module")
def take():
    global TAKE_TRUTH
    tk = render_take("wave", 2.0, CONFIG)
    TAKE_TRUTH = tk.truth.parts
    return tk


def _walk_in(frames, frames_in: int, empty: int = 20, still: int = 30):
    """``empty`` frames of the empty room, the performer (as in the reference pose) sliding
    in from the image's right edge over ``frames_in`` frames, then ``still`` frames of the
    pose, then the take's motion from the frame it starts moving (``_onset``)."""
    bg, ref = frames[0], frames[CONFIG.background_frames + 5]
    fg = (np.abs(ref.astype(int) - bg.astype(int)).max(axis=2) > 20).astype(np.uint8)
    h, w = fg.shape
    x0 = int(np.flatnonzero(fg.any(axis=0))[0])
    out = [frames[i % CONFIG.background_frames].copy() for i in range(empty)]
    for k in range(frames_in):
        m = np.float32([[1, 0, (w - x0) * (1 - (k + 1) / (frames_in + 1))], [0, 1, 0]])
        shifted = cv2.warpAffine(ref, m, (w, h))
        mask = cv2.warpAffine(fg, m, (w, h)) > 0
        f = frames[k % CONFIG.background_frames].copy()
        f[mask] = shifted[mask]
        out.append(f)
    first = CONFIG.background_frames
    out += [frames[first + i % CONFIG.reference_frames].copy() for i in range(still)]
    out += [f.copy() for f in frames[_onset(TAKE_TRUTH):]]
    return out


def _onset(parts, start: int = CONFIG.background_frames) -> int:
    """The first frame from ``start`` on in which a part moves more than 5 mm."""
    speed = np.linalg.norm(np.diff(parts, axis=0), axis=-1).max(axis=1)
    return start + int(np.flatnonzero(speed[start:] > 0.005)[0]) + 1


@pytest.mark.parametrize("frames_in", [1, 5, 15])
def test_a_walk_in_of_any_length_is_waited_for(take, frames_in):
    """The performer walks in over ``frames_in`` frames (from frame 20) and stands still from
    frame 20 + frames_in: the background ends before the first frame of the walk-in, the
    reference range lies in the still frames, and both models learn. (The reference range
    used to start three frames after the entrance, and had to be still at once.)"""
    left, right = _walk_in(take.left, frames_in), _walk_in(take.right, frames_in)
    bg, ref = detect_ranges(_Frames(left, right))
    assert bg[0] == 0 and 14 <= bg[1] <= 20
    assert 20 + frames_in <= ref[0] and ref[1] <= 20 + frames_in + 30 + 1
    assert ref[1] - ref[0] >= 10
    learn_models(_Frames(left, right), bg, ref)


def test_the_view_that_sees_the_performer_first_ends_the_background(take):
    """The right view sees the walk-in five frames before the left one: the background ends
    before the right view's first change, so both views learn an empty room. (Only the left
    view was looked at: the right camera's background held the performer.)"""
    right = _walk_in(take.right, 8, empty=20)
    left = _walk_in(take.left, 8, empty=25)[:len(right)]
    bg, ref = detect_ranges(_Frames(left, right))
    assert bg[1] <= 20 and ref[0] >= 28
    learn_models(_Frames(left, right), bg, ref)


def test_the_reference_range_ends_when_the_motion_starts():
    """The performer stands in the reference pose, then waves: the range ends within two
    frames of the first frame in which a part moves 5 mm (the whole image's mean change
    let a wave run up to 30 frames into the range, whose frames are never tracked)."""
    config = StudioConfig(size=(160, 120), background_frames=12, reference_frames=8,
                          transition_frames=2)
    tk = render_take("wave", 2.0, config)
    onset = _onset(tk.truth.parts, config.background_frames)
    bg, ref = detect_ranges(_Frames(list(tk.left), list(tk.right)))
    assert bg == (0, config.background_frames - 2)  # (kept back: a first sliver of an arm)
    assert config.background_frames <= ref[0] and onset - 2 <= ref[1] <= onset + 2, (ref, onset)
    assert ref[1] - ref[0] < 30  # (the range's cap)


def test_a_scene_that_never_settles_is_refused_with_its_fix(take):
    """The performer keeps moving from the moment they appear: no reference range."""
    first, onset = CONFIG.background_frames, _onset(take.truth.parts)
    left = list(take.left[:first]) + list(take.left[onset:])
    right = list(take.right[:first]) + list(take.right[onset:])
    with pytest.raises(LearningError, match="could not find 10 still frames of the reference "
                       "pose after the performer appears.*stand still in the reference pose"):
        detect_ranges(_Frames(left, right))


def test_a_long_learning_range_keeps_a_bounded_spread_of_frames(take):
    """A background range of 200 frames is read whole (a short source is still refused) but
    keeps LEARN_FRAMES frames spread over it, its first and last among them."""
    frames = [take.left[i % CONFIG.background_frames] for i in range(200)]
    marked = [f.copy() for f in frames]
    for i, f in enumerate(marked):
        f[0, 0, 0] = i  # (which frame it was)
    src = _Frames(marked, marked)
    left, right = _read_range(src, (0, 200), "background")
    assert src.read == 200 and len(left) == len(right) == LEARN_FRAMES
    kept = [int(f[0, 0, 0]) for f in left]
    assert kept[0] == 0 and kept[-1] == 199 and np.all(np.diff(kept) >= 3)
    assert len(_read_range(src, (10, 40), "background")[0]) == 30  # short: all of them


# --- the background still matching the scene ----------------------------------------------
def test_background_watch_opens_and_closes_an_episode_per_view():
    """Coverage above the limit for ``frames`` frames in a row is a problem, named by side
    and first frame, until the view falls back; a shorter burst (a performer close to a
    camera for a moment) is not."""
    from types import SimpleNamespace as V

    from golem_addon.tracking.pipeline import BackgroundWatch

    w = BackgroundWatch(max_coverage=0.5, frames=3)
    cov = {0: [0.1, 0.9, 0.9, 0.1, 0.9, 0.9, 0.9, 0.9, 0.1], 1: [0.1] * 6 + [0.95] * 3}
    seen = []
    for i in range(9):
        w.update((V(coverage=cov[0][i]), V(coverage=cov[1][i])), 100 + i)
        seen.append(w.problem)
    assert seen[:6] == [""] * 6  # (the left burst at 101-102 is too short)
    assert seen[6].startswith("left camera: the scene no longer matches the learned "
                              "background (90% of the image differs since frame 104)")
    assert "Fix:" in seen[6] and "learn the background again" in seen[6]
    assert seen[8].startswith("right camera: ")  # the left fell back at 108
    assert [e[:3] for e in w.episodes] == [["left", 104, 107], ["right", 106, None]]
    lines = w.summary()
    assert lines[0].startswith("left camera: frames 104 to 107: the scene did not match")
    assert lines[1].startswith("right camera: frames 106 to the end:")
    w.reset()
    assert w.problem == "" and w.episodes == []


def test_a_light_change_mid_take_is_reported_by_the_pipeline(take):
    """The studio's lights turn up by 30 % at frame 45 of a take: the silhouette then
    covers most of both images, and after 15 frames the pipeline names both cameras with
    the fix; before it, with the learned light, nothing is reported."""
    from golem_addon.studio.calib import calibration_points
    from golem_addon.tracking.calibration import calibrate_points
    from golem_addon.tracking.pipeline import Pipeline, make_trackers

    cams, X = take.cameras, calibration_points()
    calib = calibrate_points(X, cams[0].project(X), cams[1].project(X),
                             (CONFIG.size, CONFIG.size))
    first, ref = CONFIG.background_frames, CONFIG.reference_frames
    models = learn_models(_Frames(list(take.left), list(take.right)), (0, first),
                          (first, first + ref))
    pipe = Pipeline(calib, make_trackers(models))
    bright = [(np.clip(f.astype(np.float32) * 1.3, 0, 255)).astype(np.uint8) for f in take.left]
    bright_r = [(np.clip(f.astype(np.float32) * 1.3, 0, 255)).astype(np.uint8) for f in take.right]
    problems = []
    for i in range(first, len(take.left)):
        lit = i >= 45
        pair = FramePair(i, bright[i] if lit else take.left[i],
                         bright_r[i] if lit else take.right[i], i / 30, i / 30)
        r = pipe.process(pair)
        problems.append((i, pipe.watch.problem, r.views[0].coverage))
    before = [c for i, p, c in problems if i < 45]
    assert all(p == "" for i, p, _ in problems if i < 59) and max(before) < 0.2
    assert problems[-1][1].startswith("left and right cameras: the scene no longer matches "
                                      "the learned background")
    assert [e[:3] for e in pipe.watch.episodes] == [["left", 45, None], ["right", 45, None]]


def _room(n: int = 120, enter: int = 60, flash: int | None = None, drift: float = 0.0,
          seed: int = 0):
    """A 320x240 room (a textured wall, sensor noise 2 grey levels) that a dark figure
    walks into from the right at frame ``enter`` and stands still in from about frame
    ``enter`` + 23; ``flash``: one frame with a 30 px square 40 levels brighter (a
    reflection, a blinking LED); ``drift``: the light rising by that many levels a frame
    (an exposure settling)."""
    rng = np.random.default_rng(seed)
    h, w = 240, 320
    wall = rng.integers(60, 200, (h // 8, w // 8, 3)).repeat(8, 0).repeat(8, 1).astype(float)
    frames = []
    for i in range(n):
        f = wall + drift * i
        if i == flash:
            f[0:30, 0:30] += 40
        if i >= enter:
            x = max(w - 8 * (i - enter), 140)
            f[60:220, x:x + 40] = 30
        frames.append(np.clip(f + rng.normal(0, 2.0, f.shape), 0, 255).astype(np.uint8))
    return frames


@pytest.mark.parametrize("trouble", [{}, {"flash": 20}, {"drift": 0.05}])
def test_a_flash_or_a_drifting_light_is_not_a_performer(trouble):
    """The empty room lasts until frame 60 whatever a one-frame flash at frame 20 or a light
    drifting up 0.05 levels a frame does (the flash was taken as the entrance and the empty
    room after it as the reference pose; the drift too), and the reference range lies
    where the figure stands."""
    frames = _room(**trouble)
    bg, ref = detect_ranges(_Frames(frames, [f.copy() for f in frames]))
    assert bg == (0, 59)  # (the figure's first column shows at frame 61)
    assert ref[0] >= 83 and ref[1] - ref[0] >= 10


def test_a_learning_failure_on_ranges_found_names_them_and_the_flags(take, monkeypatch):
    """When learning fails on the ranges golem track found by itself, its message says
    which ranges it found and which flags set them (here the performer model refuses
    them)."""
    import golem_addon.tracking.pipeline as pl
    from golem_addon.cli.track import track_source
    from golem_addon.studio.calib import calibration_points
    from golem_addon.tracking.calibration import calibrate_points

    cams, X = take.cameras, calibration_points()
    calib = calibrate_points(X, cams[0].project(X), cams[1].project(X),
                             (CONFIG.size, CONFIG.size))
    frames = _Frames(list(take.left), list(take.right))
    bg, ref = detect_ranges(frames)

    def refuse(*args, **kwargs):
        raise LearningError("the image-right hand is not clear of the body.", "stand upright")

    monkeypatch.setattr(pl, "learn_models", refuse)
    with pytest.raises(LearningError) as info:
        track_source(frames, calib)
    assert str(info.value) == (
        "the image-right hand is not clear of the body. Fix: stand upright. The background "
        f"{bg[0]}:{bg[1]} and reference {ref[0]}:{ref[1]} frames were found in the take by "
        "themselves: if they are not the empty room and the reference pose, give "
        "--background A:B and --reference C:D.")
