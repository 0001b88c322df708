"""THE one place that maps a ``Pose`` onto pose bones.

Derivation (armature object at the identity first). Let bone j have rest rotation ``B_j``
and rest head ``h_j`` in armature space (``bone.matrix_local = T(h_j) B_j``; the rig's rest
heads are the skeleton's rest joint centres ``r_j``). A ``Pose`` gives local rotations
``L_j`` in world-parallel axes, world rotations ``W_j = W_parent L_j`` and joint centres
``p_j``, and moves a point x rigidly attached to segment j to ``p_j + W_j (x - r_j)``.
Blender moves it to ``M_j Rest_j^-1 x`` with the pose matrix
``M_j = M_parent Rest_parent^-1 Rest_j Basis_j``. Requiring both to agree gives
``M_j = T(p_j) W_j B_j``, and then, with ``p_j - p_parent = W_parent (r_j - r_parent)``,

    Basis_j = Rest_j^-1 Rest_parent M_parent^-1 M_j = B_j^-1 L_j B_j          (no translation)
    Basis_root = T(B_root^-1 (root_translation - r_root)) B_root^-1 L_root B_root.

The armature object's transform ``O = T(t) R_O s`` (rotation R_O, uniform scale s) is
compensated so that the bones land on the pose's world joints wherever the object is (the
pose's skeleton being the rig's rest scaled by s). Redoing the derivation in armature space,
the rig's point x must go to ``O^-1 (p_j + s W_j (x - r_j)) = O^-1 p_j + R_O^-1 W_j (x - r_j)``,
so ``M_j = T(O^-1 p_j) R_O^-1 W_j B_j``: the non-root bones keep ``B_j^-1 L_j B_j`` and only
the root changes, to rotation ``B_root^-1 R_O^-1 L_root B_root`` and location
``B_root^-1 (O^-1 root_translation - h_root)``. This is exact when the rig's rest (times s)
is the pose's skeleton (``load_rig(height=...)``); otherwise the limbs keep the rig's
proportions, and the root's translation is scaled (about the world origin) by the rig's
leg length over the performer's (``root_scale``: hip, knee and ankle from the root, both
sides): a rig built for a taller or shorter performer, or a character of other
proportions, keeps its feet on the floor and its strides in step, as retargeted motion
does. A matching rig gets a scale of exactly 1.

``PoseMapper`` keeps the armature's and bones' *names* (not Python references, which undo and
file loads invalidate) and writes all bones at once with ``foreach_set``; the bake uses
``basis_arrays``, which also keeps each bone's quaternions on one hemisphere from frame to
frame so that interpolated keys take the short way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import bpy
import numpy as np

from ..body.skeleton import JOINTS, N_JOINTS
from ..errors import TakeError
from ..tracking.types import Pose

ROOT = 0  # humanoid_root is JOINTS[0]
# the legs' chains from the root (index pairs into JOINTS), both sides: their total length
# measures a rig against a performer (``root_scale``)
_LEG = [(JOINTS.index(a), JOINTS.index(b)) for a, b in (
    ("humanoid_root", "sacroiliac"), ("sacroiliac", "l_hip"), ("l_hip", "l_knee"),
    ("l_knee", "l_talocrural"), ("sacroiliac", "r_hip"), ("r_hip", "r_knee"),
    ("r_knee", "r_talocrural"))]
_SAME_SCALE = 1e-4  # a relative difference of leg lengths below this is float noise: 1


def leg_length(joints: np.ndarray) -> float:
    """The legs' chain length (m) of joint centres (..., N_JOINTS, 3) (the median over
    poses): the root to each ankle through the sacroiliac, hip and knee, both sides summed.
    NaN if none is finite."""
    j = np.asarray(joints, dtype=np.float64).reshape(-1, N_JOINTS, 3)
    a, b = np.array(_LEG).T
    total = np.linalg.norm(j[:, b] - j[:, a], axis=-1).sum(axis=-1)
    total = total[np.isfinite(total)]
    return float(np.median(total)) if len(total) else float("nan")


def hemisphere_continuous(q: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Quaternions (N, ..., 4) with signs flipped so that each key is on the same hemisphere
    as the one before it along axis 0; the first is put on ``previous``'s hemisphere (the
    last key already baked) or, without it, made w >= 0."""
    q = np.array(q, dtype=np.float64, copy=True)
    if len(q) == 0:
        return q
    ref = q[0, ..., :1] if previous is None else np.sum(q[0] * previous, -1, keepdims=True)
    q[0] *= np.where(ref < 0, -1.0, 1.0)
    if len(q) > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        signs = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        q[1:] *= signs[..., None]
    return q


def stack_poses(poses: Sequence[Pose]) -> tuple[np.ndarray, np.ndarray]:
    """Root translations (N, 3) and local rotations (N, N_JOINTS, 4) of a pose sequence."""
    if len(poses) == 0:
        return np.zeros((0, 3)), np.zeros((0, N_JOINTS, 4))
    root = np.array([p.root_translation for p in poses], dtype=np.float64)
    rot = np.array([p.rotations for p in poses], dtype=np.float64)
    return _checked(root, rot)


