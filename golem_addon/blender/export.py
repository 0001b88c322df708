"""Export a take: FBX and BVH through Blender's own exporters, and the .blend.

* ``export_fbx`` / ``export_bvh`` export an armature that carries a baked action (see
  ``bake.py``), headless-safe: they run the exporters under a context override naming the
  scene, view layer, active and selected objects, so no window or 3D View is needed.
* ``export_take`` is what ``golem track --blend/--fbx/--bvh`` calls: it makes a fresh scene
  with the rig at the performer's height, bakes the poses, writes the files and removes the
  scene again (the current file is otherwise untouched).
* ``joints.csv`` is written by the pure ``golem_addon.takefiles.write_joints``. This module
  imports bpy only inside its functions, so importing it needs no Blender.

FBX: Blender's defaults for a game engine (-Z forward, Y up, metres written as FBX
centimetres with the unit scale in the file), no leaf bones (``add_leaf_bones=False``: the
bone names stay the H-Anim ones), bone axes as in Blender (primary Y, secondary X), one take
(the scene's frame range, every frame sampled, no curve simplification).

BVH: Y up by default (BVH's own convention, and what Blender's BVH importer expects), i.e.
the H-Anim spec frame: +Y up, +Z the figure's front, +X its left; ``up="Z"`` writes
Blender's Z-up space instead; either way in the world (the armature object's placement
included). Rotation order ZXY (``CHANNELS ... Zrotation Xrotation Yrotation``), degrees;
position channels on the root only. The root's position channels are absolute positions
(Blender's exporter writes them so) and its OFFSET is zero: readers that add the OFFSET to
them (three.js) and readers that do not (Blender, pymo) then agree.

Both take the frame rate and the frame range of the take itself (the rate it was baked at,
kept on the action: the scene's may have changed since), refuse a take with no keys or a
key that is not a number, and add the file's extension when the name has none.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Sequence
from pathlib import Path

from ..body.skeleton import Skeleton
from ..errors import TakeError
from ..tracking.types import Pose

BVH_ROTATION_ORDER = "ZXY"


def _writable(path, what: str) -> Path:
    """``path`` as an absolute Path whose folder exists (made if needed) and is writable."""
    if path is None or str(path).strip() == "":
        raise TakeError(f"no file name given for the {what}.", "pass a file path.")
    path = Path(os.path.expanduser(str(path))).absolute()
    if path.is_dir():
        raise TakeError(f"the {what} path {path} is a folder.", "give a file name in it.")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise TakeError(f"cannot create the folder for the {what} {path}: "
                        f"{err.strerror or err}.", "choose a writable output folder.") from err
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise TakeError(f"the {what} {path} is not writable.", "choose a writable output folder.")
    return path


def _named(path, ext: str, what: str) -> Path:
    """``_writable`` for a file of type ``ext`` (".fbx"): the extension added when the name
    has none; another one is refused (an FBX named .bvh opens nowhere)."""
    if path is not None and str(path).strip() and not Path(str(path)).suffix and \
            not Path(os.path.expanduser(str(path))).is_dir():
        path = str(path) + ext
    path = _writable(path, what)
    if path.suffix.lower() != ext:
        raise TakeError(f"the {what} name {path.name} ends in {path.suffix}, not {ext}.",
                        f"name it {path.stem}{ext}.")
    return path


def _take(armature):
    """The armature's action, checked for export: there, given a slot when Blender left it
    none (``bake.ensure_slot``), with keys, every key a number."""
    import numpy as np

    from .bake import action_fcurves, ensure_slot

    ad = armature.animation_data
    action = ad.action if ad is not None else None
    if action is None:
        raise TakeError(f"the armature {armature.name!r} has no take (action) to export.",
                        "bake a take, or pick one in the Export panel.")
    ensure_slot(armature)
    curves = [fc for fc in action_fcurves(action, armature) if len(fc.keyframe_points)]
    if not curves:
        raise TakeError(f"the take {action.name!r} has no keys for {armature.name!r}.",
                        "bake the take again, or pick another one.")
    for fc in curves:
        co = np.empty(2 * len(fc.keyframe_points))
        fc.keyframe_points.foreach_get("co", co)
        bad = ~np.isfinite(co)
        if bad.any():
            frame = co[2 * (int(np.flatnonzero(bad)[0]) // 2)]
            where = f"at frame {frame:g}" if np.isfinite(frame) else "at a frame"
            raise TakeError(f"the take {action.name!r} has a key that is not a number: "
                            f"{fc.data_path}[{fc.array_index}] {where}.",
                            "bake the take again, or fix that key in the Graph Editor.")
    return action


@contextlib.contextmanager
def _take_rate(scene, action):
    """The scene at the take's own frame rate (``bake.FPS_KEY``) while an exporter reads
    it (both write the scene's); the scene's own rate afterwards."""
    from .bake import FPS_KEY, set_fps

    saved = scene.render.fps, scene.render.fps_base
    fps = action.get(FPS_KEY)
    try:
        if fps:
            set_fps(scene, float(fps))
        yield
    finally:
        scene.render.fps, scene.render.fps_base = saved


def _partial(path: Path) -> Path:
    """Where an exporter writes before its file is renamed over ``path`` (same folder, same
    extension: a failed export leaves the old file whole and no half-written one)."""
    return path.with_name(f".{path.stem}.partial{path.suffix}")


def _failure(err: Exception) -> str:
    """The last line of an exporter's error (Blender's operators raise RuntimeError with
    the whole Python traceback in the message)."""
    lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    return lines[-1] if lines else type(err).__name__


def _finish(tmp: Path, path: Path, what: str, result) -> Path:
    """Check the exporter's partial file and rename it over ``path``."""
    _check_written(tmp, what, result)
    try:
        os.replace(tmp, path)
    except OSError as err:
        raise TakeError(f"cannot write the {what} file {path}: {err.strerror or err}.",
                        "choose a writable output folder.") from err
    return path


