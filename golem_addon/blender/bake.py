"""Bake a sequence of poses into an action on an H-Anim armature, fast.

The channels are the root bone's ``location`` and every bone's ``rotation_quaternion``
(3 + 4 x 18 = 75 fcurves), created once and filled in one go: ``keyframe_points.add(N)``
then ``foreach_set("co", ...)`` and ``foreach_set("interpolation", ...)``, then ``update()``.
Values come from ``PoseMapper.basis_arrays`` (the one pose-to-bones mapping), with each
bone's quaternions on one hemisphere from key to key.

Interpolation is LINEAR: the take is sampled at every frame, so keys sit on every frame and
there is nothing to smooth; Bezier handles would overshoot between samples (sub-frame
evaluation, motion blur, time remapping), linear never leaves the measured range.

Blender API (see ``keyframe_api``): 4.4 and newer use slotted actions (an ``OBJECT`` slot
assigned to the armature's animation data, the fcurves in the slot's channelbag on the
action's first keyframe strip), 4.2 and 4.3 the legacy ``action.fcurves``. Each bone's
channels are grouped under the bone's name, as Blender's own keying does.

Appending: ``bake_poses(..., append=True)`` (or ``bake_arrays``) adds frames after the
keys already on the armature's action, e.g. a recorder flushing its journal in chunks.
"""

from __future__ import annotations

from collections.abc import Sequence

import bpy
import numpy as np

from ..body.skeleton import JOINTS, N_JOINTS
from ..errors import TakeError
from ..tracking.types import Pose
from .posemap import ROOT, PoseMapper, hemisphere_continuous, stack_poses

LOCATION = "location"
ROTATION = "rotation_quaternion"
DEFAULT_ACTION = "Golem Take"


def keyframe_api(version: tuple[int, ...]) -> str:
    """Which keyframe API a Blender version has: ``"slotted"`` (4.4+) or ``"legacy"``."""
    return "slotted" if tuple(version[:2]) >= (4, 4) else "legacy"


def channels() -> list[tuple[str, str, int]]:
    """The baked channels in order: (bone, data path, array index)."""
    out = [(JOINTS[ROOT], f'pose.bones["{JOINTS[ROOT]}"].{LOCATION}', i) for i in range(3)]
    for j in JOINTS:
        out += [(j, f'pose.bones["{j}"].{ROTATION}', i) for i in range(4)]
    return out


def _assign_action(ob: bpy.types.Object, action: bpy.types.Action, api: str):
    """Assign ``action`` to ``ob``; the container that owns its fcurves (and groups)."""
    ad = ob.animation_data or ob.animation_data_create()
    if api == "legacy":
        action.id_root = "OBJECT"
        ad.action = action
        return action
    ad.action = action
    slot = ad.action_slot
    if slot is None:
        slot = next((s for s in action.slots if s.target_id_type == "OBJECT"), None)
        if slot is None:
            slot = action.slots.new(id_type="OBJECT", name=ob.name)
        ad.action_slot = slot
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


def _fcurve(container, api: str, path: str, index: int, group: str):
    fc = container.fcurves.find(path, index=index)
    if fc is not None:
        return fc
    if api == "legacy":
        return container.fcurves.new(path, index=index, action_group=group)
    try:  # 5.0: the channelbag makes the group
        return container.fcurves.new(path, index=index, group_name=group)
    except TypeError:  # 4.4/4.5: no group_name yet
        fc = container.fcurves.new(path, index=index)
        fc.group = container.groups.get(group) or container.groups.new(group)
        return fc


_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def _fill(fc, frames: np.ndarray, values: np.ndarray) -> None:
    kp = fc.keyframe_points
    start = len(kp)
    n = len(frames)
    kp.add(n)
    co = np.empty((start + n, 2), dtype=np.float32)
    interp = np.empty(start + n, dtype=np.int32)
    if start:
        kp.foreach_get("co", co.ravel())
        kp.foreach_get("interpolation", interp)
    co[start:, 0] = frames
    co[start:, 1] = values
    interp[start:] = _LINEAR
    kp.foreach_set("co", co.ravel())
    kp.foreach_set("interpolation", interp)
    fc.update()


def _last_keys(container, mapper_channels) -> tuple[float | None, np.ndarray | None]:
    """Frame and quaternions (N_JOINTS, 4) of the last existing keys, if any."""
    last_frame, quats = None, np.zeros((N_JOINTS, 4))
    for k, (bone, path, index) in enumerate(mapper_channels):
        fc = container.fcurves.find(path, index=index)
        if fc is None or len(fc.keyframe_points) == 0:
            return None, None
        key = fc.keyframe_points[-1].co
        last_frame = key[0] if last_frame is None else max(last_frame, key[0])
        if k >= 3:
            quats[JOINTS.index(bone), index] = key[1]
    return last_frame, quats


FPS_KEY = "golem_fps"  # custom property of a baked action: its frame rate
ROOT_SCALE_KEY = "golem_root_scale"  # its root translation's factor (PoseMapper.root_scale)


def ensure_slot(armature: bpy.types.Object) -> None:
    """Give the armature's action a slot when it has none (4.4+): an action picked in
    Blender's Action editor is assigned without one when its slot was made for another
    object, and then animates nothing. The first slot for objects is taken."""
    ad = armature.animation_data
    if keyframe_api(bpy.app.version) == "legacy" or ad is None or ad.action is None:
        return
    if ad.action_slot is None:
        slot = next((s for s in ad.action.slots if s.target_id_type == "OBJECT"), None)
        if slot is not None:
            ad.action_slot = slot


