"""Baking poses into an action, on the real bpy (headless)."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from golem_addon.blender import bake as bakemod
from golem_addon.blender.bake import (
    action_fcurves,
    action_frame_range,
    bake_arrays,
    bake_poses,
    keyframe_api,
)
from golem_addon.blender.rig import load_rig
from golem_addon.body import kinematics as K
from golem_addon.body.skeleton import JOINTS, skeleton_for_height
from golem_addon.errors import TakeError
from golem_addon.tracking.types import Pose

pytestmark = pytest.mark.bpy
HEIGHT = 1.7


def motion(n: int, seed: int = 0, t0: float = 0.0):
    """A smooth take: every joint swings about its own axis, the root walks and turns."""
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / 30.0
    axes = rng.normal(size=(len(JOINTS), 3))
    amp = rng.uniform(0.2, 1.0, len(JOINTS))
    phase = rng.uniform(0, 2 * np.pi, len(JOINTS))
    rot = K.from_axis_angle(axes[None], amp * np.sin(2.0 * t[:, None] + phase))
    rot[:, 0] = K.multiply(K.from_axis_angle([0.0, 0.0, 1.0], 0.8 * t), rot[:, 0])  # turning
    sk = skeleton_for_height(HEIGHT)
    root = sk.rest[0] + np.stack([np.sin(t), 0.4 * t, 0.03 * np.sin(4 * t)], -1)
    joints = K.forward_kinematics(sk, root, rot)
    return [Pose(i, float(t[i]), root[i], rot[i], joints[i]) for i in range(n)]


@pytest.fixture
def rig():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return load_rig(bpy.context.scene, height=HEIGHT)


def world_heads(ob, frame: float) -> np.ndarray:
    scene = bpy.context.scene
    scene.frame_set(int(frame), subframe=frame - int(frame))
    m = np.array(ob.matrix_world)
    return np.array([ob.pose.bones[j].head for j in JOINTS]) @ m[:3, :3].T + m[:3, 3]


def test_keyframe_api_switch():
    assert keyframe_api((4, 2, 0)) == "legacy"
    assert keyframe_api((4, 3, 2)) == "legacy"
    assert keyframe_api((4, 4, 0)) == "slotted"
    assert keyframe_api((4, 5, 3)) == "slotted"
    assert keyframe_api((5, 0, 1)) == "slotted"
    assert keyframe_api(bpy.app.version) == "slotted"  # the installed bpy 5.0.1


def test_baked_action_has_the_bones_frames_and_values(rig):
    poses = motion(90)
    scene = bpy.context.scene
    action = bake_poses(rig, poses, "Walk", fps=25, frame_start=11)
    ad = rig.animation_data
    assert ad.action == action and action.name == "Walk"
    assert ad.action_slot is not None and ad.action_slot.target_id_type == "OBJECT"
    curves = action_fcurves(action, rig)
    got = {(fc.data_path, fc.array_index) for fc in curves}
    expected = {('pose.bones["humanoid_root"].location', i) for i in range(3)}
    expected |= {(f'pose.bones["{j}"].rotation_quaternion', i) for j in JOINTS for i in range(4)}
    assert got == expected and len(curves) == len(expected)
    for fc in curves:
        assert fc.group is not None and fc.group.name in fc.data_path
        assert len(fc.keyframe_points) == 90
        co = np.empty(180, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        np.testing.assert_array_equal(co[0::2], np.arange(11, 101))
        assert {k.interpolation for k in fc.keyframe_points} == {"LINEAR"}
    assert (scene.frame_start, scene.frame_end) == (11, 100)
    assert action_frame_range(action, rig) == (11.0, 100.0)
    assert scene.render.fps == 25 and scene.render.fps_base == pytest.approx(1.0)
    for k in (0, 1, 44, 89):
        np.testing.assert_allclose(world_heads(rig, 11 + k), poses[k].joints, atol=1e-4)


@pytest.mark.parametrize("performer", [1.5, 1.95])
def test_a_rig_of_another_height_keeps_its_feet_on_the_floor(rig, performer):
    """The rig is built for 1.7 m, the performer is shorter or taller: the root's translation
    is scaled by the legs' ratio, so the rig's ankles stand where its rest puts them (they
    sank 3 cm for 1.5 m and floated 4 cm for 1.95 m) and a stride covers the rig's own
    length; live (``PoseMapper.apply``) as baked. The factor is kept on the action."""
    from golem_addon.blender.posemap import PoseMapper, leg_length

    sk = skeleton_for_height(performer)
    n = 40
    t = np.arange(n) / 30.0
    rot = np.tile([1.0, 0.0, 0.0, 0.0], (n, len(JOINTS), 1))
    root = sk.rest[0] + np.stack([0.5 * t, 0.2 * t, 0 * t], -1)  # gliding, standing tall
    joints = K.forward_kinematics(sk, root, rot)
    poses = [Pose(i, float(t[i]), root[i], rot[i], joints[i]) for i in range(n)]
    ankles = [JOINTS.index("l_talocrural"), JOINTS.index("r_talocrural")]
    rest = np.array([rig.data.bones[j].head_local for j in JOINTS])
    k = leg_length(rest) / leg_length(joints)
    assert k == pytest.approx(1.7 / performer, rel=0.01)
    action = bake_poses(rig, poses, "Glide", fps=30)
    assert action["golem_root_scale"] == pytest.approx(k, rel=1e-6)
    for i in (0, 39):
        heads = world_heads(rig, 1 + i)
        np.testing.assert_allclose(heads[ankles, 2], rest[ankles, 2], atol=1e-4)
        np.testing.assert_allclose(heads[0], k * root[i], atol=1e-4)
    rig.animation_data.action = None
    mapper = PoseMapper(rig)
    assert mapper.apply(poses[39])
    bpy.context.view_layer.update()
    m = np.array(rig.matrix_world)
    heads = np.array([rig.pose.bones[j].head for j in JOINTS]) @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(heads[ankles, 2], rest[ankles, 2], atol=1e-4)
    np.testing.assert_allclose(heads[0], k * root[39], atol=1e-4)


def test_a_rig_of_the_performers_height_is_not_scaled(rig):
    from golem_addon.blender.posemap import PoseMapper

    action = bake_poses(rig, motion(5), "Same", fps=30)
    assert action["golem_root_scale"] == 1.0
    with pytest.raises(TakeError, match="poses and a root_scale"):  # (the joints give it)
        PoseMapper(rig).basis_arrays(motion(2), root_scale=2.0)


def test_quaternion_keys_stay_on_one_hemisphere(rig):
    poses = motion(60, seed=2)
    for i, p in enumerate(poses):  # the same rotations, with random signs
        p.rotations = p.rotations * (-1.0 if i % 3 == 1 else 1.0)
    action = bake_poses(rig, poses, "Signs")
    for j in JOINTS:
        q = np.stack([_values(action, rig, f'pose.bones["{j}"].rotation_quaternion', i)
                      for i in range(4)], -1)
        assert np.all(np.sum(q[1:] * q[:-1], -1) > 0), j
    # Between two keys the interpolated pose lies between them (no flip through rest).
    mid = world_heads(rig, 20.5)
    np.testing.assert_allclose(mid, 0.5 * (poses[19].joints + poses[20].joints), atol=0.01)


def _values(action, rig, path, index) -> np.ndarray:
    fc = next(f for f in action_fcurves(action, rig) if f.data_path == path
              and f.array_index == index)
    co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co[1::2].astype(np.float64)


def test_appending_frames_continues_the_take(rig):
    poses = motion(80, seed=4)
    first = bake_poses(rig, poses[:50], "Live", fps=30)
    tail = poses[50:]
    for p in tail:  # flip the signs of the second chunk: continuity must hold at the seam
        p.rotations = -p.rotations
    again = bake_poses(rig, tail, "ignored", frame_start=51, append=True)
    assert again == first and "ignored" not in bpy.data.actions
    assert all(len(fc.keyframe_points) == 80 for fc in action_fcurves(first, rig))
    assert (bpy.context.scene.frame_start, bpy.context.scene.frame_end) == (1, 80)
    for k in (0, 49, 50, 79):
        np.testing.assert_allclose(world_heads(rig, 1 + k), poses[k].joints, atol=1e-4)
    q = np.stack([_values(first, rig, 'pose.bones["l_elbow"].rotation_quaternion', i)
                  for i in range(4)], -1)
    assert np.sum(q[49] * q[50]) > 0
    with pytest.raises(TakeError, match="already has keys up to frame 80"):
        bake_poses(rig, tail[:5], frame_start=70, append=True)


def test_bake_arrays_and_frame_rate(rig):
    poses = motion(10)
    root = np.array([p.root_translation for p in poses])
    rot = np.array([p.rotations for p in poses])
    bake_arrays(rig, root, rot, "Arrays", fps=29.97)
    scene = bpy.context.scene
    assert scene.render.fps == 30
    assert scene.render.fps / scene.render.fps_base == pytest.approx(29.97)
    np.testing.assert_allclose(world_heads(rig, 5), poses[4].joints, atol=1e-4)
    with pytest.raises(TakeError, match="frame rate"):
        bakemod.set_fps(scene, 0.0)
    with pytest.raises(TakeError, match="rotations of shape"):
        bake_arrays(rig, root, rot[:, :5], "Bad")
    # a pose that is not a number is refused before anything is made (it left an empty
    # take with a fake user behind), and the armature keeps its take
    rot[3, 2, 0] = np.nan
    actions = len(bpy.data.actions)
    with pytest.raises(TakeError, match="some poses have NaN or infinite values"):
        bake_arrays(rig, root, rot, "NaN take")
    assert len(bpy.data.actions) == actions and rig.animation_data.action.name == "Arrays"
    assert scene.render.fps / scene.render.fps_base == pytest.approx(29.97)
    assert bpy.data.actions["Arrays"][bakemod.FPS_KEY] == pytest.approx(29.97)
