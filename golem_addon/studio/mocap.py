"""Motion registry: procedural motions and CMU mocap clips (BVH), retargeted onto the studio's
standard performer. Pure (numpy).

Mocap takes (``mocap_07_01`` ...) are driven by the clips in ``data/mocap/`` (read with the
studio's own BVH reader, ``bvh.py``). **The motion is real, the body is not the subject's**:
as a motion-capture studio retargets a capture onto a character, each clip's motion is
transferred onto the standard anthropometric performer, ``skeleton_for_height(H)`` (the
H-Anim LOA1 skeleton of ``body/skeleton.py``, the one procedural takes and the IK use),
scaled to the subject's height H. What is kept of the clip: every limb segment's
direction, the pelvis, chest and head orientations, the feet's direction and pitch, frame
by frame, the root trajectory and the timing. What is not: the subject's own segment
lengths and joint offsets (the cgspeed skeletons have too short backs, arms about 14%
shorter than the anthropometric ratios and a pelvis centre ~10 cm above the hip joints;
none of that reaches the truth).

* Units and axes: BVH units x 0.056444 -> metres; BVH Y-up (x, y, z) -> Golem Z-up
  (x, -z, y), as Blender's importer with axis_forward='-Z', axis_up='Y'. In these axes the
  clips' zero pose (all rotations zero) stands upright facing -Y with the subject's left
  (CMU "Left") on +X, the H-Anim rest frame. Frame 1 (the cgspeed T-pose) is skipped;
  120 fps is resampled to the take's fps (slerp of the local rotations, lerp of the root).
* H, the performer's height, is the subject's anthropometric height from the legs:
  (thigh + shank) / (0.245 + 0.246) (the legs are the clip's most reliable lengths; its
  T-pose stature is not, the back being short), so the retargeted legs have the subject's
  length and subject 143 stays shorter (1.51 m) than 7, 16 and 115 (1.65-1.74 m).
* World rotations W of the 18 H-Anim joints (``types.Pose`` convention: axes parallel to
  the world's at rest), with ``R[c]`` the world rotation of CMU joint c and
  ``C(a, b)`` the shortest rotation taking the H-Anim rest direction a to the CMU zero-pose
  direction b of the same segment (so the H-Anim segment points exactly along the clip's):

  - humanoid_root, sacroiliac: ``R[Hips]`` (the pelvis);
  - hips, knees: ``R[LeftUpLeg] C(thigh)``, ``R[LeftLeg] C(shank)``; the thigh along
    LeftUpLeg -> LeftLeg, the shank along LeftLeg -> LeftFoot;
  - talocrural (and metatarsophalangeal, the toes following the foot): the sole points
    along the clip's LeftFoot -> LeftToeBase, turned by the rest foot's angle from the
    zero-pose foot (the H-Anim foot points 10 degrees inward where CMU's points 5 outward)
    and pitched by that segment's pitch less its median pitch over the frames where the
    foot is planted (toe still and at its lowest: the skeleton file's zero pose is not a
    flat foot, the subject's planted foot is), no roll; ankle -> MTP keeps the rest pitch
    of ``skeleton._foot_axes``, so a planted foot's sole is flat;
  - vl5: the back's chord (Hips -> Spine1, the base of the neck) turned from its zero-pose
    direction to the clip's, about the chest's left axis ``R[Spine1] x``: the LOA1 spine has
    one joint, so it takes the whole back's bend where the chord puts the shoulders;
  - skullbase: ``R[Head]``;
  - shoulders, elbows, radiocarpals: ``R[LeftArm] C(upper arm)``,
    ``R[LeftForeArm] C(forearm)``, ``R[LeftHand] C(forearm)``.

  The local rotations are ``W[parent]^-1 W[j]`` and the truth joints are their forward
  kinematics on ``skeleton_for_height(H)`` (so segment lengths are the skeleton's on every
  frame, and ``Truth.rotations``/``root_translation`` hold the exact pose, as for
  procedural takes). The root is placed so that the H-Anim hip midpoint follows the clip's
  (LeftUpLeg + RightUpLeg) / 2, then lifted or lowered frame by frame so that the lowest
  point of the two shoes is on the floor (z = 0): no foot sinks and the lower one never
  floats (a real flight phase would be lost; these clips have none). The clips' own planted
  feet differ in height by up to 1.5 cm (and their floor drifts by up to 6 cm over 07_01's
  walk), so the other planted foot may hover up to ~2 cm: the retarget does no foot-plant
  clean-up, which would bend the clip's knees.
* Placement on the floor (the same for any fps and ``seconds``): the clip is turned about
  the vertical and shifted; the turn is the one closest to "the first frame faces the
  cameras" (-Y) for which the whole clip's feet stay on the 3 x 3 m floor and the
  performer (every primitive's bounding box) stays inside both default images with a
  margin; if no turn keeps the feet on the floor, the one with the least overstep that
  stays in view. Nothing is cut: 07_01 walks its whole 3.6 m along the floor's diagonal
  (its first frame 40 degrees from facing the cameras, its feet up to 8 cm beyond two
  corners, the performer still in both images), 16_18 keeps its whole 90 degree left turn
  (its first frame 5 degrees from facing the cameras, on the floor). A ``seconds`` longer
  than the clip plays it back and forth; a shorter one plays its start.
* Reference pose: the studio's standing pose (``motions.standing_pose``: the procedural
  takes' reference, arms 25 degrees from the body, feet under the hips) facing the cameras
  (-Y) at the first frame's root position; it is blended into the first frame over the
  transition (slerp of the local rotations, lerp of the root), with the feet kept on the
  floor.
* The body primitives and the part truth are then computed from the joints exactly as for
  procedural takes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body import kinematics as kin
from ..body.skeleton import (
    JOINT_INDEX,
    N_JOINTS,
    RATIOS,
    Skeleton,
    _foot_axes,
    part_centres,
    skeleton_for_height,
)
from ..errors import GolemError
from .body import SHOE_SEMI, performer_primitives
from .bvh import BvhClip, read_bvh
from .config import FLOOR_HALF, StudioConfig, studio_cameras
from .motions import PROCEDURAL, PerformerMotion, procedural_motion, smoothstep, standing_pose

CMU_SCALE = 0.056444
BVH_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
DATA_DIR = Path(__file__).resolve().parents[2] / "data" / "mocap"
J = JOINT_INDEX

CLIPS: dict[str, tuple[str, str]] = {
    "mocap_07_01": ("07_01.bvh", "CMU 07_01: walk (straight line)"),
    "mocap_16_18": ("16_18.bvh", "CMU 16_18: walk, then a 90 degree left turn"),
    "mocap_143_33": ("143_33.bvh", "CMU 143_33: peek-a-boo (hand-hand, hand-face occlusion)"),
    "mocap_143_30": ("143_30.bvh", "CMU 143_30: stretch and yawn (arms overhead)"),
    "mocap_115_06": ("115_06.bvh", "CMU 115_06: picking a box up (knee bend)"),
}

# H-Anim joint -> (CMU joint whose world rotation it takes, segment whose direction is
# matched: (H-Anim joint, H-Anim child, CMU child) or None for "the rotation as it is").
RETARGET: dict[str, tuple[str, tuple[str, str, str] | None]] = {
    "humanoid_root": ("Hips", None),
    "sacroiliac": ("Hips", None),
    "skullbase": ("Head", None),
}
for _s, _c in (("l_", "Left"), ("r_", "Right")):
    RETARGET.update({
        _s + "hip": (_c + "UpLeg", (_s + "hip", _s + "knee", _c + "Leg")),
        _s + "knee": (_c + "Leg", (_s + "knee", _s + "talocrural", _c + "Foot")),
        _s + "shoulder": (_c + "Arm", (_s + "shoulder", _s + "elbow", _c + "ForeArm")),
        _s + "elbow": (_c + "ForeArm", (_s + "elbow", _s + "radiocarpal", _c + "Hand")),
        _s + "radiocarpal": (_c + "Hand", (_s + "elbow", _s + "radiocarpal", _c + "Hand")),
    })
# vl5 (not in RETARGET): the back's chord Hips -> Spine1, twisted by the chest (Spine1).
CHEST, BACK_BASE = "Spine1", "Hips"
# The feet (not in RETARGET): H-Anim foot joints and the CMU segment that orients them.
FEET = (("l_", "LeftFoot", "LeftToeBase"), ("r_", "RightFoot", "RightToeBase"))

# Placement: turns tried (degrees from "the first frame faces the cameras"), shifts away
# from the cameras tried (m), and the margin kept inside the images (pixels at 640 wide).
PLACEMENT_STEP_DEG = 5.0
DEPTH_SHIFTS = (0.0, 0.15, 0.3)
VIEW_MARGIN_PX = 6.0
# A foot is planted while its toe moves slower than this (m/s) within this height (m) of
# its lowest: those frames calibrate what "flat" is for the clip's feet.
PLANTED_SPEED, PLANTED_HEIGHT = 0.1, 0.03


class MotionError(GolemError):
    """An unknown motion name."""


def list_motions() -> dict[str, str]:
    """Motion name -> one-line description."""
    out = {k: d for k, (_, d) in PROCEDURAL.items()}
    out.update({k: d for k, (_, d) in CLIPS.items()})
    return out


def resolve_motion(name: str, config: StudioConfig, seconds: float | None) -> PerformerMotion:
    if name in PROCEDURAL:
        return procedural_motion(name, config.fps, config.height, seconds,
                                 config.transition_frames)
    if name in CLIPS:
        return mocap_motion(name, config.fps, seconds, config.transition_frames)
    known = ", ".join(list_motions())
    raise MotionError(f"unknown motion {name!r}.", f"Use one of: {known}.")


# --- the subject and the retarget ---------------------------------------------------------
def _frames(up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with columns left', forward, up (up kept exactly)."""
    up = up / np.linalg.norm(up, axis=-1, keepdims=True)
    left = left - np.sum(left * up, axis=-1, keepdims=True) * up
    left = left / np.linalg.norm(left, axis=-1, keepdims=True)
    return np.stack([left, np.cross(up, left), up], axis=-1)