def _check_written(path: Path, what: str, result) -> Path:
    if "FINISHED" not in set(result or ()) or not path.is_file() or path.stat().st_size == 0:
        raise TakeError(f"Blender's {what} exporter did not write {path} (result {result}).",
                        "check the armature has a baked action and the path is writable.")
    return path


@contextlib.contextmanager
def _context(scene, armature, selected):
    """Run an exporter on ``scene`` with ``armature`` active and ``selected`` selected; the
    view layer's selection and active object are restored afterwards."""
    import bpy

    view_layer = scene.view_layers[0]
    was_selected = [ob for ob in view_layer.objects if ob.select_get(view_layer=view_layer)]
    was_active = view_layer.objects.active
    try:
        for ob in view_layer.objects:
            ob.select_set(ob in selected, view_layer=view_layer)
        view_layer.objects.active = armature
        with bpy.context.temp_override(scene=scene, view_layer=view_layer, object=armature,
                                       active_object=armature, selected_objects=list(selected),
                                       selected_editable_objects=list(selected)):
            yield
    finally:
        for ob in view_layer.objects:
            ob.select_set(ob in was_selected, view_layer=view_layer)
        view_layer.objects.active = was_active


def _quiet():
    """Keep the exporters' progress prints off stdout (the CLI reports progress itself)."""
    return contextlib.redirect_stdout(io.StringIO())


def _scene_for(armature, scene):
    import bpy

    if scene is not None:
        return scene
    for sc in bpy.data.scenes:
        if armature.name in sc.objects:
            return sc
    raise TakeError(f"the armature {armature.name!r} is in no scene.", "link it to a scene.")


def _frame_range(action, armature, frame_start, frame_end) -> tuple[int, int]:
    from .bake import action_frame_range

    lo, hi = action_frame_range(action, armature)
    a = int(lo) if frame_start is None else int(frame_start)
    b = int(hi) if frame_end is None else int(frame_end)
    if b < a:
        raise TakeError(f"the frame range {a}-{b} is empty.", "pass frame_end >= frame_start.")
    return a, b