def set_fps(scene: bpy.types.Scene, fps: float) -> None:
    """Set the scene's frame rate (fps / fps_base) to ``fps`` frames per second."""
    if not (fps > 0 and np.isfinite(fps)):
        raise TakeError(f"frame rate {fps!r} is not a positive number.", "pass fps > 0.")
    base = max(1, round(fps))
    scene.render.fps = int(base)
    scene.render.fps_base = base / fps


def bake_arrays(armature: bpy.types.Object, root_translation: np.ndarray,
                rotations: np.ndarray, action_name: str = DEFAULT_ACTION,
                fps: float | None = None, frame_start: int = 1, *, append: bool = False,
                scene: bpy.types.Scene | None = None,
                joints: np.ndarray | None = None) -> bpy.types.Action:
    """Bake N poses given as arrays (root translations (N, 3), local rotations
    (N, N_JOINTS, 4), as in ``Pose``) onto ``armature`` at frames ``frame_start ...``.

    Without ``append`` a new action named ``action_name`` is made and assigned (an existing
    action of that name is left alone; Blender numbers the new one). With ``append`` the keys
    go after those of the armature's current action (``frame_start`` is then the first new
    frame, at least one after the last key; ``action_name`` is used only when the armature
    has no action). The scene's frame range covers the whole action; ``fps`` sets its frame
    rate. A new action gets a fake user: the take is kept in the saved file when another one
    replaces it on the armature. ``joints`` (N, N_JOINTS, 3), the poses' joint centres,
    scale the root's translation to the rig (``PoseMapper.root_scale``; the factor is kept
    on the action as ``golem_root_scale``). Returns the action.
    """
    scene = scene or bpy.context.scene
    mapper = PoseMapper(armature)
    api = keyframe_api(bpy.app.version)
    scale = mapper.root_scale(joints) if joints is not None and len(joints) else 1.0
    # (the poses checked before anything is made: a bad pose leaves no empty action)
    loc, quat = mapper.basis_arrays(root_translation=root_translation, rotations=rotations,
                                    continuous=False, root_scale=scale)
    ad = armature.animation_data
    action = ad.action if (append and ad is not None and ad.action is not None) else None
    new_action = action is None
    if new_action:
        action = bpy.data.actions.new(action_name)
        # a take is kept when the next one replaces it on the armature (an action without
        # users is dropped when the file is saved)
        action.use_fake_user = True
    container = _assign_action(armature, action, api)
    chans = channels()
    first = int(frame_start)
    last_q = None
    if not new_action:
        last_frame, last_q = _last_keys(container, chans)
        if last_frame is not None and first <= last_frame:
            raise TakeError(f"cannot append at frame {first}: the action {action.name!r} "
                            f"already has keys up to frame {last_frame:g}.",
                            f"append from frame {int(last_frame) + 1}.")
    quat = hemisphere_continuous(quat, last_q)
    n = len(loc)
    if n == 0:
        return action
    frames = first + np.arange(n, dtype=np.float64)
    for bone, path, index in chans:
        values = loc[:, index] if path.endswith(LOCATION) else quat[:, JOINTS.index(bone), index]
        _fill(_fcurve(container, api, path, index, bone), frames, values)
    # The pose channels the action does not key are set to rest, so the take is what plays.
    for j in JOINTS:
        pb = armature.pose.bones[j]
        pb.rotation_mode = "QUATERNION"
        if j != JOINTS[ROOT]:
            pb.location = (0.0, 0.0, 0.0)
        pb.scale = (1.0, 1.0, 1.0)
    if new_action or ROOT_SCALE_KEY not in action:
        action[ROOT_SCALE_KEY] = scale
    if fps is not None:
        set_fps(scene, fps)
        action[FPS_KEY] = float(fps)  # the take's own rate, for its exports (scene's may change)
    lo, hi = action_frame_range(action, armature)
    scene.frame_start, scene.frame_end = int(lo), int(hi)
    return action


def bake_poses(armature: bpy.types.Object, poses: Sequence[Pose],
               action_name: str = DEFAULT_ACTION, fps: float | None = None,
               frame_start: int = 1, *, append: bool = False,
               scene: bpy.types.Scene | None = None) -> bpy.types.Action:
    """Bake ``poses`` (one per frame) onto ``armature``; see ``bake_arrays``."""
    root, rot = stack_poses(poses)
    joints = np.array([p.joints for p in poses]) if len(poses) else None
    return bake_arrays(armature, root, rot, action_name, fps, frame_start, append=append,
                       scene=scene, joints=joints)


def action_fcurves(action: bpy.types.Action, armature: bpy.types.Object | None = None):
    """The action's fcurves for the armature's slot (4.4+) or the legacy list."""
    if keyframe_api(bpy.app.version) == "legacy":
        return list(action.fcurves)
    slot = None
    if armature is not None and armature.animation_data is not None:
        slot = armature.animation_data.action_slot
    out = []
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                if slot is None or bag.slot == slot:
                    out.extend(bag.fcurves)
    return out


def action_frame_range(action: bpy.types.Action, armature=None) -> tuple[float, float]:
    """First and last keyed frame of the action."""
    lo, hi = np.inf, -np.inf
    for fc in action_fcurves(action, armature):
        if len(fc.keyframe_points):
            a, b = fc.range()
            lo, hi = min(lo, a), max(hi, b)
    if not np.isfinite(lo):
        raise TakeError(f"action {action.name!r} has no keys.", "bake some poses first.")
    return float(lo), float(hi)
