"""3D filtering of the five parts and the body-plausibility model (pure: numpy).

* ``PartFilter``: a constant-velocity Kalman filter per part and per world axis (5 x 3
  independent two-state filters, all updated with a few vectorised array operations). It
  smooths the triangulated points, predicts through short gaps (with a velocity that decays
  while nothing is measured, so a long prediction stops instead of flying away) and marks a
  part ``lost`` after ``max_gap`` seconds without any measurement.
* ``BodyModel``: the anthropometric plausibility checks of the paper's second recovery
  system (section 3.1): a hand farther from the shoulders than an arm's length, a foot
  farther from the hips than a leg's length or above the hips, a left foot on the
  performer's right, a left hand far (more than 0.5 m) on the performer's right of the
  right hand. The trunk is placed from the head with the proportions of
  ``golem_addon.body.skeleton`` (performer height H).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..body.skeleton import part_centres, skeleton_for_height
from .types import HEAD, L_FOOT, L_HAND, N_PARTS


@dataclass(frozen=True)
class FilterConfig:
    accel_sigma: float = 12.0  # white-noise acceleration, m/s^2 (limbs are fast)
    accel_sigma_head: float = 8.0  # the head moves with the trunk
    init_speed_sigma: float = 1.0  # m/s, velocity uncertainty of a new track
    velocity_decay: float = 4.0  # 1/s: the velocity decays as exp(-decay * t) ...
    decay_after: float = 0.15  # s: ... once the part has had no stereo fix for this long
    ray_velocity_tau: float = 0.15  # s: decay of the velocity along a one-view ray
    max_gap: float = 0.5  # s without any measurement before a part is lost
    dt_default: float = 1.0 / 30.0  # s, when timestamps do not advance


class PartFilter:
    """Constant-velocity Kalman filter for the five parts, per axis, vectorised.

    State per part and axis: position ``x`` (5, 3) and velocity ``v`` (5, 3). Process and
    measurement noise are isotropic, so the three axes of a part share one 2x2 covariance:
    ``pxx``, ``pxv``, ``pvv`` are (5,). ``gap`` is the time since the last measurement of
    each part, s; ``alive`` marks the parts with a track.

    Storage: ``x`` and ``v`` are views of one (2, 5, 3) array and ``pxx``, ``pxv``, ``pvv``
    of one (3, 5) array (``gap`` and ``coast`` of one (2, 5) array), so that a frame's
    update is a handful of whole-array operations (the arrays are tiny: the cost is the
    number of numpy calls, not the arithmetic); ``predict``, ``predict_fuse_all`` (the
    common frame) and ``update`` run in plain floats and replace the arrays (``update``
    ``alive`` too: a view taken before them is stale after). Write into them in place
    (``f.x[i] = ...``); assigning an attribute copies into the storage.
    """

    def __init__(self, config: FilterConfig | None = None):
        self.config = config or FilterConfig()
        q = np.full(N_PARTS, self.config.accel_sigma)
        q[HEAD] = self.config.accel_sigma_head
        self._q2 = q**2
        self._q2_list = self._q2.tolist()
        self._keeps: dict[float, tuple[float, float]] = {}  # ``_keep`` per dt
        self.reset()

    def reset(self) -> None:
        self._xv = np.zeros((2, N_PARTS, 3))  # x, v
        self._xv[0] = np.nan
        self._p = np.zeros((3, N_PARTS))  # pxx, pxv, pvv
        self._gc = np.zeros((2, N_PARTS))  # gap, coast
        self.alive = np.zeros(N_PARTS, dtype=bool)
        self.t: float | None = None
        self._coast_max: float | None = 0.0  # coast.max(), None when not known

    # views of the storage (see the class doc)
    x = property(lambda self: self._xv[0], lambda self, a: self._xv.__setitem__(0, a))
    v = property(lambda self: self._xv[1], lambda self, a: self._xv.__setitem__(1, a))
    pxx = property(lambda self: self._p[0], lambda self, a: self._p.__setitem__(0, a))
    pxv = property(lambda self: self._p[1], lambda self, a: self._p.__setitem__(1, a))
    pvv = property(lambda self: self._p[2], lambda self, a: self._p.__setitem__(2, a))
    gap = property(lambda self: self._gc[0], lambda self, a: self._gc.__setitem__(0, a))
    # s since the last full (stereo) measurement
    coast = property(lambda self: self._gc[1], lambda self, a: self._set_coast(a))

    def _set_coast(self, a) -> None:
        self._gc[1] = a
        self._coast_max = None

    def _keep(self, dt: float) -> tuple[float, float]:
        """The velocity's factors over dt: numpy's exp of ``-velocity_decay dt`` (a gap)
        and of ``-dt / ray_velocity_tau`` (along a one-view ray), as floats; kept per dt
        (frame intervals take few distinct values, and numpy's exp of one number costs
        more than the look-up)."""
        k = self._keeps.get(dt)
        if k is None:
            if len(self._keeps) > 256:
                self._keeps.clear()
            c = self.config
            k = self._keeps[dt] = (float(np.exp(-c.velocity_decay * dt)),
                                   float(np.exp(-dt / c.ray_velocity_tau)))
        return k

    def step_dt(self, t: float) -> float:
        """Seconds since the last frame (``dt_default`` when time does not advance)."""
        dt = self.config.dt_default if self.t is None else t - self.t
        if not (dt > 0) or dt > 1.0:
            dt = self.config.dt_default
        self.t = t
        return dt

    def predict(self, dt: float) -> None:
        """Advance the state by dt seconds, in plain floats (5 parts: numpy's per-call cost
        would dominate; the arrays are replaced): first the velocity of a part without a
        stereo fix for ``decay_after`` is damped, then the arithmetic of whole-array
        ``x + v dt``, ``pxx + 2 dt pxv + dt^2 pvv + q2 dt^4 / 4``, ``pxv + dt pvv +
        q2 dt^3 / 2`` and ``pvv + q2 dt^2``, in that order (the same numbers)."""
        X, V = self._xv.reshape(2, 3 * N_PARTS).tolist()
        cmax = self._coast_max
        if cmax is None:
            cmax = max(self._gc[1].tolist())  # (cheaper than the reduction)
        # max(coast + dt) is max(coast) + dt exactly (rounding is monotonic)
        self._coast_max = cmax + dt
        after = self.config.decay_after
        if cmax > after:  # no stereo fix lately: damp the velocity
            keep = self._keep(dt)[0]
            for i, c in enumerate(self._gc[1].tolist()):
                if c > after:
                    j = 3 * i
                    V[j] *= keep
                    V[j + 1] *= keep
                    V[j + 2] *= keep
        nx = [x + v * dt for x, v in zip(X, V, strict=True)]
        dt2 = dt * dt
        dt_2, c4, c3 = 2 * dt, dt2 * dt2 / 4, dt2 * dt / 2
        n0, n1, n2 = [], [], []
        for q, a, b, c in zip(self._q2_list, *self._p.tolist(), strict=True):
            n0.append(a + dt_2 * b + dt2 * c + q * c4)
            n1.append(b + dt * c + q * c3)
            n2.append(c + q * dt2)
        # (flat lists: numpy builds an array from them at half the cost of nested ones)
        self._xv = np.array(nx + V).reshape(2, N_PARTS, 3)
        self._p = np.array(n0 + n1 + n2).reshape(3, N_PARTS)
        self._gc += dt

    def predict_fuse_all(self, z: np.ndarray, dt: float, r2: float, gate2: float,
                         gate_min2: float) -> bool:
        """``predict(dt)`` then ``update`` of every track (all alive) by a stereo pair z (5, 3)
        with variance r2, in plain floats (5 parts: numpy's per-call cost would dominate),
        unless a measurement falls outside its gate (squared distance to the prediction
        over ``max(gate2 (pxx + r2), gate_min2)``) or the velocity is being damped: then
        returns False with the state untouched (the caller predicts and gates the usual
        way). The arithmetic is ``predict``'s, the gate's and ``update``'s, in their order."""
        cmax = self._coast_max
        if cmax is None:
            cmax = self._coast_max = max(self._gc[1].tolist())
        if cmax > self.config.decay_after:
            return False
        X, V = self._xv.tolist()
        pxx, pxv, pvv = self._p.tolist()
        dt2 = dt * dt
        dt_2, c4, c3 = 2 * dt, dt2 * dt2 / 4, dt2 * dt / 2
        nx, nv, n0, n1, n2 = [], [], [], [], []
        for (x0, x1, x2), (v0, v1, v2), (z0, z1, z2), q, a, b, c in zip(
                X, V, z.tolist(), self._q2_list, pxx, pxv, pvv, strict=True):
            # predict
            x0 += v0 * dt
            x1 += v1 * dt
            x2 += v2 * dt
            a = a + dt_2 * b + dt2 * c + q * c4
            b = b + dt * c + q * c3
            c = c + q * dt2
            # gate
            y0, y1, y2 = z0 - x0, z1 - x1, z2 - x2
            lim = gate2 * (a + r2)
            if y0 * y0 + y1 * y1 + y2 * y2 > (lim if lim >= gate_min2 else gate_min2):
                return False
            # fuse
            s = a + r2
            kx, kv = a / s, b / s
            nx += (x0 + kx * y0, x1 + kx * y1, x2 + kx * y2)
            nv += (v0 + kv * y0, v1 + kv * y1, v2 + kv * y2)
            n2.append(c - kv * b)
            om = 1 - kx
            n1.append(om * b)
            n0.append(om * a)
        # (flat lists: numpy builds an array from them at half the cost of nested ones)
        self._xv = np.array(nx + nv).reshape(2, N_PARTS, 3)
        self._p = np.array(n0 + n1 + n2).reshape(3, N_PARTS)
        self._gc[:] = 0.0
        self._coast_max = 0.0
        return True

    def update(self, z, sigma, mask, full=None) -> None:
        """Fuse position measurements z (5, 3) with std ``sigma`` (5,) m where ``mask``.

        ``full`` marks the measurements that fix all three coordinates (a stereo pair);
        after ``decay_after`` seconds of only the others (one view's ray) the velocity is
        damped as in a gap. The arguments are arrays or lists (z: rows of floats); the
        update runs on plain floats (5 parts: numpy's per-call cost would dominate) with
        ``update_all``'s arithmetic, in its order, and replaces the arrays."""
        ms = mask.tolist() if type(mask) is np.ndarray else mask
        if not any(ms):
            self._coast_max = None  # (as when coast changes: recomputed by the next predict)
            return
        fl = ms if full is None else (full.tolist() if type(full) is np.ndarray else full)
        Z = z.tolist() if type(z) is np.ndarray else z
        S = sigma.tolist() if type(sigma) is np.ndarray else sigma
        X, V = self._xv.tolist()
        pxx, pxv, pvv = self._p.tolist()
        gap, coast = self._gc.tolist()
        alive = self.alive.tolist()
        pvv0 = self.config.init_speed_sigma**2  # a new track's
        for i, (m, zi, s) in enumerate(zip(ms, Z, S, strict=True)):
            if not m:
                continue
            r2 = s * s
            if alive[i]:
                a, b = pxx[i], pxv[i]
                den = a + r2
                kx, kv = a / den, b / den
                (x0, x1, x2), (v0, v1, v2), (z0, z1, z2) = X[i], V[i], zi
                y0, y1, y2 = z0 - x0, z1 - x1, z2 - x2
                X[i] = [x0 + kx * y0, x1 + kx * y1, x2 + kx * y2]
                V[i] = [v0 + kv * y0, v1 + kv * y1, v2 + kv * y2]
                pvv[i] -= kv * b
                om = 1 - kx
                pxx[i], pxv[i] = a * om, b * om
            else:  # start a new track at the measurement
                X[i], V[i] = list(zi), [0.0, 0.0, 0.0]
                pxx[i], pxv[i], pvv[i] = r2, 0.0, pvv0
                alive[i] = True
                coast[i] = 0.0
            gap[i] = 0.0
            if fl[i]:
                coast[i] = 0.0
        # (flat lists: numpy builds an array from them at half the cost of nested ones)
        self._xv = np.array([c for row in X + V for c in row]).reshape(2, N_PARTS, 3)
        self._p = np.array(pxx + pxv + pvv).reshape(3, N_PARTS)
        self._gc = np.array(gap + coast).reshape(2, N_PARTS)
        self.alive = np.array(alive)
        self._coast_max = max(coast)

    def update_all(self, z: np.ndarray, r2: np.ndarray, y: np.ndarray) -> None:
        """``update`` of every track (all alive) by a stereo pair: z (5, 3) with variance
        r2 (5,), ``y = z - x`` already computed (the solver's gate needs it too), as
        whole-array operations (the Kalman update)."""
        p, xv = self._p, self._xv
        k = p[:2] / (p[0] + r2)  # (2, 5): position and velocity gains
        xv += k[:, :, None] * y
        p[2] -= k[1] * p[1]
        om = 1 - k[0]
        p[0] *= om
        p[1] *= om
        self._gc[:] = 0.0
        self._coast_max = 0.0

    def unobserved(self, dirs, dt: float) -> None:
        """Damp the velocity component along unit directions ``dirs`` (5 rows of 3 floats;
        zero rows leave a part alone) with time constant ``ray_velocity_tau``: a one-view
        measurement cannot see motion along its ray, so an old velocity there would drift
        unchecked. On plain floats (five parts: numpy's per-call cost would dominate)."""
        c, out = 1.0 - self._keep(dt)[1], []
        for (v0, v1, v2), (d0, d1, d2) in zip(self._xv[1].tolist(), dirs, strict=True):
            s = c * (v0 * d0 + v1 * d1 + v2 * d2)
            out += (v0 - s * d0, v1 - s * d1, v2 - s * d2)
        self._xv[1] = np.array(out).reshape(N_PARTS, 3)

    def expire(self) -> np.ndarray:
        """Drop the tracks unmeasured for longer than ``max_gap``; returns the lost mask."""
        # (on floats: cheaper than numpy's reductions on five numbers)
        if all(self.alive.tolist()) and max(self._gc[0].tolist()) <= self.config.max_gap:
            return np.zeros(N_PARTS, dtype=bool)  # the common case: every track fresh
        lost = ~self.alive | (self.gap > self.config.max_gap)
        if lost.any():
            drop = lost & self.alive
            if drop.any():
                self.alive[drop] = False
                self.x[drop] = np.nan
                self.v[drop] = 0.0
        return lost

    def swap(self, i: int, j: int) -> None:
        """Exchange the tracks of parts i and j (a 3D relabelling)."""
        for a in (self._xv[0], self._xv[1], self._p[0], self._p[1], self._p[2], self.alive,
                  self._gc[0], self._gc[1]):
            a[[i, j]] = a[[j, i]]
        self._coast_max = None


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
    foot_z: float = 0.0  # foot part centre above the floor, standing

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
                   leg_reach=float(np.linalg.norm(pc[L_FOOT] - lh)),
                   foot_z=float(pc[L_FOOT, 2]))


