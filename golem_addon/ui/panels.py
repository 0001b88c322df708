"""The sidebar panels (3D View > Sidebar > Golem), one per workflow step, in order.

Cameras -> Background -> Calibration -> Performer -> Tracking -> Recording -> Export. Each
panel's header shows the step's state (a check mark when done, a warning when it needs
attention) and its body shows what the step produced, a progress bar while its job runs
(with Cancel), and the buttons. Panels only draw: all work is in ``golem_addon.operators``.
"""

from __future__ import annotations

import bpy

from ..operators import jobop
from ..operators.live import STATUS, active_session
from ..tracking.types import PARTS

CATEGORY = "Golem"
POOR_RMS = 1.0  # px: a calibration above this is flagged
STATE_ICONS = {"tracked": "CHECKMARK", "predicted": "TIME", "lost": "X"}


def _s(context):
    return context.scene.golem


def _split(layout):
    """Blender's property-split layout (labels left, values right), no decorators."""
    layout.use_property_split = True
    layout.use_property_decorate = False
    return layout


def _failed(text: str) -> bool:
    """Whether a step's status is a problem: its messages name their fix."""
    return " Fix: " in text


def _status(layout, text: str, *, warn: bool | None = None) -> None:
    """A step's result (or nothing), wrapped over lines so that the fix shows in the narrow
    sidebar; ``warn`` (default: the text names a fix) draws it as a problem."""
    if text:
        warn = _failed(text) if warn is None else warn
        col = layout.column(align=True)
        col.alert = warn
        _wrapped(col, text, "ERROR" if warn else "INFO")


def _job(layout, step: str) -> bool:
    """The progress bar and Cancel of a running job; True when one is running."""
    job = jobop.running(step)
    if job is None:
        return False
    row = layout.row(align=True)
    row.progress(factor=job.fraction, type="BAR", text=job.message or "working ...")
    row.operator("golem.cancel_job", text="", icon="CANCEL").step = step
    return True


class _GolemPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = CATEGORY

    done_icon = "CHECKMARK"

    def state(self, context) -> str:  # "done", "warn" or ""
        return ""

    def draw_header(self, context):
        st = self.state(context)
        if st:
            self.layout.label(text="", icon="ERROR" if st == "warn" else self.done_icon)


class GOLEM_PT_cameras(_GolemPanel, bpy.types.Panel):
    bl_label = "Cameras"
    bl_idname = "GOLEM_PT_cameras"
    bl_order = 0

    def state(self, context):
        s = _s(context)
        if _failed(s.source_status) or s.source_status.startswith(
                ("left camera", "right camera", "cannot")):
            return "warn"
        return "done" if s.got_width else ""

    def draw(self, context):
        s = _s(context)
        layout = _split(self.layout)
        layout.row().prop(s, "source_kind", expand=True)
        col = layout.column(align=True)
        if s.source_kind == "CAMERAS":
            col.prop(s, "left_camera")
            col.prop(s, "right_camera")
            col = layout.column(align=True)
            col.prop(s, "width")
            col.prop(s, "height")
            col.prop(s, "fps")
        else:
            col.prop(s, "left_video")
            col.prop(s, "right_video")
            layout.prop(s, "realtime")
        if s.got_width:
            layout.label(text=f"Got {s.got_width} x {s.got_height} at {s.got_fps:.3g} fps",
                         icon="CHECKMARK")
        _status(layout, s.source_status, warn=self.state(context) == "warn")
        if not _job(layout, "cameras"):
            layout.operator("golem.test_cameras", icon="VIEW_CAMERA")


class GOLEM_PT_background(_GolemPanel, bpy.types.Panel):
    bl_label = "Background"
    bl_idname = "GOLEM_PT_background"
    bl_order = 1

    def state(self, context):
        return "done" if _s(context).background_path else ""

    def draw(self, context):
        s = _s(context)
        layout = _split(self.layout)
        layout.label(text="Clear the scene: nobody in view")
        layout.prop(s, "background_frames")
        if s.source_kind == "FILES":
            layout.prop(s, "background_start")
        _status(layout, s.background_status,
                warn=bool(s.background_status) and not s.background_path)
        if not _job(layout, "background"):
            layout.operator("golem.learn_background", icon="IMAGE_BACKGROUND")


