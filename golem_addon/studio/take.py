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
* ``root_translation`` (N, 3), ``rotations`` (N, 18, 4): the exact ``types.Pose`` of
  procedural takes (NaN for background frames and for mocap takes).
* ``height``: the performer's height, m.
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
from .body import performer_primitives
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
        return len(self.left)

    @property
    def n_frames(self) -> int:
        return len(self.left)

    @property
    def height(self) -> float:
        return self.truth.height

    def timestamp(self, index: int) -> float:
        return index / self.fps

    def pairs(self, start: int = 0, stop: int | None = None) -> Iterator[FramePair]:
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
            config.diffuse, tuple(config.light_dir))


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


def render_views(joints: np.ndarray | None, height: float, config: StudioConfig,
                 frame: int, timing: Timing | None = None):
    """Render one stereo frame of performer joints (18, 3) (None: empty room).

    Returns ``(images (2, H, W, 3), labels (2, H, W), unoccluded (2, n_labels))``.
    """
    import time

    rends = renderers(config)
    bank = noise_bank(config)
    t0 = time.perf_counter()
    out_img, out_lab, out_unocc = [], [], []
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


def render_take(motion: str, seconds: float | None = None,
                config: StudioConfig | None = None, *, progress=None,
                timing: Timing | None = None) -> Take:
    """Render a stereo take of ``motion`` (see ``list_motions()``).

    ``seconds`` is the length of the motion part (None: the motion's natural length;
    procedural motions repeat, mocap clips play back and forth to fill a longer time).
    ``progress`` is an optional callable ``progress(n_done_increment)``.
    """
    import time

    from .mocap import resolve_motion

    config = config or StudioConfig()
    pm = resolve_motion(motion, config, seconds)
    nb, nr = int(config.background_frames), int(config.reference_frames)
    nt = len(pm.transition)
    poses = np.concatenate([np.repeat(pm.reference[None], nr, 0), pm.transition, pm.motion])
    N = nb + len(poses)
    ranges = {"background": (0, nb), "reference": (nb, nb + nr),
              "transition": (nb + nr, nb + nr + nt), "motion": (nb + nr + nt, N)}
    w, h = config.size
    left = np.empty((N, h, w, 3), np.uint8)
    right = np.empty((N, h, w, 3), np.uint8)
    labels = np.zeros((2, N, h, w), np.uint8) if config.keep_labels else None
    truth = Truth.empty(N, pm.height)
    cams = studio_cameras(config)
    joints_all = np.full((N, N_JOINTS, 3), np.nan)
    joints_all[nb:] = poses
    truth.joints[:] = joints_all
    truth.parts[nb:] = part_centres(poses, pm.height)
    for s, cam in enumerate(cams):
        truth.parts_px[:, s] = cam.project(truth.parts)
        truth.joints_px[:, s] = cam.project(truth.joints)
    if pm.root_translation is not None:  # reference frame repeated, then the rest
        truth.root_translation[nb:] = np.concatenate(
            [np.repeat(pm.root_translation[:1], nr, 0), pm.root_translation[1:]])
        truth.rotations[nb:] = np.concatenate(
            [np.repeat(pm.rotations[:1], nr, 0), pm.rotations[1:]])
    thr = float(config.occlusion_threshold)
    for i in range(N):
        jts = None if i < nb else joints_all[i]
        imgs, labs, uns = render_views(jts, pm.height, config, i, timing)
        left[i], right[i] = imgs
        if labels is not None:
            labels[0, i], labels[1, i] = labs
        if jts is not None:
            t0 = time.perf_counter()
            for s in (0, 1):
                vis, cen, un, occ, inv = _view_truth(labs[s], uns[s], thr)
                truth.visible[i, s] = vis
                truth.centroid[i, s] = cen
                truth.unoccluded[i, s] = un
                truth.occluded[i, s] = occ
                truth.in_view[i, s] = inv
            if timing is not None:
                timing.truth += time.perf_counter() - t0
        if progress is not None:
            progress(1)
    return Take(left=left, right=right, cameras=cams, truth=truth, ranges=ranges,
                fps=float(config.fps), motion=motion, config=config, labels=labels,
                meta={"source": pm.source})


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