# The 8 triangulated rows 1-8 of ``stereo`` (own pairs of l_hand, r_hand, l_foot, r_foot,
# then the cross pairs of the hands and of the feet): their group (0 hands, 1 feet), and per
# group and candidate labelling the rows (minus 1) measuring its (left, right) parts.
_ROW_GROUP = (0, 0, 1, 1, 0, 0, 1, 1)
# (The one definition of the candidates' rows: ``stereo._CAND_ROWS`` is this plus one.)
CAND_LR = (((0, 1), (4, 5), (5, 4), (1, 0)), ((2, 3), (6, 7), (7, 6), (3, 2)))


@dataclass(frozen=True)
class PlausibilityConfig:
    reach_margin: float = 0.12  # tolerated excess over a straight arm/leg, fraction of reach
    scale: float = 0.05  # m: an excess of this much costs 1 (squared)
    foot_above_hip: float = 0.08  # fraction of H a foot may rise above the hip estimate
    feet_side_margin: float = 0.04  # m a left foot may be to the right of the right foot
    # Hands cross often (arms folded, clapping), but not by more than this: hands at rest
    # with their labels exchanged (0.9 m the wrong way round) are not a crossing.
    hands_side_margin: float = 0.5
    side_stride_slack: float = 1.7  # extra margin per metre of fore-aft span (60 degrees)
    # ... while the heading rests on a left-right vector shorter than this; a longer one
    # (the hands apart) is a surer heading: the slack shrinks in proportion
    sure_span: float = 0.3
    # A part centre cannot go below the floor: a foot more than floor_margin below its
    # standing height costs (excess / floor_scale)^2 (a sharp test: a wrong pairing of two
    # planted feet puts one of them under the floor).
    floor_margin: float = 0.015
    floor_scale: float = 0.015
    heading_tau: float = 0.5  # s: averaging time of the heading's votes (observe_body)
    hands_weight: float = 1.0  # weight of the hands' left-right vector among them
    walk_speed: float = 0.35  # m/s: above this the walking direction votes ...
    walk_weight: float = 0.5  # ... like a 0.5 m left-right vector
    heading_min_span: float = 0.05  # m: a shorter average vector leaves the heading alone