class GOLEM_PT_calibration(_GolemPanel, bpy.types.Panel):
    bl_label = "Calibration"
    bl_idname = "GOLEM_PT_calibration"
    bl_order = 2

    def state(self, context):
        s = _s(context)
        if not s.calibration_model:
            return ""
        return "warn" if max(s.calibration_rms) > POOR_RMS else "done"

    def draw(self, context):
        s = _s(context)
        layout = _split(self.layout)
        if s.calibration_model:
            rms_l, rms_r = s.calibration_rms
            poor = max(rms_l, rms_r) > POOR_RMS
            box = layout.box()
            box.label(text=f"{s.calibration_model.title()} model", icon="CON_CAMERASOLVER")
            row = box.row()
            row.alert = poor
            row.label(text=f"RMS left {rms_l:.2f} px, right {rms_r:.2f} px",
                      icon="ERROR" if poor else "CHECKMARK")
            if poor:
                box.label(text="Poor: recalibrate (more, better spread points or views)")
        layout.operator("golem.load_calibration", icon="FILE_FOLDER")
        col = layout.column(heading="From Points")
        col.prop(s, "points_path", text="Points")
        col.prop(s, "points_model")
        col.operator("golem.calibrate_points", icon="EMPTY_AXIS")
        col = layout.column(heading="Chessboard")
        row = col.row(align=True)
        row.prop(s, "board_columns")
        row.prop(s, "board_rows")
        col.prop(s, "board_square")
        col.prop(s, "board_views")
        col.label(text="First view: the board flat on the floor")
        if not _job(col, "board"):
            col.operator("golem.capture_board", icon="MESH_GRID")
        _status(layout, s.calibration_status,
                warn=s.calibration_status.lower().startswith(("cannot", "calibration",
                                                             "left", "right", "error")))


class GOLEM_PT_performer(_GolemPanel, bpy.types.Panel):
    bl_label = "Performer"
    bl_idname = "GOLEM_PT_performer"
    bl_order = 3

    def state(self, context):
        return "done" if _s(context).performer_path else ""

    def draw(self, context):
        s = _s(context)
        layout = _split(self.layout)
        layout.label(text="Stand facing the cameras, arms slightly out")
        col = layout.column(align=True)
        if s.source_kind == "FILES":
            col.prop(s, "reference_start")
        else:
            col.prop(s, "countdown")
        col.prop(s, "performer_frames")
        if s.performer_path:
            box = layout.box()
            box.label(text=f"Height {s.performer_height:.2f} m", icon="USER")
            row = box.row(align=True)
            row.enabled = False  # swatches are results, not settings
            for name in ("skin_colour", "shoes_colour", "shirt_colour", "pants_colour"):
                sub = row.column(align=True)
                sub.prop(s, name, text="")
                sub.label(text=s.bl_rna.properties[name].name)
        _status(layout, s.performer_status,
                warn=bool(s.performer_status) and not s.performer_path)
        if not _job(layout, "performer"):
            layout.operator("golem.learn_performer", icon="HAND")


