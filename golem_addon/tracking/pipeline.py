"""The straight line from frame pairs to 3D parts (and poses). Pure (numpy/OpenCV).

Used by ``golem track`` and by the Blender add-on's worker thread alike::

    pipe = build_pipeline(source, calibration, background=(0, 20), reference=(20, 50))
    for result in run(pipe, source, start=50):
        result.body        # BodyPoints: 3D head, hands and feet, states, residuals
        result.views       # the two ViewObservations
        result.pose        # Pose, when a pose_solver is given (else None)

A recorded take, known whole before anything is written, ends with ``finish_take``: the
left/right labels with hindsight, then the poses.

Stages: ``FramePair`` -> ``Tracker2D`` per view -> ``ViewObservation`` x 2 ->
``StereoSolver`` -> ``BodyPoints`` -> ``pose_solver(body) -> Pose`` (optional hook: any
callable taking ``BodyPoints`` and returning a ``types.Pose`` or None; the IK stage plugs
in here). Label swaps decided by the stereo check are fed back to the 2D tracker of the
view concerned (``tracker.swap_labels(a, b)``); trackers without that method get their
labels corrected by the solver itself (``StereoSolver(own_labels=True)``).

``learn_models`` learns each camera's background from the empty-scene frame range and its
performer colour model from the reference-pose range; ``detect_ranges`` finds both ranges
automatically when they are not given (the paper lists running without a preset standing
position as future work): the background is the still start of the take before anything
enters, the reference the still stretch right after the performer appears.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from time import perf_counter

import cv2
import numpy as np

from ..body.height import measure_height
from ..errors import LearningError, SourceError
from .calibration import Calibration
from .filter3d import FilterConfig
from .hindsight import correct_labels
from .stereo import StereoConfig, StereoResult, StereoSolver
from .types import SIDES, BodyPoints, FramePair, ViewObservation

PoseSolver = Callable[[BodyPoints], object]


@dataclass(slots=True)
class FrameResult:
    """One frame pair through the pipeline."""

    index: int
    timestamp: float
    views: tuple[ViewObservation, ViewObservation]
    stereo: StereoResult
    pose: object | None = None

    @property
    def body(self) -> BodyPoints:
        return self.stereo.body


@dataclass
class Models:
    """The learned per-camera models: backgrounds and performer colour models."""

    backgrounds: tuple
    performers: tuple
    ranges: dict[str, tuple[int, int]] = field(default_factory=dict)


class BackgroundWatch:
    """Whether each view's learned background still matches its scene: a background the
    light or the camera has moved away from makes nearly the whole image foreground (the
    silhouette's ``coverage``), and the tracker's parts are then noise. A view whose
    coverage stays above ``max_coverage`` for ``frames`` frames in a row is a problem
    (``problem``, one line with its fix) until it falls back; ``episodes`` lists each one
    as (side, first frame, last frame or None while it lasts, the largest coverage)."""

    def __init__(self, max_coverage: float = 0.5, frames: int = 15):
        self.max_coverage, self.frames = float(max_coverage), int(frames)
        self.episodes: list[list] = []
        self._run = [0, 0]
        self._open: list[list | None] = [None, None]

    def reset(self) -> None:
        self.__init__(self.max_coverage, self.frames)

    @property
    def problem(self) -> str:
        """The current problem, or ""."""
        now = [e for e in self._open if e is not None]
        if not now:
            return ""
        sides = " and ".join(e[0] for e in now)
        worst = max(e[3] for e in now)
        cams = "camera" if len(now) == 1 else "cameras"
        return (f"{sides} {cams}: the scene no longer matches the learned background "
                f"({100 * worst:.0f}% of the image differs since frame {min(e[1] for e in now)}"
                "): the light changed or the camera moved (or someone stands right in front "
                "of it). Fix: fix the camera firmly, turn off auto exposure and white "
                "balance, and learn the background again.")

    def update(self, views, index: int) -> None:
        for k, v in enumerate(views):
            cov = float(getattr(v, "coverage", 0.0))
            if cov > self.max_coverage:
                self._run[k] += 1
                e = self._open[k]
                if e is None and self._run[k] >= self.frames:
                    e = self._open[k] = [SIDES[k], index - self._run[k] + 1, None, cov]
                    self.episodes.append(e)
                if e is not None:
                    e[3] = max(e[3], cov)
            else:
                self._run[k] = 0
                if self._open[k] is not None:
                    self._open[k][2] = index - 1
                    self._open[k] = None

    def summary(self) -> list[str]:
        """One line per episode (for a take's report)."""
        return [f"{side} camera: frames {a} to {'the end' if b is None else b}: the scene did "
                f"not match the learned background ({100 * cov:.0f}% of the image differed): "
                "the light changed or the camera moved (or someone stood right in front of "
                "it); those frames' parts are not to be trusted. Fix: learn the background "
                "again with the light and camera as they were then." for side, a, b, cov
                in self.episodes]


class Pipeline:
    """pair -> two ViewObservations -> BodyPoints (-> Pose). ``times`` holds seconds/stage;
    ``watch`` says whether the backgrounds still match the scene (``BackgroundWatch``)."""

    def __init__(self, calibration: Calibration, trackers, *, height: float = 1.75,
                 stereo_config: StereoConfig | None = None,
                 filter_config: FilterConfig | None = None,
                 pose_solver: PoseSolver | None = None):
        self.calibration = calibration
        self.trackers = tuple(trackers)
        self.feedback = all(callable(getattr(t, "swap_labels", None)) for t in self.trackers)
        self.solver = StereoSolver(calibration, stereo_config, filter_config, height=height,
                                   own_labels=not self.feedback)
        self.pose_solver = pose_solver
        self.times = {"track_left": 0.0, "track_right": 0.0, "stereo": 0.0, "pose": 0.0}
        self.frames = 0
        self.ranges: dict[str, tuple[int, int]] = {}
        self.height: float | None = None  # measured from the reference pose, if known
        self.height_problem: LearningError | None = None  # why it could not be measured
        self.watch = BackgroundWatch()

    def reset(self) -> None:
        for t in self.trackers:
            if callable(getattr(t, "reset", None)):
                t.reset()
        self.solver.reset()
        self.watch.reset()

    def set_height(self, height: float) -> None:
        self.solver.set_height(height)

    def process(self, pair: FramePair) -> FrameResult:
        t0 = perf_counter()
        left = self.trackers[0].track(pair.left, pair.index, pair.t_left)
        t1 = perf_counter()
        right = self.trackers[1].track(pair.right, pair.index, pair.t_right)
        t2 = perf_counter()
        self.watch.update((left, right), pair.index)
        stereo = self.solver.solve(left, right)
        if self.feedback:
            for side, a, b in stereo.swaps:
                self.trackers[side].swap_labels(a, b)
        t3 = perf_counter()
        pose = self.pose_solver(stereo.body) if self.pose_solver is not None else None
        t4 = perf_counter()
        tm = self.times
        tm["track_left"] += t1 - t0
        tm["track_right"] += t2 - t1
        tm["stereo"] += t3 - t2
        tm["pose"] += t4 - t3
        self.frames += 1
        return FrameResult(index=pair.index, timestamp=pair.timestamp, views=(left, right),
                           stereo=stereo, pose=pose)


def finish_take(results: list[FrameResult], pose_solver: PoseSolver | None) -> int:
    """A recorded take's last stage, once all its frames are tracked (``golem track``, the
    add-on's Process Videos): the left/right labels with hindsight
    (``hindsight.correct_labels``: where the solver changed them, the frames since the 2D
    trackers exchanged them get the adopted labels too), then each frame's pose solved
    from those bodies by ``pose_solver`` (None: no poses), in the take's order (its
    smoothing runs over them).
    The results are updated in place; returns the number of frames corrected."""
    bodies, corrected = correct_labels([r.stereo for r in results])
    for r, b in zip(results, bodies, strict=True):
        r.stereo.body = b
        if pose_solver is not None:
            r.pose = pose_solver(b)
    return corrected


def run(pipeline: Pipeline, source, start: int = 0, stop: int | None = None,
        progress: Callable[[int], None] | None = None) -> Iterator[FrameResult]:
    """Process the pairs ``start <= index < stop`` of a source, yielding each result."""
    for pair in source.frames(start, stop):
        result = pipeline.process(pair)
        if progress is not None:
            progress(1)
        yield result


# --- learning -------------------------------------------------------------------------
# frames of a range kept for learning (spread evenly over it): a long background range
# (the empty room until the performer enters, up to 30 s) would otherwise be held whole
LEARN_FRAMES = 60


def _read_range(source, rng: tuple[int, int], what: str, check=None,
                keep: int = LEARN_FRAMES) -> tuple[list, list]:
    """The frame pairs of a range (left and right lists), at most ``keep`` of them spread
    evenly over it (every frame is still read: a range shorter than it claims is refused)."""
    a, b = rng
    kept = set(np.linspace(0, b - a - 1, keep).round().astype(int).tolist()) \
        if b - a > keep else None
    left, right = [], []
    count = 0  # (the pairs' position in the range)
    for pair in source.frames(a, b):
        if check is not None:
            check()
        if kept is None or count in kept:
            left.append(pair.left)
            right.append(pair.right)
        count += 1
    if count < b - a:
        raise SourceError(f"the {what} range {a}:{b} asks for {b - a} frames but the source "
                          f"gave {count}.",
                          f"choose a {what} range inside the take (--{what} A:B)")
    return left, right


def learn_models(source, background: tuple[int, int], reference: tuple[int, int],
                 check=None) -> Models:
    """Learn each camera's background (empty-scene frames) and performer (reference pose).
    ``check()``, when given, is called for each frame read and between the models (a job's
    cancel: it raises)."""
    from .background import BackgroundModel
    from .colour import learn_performer

    bl, br = _read_range(source, background, "background", check)
    rl, rr = _read_range(source, reference, "reference", check)
    bgs, perf = [], []
    for side, bframes, rframes in zip(SIDES, (bl, br), (rl, rr), strict=True):
        if check is not None:
            check()
        bg = BackgroundModel.learn(bframes, side=side)
        bgs.append(bg)
        perf.append(learn_performer(rframes, bg, side=side))
    return Models(tuple(bgs), tuple(perf),
                  {"background": tuple(background), "reference": tuple(reference)})


def make_trackers(models: Models, config=None) -> tuple:
    from .tracker2d import Tracker2D

    return tuple(Tracker2D(bg, pm, config, side=side)
                 for side, bg, pm in zip(SIDES, models.backgrounds, models.performers,
                                         strict=True))


def build_pipeline(source, calibration: Calibration, background: tuple[int, int] | None = None,
                   reference: tuple[int, int] | None = None, *, tracker_config=None,
                   stereo_config: StereoConfig | None = None,
                   pose_solver: PoseSolver | None = None) -> Pipeline:
    """Check the calibration against the source, learn the models, build the pipeline, and
    run it over the reference range to start the tracks and measure the performer's
    height. Missing ranges are detected (``detect_ranges``)."""
    calibration.check_sizes(source.size, source.size)
    if background is None or reference is None:
        bg, ref = detect_ranges(source)
        background = background or bg
        reference = reference or ref
    models = learn_models(source, background, reference)
    pipe = Pipeline(calibration, make_trackers(models, tracker_config),
                    stereo_config=stereo_config, pose_solver=pose_solver)
    pipe.ranges = models.ranges
    warm = [pipe.process(p).body for p in source.frames(*reference)]
    try:
        h = measure_height(warm).height
    except LearningError as err:  # tracking goes on with the default proportions
        h = None
        pipe.height_problem = err
    if h is not None:
        pipe.set_height(h)
    pipe.height = h
    return pipe


# --- automatic ranges -------------------------------------------------------------------
def _tile_changes(small: list, tile: int) -> tuple[np.ndarray, np.ndarray]:
    """Per frame of one view's small grey copies (T, h, w), over tiles of ``tile`` x
    ``tile`` small pixels: the change from the first frame (each tile's mean difference,
    less the median tile's: a light or an exposure that drifts moves them all alike; the
    largest left, in grey levels), and the change from the previous frame (the largest
    tile's mean absolute difference; 0 for the first). A performer walking in at the
    image's edge or an arm waving changes a tile far more than the whole image's mean."""
    g = np.stack(small)
    t, h, w = g.shape
    ty, tx = max(h // tile, 1), max(w // tile, 1)
    hh, ww = ty * (h // ty), tx * (w // tx)

    def tiles(d: np.ndarray) -> np.ndarray:
        return d[:, :hh, :ww].reshape(len(d), ty, hh // ty, tx, ww // tx).mean(axis=(2, 4))

    m = tiles(g - g[0]).reshape(t, -1)
    d0 = np.abs(m - np.median(m, axis=1, keepdims=True)).max(axis=1)
    dd = np.r_[0.0, tiles(np.abs(np.diff(g, axis=0))).max(axis=(1, 2))] if t > 1 \
        else np.zeros(1)
    return d0, dd


def detect_ranges(source, max_frames: int = 900, min_background: int = 5,
                  min_reference: int = 10, max_reference: int = 30, scale: int | None = None,
                  check=None, tile: int = 10, guard: int = 2, settle: int = 2,
                  still_level: float = 1.0, persist: int = 3
                  ) -> tuple[tuple[int, int], tuple[int, int]]:
    """Find the empty-scene and reference-pose ranges at the start of a take.

    On small grey copies (1/``scale``; by default about 80 pixels wide) of both views, cut
    into tiles of ``tile`` small pixels (``_tile_changes``): the background is the frames
    before either view changes from its first frame beyond the sensor noise for
    ``persist`` frames in a row (a flash or a reflection passes), less ``guard`` frames (a
    performer's first sliver of an arm is too small to be seen); the reference range is
    the first run of at least ``min_reference`` frames after that that are still in both
    views (no tile's frame-to-frame change above 1.5 times the noise's plus
    ``still_level`` grey levels: a walk-in may take its time, a wave is not still; a
    performer's sway moves well under a pixel a frame) and show something in both (changed
    from the first frame: not an empty room), from ``settle`` frames into the run,
    ``max_reference`` frames at most, ending as soon as a tile moves. ``check()``, when
    given, is called for each frame read (a job's cancel: it raises).
    """
    small: tuple[list, list] = ([], [])
    stop = source.frame_count if source.frame_count is not None else max_frames
    for pair in source.frames(0, min(stop, max_frames)):
        if check is not None:
            check()
        for out, img in zip(small, (pair.left, pair.right), strict=True):
            g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
            k = scale or max(1, round(g.shape[1] / 80))
            out.append(cv2.resize(g, (max(g.shape[1] // k, 1), max(g.shape[0] // k, 1)),
                                  interpolation=cv2.INTER_AREA).astype(np.float32))
    n = len(small[0])
    if n < min_background + guard + min_reference + settle + 1:
        raise LearningError(
            f"the take has only {n} frames: too short to find the empty-scene and "
            "reference ranges.", "give --background A:B and --reference C:D")
    enters, still, present = [], np.ones(n, dtype=bool), np.ones(n, dtype=bool)
    for view in small:
        d0, dd = _tile_changes(view, tile)
        quiet = slice(1, min_background + 1)
        noise = max(float(np.median(dd[quiet])) if min_background > 0 else 0.0, 0.05)
        changed = d0 > 4 * max(float(np.median(d0[quiet])) if min_background > 0 else 0.0,
                               0.05) + 0.5
        present &= changed
        # the first frame of a change that lasts ``persist`` frames
        run = np.convolve(changed, np.ones(persist), "valid") >= persist
        first = np.flatnonzero(run)
        enters.append(int(first[0]) if len(first) else None)
        still &= dd < 1.5 * noise + still_level
    seen = [e for e in enters if e is not None]
    if not seen or min(seen) - guard < min_background:
        why = (f"the scene changes from frame {min(seen)}" if seen else
               "the scene never changes: no performer enters")
        raise LearningError(
            f"could not find an empty-scene stretch at the start of the take ({why}).",
            "start the recording before the performer enters, or give --background A:B "
            "and --reference C:D")
    enter = min(seen)
    # the first run of min_reference + settle still frames with the performer in view
    ok = still & present
    run_start, k = None, enter + 1
    while k < n:
        if not ok[k]:
            k += 1
            continue
        j = k
        while j < n and ok[j]:
            j += 1
        if j - k >= min_reference + settle:
            run_start = k
            break
        k = j
    if run_start is None:
        raise LearningError(
            f"could not find {min_reference} still frames of the reference pose after the "
            f"performer appears (frame {enter}).",
            "stand still in the reference pose for a second after entering, or give "
            "--reference C:D")
    start = run_start + settle
    end = start
    while end < n and ok[end] and end - start < max_reference:
        end += 1
    return (0, enter - guard), (start, end)
