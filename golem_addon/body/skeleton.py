"""The H-Anim 2.0 level-of-articulation-1 skeleton, in Golem's Z-up world. Pure (numpy).

The one definition of the skeleton: the rig asset, the studio's performer, the IK and the
exports all read it from here.

* 18 joints (``JOINTS``), parents in ``PARENT``; H-Anim 1.1 names in ``ALIASES_1_1``.
* The spec's frame is +Y up, +Z forward (the figure faces +Z), +X the figure's left.
  Golem's world is Blender's: Z up, and the figure faces -Y. ``spec_to_world`` maps
  (x, y, z)_spec -> (x, -z, y)_world: forward +Z -> -Y, up +Y -> +Z, left +X -> +X
  (a proper rotation, determinant +1).
* ``skeleton_for_height(H)`` scales the standard LOA1 figure (1.7504 m) to a performer of
  height H and sets the limb segments to the anthropometric ratios of Drillis and Contini
  (upper arm 0.186 H, forearm 0.146 H, thigh 0.245 H, shank 0.246 H), the same on both
  sides (the standard figure's small left/right asymmetries are averaged out).
* ``part_centres`` defines where the five tracked parts (head, hands, feet) sit relative to
  the joints; the studio renders its parts there and the IK inverts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BodyError

JOINTS: tuple[str, ...] = (
    "humanoid_root",
    "sacroiliac",
    "l_hip",
    "l_knee",
    "l_talocrural",
    "l_metatarsophalangeal_2",
    "r_hip",
    "r_knee",
    "r_talocrural",
    "r_metatarsophalangeal_2",
    "vl5",
    "skullbase",
    "l_shoulder",
    "l_elbow",
    "l_radiocarpal",
    "r_shoulder",
    "r_elbow",
    "r_radiocarpal",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}
N_JOINTS = len(JOINTS)

PARENT: dict[str, str | None] = {
    "humanoid_root": None,
    "sacroiliac": "humanoid_root",
    "l_hip": "sacroiliac",
    "l_knee": "l_hip",
    "l_talocrural": "l_knee",
    "l_metatarsophalangeal_2": "l_talocrural",
    "r_hip": "sacroiliac",
    "r_knee": "r_hip",
    "r_talocrural": "r_knee",
    "r_metatarsophalangeal_2": "r_talocrural",
    "vl5": "humanoid_root",
    "skullbase": "vl5",
    "l_shoulder": "vl5",
    "l_elbow": "l_shoulder",
    "l_radiocarpal": "l_elbow",
    "r_shoulder": "vl5",
    "r_elbow": "r_shoulder",
    "r_radiocarpal": "r_elbow",
}
# Parent index per joint (-1 for the root); parents always come before children.
PARENTS: np.ndarray = np.array(
    [-1 if PARENT[j] is None else JOINT_INDEX[PARENT[j]] for j in JOINTS], dtype=np.int64
)

# H-Anim 1.1 names where they differ from 2.0.
ALIASES_1_1: dict[str, str] = {
    "humanoid_root": "HumanoidRoot",
    "l_talocrural": "l_ankle",
    "r_talocrural": "r_ankle",
    "l_metatarsophalangeal_2": "l_midtarsal",
    "r_metatarsophalangeal_2": "r_midtarsal",
    "l_radiocarpal": "l_wrist",
    "r_radiocarpal": "r_wrist",
}
FROM_1_1: dict[str, str] = {v: k for k, v in ALIASES_1_1.items()}


def canonical_name(name: str) -> str:
    """An H-Anim 2.0 joint name from a 2.0 or 1.1 name; ValueError for anything else."""
    if name in JOINT_INDEX:
        return name
    if name in FROM_1_1:
        return FROM_1_1[name]
    raise ValueError(f"{name!r} is not an H-Anim LOA1 joint name (2.0 or 1.1)")


# Default joint centres of the standard LOA1 figure (spec frame, metres; Web3D example
# humanoid, identical in 1.1 and 2.0). The metatarsophalangeal centres come from the same
# example file; the field notes list the others.
DEFAULT_HEIGHT = 1.7504  # skull_vertex height of the standard figure
DEFAULT_CENTRES_SPEC: dict[str, tuple[float, float, float]] = {
    "humanoid_root": (0.0, 0.8240, 0.0277),
    "sacroiliac": (0.0, 0.9149, 0.0016),
    "l_hip": (0.0961, 0.9124, -0.0001),
    "l_knee": (0.1040, 0.4867, 0.0308),
    "l_talocrural": (0.1101, 0.0656, -0.0736),
    "l_metatarsophalangeal_2": (0.0824, 0.0064, -0.0040),
    "r_hip": (-0.0950, 0.9171, 0.0029),
    "r_knee": (-0.0867, 0.4913, 0.0318),
    "r_talocrural": (-0.0801, 0.0712, -0.0766),
    "r_metatarsophalangeal_2": (-0.0823, 0.0064, -0.0040),
    "vl5": (0.0028, 1.0568, -0.0776),
    "skullbase": (0.0044, 1.6209, 0.0236),
    "l_shoulder": (0.2029, 1.4376, -0.0387),
    "l_elbow": (0.2014, 1.1357, -0.0682),
    "l_radiocarpal": (0.1984, 0.8663, -0.0583),
    "r_shoulder": (-0.1907, 1.4407, -0.0325),
    "r_elbow": (-0.1949, 1.1388, -0.0620),
    "r_radiocarpal": (-0.1959, 0.8694, -0.0521),
}
DEFAULT_SITES_SPEC: dict[str, tuple[float, float, float]] = {
    "skull_vertex": (0.0050, 1.7504, 0.0055),
    "l_hand_tip": (0.2080, 0.6731, -0.0491),
    "l_calcaneus_posterior": (0.0974, 0.0259, -0.1171),
}

# Anthropometric segment lengths as fractions of height (Drillis and Contini, in Winter).
RATIOS: dict[str, float] = {
    "upper_arm": 0.186,
    "forearm": 0.146,
    "hand": 0.108,
    "thigh": 0.245,
    "shank": 0.246,
    "foot": 0.152,
    "shoulder_width": 0.259,
    "hip_width": 0.191,
    "head": 0.130,  # vertex to chin
    "ankle_height": 0.039,
}

SPEC_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
WORLD_UP = np.array([0.0, 0.0, 1.0])
WORLD_FORWARD = np.array([0.0, -1.0, 0.0])  # where the rest figure faces
WORLD_LEFT = np.array([1.0, 0.0, 0.0])  # the rest figure's own left


def spec_to_world(p) -> np.ndarray:
    """H-Anim spec coordinates (+Y up, +Z forward) to Golem's world (Z up, facing -Y)."""
    return np.asarray(p, dtype=np.float64) @ SPEC_TO_WORLD.T