def _xy(p) -> tuple[float, float]:
    """The first two coordinates of a point (a list of floats or an array) as floats."""
    if type(p) is list:
        return p[0], p[1]
    x, y = np.asarray(p, dtype=np.float64)[:2].tolist()
    return x, y


class BodyModel:
    """Scores how anatomically plausible labelled 3D parts are (0 = fully plausible).

    The trunk is placed from the head alone (shoulder line ``head_to_shoulders`` below the
    head centre, hips at the standing hip height scaled by how far the head dropped), so
    the reach tests use the shoulder and hip *centres* with the half widths added to the
    reach: they hold whichever way the performer faces. The left/right tests use
    ``lateral``, the unit horizontal vector towards the performer's own left. It starts at
    +X (the reference pose faces the cameras) and follows the body from the feet
    (``observe``): the left-minus-right foot vector, averaged over ``heading_tau`` seconds
    of trusted frames, points to the performer's left (a stride's fore-aft part alternates
    and averages out), so walking diagonally or turning keeps the tests valid; one frame
    cannot turn it far. A pose solver that knows the trunk may set ``lateral`` itself.
    """

    def __init__(self, height: float = 1.75, config: PlausibilityConfig | None = None):
        self.config = config or PlausibilityConfig()
        self.set_height(height)
        self.reset()

    @property
    def lateral(self) -> np.ndarray:
        if self._lateral is None:  # (made when read: the heading changes every frame)
            self._lateral = np.array([*self._lxy, 0.0])
        return self._lateral

    @lateral.setter
    def lateral(self, v) -> None:
        self._lateral = np.asarray(v, dtype=np.float64)
        self._lxy = tuple(self._lateral[:2].tolist())  # as floats (read on every frame)

    @property
    def lateral_xy(self) -> tuple[float, float]:
        """``lateral``'s horizontal components as floats (read on every frame)."""
        return self._lxy

    def reset(self) -> None:
        self.lateral = np.array([1.0, 0.0, 0.0])
        w = 2 * self.dims.hip_half
        self._span = (1.0 * w, 0.0 * w)  # the running mean of the votes (x, y), m
        self._slack = self.config.side_stride_slack  # the stride slack for this span

    def observe(self, l_foot: np.ndarray, r_foot: np.ndarray, dt: float) -> None:
        """Follow the heading from a trusted frame's feet (see ``observe_body``)."""
        self.observe_body(dt, feet=(l_foot, r_foot))

    def observe_body(self, dt: float, hands=None, feet=None, velocity=None) -> None:
        """Follow the heading from the parts of a frame whose labels are trusted.

        ``hands``/``feet``: (left, right) positions, or None; ``velocity``: the head's
        (trunk's) velocity, m/s, or None. Each cue votes with a horizontal vector towards
        the performer's left: the left-minus-right hand and foot vectors (a stride's or an
        arm swing's fore-aft part alternates and averages out), and while walking
        (``walk_speed``) the walking direction turned a quarter to the left, weighted by
        ``walk_weight`` and only when it is within 60 degrees of the current heading (a
        side step is no clue). The votes are averaged over ``heading_tau`` seconds."""
        c = self.config
        tx = ty = 0.0
        n = 0
        for pair, w in ((feet, 1.0), (hands, c.hands_weight)):
            if pair is None:
                continue
            (lx, ly), (rx, ry) = _xy(pair[0]), _xy(pair[1])
            dx, dy = lx - rx, ly - ry
            if dx == dx and dy == dy:
                tx += w * dx
                ty += w * dy
                n += 1
        if velocity is not None:
            vx, vy = _xy(velocity)
            speed = math.hypot(vx, vy)
            if speed > c.walk_speed:
                lx, ly = -vy / speed, vx / speed
                if lx * self._lxy[0] + ly * self._lxy[1] > 0.5:
                    tx += c.walk_weight * lx
                    ty += c.walk_weight * ly
                    n += 1
        if n == 0:
            return
        a = 1.0 - math.exp(-dt / c.heading_tau)
        sx = (1.0 - a) * self._span[0] + a * tx
        sy = (1.0 - a) * self._span[1] + a * ty
        self._span = (sx, sy)
        norm = math.hypot(sx, sy)
        self._slack = c.side_stride_slack * min(1.0, c.sure_span / max(norm, 1e-9))
        if norm > c.heading_min_span:
            self._lxy = (sx / norm, sy / norm)
            self._lateral = None  # np.array([*self._lxy, 0.0]) when read

    @property
    def heading_span(self) -> float:
        """Length (m) of the averaged left-right vector behind ``lateral``: how well the
        heading is established (about the hands' and feet's spans when it is)."""
        return math.hypot(*self._span)

    def set_height(self, height: float) -> None:
        self.dims = BodyDims.for_height(height)
        d, c = self.dims, self.config
        self._hand_reach = (d.arm_reach + d.shoulder_half) * (1 + c.reach_margin)
        self._foot_reach = (d.leg_reach + d.hip_half) * (1 + c.reach_margin)
        self._reach = (self._hand_reach, self._foot_reach)
        self._side_margin = (c.hands_side_margin, c.feet_side_margin)
        self._floor_z = d.foot_z - c.floor_margin

    def anchors(self, head: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Estimated shoulder centre and hip centre (3,) from the head position."""
        d = self.dims
        drop = max(0.3, head[2] / d.head_z)  # crouching lowers the hips with the head
        return (head - np.array([0.0, 0.0, d.head_to_shoulders]),
                np.array([head[0], head[1], d.hip_z * drop]))

    def cost_groups(self, head: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Implausibility (2, 4) of the candidate labellings of the hands (row 0) and the
        feet (row 1), from the triangulated points ``X`` (9, 3) of ``stereo``'s pair rows
        (rows 1-4 the five parts' own pairs, 5-8 the cross pairs); ``stereo._CAND_ROWS``
        gives each candidate's (left, right) rows."""
        hx, hy, hz = np.asarray(head, dtype=np.float64).tolist()
        return np.array(self.cost_lists(hx, hy, hz, np.asarray(X)[1:9].tolist()))

    def cost_lists(self, hx: float, hy: float, hz: float, P: list) -> list[list[float]]:
        """``cost_groups`` on plain floats: the head (hx, hy, hz) and the 8 rows ``P`` (rows
        1-8 of ``X`` as lists). Eight points are far too few for numpy: per-call overhead
        would dominate; plain float arithmetic in the same order gives the same numbers.
        A row with a NaN (a pair not triangulated) makes its candidates cost 0."""
        if not (hx == hx and hz == hz):  # NaN head: nothing to judge
            return [[0.0] * 4, [0.0] * 4]
        c, d = self.config, self.dims
        sh_z = hz - d.head_to_shoulders
        hip_z = d.hip_z * max(0.3, hz / d.head_z)
        # per group: head height minus its anchor's (shoulders for the hands, hips for the
        # feet), and the reach from the anchor's centre
        dzs = (hz - sh_z, hz - hip_z)
        reach = self._reach
        top = hip_z + c.foot_above_hip * d.height  # a foot above this is above the hips
        floor = self._floor_z
        below_w = c.scale / c.floor_scale
        lx, ly = self._lxy
        row, lat, fwd = [], [], []
        # (max(v, 0) squared is written ``v * v if v > 0.0 else 0.0``: the same number for
        # finite v; a NaN row stays NaN through ``e`` and makes its candidates cost 0)
        for (x, y, z), g in zip(P, _ROW_GROUP, strict=True):
            ex, ey, ez = x - hx, y - hy, z - hz + dzs[g]
            e = math.sqrt(ex * ex + ey * ey + ez * ez) - reach[g]  # excess over the reach
            e2 = e * e if e > 0.0 else (0.0 if e == e else e)
            b = floor - z  # below the floor
            if b > 0.0:
                b *= below_w
                b2 = b * b
            else:
                b2 = 0.0
            if g:  # a foot above the hips
                a = z - top
                row.append(e2 + (a * a if a > 0.0 else 0.0) + b2)
            else:
                row.append(e2 + b2)
            lat.append(x * lx + y * ly)  # along the performer's left
            fwd.append(y * lx - x * ly)  # fore-aft
        inv = 1.0 / c.scale**2
        slack = self._slack
        out = []
        for g in (0, 1):
            margin = self._side_margin[g]
            og = []
            for li, ri in CAND_LR[g]:
                # left part on the right, beyond the margin; a stride (fore-aft span) widens
                # the margin in proportion, so a heading error cannot turn a stride into a
                # crossing
                cr = lat[ri] - lat[li] - margin - slack * abs(fwd[ri] - fwd[li])
                o = (row[li] + row[ri] + (cr * cr if cr > 0.0 else 0.0)) * inv
                og.append(o if o == o else 0.0)
            out.append(og)
        return out
