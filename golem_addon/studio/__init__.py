"""Synthetic stereo studio: renders stereo takes with exact ground truth. Pure (numpy/OpenCV).

The public API (see each module's docstring for the definitions):

* ``StudioConfig`` and ``studio_cameras(config)`` (``config``),
* ``render_take(motion, seconds, config) -> Take`` with ``Take.truth`` (``take``),
* ``list_motions()`` (``mocap``),
* ``body.LABELS``: the label codes of ``Take.labels``.
"""

from .body import LABELS
from .config import DEFAULT_COLOURS, StudioConfig, studio_cameras
from .mocap import MotionError, list_motions
from .take import Take, Truth, render_take

__all__ = [
    "DEFAULT_COLOURS",
    "LABELS",
    "MotionError",
    "StudioConfig",
    "Take",
    "Truth",
    "list_motions",
    "render_take",
    "studio_cameras",
]
