"""The performer's geometry: analytic primitives hung off the 18 H-Anim joints. Pure (numpy).

Every primitive is placed from the joint centres alone (``(18, 3)`` world, metres) and the
performer's height H, so procedural and mocap-driven takes share one geometry:

* head: an ellipsoid centred at ``skeleton.part_centres`` (head), its long axis along the
  neck (vl5 -> skullbase), semi-axes 0.065 H (vertex to chin 0.130 H), 0.044 H wide,
  0.052 H deep. All skin (no hair), so its truth region is its skin region.
* hands: spheroids centred at the hand part centres, long axis along the forearm, semi-axes
  0.054 H (hand length 0.108 H) by 0.02 H. Skin.
* shoes: ellipsoids centred at the foot part centres, long axis heel -> toe
  (``skeleton.foot_ends``), semi-axes 0.076 H (foot length 0.152 H) by 0.03 H (half width)
  by 0.025 H (half height, so the sole rests on the floor in the rest pose).
* long sleeves (shirt colour): capsules shoulder -> elbow and elbow -> wrist, the forearm
  ending at the wrist so the sleeve does not cover the hand; a neck capsule; the chest is an
  ellipsoid between vl5 and the shoulders.
* pants: a pelvis ellipsoid, capsules hip -> knee and knee -> ankle (the cuff ends at the
  top of the shoe).

Labels (``LABELS``): 0 is "nothing of the performer"; 1..5 are the tracked parts in
``tracking.types.PARTS`` order (label = part index + 1); the others are clothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.skeleton import JOINT_INDEX, RATIOS, _foot_axes, part_centres
from ..tracking.types import PARTS

J = JOINT_INDEX
LABELS: tuple[str, ...] = (
    "background", *PARTS, "neck", "chest", "shoulders", "pelvis",
    "l_upper_arm", "l_forearm", "r_upper_arm", "r_forearm",
    "l_thigh", "l_shank", "r_thigh", "r_shank",
)
LABEL_INDEX = {n: i for i, n in enumerate(LABELS)}
MATERIAL: dict[str, str] = {
    "head": "skin", "l_hand": "skin", "r_hand": "skin", "l_foot": "shoes", "r_foot": "shoes",
    "neck": "shirt", "chest": "shirt", "shoulders": "shirt", "l_upper_arm": "shirt",
    "l_forearm": "shirt",
    "r_upper_arm": "shirt", "r_forearm": "shirt", "pelvis": "pants", "l_thigh": "pants",
    "l_shank": "pants", "r_thigh": "pants", "r_shank": "pants",
}

# Sizes as fractions of height.
HEAD_SEMI = (0.044, 0.052, 0.065)  # along left, forward, up
HAND_SEMI = (0.5 * RATIOS["hand"], 0.02, 0.02)  # along the forearm, then across
SHOE_SEMI = (0.5 * RATIOS["foot"], 0.030, 0.025)  # heel->toe, lateral, down
CHEST_SEMI = (0.105, 0.068)  # half width, half depth; the height follows the joints
PELVIS_SEMI = (0.1, 0.07, 0.075)
RADIUS = {"neck": 0.03, "shoulders": 0.036, "upper_arm": 0.028, "forearm": 0.022,
          "thigh": 0.045, "shank": 0.032}


@dataclass(frozen=True)
class Primitives:
    """One frame's primitives: ellipsoids and capsules with their labels."""

    ell_label: np.ndarray  # (E,) int
    ell_centre: np.ndarray  # (E, 3)
    ell_axes: np.ndarray  # (E, 3, 3): rows are unit axes
    ell_semi: np.ndarray  # (E, 3) semi-axis lengths along those rows
    cap_label: np.ndarray  # (C,) int
    cap_a: np.ndarray  # (C, 3)
    cap_b: np.ndarray  # (C, 3)
    cap_r: np.ndarray  # (C,)

    def frame(self, i: int) -> Primitives:
        """One frame of a batch made by ``performer_primitives`` on (F, 18, 3) joints."""
        return Primitives(self.ell_label, self.ell_centre[i], self.ell_axes[i],
                          self.ell_semi[i], self.cap_label, self.cap_a[i], self.cap_b[i],
                          self.cap_r[i])

    def bounds(self) -> np.ndarray:
        """(..., E + C, 8, 3) corners of each primitive's bounding box (world), ellipsoids
        first (one frame, or a batch of frames)."""
        s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        ell = (self.ell_centre[..., None, :]
               + np.einsum("nk,...ek,...ekd->...end", s, self.ell_semi, self.ell_axes))
        lo = np.minimum(self.cap_a, self.cap_b) - self.cap_r[..., None]
        hi = np.maximum(self.cap_a, self.cap_b) + self.cap_r[..., None]
        cap = np.where(s > 0, hi[..., None, :], lo[..., None, :])
        return np.concatenate([ell, cap], axis=-3)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1, keepdims=True)


