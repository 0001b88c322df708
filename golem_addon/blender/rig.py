"""The H-Anim LOA1 rig: the armature (and its simple skinned body) built from the skeleton.

``assets/hanim_rig.blend`` is built by ``scripts/build_rig.py`` with ``build_rig_in_scene``
from ``golem_addon.body.skeleton`` (never edited by hand); ``load_rig`` appends it into a
scene and rescales it to a performer. Both share the layout below, so the asset and a
fallback build (when the asset is missing) are the same rig.

Bone layout (armature space = Golem's world at rest: Z up, metres, the figure faces -Y):

* one bone per H-Anim 2.0 joint of ``JOINTS``, named as the joint, parented as ``PARENTS``,
  never connected (every bone keeps its own head), ``rotation_mode = 'QUATERNION'``;
* head at the joint centre; tail towards the principal child or a site:
  humanoid_root -> vl5, vl5 -> skullbase, skullbase -> skull_vertex, hip -> knee,
  knee -> talocrural, talocrural -> metatarsophalangeal_2, metatarsophalangeal_2 -> toe_tip,
  shoulder -> elbow, elbow -> radiocarpal, radiocarpal -> hand_tip, and sacroiliac (whose
  children, the hips, sit beside it) straight down by ``SACROILIAC_LENGTH`` x height;
* rolls: local Y runs head -> tail (Blender's rule); local Z points as nearly as possible to
  the figure's front (world -Y), except the two foot bones of each side (talocrural and
  metatarsophalangeal_2, which point forward) whose local Z points as nearly as possible up
  (world +Z); local X = Y x Z.

The armature object carries custom properties ``golem_rig`` (layout version),
``golem_height`` (metres) and ``golem_skeleton_digest`` (a digest of the skeleton
definition at that height), so a test can tell whether the committed asset still matches
``golem_addon.body.skeleton``.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from ..body.skeleton import JOINTS, PARENT, PARENTS, Skeleton, skeleton_for_height
from ..errors import TakeError

log = logging.getLogger(__name__)

RIG_NAME = "Golem_HAnim"
BODY_SUFFIX = "_body"
ASSET_NAME = "hanim_rig.blend"
ASSET_HEIGHT = 1.75  # metres: the committed asset's performer height
RIG_LAYOUT_VERSION = 1  # bump when the bone layout or the body mesh rules change
SACROILIAC_LENGTH = 0.05  # x height: the pelvis bone points down this far
FOOT_BONES = ("l_talocrural", "l_metatarsophalangeal_2", "r_talocrural", "r_metatarsophalangeal_2")
FORWARD = (0.0, -1.0, 0.0)
UP = (0.0, 0.0, 1.0)

PROP_LAYOUT = "golem_rig"
PROP_HEIGHT = "golem_height"
PROP_DIGEST = "golem_skeleton_digest"


# --- the layout (pure) -------------------------------------------------------------------------

def definition_digest(height: float = ASSET_HEIGHT) -> str:
    """A short digest of the skeleton definition at ``height`` (names, parents, rest centres
    to 10 micrometres, the rig layout version)."""
    sk = skeleton_for_height(height)
    text = repr((RIG_LAYOUT_VERSION, JOINTS, PARENTS.tolist(),
                 np.round(sk.rest, 5).tolist(),
                 sorted((k, np.round(v, 5).tolist()) for k, v in sk.sites.items())))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def bone_tails(skeleton: Skeleton) -> np.ndarray:
    """Tail of each bone (N_JOINTS, 3), in ``JOINTS`` order (see the module docstring)."""
    rest = {j: skeleton.rest[i] for i, j in enumerate(JOINTS)}
    site = skeleton.sites
    tails = {
        "humanoid_root": rest["vl5"],
        "sacroiliac": rest["sacroiliac"] - np.array(UP) * SACROILIAC_LENGTH * skeleton.height,
        "vl5": rest["skullbase"],
        "skullbase": site["skull_vertex"],
    }
    for s in ("l_", "r_"):
        tails[s + "hip"] = rest[s + "knee"]
        tails[s + "knee"] = rest[s + "talocrural"]
        tails[s + "talocrural"] = rest[s + "metatarsophalangeal_2"]
        tails[s + "metatarsophalangeal_2"] = site[s + "toe_tip"]
        tails[s + "shoulder"] = rest[s + "elbow"]
        tails[s + "elbow"] = rest[s + "radiocarpal"]
        tails[s + "radiocarpal"] = site[s + "hand_tip"]
    return np.array([tails[j] for j in JOINTS], dtype=np.float64)


def roll_reference(joint: str) -> tuple[float, float, float]:
    """The world direction a bone's local Z axis is rolled towards."""
    return UP if joint in FOOT_BONES else FORWARD


