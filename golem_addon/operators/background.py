"""Background step: learn both cameras' empty scene from N frames."""

from __future__ import annotations

import bpy

from ..live.steps import background_job
from .common import settings, user_dir
from .jobop import JobOperator
from .sources import source_opener


class GOLEM_OT_learn_background(JobOperator, bpy.types.Operator):
    """Learn the empty scene from the set number of frames of both cameras (nobody in
    view, cameras still); it is saved in the user data folder"""

    bl_idname = "golem.learn_background"
    bl_label = "Learn Background"
    bl_options = {"REGISTER", "UNDO"}
    status_prop = "background_status"
    step = "background"
    not_while_live = True

    def make_job(self, context):
        s = settings(context)
        start = s.background_start if s.source_kind == "FILES" else 0
        return background_job(source_opener(context, realtime=False), s.background_frames,
                              user_dir("backgrounds"), start=start)

    def finish(self, context, result):
        s = settings(context)
        s.background_path = str(result.stem)
        s.background_status = result.summary
        self.report({"INFO"}, f"Background {result.summary}")
        return {"FINISHED"}


classes = (GOLEM_OT_learn_background,)
