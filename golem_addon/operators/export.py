"""Export a take (an action) on the target armature as FBX or BVH, with Blender's exporters."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..errors import GolemError, TakeError
from ..props import PATH_OPTIONS
from .common import abspath, armature_of, fail, settings


def _take_and_armature(context):
    """The armature with the chosen take assigned, and the action; TakeError when unusable."""
    from ..blender.bake import action_frame_range

    s = settings(context)
    ob = armature_of(context)
    if ob is None:
        raise TakeError("no target armature to export.",
                        "Pick the armature in the Tracking panel.")
    name = s.export_action or (ob.animation_data.action.name
                               if ob.animation_data and ob.animation_data.action else "")
    action = bpy.data.actions.get(name) if name else None
    if action is None:
        raise TakeError(f"there is no take {name!r} to export." if name else
                        "no take to export.", "Record or process a take, then pick it in "
                        "the Export panel.")
    ad = ob.animation_data or ob.animation_data_create()
    if ad.action is not action:
        ad.action = action
        if hasattr(ad, "action_slot") and ad.action_slot is None and len(action.slots):
            ad.action_slot = action.slots[0]
    lo, hi = action_frame_range(action, ob)
    return ob, action, int(lo), int(hi)


class _ExportTake(ExportHelper):
    filepath: StringProperty(name="File Path", description="Where to write the take",
                             maxlen=1024, subtype="FILE_PATH", options=PATH_OPTIONS)

    @classmethod
    def poll(cls, context):
        if armature_of(context) is None:
            cls.poll_message_set("Pick the target armature in the Tracking panel")
            return False
        return True

    def invoke(self, context, event):
        s = settings(context)
        if s.export_action:
            self.filepath = bpy.path.clean_name(s.export_action) + self.filename_ext
        return super().invoke(context, event)

    def execute(self, context):
        s = settings(context)
        try:
            ob, action, lo, hi = _take_and_armature(context)
            path = self.write(ob, lo, hi, context)
        except GolemError as err:
            s.export_status = str(err)
            return fail(self, err)
        s.export_status = f"wrote {path.name} ({action.name}, frames {lo}-{hi})"
        self.report({"INFO"}, f"Wrote {path}")
        return {"FINISHED"}


class GOLEM_OT_export_fbx(_ExportTake, bpy.types.Operator):
    """Export the chosen take on the target armature (and its body) as FBX for game
    engines (-Z forward, Y up, no leaf bones)"""

    bl_idname = "golem.export_fbx"
    bl_label = "Export Take as FBX"
    bl_options = {"REGISTER"}

    filename_ext = ".fbx"
    filter_glob: StringProperty(default="*.fbx", options={"HIDDEN"},
                                description="File types shown in the file browser")

    def write(self, ob, lo, hi, context):
        from ..blender.export import export_fbx

        return export_fbx(abspath(self.filepath), ob, lo, hi, scene=context.scene)


class GOLEM_OT_export_bvh(_ExportTake, bpy.types.Operator):
    """Export the chosen take on the target armature as BVH (H-Anim joint names)"""

    bl_idname = "golem.export_bvh"
    bl_label = "Export Take as BVH"
    bl_options = {"REGISTER"}

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={"HIDDEN"},
                                description="File types shown in the file browser")
    up: EnumProperty(name="Up", description="Up axis written to the file",
                     items=(("Y", "Y Up", "BVH's usual convention (most tools expect it)"),
                            ("Z", "Z Up", "Blender's own axes")), default="Y")

    def write(self, ob, lo, hi, context):
        from ..blender.export import export_bvh

        return export_bvh(abspath(self.filepath), ob, lo, hi, scene=context.scene,
                          up=self.up)


classes = (GOLEM_OT_export_fbx, GOLEM_OT_export_bvh)
