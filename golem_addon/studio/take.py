"""Stereo takes with exact ground truth: render, write, load. Pure (numpy/OpenCV).

A take is ``background`` frames of the empty room, ``reference`` frames of the performer
standing still in the reference pose, ``transition`` frames blending into the motion, then
the ``motion`` frames. ``Take.ranges`` gives each as a 0-based ``(start, end)`` range, end
exclusive; ``seconds`` in ``render_take`` is the length of the motion part.

Truth (``Truth``, arrays over all N frames, NaN where not applicable, e.g. no performer in
background frames):

* ``parts`` (N, 5, 3): world centres of head, l_hand, r_hand, l_foot, r_foot (``PARTS``
  order), ``skeleton.part_centres`` of the joints: the centres of the rendered head, hand
  and shoe primitives.
* ``joints`` (N, 18, 3): the 18 H-Anim joint centres (``skeleton.JOINTS`` order).
* ``parts_px`` (N, 2, 5, 2), ``joints_px`` (N, 2, 18, 2): their projections, side 0 = left.
* ``visible`` (N, 2, 5): pixels where the part's primitive is the nearest surface;
  ``centroid`` (N, 2, 5, 2): the mean of those pixel centres (NaN when none).
* ``unoccluded`` (N, 2, 5): pixels the part's primitive would cover if no other primitive
  were in front (still clipped by the image and hidden below the floor).
* ``occluded`` (N, 2, 5) bool: ``unoccluded > 0 and visible < occlusion_threshold *
  unoccluded`` (threshold 0.8 by default), i.e. more than 20 % of the part is hidden
  by another primitive in that view.
* ``in_view`` (N, 2, 5) bool: some of the part's primitive is inside that image.
* ``root_translation`` (N, 3), ``rotations`` (N, 18, 4): the exact ``types.Pose`` of every
  performer frame (NaN for background frames): forward kinematics of them on
  ``skeleton_for_height(height)`` gives ``joints``, for procedural and mocap takes alike.
* ``height``: the performer's height, m.

``motion_truth(motion, seconds, config)`` gives everything above that needs no pixels
(joints, parts, pose, height, ranges, fps), laid out over the same N frames, without
rendering.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..body.skeleton import N_JOINTS, part_centres
from ..errors import TakeError
from ..tracking.camera import Camera
from ..tracking.types import N_PARTS, FramePair
from .body import Primitives, performer_primitives
from .config import StudioConfig, studio_cameras
from .render import NoiseBank, ViewRenderer


@dataclass
class Truth:
    parts: np.ndarray
    joints: np.ndarray
    parts_px: np.ndarray
    joints_px: np.ndarray
    visible: np.ndarray
    centroid: np.ndarray
    unoccluded: np.ndarray
    occluded: np.ndarray
    in_view: np.ndarray
    root_translation: np.ndarray
    rotations: np.ndarray
    height: float

    @classmethod
    def empty(cls, n: int, height: float) -> Truth:
        nan = np.nan
        return cls(
            parts=np.full((n, N_PARTS, 3), nan), joints=np.full((n, N_JOINTS, 3), nan),
            parts_px=np.full((n, 2, N_PARTS, 2), nan),
            joints_px=np.full((n, 2, N_JOINTS, 2), nan),
            visible=np.zeros((n, 2, N_PARTS), np.int32),
            centroid=np.full((n, 2, N_PARTS, 2), nan),
            unoccluded=np.zeros((n, 2, N_PARTS), np.int32),
            occluded=np.zeros((n, 2, N_PARTS), bool), in_view=np.zeros((n, 2, N_PARTS), bool),
            root_translation=np.full((n, 3), nan), rotations=np.full((n, N_JOINTS, 4), nan),
            height=float(height))

    def arrays(self) -> dict[str, np.ndarray]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "height"}
        d["height"] = np.array(self.height)
        return d

    @classmethod
    def from_arrays(cls, d) -> Truth:
        kw = {k: np.asarray(d[k]) for k in cls.__dataclass_fields__ if k != "height"}
        return cls(height=float(d["height"]), **kw)


@dataclass
class Take:
    """A rendered stereo take: frames, cameras and truth."""

    left: np.ndarray  # (N, H, W, 3) uint8 BGR
    right: np.ndarray
    cameras: tuple[Camera, Camera]
    truth: Truth
    ranges: dict[str, tuple[int, int]]
    fps: float
    motion: str
    config: StudioConfig
    labels: np.ndarray | None = None  # (2, N, H, W) uint8 label maps (body.LABELS), optional
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.truth.parts)

    @property
    def n_frames(self) -> int:
        return len(self.truth.parts)

    @property
    def height(self) -> float:
        return self.truth.height

    def timestamp(self, index: int) -> float:
        return index / self.fps

    def pairs(self, start: int = 0, stop: int | None = None) -> Iterator[FramePair]:
        """The frames as ``FramePair`` (timestamps index / fps, both sides alike)."""
        if len(self.left) != len(self):
            raise TakeError("this take's frames are not in memory (they are in its videos).",
                            "Load it with load_take(folder) (frames=True), or read the "
                            "videos with a frame source.")
        stop = len(self.left) if stop is None else stop
        for i in range(start, stop):
            t = i / self.fps
            yield FramePair(index=i, left=self.left[i], right=self.right[i], t_left=t,
                            t_right=t)


# --- rendering ------------------------------------------------------------------------------
def _renderer_key(config: StudioConfig) -> tuple:
    return (config.size, config.hfov_deg, config.baseline, config.camera_distance,
            config.camera_height, tuple(config.target), config.gain_right,
            tuple(config.cast_right), tuple(sorted(config.colours.items())), config.ambient,
            config.diffuse, tuple(config.light_dir), config.shadow)


_RENDERERS: dict[tuple, tuple[ViewRenderer, ViewRenderer]] = {}


def renderers(config: StudioConfig) -> tuple[ViewRenderer, ViewRenderer]:
    """The two views' renderers (cached: the backgrounds are computed once per set-up)."""
    key = _renderer_key(config)
    if key not in _RENDERERS:
        cams = studio_cameras(config)
        gains = [(1.0, 1.0, 1.0), tuple(config.gain_right * np.asarray(config.cast_right))]
        if len(_RENDERERS) >= 4:
            _RENDERERS.pop(next(iter(_RENDERERS)))
        _RENDERERS[key] = tuple(
            ViewRenderer(c, config.colours, gain=g, ambient=config.ambient,
                         diffuse=config.diffuse, light_dir=config.light_dir)
            for c, g in zip(cams, gains, strict=True))
        for r in _RENDERERS[key]:
            r.shadow = float(config.shadow)
    return _RENDERERS[key]


