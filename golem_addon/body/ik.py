"""The paper's reduced body model and heuristic inverse kinematics (section 4.2). Pure numpy.

Input: ``BodyPoints`` (centres of head, hands and feet, world metres). Output: ``Pose`` on
the H-Anim LOA1 skeleton (``skeleton.py``), following the ``Pose`` convention in
``tracking/types.py``. Solved in sequence, as the paper does, vectorised over frames:

1. **Lost parts** are filled first, so that no NaN reaches the joints once a part has been
   seen: a lost foot holds its last position (feet are planted far more often than not), a
   lost head moves with the feet's centroid, a lost hand with the head (it keeps its place
   relative to the body). A part never seen yet sits at its rest-pose offset from the body.
2. **Heading** (rotation about the vertical). Only head, hands and feet are seen, so the
   trunk's facing is not measured directly. What is observable (``_heading_step``):
   ``l_foot - r_foot`` and ``l_hand - r_hand`` point to the performer's left, give or
   take the stride and the arm swing, which are fore-aft (a stride turns the feet's
   vector by up to 90 degrees, a real arm swing the hands' by up to 50); while walking,
   the head's travel (people walk forwards or backwards, so travel along the fore-aft axis
   says where that axis is; side steps, across it, are ignored); and the previous heading
   (continuity). The feet count by their agreement with the current heading and less when
   far apart or walking, the hands only when both are well below the head, at about one
   height (a raised or swinging hand says little) and apart. A robust (Cauchy)
   circular mean of these cues, started from the candidate that the others agree with
   most, is the measurement, so hands and travel turning together overrule a stale
   heading. Forwards or backwards along the travel is told by the body's left as the feet's
   and hands' layouts give it, low-passed (sign-definite: a stride or an arm swing turns
   them by less than 90 degrees, to either side in turn), not by the heading, which a
   solver started mid-stride may have more than 90 degrees off (travel would then push it
   to 180 and the feet, counted by their agreement, never pull it back); a heading that
   layout, its low-pass and the hands' layout all point more than ``flip_angle`` from
   is turned round (never on the feet's evidence alone).
   It is then smoothed One-Euro style: steady when standing, quick when turning.
3. **External DOFs** (whole-body translation and rotation, paper fig. 7), and the trunk.
   The humanoid root is placed horizontally over the feet (the paper's rule: the body's
   centroid stays above the feet), i.e. under the head less the head's offset from its rest
   place over the feet (``_sway_step``); standing, that offset is taken as it is, so a lean
   (bending to pick a box up) is carried by the spine while the pelvis stays over the feet;
   while the feet step it is low-passed, as a stride swings the feet's centroid back and
   forth under a steady trunk (``root_under_head`` moves the root towards under the head).
   Its height is shared (``legs_share``) between two estimates: the legs', the height at
   which the lower of the two legs reaches its ankle at its rest bend (or straight) from a
   level pelvis, and the head's, the trunk at its rest length below the head; so a head
   that drops is explained half by the knees (crouching lowers the root) and half by the
   spine (bending keeps it up), and a standing performer's knees keep their rest bend.
   But the spine's part is at most ``lean_drop`` times the head's horizontal offset from
   its rest place over the feet (plus ``trunk_drop``): bending the spine moves the head
   away, so a head that drops straight down is a squat (the root drops with it, the
   spine stays straight). And a head far off (``bend_lean``, in any direction: a
   sideways lean gives about the same root either way) or below the hips
   (``bend_below_hips``) is a bend at the hips: the legs' estimate takes over (the legs
   stay at rest; the root may then be above the head, as when touching the toes). The
   height is then kept within the spine's reach of the head (above or below it) and the
   hips never below the higher ankle.
   The trunk is then two bones, root -> vl5 -> head centre (the head rigid on the chest,
   ``skeleton.part_centres``), solved with the same analytic two-bone method as the limbs:
   the spine bends at vl5 in the plane of a backward pole (vl5 lies behind the root-head
   line: the pole is that line crossed with the heading's left, so the back stays on top
   of a trunk folded past the horizontal), within its reach (straight ..
   ``spine_flexion_limit``), so the head is reached exactly and the lean is split between
   the pelvis (humanoid_root) and the chest (vl5), as the heading turns both. Hips follow
   the pelvis; skullbase and shoulders the chest.
4. **Limbs**: each arm and leg with the analytic two-bone method (``two_bone``): law of
   cosines, the target clamped into reach (the residual is reported), the bend plane from a
   pole: knees forward along the heading, elbows back, down and outward, in the chest's
   frame; a fallback pole (knees: up, elbows: outward) takes over smoothly when the pole is
   nearly along the limb. The middle joint always bends towards its pole, so knees and
   elbows never hyperextend. The end effectors are part centres, not joints: the hand
   centre lies on the forearm's line, so the arm is solved to the hand centre with the
   forearm lengthened by the hand offset and the wrist placed back on it; the foot centre
   is turned into the ankle with the foot's orientation (next rule).
5. **Rules** for the remaining H-Anim joints: the feet point along the heading, soles flat
   (a foot is seen as a point, its orientation is not observable) unless a foot is raised
   above the other: then it pitches, on its ball when it is behind the root (toe-off), on
   its heel when in front (heel strike), by the angle that explains its lift (at most
   ``max_foot_pitch``); the toes (metatarsophalangeal) and the wrists follow their foot and
   forearm; the head (skullbase) keeps the chest's orientation; sacroiliac carries no extra
   rotation (the hips turn with the pelvis).

Degrees of freedom: 6 external, 1 at vl5 (the spine's bend, a hinge about its rest bend
axis), 3 at each hip and shoulder (two swing angles plus the twist the pole fixes), 1 at
each knee and elbow (a hinge about the limb's rest bend axis), 1 pitch at each ankle:
25, more than the paper's 17.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..tracking.types import FEET, HANDS, HEAD, L_FOOT, L_HAND, R_FOOT, R_HAND, BodyPoints, Pose
from . import kinematics as kin
from .ik_frame import FrameConstants, solve_frame
from .skeleton import (
    HAND_CENTRE_FROM_WRIST,
    JOINT_INDEX,
    N_JOINTS,
    RATIOS,
    Skeleton,
    part_centres,
)

J = JOINT_INDEX
UP = np.array([0.0, 0.0, 1.0])
# Limbs in the order used by every (..., 4, ...) array: (upper, middle, end) joint names.
LIMBS = (("l_shoulder", "l_elbow", "l_radiocarpal"), ("r_shoulder", "r_elbow", "r_radiocarpal"),
         ("l_hip", "l_knee", "l_talocrural"), ("r_hip", "r_knee", "r_talocrural"))
LIMB_NAMES = ("l_arm", "r_arm", "l_leg", "r_leg")
ARMS, LEGS = (0, 1), (2, 3)
# The trunk: the pelvis (carried by the root's rotation) and the chest (by vl5's).
PELVIS = tuple(J[n] for n in ("sacroiliac", "l_hip", "r_hip"))
CHEST = tuple(J[n] for n in ("skullbase", "l_shoulder", "r_shoulder"))
FOOT_JOINTS = ((J["l_talocrural"], J["l_metatarsophalangeal_2"]),
               (J["r_talocrural"], J["r_metatarsophalangeal_2"]))
# Columns of BodySolver.yaw_vectors (rest vectors turned by the heading alone).
(V_ROOT, V_HEAD, V_ANKLE, V_TOE, V_KNEE_POLE, V_HIP, V_FOOT_AXIS, V_BACK) = (
    0, 1, 2, 4, 6, 8, 10, 12)


@dataclass(frozen=True)
class SolverConfig:
    """Tunable heuristics of the solver (defaults chosen with ``bench/bench_body.py``)."""

    # The root, horizontally: over the feet (0, the paper's rule) or under the head (1).
    root_under_head: float = 0.0
    # While the feet step, the head's offset from over the feet is low-passed (the stride
    # swings the feet's centroid under a steady trunk); standing, it is taken as it is.
    sway_time_constant: float = 0.4  # s, while stepping
    stepping_speed: float = 0.3  # m/s: the feet step from this low-passed speed, fully at 2x
    foot_speed_time_constant: float = 0.3  # s, low-pass of the faster foot's speed
    # The root's height: this share from the legs at their rest bend, the rest from the head
    # at the trunk's rest length (crouching and bending share the head's drop).
    legs_share: float = 0.5
    # ... but the trunk takes at most this much of the drop (x H) with the head over its rest
    # place over the feet, plus lean_drop x the head's horizontal offset from there: a head
    # that drops straight down is a squat (bending the spine moves the head away).
    trunk_drop: float = 0.0
    lean_drop: float = 1.5
    # The head this far off its rest place over the feet (x H, any direction), or this far below the
    # hips at the legs' height (x H), from the first number on and fully from the second, is
    # a bend at the hips: the legs' share rises to 1 (the legs stay at rest, the root may then
    # be above the head).
    bend_lean: tuple[float, float] = (0.2, 0.3)
    bend_below_hips: tuple[float, float] = (0.05, 0.15)
    spine_flexion_limit: float = math.radians(80.0)  # vl5 bends forward at most this much
    # A foot raised above the other pivots on its ball when behind the body (toe-off), on
    # its heel when in front (heel strike): distances from the shoe's centre, x foot length.
    toe_pivot: float = 0.25
    heel_pivot: float = 0.5
    foot_lift_dead_zone: float = 0.01  # m of lift that does not pitch a foot
    foot_pitch_full: float = 0.1  # m fore-aft from the root for the full pitch
    max_foot_pitch: float = math.radians(35.0)  # so that ankle -> toe stays off vertical
    heading_cutoff: float = 1.5  # Hz, One-Euro min cut-off of the heading, standing
    walking_cutoff: float = 0.6  # Hz, the same while walking (arm swing)
    heading_beta: float = 2.0  # Hz per rad/s: the cut-off opens while turning
    heading_rate_cutoff: float = 1.0  # Hz, low-pass of the heading's rate
    heading_cue_scale: float = math.radians(30.0)  # Cauchy scale of cue disagreement
    foot_heading_weight: float = 1.0  # weight of the unit l_foot - r_foot vector
    hand_heading_weight: float = 1.0  # weight of the unit l_hand - r_hand vector
    agreement_power: float = 2.0  # the feet count by cos(disagreement with heading) ** this
    min_hand_spread: float = 0.15  # m: hands closer than this say nothing about heading
    # The hands' layout counts from this depth of the higher hand below the head centre (x H),
    # fully from the second; and less as their heights differ, not at all this far (x H).
    hands_below_head: tuple[float, float] = (0.12, 0.25)
    hands_level: float = 0.05
    travel_heading_weight: float = 2.0  # weight of the travel direction (walking forwards)
    # The feet's and hands' layouts (weighted as cues, but not by their agreement with the
    # heading) low-passed: the body's left, sign-definite (a stride or an arm swing turns
    # them by less than 90 degrees, to either side in turn). Travel is forwards along it; a
    # heading whose left it, this frame's layouts and the hands' layout all point more than
    # flip_angle from is turned round (a heading locked 180 degrees wrong).
    left_time_constant: float = 0.5  # s
    flip_angle: float = math.radians(120.0)
    heading_prior_weight: float = 0.5  # weight of the previous heading among the cues
    walking_foot_discount: float = 0.7  # the feet's weight drops by this share when walking
    feet_apart: float = 0.15  # x H: feet farther apart than this count less (striding)
    travel_speed: float = 0.3  # m/s: travel counts from this speed, fully from twice it
    # travel counts when it is within 60 (fully 45) degrees of the heading's fore-aft axis
    travel_gate_cos: tuple[float, float] = (0.5, 0.7071)
    velocity_time_constant: float = 0.3  # s, low-pass of the head's horizontal velocity
    elbow_pole: tuple[float, float, float] = (0.6, 1.0, 0.4)  # back, down, outward (chest)
    knee_pole: tuple[float, float] = (1.0, 0.0)  # forward, outward (heading frame)
    pole_fallback_below: float = 0.3  # |pole across the limb| below which the fallback blends
    frame_rate: float = 30.0  # Hz, assumed when timestamps do not advance


# --- small vectorised helpers (few numpy calls: a single frame must solve in microseconds) --

_C1 = np.array([1, 2, 0])
_C2 = np.array([2, 0, 1])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., _C1] * b[..., _C2] - a[..., _C2] * b[..., _C1]


def _unit(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    return v / np.maximum(np.sqrt(_dot(v, v)), eps)[..., None]


def _yaw_matrices(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    m = np.zeros(np.shape(theta) + (3, 3))
    m[..., 0, 0] = c
    m[..., 0, 1] = -s
    m[..., 1, 0] = s
    m[..., 1, 1] = c
    m[..., 2, 2] = 1.0
    return m


def _frames(a: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with columns a, n, a x n (a, n unit and orthogonal)."""
    return np.stack([a, n, _cross(a, n)], axis=-1)