def world_to_spec(p) -> np.ndarray:
    return np.asarray(p, dtype=np.float64) @ SPEC_TO_WORLD


# Limb chains whose segment lengths follow the ratios: (joint, child, ratio name).
_LIMB_SEGMENTS = (
    ("hip", "knee", "thigh"),
    ("knee", "talocrural", "shank"),
    ("shoulder", "elbow", "upper_arm"),
    ("elbow", "radiocarpal", "forearm"),
)


@dataclass(frozen=True)
class Skeleton:
    """Rest pose of a performer: joint centres in the world, standing at the origin."""

    height: float
    rest: np.ndarray  # (N_JOINTS, 3) world joint centres, feet on the floor, facing -Y
    sites: dict[str, np.ndarray]  # named landmarks in the rest pose (world)

    @property
    def parents(self) -> np.ndarray:
        return PARENTS

    def joint(self, name: str) -> np.ndarray:
        return self.rest[JOINT_INDEX[canonical_name(name)]]

    def offsets(self) -> np.ndarray:
        """Rest offset of each joint from its parent (the root's from the world origin)."""
        off = self.rest.copy()
        off[1:] -= self.rest[PARENTS[1:]]
        return off

    def length(self, segment: str) -> float:
        """Length of a named segment: upper_arm, forearm, thigh, shank, hand, foot."""
        return float(RATIOS[segment] * self.height)


def _symmetric_default() -> dict[str, np.ndarray]:
    """Default centres in the world, with left and right sides made mirror images."""
    world = {j: spec_to_world(p) for j, p in DEFAULT_CENTRES_SPEC.items()}
    out = dict(world)
    for j in JOINTS:
        if not j.startswith("l_"):
            continue
        r = "r_" + j[2:]
        lp, rp = world[j], world[r]
        x = 0.5 * (abs(lp[0]) + abs(rp[0]))
        yz = 0.5 * (lp[1:] + rp[1:])
        out[j] = np.array([x, *yz])
        out[r] = np.array([-x, *yz])
    for j in ("humanoid_root", "sacroiliac", "vl5", "skullbase"):
        out[j] = out[j] * np.array([0.0, 1.0, 1.0])  # on the mid-sagittal plane
    return out


HEIGHT_RANGE = (0.5, 2.6)  # m: the performer heights a skeleton is made for (exclusive)