@functools.lru_cache(maxsize=2)
def _noise(shape: tuple[int, int, int], sigma: float, seed: int) -> NoiseBank:
    return NoiseBank(shape, sigma, seed)


def noise_bank(config: StudioConfig) -> NoiseBank:
    w, h = config.size
    return _noise((h, w, 3), float(config.noise_sigma), int(config.seed))


class Timing:
    """Accumulated time per rendering stage (seconds), for the benchmark."""

    def __init__(self):
        self.cast = 0.0
        self.noise = 0.0
        self.truth = 0.0
        self.frames = 0


def render_views(joints, height: float, config: StudioConfig,
                 frame: int, timing: Timing | None = None):
    """Render one stereo frame of performer joints (18, 3), or of ready ``Primitives``
    (None: the empty room).

    Returns ``(images (2, H, W, 3), labels (2, H, W), unoccluded (2, n_labels))``.
    """
    import time

    rends = renderers(config)
    bank = noise_bank(config)
    t0 = time.perf_counter()
    out_img, out_lab, out_unocc = [], [], []
    if isinstance(joints, Primitives):
        prims = joints
    else:
        prims = performer_primitives(joints, height) if joints is not None else None
    for r in rends:
        if prims is None:
            w, h = config.size
            img, lab, un = r.background, np.zeros((h, w), np.uint8), None
        else:
            vr = r.render(prims)
            img, lab, un = vr.image, vr.labels, vr.unoccluded
        out_img.append(img)
        out_lab.append(lab)
        out_unocc.append(un)
    t1 = time.perf_counter()
    out_img = [bank.apply(img, frame, side) for side, img in enumerate(out_img)]
    t2 = time.perf_counter()
    if timing is not None:
        timing.cast += t1 - t0
        timing.noise += t2 - t1
        timing.frames += 1
    return out_img, out_lab, out_unocc


