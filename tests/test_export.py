"""FBX, BVH, .blend and joints.csv exports, read back by Blender and by an independent
BVH parser (the PyPI ``bvh`` package), on the real bpy (headless)."""

from __future__ import annotations

import bpy
import bvh  # the independent BVH parser (test extras)
import numpy as np
import pytest
from test_bake import motion  # tests/ is on sys.path under pytest

from golem_addon.blender.bake import bake_poses
from golem_addon.blender.export import (
    export_bvh,
    export_fbx,
    export_take,
)
from golem_addon.blender.rig import load_rig
from golem_addon.body.skeleton import JOINTS, PARENT, skeleton_for_height, world_to_spec
from golem_addon.errors import TakeError

pytestmark = pytest.mark.bpy
N = 45
FPS = 30.0


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    out = tmp_path_factory.mktemp("take")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    poses = motion(N, seed=5)
    load_rig(bpy.context.scene, name="Users rig")  # something of the user's in the file
    before = _id_counts()
    files = export_take(poses, skeleton_for_height(1.7), FPS, blend=out / "take.blend",
                        fbx=out / "take.fbx", bvh=out / "sub" / "take.bvh")
    assert _id_counts() == before  # the current file is left as it was
    assert "Users rig" in bpy.context.scene.objects
    return poses, files


def _id_counts() -> dict[str, int]:
    return {name: len(coll) for name in dir(bpy.data)
            if isinstance(coll := getattr(bpy.data, name, None), bpy.types.bpy_prop_collection)}


def _heads(ob) -> np.ndarray:
    m = np.array(ob.matrix_world)
    return np.array([ob.pose.bones[j].head for j in JOINTS]) @ m[:3, :3].T + m[:3, 3]


def test_fbx_reimports_with_the_same_bones_frames_and_poses(take):
    poses, files = take
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # Blender's FBX importer shifts keys by anim_offset (default 1 frame): keep the frames.
    bpy.ops.import_scene.fbx(filepath=str(files["fbx"]), anim_offset=0.0)
    scene = bpy.context.scene
    arm = next(o for o in scene.objects if o.type == "ARMATURE")
    assert sorted(b.name for b in arm.data.bones) == sorted(JOINTS)  # no leaf bones
    assert {b.name: b.parent.name if b.parent else None for b in arm.data.bones} == PARENT
    meshes = [o for o in scene.objects if o.type == "MESH"]
    assert meshes and any(m.type == "ARMATURE" for m in meshes[0].modifiers)
    assert tuple(arm.animation_data.action.frame_range) == (1.0, float(N))
    for k in (0, 1, 22, N - 1):
        scene.frame_set(k + 1)
        np.testing.assert_allclose(_heads(arm), poses[k].joints, atol=1e-3)


def _euler_matrix(axis: str, degrees: np.ndarray) -> np.ndarray:
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    rows = {"X": [[one, zero, zero], [zero, c, -s], [zero, s, c]],
            "Y": [[c, zero, s], [zero, one, zero], [-s, zero, c]],
            "Z": [[c, -s, zero], [s, c, zero], [zero, zero, one]]}[axis]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def test_bvh_reads_back_with_an_independent_parser(take):
    poses, files = take
    mocap = bvh.Bvh(files["bvh"].read_text())
    names = mocap.get_joints_names()
    assert sorted(names) == sorted(JOINTS)
    for name in names:
        parent = mocap.joint_parent(name)
        assert (parent.name if parent is not None else None) == PARENT[name]
    assert mocap.nframes == N and len(mocap.frames) == N
    assert mocap.frame_time == pytest.approx(1.0 / FPS, abs=1e-6)
    truth = world_to_spec(np.array([p.joints for p in poses]))
    np.testing.assert_allclose(_bvh_joints(mocap), truth, atol=1e-3)
    # the root's OFFSET is zero: readers that add it to the (absolute) position channels,
    # as three.js does, get the same figure (the rest position made it float 0.8 m up)
    assert mocap.joint_offset("humanoid_root") == (0.0, 0.0, 0.0)


def _bvh_joints(mocap) -> np.ndarray:
    """Forward kinematics from a BVH file alone, with BVH's rules: a joint's transform is
    parent * T(offset) * R(channels, in the order listed); the root's position channels
    are absolute. (frames, joints, 3) in the file's axes."""
    n = mocap.nframes
    world_r, world_p = {}, {}
    for name in mocap.get_joints_names():
        chans = mocap.joint_channels(name)
        rot_chans = [c for c in chans if c.endswith("rotation")]
        values = np.array(mocap.frames_joint_channels(name, rot_chans))
        r = np.broadcast_to(np.eye(3), (n, 3, 3))
        for i, c in enumerate(rot_chans):
            r = r @ _euler_matrix(c[0], values[:, i])
        parent = PARENT[name]
        if parent is None:
            assert chans[:3] == ["Xposition", "Yposition", "Zposition"]
            world_p[name] = np.array(mocap.frames_joint_channels(name, chans[:3]))
            world_r[name] = r
        else:
            assert len(chans) == 3  # rotations only below the root
            offset = np.array(mocap.joint_offset(name))
            world_p[name] = world_p[parent] + world_r[parent] @ offset
            world_r[name] = world_r[parent] @ r
    return np.stack([world_p[j] for j in JOINTS], axis=1)