def _foot_frame(f: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with columns f, lateral, f x lateral: the sole's frame
    for unit sole directions f (..., 3), its lateral axis horizontal (no roll)."""
    lat = np.cross(f, [0.0, 0.0, 1.0])
    lat = lat / np.linalg.norm(lat, axis=-1, keepdims=True)
    return np.stack([f, lat, np.cross(f, lat)], axis=-1)


class Subject:
    """A CMU clip, its subject's height and the retarget onto ``skeleton_for_height(H)``."""

    def __init__(self, clip: BvhClip):
        self.clip = clip
        n = clip.names
        length = lambda a: float(np.linalg.norm(clip.offsets[n.index(a)])) * CMU_SCALE  # noqa: E731
        self.height = (length("LeftLeg") + length("LeftFoot")) / (RATIOS["thigh"]
                                                                   + RATIOS["shank"])
        self.skeleton: Skeleton = skeleton_for_height(self.height)
        rest = self.skeleton.rest
        offsets = clip.offsets @ BVH_TO_WORLD.T  # zero-pose offsets, Golem axes
        self.cmu = {h: n.index(c) for h, (c, _) in RETARGET.items()}
        corr = np.broadcast_to(np.eye(3), (N_JOINTS, 3, 3)).copy()
        for h, (_, seg) in RETARGET.items():
            if seg is not None:
                a, b, child = seg
                q = kin.between(rest[J[b]] - rest[J[a]], offsets[n.index(child)])
                corr[J[h]] = kin.to_matrix(q)
        self.correction = corr  # C per H-Anim joint (identity where none)
        self.chest, self.back_base = n.index(CHEST), n.index(BACK_BASE)
        self.chord0 = self._chord_zero(offsets)
        self.hips = (n.index("LeftUpLeg"), n.index("RightUpLeg"))
        self.hip_mid0 = 0.5 * (rest[J["l_hip"]] + rest[J["r_hip"]]) - rest[J["humanoid_root"]]
        pos, _ = self.cmu_world(kin.from_matrix(clip.local_rotations(slice(1, None))),
                                clip.root_positions(slice(1, None)))
        self.feet = [(J[s + "talocrural"], J[s + "metatarsophalangeal_2"], n.index(a),
                      n.index(t), self._planted_pitch(pos[:, n.index(a)], pos[:, n.index(t)]))
                     for s, a, t in FEET]
        # the rest sole's frames (the planted pitch is mapped onto the rest sole's pitch)
        soles = [_foot_axes(rest[J[s + "talocrural"]], rest[J[s + "metatarsophalangeal_2"]])[0]
                 for s, _, _ in FEET]
        zero = [offsets[n.index(t)] for _, _, t in FEET]
        self.foot_rest = [(_foot_frame(f).T, float(np.arcsin(-f[2])),
                           float(np.arctan2(f[1], f[0]) - np.arctan2(o[1], o[0])))
                          for f, o in zip(soles, zero, strict=True)]

    def _planted_pitch(self, ankle: np.ndarray, toe: np.ndarray) -> float:
        """Median downward pitch (radians) of the clip's foot segment ankle -> toe (F, 3)
        over the frames where the foot is planted (toe still and at its lowest): the
        subject's flat foot (the skeleton file's zero pose is not one)."""
        speed = np.linalg.norm(np.gradient(toe, axis=0), axis=-1) * self.clip.fps
        planted = (speed < PLANTED_SPEED) & (toe[:, 2] < toe[:, 2].min() + PLANTED_HEIGHT)
        d = toe[planted] - ankle[planted]
        return float(np.median(np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1]))))

    def _chord_zero(self, offsets: np.ndarray) -> np.ndarray:
        """Zero-pose direction of the back's chord (BACK_BASE -> CHEST)."""
        clip, j, v = self.clip, self.chest, np.zeros(3)
        while j != self.back_base:
            v += offsets[j]
            j = clip.parents[j]
        return v

    def cmu_world(self, quats: np.ndarray, root: np.ndarray):
        """CMU joint positions (F, 31, 3) m and world rotations (F, 31, 3, 3), Golem axes,
        of local quaternions (F, 31, 4) and root channels (F, 3)."""
        pos, rot, _ = self.clip.fk(kin.to_matrix(quats), root)
        B = BVH_TO_WORLD
        return (pos * CMU_SCALE) @ B.T, B @ rot @ B.T

    def retarget(self, pos: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """H-Anim world rotations (F, 18, 4) and root translations (F, 3) of CMU joint
        positions and world rotations (``cmu_world``); the feet not yet on the floor."""
        W = np.empty(rot.shape[:1] + (N_JOINTS, 3, 3))
        idx = [J[h] for h in RETARGET]
        W[:, idx] = rot[:, [self.cmu[h] for h in RETARGET]] @ self.correction[idx]
        # feet: the sole along the clip's foot segment less its planted pitch, no roll
        for (ja, jm, ca, ct, planted), (rest_t, rest_down, turn) in zip(
                self.feet, self.foot_rest, strict=True):
            d = pos[:, ct] - pos[:, ca]
            heading = np.arctan2(d[:, 1], d[:, 0]) + turn
            down = np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1])) - planted + rest_down
            f = np.stack([np.cos(heading) * np.cos(down), np.sin(heading) * np.cos(down),
                          -np.sin(down)], axis=-1)
            W[:, ja] = W[:, jm] = _foot_frame(f) @ rest_t
        # vl5: the chord's rotation from its zero pose, the chest's left axis fixing the twist.
        chord = pos[:, self.chest] - pos[:, self.back_base]
        left = rot[:, self.chest, :, 0]
        W[:, J["vl5"]] = _frames(chord, left) @ _frames(self.chord0, np.eye(3)[0]).T
        q = kin.from_matrix(W)
        hip_mid = 0.5 * (pos[:, self.hips[0]] + pos[:, self.hips[1]])
        root = hip_mid - np.einsum("fij,j->fi", W[:, J["humanoid_root"]], self.hip_mid0)
        return q, root