def _view_truth(lab: np.ndarray, unocc: np.ndarray, threshold: float):
    """Per part (5,): visible count, centroid (5, 2), unoccluded, occluded, in_view."""
    vis = np.zeros(N_PARTS, np.int32)
    cen = np.full((N_PARTS, 2), np.nan)
    ys, xs = np.nonzero((lab >= 1) & (lab <= N_PARTS))
    if len(ys):
        ll = lab[ys, xs].astype(np.int64) - 1
        cnt = np.bincount(ll, minlength=N_PARTS)
        sx = np.bincount(ll, weights=xs, minlength=N_PARTS)
        sy = np.bincount(ll, weights=ys, minlength=N_PARTS)
        vis = cnt.astype(np.int32)
        ok = cnt > 0
        cen[ok, 0] = sx[ok] / cnt[ok]
        cen[ok, 1] = sy[ok] / cnt[ok]
    un = unocc[1:1 + N_PARTS].astype(np.int32)
    occ = (un > 0) & (vis < threshold * un)
    return vis, cen, un, occ, un > 0


@dataclass
class MotionTruth:
    """A take's truth that needs no rendering (``motion_truth``): arrays over its N frames,
    NaN in the background frames, as in ``Truth``."""

    motion: str
    joints: np.ndarray  # (N, 18, 3)
    parts: np.ndarray  # (N, 5, 3)
    root_translation: np.ndarray  # (N, 3)
    rotations: np.ndarray  # (N, 18, 4)
    height: float
    ranges: dict[str, tuple[int, int]]
    fps: float
    source: str = ""

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def timestamps(self) -> np.ndarray:
        """Seconds of each frame (index / fps, as ``Take.timestamp``)."""
        return np.arange(len(self.joints)) / self.fps

    def performer(self) -> MotionTruth:
        """The same truth from the first reference frame on (no empty background frames)."""
        a = self.ranges["reference"][0]
        return MotionTruth(
            motion=self.motion, joints=self.joints[a:], parts=self.parts[a:],
            root_translation=self.root_translation[a:], rotations=self.rotations[a:],
            height=self.height, ranges={k: (max(lo - a, 0), max(hi - a, 0))
                                        for k, (lo, hi) in self.ranges.items()},
            fps=self.fps, source=self.source)


def motion_truth(motion: str, seconds: float | None = None,
                 config: StudioConfig | None = None) -> MotionTruth:
    """The truth of ``render_take(motion, seconds, config)`` that does not need pixels:
    joints, parts, root translation and rotations, height, ranges and fps (no rendering)."""
    from .mocap import resolve_motion

    config = config or StudioConfig()
    pm = resolve_motion(motion, config, seconds)
    nb, nr = int(config.background_frames), int(config.reference_frames)
    nt = len(pm.transition)
    poses = np.concatenate([np.repeat(pm.reference[None], nr, 0), pm.transition, pm.motion])
    N = nb + len(poses)
    joints = np.full((N, N_JOINTS, 3), np.nan)
    joints[nb:] = poses
    parts = np.full((N, N_PARTS, 3), np.nan)
    parts[nb:] = part_centres(poses, pm.height)
    root = np.full((N, 3), np.nan)
    rotations = np.full((N, N_JOINTS, 4), np.nan)
    if pm.root_translation is not None:  # reference frame repeated, then the rest
        root[nb:] = np.concatenate([np.repeat(pm.root_translation[:1], nr, 0),
                                    pm.root_translation[1:]])
        rotations[nb:] = np.concatenate([np.repeat(pm.rotations[:1], nr, 0), pm.rotations[1:]])
    ranges = {"background": (0, nb), "reference": (nb, nb + nr),
              "transition": (nb + nr, nb + nr + nt), "motion": (nb + nr + nt, N)}
    return MotionTruth(motion=motion, joints=joints, parts=parts, root_translation=root,
                       rotations=rotations, height=float(pm.height), ranges=ranges,
                       fps=float(config.fps), source=pm.source)