class GOLEM_PT_tracking(_GolemPanel, bpy.types.Panel):
    bl_label = "Tracking"
    bl_idname = "GOLEM_PT_tracking"
    bl_order = 4

    def state(self, context):
        if STATUS.error and active_session() is None:
            return "warn"
        return "done" if active_session() is not None else ""

    done_icon = "PLAY"

    def draw(self, context):
        s = _s(context)
        layout = _split(self.layout)
        row = layout.row(align=True)
        row.prop(s, "armature")
        row.operator("golem.create_rig", text="", icon="OUTLINER_OB_ARMATURE")
        live = active_session() is not None
        row = layout.row()
        row.scale_y = 1.4
        if live:
            row.operator("golem.live_stop", icon="PAUSE", depress=True)
        else:
            row.operator("golem.live_start", icon="PLAY")
        box = layout.box()
        if live or STATUS.state not in ("idle",):
            head = box.row()
            head.label(text=f"{STATUS.state.title()}")
            if live:
                head.label(text=f"{STATUS.fps:.1f} fps")
                head.label(text=f"{STATUS.latency_ms:.0f} ms")
            grid = box.grid_flow(columns=5, even_columns=True, align=True)
            for name, st in zip(PARTS, STATUS.part_states, strict=True):
                grid.label(text=name, icon=STATE_ICONS.get(st, "DOT"))
            if STATUS.source:
                box.label(text=STATUS.source)
            if STATUS.event:
                box.label(text=STATUS.event, icon="INFO")
        if STATUS.error:
            col = box.column()
            col.alert = True
            _wrapped(col, STATUS.error, icon="ERROR")
        if STATUS.message and not live:  # (after an error too: what became of the take)
            _wrapped(box.column(align=True), STATUS.message)
        col = layout.column(heading="Smoothing", align=True)
        col.prop(s, "min_cutoff")
        col.prop(s, "beta")
        col = layout.column(heading="Preview")
        row = col.row(align=True)
        row.prop(s, "show_preview", text="Golem Preview Image")
        row.operator("golem.show_preview", text="", icon="IMAGE_DATA")
        sub = col.row()
        sub.active = s.show_preview
        sub.prop(s, "preview_width")


def _wrapped(layout, text: str, icon: str = "NONE", width: int = 46) -> None:
    """Label lines for a long message (the sidebar does not wrap)."""
    words, line, first = text.split(), "", True
    for w in words:
        if len(line) + len(w) + 1 > width and line:
            layout.label(text=line, icon=icon if first else "BLANK1")
            line, first = w, False
        else:
            line = f"{line} {w}".strip()
    if line:
        layout.label(text=line, icon=icon if first else "BLANK1")


class GOLEM_PT_recording(_GolemPanel, bpy.types.Panel):
    bl_label = "Recording"
    bl_idname = "GOLEM_PT_recording"
    bl_order = 5

    done_icon = "REC"

    def state(self, context):
        return "done" if STATUS.recording else ""

    def draw(self, context):
        s = _s(context)
        layout = _split(self.layout)
        layout.prop(s, "take_name")
        session = active_session()
        row = layout.row()
        row.scale_y = 1.3
        if session is not None and session.worker.recording is not None:
            row.alert = True
            row.operator("golem.record", text=f"Stop Recording ({STATUS.recorded})",
                         icon="SNAP_FACE", depress=True)
        else:
            row.operator("golem.record", text="Record", icon="REC")
        if STATUS.journal_error and STATUS.recording:
            col = layout.column()
            col.alert = True
            _wrapped(col, STATUS.journal_error, icon="ERROR")
        col = layout.column(heading="Offline")
        col.prop(s, "offline_left")
        col.prop(s, "offline_right")
        col.prop(s, "offline_background", text="Empty Frames")
        col.prop(s, "offline_reference", text="Reference Frames")
        if not _job(col, "offline"):
            col.operator("golem.process_videos", icon="FILE_MOVIE")
        if not _job(layout, "recover"):
            layout.operator("golem.recover_take", icon="RECOVER_LAST")
        _status(layout, s.recording_status)


class GOLEM_PT_export(_GolemPanel, bpy.types.Panel):
    bl_label = "Export"
    bl_idname = "GOLEM_PT_export"
    bl_order = 6

    def state(self, context):
        return "done" if _s(context).export_status.startswith("wrote") else ""

    def draw(self, context):
        s = _s(context)
        layout = _split(self.layout)
        layout.prop_search(s, "export_action", bpy.data, "actions", text="Take")
        row = layout.row(align=True)
        row.operator("golem.export_fbx", text="FBX", icon="EXPORT")
        row.operator("golem.export_bvh", text="BVH", icon="EXPORT")
        _status(layout, s.export_status)
        layout.operator("golem.open_user_folder", icon="FILE_FOLDER")


classes = (GOLEM_PT_cameras, GOLEM_PT_background, GOLEM_PT_calibration, GOLEM_PT_performer,
           GOLEM_PT_tracking, GOLEM_PT_recording, GOLEM_PT_export)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
