"""Calibration step: load a calibration file, make one from a points file, or capture
chessboard views live and solve."""

from __future__ import annotations

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ImportHelper

from ..errors import GolemError
from ..live.steps import board_job, load_calibration_file, points_calibration
from .common import abspath, fail, settings, user_dir
from .jobop import JobOperator
from .sources import source_opener


def _sizes(s):
    """The sizes of the cameras in use, when a camera test told us (else None)."""
    if s.got_width and s.got_height:
        size = (s.got_width, s.got_height)
        return size, size
    return None


def apply_calibration(context, result) -> str:
    """Show a calibration result in the settings; the report line."""
    s = settings(context)
    s.calibration_path = str(result.path)
    s.calibration_model = result.model
    s.calibration_rms = result.rms
    line = (f"{result.model} calibration, RMS {result.rms[0]:.2f} / {result.rms[1]:.2f} px"
            f" ({result.path.name})")
    s.calibration_status = "; ".join(result.warnings) if result.warnings else line
    return line


class GOLEM_OT_load_calibration(bpy.types.Operator, ImportHelper):
    """Load a calibration file (JSON written by Golem or 'golem calibrate'); it is checked
    against the cameras' resolution"""

    bl_idname = "golem.load_calibration"
    bl_label = "Load Calibration"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"},
                                description="File types shown in the file browser")

    def execute(self, context):
        s = settings(context)
        try:
            result = load_calibration_file(abspath(self.filepath), _sizes(s))
        except GolemError as err:
            s.calibration_status = str(err)
            return fail(self, err)
        line = apply_calibration(context, result)
        self.report({"WARNING"} if result.warnings else {"INFO"},
                    "; ".join(result.warnings) or f"Loaded {line}")
        return {"FINISHED"}


class GOLEM_OT_calibrate_points(bpy.types.Operator):
    """Calibrate both cameras from the points file (known 3D points and their pixels in
    both images); the calibration is saved in the user data folder"""

    bl_idname = "golem.calibrate_points"
    bl_label = "Calibrate from Points"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        s = settings(context)
        try:
            result = points_calibration(abspath(s.points_path), s.points_model,
                                        user_dir("calibrations"), _sizes(s))
        except GolemError as err:
            s.calibration_status = str(err)
            return fail(self, err)
        line = apply_calibration(context, result)
        self.report({"WARNING"} if result.warnings else {"INFO"},
                    "; ".join(result.warnings) or f"Made a {line}")
        return {"FINISHED"}


class GOLEM_OT_capture_board(JobOperator, bpy.types.Operator):
    """Capture chessboard views with both cameras, then solve: first the board lying flat
    on the floor (it defines the world), then moved through the capture volume"""

    bl_idname = "golem.capture_board"
    bl_label = "Capture Chessboard"
    bl_options = {"REGISTER", "UNDO"}
    step = "board"
    not_while_live = True
    status_prop = "calibration_status"

    def make_job(self, context):
        s = settings(context)
        return board_job(source_opener(context), (s.board_columns, s.board_rows),
                         s.board_square, s.board_views, user_dir("calibrations"))

    def finish(self, context, result):
        line = apply_calibration(context, result)
        self.report({"WARNING"} if result.warnings else {"INFO"}, f"Solved: {line}")
        return {"FINISHED"}


classes = (GOLEM_OT_load_calibration, GOLEM_OT_calibrate_points, GOLEM_OT_capture_board)