class TakeRenderer:
    """Renders a take frame by frame (for long takes that should not sit in memory).

    ``truth``, ``ranges``, ``cameras`` are known up front except the per-view pixel counts
    (``visible``, ``centroid``, ``unoccluded``, ``occluded``, ``in_view``), which are filled
    in as each frame is rendered. ``render_take`` is this loop, keeping every frame.
    """

    def __init__(self, motion: str, seconds: float | None = None,
                 config: StudioConfig | None = None):
        self.motion = motion
        self.config = config = config or StudioConfig()
        mt = motion_truth(motion, seconds, config)
        self.source = mt.source
        self.height = mt.height
        self.n_background = nb = mt.ranges["background"][1]
        self.n_frames = N = len(mt)
        self.ranges = mt.ranges
        self.fps = mt.fps
        truth = self.truth = Truth.empty(N, mt.height)
        self.cameras = cams = studio_cameras(config)
        truth.joints[:] = mt.joints
        truth.parts[:] = mt.parts
        truth.root_translation[:] = mt.root_translation
        truth.rotations[:] = mt.rotations
        for s, cam in enumerate(cams):
            truth.parts_px[:, s] = cam.project(truth.parts)
            truth.joints_px[:, s] = cam.project(truth.joints)
        self.prims = performer_primitives(mt.joints[nb:], mt.height)

    def __len__(self) -> int:
        return self.n_frames

    def render(self, i: int, timing: Timing | None = None):
        """Frame ``i``: ``(left, right, labels (2, H, W))``; fills ``truth`` row i."""
        import time

        nb = self.n_background
        prims = None if i < nb else self.prims.frame(i - nb)
        imgs, labs, uns = render_views(prims, self.height, self.config, i, timing)
        if prims is not None:
            t0 = time.perf_counter()
            thr = float(self.config.occlusion_threshold)
            t = self.truth
            for s in (0, 1):
                vis, cen, un, occ, inv = _view_truth(labs[s], uns[s], thr)
                t.visible[i, s] = vis
                t.centroid[i, s] = cen
                t.unoccluded[i, s] = un
                t.occluded[i, s] = occ
                t.in_view[i, s] = inv
            if timing is not None:
                timing.truth += time.perf_counter() - t0
        return imgs[0], imgs[1], np.stack(labs)

    def pairs(self) -> Iterator[FramePair]:
        """Render and yield every frame pair in order (truth filled as they go)."""
        for i in range(self.n_frames):
            left, right, _ = self.render(i)
            yield FramePair(index=i, left=left, right=right, t_left=i / self.fps,
                            t_right=i / self.fps)

    def take(self, left, right, labels=None) -> Take:
        return Take(left=left, right=right, cameras=self.cameras, truth=self.truth,
                    ranges=self.ranges, fps=self.fps, motion=self.motion, config=self.config,
                    labels=labels, meta={"source": self.source})