# Body parts of the figure: (bone, from, to, lateral radius, front-back radius), points named
# as joints, sites or "joint+dz" (a joint raised by dz x height); radii x height. Each part is
# an ellipsoid spanning its two points (plus a margin), rigidly weighted to its bone.
BODY_PARTS: tuple[tuple[str, str, str, float, float], ...] = (
    ("sacroiliac", "sacroiliac-0.075", "sacroiliac+0.01", 0.095, 0.062),
    ("humanoid_root", "humanoid_root", "vl5+0.03", 0.082, 0.058),
    ("vl5", "vl5", "vl5+0.22", 0.100, 0.066),
    ("vl5", "vl5+0.2", "skullbase+0.01", 0.030, 0.030),
    ("skullbase", "skullbase-0.02", "skull_vertex-0.0175", 0.050, 0.058),
    ("l_shoulder", "l_shoulder", "l_elbow", 0.030, 0.030),
    ("r_shoulder", "r_shoulder", "r_elbow", 0.030, 0.030),
    ("l_elbow", "l_elbow", "l_radiocarpal", 0.024, 0.024),
    ("r_elbow", "r_elbow", "r_radiocarpal", 0.024, 0.024),
    ("l_radiocarpal", "l_radiocarpal", "l_hand_tip", 0.012, 0.026),
    ("r_radiocarpal", "r_radiocarpal", "r_hand_tip", 0.012, 0.026),
    ("l_hip", "l_hip", "l_knee", 0.046, 0.048),
    ("r_hip", "r_hip", "r_knee", 0.046, 0.048),
    ("l_knee", "l_knee", "l_talocrural", 0.032, 0.034),
    ("r_knee", "r_knee", "r_talocrural", 0.032, 0.034),
    ("l_talocrural", "l_heel+0.016", "l_metatarsophalangeal_2+0.016", 0.030, 0.016),
    ("r_talocrural", "r_heel+0.016", "r_metatarsophalangeal_2+0.016", 0.030, 0.016),
    ("l_metatarsophalangeal_2", "l_metatarsophalangeal_2+0.008", "l_toe_tip+0.008", 0.028,
     0.010),
    ("r_metatarsophalangeal_2", "r_metatarsophalangeal_2+0.008", "r_toe_tip+0.008", 0.028,
     0.010),
)
_RINGS, _SEGMENTS = 9, 16  # ellipsoid resolution


def _point(skeleton: Skeleton, spec: str) -> np.ndarray:
    for sign in ("+", "-"):
        if sign in spec:
            name, dz = spec.split(sign)
            p = _point(skeleton, name).copy()
            p[2] += float(sign + dz) * skeleton.height
            return p
    if spec in JOINTS:
        return skeleton.rest[JOINTS.index(spec)]
    return skeleton.sites[spec]


