"""The workflow steps' work, as pure job functions (no bpy): the operators stay thin.

Each ``*_job(...)`` takes plain values (paths, numbers, a source opener) read from the
panel's settings on the main thread and returns ``fn(ctl) -> result`` for
``golem_addon.live.jobs.Job``: it runs in a thread in the UI (or inline from scripts),
reports progress and honours cancel through ``ctl``, and returns a small result dataclass
that the operator applies to the scene. Models are saved to the user data folder given.

Stereo models (a background and a performer model per camera) are saved as two files
``<stem>_left.<ext>`` and ``<stem>_right.<ext>``; the settings keep ``<stem>``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

from ..errors import CalibrationError, LearningError, SourceError
from ..tracking.types import SIDES, FramePair
from .jobs import JobControl
from .preview import Preview, compose_preview

SourceOpener = Callable[[], object]  # () -> StereoSource


def stamp() -> str:
    return datetime.now().strftime("%Y%m%d-%H%M%S")


def side_paths(stem: str | Path, ext: str) -> tuple[Path, Path]:
    """The left and right files of a stereo model saved under ``stem``."""
    stem = str(stem)
    return Path(f"{stem}_left{ext}"), Path(f"{stem}_right{ext}")


def grab_pairs(source, n: int, ctl: JobControl, *, what: str, lo: float = 0.0,
               hi: float = 1.0, timeout: float | None = None) -> list[FramePair]:
    """Read ``n`` pairs, reporting progress from ``lo`` to ``hi``; SourceError at the end."""
    pairs = []
    for k in range(n):
        pair = source.read(timeout)
        if pair is None:
            raise SourceError(f"the video ended after {len(pairs)} of the {n} frames needed "
                              f"for {what}.", "use longer videos, or ask for fewer frames")
        pairs.append(pair)
        ctl.progress(lo + (hi - lo) * (k + 1) / n, f"{what}: frame {k + 1} of {n}")
    return pairs


# --- Cameras: test -----------------------------------------------------------------------------
@dataclass
class CameraTest:
    size: tuple[int, int]
    fps: float
    description: str
    events: str
    preview: Preview


def camera_test_job(open_source: SourceOpener, *, preview_width: int = 480):
    def run(ctl: JobControl) -> CameraTest:
        ctl.progress(0.1, "opening the sources ...")
        with open_source() as src:
            ctl.progress(0.5, "reading a frame pair ...")
            pairs = grab_pairs(src, 3, ctl, what="the test", lo=0.5)  # past warm-up frames
            pair = pairs[-1]
            events = src.events.summary() if len(src.events) else ""
            return CameraTest(size=tuple(src.size), fps=float(src.fps),
                              description=src.describe(), events=events,
                              preview=compose_preview(pair.left, pair.right,
                                                      width=preview_width))
    return run


# --- Background --------------------------------------------------------------------------------
@dataclass
class BackgroundResult:
    stem: Path
    size: tuple[int, int]
    frames: int
    summary: str


def background_job(open_source: SourceOpener, n_frames: int, folder: Path, *,
                   start: int = 0):
    """Learn both cameras' background from ``n_frames`` pairs of the empty scene (video
    files: from frame ``start`` on)."""
    def run(ctl: JobControl) -> BackgroundResult:
        from ..tracking.background import BackgroundModel

        with open_source() as src:
            if start:
                src.seek(start)
            pairs = grab_pairs(src, n_frames, ctl, what="empty scene", lo=0.05, hi=0.8)
            size = tuple(src.size)
        ctl.progress(0.85, "learning ...")
        models = [BackgroundModel.learn([p.view(k) for p in pairs], side=side)
                  for k, side in enumerate(SIDES)]
        ctl.check()
        stem = Path(folder) / f"background-{stamp()}"
        for model, path in zip(models, side_paths(stem, ".npz"), strict=True):
            model.save(path)
        w, h = size
        return BackgroundResult(stem=stem, size=size, frames=n_frames,
                                summary=f"learned from {n_frames} frames at {w}x{h}")
    return run


def load_backgrounds(stem: str | Path, size: tuple[int, int] | None = None):
    """The (left, right) background models saved under ``stem``."""
    from ..tracking.background import BackgroundModel

    if not stem:
        raise LearningError("no background learned yet.",
                            "learn the background (Background panel) with the scene empty.")
    return tuple(BackgroundModel.load(p, expected_size=size, side=side)
                 for p, side in zip(side_paths(stem, ".npz"), SIDES, strict=True))


# --- Calibration -------------------------------------------------------------------------------
@dataclass
class CalibrationResult:
    path: Path
    model: str
    rms: tuple[float, float]
    warnings: list[str]


def _calibration_result(calib, path: Path) -> CalibrationResult:
    return CalibrationResult(path=path, model=calib.model, rms=tuple(calib.rms),
                             warnings=list(calib.warnings))


def load_calibration_file(path: str | Path, sizes=None) -> CalibrationResult:
    from ..tracking.calibration import load_calibration

    if not path:
        raise CalibrationError("no calibration file chosen.", "pick a calibration JSON file")
    return _calibration_result(load_calibration(path, sizes), Path(path))


def points_calibration(points_path: str | Path, model: str, folder: Path,
                       sizes=None) -> CalibrationResult:
    """Calibrate from a calibration points file; the calibration is saved in ``folder``."""
    from ..tracking.calibration import calibrate_points, load_points

    if not points_path:
        raise CalibrationError("no points file chosen.",
                               "pick a calibration points JSON file")
    xyz, uv_l, uv_r, file_sizes = load_points(points_path)
    sizes = file_sizes or sizes
    if sizes is None:
        raise CalibrationError("the points file does not give the image size.",
                               "test the cameras first (their size is used), or add "
                               "\"image_size\": [w, h] to the file")
    calib = calibrate_points(xyz, uv_l, uv_r, sizes, model=model, source=str(points_path))
    path = calib.save(Path(folder) / f"calibration-{stamp()}.json")
    return _calibration_result(calib, path)


def board_job(open_source: SourceOpener, board: tuple[int, int], square: float,
              n_views: int, folder: Path, *, interval: float = 1.0, give_up: float = 60.0,
              clock=time.monotonic):
    """Capture chessboard views with both cameras, then solve (``calibrate_board``).

    The first view is the board lying flat on the floor: it defines the world frame (as
    ``golem calibrate board``'s default floor frame). Live cameras: a view is kept when
    both cameras see the whole board and at least ``interval`` seconds of capture time
    passed since the last one (move the board between views), until ``n_views``; the job
    gives up when no view was kept for ``give_up`` seconds. Video files: every frame
    showing the board to both cameras is a view, at most ``n_views`` of them spread over
    the video (always the first).
    """
    def run(ctl: JobControl) -> CalibrationResult:
        from ..tracking.calibration import calibrate_board, detect_board

        views: list[tuple[np.ndarray, np.ndarray]] = []
        with open_source() as src:
            sizes = (tuple(src.size), tuple(src.size))
            live = bool(getattr(src, "live", True))
            total = getattr(src, "frame_count", None) or 0
            last_t, last_kept, read = -1e18, clock(), 0
            ctl.progress(0.0, "lay the board flat on the floor: the first view defines "
                         "the world" if live else "finding the board ...")
            while not live or len(views) < n_views:
                pair = src.read()
                if pair is None:
                    break  # the end of the videos
                read += 1
                if live and pair.timestamp - last_t < interval:
                    ctl.check()
                    continue
                # the first view is the floor's (seen at a grazing angle: stretched
                # copies too); the others are found in the image itself, ~15x faster
                cl = detect_board(pair.left, board, stretch=not views)
                cr = detect_board(pair.right, board, stretch=not views) \
                    if cl is not None else None
                if cl is not None and cr is not None:
                    views.append((cl, cr))
                    last_t, last_kept = pair.timestamp, clock()
                    if live:
                        ctl.progress(0.9 * len(views) / n_views,
                                     f"view {len(views)} of {n_views}: move the board")
                elif live and clock() - last_kept > give_up:
                    raise CalibrationError(
                        f"no {board[0]}x{board[1]} chessboard seen by both cameras for "
                        f"{give_up:.0f} s.", "show the whole board to both cameras, sharp "
                        "and well lit, and check the inner-corner counts")
                if not live:
                    ctl.progress(0.9 * read / max(total, read),
                                 f"frame {read}: board seen in {len(views)}")
        if len(views) > n_views:  # video files: spread, keeping the floor view
            keep = np.unique(np.round(np.linspace(0, len(views) - 1, n_views)).astype(int))
            views = [views[i] for i in keep]
        ctl.progress(0.92, "solving ...")
        left = [v[0] for v in views]
        right = [v[1] for v in views]
        calib = calibrate_board(left, right, board, square, sizes=sizes, floor_view=0,
                                source={"capture": "live" if live else "video files"})
        path = calib.save(Path(folder) / f"calibration-{stamp()}.json")
        return _calibration_result(calib, path)
    return run


# --- Performer ---------------------------------------------------------------------------------
@dataclass
class PerformerResult:
    stem: Path
    height: float
    height_spread: float
    swatches: dict[str, tuple[float, float, float]]  # class name -> sRGB 0..1
    frames: int


def yuv_to_srgb(yuv) -> tuple[float, float, float]:
    """An OpenCV YUV colour (U, V offset by 128) as sRGB floats in 0..1 (a swatch)."""
    import cv2
    import numpy as np

    px = np.clip(np.round(np.asarray(yuv, dtype=np.float64)), 0, 255).astype(np.uint8)
    bgr = cv2.cvtColor(px.reshape(1, 1, 3), cv2.COLOR_YUV2BGR)[0, 0]
    return (bgr[2] / 255.0, bgr[1] / 255.0, bgr[0] / 255.0)


def performer_job(open_source: SourceOpener, background_stem: str, calibration_path: str,
                  n_frames: int, folder: Path, *, countdown: float = 0.0, start: int = 0):
    """Learn the performer's colours (per camera) and height in the reference pose.

    Live: after a ``countdown`` (seconds to get into the pose) ``n_frames`` pairs are read.
    Video files: the pairs from frame ``start`` on. The colours are learned per camera
    against its background; the height is measured from the reference frames tracked in
    3D with those models (``body.height.measure_height``).
    """
    def run(ctl: JobControl) -> PerformerResult:
        from ..body.height import measure_height
        from ..tracking.calibration import load_calibration
        from ..tracking.colour import learn_performer
        from .process import FrameProcessor, StereoModels

        with open_source() as src:
            size = tuple(src.size)
            backgrounds = load_backgrounds(background_stem, size)
            if not calibration_path:
                raise CalibrationError("no calibration loaded.",
                                       "load or make one in the Calibration panel.")
            calib = load_calibration(calibration_path, (size, size))
            if start:
                src.seek(start)
            for k in range(int(countdown), 0, -1):
                ctl.progress(0.3 * (1 - k / countdown), f"get into the reference pose: {k}")
                ctl.sleep(1.0)
            pairs = grab_pairs(src, n_frames, ctl, what="reference pose", lo=0.3, hi=0.7)
        ctl.progress(0.75, "learning colours ...")
        performers = tuple(learn_performer([p.view(k) for p in pairs], backgrounds[k],
                                           side=side) for k, side in enumerate(SIDES))
        ctl.progress(0.85, "measuring height ...")
        proc = FrameProcessor(StereoModels(backgrounds, performers, calib, 1.75))
        points = [proc.points(p)[0] for p in pairs]
        h = measure_height(points)
        ctl.check()
        stem = Path(folder) / f"performer-{stamp()}"
        for model, path in zip(performers, side_paths(stem, ".json"), strict=True):
            model.save(path)
        left = performers[0].classes
        swatches = {name: yuv_to_srgb(left[name].mean_yuv) for name in left}
        return PerformerResult(stem=stem, height=h.height, height_spread=h.spread,
                               swatches=swatches, frames=len(pairs))
    return run


# --- Recording: two video files into a take ----------------------------------------------------
@dataclass
class OfflineResult:
    poses: list  # one Pose per frame processed (None where nothing was solved)
    points: list  # the BodyPoints of those frames
    fps: float
    first: int  # first input frame processed
    height: float
    hindsight: int = 0  # frames whose left/right labels hindsight corrected
    scene: list = field(default_factory=list)  # BackgroundWatch.summary(): stale backgrounds
    source: list = field(default_factory=list)  # SourceEvents.details(): how it was read


def offline_job(left: str, right: str, calibration_path: str, *, background: str = "",
                performer: str = "", height: float = 0.0, background_range: str = "",
                reference_range: str = "", body: dict | None = None):
    """Track two video files into poses, with a progress per frame and cancel.

    The models come from frame ranges of the videos themselves (``background_range`` of the
    empty scene and ``reference_range`` of the reference pose, ``START:STOP``), or, when
    both ranges are empty, from the learned ones (``background``/``performer`` stems and
    ``height``); with neither, the two ranges are detected at the start of the videos
    (``tracking.pipeline.detect_ranges``). The pipeline is run over the reference frames to
    start the tracks, then over every frame after them (all frames with learned models);
    the take known whole, the left/right labels get hindsight before the poses are solved
    (``tracking.pipeline.finish_take``, as ``golem track`` does).
    """
    def run(ctl: JobControl) -> OfflineResult:
        from ..body.height import measure_height
        from ..body.stage import BodySettings
        from ..tracking.calibration import load_calibration
        from ..tracking.pipeline import detect_ranges, finish_take, learn_models
        from ..tracking.sources import open_stereo, parse_frame_range
        from .process import FrameProcessor, StereoModels, load_performers

        ctl.progress(0.0, "opening the videos ...")
        with open_stereo(left, right) as src:
            size, n = tuple(src.size), src.frame_count
            if not calibration_path:
                raise CalibrationError("no calibration loaded.",
                                       "load or make one in the Calibration panel.")
            calib = load_calibration(calibration_path, (size, size))
            reference = None
            if background_range or reference_range:
                if not (background_range and reference_range):
                    raise LearningError("only one of the two frame ranges is given.",
                                        "give both the empty-scene and the reference-pose "
                                        "frames, or neither (to use the learned models)")
                background_rng = parse_frame_range(background_range, n)
                reference = parse_frame_range(reference_range, n)
            elif not (background and performer):
                ctl.progress(0.01, "finding the empty-scene and reference frames ...")
                background_rng, reference = detect_ranges(src, check=ctl.check)
            if reference is not None:
                ctl.progress(0.02, "learning the background and the performer ...")
                models = learn_models(src, background_rng, reference, check=ctl.check)
                bgs, pfs = models.backgrounds, models.performers
            else:
                bgs = load_backgrounds(background, size)
                pfs = load_performers(performer, size)
            ctl.check()
            warm = list(src.frames(*reference)) if reference is not None else []
            h = height
            if warm:
                ctl.progress(0.04, "measuring the performer ...")
                probe = FrameProcessor(StereoModels(bgs, pfs, calib, height or 1.75))
                measured = []
                for p in warm:
                    ctl.check()
                    measured.append(probe.points(p)[0])
                h = measure_height(measured).height
            if not h or h <= 0:
                raise LearningError("the performer's height is unknown.",
                                    "give the reference frames, or learn the performer.")
            proc = FrameProcessor(StereoModels(bgs, pfs, calib, h),
                                  BodySettings(height=h, **(body or {})))
            for pair in warm:  # start the tracks (and the poses' smoothing) in the reference
                ctl.check()
                proc(pair, False)
            proc.pipeline.pose_solver = None  # the poses wait for hindsight
            first = reference[1] if reference is not None else 0
            results = []
            total = max(1, n - first)
            for pair in src.frames(first, None):
                results.append(proc.process(pair))
                if len(results) % 5 == 0 or len(results) == total:
                    ctl.progress(0.05 + 0.9 * len(results) / total,
                                 f"frame {len(results)} of {total}")
            ctl.progress(0.95, "solving the poses ...")
            fixed = finish_take(results, proc.body)
            return OfflineResult(poses=[r.pose for r in results],
                                 points=[r.body for r in results], fps=float(src.fps),
                                 first=first, height=h, hindsight=fixed,
                                 scene=proc.pipeline.watch.summary(),
                                 source=src.events.details())
    return run
