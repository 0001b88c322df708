"""One-Euro smoothing of the tracked 3D points before IK. Pure (numpy), vectorised.

The One-Euro filter (Casiez, Roussel and Vogel, CHI 2012) is a first-order low-pass filter
whose cut-off frequency rises with the signal's speed: slow movements are smoothed hard
(little jitter), fast ones lightly (little lag)::

    alpha(fc, dt) = 1 / (1 + 1 / (2 pi fc dt))
    dx_hat = lowpass(dx / dt, alpha(d_cutoff, dt))        # smoothed velocity
    fc     = min_cutoff + beta * |dx_hat|                 # adaptive cut-off
    x_hat  = lowpass(x, alpha(fc, dt))

Here each part is a 3D point and the speed ``|dx_hat|`` is the norm of its velocity vector
(metres per second), so all three coordinates of a part share one cut-off and the filter
does not depend on the world axes. All parts are filtered at once (arrays ``(..., D)``).

* ``min_cutoff`` (Hz) sets the smoothing when the part is still (lower: less jitter, more
  lag); ``beta`` (s/m) how fast the cut-off opens with speed (higher: less lag when moving);
  ``d_cutoff`` (Hz) smooths the speed estimate (Casiez et al.'s 1 Hz).
  The defaults (1 Hz, 4 s/m) were chosen with ``bench/bench_body.py`` (smoothing table) on
  studio takes at 30 fps with 1.5 cm of Gaussian noise: they halve the noise of still parts
  and the jitter (RMS acceleration) of moving ones with a lag of 9-17 ms, and give the IK's
  joints within 0.1 cm of the best setting tried; lower ``beta`` smooths more but lags
  20-35 ms.
* Gaps: a NaN row (a lost part) gives NaN out and leaves that part's state untouched; when
  it comes back after more than ``max_gap`` seconds its filter restarts from the new value,
  otherwise it continues across the gap (the time step spans the gap).
* Timestamps may be irregular; a repeated or earlier timestamp returns the last output.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..tracking.types import BodyPoints

DEFAULT_MIN_CUTOFF = 1.0  # Hz
DEFAULT_BETA = 4.0  # s/m
DEFAULT_D_CUTOFF = 1.0  # Hz
DEFAULT_MAX_GAP = 0.5  # s


def _alpha(cutoff, dt: float):
    """Smoothing factor of a first-order low-pass of cut-off ``cutoff`` Hz over ``dt`` s."""
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff * dt))


@dataclass(frozen=True)
class OneEuroParams:
    min_cutoff: float = DEFAULT_MIN_CUTOFF
    beta: float = DEFAULT_BETA
    d_cutoff: float = DEFAULT_D_CUTOFF
    max_gap: float = DEFAULT_MAX_GAP

    def __post_init__(self):
        if not (self.min_cutoff > 0 and self.d_cutoff > 0 and self.beta >= 0
                and self.max_gap > 0):
            raise ValueError(f"One-Euro parameters must be positive (beta >= 0): {self}")


class OneEuroFilter:
    """A One-Euro filter over rows of vectors: ``filter(x, t)`` with ``x`` of shape (N, D).

    Each of the N rows (a part) has its own state; a row containing NaN is a gap.
    """

    def __init__(self, params: OneEuroParams | None = None, **overrides):
        self.params = replace(params or OneEuroParams(), **overrides)
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None  # last filtered value per row (NaN: no state)
        self._dx: np.ndarray | None = None  # last filtered velocity per row
        self._t: np.ndarray | None = None  # time of each row's last update
        self._t_last: float | None = None  # time of the last call
        self._out: np.ndarray | None = None
        self._synced = False  # every row was updated at the last call

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray:
        return self.filter(x, t)

    def filter(self, x: np.ndarray, t: float) -> np.ndarray:
        """Filtered copy of ``x`` (N, D) observed at time ``t`` seconds."""
        x = np.asarray(x, dtype=np.float64)
        if self._x is None or self._x.shape != x.shape:
            self._x = np.full(x.shape, np.nan)
            self._dx = np.zeros(x.shape)
            self._t = np.full(x.shape[:-1], -np.inf)
        elif self._t_last is not None and t <= self._t_last:
            return self._out.copy()
        p = self.params
        seen = ~np.isnan(x).any(axis=-1)
        if self._synced and seen.all() and 0.0 < t - self._t_last <= p.max_gap:
            # Every row seen now and at the last call (the live common case): one time step.
            d = t - self._t_last
            dx = self._dx + _alpha(p.d_cutoff, d) * ((x - self._x) / d - self._dx)
            speed = np.sqrt(np.einsum("...i,...i->...", dx, dx))[..., None]
            a = 1.0 / (1.0 + 1.0 / ((2.0 * math.pi * d) * (p.min_cutoff + p.beta * speed)))
            self._x = self._x + a * (x - self._x)
            self._dx = dx
            self._t[...] = t
            self._t_last = t
            self._out = self._x
            return self._x.copy()
        dt = t - self._t  # per row: time since that row's last update (inf: never)
        restart = (seen & ((dt > p.max_gap) | np.isnan(self._x[..., 0])))[..., None]
        update = seen[..., None] & ~restart
        d = np.where(update, dt[..., None], 1.0)
        dx = self._dx + _alpha(p.d_cutoff, d) * ((x - self._x) / d - self._dx)
        cutoff = p.min_cutoff + p.beta * np.sqrt(np.sum(dx * dx, axis=-1, keepdims=True))
        new = self._x + _alpha(cutoff, d) * (x - self._x)
        self._x = np.where(update, new, np.where(restart, x, self._x))
        self._dx = np.where(update, dx, np.where(restart, 0.0, self._dx))
        self._t = np.where(seen, t, self._t)
        self._t_last = t
        self._synced = bool(seen.all())
        self._out = np.where(update | restart, self._x, np.nan)
        return self._out.copy()


class PointSmoother:
    """One-Euro smoothing of ``BodyPoints`` (the five parts), for live use and for takes."""

    def __init__(self, params: OneEuroParams | None = None, **overrides):
        self.filter = OneEuroFilter(params, **overrides)

    @property
    def params(self) -> OneEuroParams:
        return self.filter.params

    def reset(self) -> None:
        self.filter.reset()

    def __call__(self, points: BodyPoints) -> BodyPoints:
        """Smoothed copy of ``points`` (states and residuals unchanged, lost parts NaN)."""
        pos = self.filter.filter(points.positions, float(points.timestamp))
        return BodyPoints(index=points.index, timestamp=points.timestamp, positions=pos,
                          states=points.states.copy(), residuals=points.residuals.copy())

    def smooth_take(self, points: Sequence[BodyPoints]) -> list[BodyPoints]:
        self.reset()
        return [self(p) for p in points]


def smooth_positions(positions: np.ndarray, timestamps: np.ndarray,
                     params: OneEuroParams | None = None, **overrides) -> np.ndarray:
    """One-Euro filter a whole array (T, N, D) of positions at ``timestamps`` (T,)."""
    positions = np.asarray(positions, dtype=np.float64)
    f = OneEuroFilter(params, **overrides)
    out = np.empty_like(positions)
    for i, t in enumerate(np.asarray(timestamps, dtype=np.float64)):
        out[i] = f.filter(positions[i], float(t))
    return out
