"""Performer step: learn the performer's colours and height in the reference pose."""

from __future__ import annotations

import bpy

from ..live.steps import performer_job
from .common import abspath, settings, user_dir
from .jobop import JobOperator
from .sources import source_opener

SWATCHES = {"skin": "skin_colour", "shoes": "shoes_colour", "shirt": "shirt_colour",
            "pants": "pants_colour"}


class GOLEM_OT_learn_performer(JobOperator, bpy.types.Operator):
    """After the countdown, learn the performer's skin, shoe and clothing colours and
    height from the reference pose (upright, facing the cameras, arms slightly out)"""

    bl_idname = "golem.learn_performer"
    bl_label = "Learn Performer"
    bl_options = {"REGISTER", "UNDO"}
    step = "performer"
    not_while_live = True
    status_prop = "performer_status"

    def make_job(self, context):
        s = settings(context)
        files = s.source_kind == "FILES"
        return performer_job(source_opener(context, realtime=False), s.background_path,
                             abspath(s.calibration_path), s.performer_frames,
                             user_dir("performers"),
                             countdown=0 if files else s.countdown,
                             start=s.reference_start if files else 0)

    def finish(self, context, result):
        s = settings(context)
        s.performer_path = str(result.stem)
        s.performer_height = result.height
        for name, prop in SWATCHES.items():
            setattr(s, prop, result.swatches[name])
        s.performer_status = (f"height {result.height:.2f} m (+/- {result.height_spread:.2f})"
                              f" from {result.frames} frames")
        self.report({"INFO"}, f"Performer learned: {s.performer_status}")
        return {"FINISHED"}


classes = (GOLEM_OT_learn_performer,)