@functools.lru_cache(maxsize=8)
def load_subject(filename: str) -> Subject:
    path = DATA_DIR / filename
    if not path.exists():
        raise MotionError(f"the mocap clip {path} is missing.",
                          "Run from a Golem checkout that has data/mocap/ (see its README).")
    return Subject(read_bvh(path))


def _sample(quats: np.ndarray, root: np.ndarray, src: np.ndarray):
    """Resample (F, J, 4) and (F, 3) at fractional frame indices ``src``."""
    i0 = np.clip(np.floor(src).astype(int), 0, len(quats) - 1)
    i1 = np.clip(i0 + 1, 0, len(quats) - 1)
    a = src - np.floor(src)
    q = kin.slerp(quats[i0], quats[i1], a[:, None] * np.ones(quats.shape[1]))
    r = root[i0] + a[:, None] * (root[i1] - root[i0])
    return q, r


def shoe_bottom(joints: np.ndarray, height: float) -> np.ndarray:
    """Lowest point (...,) of the two shoe ellipsoids (``body.py``) of joints (..., 18, 3)."""
    parts = part_centres(joints, height)
    low = []
    for pi, s in ((3, "l_"), (4, "r_")):
        f, down = _foot_axes(joints[..., J[s + "talocrural"], :],
                             joints[..., J[s + "metatarsophalangeal_2"], :])
        lat = np.cross(down, f)
        ext = np.sqrt(sum((SHOE_SEMI[k] * height * ax[..., 2]) ** 2
                          for k, ax in enumerate((f, lat, down))))
        low.append(parts[..., pi, 2] - ext)
    return np.minimum(*low)


