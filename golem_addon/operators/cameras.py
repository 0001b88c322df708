"""Cameras step: test the two sources and show both images."""

from __future__ import annotations

import bpy

from ..live.steps import camera_test_job
from .common import PREVIEW_IMAGE, settings, write_image
from .jobop import JobOperator
from .sources import source_opener


class GOLEM_OT_test_cameras(JobOperator, bpy.types.Operator):
    """Open both sources, read a frame pair and show it in the image 'Golem Preview';
    reports the resolution and frame rate the sources really deliver"""

    bl_idname = "golem.test_cameras"
    bl_label = "Test Cameras"
    bl_options = {"REGISTER", "UNDO"}
    status_prop = "source_status"
    step = "cameras"
    not_while_live = True

    def make_job(self, context):
        settings(context).got_width = 0
        return camera_test_job(source_opener(context, realtime=False))

    def finish(self, context, result):
        s = settings(context)
        s.got_width, s.got_height = result.size
        s.got_fps = result.fps
        s.source_status = result.description + (f"; {result.events}" if result.events else "")
        p = result.preview
        write_image(PREVIEW_IMAGE, p.width, p.height, p.pixels)
        self.report({"INFO"}, f"Cameras OK: {result.size[0]}x{result.size[1]} at "
                    f"{result.fps:.3g} fps (see the image {PREVIEW_IMAGE!r})")
        return {"FINISHED"}


classes = (GOLEM_OT_test_cameras,)
