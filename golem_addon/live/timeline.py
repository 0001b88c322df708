"""A recorded take's frames on the scene's timeline. Pure (numpy).

The live worker records one pose per processed frame pair, stamped with its capture time.
Cameras drop frames and the tracker may skip some under load, so the take is resampled onto
a regular timeline at the take's frame rate: frame k shows the pose captured nearest to
``t0 + k / fps``. Frames with no pose (nothing solved yet) hold the previous solved pose
(the first solved pose before it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def resample_indices(timestamps: Sequence[float], fps: float) -> np.ndarray:
    """Index of the sample nearest to each regular frame time ``t0 + k / fps``."""
    t = np.asarray(timestamps, dtype=np.float64)
    if t.size == 0:
        return np.zeros(0, dtype=np.int64)
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    t = np.maximum.accumulate(t)  # guard against a clock that stepped back
    n = int(np.floor((t[-1] - t[0]) * fps + 0.5)) + 1
    grid = t[0] + np.arange(n) / fps
    right = np.clip(np.searchsorted(t, grid), 1, len(t) - 1) if len(t) > 1 else np.zeros(
        n, dtype=np.int64)
    if len(t) == 1:
        return right
    left = right - 1
    choose_left = (grid - t[left]) <= (t[right] - grid)
    return np.where(choose_left, left, right)


def fill_missing(items: Sequence) -> list:
    """``items`` with each None replaced by the previous non-None (the first one before it).

    Empty when every item is None.
    """
    valid = [i for i, x in enumerate(items) if x is not None]
    if not valid:
        return []
    out, last = [], items[valid[0]]
    for x in items:
        if x is not None:
            last = x
        out.append(last)
    return out


def take_frames(poses: Sequence, timestamps: Sequence[float], fps: float) -> list:
    """The poses to bake, one per regular frame at ``fps`` (see the module docstring)."""
    filled = fill_missing(poses)
    if not filled:
        return []
    return [filled[i] for i in resample_indices(timestamps, fps)]