def _axis_rotations(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) by ``angle`` (...,) about unit ``axis`` (..., 3)."""
    c, s = np.cos(angle)[..., None, None], np.sin(angle)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                  np.stack([-y, x, zero], -1)], -2)
    return c * np.eye(3) + s * k + (1.0 - c) * axis[..., :, None] * axis[..., None, :]


def _alpha(cutoff: float, dt: float) -> float:
    """Smoothing factor of a first-order low-pass of cut-off ``cutoff`` Hz over ``dt`` s."""
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff * dt))


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


# --- two-bone IK --------------------------------------------------------------------------

@dataclass(frozen=True)
class TwoBone:
    """Result of ``two_bone`` (arrays with the inputs' leading shape)."""

    middle: np.ndarray  # (..., 3) middle joint (knee, elbow)
    end: np.ndarray  # (..., 3) reached end point (the target when reachable)
    residual: np.ndarray  # (...,) distance from the target to the reached end point
    axis: np.ndarray  # (..., 3) unit bend axis: the limb flexes positively about it
    flexion: np.ndarray  # (...,) radians, angle between the two bones' directions, >= 0


def two_bone(root, target, l1, l2, pole, fallback_pole=None, *, fallback_below: float = 0.3,
             margin: float = 1e-6) -> TwoBone:
    """Analytic two-bone IK (law of cosines), vectorised over leading axes.

    ``root`` (..., 3) is the fixed upper joint, ``target`` (..., 3) the end point wanted,
    ``l1``/``l2`` the upper and lower bone lengths, ``pole`` (..., 3) the direction the
    middle joint should move towards (knees forward, elbows back). The target's distance
    is clamped into ``[|l1 - l2| + margin, l1 + l2 - margin]``; the residual says by how
    much it was missed. Where the pole is nearly along root -> target (its unit component
    across the limb below ``fallback_below``) it is blended smoothly with
    ``fallback_pole`` (default: any direction across the limb). The middle joint always
    lies on the pole's side, so the limb never bends the other way.
    """
    root = np.asarray(root, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    shape = np.broadcast_shapes(root.shape, target.shape, np.shape(pole))
    l1 = np.broadcast_to(np.asarray(l1, dtype=np.float64), shape[:-1])
    l2 = np.broadcast_to(np.asarray(l2, dtype=np.float64), shape[:-1])
    pole = _unit(np.broadcast_to(np.asarray(pole, dtype=np.float64), shape))
    fb = None if fallback_pole is None else _unit(
        np.broadcast_to(np.asarray(fallback_pole, dtype=np.float64), shape))
    return _two_bone(np.broadcast_to(root, shape), np.broadcast_to(target, shape), l1, l2,
                     pole, fb, fallback_below, margin)


def _two_bone(root, target, l1, l2, pole, fallback, fallback_below, margin) -> TwoBone:
    """``two_bone`` on arrays already broadcast to one shape, ``pole`` unit."""
    delta = target - root
    dist = np.sqrt(_dot(delta, delta))
    e = delta / np.maximum(dist, 1e-12)[..., None]
    if np.any(dist < 1e-9):  # target on the root: reach straight down
        e = np.where((dist < 1e-9)[..., None], -UP, e)
    d = np.clip(dist, np.abs(l1 - l2) + margin, l1 + l2 - margin)
    across = pole - _dot(pole, e)[..., None] * e
    size = np.sqrt(_dot(across, across))
    w = 1.0 - size / fallback_below
    if np.any(w > 0.0):  # pole nearly along the limb: blend in the fallback
        if fallback is None:
            ref = np.where(np.abs(e[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
            fallback = _unit(_cross(e, ref))
        w = np.clip(w, 0.0, 1.0)[..., None]
        across = across + w * (fallback - _dot(fallback, e)[..., None] * e)
        size = np.sqrt(_dot(across, across))
        if np.any(size < 1e-9):
            ref = np.where(np.abs(e[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
            across = np.where((size < 1e-9)[..., None], _cross(e, ref), across)
            size = np.sqrt(_dot(across, across))
    side = across / size[..., None]
    cos_a = np.clip((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    middle = root + l1[..., None] * (cos_a[..., None] * e + sin_a[..., None] * side)
    cos_t = np.clip((l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2), -1.0, 1.0)
    return TwoBone(middle=middle, end=root + d[..., None] * e, residual=np.abs(dist - d),
                   axis=_cross(side, e), flexion=np.pi - np.arccos(cos_t))


# --- the solver ---------------------------------------------------------------------------

@dataclass(frozen=True)
class TakeSolution:
    """A whole take solved at once (arrays over T frames)."""

    index: np.ndarray  # (T,) frame indices
    timestamps: np.ndarray  # (T,)
    root_translation: np.ndarray  # (T, 3)
    rotations: np.ndarray  # (T, N_JOINTS, 4) local quaternions (w, x, y, z)
    joints: np.ndarray  # (T, N_JOINTS, 3) world joint centres
    heading: np.ndarray  # (T,) radians about +Z, 0 = facing -Y
    residuals: np.ndarray  # (T, 4) m, unreached distance per limb (LIMB_NAMES order)

    def __len__(self) -> int:
        return len(self.timestamps)

    def pose(self, i: int) -> Pose:
        return Pose(index=int(self.index[i]), timestamp=float(self.timestamps[i]),
                    root_translation=self.root_translation[i].copy(),
                    rotations=self.rotations[i].copy(), joints=self.joints[i].copy())

    def poses(self) -> list[Pose]:
        return [self.pose(i) for i in range(len(self))]


@dataclass
class _Heading:
    theta: float  # radians about +Z, 0 = facing -Y
    velocity: tuple[float, float]  # low-passed horizontal velocity of the head, m/s
    head: tuple[float, float]  # last head position (horizontal)
    meas: float  # last raw heading measurement
    rate: float = 0.0  # low-passed rate of the measurement, rad/s
    sway: tuple[float, float] | None = None  # low-passed head offset from over the feet, m
    feet: tuple[float, float, float, float] | None = None  # last feet positions (l x, y, r)
    foot_speed: float = 0.0  # low-passed speed of the faster foot, m/s
    left: tuple[float, float] = (0.0, 0.0)  # low-passed left cue of feet and hands layouts


@dataclass
class _History:
    heading: _Heading
    parts: np.ndarray  # (5, 3) the last filled part positions
    timestamp: float
    pose: Pose | None = None


class BodySolver:
    """Heuristic IK from five part centres to a ``Pose`` on ``skeleton``.

    Live: ``solve(points)`` once per frame (the solver remembers the previous frame; pass
    ``previous`` to continue from another pose, ``reset()`` to start a new take). Offline:
    ``solve_take(points)`` solves a whole take, vectorised. ``last_residuals`` holds the
    unreached distance per limb (``LIMB_NAMES``) of the last ``solve``.
    """

    def __init__(self, skeleton: Skeleton, config: SolverConfig | None = None):
        self.skeleton = skeleton
        self.config = config or SolverConfig()
        self._prepare()
        self.reset()

    def reset(self) -> None:
        self._history: _History | None = None
        self.last_residuals = np.zeros(4)

    # -- rest-pose constants ----------------------------------------------------------------
    def _prepare(self) -> None:
        s, c = self.skeleton, self.config
        rest, H = s.rest, s.height
        centres = part_centres(rest, H)
        self.rest_parts = centres
        self.r0 = rest[J["humanoid_root"]].copy()
        self.feet0 = centres[list(FEET)].mean(axis=0)
        self._sway_rest = tuple(float(x) for x in (centres[HEAD] - self.feet0)[:2])
        self.head_from_root = centres[HEAD] - self.r0
        self.trunk_length = float(np.linalg.norm(self.head_from_root))
        # The trunk as two bones, root -> vl5 -> head centre (the head rigid on the chest).
        vl5 = rest[J["vl5"]]
        a0, b0 = vl5 - self.r0, centres[HEAD] - vl5
        self.pelvis_length, self.chest_length = float(np.linalg.norm(a0)), float(
            np.linalg.norm(b0))
        a0, b0 = a0 / self.pelvis_length, b0 / self.chest_length
        n0 = _unit(np.cross(a0, b0))  # the spine's rest bend axis (+X: vl5 lies behind)
        self.spine_axis = n0
        self.spine_flex0 = float(np.arctan2(np.linalg.norm(np.cross(a0, b0)), np.dot(a0, b0)))
        self.pelvis_rest_t = _frames(a0, n0).T.copy()
        self.chest_rest_t = _frames(b0, n0).T.copy()
        lp, lc = self.pelvis_length, self.chest_length
        self.trunk_reach = 0.999 * (lp + lc)  # root-head distance, spine straight
        gamma = np.pi - self.spine_flex0 - c.spine_flexion_limit  # interior angle at vl5
        self.trunk_fold = float(np.sqrt(max(lp * lp + lc * lc - 2 * lp * lc * np.cos(gamma),
                                            (lc - lp) ** 2 + 1e-6)))  # spine fully bent
        self.pelvis_offsets_t = (rest[list(PELVIS)] - self.r0).T.copy()  # (3, 3)
        self.chest_offsets_t = (rest[list(CHEST)] - vl5).T.copy()  # (3, 3)
        idx = np.array([[J[a], J[b], J[e]] for a, b, e in LIMBS])
        self.limb_idx = idx
        upper = rest[idx[:, 1]] - rest[idx[:, 0]]
        lower = rest[idx[:, 2]] - rest[idx[:, 1]]
        self.l1 = np.linalg.norm(upper, axis=1)
        self.l2 = np.linalg.norm(lower, axis=1)
        hand = HAND_CENTRE_FROM_WRIST * RATIOS["hand"] * H
        self.reach2 = self.l2 + np.array([hand, hand, 0.0, 0.0])  # arms reach the hand centre
        self.wrist_share = (self.l2 / self.reach2)[:, None]
        # The legs' hip-ankle distance at the rest bend, and straight.
        self.leg_rest = np.linalg.norm(rest[idx[2:, 2]] - rest[idx[2:, 0]], axis=1)
        self.leg_max = 0.999 * (self.l1[2:] + self.l2[2:])
        a0, b0 = upper / self.l1[:, None], lower / self.l2[:, None]
        n0 = _unit(np.cross(a0, b0))  # the rest bend axis: knees +X, elbows -X
        self.hinge_axis = n0
        self.flex0 = np.arctan2(np.linalg.norm(np.cross(a0, b0), axis=1), np.sum(a0 * b0, 1))
        self.upper_rest_t = np.swapaxes(_frames(a0, n0), -1, -2)  # (4, 3, 3) F(a0, n0)^T
        self.shank_rest = _frames(b0[2:], n0[2:])  # (2, 3, 3) F(b0, n0) of the shanks
        # Vectors turned by the heading alone (columns, V_* order): root from the feet
        # centroid, head from the root, ankles from the foot centres, toes from the ankles,
        # knee poles, hips from the root, the feet's pitch axes, backwards (the spine's pole).
        fwd, kout = c.knee_pole
        knee = _unit(np.array([[kout, -fwd, 0.0], [-kout, -fwd, 0.0]]))
        ankles = [rest[a] - centres[f] for (a, _), f in zip(FOOT_JOINTS, FEET, strict=True)]
        toes = [rest[m] - rest[a] for a, m in FOOT_JOINTS]
        hips = [rest[J[h]] - self.r0 for h in ("l_hip", "r_hip")]
        pitch_axes = [_unit(np.cross(UP, t)) for t in toes]  # toes down about these
        self.yaw_vectors = np.stack([self.r0 - self.feet0, self.head_from_root, *ankles, *toes,
                                     *knee, *hips, *pitch_axes, [0.0, 1.0, 0.0]], axis=1)
        # Elbow poles and fallbacks (columns) in the chest's frame (forward -Y, left +X).
        back, down, out = c.elbow_pole
        elbow = _unit(np.array([[out, back, -down], [-out, back, -down]]))
        self.trunk_vectors = np.concatenate([elbow, [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]]).T
        self.upper_idx = idx[:, 0]
        self.middle_idx = idx[:, 1]
        self.end_idx = idx[:, 2]
        self.ankle_idx = idx[2:, 2]
        self.mtp_idx = np.array([m for _, m in FOOT_JOINTS])
        self.foot_length = RATIOS["foot"] * H

        def vecs(a):
            return tuple(tuple(float(x) for x in v) for v in np.asarray(a))

        def mats(a):
            return tuple(tuple(float(x) for x in m.ravel()) for m in np.asarray(a))

        self._frame_constants = FrameConstants(
            config=c, height=H, trunk_length=self.trunk_length, pelvis_length=self.pelvis_length,
            chest_length=self.chest_length, trunk_reach=self.trunk_reach,
            trunk_fold=self.trunk_fold, spine_axis=tuple(map(float, self.spine_axis)),
            spine_flex0=self.spine_flex0, pelvis_rest_t=mats([self.pelvis_rest_t])[0],
            chest_rest_t=mats([self.chest_rest_t])[0], foot_length=self.foot_length,
            leg_rest=tuple(map(float, self.leg_rest)), leg_max=tuple(map(float, self.leg_max)),
            yaw_vectors=vecs(self.yaw_vectors.T),
            pelvis_offsets=vecs(self.pelvis_offsets_t.T),
            chest_offsets=vecs(self.chest_offsets_t.T), trunk_vectors=vecs(self.trunk_vectors.T),
            l1=tuple(map(float, self.l1)), reach2=tuple(map(float, self.reach2)),
            l2=tuple(map(float, self.l2)), wrist_share=tuple(map(float, self.wrist_share[:, 0])),
            flex0=tuple(map(float, self.flex0)), hinge_axis=vecs(self.hinge_axis),
            upper_rest_t=mats(self.upper_rest_t), shank_rest=mats(self.shank_rest),
            pelvis_idx=PELVIS, chest_idx=CHEST, upper_idx=tuple(map(int, self.upper_idx)),
            middle_idx=tuple(map(int, self.middle_idx)), end_idx=tuple(map(int, self.end_idx)),
            ankle_idx=tuple(map(int, self.ankle_idx)), mtp_idx=tuple(map(int, self.mtp_idx)))

    # -- public API ---------------------------------------------------------------------------
    def solve(self, points: BodyPoints, previous: Pose | None = None) -> Pose:
        """The pose for one frame, continuing from ``previous`` (default: the last solve)."""
        hist = self._history
        if previous is not None and (hist is None or hist.pose is not previous):
            head = part_centres(previous.joints, self.skeleton.height)[HEAD, :2]
            theta = pose_heading(previous)
            hist = _History(heading=_Heading(theta, (0.0, 0.0), (float(head[0]), float(head[1])),
                                             theta, left=(math.cos(theta), math.sin(theta))),
                            parts=part_centres(previous.joints, self.skeleton.height),
                            timestamp=float(previous.timestamp), pose=previous)
        positions = np.asarray(points.positions, dtype=np.float64).reshape(1, 5, 3)
        t = float(points.timestamp)
        if hist is None and np.isnan(positions).any(axis=2).all():
            # Nothing seen yet: the rest pose (the history stays empty).
            self.last_residuals = np.zeros(4)
            return Pose(index=int(points.index), timestamp=t,
                        root_translation=self.skeleton.rest[0].copy(),
                        rotations=kin.identity(N_JOINTS), joints=self.skeleton.rest.copy())
        if hist is None:
            filled = self._fill_first(positions[0])
            heading = None
            dt = 1.0 / self.config.frame_rate
        else:
            filled = self._fill_from(positions[0], hist.parts)
            heading = hist.heading
            dt = t - hist.timestamp
            if not dt > 0:
                dt = 1.0 / self.config.frame_rate
        q = filled.tolist()
        heading = self._sway_step(self._heading_step(heading, q, dt), heading, q, dt)
        root, rotations, joints, residuals = solve_frame(self._frame_constants, q,
                                                         heading.theta, heading.sway)
        pose = Pose(index=int(points.index), timestamp=t, root_translation=root,
                    rotations=rotations, joints=joints)
        self.last_residuals = residuals
        self._history = _History(heading=heading, parts=filled, timestamp=t, pose=pose)
        return pose

    def solve_take(self, points: Sequence[BodyPoints] | None = None, *,
                   positions: np.ndarray | None = None,
                   timestamps: np.ndarray | None = None) -> TakeSolution:
        """Solve a whole take: ``BodyPoints`` or arrays (T, 5, 3) positions, (T,) seconds.

        Independent of the solver's live state (``solve``); the same heuristics.
        """
        if points is not None:
            positions = np.array([p.positions for p in points], dtype=np.float64)
            timestamps = np.array([p.timestamp for p in points], dtype=np.float64)
            index = np.array([p.index for p in points], dtype=np.int64)
        else:
            positions = np.asarray(positions, dtype=np.float64)
            if timestamps is None:
                timestamps = np.arange(len(positions)) / self.config.frame_rate
            timestamps = np.asarray(timestamps, dtype=np.float64)
            index = np.arange(len(positions))
        n = len(positions)
        if n == 0:
            empty = np.zeros((0,))
            return TakeSolution(index=index, timestamps=empty, root_translation=np.zeros((0, 3)),
                                rotations=np.zeros((0, N_JOINTS, 4)),
                                joints=np.zeros((0, N_JOINTS, 3)), heading=empty,
                                residuals=np.zeros((0, 4)))
        filled = self._fill_take(positions)
        dts = np.diff(timestamps, prepend=timestamps[0])
        dts = np.where(dts > 0, dts, 1.0 / self.config.frame_rate)
        theta = np.empty(n)
        sway = np.empty((n, 2))
        heading = None
        for i, (q, dt) in enumerate(zip(filled.tolist(), dts.tolist(), strict=True)):
            heading = self._sway_step(self._heading_step(heading, q, dt), heading, q, dt)
            theta[i] = heading.theta
            sway[i] = heading.sway
        root, rot, joints, res = self._solve_arrays(filled, theta, sway)
        return TakeSolution(index=index, timestamps=timestamps, root_translation=root,
                            rotations=rot, joints=joints, heading=theta, residuals=res)

    # -- lost parts -------------------------------------------------------------------------
    def _anchor_offsets(self, theta: float) -> np.ndarray:
        """Rest offsets of each part from its anchor, turned to heading ``theta``."""
        rz = _yaw_matrices(np.asarray(theta))
        rp = self.rest_parts
        off = np.empty((5, 3))
        off[HEAD] = rp[HEAD] - self.feet0
        off[L_HAND], off[R_HAND] = rp[L_HAND] - rp[HEAD], rp[R_HAND] - rp[HEAD]
        off[L_FOOT], off[R_FOOT] = rp[L_FOOT] - rp[R_FOOT], rp[R_FOOT] - rp[L_FOOT]
        return off @ rz.T

    def _fill_first(self, p: np.ndarray) -> np.ndarray:
        """Parts never seen: at their rest offsets from the seen ones (facing -Y)."""
        p = p.copy()
        lost = np.isnan(p).any(axis=1)
        if not lost.any():
            return p
        if lost.all():
            return self.rest_parts.copy()
        theta = 0.0
        if not lost[L_FOOT] and not lost[R_FOOT]:
            v = p[L_FOOT] - p[R_FOOT]
            theta = math.atan2(v[1], v[0])
        off = self._anchor_offsets(theta)
        for f, other in ((L_FOOT, R_FOOT), (R_FOOT, L_FOOT)):
            if lost[f] and not lost[other]:
                p[f] = p[other] + off[f]
        if lost[L_FOOT] and lost[R_FOOT]:  # from the head (or a hand) downwards
            top = p[HEAD] if not lost[HEAD] else (
                p[next(h for h in HANDS if not lost[h])] - off[next(h for h in HANDS
                                                                   if not lost[h])])
            base = top - off[HEAD]
            p[L_FOOT] = base + 0.5 * off[L_FOOT]
            p[R_FOOT] = base + 0.5 * off[R_FOOT]
        if lost[HEAD]:
            p[HEAD] = p[list(FEET)].mean(axis=0) + off[HEAD]
        for h in HANDS:
            if lost[h]:
                p[h] = p[HEAD] + off[h]
        return p

    @staticmethod
    def _fill_from(p: np.ndarray, prev: np.ndarray) -> np.ndarray:
        """Lost parts from the previous frame: feet hold, head follows the feet, hands the
        head (the order matters: each anchor is filled before it is used)."""
        lost = np.isnan(p).any(axis=1)
        if not lost.any():
            return p.copy()
        p = p.copy()
        for f in FEET:
            if lost[f]:
                p[f] = prev[f]
        if lost[HEAD]:
            p[HEAD] = prev[HEAD] + p[list(FEET)].mean(axis=0) - prev[list(FEET)].mean(axis=0)
        for h in HANDS:
            if lost[h]:
                p[h] = prev[h] + p[HEAD] - prev[HEAD]
        return p

    def _fill_take(self, positions: np.ndarray) -> np.ndarray:
        """``_fill_from`` over a whole take, vectorised (telescoped anchor displacements)."""
        p = positions.copy()
        lost = np.isnan(p).any(axis=2)
        if not lost.any():
            return p
        n = len(p)
        first = int(np.argmax(~lost.all(axis=1))) if (~lost).any() else n
        if first == n:
            return np.broadcast_to(self.rest_parts, p.shape).copy()
        p[first] = self._fill_first(p[first])
        lost[first] = False
        frames = np.arange(n)

        def last_seen(part: int) -> np.ndarray:
            seen = np.where(~lost[:, part], frames, 0)
            return np.maximum.accumulate(seen)

        for f in FEET:
            k = last_seen(f)
            p[:, f] = p[k, f]
        feet = p[:, list(FEET)].mean(axis=1)
        k = last_seen(HEAD)
        p[:, HEAD] = p[k, HEAD] + feet - feet[k]
        for h in HANDS:
            k = last_seen(h)
            p[:, h] = p[k, h] + p[:, HEAD] - p[k, HEAD]
        p[:first] = p[first]
        return p

    # -- heading ------------------------------------------------------------------------------
    def _heading_step(self, state: _Heading | None, p: list, dt: float) -> _Heading:
        """The heading for one frame from the parts' layout (``p``: the five filled parts
        as lists of floats), the travel and the history.

        Cues, each a unit "left" direction on the floor with a weight:

        * the feet's layout ``l_foot - r_foot``, weighted by its agreement with the current
          heading and by how close together the feet are (a stride swings it by up to 90
          degrees, while feet side by side are exactly lateral);
        * the hands' layout ``l_hand - r_hand`` when both hands hang low and apart (a raised
          or crossed hand says nothing about the shoulders' line);
        * while walking, the travel direction of the head (people walk forwards, or
          backwards; travel across the heading, a side step, is ignored), forwards along
          the low-passed layouts of feet and hands (``left``, sign-definite);
        * the previous heading itself (temporal continuity), turned round first when
          ``left``, this frame's layouts and the hands' layout all point more than
          ``flip_angle`` from it.

        The measurement is their robust circular mean (Cauchy weights, scale
        ``heading_cue_scale``), started from the candidate of least robust cost so that
        cues that agree with each other win over a stale heading; it is then low-passed with
        a time constant that is short when standing (hands and feet are then exact) and
        longer when walking (arm swing).
        """
        c = self.config
        hx, hy, hz = p[HEAD]
        (lhx, lhy, lz), (rhx, rhy, rz) = p[L_HAND], p[R_HAND]
        fx, fy = p[L_FOOT][0] - p[R_FOOT][0], p[L_FOOT][1] - p[R_FOOT][1]
        gx, gy = lhx - rhx, lhy - rhy
        nf, ng = math.hypot(fx, fy), math.hypot(gx, gy)
        H = self.skeleton.height
        cues: list[tuple[float, float, float]] = []  # (x, y, weight) of unit left vectors
        low = (hz - max(lz, rz)) / H  # the higher hand's depth below the head
        lo, full = c.hands_below_head
        hand_w = c.hand_heading_weight * min(max((low - lo) / (full - lo), 0.0), 1.0)
        if c.hands_level < 1.0:  # both hands at about one height (none raised alone)
            hand_w *= max(1.0 - abs(lz - rz) / (c.hands_level * H), 0.0)
        hands = hand_w > 0.0 and ng > c.min_hand_spread
        if hands:
            cues.append((gx / ng, gy / ng, hand_w))
        foot_w = 0.0
        if nf > 1e-6:
            spread = max(nf / H - c.feet_apart, 0.0) / c.feet_apart
            foot_w = c.foot_heading_weight / (1.0 + spread * spread)
        # The body's left, sign-definite: this frame's layouts of feet and hands, and their
        # low-pass (a stride swings the feet's layout to either side in turn).
        ix = foot_w * fx / nf if foot_w > 0.0 else 0.0
        iy = foot_w * fy / nf if foot_w > 0.0 else 0.0
        if hands:
            ix += hand_w * gx / ng
            iy += hand_w * gy / ng
        lx, ly = ix, iy
        vx = vy = walking = 0.0
        if state is not None:
            a_l = dt / (c.left_time_constant + dt)
            lx, ly = state.left
            lx += a_l * (ix - lx)
            ly += a_l * (iy - ly)
            prev_theta, prev_meas = state.theta, state.meas
            px, py = math.cos(prev_theta), math.sin(prev_theta)
            # A heading whose left the layouts, their low-pass and the hands' own layout
            # all point away from (by more than flip_angle) is backwards: turned round.
            # (The hands are needed: the feet alone, exchanged by a 2D tracker or crossed
            # in a step, would spin the body round.)
            cf = math.cos(c.flip_angle)
            nl, ni = math.hypot(lx, ly), math.hypot(ix, iy)
            if (hands and nl > 1e-9 and ni > 1e-9 and lx * px + ly * py < cf * nl
                    and ix * px + iy * py < cf * ni and gx * px + gy * py < cf * ng):
                prev_theta = float(_wrap(prev_theta + math.pi))
                prev_meas = float(_wrap(prev_meas + math.pi))
                px, py = -px, -py
            # Travel: the head's horizontal velocity, low-passed (it sways with the steps).
            a_v = dt / (c.velocity_time_constant + dt)
            vx, vy = state.velocity
            vx += a_v * ((hx - state.head[0]) / dt - vx)
            vy += a_v * ((hy - state.head[1]) / dt - vy)
            speed = math.hypot(vx, vy)
            walking = min(max((speed - c.travel_speed) / c.travel_speed, 0.0), 1.0)
            if walking > 0.0:
                sx, sy = -vy / speed, vx / speed  # the travel direction turned to the left
                # Forwards or backwards along the heading or the hands' layout; travel
                # across both (a side step) does not count.
                along = max(abs(sx * px + sy * py),
                            abs(sx * gx + sy * gy) / ng if hand_w > 0.0 and ng > 1e-6 else 0.0)
                gate = min(max((along - c.travel_gate_cos[0])
                               / (c.travel_gate_cos[1] - c.travel_gate_cos[0]), 0.0), 1.0)
                # Forwards or backwards: from the sign-definite left (a heading off by more
                # than 90 degrees would otherwise be pushed to 180), else from the heading.
                side = sx * lx + sy * ly
                k = math.copysign(1.0, side if abs(side) > 1e-9 else sx * px + sy * py)
                if gate > 0.0:
                    cues.append((k * sx, k * sy, c.travel_heading_weight * walking * gate))
            cues.append((px, py, c.heading_prior_weight))
        if foot_w > 0.0:
            foot_w *= 1.0 - c.walking_foot_discount * walking
            if state is not None:
                agree = (fx * px + fy * py) / nf
                foot_w *= max(agree, 0.0) ** c.agreement_power
            cues.append((fx / nf, fy / nf, foot_w))
        if not cues:
            theta = 0.0 if state is None else prev_theta
            return _Heading(theta=theta, velocity=(vx, vy), head=(hx, hy), meas=theta,
                            left=(lx, ly))
        # Disagreements as squared chords 2 (1 - cos r), which is r^2 for small angles.
        scale = 2.0 / c.heading_cue_scale ** 2
        best, mx, my = math.inf, 1.0, 0.0
        for cx, cy, _ in cues:  # the candidate of least robust cost starts the iteration
            total = 0.0
            for x, y, w in cues:
                total += w * math.log1p((1.0 - cx * x - cy * y) * scale)
            if total < best:
                best, mx, my = total, cx, cy
        for _ in range(3):  # iteratively reweighted circular mean
            sx = sy = 0.0
            for x, y, w in cues:
                w = w / (1.0 + (1.0 - mx * x - my * y) * scale)
                sx += w * x
                sy += w * y
            n = math.hypot(sx, sy)
            if n < 1e-12:
                break
            mx, my = sx / n, sy / n
        meas = math.atan2(my, mx)
        if state is None:
            return _Heading(theta=meas, velocity=(vx, vy), head=(hx, hy), meas=meas,
                            left=(lx, ly))
        # One-Euro on the heading: smooth when it holds still, little lag when it turns.
        rate = state.rate + _alpha(c.heading_rate_cutoff, dt) * (
            _wrap(meas - prev_meas) / dt - state.rate)
        cutoff = (c.heading_cutoff + walking * (c.walking_cutoff - c.heading_cutoff)
                  + c.heading_beta * abs(rate))
        theta = float(_wrap(prev_theta + _alpha(cutoff, dt) * _wrap(meas - prev_theta)))
        return _Heading(theta=theta, velocity=(vx, vy), head=(hx, hy), meas=meas, rate=rate,
                        left=(lx, ly))

    def _sway_step(self, state: _Heading, previous: _Heading | None, p: list,
                   dt: float) -> _Heading:
        """The head's horizontal offset from its rest place over the feet, for the root.

        The root is placed from it (``_solve_arrays``). Standing, it is taken as it is: the
        pelvis stays over the feet while the trunk leans (the paper's rule). While the feet
        step (the faster foot's low-passed speed above ``stepping_speed``) it is low-passed
        (``sway_time_constant``): a stride swings the feet's centroid back and forth under a
        steady trunk.
        """
        c = self.config
        ct, st = math.cos(state.theta), math.sin(state.theta)
        v = self._sway_rest  # rest head minus rest feet centroid, horizontal
        lx, ly, _ = p[L_FOOT]
        rx, ry, _ = p[R_FOOT]
        dx = p[HEAD][0] - 0.5 * (lx + rx) - (ct * v[0] - st * v[1])
        dy = p[HEAD][1] - 0.5 * (ly + ry) - (st * v[0] + ct * v[1])
        state.feet = (lx, ly, rx, ry)
        if previous is None or previous.sway is None or previous.feet is None:
            state.sway = (dx, dy)  # no history: start from this frame
            state.foot_speed = 0.0
            return state
        f = previous.feet
        speed = max(math.hypot(lx - f[0], ly - f[1]), math.hypot(rx - f[2], ry - f[3])) / dt
        fs = previous.foot_speed
        fs += dt / (c.foot_speed_time_constant + dt) * (speed - fs)
        state.foot_speed = fs
        stepping = min(max((fs - c.stepping_speed) / c.stepping_speed, 0.0), 1.0)
        a = dt / (c.sway_time_constant * stepping + dt)
        sx, sy = previous.sway
        state.sway = (sx + a * (dx - sx), sy + a * (dy - sy))
        return state

    # -- the per-frame geometry, vectorised over frames -------------------------------------
    def _solve_arrays(self, p: np.ndarray, theta: np.ndarray, sway: np.ndarray):
        """Root (T, 3), rotations (T, 18, 4), joints (T, 18, 3), residuals (T, 4).

        ``theta`` (T,) the headings, ``sway`` (T, 2) the head's offsets from over the feet
        (``_sway_step``). ``ik_frame.solve_frame`` is the same for one frame.
        """
        c = self.config
        n = len(p)
        rz = _yaw_matrices(theta)  # (T, 3, 3): the heading
        yv = np.swapaxes(rz @ self.yaw_vectors, 1, 2)  # (T, 13, 3)
        head = p[:, HEAD]
        # 1. The root, horizontally: over the feet (a share root_under_head of the head's
        #    offset from there moves it under the head), at most 0.95 trunk lengths from
        #    under the head.
        root = head - yv[:, V_HEAD]
        root[:, :2] -= (1.0 - c.root_under_head) * sway
        off = head[:, :2] - root[:, :2]
        rho2 = off[:, 0] ** 2 + off[:, 1] ** 2
        lim2 = (0.95 * self.trunk_length) ** 2
        if np.any(rho2 > lim2):
            k = np.sqrt(np.minimum(lim2 / np.maximum(rho2, 1e-12), 1.0))[:, None]
            root[:, :2] = head[:, :2] - k * off
            rho2 = np.minimum(rho2, lim2)
        # 2. The feet: soles along the heading, flat unless the foot is raised above the
        #    other (then it pitches on its ball behind the body, on its heel in front).
        fwd = np.stack([np.sin(theta), -np.cos(theta)], axis=-1)
        lift = np.maximum(p[:, 3:5, 2] - p[:, [4, 3], 2] - c.foot_lift_dead_zone, 0.0)
        along = np.einsum("tfi,ti->tf", p[:, 3:5, :2] - root[:, None, :2], fwd)
        pivot = np.where(along < 0.0, c.toe_pivot, -c.heel_pivot) * self.foot_length
        smax = math.sin(c.max_foot_pitch)
        beta = np.arcsin(np.clip(lift / pivot, -smax, smax)) * np.minimum(
            np.abs(along) / c.foot_pitch_full, 1.0)
        pitch = _axis_rotations(yv[:, V_FOOT_AXIS:V_FOOT_AXIS + 2], beta)  # (T, 2, 3, 3)
        to_ankle = np.einsum("tfij,tfj->tfi", pitch, yv[:, V_ANKLE:V_ANKLE + 2])
        to_toe = np.einsum("tfij,tfj->tfi", pitch, yv[:, V_TOE:V_TOE + 2])
        ankles = p[:, 3:5] + to_ankle
        # 3. The root's height: a share from the legs (the lower of the heights at which each
        #    leg, at its rest bend or else straight, reaches its ankle from a level pelvis),
        #    the rest from the head with the trunk at its rest length, the spine's part at
        #    most lean_drop x the head's horizontal offset (a squat's drop is the knees');
        #    all from the legs for a bend (head far off or below the hips); then within the
        #    spine's reach of the head (straight .. bent to its limit, above or below it),
        #    the hips not below the higher ankle.
        z_head = head[:, 2] - np.sqrt(self.trunk_length ** 2 - rho2)
        hips = root[:, None, :2] + yv[:, V_HIP:V_HIP + 2, :2]
        d2 = np.sum((hips - ankles[..., :2]) ** 2, axis=-1)
        up = np.where(d2 < self.leg_rest ** 2, np.sqrt(np.maximum(self.leg_rest ** 2 - d2, 0.0)),
                      np.sqrt(np.maximum(self.leg_max ** 2 - d2, 0.0)))
        z_leg = np.where(d2 < self.leg_max ** 2,
                         ankles[..., 2] + up - yv[:, V_HIP:V_HIP + 2, 2], np.inf).min(axis=1)
        z_leg = np.where(np.isfinite(z_leg), z_leg, z_head)
        H = self.skeleton.height
        lean = np.sqrt(sway[:, 0] ** 2 + sway[:, 1] ** 2)
        lo, hi = c.bend_lean
        bend = (lean / H - lo) / (hi - lo)
        lo, hi = c.bend_below_hips
        below = (z_leg + yv[:, V_HIP, 2] - head[:, 2]) / H
        bend = np.clip(np.maximum(bend, (below - lo) / (hi - lo)), 0.0, 1.0)
        gap = z_leg - z_head
        take = c.legs_share * gap
        take = np.where(gap > 0.0, np.minimum(take, c.trunk_drop * H + c.lean_drop * lean), take)
        z = z_head + take + bend * (gap - take)
        # Within the spine's reach of the head, below it or (folded, the head below the
        # hips) above it; the hips never below the higher ankle.
        reach = np.sqrt(self.trunk_reach ** 2 - rho2)
        z = np.clip(z, head[:, 2] - reach, head[:, 2] + reach)
        fold = np.sqrt(np.maximum(self.trunk_fold ** 2 - rho2, 0.0))
        z = np.where(z > head[:, 2], np.maximum(z, head[:, 2] + fold),
                     np.minimum(z, head[:, 2] - fold))
        z = np.maximum(z, ankles[..., 2].max(axis=1) - yv[:, V_HIP, 2])
        root[:, 2] = z
        # 4. The trunk: two bones root -> vl5 -> head centre, the spine bending backwards
        #    (vl5 behind the root-head line, as at rest: the pole is that line x the left,
        #    the back on top when folded past the horizontal); pelvis and chest follow.
        left = np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=-1)
        back = _unit(_cross(_unit(head - root), left))
        tt = _two_bone(root, head, np.full(n, self.pelvis_length), np.full(n, self.chest_length),
                       back, np.broadcast_to(UP, (n, 3)), c.pole_fallback_below, 1e-6)
        vl5 = tt.middle
        w_pelvis = _frames((vl5 - root) / self.pelvis_length, tt.axis) @ self.pelvis_rest_t
        w_chest = _frames((tt.end - vl5) / self.chest_length, tt.axis) @ self.chest_rest_t
        pelvis = root[:, None] + np.swapaxes(w_pelvis @ self.pelvis_offsets_t, 1, 2)
        chest = vl5[:, None] + np.swapaxes(w_chest @ self.chest_offsets_t, 1, 2)
        tv = np.swapaxes(w_chest @ self.trunk_vectors, 1, 2)  # (T, 4, 3) elbow poles
        # 5. The four limbs at once: arms to the hand centres, legs to the ankles.
        upper = np.concatenate([chest[:, 1:], pelvis[:, 1:]], axis=1)
        target = np.concatenate([p[:, 1:3], ankles], axis=1)
        pole = np.concatenate([tv[:, :2], yv[:, V_KNEE_POLE:V_KNEE_POLE + 2]], axis=1)
        fallback = np.concatenate([tv[:, 2:], np.broadcast_to(UP, (n, 2, 3))], axis=1)
        tb = _two_bone(upper, target, np.broadcast_to(self.l1, (n, 4)),
                       np.broadcast_to(self.reach2, (n, 4)), pole, fallback,
                       c.pole_fallback_below, 1e-6)
        mid = tb.middle
        ends = mid + (tb.end - mid) * self.wrist_share  # wrists short of the hand centres
        # 6. Rotations. Shoulders and hips: frames (bone, bend axis) in the chest's and the
        #    pelvis's frames; ankles: the foot in the shank's frame; hinges for the rest.
        parent = np.stack([w_chest, w_chest, w_pelvis, w_pelvis], axis=1)  # (T, 4, 3, 3)
        bone = (mid - upper) / self.l1[:, None]
        loc_bone = np.einsum("tkji,tkj->tki", parent, bone)
        loc_axis = np.einsum("tkji,tkj->tki", parent, tb.axis)
        m_upper = _frames(loc_bone, loc_axis) @ self.upper_rest_t  # (T, 4, 3, 3)
        shank = (tb.end[:, 2:] - mid[:, 2:]) / self.l2[2:, None]
        foot = pitch @ rz[:, None]  # (T, 2, 3, 3) world rotations of the feet
        m_ankle = self.shank_rest @ np.swapaxes(_frames(shank, tb.axis[:, 2:]), -1, -2) @ foot
        q = kin.from_matrix(np.concatenate([w_pelvis[:, None], m_upper, m_ankle], axis=1))
        half = 0.5 * (tb.flexion - self.flex0)
        hinge = np.concatenate([np.cos(half)[..., None],
                                np.sin(half)[..., None] * self.hinge_axis], axis=-1)
        half = 0.5 * (tt.flexion - self.spine_flex0)
        spine = np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * self.spine_axis],
                               axis=-1)
        rotations = np.empty((n, N_JOINTS, 4))
        rotations[:] = kin.IDENTITY
        rotations[:, 0] = q[:, 0]
        rotations[:, J["vl5"]] = spine
        rotations[:, self.upper_idx] = q[:, 1:5]
        rotations[:, self.middle_idx] = hinge
        rotations[:, self.ankle_idx] = q[:, 5:]
        joints = np.empty((n, N_JOINTS, 3))
        joints[:, 0] = root
        joints[:, list(PELVIS)] = pelvis
        joints[:, J["vl5"]] = vl5
        joints[:, list(CHEST)] = chest
        joints[:, self.middle_idx] = mid
        joints[:, self.end_idx] = ends
        joints[:, self.mtp_idx] = ends[:, 2:] + to_toe
        return root, rotations, joints, tb.residual


def pose_heading(pose: Pose) -> float:
    """The heading (radians about +Z, 0 = facing -Y) of a pose, from its joints."""
    return float(heading_of_joints(pose.joints))


def heading_of_joints(joints: np.ndarray) -> np.ndarray:
    """Headings (...,) of joint sets (..., 18, 3): the facing of hips and shoulders.

    The body's left is the sum of the hip and shoulder left-right vectors, projected on the
    floor; the heading is its angle from +X (so 0 faces -Y, pi/2 faces +X).
    """
    joints = np.asarray(joints, dtype=np.float64)
    left = (joints[..., J["l_hip"], :] - joints[..., J["r_hip"], :]
            + joints[..., J["l_shoulder"], :] - joints[..., J["r_shoulder"], :])
    return np.arctan2(left[..., 1], left[..., 0])