def export_fbx(path, armature, frame_start: int | None = None, frame_end: int | None = None,
               *, scene=None, body: bool = True, **options) -> Path:
    """Write ``armature`` (and its body mesh when ``body``) with its animation over
    ``frame_start..frame_end`` (default: the take's range) as FBX. ``options`` override
    the exporter's keyword arguments (``bpy.ops.export_scene.fbx``). The file's animation
    take is named after the armature's action (Blender's exporter names it after the scene,
    so the scene carries the action's name while it writes): game engines show that name
    for the clip."""
    import bpy

    from .rig import body_of

    path = _named(path, ".fbx", "FBX file")
    scene = _scene_for(armature, scene)
    action = _take(armature)
    a, b = _frame_range(action, armature, frame_start, frame_end)
    selected = [armature] + ([body_of(armature)] if body and body_of(armature) else [])
    tmp = _partial(path)
    kwargs = dict(
        filepath=str(tmp), use_selection=True, object_types={"ARMATURE", "MESH"},
        add_leaf_bones=False, primary_bone_axis="Y", secondary_bone_axis="X",
        axis_forward="-Z", axis_up="Y", apply_unit_scale=True,
        apply_scale_options="FBX_SCALE_NONE", use_armature_deform_only=False,
        bake_anim=True, bake_anim_use_all_bones=True, bake_anim_use_nla_strips=False,
        bake_anim_use_all_actions=False, bake_anim_force_startend_keying=True,
        bake_anim_step=1.0, bake_anim_simplify_factor=0.0, use_mesh_modifiers=False,
        use_custom_props=False, path_mode="AUTO", batch_mode="OFF",
    )
    kwargs.update(options)
    saved = scene.frame_start, scene.frame_end, scene.frame_current
    scene_name = scene.name
    # another scene of the take's name steps aside meanwhile (else this one would get the
    # name with a number: the take 'Walk.001')
    other = bpy.data.scenes.get(action.name)
    other = other if other is not None and other != scene else None
    try:
        scene.frame_start, scene.frame_end = a, b
        if other is not None:
            other.name = f"{action.name} (golem: renamed while exporting)"
        scene.name = action.name
        with _context(scene, armature, selected), _take_rate(scene, action), _quiet():
            result = bpy.ops.export_scene.fbx(**kwargs)
        return _finish(tmp, path, "FBX", result)
    except (RuntimeError, OSError) as err:
        raise TakeError(f"FBX export to {path} failed: {_failure(err)}",
                        "check the path is writable, the disk has room and the armature "
                        "has an action.") from err
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)  # (gone once renamed)
        scene.name = scene_name
        if other is not None:
            other.name = action.name
        scene.frame_start, scene.frame_end = saved[0], saved[1]
        scene.frame_set(saved[2])


def export_bvh(path, armature, frame_start: int | None = None, frame_end: int | None = None,
               *, scene=None, up: str = "Y", rotation_order: str = BVH_ROTATION_ORDER,
               global_scale: float = 1.0) -> Path:
    """Write ``armature``'s animation over ``frame_start..frame_end`` (default: the take's
    range) as BVH with Blender's exporter, ``up`` "Y" (default) or "Z" (see the module
    docstring)."""
    import bpy
    from mathutils import Matrix

    from .rig import body_of

    if up not in ("Y", "Z"):
        raise ValueError(f"up must be 'Y' or 'Z', not {up!r}")
    path = _named(path, ".bvh", "BVH file")
    tmp = _partial(path)
    scene = _scene_for(armature, scene)
    action = _take(armature)
    a, b = _frame_range(action, armature, frame_start, frame_end)
    scale = armature.matrix_world.to_scale()
    if max(abs(v - 1.0) for v in scale) > 1e-6:
        raise TakeError(f"the armature {armature.name!r} is scaled ({scale.x:g}, {scale.y:g}, "
                        f"{scale.z:g}): BVH has no scale for it.",
                        "apply the scale (Object > Apply > Scale) or set it to 1.")
    # Blender's BVH exporter writes armature space and ignores the object's transform:
    # export a copy whose bones are moved by the object's placement (and, for a Y-up file,
    # turned into the Y-up frame); the same pose basis then gives the same motion in world
    # axes. The copy shares the action.
    to_y_up = Matrix(((1, 0, 0, 0), (0, 0, 1, 0), (0, -1, 0, 0), (0, 0, 0, 1)))
    place = (to_y_up if up == "Y" else Matrix.Identity(4)) @ armature.matrix_world
    target, temp = armature, None
    mesh = body_of(armature)
    hidden = mesh.hide_viewport if mesh is not None else None
    try:
        if mesh is not None:
            mesh.hide_viewport = True  # the exporter evaluates every frame: skip the skinning
        if place != Matrix.Identity(4):
            temp = armature.copy()
            temp.data = armature.data.copy()
            temp.name = armature.name + "_bvh"
            scene.collection.objects.link(temp)
            temp.data.transform(place)
            temp.matrix_world = armature.matrix_world @ place.inverted()
            target = temp
        with _context(scene, target, [target]), _take_rate(scene, action), _quiet():
            result = bpy.ops.export_anim.bvh(
                filepath=str(tmp), frame_start=a, frame_end=b, global_scale=global_scale,
                rotate_mode=rotation_order, root_transform_only=True)
        _check_written(tmp, "BVH", result)
        _zero_root_offset(tmp)
        return _finish(tmp, path, "BVH", result)
    except (RuntimeError, OSError) as err:
        raise TakeError(f"BVH export to {path} failed: {_failure(err)}",
                        "check the path is writable, the disk has room and the armature "
                        "has an action.") from err
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)  # (gone once renamed)
        if mesh is not None:
            mesh.hide_viewport = hidden
        if temp is not None:
            data = temp.data
            bpy.data.objects.remove(temp)
            bpy.data.armatures.remove(data)


