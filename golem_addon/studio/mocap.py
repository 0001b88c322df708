"""Motion registry: procedural motions and CMU mocap clips (BVH). Pure (numpy).

Mocap takes (``mocap_07_01`` ...) are driven by the clips in ``data/mocap/`` (read with the
studio's own BVH reader, ``bvh.py``):

* Units and axes: BVH units x 0.056444 -> metres; BVH Y-up (x, y, z) -> Golem Z-up
  (x, -z, y), as Blender's importer with axis_forward='-Z', axis_up='Y'. Frame 1 (the
  cgspeed T-pose) is skipped; 120 fps is resampled to the take's fps (slerp of the local
  rotations, lerp of the root).
* The cgspeed skeletons' back (Hips -> Spine -> Spine1) is systematically short (the
  subject's head would top out 0.15-0.2 m below a body with those legs): the two back
  offsets are lengthened by the per-subject factor (about 1.7) that puts the rest pose's
  head End Site at the subject's height H. H is the anthropometric height from the legs:
  (thigh + shank) / (0.245 + 0.246). Neck, head and arms keep their lengths.
* Each clip is rotated about the vertical so that its first frame faces the cameras (-Y,
  facing = left x up with left = the left hip and shoulder minus the right ones), and
  shifted so that its root path is centred on the floor; a clip whose root path does not
  fit in [-1.2, 1.2]^2 m is cut at the end (07_01 keeps its first 2.4 m of walking). It is
  lifted or lowered as a whole so that the shoes rest on the floor (the 5th percentile of
  the lowest shoe point is z = 0). A ``seconds`` longer than the clip plays it back and
  forth.
* Reference pose: the subject's own skeleton with all local rotations zero except the root
  (the first frame's heading), thighs rotated to vertical (feet under the hips) and arms
  lowered to 25 degrees from the body; it is blended into the first frame over the
  transition (slerp of local rotations, lerp of the root).
* Truth joints (H-Anim, from CMU joint positions): humanoid_root = Hips; sacroiliac = the
  midpoint of LeftUpLeg and RightUpLeg; l_hip = LeftUpLeg, l_knee = LeftLeg,
  l_talocrural = LeftFoot, l_metatarsophalangeal_2 = LeftToeBase; vl5 = Spine;
  skullbase = Head (the top of Neck1); l_shoulder = LeftArm, l_elbow = LeftForeArm,
  l_radiocarpal = LeftHand; right alike. CMU "Left" is the subject's own left (+X when
  facing -Y). The body primitives and the part truth are then computed from these joints
  exactly as for procedural takes. Mocap takes have no H-Anim rotations in their truth
  (``Truth.rotations`` is NaN).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from ..body import kinematics as kin
from ..body.skeleton import JOINT_INDEX, N_JOINTS, RATIOS, _foot_axes, part_centres
from ..errors import GolemError
from .body import SHOE_SEMI
from .bvh import BvhClip, read_bvh
from .config import StudioConfig
from .motions import PROCEDURAL, PerformerMotion, procedural_motion, smoothstep

CMU_SCALE = 0.056444
BVH_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
DATA_DIR = Path(__file__).resolve().parents[2] / "data" / "mocap"
ROOT_BOX = 1.2  # the root path must fit in [-ROOT_BOX, ROOT_BOX]^2
ARM_DEG = 25.0

CLIPS: dict[str, tuple[str, str]] = {
    "mocap_07_01": ("07_01.bvh", "CMU 07_01: walk (straight line)"),
    "mocap_16_18": ("16_18.bvh", "CMU 16_18: walk, then a 90 degree left turn"),
    "mocap_143_33": ("143_33.bvh", "CMU 143_33: peek-a-boo (hand-hand, hand-face occlusion)"),
    "mocap_143_30": ("143_30.bvh", "CMU 143_30: stretch and yawn (arms overhead)"),
    "mocap_115_06": ("115_06.bvh", "CMU 115_06: picking a box up (knee bend)"),
}

HANIM_FROM_CMU: dict[str, str] = {
    "humanoid_root": "Hips", "vl5": "Spine", "skullbase": "Head",
    "l_hip": "LeftUpLeg", "l_knee": "LeftLeg", "l_talocrural": "LeftFoot",
    "l_metatarsophalangeal_2": "LeftToeBase", "r_hip": "RightUpLeg", "r_knee": "RightLeg",
    "r_talocrural": "RightFoot", "r_metatarsophalangeal_2": "RightToeBase",
    "l_shoulder": "LeftArm", "l_elbow": "LeftForeArm", "l_radiocarpal": "LeftHand",
    "r_shoulder": "RightArm", "r_elbow": "RightForeArm", "r_radiocarpal": "RightHand",
}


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


# --- the subject --------------------------------------------------------------------------
class Subject:
    """A CMU clip with its skeleton fixed (longer back) and its height."""

    def __init__(self, clip: BvhClip):
        self.clip = clip
        n = clip.names
        L = lambda a: float(np.linalg.norm(clip.offsets[n.index(a)])) * CMU_SCALE  # noqa: E731
        leg = L("LeftLeg") + L("LeftFoot")
        self.height = leg / (RATIOS["thigh"] + RATIOS["shank"])
        back = L("Spine") + L("Spine1")
        head = (L("Neck1") + L("Head")
                + float(np.linalg.norm(clip.end_sites[n.index("Head")])) * CMU_SCALE)
        hip_drop = -clip.offsets[n.index("LeftUpLeg")][1] * CMU_SCALE
        top = RATIOS["ankle_height"] * self.height + leg + hip_drop + back + head
        self.back_factor = (self.height - (top - back)) / back
        self.offsets = clip.offsets.copy()
        for j in ("Spine", "Spine1"):
            self.offsets[n.index(j)] *= self.back_factor
        self.idx = {h: n.index(c) for h, c in HANIM_FROM_CMU.items()}

    def fk_world(self, quats: np.ndarray, root: np.ndarray):
        """Z-up metres: joint positions (F, J, 3) of local quaternions (F, J, 4)."""
        clip = self.clip
        saved = clip.offsets
        clip.offsets = self.offsets
        try:
            pos, _, _ = clip.fk(kin.to_matrix(quats), root)
        finally:
            clip.offsets = saved
        return (pos * CMU_SCALE) @ BVH_TO_WORLD.T

    def hanim(self, pos: np.ndarray) -> np.ndarray:
        out = np.empty(pos.shape[:-2] + (N_JOINTS, 3))
        for h, j in self.idx.items():
            out[..., JOINT_INDEX[h], :] = pos[..., j, :]
        out[..., JOINT_INDEX["sacroiliac"], :] = 0.5 * (pos[..., self.idx["l_hip"], :]
                                                       + pos[..., self.idx["r_hip"], :])
        return out

    def reference_local(self, first_q: np.ndarray) -> np.ndarray:
        """Local quaternions (J, 4) of the reference pose (see the module docstring)."""
        clip = self.clip
        n = clip.names
        q = kin.identity(len(n))
        # root: the heading (rotation about BVH Y) of the first frame
        fwd = kin.rotate(first_q[0], np.array([0.0, 0.0, 1.0]))
        q[0] = kin.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.arctan2(fwd[0], fwd[2]))
        for s, sx in (("Left", 1.0), ("Right", -1.0)):
            thigh = self.offsets[n.index(s + "Leg")]
            qt = kin.between(thigh, np.array([0.0, -1.0, 0.0]))
            q[n.index(s + "UpLeg")] = qt
            q[n.index(s + "Foot")] = kin.conjugate(qt)  # keep the foot level
            arm = self.offsets[n.index(s + "ForeArm")]
            a = np.radians(ARM_DEG)
            q[n.index(s + "Arm")] = kin.between(arm, np.array([sx * np.sin(a), -np.cos(a), 0]))
        return q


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


def _shoe_bottom(joints: np.ndarray, height: float) -> np.ndarray:
    """Lowest point (F,) of the two shoe ellipsoids."""
    parts = part_centres(joints, height)
    low = []
    for pi, s in ((3, "l_"), (4, "r_")):
        f, down = _foot_axes(joints[:, JOINT_INDEX[s + "talocrural"]],
                             joints[:, JOINT_INDEX[s + "metatarsophalangeal_2"]])
        lat = np.cross(down, f)
        ext = np.sqrt(sum((SHOE_SEMI[k] * height * ax[:, 2]) ** 2
                          for k, ax in enumerate((f, lat, down))))
        low.append(parts[:, pi, 2] - ext)
    return np.minimum(*low)


def mocap_motion(name: str, fps: float, seconds: float | None,
                 transition_frames: int) -> PerformerMotion:
    filename, _ = CLIPS[name]
    sub = load_subject(filename)
    clip = sub.clip
    rot = clip.local_rotations(slice(1, None))  # skip the T-pose frame
    quats = kin.from_matrix(rot)
    root = clip.root_positions(slice(1, None))
    n_src = len(quats)
    duration = (n_src - 1) / clip.fps
    n_nat = int(np.floor(duration * fps + 1e-9)) + 1
    src_nat = np.arange(n_nat) / fps * clip.fps
    q_nat, r_nat = _sample(quats, root, src_nat)
    pos = sub.fk_world(q_nat, r_nat)
    # heading of the first frame -> face -Y
    J = clip.names
    left = (pos[0, J.index("LeftUpLeg")] - pos[0, J.index("RightUpLeg")]
            + pos[0, J.index("LeftArm")] - pos[0, J.index("RightArm")])
    fwd = np.cross(left, [0.0, 0.0, 1.0])
    yaw = -np.pi / 2 - np.arctan2(fwd[1], fwd[0])
    Rz = kin.to_matrix(kin.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw))
    xy = (pos[:, 0] @ Rz.T)[:, :2]
    # longest prefix whose root path fits the floor box
    n_fit = n_nat
    for n in range(n_nat, max(2, int(fps)) - 1, -1):
        ext = xy[:n].max(0) - xy[:n].min(0)
        if np.all(ext <= 2 * ROOT_BOX):
            n_fit = n
            break
    centre = 0.5 * (xy[:n_fit].max(0) + xy[:n_fit].min(0))
    # the take's time line (ping-pong over the fitted part when longer)
    d_fit = (n_fit - 1) / fps
    n_out = n_fit if seconds is None else max(1, int(round(seconds * fps)))
    t = np.arange(n_out) / fps
    if d_fit > 0:
        tau = np.mod(t, 2 * d_fit)
        t = np.where(tau <= d_fit, tau, 2 * d_fit - tau)
    q_m, r_m = _sample(quats, root, t * clip.fps)
    # reference pose and transition
    q_ref = sub.reference_local(q_m[0])
    ref_pos0 = sub.fk_world(q_ref[None], np.zeros((1, 3)))[0]
    first_pos = sub.fk_world(q_m[:1], r_m[:1])[0]
    feet = [J.index(k) for k in ("LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase")]
    r_ref = r_m[0].copy()
    r_ref[1] = (first_pos[feet, 2].min() - ref_pos0[feet, 2].min()) / CMU_SCALE
    nt = int(transition_frames)
    w = smoothstep((np.arange(nt) + 1.0) / (nt + 1.0))
    q_t = kin.slerp(np.broadcast_to(q_ref, (nt,) + q_ref.shape),
                    q_m[:1].repeat(nt, 0), w[:, None] * np.ones(len(J)))
    r_t = r_ref + w[:, None] * (r_m[0] - r_ref)
    q_all = np.concatenate([q_ref[None], q_t, q_m])
    r_all = np.concatenate([r_ref[None], r_t, r_m])
    pos = sub.fk_world(q_all, r_all) @ Rz.T
    pos[..., :2] -= centre
    joints = sub.hanim(pos)
    H = sub.height
    low = _shoe_bottom(joints[1 + nt:], H)
    joints[..., 2] -= np.percentile(low, 5)
    return PerformerMotion(height=float(H), reference=joints[0], transition=joints[1:1 + nt],
                           motion=joints[1 + nt:], source=f"mocap:{filename}")
