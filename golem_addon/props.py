"""The add-on's settings and step results, stored on the scene as ``scene.golem``.

What the user chooses (sources, frame counts, file paths, smoothing) and what each workflow
step produced (paths of the learned models in the user data folder, their summaries, the
measured height, the colour swatches) live here, so they are saved with the .blend file and
the panel can show each step's state. Live figures that change every tick (tracking fps,
latency, per-part states) are *not* stored here: writing ID properties every tick would dirty
the file and flood the depsgraph; they live in ``golem_addon.operators.live.STATUS``.
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from .body.smoothing import DEFAULT_BETA, DEFAULT_MIN_CUTOFF

# Blender 5.0 warns when a file path property that does not declare it is given a "//"
# (blend-relative) path; Golem's do (``operators.common.abspath`` resolves them). The flag
# is unknown to older versions.
PATH_OPTIONS = {"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (5, 0, 0) else set()


def _is_armature(_self, ob) -> bool:
    return ob is not None and ob.type == "ARMATURE"


def _swatch(name: str, what: str):
    return FloatVectorProperty(
        name=name, description=f"Learned colour of the performer's {what} (read only: learn "
        "the performer to change it)", subtype="COLOR_GAMMA", size=3, min=0.0, max=1.0,
        default=(0.0, 0.0, 0.0))


class GolemSettings(bpy.types.PropertyGroup):
    # --- Cameras --------------------------------------------------------------------------
    source_kind: EnumProperty(
        name="Source", description="Where the two views come from",
        items=(("CAMERAS", "Cameras", "Two live webcams, by device index"),
               ("FILES", "Video Files", "Two video files of a recorded stereo take")),
        default="CAMERAS")
    left_camera: IntProperty(
        name="Left", description="Device index of the left camera (the one at negative X, "
        "on the left as seen from behind the cameras)", default=0, min=0, max=63)
    right_camera: IntProperty(
        name="Right", description="Device index of the right camera", default=1, min=0,
        max=63)
    left_video: StringProperty(
        name="Left", description="Video file of the left camera", subtype="FILE_PATH",
        options=PATH_OPTIONS)
    right_video: StringProperty(
        name="Right", description="Video file of the right camera", subtype="FILE_PATH",
        options=PATH_OPTIONS)
    width: IntProperty(
        name="Width", description="Image width to ask the cameras for, in pixels",
        default=640, min=64, max=4096)
    height: IntProperty(
        name="Height", description="Image height to ask the cameras for, in pixels",
        default=480, min=48, max=4096)
    fps: FloatProperty(
        name="FPS", description="Frame rate to ask the cameras for", default=30.0, min=1.0,
        max=240.0)
    realtime: BoolProperty(
        name="Real Time", description="Play video files at their frame rate, like cameras "
        "(off: as fast as the tracker goes)", default=True)
    got_width: IntProperty(name="Got Width", description="Width the source delivered")
    got_height: IntProperty(name="Got Height", description="Height the source delivered")
    got_fps: FloatProperty(name="Got FPS", description="Frame rate the source delivered")
    source_status: StringProperty(
        name="Source Status", description="What the last camera test found")

    # --- Background -----------------------------------------------------------------------
    background_frames: IntProperty(
        name="Frames", description="How many frames of the empty scene to learn the "
        "background from (more: a steadier model)", default=30, min=5, max=600)
    background_start: IntProperty(
        name="First Frame", description="Video files: first frame of the empty scene "
        "(0-based)", default=0, min=0)
    background_path: StringProperty(
        name="Background Model", description="The learned background model file (in the "
        "user data folder)", subtype="FILE_PATH", options=PATH_OPTIONS)
    background_status: StringProperty(
        name="Background Status", description="What the last background learning found")

    # --- Calibration ----------------------------------------------------------------------
    calibration_path: StringProperty(
        name="Calibration", description="Calibration file (JSON) of the two cameras",
        subtype="FILE_PATH", options=PATH_OPTIONS)
    points_path: StringProperty(
        name="Points File", description="Calibration points file: known 3D points and their "
        "pixels in both images", subtype="FILE_PATH", options=PATH_OPTIONS)
    points_model: EnumProperty(
        name="Model", description="Camera model to fit to the points",
        items=(("projective", "Projective", "Full 3x4 projection per camera (at least 6 "
                "points, not all on one plane)"),
               ("affine", "Affine", "The paper's 2x4 affine projection (at least 4 points)")),
        default="projective")
    board_columns: IntProperty(
        name="Columns", description="Inner corners along the chessboard's long side",
        default=9, min=3, max=30)
    board_rows: IntProperty(
        name="Rows", description="Inner corners along the chessboard's short side",
        default=6, min=3, max=30)
    board_square: FloatProperty(
        name="Square", description="Side of one chessboard square", default=0.06,
        min=0.005, max=1.0, unit="LENGTH", precision=3)
    board_views: IntProperty(
        name="Views", description="Chessboard views to use: the first shows the board lying "
        "flat on the floor (it defines the world), then move it through the capture volume",
        default=12, min=6, max=60)
    calibration_model: StringProperty(
        name="Model", description="Model of the loaded calibration")
    calibration_rms: FloatVectorProperty(
        name="RMS", description="Reprojection RMS of the left and right camera, in pixels",
        size=2, precision=2)
    calibration_status: StringProperty(
        name="Calibration Status", description="What the last calibration step found")

    # --- Performer ------------------------------------------------------------------------
    countdown: IntProperty(
        name="Countdown", description="Seconds to get into the reference pose before "
        "learning starts", default=5, min=0, max=30, subtype="TIME")
    performer_frames: IntProperty(
        name="Frames", description="Frames of the reference pose to learn from",
        default=15, min=3, max=300)
    reference_start: IntProperty(
        name="First Frame", description="Video files: first frame of the reference pose "
        "(0-based; no countdown)", default=0, min=0)
    performer_path: StringProperty(
        name="Performer Model", description="The learned performer model file (in the "
        "user data folder)", subtype="FILE_PATH", options=PATH_OPTIONS)
    performer_height: FloatProperty(
        name="Height", description="Performer's height measured in the reference pose",
        unit="LENGTH", precision=3)
    skin_colour: _swatch("Skin", "skin (face and hands)")
    shoes_colour: _swatch("Shoes", "shoes")
    shirt_colour: _swatch("Shirt", "shirt (sleeves)")
    pants_colour: _swatch("Pants", "pants")
    performer_status: StringProperty(
        name="Performer Status", description="What the last performer learning found")

    # --- Tracking -------------------------------------------------------------------------
    armature: PointerProperty(
        name="Armature", description="Armature the performer drives (an H-Anim rig: "
        "Create Rig makes one)", type=bpy.types.Object, poll=_is_armature)
    min_cutoff: FloatProperty(
        name="Min Cutoff", description="One-Euro smoothing when still, in Hz (lower: less "
        "jitter, more lag); applies from the next Start",
        default=DEFAULT_MIN_CUTOFF, min=0.01, max=30.0)
    beta: FloatProperty(
        name="Beta", description="How fast smoothing lets go when moving, in s/m (higher: "
        "less lag in fast moves); applies from the next Start",
        default=DEFAULT_BETA, min=0.0, max=100.0)
    show_preview: BoolProperty(
        name="Preview", description="Write what the tracker sees into the image "
        "'Golem Preview' a few times per second (show it in an Image Editor)", default=True)
    preview_width: IntProperty(
        name="Preview Width", description="Width of each view in the preview image, in "
        "pixels", default=320, min=80, max=1280)

    # --- Recording ------------------------------------------------------------------------
    take_name: StringProperty(
        name="Take", description="Name of the next take (the action it is baked into)",
        default="Take")
    offline_left: StringProperty(
        name="Left", description="Left video of a recorded take to process into keyframes",
        subtype="FILE_PATH", options=PATH_OPTIONS)
    offline_right: StringProperty(
        name="Right", description="Right video of a recorded take", subtype="FILE_PATH",
        options=PATH_OPTIONS)
    offline_background: StringProperty(
        name="Background Frames", description="Frames of the empty scene in the videos, "
        "START:END (0-based, end exclusive). Leave both ranges empty to use the learned "
        "models (or, with none learned, to find the ranges automatically)", default="")
    offline_reference: StringProperty(
        name="Reference Frames", description="Frames of the reference pose in the videos, "
        "START:END (0-based, end exclusive); the take starts after them", default="")
    recording_status: StringProperty(
        name="Recording Status", description="What the last recording step did")

    # --- Export ---------------------------------------------------------------------------
    export_action: StringProperty(
        name="Take", description="Take (action) to export")
    export_status: StringProperty(
        name="Export Status", description="What the last export wrote")


classes = (GolemSettings,)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.golem = PointerProperty(type=GolemSettings, name="Golem",
                                            description="Golem motion capture settings")


def unregister() -> None:
    del bpy.types.Scene.golem
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