def render_take(motion: str, seconds: float | None = None,
                config: StudioConfig | None = None, *, progress=None,
                timing: Timing | None = None) -> Take:
    """Render a stereo take of ``motion`` (see ``list_motions()``).

    ``seconds`` is the length of the motion part (None: the motion's natural length;
    procedural motions repeat, mocap clips play back and forth to fill a longer time).
    ``progress`` is an optional callable ``progress(n_done_increment)``.
    """
    tr = TakeRenderer(motion, seconds, config)
    config = tr.config
    N = tr.n_frames
    w, h = config.size
    left = np.empty((N, h, w, 3), np.uint8)
    right = np.empty((N, h, w, 3), np.uint8)
    labels = np.zeros((2, N, h, w), np.uint8) if config.keep_labels else None
    for i in range(N):
        left[i], right[i], labs = tr.render(i, timing)
        if labels is not None:
            labels[:, i] = labs
        if progress is not None:
            progress(1)
    return tr.take(left, right, labels)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))


def write_json(path: Path, data) -> None:
    Path(path).write_text(json.dumps(data, indent=1, default=_json_default))


def read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise TakeError(f"{path} is missing.", "Point at a take folder written by "
                        "'golem studio render' (it holds take.json, cameras.json, truth.npz)."
                        ) from None
    except json.JSONDecodeError as e:
        raise TakeError(f"{path} is not valid JSON ({e}).", "Re-render the take.") from e


# --- files ------------------------------------------------------------------------------------
# Codecs. FFV1 in .avi is lossless and OpenCV's bundled FFmpeg writes it and reads it back
# bit for bit (tested), so the truth stays exact for the decoded frames; its files are big
# (the sensor noise does not compress: ~0.4 MB per 640x480 frame). MJPG (quality 95) is the
# small, lossy alternative (about 1-2 grey levels of error, ~8x smaller).
CODECS: dict[str, tuple[str, str, bool]] = {  # name -> (fourcc, extension, lossless)
    "ffv1": ("FFV1", "avi", True),
    "mjpg": ("MJPG", "avi", False),
}
VIDEO_EXT = "avi"
VIDEO_FOURCC = "FFV1"


def write_video(path: Path, frames: np.ndarray, fps: float, codec: str = "ffv1") -> None:
    import cv2

    if codec not in CODECS:
        raise TakeError(f"unknown video codec {codec!r}.", f"Use one of {sorted(CODECS)}.")
    fourcc = CODECS[codec][0]
    n, h, w, _ = frames.shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), float(fps), (w, h))
    if codec == "mjpg":
        writer.set(cv2.VIDEOWRITER_PROP_QUALITY, 95)
    if not writer.isOpened():
        raise TakeError(f"cannot write the video {path} with codec {fourcc}.",
                        "Check that the folder is writable and that OpenCV has FFmpeg.")
    try:
        for f in frames:
            writer.write(np.ascontiguousarray(f))
    finally:
        writer.release()


def read_video(path: Path) -> np.ndarray:
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise TakeError(f"cannot open the video {path}.", "Re-render the take.")
    out = []
    try:
        while True:
            ok, f = cap.read()
            if not ok:
                break
            out.append(f)
    finally:
        cap.release()
    if not out:
        raise TakeError(f"the video {path} has no frames.", "Re-render the take.")
    return np.stack(out)


def take_metadata(take: Take, codec: str = "ffv1") -> dict:
    return {
        "format": "golem-studio-take", "version": 1, "motion": take.motion,
        "fps": take.fps, "frames": len(take), "size": list(take.config.size),
        "ranges": {k: list(v) for k, v in take.ranges.items()},
        "seed": take.config.seed, "height": take.truth.height,
        "colours": {k: list(v) for k, v in take.config.colours.items()},
        "codec": {"name": codec, "fourcc": CODECS[codec][0], "ext": CODECS[codec][1],
                  "lossless": CODECS[codec][2]},
        "source": take.meta.get("source", ""),
        "config": take.config.to_dict(),
        "truth_definitions": __doc__,
    }


def _prepare_dir(outdir, codec: str) -> Path:
    if codec not in CODECS:
        raise TakeError(f"unknown video codec {codec!r}.", f"Use one of {sorted(CODECS)}.")
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise TakeError(f"cannot create the output folder {out} ({e}).",
                        "Choose a writable folder with -o.") from e
    return out


