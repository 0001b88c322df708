"""The performer's height, measured in the reference pose from the tracked head and feet.

Pure (numpy). The tracked parts are not the skull's vertex and the soles: they are the
centres that ``skeleton.part_centres`` defines. For the upright rest pose of a performer of
height H those sit at fixed fractions of H (every skeleton length scales with H):

* head centre: ``HEAD_CENTRE_HEIGHT * H`` above the floor, i.e. the vertex is
  ``HEAD_TOP_ABOVE_CENTRE * H`` (about 0.065 H, 11 cm for 1.75 m) above the head centre;
* foot centre: ``FOOT_CENTRE_HEIGHT * H`` above the floor (about 0.024 H, 4 cm).

So one upright frame gives ``H = (z_head - z_feet) / (HEAD_CENTRE_HEIGHT - FOOT_CENTRE_HEIGHT)``
with ``z_feet`` the mean of the two foot centres. The difference does not depend on where
the calibrated floor is (a floor a few centimetres off does not bias it). Over the reference
frames the median is taken, after dropping frames where a part is not tracked this frame or
the performer is not upright (feet more than ``MAX_FEET_STEP`` apart in height, head more
than ``MAX_HEAD_OFFSET`` from above the feet), and outliers beyond 3 median absolute
deviations. When one foot is never measured (hidden or lost throughout the reference
frames), the head and the other foot give the same difference (``one_foot_heights``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import LearningError
from ..tracking.types import FEET, HEAD, BodyPoints, PartState
from .skeleton import part_centres, skeleton_for_height


def _rest_fractions() -> tuple[float, float]:
    s = skeleton_for_height(1.0)
    c = part_centres(s.rest, s.height)
    return float(c[HEAD, 2]), float(np.mean(c[list(FEET), 2]))


HEAD_CENTRE_HEIGHT, FOOT_CENTRE_HEIGHT = _rest_fractions()  # fractions of H, rest pose
HEAD_TOP_ABOVE_CENTRE = 1.0 - HEAD_CENTRE_HEIGHT  # vertex above the head centre, x H
HEIGHT_RANGE = (1.0, 2.3)  # metres: outside this the measurement is not believed
MAX_FEET_STEP = 0.08  # m: a foot lifted more than this above the other: not standing
MAX_HEAD_OFFSET = 0.25  # m: head horizontally this far from above the feet: not upright
MIN_FRAMES = 3


@dataclass(frozen=True)
class HeightMeasurement:
    height: float  # metres, vertex to floor
    spread: float  # metres, median absolute deviation of the per-frame heights
    frames: int  # frames used
    method: str = "head and both feet"  # or "head and one foot" (the other never measured)


def frame_heights(positions: np.ndarray, states: np.ndarray | None = None) -> np.ndarray:
    """Per-frame height estimates (T,) from positions (T, 5, 3); NaN where unusable."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 5, 3)
    head, feet = p[:, HEAD], p[:, list(FEET)]
    foot_z = feet[:, :, 2].mean(axis=1)
    h = (head[:, 2] - foot_z) / (HEAD_CENTRE_HEIGHT - FOOT_CENTRE_HEIGHT)
    ok = np.abs(feet[:, 0, 2] - feet[:, 1, 2]) <= MAX_FEET_STEP
    ok &= np.linalg.norm(head[:, :2] - feet[:, :, :2].mean(axis=1), axis=1) <= MAX_HEAD_OFFSET
    if states is not None:
        st = np.asarray(states).reshape(-1, 5)
        ok &= np.all(st[:, [HEAD, *FEET]] == PartState.TRACKED, axis=1)
    return np.where(ok, h, np.nan)


def one_foot_heights(positions: np.ndarray, states: np.ndarray | None = None) -> np.ndarray:
    """Per-frame height estimates (T,) from the head and the one foot measured (the other
    not measured this frame: lost, hidden, merged); NaN elsewhere. Standing in the
    reference pose both feet are on the floor, so one gives the same difference."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 5, 3)
    feet = p[:, list(FEET)]
    seen = np.isfinite(feet).all(axis=2)
    if states is not None:
        st = np.asarray(states).reshape(-1, 5)
        seen &= st[:, list(FEET)] == PartState.TRACKED
        head_ok = st[:, HEAD] == PartState.TRACKED
    else:
        head_ok = np.ones(len(p), dtype=bool)
    one = seen.sum(axis=1) == 1
    foot = np.where(seen[:, :1], feet[:, 0], feet[:, 1])  # the measured one
    head = p[:, HEAD]
    h = (head[:, 2] - foot[:, 2]) / (HEAD_CENTRE_HEIGHT - FOOT_CENTRE_HEIGHT)
    ok = one & head_ok & (np.linalg.norm(head[:, :2] - foot[:, :2], axis=1) <= MAX_HEAD_OFFSET)
    return np.where(ok, h, np.nan)


def measure_height(points: Sequence[BodyPoints] | np.ndarray,
                   states: np.ndarray | None = None) -> HeightMeasurement:
    """The performer's height from reference-pose frames (BodyPoints or positions (T, 5, 3)).

    Raises ``LearningError`` when too few frames show the performer standing with head and
    both feet tracked, or when the result is not a plausible human height.
    """
    if isinstance(points, np.ndarray):
        positions = points
    else:
        positions = np.array([p.positions for p in points]).reshape(-1, 5, 3)
        states = np.array([p.states for p in points]).reshape(-1, 5)
    h = frame_heights(positions, states)
    h = h[np.isfinite(h)]
    method = "head and both feet"
    if h.size < MIN_FRAMES:  # a foot hidden or lost throughout: the other one will do
        h1 = one_foot_heights(positions, states)
        if np.isfinite(h1).sum() >= MIN_FRAMES:
            h, method = h1[np.isfinite(h1)], "head and one foot"
    fix = ("stand still and upright in the reference pose, facing the cameras, with head and "
           "both feet visible to both cameras, then measure again.")
    if h.size < MIN_FRAMES:
        raise LearningError(
            f"cannot measure the performer's height: only {h.size} reference frame(s) show "
            f"the head and both feet tracked with the performer standing (need {MIN_FRAMES}).",
            fix)
    med = float(np.median(h))
    mad = float(np.median(np.abs(h - med)))
    keep = np.abs(h - med) <= 3.0 * max(mad, 0.005)
    med = float(np.median(h[keep]))
    lo, hi = HEIGHT_RANGE
    if not lo <= med <= hi:
        raise LearningError(
            f"the measured performer height {med:.2f} m is outside {lo:.1f}-{hi:.1f} m, so "
            "the head or feet were probably mislabelled or the calibration's scale is wrong.",
            "check the calibration (its square size), then " + fix)
    return HeightMeasurement(height=med, spread=float(np.median(np.abs(h[keep] - med))),
                             frames=int(keep.sum()), method=method)