def _zero_root_offset(path: Path) -> None:
    """Write the BVH root's OFFSET as zero (its position channels are absolute)."""
    lines = path.read_text().split("\n")
    for i, line in enumerate(lines):
        if line.strip().startswith("OFFSET"):
            indent = line[:len(line) - len(line.lstrip())]
            lines[i] = f"{indent}OFFSET 0.000000 0.000000 0.000000"
            break
    path.write_text("\n".join(lines))


def export_take(poses: Sequence[Pose], skeleton: Skeleton, fps: float, *, blend=None,
                fbx=None, bvh=None, name: str = "Golem Take", frame_start: int = 1,
                keep_scene: bool = False) -> dict[str, Path]:
    """Bake ``poses`` onto a fresh rig at ``skeleton``'s height and write the files asked for
    (``blend``: the scene with the rig and its baked action; ``fbx``; ``bvh``). Returns
    {kind: path}. The scene is built apart from the current one and removed afterwards
    unless ``keep_scene``; nothing else in the current file changes."""
    import bpy

    from .bake import bake_poses
    from .rig import RIG_NAME, rig_for_skeleton

    if len(poses) == 0:
        raise TakeError("the take has no poses to export.", "track at least one frame.")
    paths = {k: _named(p, f".{k}", f"{k.upper() if k != 'blend' else 'Blender'} file")
             for k, p in (("blend", blend), ("fbx", fbx), ("bvh", bvh)) if p is not None}
    scene = bpy.data.scenes.new(name)
    created = [scene]
    try:
        rig = rig_for_skeleton(scene, skeleton, name=RIG_NAME)
        for ob in (rig, *rig.children):
            created += [ob, ob.data]
            created += [m for m in getattr(ob.data, "materials", ()) if m and m.users <= 1]
        action = bake_poses(rig, poses, name, fps=fps, frame_start=frame_start, scene=scene)
        created.append(action)
        out = {}
        if "fbx" in paths:
            out["fbx"] = export_fbx(paths["fbx"], rig, scene=scene)
        if "bvh" in paths:
            out["bvh"] = export_bvh(paths["bvh"], rig, scene=scene)
        if "blend" in paths:
            out["blend"] = save_blend(paths["blend"], scene)
        return out
    finally:
        if not keep_scene:
            bpy.data.batch_remove([i for i in created if i is not None])


def save_blend(path, scene) -> Path:
    """Write ``scene`` and everything it uses (rig, body, action) to a .blend file."""
    import bpy

    path = _writable(path, "Blender file")
    try:
        bpy.data.libraries.write(str(path), {scene}, path_remap="RELATIVE_ALL", compress=True)
    except (RuntimeError, OSError) as err:
        raise TakeError(f"cannot write the Blender file {path}: {err}",
                        "choose a writable output folder.") from err
    if not path.is_file():
        raise TakeError(f"the Blender file {path} was not written.", "check the path.")
    return path
