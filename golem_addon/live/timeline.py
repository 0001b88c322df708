"""A recorded take's frames on the scene's timeline. Pure (numpy).

The live worker records one pose per processed frame pair, stamped with its capture time.
Cameras drop frames and the tracker may skip some under load, so the take is resampled onto
a regular timeline at the take's frame rate: frame k shows the pose captured nearest to
``t0 + k / fps``. Frames with no pose (nothing solved yet) hold the previous solved pose
(the first solved pose before it).

The capture clock is not trusted blindly: a gap longer than ``MAX_GAP`` seconds (a laptop
that slept, a damaged journal) holds the pose for ``MAX_GAP`` only, and a clock that steps
back (or a timestamp that is not a number) counts as one usual frame interval, so that a
bad timestamp can neither blow a take up to millions of frames nor fold it onto one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

MAX_GAP = 1.0  # s: a longer gap between two captures holds the pose this long


def _trusted(t: np.ndarray, fps: float) -> np.ndarray:
    """The capture times with gaps above ``MAX_GAP`` shortened to it, and steps back or
    non-finite steps replaced by the median interval (1 / fps when there is none)."""
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if t.size < 2:
        return np.where(np.isfinite(t), t, 0.0)
    dt = np.diff(t)
    good = np.isfinite(dt) & (dt >= 0)
    usual = float(np.median(dt[good])) if good.any() else 1.0 / fps
    dt = np.minimum(np.where(good, dt, usual), MAX_GAP)
    t0 = t[0] if np.isfinite(t[0]) else 0.0
    return t0 + np.concatenate(([0.0], np.cumsum(dt)))


def resample_indices(timestamps: Sequence[float], fps: float) -> np.ndarray:
    """Index of the sample nearest to each regular frame time ``t0 + k / fps``."""
    t = _trusted(np.asarray(timestamps, dtype=np.float64), fps)
    if t.size == 0:
        return np.zeros(0, dtype=np.int64)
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
