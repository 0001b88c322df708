"""Create the H-Anim rig (from the bundled asset) as the live target."""

from __future__ import annotations

import bpy

from ..errors import GolemError
from .common import fail, settings


class GOLEM_OT_create_rig(bpy.types.Operator):
    """Add the H-Anim LOA1 rig (armature and a simple body) at the learned performer's
    height and make it the tracking target"""

    bl_idname = "golem.create_rig"
    bl_label = "Create Rig"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        from .jobop import live_running

        if live_running():  # (the session drives its own target: a new rig stays still)
            cls.poll_message_set("Live tracking drives the target: stop it first")
            return False
        return True

    def execute(self, context):
        from ..blender.rig import load_rig

        s = settings(context)
        height = s.performer_height if s.performer_height > 0 else None
        try:
            ob = load_rig(context.scene, height=height)
        except GolemError as err:
            return fail(self, err)
        s.armature = ob
        if context.view_layer is not None and ob.name in context.view_layer.objects:
            for other in context.selected_objects:
                other.select_set(False)
            ob.select_set(True)
            context.view_layer.objects.active = ob
        what = f"{height:.2f} m" if height else "the default 1.75 m (learn the performer to fit)"
        self.report({"INFO"}, f"Created the rig {ob.name!r} at {what}")
        return {"FINISHED"}


classes = (GOLEM_OT_create_rig,)