def _checked(root, rot) -> tuple[np.ndarray, np.ndarray]:
    root = np.asarray(root, dtype=np.float64)
    rot = np.asarray(rot, dtype=np.float64)
    if rot.ndim == 2:
        rot, root = rot[None], root.reshape(1, -1)
    if rot.ndim != 3 or rot.shape[1:] != (N_JOINTS, 4):
        raise TakeError(f"poses have rotations of shape {rot.shape[1:]}, expected "
                        f"({N_JOINTS}, 4) for the H-Anim LOA1 skeleton.",
                        "produce the poses with golem_addon.body (IK or forward kinematics).")
    if root.shape != (len(rot), 3):
        raise TakeError(f"{root.shape} root translations for {len(rot)} poses.",
                        "give one (x, y, z) root translation per pose.")
    if not (np.all(np.isfinite(rot)) and np.all(np.isfinite(root))):
        raise TakeError("some poses have NaN or infinite values.",
                        "drop the frames the solver could not solve before baking.")
    return root, rot


class PoseMapper:
    """Maps poses onto an H-Anim armature's pose bones (live ``apply``, bake arrays).

    The armature needs the 18 H-Anim 2.0 bones (others are left alone) and its rest pose
    must be the H-Anim standing pose (``load_rig``'s rig; any rolls work). Constructing a
    mapper sets those bones' ``rotation_mode`` to ``'QUATERNION'``.
    """

    def __init__(self, armature_object: bpy.types.Object):
        ob = armature_object
        if ob is None or ob.type != "ARMATURE":
            raise TakeError(f"{getattr(ob, 'name', ob)!r} is not an armature.",
                            "pick the Golem H-Anim rig (or any armature with H-Anim 2.0 bones).")
        bones = ob.data.bones
        missing = [j for j in JOINTS if j not in bones]
        if missing:
            raise TakeError(f"armature {ob.name!r} lacks the H-Anim bones {missing}.",
                            "use the Golem rig or rename the bones to H-Anim 2.0 names.")
        self.object_name = ob.name
        # (the session's own id of the object: found again after a rename)
        self._uid = getattr(ob, "session_uid", None)
        self.bone_names = JOINTS
        mats = np.array([np.array(bones[j].matrix_local, dtype=np.float64) for j in JOINTS])
        rest = mats[:, :3, :3] / np.linalg.norm(mats[:, :3, :3], axis=1, keepdims=True)
        # Conjugating a quaternion by B_j (B_j^-1 q B_j) keeps w and rotates its vector part
        # by B_j^-1: one (3, 3) matrix per bone, applied to all frames at once.
        self._rest_inv = np.ascontiguousarray(np.transpose(rest, (0, 2, 1)))  # R(B_j)^T
        self._rest_root = mats[ROOT, :3, 3].copy()  # h_root, armature space
        self._rest_leg = leg_length(mats[:, :3, 3])  # armature space (times the object's scale)
        self._live_leg: float | None = None  # the performer's, from the first pose applied
        self._index_bones(ob)
        for j in JOINTS:
            ob.pose.bones[j].rotation_mode = "QUATERNION"

    def _index_bones(self, ob) -> None:
        names = [pb.name for pb in ob.pose.bones]
        self._n_pose_bones = len(names)
        self._slot = np.array([names.index(j) for j in JOINTS])  # JOINTS -> pose.bones
        self._only_ours = self._n_pose_bones == N_JOINTS

    @property
    def object(self) -> bpy.types.Object:
        """The armature, by name, or by its session id after a rename (then the name
        follows)."""
        ob = bpy.data.objects.get(self.object_name)
        uid = self._uid
        if uid is not None and (ob is None or getattr(ob, "session_uid", uid) != uid):
            ob = next((o for o in bpy.data.objects if getattr(o, "session_uid", None) == uid),
                      None)
            if ob is not None:
                self.object_name = ob.name
        if ob is None or ob.type != "ARMATURE":
            raise TakeError(f"the armature {self.object_name!r} no longer exists.",
                            "pick the rig again (it was renamed, deleted or a file was loaded).")
        return ob

    # -- the mapping ---------------------------------------------------------------------------

    def _object_frame(self, ob) -> tuple[np.ndarray, np.ndarray]:
        """Left-multiplication matrix (4, 4) of R_O^-1 and the world->armature matrix O^-1."""
        mw = ob.matrix_world
        w, x, y, z = mw.to_quaternion().conjugated()  # R_O^-1 (the scale is divided out)
        left = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
        return left, np.array(mw.inverted_safe(), dtype=np.float64)

    def root_scale(self, joints: np.ndarray) -> float:
        """The factor (rig's leg length over the performer's, ``leg_length``) the root's
        translation is scaled by, for poses whose joint centres are ``joints``
        (..., N_JOINTS, 3): 1.0 for a rig of the performer's proportions (or when the
        joints say nothing)."""
        return self._scale_for(self.object, leg_length(joints))

    def _scale_for(self, ob, leg: float) -> float:
        """``root_scale`` for a performer's leg length ``leg`` (m) and the object ``ob``."""
        sx, sy, sz = ob.matrix_world.to_scale()
        k = self._rest_leg * ((sx + sy + sz) / 3.0) / leg
        return 1.0 if not (k == k and 0.0 < k < math.inf) or abs(k - 1.0) < _SAME_SCALE \
            else float(k)

    def _basis(self, root: np.ndarray, rot: np.ndarray, ob, root_scale: float = 1.0
               ) -> tuple[np.ndarray, np.ndarray]:
        left, inv_o = self._object_frame(ob)
        if root_scale != 1.0:
            root = root * root_scale
        q = np.empty_like(rot)
        q[..., 0] = rot[..., 0]
        q[..., 1:] = np.einsum("jab,njb->nja", self._rest_inv, rot[..., 1:])
        q0 = rot[:, ROOT] @ left.T  # R_O^-1 L_root
        q[:, ROOT, 0] = q0[:, 0]
        q[:, ROOT, 1:] = q0[:, 1:] @ self._rest_inv[ROOT].T
        local_root = root @ inv_o[:3, :3].T + inv_o[:3, 3] - self._rest_root
        loc = local_root @ self._rest_inv[ROOT].T  # B_root^-1 (O^-1 p - h_root)
        return loc, q

    def basis_arrays(self, poses: Sequence[Pose] | None = None, *,
                     root_translation: np.ndarray | None = None,
                     rotations: np.ndarray | None = None,
                     continuous: bool = True, root_scale: float = 1.0
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Pose-bone basis of a pose sequence: root locations (N, 3) (the root bone's
        ``location``) and quaternions (N, N_JOINTS, 4) (w, x, y, z; ``rotation_quaternion``
        of each bone in ``JOINTS`` order). Give ``poses`` (the root scaled by
        ``root_scale`` of their joints) or the two arrays (scaled by ``root_scale``). With
        ``continuous`` each bone's quaternions stay on one hemisphere across frames."""
        if poses is not None:
            if root_scale != 1.0:
                raise TakeError("basis_arrays got poses and a root_scale: the poses' joints "
                                "give the scale.", "pass either poses, or the arrays and "
                                "root_scale.")
            root_translation, rotations = stack_poses(poses)
            root_scale = self.root_scale(np.array([p.joints for p in poses]))
        root, rot = _checked(root_translation, rotations)
        rot = rot / np.linalg.norm(rot, axis=-1, keepdims=True)
        loc, q = self._basis(root, rot, self.object, root_scale)
        if continuous:
            q = hemisphere_continuous(q)
        return loc, q

    # -- live ----------------------------------------------------------------------------------

    def apply(self, pose: Pose) -> bool:
        """Set the armature's pose bones to ``pose`` now (one foreach_set per channel).
        A pose with NaN or infinite values is skipped (the last good one stays): False."""
        rot = np.asarray(pose.rotations, dtype=np.float64)
        root = np.asarray(pose.root_translation, dtype=np.float64)
        if not (np.isfinite(rot).all() and np.isfinite(root).all()):
            return False
        ob = self.object
        pbones = ob.pose.bones
        if len(pbones) != self._n_pose_bones:
            self._index_bones(ob)
        if self._live_leg is None:  # (one performer's poses: their legs' length is fixed)
            self._live_leg = leg_length(pose.joints)
        loc, q = self._basis(root[None], rot[None], ob, self._scale_for(ob, self._live_leg))
        if self._only_ours:
            quats = np.empty((N_JOINTS, 4), dtype=np.float32)
            locs = np.zeros((N_JOINTS, 3), dtype=np.float32)
        else:
            quats = np.empty(self._n_pose_bones * 4, dtype=np.float32)
            locs = np.empty(self._n_pose_bones * 3, dtype=np.float32)
            pbones.foreach_get("rotation_quaternion", quats)
            pbones.foreach_get("location", locs)
            quats = quats.reshape(-1, 4)
            locs = locs.reshape(-1, 3)
            locs[self._slot] = 0.0
        quats[self._slot] = q[0]
        locs[self._slot[ROOT]] = loc[0]
        pbones.foreach_set("rotation_quaternion", quats.ravel())
        pbones.foreach_set("location", locs.ravel())
        ob.update_tag()
        return True

    def rest(self) -> None:
        """Put the H-Anim bones back in their rest pose."""
        ob = self.object
        for j in JOINTS:
            pb = ob.pose.bones[j]
            pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
            pb.location = (0.0, 0.0, 0.0)
        ob.update_tag()
