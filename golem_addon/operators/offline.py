"""Recording step, offline: process two video files of a recorded take into a take."""

from __future__ import annotations

import bpy

from ..errors import SourceError, TakeError
from ..live.steps import offline_job
from ..live.timeline import take_frames
from ..tracking.hindsight import summary
from .common import abspath, armature_of, settings
from .jobop import JobOperator


class GOLEM_OT_process_videos(JobOperator, bpy.types.Operator):
    """Track two video files of a recorded take and bake it into an action on the target
    armature (progress in the Recording panel; ESC or its Cancel button cancels)"""

    bl_idname = "golem.process_videos"
    bl_label = "Process Videos"
    bl_options = {"REGISTER", "UNDO"}
    step = "offline"
    status_prop = "recording_status"

    def make_job(self, context):
        s = settings(context)
        left, right = abspath(s.offline_left), abspath(s.offline_right)
        for side, path in (("left", left), ("right", right)):
            if not path:
                raise SourceError("no video file chosen for processing.",
                                  "pick both videos in the Recording panel", side=side)
        if armature_of(context) is None:
            raise TakeError("no target armature.", "pick one in the Tracking panel, or "
                            "press Create Rig")
        from ..blender.posemap import PoseMapper

        PoseMapper(armature_of(context))  # its bones checked now, not after the processing
        self._take = s.take_name.strip() or "Take"
        self._armature = armature_of(context).name
        return offline_job(left, right, abspath(s.calibration_path),
                           background=s.background_path, performer=s.performer_path,
                           height=s.performer_height,
                           background_range=s.offline_background.strip(),
                           reference_range=s.offline_reference.strip(),
                           body={"min_cutoff": s.min_cutoff, "beta": s.beta})

    def finish(self, context, result):
        from ..blender.bake import bake_poses

        s = settings(context)
        ob = bpy.data.objects.get(self._armature)
        if ob is None:
            raise TakeError(f"the armature {self._armature!r} is gone.",
                            "pick the target armature again and process the videos again")
        poses = take_frames(result.poses, [p.timestamp for p in result.points], result.fps)
        if not poses:
            raise TakeError("no pose was solved in the videos (the performer was never "
                            "found).", "check the background and performer models")
        action = bake_poses(ob, poses, self._take, result.fps)
        s.export_action = action.name
        s.recording_status = (f"processed {len(result.poses)} frames from frame "
                              f"{result.first} into {action.name!r}" + summary(result.hindsight))
        self.report({"INFO"}, f"Take {action.name!r}: {len(poses)} frames")
        # how the videos were read (frames dropped, the sides' lengths), then a background
        # that no longer matched the scene
        for line in result.source + result.scene:
            s.recording_status += f"; {line}"
            self.report({"WARNING"}, line)
        return {"FINISHED"}


classes = (GOLEM_OT_process_videos,)
