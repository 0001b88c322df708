"""Synthetic stereo studio: renders stereo takes with exact ground truth. Pure (numpy/OpenCV).

Public API (the definitions are in each module's docstring):

* ``StudioConfig`` (``config``): size, fps, seed, noise, right-camera gain and cast, colours,
  frame counts of the background / reference / transition parts, performer height, ...
* ``studio_cameras(config) -> (left, right)``: ``tracking.camera.Camera``, left at -X.
* ``list_motions() -> {name: description}`` (``mocap``: procedural + CMU clips, the clips
  retarget onto the standard performer scaled to the subject's height).
* ``render_take(motion, seconds=None, config=None) -> Take`` (``take``): ``Take.left``/
  ``right`` (N, H, W, 3) uint8 BGR, ``cameras``, ``truth`` (``Truth``), ``ranges``, ``fps``,
  ``motion``, ``config``, ``labels`` (2, N, H, W) per-pixel ``LABELS`` codes, ``pairs()``.
* ``motion_truth(motion, seconds=None, config=None) -> MotionTruth`` (``take``): the truth
  that needs no pixels (joints, parts, root translation, rotations, height, ranges, fps),
  over the same frames as ``render_take``'s, without rendering; ``.performer()`` drops the
  empty background frames.
* ``write_take(take, outdir, *, video=True, images=False, codec="ffv1")``; for long takes
  ``render_and_write_take(motion, outdir, seconds, config)`` and ``TakeRenderer`` (frame by
  frame, nothing kept in memory);
  ``load_take(dir, frames=True)``, ``render_sample_take(outdir)``.
* Calibration (``calib``): ``calibration_points()``, ``render_calibration_frame(config)``,
  ``render_board_views(config, board=(9, 6), square=0.12, n_views=16)``.
"""

from .body import LABELS
from .calib import calibration_points, render_board_views, render_calibration_frame
from .config import DEFAULT_COLOURS, StudioConfig, studio_cameras
from .mocap import MotionError, list_motions
from .take import (
    MotionTruth,
    Take,
    TakeRenderer,
    Truth,
    load_take,
    motion_truth,
    render_and_write_take,
    render_sample_take,
    render_take,
    write_take,
)

__all__ = [
    "DEFAULT_COLOURS",
    "LABELS",
    "MotionError",
    "MotionTruth",
    "StudioConfig",
    "Take",
    "TakeRenderer",
    "Truth",
    "calibration_points",
    "list_motions",
    "load_take",
    "motion_truth",
    "render_and_write_take",
    "render_board_views",
    "render_calibration_frame",
    "render_sample_take",
    "render_take",
    "studio_cameras",
    "write_take",
]
