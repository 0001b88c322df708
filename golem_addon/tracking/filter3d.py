"""3D filtering of the five parts and the body-plausibility model (pure: numpy).

* ``PartFilter``: a constant-velocity Kalman filter per part and per world axis (5 x 3
  independent two-state filters, all updated with a few vectorised array operations). It
  smooths the triangulated points, predicts through short gaps (with a velocity that decays
  while nothing is measured, so a long prediction stops instead of flying away) and marks a
  part ``lost`` after ``max_gap`` seconds without any measurement.
* ``BodyModel``: the anthropometric plausibility checks of the paper's second recovery
  system (section 3.1): a hand farther from the shoulders than an arm's length, a foot
  farther from the hips than a leg's length or above the hips, a left foot on the
  performer's right. The trunk is placed from the head with the proportions of
  ``golem_addon.body.skeleton`` (performer height H).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.skeleton import part_centres, skeleton_for_height
from .types import HEAD, L_FOOT, L_HAND, N_PARTS


@dataclass(frozen=True)
class FilterConfig:
    accel_sigma: float = 12.0  # white-noise acceleration, m/s^2 (limbs are fast)
    accel_sigma_head: float = 8.0  # the head moves with the trunk
    init_speed_sigma: float = 1.0  # m/s, velocity uncertainty of a new track
    velocity_decay: float = 4.0  # 1/s: predicted velocity decays as exp(-decay * gap) ...
    decay_after: float = 0.15  # s: ... once the part has been unmeasured this long
    max_gap: float = 0.5  # s without any measurement before a part is lost
    dt_default: float = 1.0 / 30.0  # s, when timestamps do not advance


class PartFilter:
    """Constant-velocity Kalman filter for the five parts, per axis, vectorised.

    State per part and axis: position ``x`` and velocity ``v`` with covariance entries
    ``pxx``, ``pxv``, ``pvv`` (all arrays (5, 3)). ``gap`` is the time since the last
    measurement of each part, s.
    """

    def __init__(self, config: FilterConfig | None = None):
        self.config = config or FilterConfig()
        q = np.full(N_PARTS, self.config.accel_sigma)
        q[HEAD] = self.config.accel_sigma_head
        self._q2 = (q**2)[:, None]
        self.reset()

    def reset(self) -> None:
        z = np.zeros((N_PARTS, 3))
        self.x, self.v = np.full((N_PARTS, 3), np.nan), z.copy()
        self.pxx, self.pxv, self.pvv = z.copy(), z.copy(), z.copy()
        self.alive = np.zeros(N_PARTS, dtype=bool)
        self.gap = np.zeros(N_PARTS)
        self.t: float | None = None

    def step_dt(self, t: float) -> float:
        dt = self.config.dt_default if self.t is None else t - self.t
        if not (dt > 0) or dt > 1.0:
            dt = self.config.dt_default
        self.t = t
        return dt

    def predict(self, dt: float) -> None:
        """Advance the state by dt seconds (in place)."""
        coast = self.gap > self.config.decay_after  # a long gap: let the velocity die out
        if coast.any():
            self.v = np.where(coast[:, None], self.v * np.exp(-self.config.velocity_decay * dt),
                              self.v)
        self.x = self.x + self.v * dt
        q2 = self._q2
        dt2 = dt * dt
        pxx = self.pxx + 2 * dt * self.pxv + dt2 * self.pvv + q2 * (dt2 * dt2 / 4)
        pxv = self.pxv + dt * self.pvv + q2 * (dt2 * dt / 2)
        self.pvv = self.pvv + q2 * dt2
        self.pxx, self.pxv = pxx, pxv
        self.gap = self.gap + dt

    def innovation_var(self, sigma) -> np.ndarray:
        """Variance (5, 3) of a measurement with std ``sigma`` (5,) against the prediction."""
        return self.pxx + np.asarray(sigma)[:, None] ** 2

    def update(self, z: np.ndarray, sigma: np.ndarray, mask: np.ndarray) -> None:
        """Fuse position measurements z (5, 3) with std ``sigma`` (5,) m where ``mask``."""
        if not mask.any():
            return
        r2 = (sigma**2)[:, None]
        new = mask & ~self.alive
        if new.any():  # start new tracks at the measurement
            self.x[new] = z[new]
            self.v[new] = 0.0
            self.pxx[new] = r2[new]
            self.pxv[new] = 0.0
            self.pvv[new] = self.config.init_speed_sigma**2
            self.alive[new] = True
        old = mask & ~new
        if old.any():
            s = self.pxx + r2
            kx, kv = self.pxx / s, self.pxv / s
            y = np.where(old[:, None], z - self.x, 0.0)
            k = old[:, None]
            self.x = self.x + kx * y
            self.v = self.v + kv * y
            pxx = np.where(k, (1 - kx) * self.pxx, self.pxx)
            pxv = np.where(k, (1 - kx) * self.pxv, self.pxv)
            pvv = np.where(k, self.pvv - kv * self.pxv, self.pvv)
            self.pxx, self.pxv, self.pvv = pxx, pxv, pvv
        self.gap[mask] = 0.0

    def expire(self) -> np.ndarray:
        """Drop the tracks unmeasured for longer than ``max_gap``; returns the lost mask."""
        lost = ~self.alive | (self.gap > self.config.max_gap)
        drop = lost & self.alive
        if drop.any():
            self.alive[drop] = False
            self.x[drop] = np.nan
            self.v[drop] = 0.0
        return lost

    def swap(self, i: int, j: int) -> None:
        """Exchange the tracks of parts i and j (a 3D relabelling)."""
        for name in ("x", "v", "pxx", "pxv", "pvv", "alive", "gap"):
            a = getattr(self, name)
            a[[i, j]] = a[[j, i]]


# --- body plausibility -------------------------------------------------------------------
@dataclass(frozen=True)
class BodyDims:
    """Rest proportions of a performer of height H, measured on the LOA1 skeleton."""

    height: float
    head_z: float  # head part centre above the floor, standing
    head_to_shoulders: float  # head centre to the shoulder line, vertically
    shoulder_half: float  # half the shoulder joint distance
    arm_reach: float  # shoulder to hand centre, arm straight
    hip_z: float  # hip joints above the floor, standing
    hip_half: float
    leg_reach: float  # hip to foot centre, leg straight

    @classmethod
    def for_height(cls, height: float) -> BodyDims:
        sk = skeleton_for_height(height)
        pc = part_centres(sk.rest, height)
        ls, lh = sk.joint("l_shoulder"), sk.joint("l_hip")
        return cls(height=float(height), head_z=float(pc[HEAD, 2]),
                   head_to_shoulders=float(pc[HEAD, 2] - ls[2]),
                   shoulder_half=float(ls[0]),
                   arm_reach=float(np.linalg.norm(pc[L_HAND] - ls)),
                   hip_z=float(lh[2]), hip_half=float(lh[0]),
                   leg_reach=float(np.linalg.norm(pc[L_FOOT] - lh)))


@dataclass(frozen=True)
class PlausibilityConfig:
    reach_margin: float = 0.12  # tolerated excess over a straight arm/leg, fraction of reach
    scale: float = 0.05  # m: an excess of this much costs 1 (squared)
    foot_above_hip: float = 0.08  # fraction of H a foot may rise above the hip estimate
    feet_side_margin: float = 0.04  # m a left foot may be to the right of the right foot
    feet_side_weight: float = 1.0


class BodyModel:
    """Scores how anatomically plausible labelled 3D parts are (0 = fully plausible).

    The trunk is placed from the head alone (shoulder line ``head_to_shoulders`` below the
    head centre, hips at the standing hip height scaled by how far the head dropped), so
    the reach tests use the shoulder and hip *centres* with the half widths added to the
    reach: they hold whichever way the performer faces. The left/right test of the feet
    uses ``lateral``, the unit horizontal vector towards the performer's own left: +X, the
    reference pose's (the paper's set-up faces the cameras; a turn of up to 90 degrees keeps
    the test valid, and a pose solver that knows the trunk may set ``lateral``).
    """

    def __init__(self, height: float = 1.75, config: PlausibilityConfig | None = None):
        self.config = config or PlausibilityConfig()
        self.set_height(height)
        self.lateral = np.array([1.0, 0.0, 0.0])

    def set_height(self, height: float) -> None:
        self.dims = BodyDims.for_height(height)
        d, c = self.dims, self.config
        self._hand_reach = (d.arm_reach + d.shoulder_half) * (1 + c.reach_margin)
        self._foot_reach = (d.leg_reach + d.hip_half) * (1 + c.reach_margin)
        self._reach = np.array([self._hand_reach, self._foot_reach])

    def anchors(self, head: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Estimated shoulder centre and hip centre (3,) from the head position."""
        d = self.dims
        drop = max(0.3, head[2] / d.head_z)  # crouching lowers the hips with the head
        return (head - np.array([0.0, 0.0, d.head_to_shoulders]),
                np.array([head[0], head[1], d.hip_z * drop]))

    def cost_groups(self, head: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Implausibility (2, K) of labellings ``pts`` (2, K, 2, 3) of the hands (row 0)
        and the feet (row 1), each as (left, right) parts; one vectorised pass."""
        c = self.config
        if not (head[0] == head[0] and head[2] == head[2]):  # NaN head: nothing to judge
            return np.zeros(pts.shape[:2])
        d = self.dims
        anchors = np.array(self.anchors(head))
        dist = np.sqrt(((pts - anchors[:, None, None]) ** 2).sum(-1))  # (2, K, 2)
        excess = np.maximum(dist - self._reach[:, None, None], 0.0)
        out = (excess * excess).sum(-1)
        feet = pts[1]
        above = np.maximum(feet[..., 2] - (anchors[1, 2] + c.foot_above_hip * d.height), 0.0)
        crossed = np.maximum(-((feet[:, 0] - feet[:, 1]) @ self.lateral) - c.feet_side_margin,
                             0.0)
        out[1] += (above * above).sum(-1) + c.feet_side_weight * crossed * crossed
        out *= 1.0 / c.scale**2
        return np.nan_to_num(out)