def height_ok(height: float) -> bool:
    """Whether ``skeleton_for_height`` takes this height (False for NaN)."""
    return HEIGHT_RANGE[0] < height < HEIGHT_RANGE[1]


def skeleton_for_height(height: float = 1.75) -> Skeleton:
    """The LOA1 skeleton for a performer ``height`` metres tall (vertex to floor)."""
    if not height_ok(height):
        lo, hi = HEIGHT_RANGE
        raise BodyError(f"a performer height of {height:.3f} m is outside {lo}-{hi} m.",
                        "learn the performer again (Performer panel), or set a height "
                        f"within {lo}-{hi} m")
    s = height / DEFAULT_HEIGHT
    pos = {j: p * s for j, p in _symmetric_default().items()}
    # Limb segments to the anthropometric ratios, keeping the standard figure's directions;
    # distal joints move with their parent.
    for side in ("l_", "r_"):
        for a, b, ratio in _LIMB_SEGMENTS:
            ja, jb = side + a, side + b
            d = pos[jb] - pos[ja]
            new = pos[ja] + d / np.linalg.norm(d) * RATIOS[ratio] * height
            shift = new - pos[jb]
            for j in _descendants(jb):
                pos[j] = pos[j] + shift
    # Feet on the floor: ankles at the anthropometric ankle height.
    ankle_z = 0.5 * (pos["l_talocrural"][2] + pos["r_talocrural"][2])
    lift = RATIOS["ankle_height"] * height - ankle_z
    rest = np.array([pos[j] for j in JOINTS]) + np.array([0.0, 0.0, lift])
    # Toes stay on the floor plane's height band: the MTP joint at the standard height.
    for side in ("l_", "r_"):
        m = JOINT_INDEX[side + "metatarsophalangeal_2"]
        rest[m, 2] = max(rest[m, 2], DEFAULT_CENTRES_SPEC[side + "metatarsophalangeal_2"][1] * s)
    sites = _sites(rest, height)
    return Skeleton(height=float(height), rest=rest, sites=sites)


def _descendants(joint: str) -> list[str]:
    out = [joint]
    for j in JOINTS:
        p = PARENT[j]
        if p is not None and p in out and j not in out:
            out.append(j)
    return out


def _sites(rest: np.ndarray, height: float) -> dict[str, np.ndarray]:
    J = JOINT_INDEX
    sites = {"skull_vertex": np.array([0.0, rest[J["skullbase"], 1], height])}
    for side in ("l_", "r_"):
        wrist, elbow = rest[J[side + "radiocarpal"]], rest[J[side + "elbow"]]
        d = (wrist - elbow) / np.linalg.norm(wrist - elbow)
        sites[side + "hand_tip"] = wrist + d * RATIOS["hand"] * height
        heel, toe = foot_ends(rest[J[side + "talocrural"]], rest[J[side + "metatarsophalangeal_2"]],
                              height)
        sites[side + "heel"] = heel
        sites[side + "toe_tip"] = toe
    return sites


# --- where the tracked parts are ------------------------------------------------------------
# The five tracked parts are the skin regions (face, hands) and the shoes. Their centres are
# defined from the joints alone, so that any joint sequence (procedural or mocap) has them:
HEAD_CENTRE_ABOVE_SKULLBASE = 0.0095  # x H, along the neck axis vl5 -> skullbase
HEAD_CENTRE_FORWARD = 0.008  # x H, along the trunk's forward direction
HAND_CENTRE_FROM_WRIST = 0.45  # x hand length, along the forearm (elbow -> wrist)
HEEL_BEHIND_ANKLE = 0.25  # x foot length
HEEL_BELOW_ANKLE = 0.85  # x ankle height
FOOT_CENTRE_ABOVE_SOLE = 0.02  # x H: the shoe's centre, above the heel-toe line