def _unit_sphere() -> tuple[np.ndarray, list[tuple[int, ...]]]:
    """A UV sphere along +Y: vertices (n, 3) and quad/triangle faces, outward facing."""
    lat = np.linspace(0.0, np.pi, _RINGS + 1)[1:-1]
    lon = np.linspace(0.0, 2 * np.pi, _SEGMENTS, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    ring = np.stack([np.sin(la) * np.cos(lo), -np.cos(la), np.sin(la) * np.sin(lo)], -1)
    verts = np.concatenate([[[0.0, -1.0, 0.0]], ring.reshape(-1, 3), [[0.0, 1.0, 0.0]]])
    top = len(verts) - 1

    def v(r: int, s: int) -> int:
        return 1 + r * _SEGMENTS + s % _SEGMENTS

    faces: list[tuple[int, ...]] = []
    for s in range(_SEGMENTS):
        faces.append((0, v(0, s), v(0, s + 1)))
        for r in range(_RINGS - 2):
            faces.append((v(r, s), v(r + 1, s), v(r + 1, s + 1), v(r, s + 1)))
        faces.append((top, v(_RINGS - 2, s + 1), v(_RINGS - 2, s)))
    return verts, faces


def body_geometry(skeleton: Skeleton, frames: dict[str, np.ndarray]):
    """Vertices (n, 3), faces and per-part (bone, vertex index range) of the simple body.

    ``frames[bone]`` is the bone's rest rotation (3, 3) whose columns are its local X, Y, Z
    axes in armature space; the parts' radii follow the bones' X (lateral) and Z axes.
    """
    sphere, sphere_faces = _unit_sphere()
    verts, faces, parts = [], [], []
    H = skeleton.height
    for bone, a, b, r_lat, r_front in BODY_PARTS:
        p0, p1 = _point(skeleton, a), _point(skeleton, b)
        axis = p1 - p0
        length = float(np.linalg.norm(axis))
        axis = axis / length
        frame = frames[bone]
        x = frame[:, 0] - axis * (frame[:, 0] @ axis)
        x /= np.linalg.norm(x)
        z = np.cross(x, axis)
        radii = np.array([r_lat, 0.0, r_front]) * H
        half = 0.5 * length + 0.35 * min(radii[0], radii[2])
        basis = np.stack([x * radii[0], axis * half, z * radii[2]], axis=1)
        start = sum(len(v) for v in verts)
        verts.append(0.5 * (p0 + p1) + sphere @ basis.T)
        faces.extend(tuple(i + start for i in f) for f in sphere_faces)
        parts.append((bone, start, start + len(sphere)))
    return np.concatenate(verts), faces, parts


# --- Blender ------------------------------------------------------------------------------------

def _scene_of(context_or_scene) -> bpy.types.Scene:
    if isinstance(context_or_scene, bpy.types.Scene):
        return context_or_scene
    scene = getattr(context_or_scene, "scene", None)
    if scene is None:
        raise TypeError("expected a bpy Context or Scene")
    return scene


def build_rig_in_scene(context_or_scene, skeleton: Skeleton | None = None,
                       name: str = RIG_NAME, *, body: bool = True) -> bpy.types.Object:
    """Build the rig (armature, and the skinned body when ``body``) from ``skeleton``
    (default: ``skeleton_for_height(ASSET_HEIGHT)``) into the scene; the armature object."""
    scene = _scene_of(context_or_scene)
    skeleton = skeleton or skeleton_for_height(ASSET_HEIGHT)
    arm = bpy.data.armatures.new(name)
    arm.display_type = "OCTAHEDRAL"
    ob = bpy.data.objects.new(name, arm)
    ob.show_in_front = True
    scene.collection.objects.link(ob)
    tails = bone_tails(skeleton)
    view_layer = scene.view_layers[0]
    previous = view_layer.objects.active
    with bpy.context.temp_override(scene=scene, view_layer=view_layer, active_object=ob,
                                   object=ob, selected_objects=[ob]):
        view_layer.objects.active = ob
        bpy.ops.object.mode_set(mode="EDIT")
        try:
            edit = {}
            for i, joint in enumerate(JOINTS):
                eb = arm.edit_bones.new(joint)
                eb.head = skeleton.rest[i].tolist()
                eb.tail = tails[i].tolist()
                eb.align_roll(roll_reference(joint))
                eb.use_connect = False
                if PARENT[joint] is not None:
                    eb.parent = edit[PARENT[joint]]
                edit[joint] = eb
        finally:
            bpy.ops.object.mode_set(mode="OBJECT")
    view_layer.objects.active = previous
    for pb in ob.pose.bones:
        pb.rotation_mode = "QUATERNION"
    _stamp(ob, skeleton.height)
    if body:
        _build_body(scene, ob, skeleton)
    return ob


def _stamp(ob: bpy.types.Object, height: float) -> None:
    ob[PROP_LAYOUT] = RIG_LAYOUT_VERSION
    ob[PROP_HEIGHT] = float(height)
    ob[PROP_DIGEST] = definition_digest(height)


def bone_frames(ob: bpy.types.Object) -> dict[str, np.ndarray]:
    """Rest rotation (3, 3) of each bone in armature space (columns: local X, Y, Z)."""
    return {b.name: np.array(b.matrix_local, dtype=np.float64)[:3, :3] for b in ob.data.bones}


def _build_body(scene, ob: bpy.types.Object, skeleton: Skeleton) -> bpy.types.Object:
    verts, faces, parts = body_geometry(skeleton, bone_frames(ob))
    mesh = bpy.data.meshes.new(ob.name + BODY_SUFFIX)
    mesh.from_pydata(verts.tolist(), [], faces)
    mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), dtype=bool))
    mesh.update()
    mat = bpy.data.materials.get("Golem_Body") or bpy.data.materials.new("Golem_Body")
    mat.diffuse_color = (0.80, 0.62, 0.50, 1.0)
    mesh.materials.append(mat)
    body = bpy.data.objects.new(ob.name + BODY_SUFFIX, mesh)
    scene.collection.objects.link(body)
    body.parent = ob
    for bone, start, stop in parts:
        group = body.vertex_groups.get(bone) or body.vertex_groups.new(name=bone)
        group.add(list(range(start, stop)), 1.0, "REPLACE")
    mod = body.modifiers.new("Armature", "ARMATURE")
    mod.object = ob
    mod.use_vertex_groups = True
    return body


def body_of(ob: bpy.types.Object) -> bpy.types.Object | None:
    """The rig's body mesh (a child mesh deformed by ``ob``), if any."""
    for child in ob.children:
        if child.type == "MESH" and any(m.type == "ARMATURE" and m.object == ob
                                        for m in child.modifiers):
            return child
    return None