def test_blend_holds_the_rig_and_the_baked_take(take):
    poses, files = take
    bpy.ops.wm.open_mainfile(filepath=str(files["blend"]))
    scene = bpy.data.scenes["Golem Take"]
    arm = scene.objects["Golem_HAnim"]
    assert arm.animation_data.action.name == "Golem Take"
    assert (scene.frame_start, scene.frame_end) == (1, N)
    assert scene.render.fps == 30
    assert "Golem_HAnim_body" in scene.objects
    with bpy.context.temp_override(scene=scene):
        scene.frame_set(12)
    np.testing.assert_allclose(_heads(arm), poses[11].joints, atol=1e-4)
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_unwritable_paths_and_empty_takes_are_take_errors(tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ob = load_rig(bpy.context.scene)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(TakeError, match="cannot create the folder"):
        export_fbx(blocker / "take.fbx", ob)
    with pytest.raises(TakeError, match="is a folder"):
        export_bvh(tmp_path, ob)
    with pytest.raises(TakeError, match="no poses"):
        export_take([], skeleton_for_height(1.7), 30.0, fbx=tmp_path / "x.fbx")


def test_frame_subrange_and_z_up_bvh(tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    ob = load_rig(scene, height=1.7)
    poses = motion(20, seed=9)
    bake_poses(ob, poses, "Sub", fps=FPS)
    selected_before = [o.name for o in scene.objects if o.select_get()]
    name = scene.name
    export_fbx(tmp_path / "sub.fbx", ob, 5, 10, body=False)
    assert (scene.frame_start, scene.frame_end) == (1, 20) and scene.name == name  # restored
    assert [o.name for o in scene.objects if o.select_get()] == selected_before
    export_bvh(tmp_path / "z.bvh", ob, 3, 12, up="Z")
    mocap = bvh.Bvh((tmp_path / "z.bvh").read_text())
    assert mocap.nframes == 10
    root = np.array(mocap.frames_joint_channels(
        "humanoid_root", ["Xposition", "Yposition", "Zposition"]))
    np.testing.assert_allclose(root, [p.root_translation for p in poses[2:12]], atol=1e-5)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=str(tmp_path / "sub.fbx"), anim_offset=0.0)
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    assert not [o for o in bpy.context.scene.objects if o.type == "MESH"]
    assert tuple(arm.animation_data.action.frame_range) == (5.0, 10.0)
    # the file's take is named after the action (the importer names its action
    # "object|take"), not after the scene: game engines show it as the clip's name
    assert arm.animation_data.action.name.endswith("|Sub")


def test_the_fbx_take_keeps_its_name_beside_a_scene_of_that_name(tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    ob = load_rig(scene, height=1.7)
    bake_poses(ob, motion(8, seed=9), "Walk", fps=FPS)
    walk = bpy.data.scenes.new("Walk")  # the user's own scene of that name
    name = scene.name
    export_fbx(tmp_path / "walk.fbx", ob, body=False)
    assert scene.name == name and walk.name == "Walk"  # both names back
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=str(tmp_path / "walk.fbx"), anim_offset=0.0)
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    assert arm.animation_data.action.name.endswith("|Walk")  # not 'Walk.001'


def test_a_failed_export_keeps_the_old_file_and_leaves_no_partial_one(tmp_path):
    """Exporters write beside the target and rename over it: when the export fails (here
    its temporary file cannot be created), the earlier file stays whole, nothing
    half-written is left, and the message is the exporter's last line, not its
    traceback."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ob = load_rig(bpy.context.scene, height=1.7)
    bake_poses(ob, motion(10, seed=3), "Kept", fps=FPS)
    for name, export in (("take.fbx", export_fbx), ("take.bvh", export_bvh)):
        good = export(tmp_path / name, ob)
        before = good.read_bytes()
        partial = tmp_path / f".take.partial{good.suffix}"
        assert not partial.exists()
        partial.mkdir()  # the exporter cannot write there
        with pytest.raises(TakeError, match="export to .* failed") as err:
            export(tmp_path / name, ob)
        assert "Traceback" not in str(err.value) and "\n" not in str(err.value)
        assert good.read_bytes() == before
        assert not [p for p in tmp_path.iterdir() if p.is_file() and p.name.startswith(".")]
        partial.rmdir()


def test_baked_takes_survive_saving_when_another_replaces_them(tmp_path):
    """Each take is its own action; the armature shows the newest. The earlier ones have no
    user left, and Blender drops such data when the file is saved, unless it has a fake
    user: every baked take has one."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ob = load_rig(bpy.context.scene, height=1.7)
    for name in ("Take A", "Take B", "Take C"):
        bake_poses(ob, motion(10, seed=3), name, fps=FPS)
    assert ob.animation_data.action.name == "Take C"
    path = tmp_path / "three.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert {"Take A", "Take B", "Take C"} <= set(bpy.data.actions.keys())
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _world_heads(ob, scene, frames) -> np.ndarray:
    out = []
    for f in frames:
        scene.frame_set(f)
        out.append(_heads(ob))
    return np.array(out)


def test_a_take_exports_at_its_own_rate_and_with_its_slot(tmp_path):
    """A take keeps the frame rate it was baked at: exported after another take changed
    the scene's rate, it still plays at its own (it played at the other's: half speed).
    A take picked for another armature in Blender's Action editor comes without a slot
    (it animated nothing: the files had no motion); the export gives it one."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    ob = load_rig(scene, height=1.7)
    poses = motion(20, seed=4)
    fast = bake_poses(ob, poses, "Take60", fps=60.0)
    bake_poses(ob, motion(20, seed=5), "Take30", fps=30.0)
    assert scene.render.fps == 30
    ob.animation_data.action = fast
    export_bvh(tmp_path / "fast.bvh", ob)
    assert bvh.Bvh((tmp_path / "fast.bvh").read_text()).frame_time == pytest.approx(1 / 60,
                                                                              abs=1e-6)
    export_fbx(tmp_path / "fast.fbx", ob)
    assert (scene.render.fps, scene.render.fps_base) == (30, 1.0)  # the scene's rate back
    other = load_rig(scene, height=1.7, name="Other rig")
    other.animation_data_create().action = fast  # as the Action editor assigns it
    assert other.animation_data.action_slot is None
    export_bvh(tmp_path / "other.bvh", other)
    got = _bvh_joints(bvh.Bvh((tmp_path / "other.bvh").read_text()))
    np.testing.assert_allclose(got, world_to_spec(np.array([p.joints for p in poses])),
                               atol=1e-3)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=str(tmp_path / "fast.fbx"), anim_offset=0.0)
    assert bpy.context.scene.render.fps / bpy.context.scene.render.fps_base == \
        pytest.approx(60.0)


def test_a_placed_rig_exports_bvh_in_the_world(tmp_path):
    """The rig moved and turned in the scene: the BVH holds the motion where the viewport
    shows it (Blender's exporter writes armature space: it was 2 m off), as the FBX does;
    a scaled rig is refused (BVH has no scale for it)."""
    from mathutils import Euler, Vector

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    ob = load_rig(scene, height=1.7)
    bake_poses(ob, motion(12, seed=6), "Placed", fps=FPS)
    ob.location = Vector((2.0, 1.0, 0.0))
    ob.rotation_euler = Euler((0.0, 0.0, np.pi / 2))
    bpy.context.view_layer.update()
    for up in ("Y", "Z"):
        export_bvh(tmp_path / f"placed_{up}.bvh", ob, up=up)
        got = _bvh_joints(bvh.Bvh((tmp_path / f"placed_{up}.bvh").read_text()))
        want = _world_heads(ob, scene, range(1, 13))
        np.testing.assert_allclose(got, world_to_spec(want) if up == "Y" else want,
                                   atol=1e-3)
    ob.scale = (2.0, 2.0, 2.0)
    bpy.context.view_layer.update()
    with pytest.raises(TakeError, match=r"is scaled \(2, 2, 2\): BVH has no scale for it"):
        export_bvh(tmp_path / "scaled.bvh", ob)


def test_exports_refuse_a_missing_take_a_key_that_is_not_a_number_and_a_wrong_name(
        tmp_path):
    from golem_addon.blender.bake import action_fcurves

    bpy.ops.wm.read_factory_settings(use_empty=True)
    ob = load_rig(bpy.context.scene, height=1.7)
    for export in (export_fbx, export_bvh):
        with pytest.raises(TakeError, match="has no take \\(action\\) to export"):
            export(tmp_path / "none", ob)
    action = bake_poses(ob, motion(10, seed=2), "Broken", fps=FPS)
    fc = next(f for f in action_fcurves(action, ob) if "l_elbow" in f.data_path)
    fc.keyframe_points[5].co[1] = float("nan")
    for export in (export_fbx, export_bvh):
        with pytest.raises(TakeError, match=r"the take 'Broken' has a key that is not a "
                                            r"number: pose.bones\[\"l_elbow\"\]"
                                            r".rotation_quaternion\[\d\] at frame 6"):
            export(tmp_path / "broken", ob)
    assert not list(tmp_path.iterdir())  # nothing written
    fc.keyframe_points[5].co[1] = 1.0
    assert export_bvh(tmp_path / "take", ob).name == "take.bvh"  # the extension added
    assert export_fbx(tmp_path / "take", ob).name == "take.fbx"
    with pytest.raises(TakeError, match=r"the FBX file name take.bvh ends in .bvh, not "
                                        r"\.fbx\. Fix: name it take.fbx"):
        export_fbx(tmp_path / "take.bvh", ob)
    with pytest.raises(TakeError, match=r"the BVH file name x.fbx ends in .fbx, not \.bvh"):
        export_bvh(tmp_path / "x.fbx", ob)