def foot_ends(ankle, mtp, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Heel and toe tip (..., 3) of feet from their ankle and metatarsophalangeal centres."""
    ankle = np.asarray(ankle, dtype=np.float64)
    f, down = _foot_axes(ankle, np.asarray(mtp, dtype=np.float64))
    length = RATIOS["foot"] * height
    heel = ankle - f * HEEL_BEHIND_ANKLE * length + down * HEEL_BELOW_ANKLE * (
        RATIOS["ankle_height"] * height)
    toe = heel + f * length
    return heel, toe


def _rest_foot_pitch() -> float:
    """Downward pitch of ankle -> metatarsophalangeal in the standard figure, radians."""
    d = np.subtract(DEFAULT_CENTRES_SPEC["l_metatarsophalangeal_2"],
                    DEFAULT_CENTRES_SPEC["l_talocrural"])
    return float(np.arctan2(-d[1], np.hypot(d[0], d[2])))


FOOT_PITCH = _rest_foot_pitch()  # the sole is flat when ankle -> MTP pitches down this much


def _foot_axes(ankle: np.ndarray, mtp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit sole-forward (heel to toe) and sole-down directions of feet (..., 3).

    The sole direction is ankle -> MTP raised by the rest pitch about the foot's lateral
    axis, so a foot in the rest pose has a flat, horizontal sole.
    """
    d = mtp - ankle
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    k = np.cross(d, WORLD_UP)
    flat = np.linalg.norm(k, axis=-1, keepdims=True) < 1e-6
    k = np.where(flat, WORLD_LEFT, k)
    k = k / np.linalg.norm(k, axis=-1, keepdims=True)
    f = d * np.cos(FOOT_PITCH) + np.cross(k, d) * np.sin(FOOT_PITCH)
    down = np.cross(f, k)
    return f, down


def trunk_forward(joints: np.ndarray) -> np.ndarray:
    """Unit forward direction of the trunk (..., 3) from the shoulders and the spine."""
    J = JOINT_INDEX
    left = joints[..., J["l_shoulder"], :] - joints[..., J["r_shoulder"], :]
    up = joints[..., J["skullbase"], :] - joints[..., J["humanoid_root"], :]
    fwd = np.cross(left, up)
    return fwd / np.linalg.norm(fwd, axis=-1, keepdims=True)


def _chest_axes(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit left, neck (vl5 -> skullbase) and left x neck axes (..., 3) of the chest."""
    J = JOINT_INDEX
    neck = joints[..., J["skullbase"], :] - joints[..., J["vl5"], :]
    neck = neck / np.linalg.norm(neck, axis=-1, keepdims=True)
    left = joints[..., J["l_shoulder"], :] - joints[..., J["r_shoulder"], :]
    left = left - np.sum(left * neck, axis=-1, keepdims=True) * neck
    left = left / np.linalg.norm(left, axis=-1, keepdims=True)
    return left, neck, np.cross(left, neck)


def _rest_head_forward() -> np.ndarray:
    """``trunk_forward`` of the rest pose in its chest axes (``_chest_axes``)."""
    rest = skeleton_for_height(DEFAULT_HEIGHT).rest  # the trunk scales uniformly with H
    axes = _chest_axes(rest)
    f = trunk_forward(rest)
    return np.array([float(np.dot(f, a)) for a in axes])


def head_forward(joints: np.ndarray) -> np.ndarray:
    """Unit forward direction of the head (..., 3): the rest pose's ``trunk_forward``, carried
    by the chest (shoulders and neck), so that it does not depend on the pelvis."""
    c = _HEAD_FORWARD
    left, neck, third = _chest_axes(joints)
    f = c[0] * left + c[1] * neck + c[2] * third
    return f / np.linalg.norm(f, axis=-1, keepdims=True)


def part_centres(joints: np.ndarray, height: float) -> np.ndarray:
    """Centres of head, l_hand, r_hand, l_foot, r_foot (..., 5, 3) from joints (..., 18, 3).

    Order as ``golem_addon.tracking.types.PARTS``. The head centre is rigid on the chest
    (along the neck and ``head_forward`` from skullbase), each hand centre on its forearm's
    line, each foot centre rigid on its foot (``foot_ends``).
    """
    J = JOINT_INDEX
    joints = np.asarray(joints, dtype=np.float64)
    _, neck, _ = _chest_axes(joints)
    head = (joints[..., J["skullbase"], :]
            + neck * HEAD_CENTRE_ABOVE_SKULLBASE * height
            + head_forward(joints) * HEAD_CENTRE_FORWARD * height)
    out = [head]
    for side in ("l_", "r_"):
        wrist, elbow = joints[..., J[side + "radiocarpal"], :], joints[..., J[side + "elbow"], :]
        d = wrist - elbow
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        out.append(wrist + d * HAND_CENTRE_FROM_WRIST * RATIOS["hand"] * height)
    for side in ("l_", "r_"):
        heel, toe = foot_ends(joints[..., J[side + "talocrural"], :],
                              joints[..., J[side + "metatarsophalangeal_2"], :], height)
        _, down = _foot_axes(joints[..., J[side + "talocrural"], :],
                             joints[..., J[side + "metatarsophalangeal_2"], :])
        out.append(0.5 * (heel + toe) - down * FOOT_CENTRE_ABOVE_SOLE * height)
    return np.stack(out, axis=-2)


_HEAD_FORWARD = _rest_head_forward()
