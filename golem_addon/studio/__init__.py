"""Synthetic stereo studio: renders stereo takes with exact ground truth. Pure (numpy/OpenCV).

The public API (see each module's docstring for the definitions):

* ``StudioConfig`` and ``studio_cameras(config)`` (``config``),
* ``render_take(motion, seconds, config) -> Take`` with ``Take.truth`` (``take``),
* ``list_motions()`` (``mocap``),
* ``body.LABELS``: the label codes of ``Take.labels``.
"""

from .body import LABELS
from .calib import calibration_points, render_board_views, render_calibration_frame
from .config import DEFAULT_COLOURS, StudioConfig, studio_cameras
from .mocap import MotionError, list_motions
from .take import Take, Truth, load_take, render_sample_take, render_take, write_take

__all__ = [
    "DEFAULT_COLOURS",
    "LABELS",
    "MotionError",
    "StudioConfig",
    "Take",
    "Truth",
    "calibration_points",
    "list_motions",
    "load_take",
    "render_board_views",
    "render_calibration_frame",
    "render_sample_take",
    "render_take",
    "studio_cameras",
    "write_take",
]