class _VideoWriters:
    """Both sides' video writers (and optional PNG sequences), frame by frame."""

    def __init__(self, out: Path, size: tuple[int, int], fps: float, *, video: bool,
                 images: bool, codec: str):
        import cv2

        self.paths: dict[str, Path] = {}
        self.writers = []
        self.dirs = []
        self.n = 0
        fourcc, ext, _ = CODECS[codec]
        for side in ("left", "right"):
            if video:
                p = out / f"{side}.{ext}"
                w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*fourcc), float(fps), size)
                if codec == "mjpg":
                    w.set(cv2.VIDEOWRITER_PROP_QUALITY, 95)
                if not w.isOpened():
                    raise TakeError(f"cannot write the video {p} with codec {fourcc}.",
                                    "Check that the folder is writable and that OpenCV "
                                    "has FFmpeg.", side=side)
                self.writers.append(w)
                self.paths[side] = p
            if images:
                d = out / side
                d.mkdir(exist_ok=True)
                self.dirs.append(d)
                self.paths[f"{side}_images"] = d / "%06d.png"

    def write(self, left: np.ndarray, right: np.ndarray) -> None:
        import cv2

        for w, f in zip(self.writers, (left, right), strict=False):
            w.write(np.ascontiguousarray(f))
        for d, f in zip(self.dirs, (left, right), strict=False):
            cv2.imwrite(str(d / f"{self.n:06d}.png"), f)
        self.n += 1

    def close(self) -> None:
        for w in self.writers:
            w.release()


def _write_rest(take: Take, out: Path, codec: str, paths: dict) -> dict[str, Path]:
    """Everything but the frames: cameras, calibration points and frame, truth, take.json."""
    import cv2

    from .calib import calib_points_dict, render_calibration_frame

    cams = {"units": "m", "convention": "opencv: x_cam = R X + t, P = K [R|t]; world Z up",
            "left": take.cameras[0].to_dict(), "right": take.cameras[1].to_dict()}
    write_json(out / "cameras.json", cams)
    paths["cameras"] = out / "cameras.json"
    write_json(out / "calib_points.json", calib_points_dict(take.cameras))
    paths["calib_points"] = out / "calib_points.json"
    cl, cr, _ = render_calibration_frame(take.config)
    (out / "calibration").mkdir(exist_ok=True)
    cv2.imwrite(str(out / "calibration" / "left.png"), cl)
    cv2.imwrite(str(out / "calibration" / "right.png"), cr)
    paths["calibration_left"] = out / "calibration" / "left.png"
    paths["calibration_right"] = out / "calibration" / "right.png"
    arrays = take.truth.arrays()
    if take.labels is not None:
        arrays["labels_left"] = take.labels[0]
        arrays["labels_right"] = take.labels[1]
    np.savez_compressed(out / "truth.npz", **arrays)
    paths["truth"] = out / "truth.npz"
    meta = take_metadata(take, codec)
    meta["frames"] = int(len(take.truth.parts))
    write_json(out / "take.json", meta)
    paths["take"] = out / "take.json"
    return paths


def write_take(take: Take, outdir, *, video: bool = True, images: bool = False,
               progress=None, codec: str = "ffv1") -> dict[str, Path]:
    """Write a take to ``outdir``; returns the written paths by name.

    ``left.avi``/``right.avi`` (``codec``: "ffv1" lossless, or "mjpg"), optionally
    ``left/000000.png`` sequences, ``cameras.json``, ``calib_points.json`` (+
    ``calibration/left.png``, ``right.png``: the markers rendered in the empty room),
    ``truth.npz`` (``Truth`` arrays, plus the label maps ``labels_left``/``labels_right``
    when the take has them) and ``take.json``.
    """
    out = _prepare_dir(outdir, codec)
    w, h = take.config.size
    vw = _VideoWriters(out, (w, h), take.fps, video=video, images=images, codec=codec)
    try:
        for i in range(len(take)):
            vw.write(take.left[i], take.right[i])
            if progress is not None:
                progress(2)
    finally:
        vw.close()
    return _write_rest(take, out, codec, dict(vw.paths))


