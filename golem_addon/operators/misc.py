"""Small operators: cancel a running step, open the user data folder."""

from __future__ import annotations

import bpy
from bpy.props import StringProperty

from . import jobop
from .common import PREVIEW_IMAGE, user_root


class GOLEM_OT_cancel_job(bpy.types.Operator):
    """Cancel this step's running job (nothing it learned so far is kept)"""

    bl_idname = "golem.cancel_job"
    bl_label = "Cancel"
    bl_options = {"INTERNAL"}

    step: StringProperty(name="Step", description="The workflow step whose job to cancel")

    def execute(self, context):
        job = jobop.running(self.step)
        if job is None:
            self.report({"INFO"}, "Nothing to cancel")
            return {"CANCELLED"}
        job.ctl.cancel()  # the job's modal timer concludes it on its next tick
        return {"FINISHED"}


class GOLEM_OT_open_user_folder(bpy.types.Operator):
    """Open Golem's user data folder (background models, calibrations, performer models
    and take journals) in the file manager"""

    bl_idname = "golem.open_user_folder"
    bl_label = "Open Data Folder"
    bl_options = {"REGISTER"}

    def execute(self, context):
        path = user_root()
        path.mkdir(parents=True, exist_ok=True)
        if bpy.app.background:
            self.report({"INFO"}, str(path))
            return {"FINISHED"}
        bpy.ops.wm.path_open(filepath=str(path))
        return {"FINISHED"}


class GOLEM_OT_show_preview(bpy.types.Operator):
    """Show the image 'Golem Preview' (what the tracker sees in both cameras) in the
    Image Editors of this window"""

    bl_idname = "golem.show_preview"
    bl_label = "Show Preview"
    bl_options = {"REGISTER"}

    def execute(self, context):
        image = bpy.data.images.get(PREVIEW_IMAGE)
        if image is None:
            self.report({"WARNING"}, "No preview yet: test the cameras or start live tracking")
            return {"CANCELLED"}
        shown = 0
        screen = context.window.screen if context.window else None
        for area in screen.areas if screen else ():
            if area.type == "IMAGE_EDITOR":
                area.spaces.active.image = image
                shown += 1
        if not shown:
            self.report({"INFO"}, f"Open an Image Editor to see {PREVIEW_IMAGE!r}")
            return {"CANCELLED"}
        return {"FINISHED"}


classes = (GOLEM_OT_cancel_job, GOLEM_OT_open_user_folder, GOLEM_OT_show_preview)
