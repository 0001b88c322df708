"""The rig asset and the one pose-to-bones mapping, on the real bpy (headless)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from golem_addon.blender import rig as rigmod
from golem_addon.blender.posemap import PoseMapper, hemisphere_continuous
from golem_addon.body import kinematics as K
from golem_addon.body.skeleton import JOINTS, PARENT, skeleton_for_height
from golem_addon.errors import TakeError
from golem_addon.tracking.types import Pose

pytestmark = pytest.mark.bpy
ROOT = Path(__file__).resolve().parents[1]
ASSET = ROOT / "assets" / "hanim_rig.blend"


@pytest.fixture
def scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def _append_asset(path: Path, scene):
    with bpy.data.libraries.load(str(path), link=False) as (src, dst):
        dst.objects = list(src.objects)
    for ob in dst.objects:
        scene.collection.objects.link(ob)
    return next(o for o in dst.objects if o.type == "ARMATURE")


def _bones(ob) -> dict:
    return {b.name: (b.parent.name if b.parent else None, np.array(b.matrix_local),
                     np.array(b.tail_local), b.use_connect) for b in ob.data.bones}


def test_asset_matches_the_skeleton_definition(scene):
    ob = _append_asset(ASSET, scene)
    assert ob.name == rigmod.RIG_NAME
    assert ob[rigmod.PROP_HEIGHT] == pytest.approx(1.75)
    assert ob[rigmod.PROP_DIGEST] == rigmod.definition_digest(1.75), (
        "assets/hanim_rig.blend is stale: run make rig")
    assert [b.name for b in ob.data.bones] == list(JOINTS)
    assert {b.name: b.parent.name if b.parent else None for b in ob.data.bones} == PARENT
    heads = np.array([ob.data.bones[j].head_local for j in JOINTS])
    np.testing.assert_allclose(heads, skeleton_for_height(1.75).rest, atol=1e-4)
    tails = np.array([ob.data.bones[j].tail_local for j in JOINTS])
    np.testing.assert_allclose(tails, rigmod.bone_tails(skeleton_for_height(1.75)), atol=1e-4)
    for b in ob.data.bones:
        m = np.array(b.matrix_local)[:3, :3]
        ref = rigmod.UP if b.name in rigmod.FOOT_BONES else rigmod.FORWARD
        assert m[:, 2] @ ref > 0.5, f"{b.name}: local Z is not rolled towards {ref}"
        assert not b.use_connect
        assert ob.pose.bones[b.name].rotation_mode == "QUATERNION"
    body = rigmod.body_of(ob)
    assert body is not None and body.parent == ob
    mod = next(m for m in body.modifiers if m.type == "ARMATURE")
    assert mod.object == ob and mod.use_vertex_groups
    names = {g.index: g.name for g in body.vertex_groups}
    assert set(names.values()) == set(JOINTS)  # every bone moves some of the body
    for v in body.data.vertices:
        groups = [(names[g.group], g.weight) for g in v.groups if g.weight > 0]
        assert len(groups) == 1 and groups[0][1] == pytest.approx(1.0), v.index
    # The figure stands on the floor and is as tall as the performer.
    z = np.array([v.co.z for v in body.data.vertices])
    assert z.min() == pytest.approx(0.0, abs=0.03) and z.max() == pytest.approx(1.75, abs=0.03)


def test_rebuilding_with_the_script_gives_the_same_bones(scene, tmp_path):
    out = tmp_path / "rebuilt.blend"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "build_rig.py"),
                           "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    committed = _bones(_append_asset(ASSET, scene))
    rebuilt = _bones(_append_asset(out, scene))
    assert list(committed) == list(rebuilt)
    for name, (parent, mat, tail, connect) in committed.items():
        p2, m2, t2, c2 = rebuilt[name]
        assert (parent, connect) == (p2, c2)
        np.testing.assert_allclose(mat, m2, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(tail, t2, atol=1e-6, err_msg=name)


def test_the_asset_is_readable_by_the_oldest_blender_supported(scene):
    """Blender 4.2 cannot read the file format Blender 5.0 writes (it fell back to
    building the rig, with an error in the console): the asset is saved by 4.2."""
    import tomllib

    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    oldest = tuple(int(v) for v in manifest["blender_version_min"].split("."))
    with bpy.data.libraries.load(str(ASSET), link=True) as (src, dst):
        dst.objects = src.objects[:1]
    (lib,) = [lib for lib in bpy.data.libraries if Path(lib.filepath) == ASSET]
    assert tuple(lib.version)[:2] <= oldest[:2], (
        f"assets/hanim_rig.blend was saved by Blender {tuple(lib.version)}: run make rig")


def test_fallback_build_is_the_asset(scene):
    loaded = _bones(rigmod.load_rig(scene, name="Loaded"))
    built = _bones(rigmod.build_rig_in_scene(scene, name="Built"))
    for name, (parent, mat, tail, _) in loaded.items():
        assert built[name][0] == parent
        np.testing.assert_allclose(built[name][1], mat, atol=1e-6)
        np.testing.assert_allclose(built[name][2], tail, atol=1e-6)


def test_load_rig_renames_and_rescales(scene):
    ob = rigmod.load_rig(scene, name="Performer", height=1.6)
    assert ob.name == "Performer" and rigmod.body_of(ob).name == "Performer_body"
    assert ob[rigmod.PROP_HEIGHT] == pytest.approx(1.6)
    np.testing.assert_allclose(rigmod.rest_heads(ob), skeleton_for_height(1.6).rest, atol=1e-4)
    z = [v.co.z for v in rigmod.body_of(ob).data.vertices]
    assert max(z) == pytest.approx(1.6, abs=0.03)
    assert len(scene.objects) == 2


def test_asset_lookup_in_repo_and_extension_layouts(tmp_path):
    repo = tmp_path / "repo"
    (repo / "golem_addon").mkdir(parents=True)
    (repo / "assets").mkdir()
    (repo / "assets" / rigmod.ASSET_NAME).write_bytes(b"x")
    assert rigmod.asset_path(repo / "golem_addon") == repo / "assets" / rigmod.ASSET_NAME
    ext = tmp_path / "ext"
    (ext / "assets").mkdir(parents=True)
    (ext / "assets" / rigmod.ASSET_NAME).write_bytes(b"x")
    assert rigmod.asset_path(ext) == ext / "assets" / rigmod.ASSET_NAME
    with pytest.raises(TakeError, match="hanim_rig.blend was not found"):
        rigmod.asset_path(tmp_path / "nowhere" / "golem_addon")
    assert rigmod.asset_path() == ASSET  # this checkout


# --- posemap ----------------------------------------------------------------------------------

def _random_pose(rng, skeleton, index=0) -> Pose:
    rot = K.normalize(rng.normal(size=(len(JOINTS), 4)))  # any rotation, either sign
    heading = K.from_axis_angle([0.0, 0.0, 1.0], rng.uniform(-np.pi, np.pi))
    rot[0] = K.multiply(heading, rot[0])
    root = skeleton.rest[0] + rng.uniform(-1.5, 1.5, 3) * [1.0, 1.0, 0.3]
    return Pose(index, index / 30.0, root, rot, K.forward_kinematics(skeleton, root, rot))


def _world_heads(ob) -> np.ndarray:
    bpy.context.view_layer.update()
    m = np.array(ob.matrix_world)
    heads = np.array([ob.pose.bones[j].head for j in JOINTS])
    return heads @ m[:3, :3].T + m[:3, 3]


@pytest.mark.parametrize("height, placement", [
    (1.75, None),
    (1.62, ((0.4, -0.3, 0.1), (0.1, -0.2, 2.0), 1.0)),  # moved and turned armature
    (1.62, ((0.0, 0.5, 0.0), (0.0, 0.0, -0.7), 1.62 / 1.75)),  # 1.75 m rig scaled to 1.62
])
def test_applied_pose_puts_bones_on_the_joints(scene, height, placement):
    ob = rigmod.load_rig(scene, height=height if placement is None or placement[2] == 1.0
                         else 1.75)
    if placement is not None:
        ob.location, ob.rotation_euler, s = placement[0], placement[1], placement[2]
        ob.scale = (s, s, s)
        bpy.context.view_layer.update()
    skeleton = skeleton_for_height(height)
    mapper = PoseMapper(ob)
    rng = np.random.default_rng(7)
    for i in range(6):
        pose = _random_pose(rng, skeleton, i)
        mapper.apply(pose)
        np.testing.assert_allclose(_world_heads(ob), pose.joints, atol=1e-4)


def test_basis_arrays_agree_with_apply(scene):
    ob = rigmod.load_rig(scene)
    mapper = PoseMapper(ob)
    rng = np.random.default_rng(3)
    poses = [_random_pose(rng, skeleton_for_height(1.75), i) for i in range(5)]
    loc, quat = mapper.basis_arrays(poses)
    assert loc.shape == (5, 3) and quat.shape == (5, len(JOINTS), 4)
    mapper.apply(poses[4])
    got = np.array([ob.pose.bones[j].rotation_quaternion for j in JOINTS])
    dots = np.abs(np.sum(got * quat[4], axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)  # same rotations (up to sign)
    np.testing.assert_allclose(ob.pose.bones[JOINTS[0]].location, loc[4], atol=1e-6)


def test_hemisphere_continuity():
    rng = np.random.default_rng(0)
    angles = np.linspace(0, 6 * np.pi, 200)  # three full turns: q crosses w = 0 repeatedly
    q = K.from_axis_angle(np.array([0.3, 0.2, 1.0]), angles)[:, None, :]
    q = q * rng.choice([-1.0, 1.0], size=(200, 1, 1))  # random signs: same rotations
    out = hemisphere_continuous(q)
    assert np.all(np.sum(out[1:] * out[:-1], -1) > 0)
    assert out[0, 0, 0] >= 0
    np.testing.assert_allclose(np.abs(np.sum(out * q, -1)), 1.0, atol=1e-12)
    prev = -out[-1]
    nxt = hemisphere_continuous(q[:3], previous=prev)
    assert np.sum(nxt[0] * prev) > 0


def test_mapper_leaves_other_bones_alone_and_reports_a_missing_rig(scene):
    ob = rigmod.build_rig_in_scene(scene, body=False)
    with bpy.context.temp_override(active_object=ob, object=ob):
        bpy.context.view_layer.objects.active = ob
        bpy.ops.object.mode_set(mode="EDIT")
        eb = ob.data.edit_bones.new("prop")
        eb.head, eb.tail = (0.3, 0, 0.9), (0.3, 0, 1.0)
        eb.parent = ob.data.edit_bones["r_radiocarpal"]
        bpy.ops.object.mode_set(mode="OBJECT")
    ob.pose.bones["prop"].rotation_mode = "QUATERNION"
    ob.pose.bones["prop"].rotation_quaternion = (0.8, 0.6, 0.0, 0.0)
    mapper = PoseMapper(ob)
    pose = _random_pose(np.random.default_rng(1), skeleton_for_height(1.75))
    mapper.apply(pose)
    np.testing.assert_allclose(ob.pose.bones["prop"].rotation_quaternion, (0.8, 0.6, 0, 0),
                               atol=1e-6)
    np.testing.assert_allclose(_world_heads(ob), pose.joints, atol=1e-4)
    bad = Pose(1, 0.0, pose.root_translation, np.full((len(JOINTS), 4), np.nan), pose.joints)
    assert mapper.apply(bad) is False  # skipped: the last good pose stays
    np.testing.assert_allclose(_world_heads(ob), pose.joints, atol=1e-4)
    bpy.data.objects.remove(ob)
    with pytest.raises(TakeError, match="no longer exists"):
        mapper.apply(pose)


def test_mapper_rejects_non_hanim_armatures(scene):
    arm = bpy.data.objects.new("Other", bpy.data.armatures.new("Other"))
    scene.collection.objects.link(arm)
    with pytest.raises(TakeError, match="lacks the H-Anim bones"):
        PoseMapper(arm)
    empty = bpy.data.objects.new("Empty", None)
    with pytest.raises(TakeError, match="not an armature"):
        PoseMapper(empty)