def asset_path(package_dir: Path | None = None) -> Path:
    """Where ``hanim_rig.blend`` is: inside the package of an installed extension
    (``<extension>/assets/``, where the extension's root is the package) or beside the
    package in the repository (``<repo>/assets/``). ``package_dir`` defaults to this
    package's folder. TakeError when absent."""
    package = Path(package_dir) if package_dir else Path(__file__).resolve().parents[1]
    candidates = (package / "assets" / ASSET_NAME, package.parent / "assets" / ASSET_NAME)
    for path in candidates:
        if path.is_file():
            return path
    raise TakeError(f"the rig asset {ASSET_NAME} was not found (looked in "
                    + ", ".join(str(c.parent) for c in candidates) + ").",
                    "reinstall the Golem extension, or run scripts/build_rig.py in a checkout.")


def load_rig(context_or_scene, name: str | None = None, height: float | None = None,
             *, body: bool = True) -> bpy.types.Object:
    """Append the rig from the asset into the scene; the armature object.

    ``name`` renames the armature (its body becomes ``name + "_body"``); ``height`` (metres)
    rescales the rig to a performer (``skeleton_for_height`` is proportional to height, so
    the bones then sit on ``skeleton_for_height(height).rest``). Falls back to building the
    rig from the definition when the asset is missing or unreadable. A height out of range
    raises ``BodyError`` before anything is added to the scene.
    """
    scene = _scene_of(context_or_scene)
    if height is not None:
        skeleton_for_height(height)  # (checks the height)
    try:
        path = asset_path()
        with bpy.data.libraries.load(str(path), link=False) as (src, dst):
            wanted = [RIG_NAME] + ([RIG_NAME + BODY_SUFFIX] if body else [])
            missing = [n for n in wanted if n not in src.objects]
            if missing:
                raise TakeError(f"the rig asset {path} lacks the objects {missing}.",
                                "rebuild it with scripts/build_rig.py.")
            dst.objects = wanted
        objects = [o for o in dst.objects if o is not None]
    except (TakeError, OSError, RuntimeError) as err:
        log.warning("building the rig from the skeleton definition: %s", err)
        ob = build_rig_in_scene(scene, skeleton_for_height(height or ASSET_HEIGHT),
                                name or RIG_NAME, body=body)
        return ob
    for o in objects:
        scene.collection.objects.link(o)
    ob = next(o for o in objects if o.type == "ARMATURE")
    if name:
        ob.name = name
        ob.data.name = name
        mesh = body_of(ob)
        if mesh is not None:
            mesh.name = name + BODY_SUFFIX
    if height is not None:
        rescale_rig(ob, height)
    return ob


def rescale_rig(ob: bpy.types.Object, height: float) -> None:
    """Scale the rig's bones and body (the data, not the object) to a performer height."""
    skeleton_for_height(height)  # validates the range
    current = float(ob.get(PROP_HEIGHT, ASSET_HEIGHT))
    s = height / current
    if abs(s - 1.0) > 1e-9:
        m = Matrix.Scale(s, 4)
        ob.data.transform(m)
        mesh = body_of(ob)
        if mesh is not None:
            mesh.data.transform(m)
    _stamp(ob, height)


def rest_heads(ob: bpy.types.Object) -> np.ndarray:
    """The bones' rest heads (N_JOINTS, 3) in armature space, in ``JOINTS`` order."""
    bones = ob.data.bones
    missing = [j for j in JOINTS if j not in bones]
    if missing:
        raise TakeError(f"armature {ob.name!r} lacks the H-Anim bones {missing}.",
                        "use the Golem rig (load_rig) or rename the bones to H-Anim 2.0 names.")
    return np.array([bones[j].head_local for j in JOINTS], dtype=np.float64)


def rig_for_skeleton(context_or_scene, skeleton: Skeleton, name: str | None = None,
                     tolerance: float = 1e-4) -> bpy.types.Object:
    """A rig whose rest matches ``skeleton``: the asset rescaled to its height, or, when the
    skeleton is not the definition's at that height, a rig built from it."""
    scene = _scene_of(context_or_scene)
    ob = load_rig(scene, name=name, height=skeleton.height)
    if np.max(np.abs(rest_heads(ob) - skeleton.rest)) <= tolerance:
        return ob
    remove_rig(ob)
    return build_rig_in_scene(scene, skeleton, name or RIG_NAME)


def remove_rig(ob: bpy.types.Object) -> None:
    """Delete a rig's armature, body and their data."""
    ids = set()
    for o in (body_of(ob), ob):
        if o is None:
            continue
        ids.add(o)
        if o.data is not None and o.data.users <= 1:
            ids.add(o.data)
    bpy.data.batch_remove(ids)