def render_and_write_take(motion: str, outdir, seconds: float | None = None,
                          config: StudioConfig | None = None, *, images: bool = False,
                          codec: str = "ffv1", progress=None) -> tuple[Take, dict[str, Path]]:
    """Render a take straight to files, one frame pair at a time, so long takes need no
    memory for their frames. Returns a ``Take`` whose ``left``/``right`` are empty (the
    frames are in the videos) and the paths. Label maps are kept only if
    ``config.keep_labels``."""
    tr = TakeRenderer(motion, seconds, config)
    out = _prepare_dir(outdir, codec)
    w, h = tr.config.size
    vw = _VideoWriters(out, (w, h), tr.fps, video=True, images=images, codec=codec)
    labels = (np.zeros((2, tr.n_frames, h, w), np.uint8) if tr.config.keep_labels else None)
    try:
        for i in range(tr.n_frames):
            left, right, labs = tr.render(i)
            vw.write(left, right)
            if labels is not None:
                labels[:, i] = labs
            if progress is not None:
                progress(1)
    finally:
        vw.close()
    empty = np.zeros((0, h, w, 3), np.uint8)
    take = tr.take(empty, empty, labels)
    return take, _write_rest(take, out, codec, dict(vw.paths))


def load_take(path, *, frames: bool = True) -> Take:
    """Read a take written by ``write_take`` (frames decoded with OpenCV unless
    ``frames=False``, in which case ``left``/``right`` are empty arrays)."""
    d = Path(path)
    if not d.is_dir():
        raise TakeError(f"{d} is not a folder.", "Point at a take folder written by "
                        "'golem studio render'.")
    meta = read_json(d / "take.json")
    camd = read_json(d / "cameras.json")
    cams = (Camera.from_dict(camd["left"]), Camera.from_dict(camd["right"]))
    try:
        z = np.load(d / "truth.npz")
    except FileNotFoundError:
        raise TakeError(f"{d / 'truth.npz'} is missing.", "Re-render the take.") from None
    truth = Truth.from_arrays(z)
    labels = None
    if "labels_left" in z.files:
        labels = np.stack([z["labels_left"], z["labels_right"]])
    config = StudioConfig.from_dict(meta.get("config", {}))
    w, h = meta["size"]
    if frames:
        ext = meta.get("codec", {}).get("ext", VIDEO_EXT)
        left = read_video(d / f"left.{ext}")
        right = read_video(d / f"right.{ext}")
        if len(left) != meta["frames"] or len(right) != meta["frames"]:
            raise TakeError(f"{d}: the videos hold {len(left)}/{len(right)} frames, "
                            f"take.json says {meta['frames']}.", "Re-render the take.")
    else:
        left = right = np.zeros((0, h, w, 3), np.uint8)
    return Take(left=left, right=right, cameras=cams, truth=truth,
                ranges={k: tuple(v) for k, v in meta["ranges"].items()}, fps=meta["fps"],
                motion=meta["motion"], config=config, labels=labels,
                meta={"source": meta.get("source", ""), "path": str(d)})


SAMPLE_MOTION = "demo"
SAMPLE_SECONDS = 6.0


def render_sample_take(outdir, *, size: tuple[int, int] = (640, 480), progress=None
                       ) -> dict[str, Path]:
    """Render and write the deterministic sample take (``demo``, 640x480, seed 0) that
    ``make demo`` uses; returns ``write_take``'s paths."""
    config = StudioConfig(size=size, seed=0)
    return render_and_write_take(SAMPLE_MOTION, outdir, SAMPLE_SECONDS, config,
                                 progress=progress)[1]