def _pose(skel: Skeleton, world_q: np.ndarray, root: np.ndarray):
    """Feet on the floor: root (F, 3), local rotations (F, 18, 4), joints (F, 18, 3)."""
    local = kin.local_from_world(world_q)
    joints = kin.forward_kinematics(skel, root, local)
    lift = -shoe_bottom(joints, skel.height)
    root = root + lift[:, None] * [0.0, 0.0, 1.0]
    joints = joints + lift[:, None, None] * [0.0, 0.0, 1.0]
    return root, local, joints


def facing(joints: np.ndarray) -> np.ndarray:
    """Headings (...,) of joint sets (..., 18, 3), radians about +Z, 0 = facing -Y: the angle
    of the hips' plus the shoulders' left-right vector from +X."""
    left = (joints[..., J["l_hip"], :] - joints[..., J["r_hip"], :]
            + joints[..., J["l_shoulder"], :] - joints[..., J["r_shoulder"], :])
    return np.arctan2(left[..., 1], left[..., 0])


# --- placement on the floor ---------------------------------------------------------------
@dataclass(frozen=True)
class Placement:
    """A turn about the vertical (radians, through the origin), then a horizontal shift."""

    yaw: float
    shift: np.ndarray  # (3,), z = 0
    on_floor: bool  # the feet stay on the 3 x 3 m floor
    margin_px: float  # smallest distance of the performer's bounds to an image edge

    @property
    def matrix(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def points(self, p: np.ndarray) -> np.ndarray:
        return p @ self.matrix.T + self.shift


def _view_margin(corners: np.ndarray, cams) -> float:
    """Smallest distance (px) of world points (..., 3) to the edges of the cameras' images
    (negative when outside), scaled to a 640-pixel-wide image."""
    worst = np.inf
    for cam in cams:
        uv = cam.project(corners.reshape(-1, 3))
        w, h = cam.size
        m = np.minimum(np.minimum(uv[:, 0], w - 1 - uv[:, 0]),
                       np.minimum(uv[:, 1], h - 1 - uv[:, 1]))
        worst = min(worst, float(m.min()) * 640.0 / w)
    return worst


def place_on_floor(joints: np.ndarray, height: float) -> Placement:
    """The placement of a clip's joints (F, 18, 3) (see the module docstring)."""
    cams = studio_cameras(StudioConfig())
    corners = performer_primitives(joints, height).bounds()  # (F, P, 8, 3)
    feet = joints[:, [J["l_talocrural"], J["r_talocrural"], J["l_metatarsophalangeal_2"],
                      J["r_metatarsophalangeal_2"]]]
    hip_mid = 0.5 * (joints[:, J["l_hip"]] + joints[:, J["r_hip"]])
    yaw0 = -float(facing(joints[0]))
    steps = np.arange(-180.0, 180.0, PLACEMENT_STEP_DEG)
    steps = steps[np.argsort(np.abs(steps), kind="stable")]
    best: Placement | None = None
    best_key = None
    for d in steps:
        yaw = yaw0 + np.radians(d)
        c, s = np.cos(yaw), np.sin(yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        xy = hip_mid @ rz.T
        centre = 0.5 * (xy.max(axis=0) + xy.min(axis=0))
        for dy in DEPTH_SHIFTS:
            shift = np.array([-centre[0], dy - centre[1], 0.0])
            f = feet @ rz.T + shift
            over = float(np.maximum(np.abs(f[..., :2]) - FLOOR_HALF, 0.0).max())
            margin = _view_margin(corners @ rz.T + shift, cams)
            p = Placement(yaw=float(yaw), shift=shift, on_floor=over == 0.0,
                          margin_px=margin)
            if over == 0.0 and margin >= VIEW_MARGIN_PX:
                return p
            key = (margin < VIEW_MARGIN_PX, over, -margin)
            if best_key is None or key < best_key:
                best, best_key = p, key
    return best


# --- the mocap motion ---------------------------------------------------------------------
@functools.lru_cache(maxsize=16)
def _natural(filename: str, fps: float):
    """The whole clip at ``fps``, retargeted and placed: world rotations (F, 18, 4) and root
    translations (F, 3) with the feet on the floor, and the placement."""
    sub = load_subject(filename)
    clip = sub.clip
    quats = kin.from_matrix(clip.local_rotations(slice(1, None)))  # skip the T-pose frame
    root = clip.root_positions(slice(1, None))
    duration = (len(quats) - 1) / clip.fps
    n = int(np.floor(duration * fps + 1e-9)) + 1
    q, r = _sample(quats, root, np.arange(n) / fps * clip.fps)
    world_q, root_t = sub.retarget(*sub.cmu_world(q, r))
    root_t, _, joints = _pose(sub.skeleton, world_q, root_t)
    place = place_on_floor(joints, sub.height)
    turn = kin.from_axis_angle(np.array([0.0, 0.0, 1.0]), place.yaw)
    world_q = kin.multiply(turn, world_q)
    root_t = place.points(root_t)
    world_q.flags.writeable = False
    root_t.flags.writeable = False
    return world_q, root_t, place


def mocap_placement(name: str, fps: float = 30.0) -> Placement:
    """Where the clip of mocap motion ``name`` is put on the floor."""
    return _natural(CLIPS[name][0], float(fps))[2]


def mocap_motion(name: str, fps: float, seconds: float | None,
                 transition_frames: int) -> PerformerMotion:
    filename, _ = CLIPS[name]
    sub = load_subject(filename)
    skel = sub.skeleton
    world_q, root_t, _ = _natural(filename, float(fps))
    n_nat = len(world_q)
    # the take's time line: natural frames, played back and forth when longer
    n_out = n_nat if seconds is None else max(1, int(round(seconds * fps)))
    k = np.arange(n_out)
    if n_nat > 1:
        k = np.mod(k, 2 * (n_nat - 1))
        k = np.where(k < n_nat, k, 2 * (n_nat - 1) - k)
    q_m, r_m = world_q[k], root_t[k]
    # reference pose facing the cameras at the first frame's place, blended into the clip
    ref_root, ref_local, _ = standing_pose(skel)
    ref_root = ref_root + np.array([r_m[0, 0], r_m[0, 1], 0.0])
    ref_world = kin.world_rotations(ref_local)
    nt = int(transition_frames)
    w = smoothstep((np.arange(nt) + 1.0) / (nt + 1.0))
    loc_t = kin.slerp(np.broadcast_to(ref_local, (nt, N_JOINTS, 4)),
                      np.broadcast_to(kin.local_from_world(q_m[0]), (nt, N_JOINTS, 4)),
                      w[:, None] * np.ones(N_JOINTS))  # slerp of the local rotations
    q_t = kin.world_rotations(loc_t)
    r_t = ref_root + w[:, None] * (r_m[0] - ref_root)
    world_all = np.concatenate([ref_world[None], q_t, q_m])
    root_all = np.concatenate([ref_root[None], r_t, r_m])
    root_all, local_all, joints = _pose(skel, world_all, root_all)
    return PerformerMotion(height=float(sub.height), reference=joints[0],
                           transition=joints[1:1 + nt], motion=joints[1 + nt:],
                           root_translation=root_all, rotations=local_all,
                           source=f"mocap:{filename}")