def _frame(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rows (left, forward, up) (..., 3, 3), orthonormal, with ``up`` kept exactly."""
    up = _unit(up)
    left = _unit(left - _dot(left, up) * up)
    forward = np.cross(left, up)  # rest pose: left +X, up +Z -> forward -Y
    return np.stack([left, forward, up], axis=-2)


def performer_primitives(joints: np.ndarray, height: float) -> Primitives:
    """The performer's primitives for joint centres ``(..., 18, 3)``: one frame, or a batch
    of frames (then every array has the same leading axes; see ``Primitives.frame``)."""
    joints = np.asarray(joints, dtype=np.float64)
    H = float(height)
    lead = joints.shape[:-2]
    parts = part_centres(joints, H)
    jt = lambda name: joints[..., J[name], :]  # noqa: E731
    ls, rs = jt("l_shoulder"), jt("r_shoulder")
    shoulder_mid = 0.5 * (ls + rs)
    vl5, skull = jt("vl5"), jt("skullbase")
    trunk = _frame(ls - rs, shoulder_mid - vl5)
    head_axes = _frame(ls - rs, skull - vl5)
    t_left, t_fwd, t_up = trunk[..., 0, :], trunk[..., 1, :], trunk[..., 2, :]

    labels, centres, axes, semis = [], [], [], []

    def ell(name, centre, ax, semi):
        labels.append(LABEL_INDEX[name])
        centres.append(centre)
        axes.append(ax)
        semis.append(np.broadcast_to(np.asarray(semi, float) * H, lead + (3,)))

    ell("head", parts[..., 0, :], head_axes, HEAD_SEMI)
    for side, pi in (("l_", 1), ("r_", 2)):
        d = _unit(jt(side + "radiocarpal") - jt(side + "elbow"))
        a1 = _unit(np.where(np.abs(_dot(d, t_fwd)) < 0.95, np.cross(d, t_fwd),
                            np.cross(d, t_left)))
        ell(PARTS[pi], parts[..., pi, :], np.stack([d, a1, np.cross(d, a1)], axis=-2),
            HAND_SEMI)
    for side, pi in (("l_", 3), ("r_", 4)):
        f, down = _foot_axes(jt(side + "talocrural"), jt(side + "metatarsophalangeal_2"))
        ell(PARTS[pi], parts[..., pi, :], np.stack([f, np.cross(down, f), down], axis=-2),
            SHOE_SEMI)
    # The chest spans from just below vl5 to just above the shoulders (so it never reaches
    # the head, whatever the skeleton's proportions).
    top = shoulder_mid + t_up * 0.015 * H
    bottom = vl5 - t_up * 0.03 * H
    half = 0.5 * np.linalg.norm(top - bottom, axis=-1)
    chest_c = 0.5 * (top + bottom) + t_fwd * 0.03 * H
    chest_semi = np.stack(np.broadcast_arrays(CHEST_SEMI[0] * H, CHEST_SEMI[1] * H, half), -1)
    labels.append(LABEL_INDEX["chest"])
    centres.append(chest_c)
    axes.append(trunk)
    semis.append(chest_semi)
    lh, rh = jt("l_hip"), jt("r_hip")
    pelvis_axes = _frame(lh - rh, vl5 - jt("humanoid_root"))
    pelvis_c = (0.5 * (lh + rh) + pelvis_axes[..., 2, :] * 0.01 * H
                + pelvis_axes[..., 1, :] * 0.01 * H)
    ell("pelvis", pelvis_c, pelvis_axes, PELVIS_SEMI)

    clab, ca, cb, cr = [], [], [], []

    def cap(name, a, b, r):
        clab.append(LABEL_INDEX[name])
        ca.append(a)
        cb.append(b)
        cr.append(np.full(lead, r * H))

    up = head_axes[..., 2, :]
    cap("neck", shoulder_mid + t_up * 0.02 * H, skull - up * 0.02 * H, RADIUS["neck"])
    sh_in = t_up * -0.025 * H
    cap("shoulders", ls + sh_in, rs + sh_in, RADIUS["shoulders"])
    for side in ("l_", "r_"):
        s, e, w = (jt(side + n) for n in ("shoulder", "elbow", "radiocarpal"))
        cap(side + "upper_arm", s, e, RADIUS["upper_arm"])
        r = RADIUS["forearm"] * H
        cap(side + "forearm", e, w - _unit(w - e) * r, RADIUS["forearm"])
        hip, knee, ankle = (jt(side + n) for n in ("hip", "knee", "talocrural"))
        cap(side + "thigh", hip, knee, RADIUS["thigh"])
        r = RADIUS["shank"] * H
        cap(side + "shank", knee, ankle + _unit(knee - ankle) * 0.6 * r, RADIUS["shank"])

    n = len(lead)
    return Primitives(
        ell_label=np.array(labels), ell_centre=np.stack(centres, n),
        ell_axes=np.stack(axes, n), ell_semi=np.stack(semis, n), cap_label=np.array(clab),
        cap_a=np.stack(ca, n), cap_b=np.stack(cb, n), cap_r=np.stack(cr, n))
