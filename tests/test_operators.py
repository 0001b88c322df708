"""The add-on's operators and panels in real (headless) Blender, on a studio take's videos.

Every operator's execute path runs here; the live session's tick is driven directly (no
event loop headless) over the take and must move the armature as the pipeline says; the
worker stops on cancel, unregister and file load; a missing camera and a camera that stops
mid-take are reported with the camera and the fix. Panels are drawn into a recording
layout that checks every property and operator they name exists.
"""

from __future__ import annotations

import json
import os
import threading
import time
import types
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from test_live import FileCamera  # noqa: E402  (the video-playing camera of the live tests)

import golem_addon  # noqa: E402
from golem_addon.operators import common  # noqa: E402

pytestmark = pytest.mark.bpy
SIZE = (640, 480)


@pytest.fixture(scope="module")
def take():
    from golem_addon.studio import StudioConfig, render_take

    return render_take("wave", 1.0, StudioConfig(size=SIZE, keep_labels=False))


@pytest.fixture(scope="module")
def written(take, tmp_path_factory):
    """The take as the studio writes it: left.avi, right.avi (lossless), calib_points.json."""
    from golem_addon.studio.take import write_take

    return write_take(take, tmp_path_factory.mktemp("take"))


@pytest.fixture(scope="module")
def videos(written):
    return [written["left"], written["right"]]


@pytest.fixture(scope="module")
def addon(tmp_path_factory):
    common.set_user_dir(tmp_path_factory.mktemp("golem-user"))
    bpy.ops.wm.read_homefile(use_empty=True)
    golem_addon.register()
    yield golem_addon
    golem_addon.unregister()
    common.set_user_dir(None)
    bpy.ops.wm.read_homefile(use_empty=True)  # leave no Golem data to the next test module


@pytest.fixture
def s(addon):
    return bpy.context.scene.golem


def use_videos(s, videos, realtime=False):
    s.source_kind = "FILES"
    s.left_video, s.right_video = (str(p) for p in videos)
    s.realtime = realtime


# --- panels --------------------------------------------------------------------------------------
class Recorder:
    """Stands in for ``bpy.types.UILayout``: records what a panel draws and checks that
    every property exists on its data and every operator is registered."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = self.use_property_decorate = False
        self.alert = self.enabled = self.active = False
        self.scale_y = 1.0

    def _sub(self, *a, **k):
        return Recorder(self.log)

    row = column = box = split = grid_flow = column_flow = _sub

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{data} has no property {name!r}"
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kw):
        assert name in data.bl_rna.properties and hasattr(search_data, search_name)
        self.log.append(("prop", name))

    def operator(self, idname, **kw):
        mod, _, op = idname.partition(".")
        assert hasattr(getattr(bpy.ops, mod), op), idname
        getattr(getattr(bpy.ops, mod), op).get_rna_type()  # raises when not registered
        self.log.append(("operator", idname))
        return type("Props", (), {})()

    def label(self, text="", **kw):
        self.log.append(("label", text))

    def progress(self, **kw):
        self.log.append(("progress", kw.get("text", "")))

    def separator(self, **kw):
        pass


def draw_panels(context) -> list:
    from golem_addon.ui.panels import classes

    log = []
    for cls in classes:
        # Blender panels cannot be instantiated outside a UI: call the panel's functions
        # with a plain object carrying the recording layout as ``self``.
        panel = types.SimpleNamespace(layout=Recorder(log), done_icon=cls.done_icon)
        panel.state = types.MethodType(cls.state, panel)
        log.append(("panel", cls.bl_label))
        cls.draw_header(panel, context)
        cls.draw(panel, context)
    return log


def wrapped_run(labels: list, text: str) -> list:
    """The consecutive labels that spell ``text`` (a message wrapped over lines), or []."""
    for i in range(len(labels)):
        for j in range(i + 1, len(labels) + 1):
            if " ".join(labels[i:j]) == text:
                return labels[i:j]
    return []


def test_panels_draw_in_workflow_order_and_name_real_things(s):
    assert s.min_cutoff > 0
    log = draw_panels(bpy.context)
    panels = [x[1] for x in log if x[0] == "panel"]
    assert panels == ["Cameras", "Background", "Calibration", "Performer", "Tracking",
                      "Recording", "Export"]
    ops = {x[1] for x in log if x[0] == "operator"}
    assert {"golem.test_cameras", "golem.learn_background", "golem.load_calibration",
            "golem.calibrate_points", "golem.capture_board", "golem.create_rig",
            "golem.live_start", "golem.record", "golem.recover_take",
            "golem.export_fbx", "golem.export_bvh"} <= ops


def test_every_operator_and_property_has_a_description(addon):
    import importlib

    from golem_addon.props import GolemSettings

    for name in golem_addon._BLENDER_MODULES:
        for cls in getattr(importlib.import_module(f"golem_addon.{name}"), "classes", ()):
            if cls.__name__.startswith("GOLEM_OT_"):
                assert (cls.__doc__ or "").strip(), f"{cls.__name__} has no tooltip"
                assert cls.bl_idname.startswith("golem.")
                mod, _, op = cls.bl_idname.partition(".")
                rna = getattr(getattr(bpy.ops, mod), op).get_rna_type()
                for prop in rna.properties:
                    if prop.identifier not in ("rna_type",):
                        assert prop.description, f"{cls.__name__}.{prop.identifier}"
    for prop in GolemSettings.bl_rna.properties:
        if prop.identifier not in ("rna_type", "name"):
            assert prop.description, f"GolemSettings.{prop.identifier} has no tooltip"


# --- cameras, background -------------------------------------------------------------------------
def test_test_cameras_shows_both_images(s, videos):
    use_videos(s, videos)
    assert bpy.ops.golem.test_cameras() == {"FINISHED"}
    assert (s.got_width, s.got_height) == SIZE and s.got_fps == pytest.approx(30.0)
    img = bpy.data.images[common.PREVIEW_IMAGE]
    w, h = img.size
    assert w > 2 * h  # both views side by side
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    assert px.reshape(h, w, 4)[..., :3].std() > 0.05  # a real picture, not a blank


def test_missing_video_is_reported_with_the_side(s, videos, tmp_path):
    use_videos(s, [videos[0], tmp_path / "missing.avi"])
    with pytest.raises(RuntimeError, match="right camera"):
        bpy.ops.golem.test_cameras()
    assert s.source_status.startswith("right camera") and s.got_width == 0
    s.right_video = ""
    with pytest.raises(RuntimeError, match="no video file chosen"):
        bpy.ops.golem.test_cameras()


def test_learn_background_saves_both_models(s, videos, take):
    from golem_addon.live.steps import load_backgrounds

    use_videos(s, videos)
    s.background_frames = take.ranges["background"][1]
    assert bpy.ops.golem.learn_background() == {"FINISHED"}
    left, right = load_backgrounds(s.background_path, SIZE)
    assert left.frames == right.frames == s.background_frames
    assert Path(s.background_path).parent == common.user_dir("backgrounds")
    assert "learned from" in s.background_status
    s.background_frames = 600  # longer than the video
    with pytest.raises(RuntimeError, match="ended after"):
        bpy.ops.golem.learn_background()
    assert "ended after" in s.background_status


# --- set-up each later test needs, made when the set-up tests have not run first (so that
# each test also runs on its own, ``pytest -k``); a no-op in the module's order
@pytest.fixture
def calibrated(s, written, videos):
    use_videos(s, videos)
    if not s.calibration_model:
        bpy.ops.golem.test_cameras()
        s.points_path, s.points_model = str(written["calib_points"]), "projective"
        assert bpy.ops.golem.calibrate_points() == {"FINISHED"}
    return s


@pytest.fixture
def with_background(calibrated, take):
    s = calibrated
    if not s.background_path:
        s.background_frames = take.ranges["background"][1]
        assert bpy.ops.golem.learn_background() == {"FINISHED"}
    return s


@pytest.fixture
def with_performer(with_background, take):
    s = with_background
    if not s.performer_path:
        s.reference_start, s.performer_frames = take.ranges["reference"][0], 15
        assert bpy.ops.golem.learn_performer() == {"FINISHED"}
    return s


@pytest.fixture
def ready(with_performer):
    """What every live test needs: a calibration, the background, the performer, the rig."""
    s = with_performer
    if s.armature is None:
        assert bpy.ops.golem.create_rig() == {"FINISHED"}
    return s


# --- calibration ---------------------------------------------------------------------------------
def points_file(take, path: Path, n=40, noise=0.0) -> Path:
    rng = np.random.default_rng(3)
    xyz = rng.uniform([-1.2, -1.2, 0.0], [1.2, 1.2, 2.0], size=(n, 3))
    pts = []
    for X in xyz:
        uv = [take.cameras[k].project(X[None])[0] + rng.normal(0, noise, 2) for k in (0, 1)]
        pts.append({"xyz": X.tolist(), "left": uv[0].tolist(), "right": uv[1].tolist()})
    path.write_text(json.dumps({"units": "m", "image_size": list(SIZE), "points": pts}))
    return path


def test_calibrate_from_points_then_load(s, take, written, videos, tmp_path):
    use_videos(s, videos)
    bpy.ops.golem.test_cameras()  # the studio's points file has no size: the cameras' is used
    s.points_path = str(written["calib_points"])  # the studio's markers, measured in images
    s.points_model = "projective"
    assert bpy.ops.golem.calibrate_points() == {"FINISHED"}
    assert s.calibration_model == "projective" and max(s.calibration_rms) < 1.0
    saved = Path(s.calibration_path)
    assert saved.parent == common.user_dir("calibrations") and saved.is_file()
    s.calibration_model = ""
    assert bpy.ops.golem.load_calibration(filepath=str(saved)) == {"FINISHED"}
    assert s.calibration_model == "projective"
    # A poor calibration is flagged.
    s.points_path = str(points_file(take, tmp_path / "noisy.json", noise=3.0))
    assert bpy.ops.golem.calibrate_points() == {"FINISHED"}
    assert max(s.calibration_rms) > 1.0 and "RMS" in s.calibration_status
    log = draw_panels(bpy.context)
    assert any(x[0] == "label" and x[1].startswith("Poor") for x in log)


def test_a_long_failure_shows_its_fix_and_flags_the_step(s):
    """A step's failure (here the Cameras step's: no camera at all) is drawn over several
    lines, its fix included (one label cut it off in the narrow sidebar), and its panel's
    header is flagged (only messages naming one camera were)."""
    from golem_addon.ui.panels import GOLEM_PT_cameras

    kept = s.source_status
    s.source_status = ("neither camera can be opened: no device answers at index 0 or 1. "
                       "Fix: plug the cameras in, close other programs using them, and press "
                       "Test Cameras again.")
    try:
        labels = [t for kind, t in draw_panels(bpy.context) if kind == "label" and t]
        ours = wrapped_run(labels, s.source_status)
        assert ours and all(len(t) <= 46 for t in ours)
        panel = types.SimpleNamespace()
        assert GOLEM_PT_cameras.state(panel, bpy.context) == "warn"
    finally:
        s.source_status = kept


def test_capture_chessboard_from_board_videos(s, tmp_path):
    from golem_addon.studio import StudioConfig
    from golem_addon.studio.calib import write_board_views
    from golem_addon.tracking.calibration import load_calibration

    config = StudioConfig(keep_labels=False)
    paths = write_board_views(config, tmp_path / "board", n_views=10)
    saved = (s.left_video, s.right_video, s.calibration_path)
    use_videos(s, [paths["left"], paths["right"]])
    s.board_columns, s.board_rows, s.board_square, s.board_views = 9, 6, 0.12, 8
    try:
        assert bpy.ops.golem.capture_board() == {"FINISHED"}
        assert s.calibration_model == "projective" and max(s.calibration_rms) < 1.0
        calib = load_calibration(s.calibration_path)
        assert calib.method["views"] == 8 and calib.method["floor_view"] == 0
        # The rig is recovered (loosely: 8 views): the cameras stand about 4 m apart.
        centres = [c.centre for c in calib.cameras]
        assert abs(np.linalg.norm(centres[0] - centres[1]) - config.baseline) < 0.12
        few = write_board_views(config, tmp_path / "few", n_views=3)
        use_videos(s, [few["left"], few["right"]])  # too few views to solve
        with pytest.raises(RuntimeError, match="found in 3 of 3 views; calibration needs"):
            bpy.ops.golem.capture_board()
    finally:
        s.left_video, s.right_video, s.calibration_path = saved
        if saved[2]:  # back to the calibration of the studio take the next tests use
            bpy.ops.golem.load_calibration(filepath=saved[2])


def test_bad_calibration_inputs_are_reported(s, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(RuntimeError, match="not a Golem calibration file"):
        bpy.ops.golem.load_calibration(filepath=str(bad))
    few = tmp_path / "few.json"
    few.write_text(json.dumps({"units": "m", "image_size": [320, 240], "points": [
        {"xyz": [0, 0, i], "left": [10, 10 + i], "right": [20, 20 + i]} for i in range(3)]}))
    s.points_path = str(few)
    with pytest.raises(RuntimeError, match="needs at least 6"):
        bpy.ops.golem.calibrate_points()
    assert "needs at least 6" in s.calibration_status


# --- performer, rig -----------------------------------------------------------------------------
def test_learn_performer_measures_height_and_colours(with_background, s, take, videos):
    use_videos(s, videos)
    s.reference_start = take.ranges["reference"][0]
    s.performer_frames = 15
    assert bpy.ops.golem.learn_performer() == {"FINISHED"}
    assert abs(s.performer_height - take.height) < 0.06
    assert Path(s.performer_path).parent == common.user_dir("performers")
    r, g, b = s.skin_colour
    assert r > g > b  # skin: warm
    r, g, b = s.shoes_colour
    assert g > r and g > b  # the studio's green shoes
    assert "height" in s.performer_status


def test_create_rig_sets_the_target(with_performer, s, take):
    assert bpy.ops.golem.create_rig() == {"FINISHED"}
    ob = s.armature
    assert ob is not None and ob.type == "ARMATURE" and len(ob.data.bones) == 18
    assert ob.get("golem_height") == pytest.approx(s.performer_height)
    # a height out of range: refused with the fix, nothing added to the scene
    measured, objects = s.performer_height, len(bpy.data.objects)
    try:
        s.performer_height = 0.3
        with pytest.raises(RuntimeError, match="0.300 m is outside 0.5-2.6 m.*Fix: learn the "
                                               "performer again"):
            bpy.ops.golem.create_rig()
        assert len(bpy.data.objects) == objects
    finally:
        s.performer_height = measured


# --- live ----------------------------------------------------------------------------------------
def live():
    from golem_addon.operators import live as live_mod

    return live_mod


def drive(session, *, until=None, timeout=30.0, on_tick=None):
    """What the modal operator's timer does, headless: tick at 100 Hz until the session is
    over (or ``until()``), then conclude it like the operator."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        going = live().safe_tick(session, bpy.context)
        if on_tick is not None:
            on_tick(session)
        if not going:
            return live().conclude(session)
        if until is not None and until():
            return None
        time.sleep(0.01)
    raise AssertionError("the live session did not end")


def bone_joints(ob) -> np.ndarray:
    from golem_addon.body.skeleton import JOINTS

    bpy.context.view_layer.update()
    return np.array([np.array(ob.matrix_world @ ob.pose.bones[j].head) for j in JOINTS])


def offline_poses(s, videos, upto: int):
    """The pipeline's poses for frames 0..upto, computed apart from the add-on."""
    from golem_addon.body.stage import BodySettings
    from golem_addon.live.process import FrameProcessor, load_models
    from golem_addon.tracking.sources import open_stereo

    models = load_models(s.background_path, s.performer_path, s.calibration_path,
                         s.performer_height)
    proc = FrameProcessor(models, BodySettings(models.height, s.min_cutoff, s.beta))
    with open_stereo(*videos) as src:
        return [proc(p).pose for p in src.frames(0, upto + 1)]


def test_live_tick_moves_the_armature_as_the_pipeline_says(ready, s, take, videos):
    # As fast as the worker goes (real-time pacing would drop frames on a busy machine):
    # the worker sees every frame, the tick the newest of them.
    use_videos(s, videos, realtime=False)
    s.show_preview = True
    assert bpy.ops.golem.live_start() == {"FINISHED"}
    session = live().active_session()
    assert session is not None and session.worker.alive
    checked = []

    def check(session):
        f = session.last_frame
        if f is not None and (not checked or checked[-1][0] != f.index):
            checked.append((f.index, bone_joints(s.armature), f.pose.joints.copy()))

    drive(session, on_tick=check)
    assert live().active_session() is None and not session.worker.alive
    st = live().STATUS
    assert st.state == "ended" and st.error == "" and "video ended" in st.message
    assert session.worker.processed == take.n_frames
    assert len(checked) > 10 and st.applied == len(checked)
    for _, bones, joints in checked:
        np.testing.assert_allclose(bones, joints, atol=2e-3)  # the pose is what was applied
    # ... and what was applied is what the pipeline computes for that frame.
    last = checked[-1][0]
    poses = offline_poses(s, videos, last)
    for index, _, joints in checked[-5:]:
        np.testing.assert_allclose(joints, poses[index].joints, atol=1e-4)
    # The performer moves in the motion: so does the armature.
    a, b = take.ranges["motion"]
    moving = [j for i, _, j in checked if a <= i < b]
    assert np.ptp(np.array(moving)[:, :, 2], axis=0).max() > 0.2  # a hand rises (wave)
    img = bpy.data.images[common.PREVIEW_IMAGE]  # the overlay of both views, side by side
    assert tuple(img.size) == (2 * s.preview_width + 4, s.preview_width * SIZE[1] // SIZE[0])
    assert st.latency_ms > 0 and live().status_lines()[0].startswith("Golem")
    lines = live().readout(2.0)  # the viewport readout (drawn with blf in the UI)
    assert [t for t, *_ in lines][::-1] == live().status_lines()
    assert lines[0][2:] == (40.0, 120.0) and lines[1][3] > lines[0][3]


def test_record_while_live_bakes_every_frame(ready, s, take, videos):
    from golem_addon.blender.bake import action_frame_range
    from golem_addon.live.journal import list_journals, read_journal

    use_videos(s, videos, realtime=False)
    s.take_name = "Live take"
    assert bpy.ops.golem.live_start() == {"FINISHED"}
    session = live().active_session()
    drive(session, until=lambda: session.worker.processed >= 30)
    assert bpy.ops.golem.record() == {"FINISHED"}  # start
    rec = session.worker.recording
    drive(session, until=lambda: rec.frames >= 45)
    assert bpy.ops.golem.record() == {"FINISHED"}  # stop: bakes
    action = bpy.data.actions[s.export_action]
    assert action.name.startswith("Live take")
    lo, hi = action_frame_range(action, s.armature)
    assert lo == 1 and hi >= 45
    journal = read_journal(rec.journal.path)
    assert journal.finished and len(journal.points) == rec.frames
    assert [p.index for p in journal.points] == list(
        range(journal.points[0].index, journal.points[0].index + rec.frames))
    assert rec.journal.path not in [j.path for j in list_journals(common.user_dir("takes"),
                                                                  unfinished_only=True)]
    assert bpy.ops.golem.live_stop() == {"FINISHED"}
    assert live().active_session() is None


def _record_live(s, videos, take_name: str, frames: int):
    """Start live on the videos, record ``frames`` frames once 10 are processed, stop the
    recording (hindsight, then the bake): the session, the recording and the poses shown
    live while it recorded."""
    use_videos(s, videos, realtime=False)
    s.take_name = take_name
    assert bpy.ops.golem.live_start() == {"FINISHED"}
    session = live().active_session()
    drive(session, until=lambda: session.worker.processed >= 10)
    assert bpy.ops.golem.record() == {"FINISHED"}
    rec = session.worker.recording
    drive(session, until=lambda: rec.frames >= frames)
    shown = list(rec.poses)
    assert bpy.ops.golem.record() == {"FINISHED"}  # stop: hindsight, then the bake
    return session, rec, shown


def test_a_live_recording_gets_hindsight_before_the_bake(ready, s, take, videos, monkeypatch):
    """Stopping a recording, the whole take is known: the hands' labels get hindsight and
    the poses are solved again from the corrected bodies before the bake (here a hindsight
    that exchanges the hands on every frame); the status says how many frames."""
    from golem_addon.body.skeleton import JOINTS
    from golem_addon.body.stage import BodyStage
    from golem_addon.tracking import hindsight
    from golem_addon.tracking.types import HANDS

    monkeypatch.setattr(hindsight, "hands_corrections", lambda traces: [3] * len(traces))
    session, rec, _ = _record_live(s, videos, "Hindsight take", 20)
    # corrected: the frames where exchanging the hands changes anything (not where both
    # are lost, as before the performer is found)
    a, b = HANDS
    n = sum(1 for r in rec.stereo if r.body.states[a] != r.body.states[b] or not np.array_equal(
        r.body.positions[a], r.body.positions[b], equal_nan=True))
    assert 0 < n <= rec.frames and session.hindsight == n
    assert f"hindsight corrected the left/right labels in {n} frames" in \
        s.recording_status
    # the baked bodies: the live ones with the hands exchanged, and their poses solved again
    assert all(np.array_equal(p.positions[[a, b]], r.body.positions[[b, a]], equal_nan=True)
               for p, r in zip(rec.points, rec.stereo, strict=True))
    stage = BodyStage(session.worker.process.body.settings)
    again = [stage(p) for p in rec.points]
    assert all(np.array_equal(p.joints, q.joints) for p, q in zip(rec.poses, again,
                                                                 strict=True))
    live_l_wrist = np.array([r.body.positions[a] for r in rec.stereo])
    l_wrist = np.array([p.joints[JOINTS.index("l_radiocarpal")] for p in rec.poses])
    assert np.nanmedian(np.linalg.norm(l_wrist - live_l_wrist, axis=-1)) > 0.3
    assert bpy.ops.golem.live_stop() == {"FINISHED"}


def test_a_failing_hindsight_never_costs_the_take(ready, s, take, videos, monkeypatch):
    """Hindsight is an improvement: if it fails, the take is baked as shown live and the
    status says hindsight was skipped, and why."""
    from golem_addon.tracking import hindsight

    def broken(traces):
        raise IndexError("a broken trace")

    monkeypatch.setattr(hindsight, "hands_corrections", broken)
    session, rec, shown = _record_live(s, videos, "Broken hindsight", 10)
    assert s.export_action == "Broken hindsight" and session.hindsight == 0
    assert s.recording_status.endswith("hindsight skipped (IndexError: a broken trace)")
    assert all(p is q for p, q in zip(rec.poses, shown, strict=True))
    assert bpy.ops.golem.live_stop() == {"FINISHED"}


def test_a_file_load_while_recording_keeps_the_take_for_recover(ready, s, videos):
    """Loading a file ends live tracking without a bake (the scene is going away): the
    take stays in its unfinished journal, the status says so and names Recover Take, and
    Recover Take rebuilds it."""
    from golem_addon.live.journal import list_journals

    use_videos(s, videos, realtime=False)
    s.take_name = "Interrupted by a load"
    assert bpy.ops.golem.live_start() == {"FINISHED"}
    session = live().active_session()
    drive(session, until=lambda: session.worker.processed >= 10)
    assert bpy.ops.golem.record() == {"FINISHED"}
    rec = session.worker.recording
    drive(session, until=lambda: rec.frames >= 10)
    live()._on_load_pre()  # what Blender calls before it loads a file
    assert live().active_session() is None
    message = live().STATUS.message
    assert message.startswith("a file was loaded") and "'Interrupted by a load' was " \
        "recording: its journal keeps it, and Recover Take (Recording panel) rebuilds it" \
        in message
    # the Tracking panel shows the whole message (wrapped: the sidebar does not wrap)
    labels = [t for kind, t in draw_panels(bpy.context) if kind == "label" and t]
    lines = wrapped_run(labels, message)
    assert lines and max(map(len, lines)) <= 46
    (info,) = [j for j in list_journals(common.user_dir("takes"), unfinished_only=True)
               if j.path == rec.journal.path]
    assert bpy.ops.golem.recover_take(filepath=str(info.path)) == {"FINISHED"}
    assert s.export_action.startswith("Interrupted by a load")
    assert f"recovered {rec.frames} frames" in s.recording_status


def start_live(cameras, factory):
    """Start live tracking on the cameras ``factory`` makes; the session."""
    cameras(factory)
    assert bpy.ops.golem.live_start() == {"FINISHED"}
    return live().active_session()


def running(session):
    """Drive the session until its cameras are open (Record needs them: the journal
    records the frame rate they deliver)."""
    from golem_addon.live.worker import WorkerState

    drive(session, until=lambda: session.worker.state == WorkerState.RUNNING)


def recording(s, videos, take: str):
    """Start live tracking on the videos and record ``take`` once they deliver; the session."""
    use_videos(s, videos, realtime=False)
    s.take_name = take
    bpy.ops.golem.live_start()
    session = live().active_session()
    running(session)
    bpy.ops.golem.record()
    return session


def test_live_ending_while_recording_bakes_the_take(ready, s, videos):
    action = drive(recording(s, videos, "To the end"))
    assert action is not None and action.name.startswith("To the end")
    assert live().STATUS.last_take == action.name


def test_renaming_the_armature_while_recording_still_bakes_the_take(ready, s, videos):
    """The rig renamed mid-recording (an animator naming the character): the session goes
    on driving it, and the take is baked onto it at the end (the session ended with "the
    armature is gone: the take was not baked")."""
    session = recording(s, videos, "Renamed")
    drive(session, until=lambda: live().STATUS.recorded >= 5)
    old = s.armature.name
    s.armature.name = "Hero"
    try:
        action = drive(session)
        assert live().STATUS.error == "" and action is not None
        assert action.name.startswith("Renamed") and s.armature.animation_data.action == action
    finally:
        s.armature.name = old


def test_every_step_that_changes_the_scene_makes_an_undo_step(addon):
    """Learning, calibrating, testing the cameras, live tracking (its bake at the end) and
    the rest of the steps that change the scene's settings or data push an undo step when
    they finish: without one, the next Ctrl+Z dropped what they did (a learned model's path,
    a baked take) along with the step before. Only opening a folder, the preview window and
    the exports (files) change nothing in the scene."""
    ops = {c.bl_idname: c.bl_options for c in bpy.types.Operator.__subclasses__()
           if getattr(c, "bl_idname", "").startswith("golem.")}
    assert len(ops) > 15 and "golem.learn_background" in ops
    no_undo = {k for k, v in ops.items() if "UNDO" not in v}
    assert no_undo == {"golem.open_user_folder", "golem.show_preview", "golem.cancel_job",
                       "golem.export_fbx", "golem.export_bvh"}, no_undo


def test_start_live_with_a_step_missing_makes_no_rig(ready, s, videos):
    """Start Live with no calibration loaded and no target: refused with the step to do,
    and no rig is made (one was created, then the start failed)."""
    use_videos(s, videos, realtime=False)
    target, calib = s.armature, s.calibration_path
    s.armature, s.calibration_path = None, ""
    before = len(bpy.data.objects)
    try:
        with pytest.raises(RuntimeError, match="no calibration"):
            bpy.ops.golem.live_start()
        assert len(bpy.data.objects) == before and s.armature is None
        assert live().active_session() is None
    finally:
        s.armature, s.calibration_path = target, calib


def test_the_steps_that_need_the_cameras_wait_for_live_tracking_to_stop(ready, s, videos):
    """While live tracking holds the cameras, the steps that open them or learn what it
    uses, and Create Rig (the session drives its own target), cannot be pressed; after
    Stop they can (all of them could: a camera step reopened the worker's devices)."""
    steps = ("test_cameras", "learn_background", "learn_performer", "capture_board",
             "create_rig")
    use_videos(s, videos, realtime=False)
    assert all(getattr(bpy.ops.golem, k).poll() for k in steps)
    bpy.ops.golem.live_start()
    try:
        assert not any(getattr(bpy.ops.golem, k).poll() for k in steps)
        assert bpy.ops.golem.process_videos.poll()  # (its own files: no conflict)
    finally:
        bpy.ops.golem.live_stop()
    assert all(getattr(bpy.ops.golem, k).poll() for k in steps)


def test_worker_stops_on_cancel(ready, s, videos):
    use_videos(s, videos, realtime=False)
    bpy.ops.golem.live_start()
    session = live().active_session()
    # What Blender does to a running modal operator on file load or window close.
    cls = live().GOLEM_OT_live_start
    op = types.SimpleNamespace(_session=session, _timer=None)
    op._remove_timer = types.MethodType(cls._remove_timer, op)
    cls.cancel(op, bpy.context)
    assert live().active_session() is None and not session.worker.alive


def test_live_modal_path_ticks_and_ends_on_esc(ready, s, videos):
    cls = live().GOLEM_OT_live_start
    use_videos(s, videos, realtime=False)
    reports = []
    op = types.SimpleNamespace(_timer=None, report=lambda kind, text: reports.append(text))
    for name in ("_start", "_remove_timer", "_report_end", "modal", "cancel"):
        setattr(op, name, types.MethodType(getattr(cls, name), op))
    op._session = op._start(bpy.context)  # what invoke does, before adding the timer
    timer = types.SimpleNamespace(type="TIMER", value="NOTHING")
    mouse = types.SimpleNamespace(type="MOUSEMOVE", value="NOTHING")
    assert op.modal(bpy.context, mouse) == {"PASS_THROUGH"}  # Blender stays usable
    while live().STATUS.applied < 3:
        assert op.modal(bpy.context, timer) == {"PASS_THROUGH"}
        time.sleep(0.01)
    esc = types.SimpleNamespace(type="ESC", value="PRESS")
    assert op.modal(bpy.context, esc) == {"FINISHED"}
    assert live().active_session() is None and not op._session.worker.alive
    assert "ESC" in reports[-1]
    # To the end of the video through timer events alone.
    op._session = op._start(bpy.context)
    while (result := op.modal(bpy.context, timer)) == {"PASS_THROUGH"}:
        time.sleep(0.01)
    assert result == {"FINISHED"} and "video ended" in reports[-1]


def test_worker_stops_on_file_load(ready, s, videos, tmp_path):
    use_videos(s, videos, realtime=False)
    saved = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))
    bpy.ops.golem.live_start()
    session = live().active_session()
    running(session)
    bpy.ops.golem.record()
    journal = session.worker.recording.journal.path
    drive(session, until=lambda: session.worker.processed > 10)
    bpy.ops.wm.open_mainfile(filepath=str(saved))
    assert live().active_session() is None and not session.worker.alive
    assert "file was loaded" in live().STATUS.message
    from golem_addon.live.journal import read_journal

    j = read_journal(journal)  # not baked (its scene is gone) but kept for Recover Take
    assert not j.finished and len(j.points) > 0
    assert bpy.ops.golem.recover_take(filepath=str(journal)) == {"FINISHED"}
    assert read_journal(journal).recovered


def test_worker_stops_on_unregister(ready, s, videos):
    use_videos(s, videos, realtime=False)
    bpy.ops.golem.live_start()
    session = live().active_session()
    golem_addon.unregister()
    try:
        assert live().active_session() is None and not session.worker.alive
        assert not [t for t in threading.enumerate() if t.name == "golem-live"]
    finally:
        golem_addon.register()


def test_registering_twice_keeps_the_add_on(addon):
    """A second register() (a script, a reload) leaves the add-on registered, not undone."""
    golem_addon.register()
    assert hasattr(bpy.types.Scene, "golem") and hasattr(bpy.ops.golem, "create_rig")
    assert bpy.context.scene.golem is not None


# --- cameras that fail -----------------------------------------------------------------------
@pytest.fixture
def cameras(ready, s, videos):
    from golem_addon.operators.sources import set_capture_factory

    s.source_kind = "CAMERAS"
    s.left_camera, s.right_camera = 0, 1
    yield lambda factory: set_capture_factory(factory)
    set_capture_factory(None)


def test_missing_camera_is_reported_with_which_and_what_to_try(ready, s, videos, cameras):
    cameras(lambda i: FileCamera(videos[i], opens=(i == 0)))
    assert bpy.ops.golem.live_start() == {"FINISHED"}  # Blender does not wait for the camera
    session = live().active_session()
    drive(session, timeout=15)
    st = live().STATUS
    assert st.state == "failed" and st.error_side == "right"
    assert st.error.startswith("right camera: camera index 1 cannot be opened") and "Fix:" in \
        st.error
    log = draw_panels(bpy.context)
    assert any(x[0] == "label" and "right camera" in x[1] for x in log)


def test_camera_that_stops_mid_take_is_reported_and_the_take_kept(ready, s, videos, cameras):
    """A camera unplugged while recording: the session fails with the camera's message,
    the take is baked all the same, and the user is told where it went: the Recording
    panel's line (it said "recording" still), the take to export, and the Tracking panel's
    message below the error (only one of them was shown)."""
    cameras(lambda i: FileCamera(videos[i], die_after=60 if i == 1 else None))
    s.take_name = "Unplugged"
    s.export_action = ""
    bpy.ops.golem.live_start()
    session = live().active_session()
    drive(session, until=lambda: session.worker.processed >= 5, timeout=15)
    bpy.ops.golem.record()
    action = drive(session, timeout=20)
    st = live().STATUS
    assert st.state == "failed" and st.error_side == "right"
    assert "stopped delivering" in st.error and "cable" in st.error
    assert action is not None and action.name.startswith("Unplugged")  # nothing lost
    assert s.recording_status.startswith(f"take baked into {action.name!r}")
    assert s.export_action == action.name
    labels = [t for kind, t in draw_panels(bpy.context) if kind == "label" and t]
    assert "stopped delivering" in " ".join(labels)
    # the Tracking panel's message, wrapped, below the error
    assert st.message.endswith(f"take baked into {action.name!r}")
    assert any(" ".join(labels[i:j]) == st.message for i in range(len(labels))
               for j in range(i + 1, len(labels) + 1))


def test_a_failed_bake_and_a_failed_camera_are_both_reported(ready, s, videos, cameras):
    """The camera dies while recording a take with no solved pose (the body stage
    switched off here): the take cannot be baked, and that message is kept beside the
    camera's (the camera's overwrote it)."""
    cameras(lambda i: FileCamera(videos[i], die_after=40 if i == 0 else None))
    s.take_name = "No pose"
    bpy.ops.golem.live_start()
    session = live().active_session()
    running(session)
    w = session.worker
    solve = w.process

    def no_pose(pair, want_overlay):
        out = solve(pair, want_overlay)
        out.pose = None
        return out

    w.process = no_pose
    n0 = w.processed
    drive(session, until=lambda: w.processed >= n0 + 3)  # (a frame in flight has passed)
    assert bpy.ops.golem.record() == {"FINISHED"}
    rec = w.recording
    assert drive(session, timeout=20) is None
    st = live().STATUS
    assert st.error.startswith("left camera: ") and "stopped delivering" in st.error
    assert "the take 'No pose' has no solved poses" in st.error
    assert s.recording_status.startswith("the take 'No pose' has no solved poses")
    rec.journal.path.unlink()  # (nothing to recover: no pose in it)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux)")
def test_a_full_disk_while_recording_keeps_the_take_in_memory(ready, s, videos):
    """The disk fills up while recording (the journal's file swapped for /dev/full, which
    refuses every write as a full disk does): tracking and recording go on, the Recording
    panel and the viewport readout say the take is in memory only, and stopping bakes
    every frame; the journal keeps the frames it had. (The worker's catch-all had ended
    tracking, left the cameras open, and the stop raised on the main thread.)"""
    from golem_addon.blender.bake import action_frame_range
    from golem_addon.live.journal import read_journal

    use_videos(s, videos, realtime=False)
    s.take_name = "Disk full"
    bpy.ops.golem.live_start()
    session = live().active_session()
    drive(session, until=lambda: session.worker.processed >= 10)
    assert bpy.ops.golem.record() == {"FINISHED"}
    rec = session.worker.recording
    drive(session, until=lambda: rec.frames >= 10)
    with session.worker._rec_lock:  # between two appends
        rec.journal.sync()
        kept = rec.journal.frames
        rec.journal._fh.close()
        rec.journal._fh = open("/dev/full", "w", encoding="utf-8")  # noqa: SIM115
    drive(session, until=lambda: rec.frames >= kept + 40)  # past the write buffer
    st = live().STATUS
    assert st.state == "running" and session.worker.alive and st.error == ""
    assert st.journal_error.startswith(f"the take journal {rec.journal.path} could not be "
                                       f"written (No space left on device) after {kept} "
                                       "frames")
    assert "MEMORY ONLY" in live().status_lines()[0]
    labels = " ".join(t for kind, t in draw_panels(bpy.context) if kind == "label" and t)
    assert "the take goes on in memory only" in labels
    assert bpy.ops.golem.record() == {"FINISHED"}  # stop: bakes every frame
    assert s.recording_status.endswith(f"its journal holds only the first {kept} frames (the "
                                       "disk refused the rest)")
    lo, hi = action_frame_range(bpy.data.actions[s.export_action], s.armature)
    assert hi - lo + 1 >= rec.frames - 2 > kept + 30
    j = read_journal(rec.journal.path)
    assert not j.finished and len(j.points) == kept
    assert bpy.ops.golem.live_stop() == {"FINISHED"}
    assert st.journal_error == "" and not session.worker.alive
    rec.journal.path.unlink()  # (the take is baked: no journal left to recover later)


def test_record_waits_for_the_cameras_to_open(ready, s, videos, cameras):
    """Record is offered once the cameras deliver: the journal records their frame rate
    (pressed while they opened, it recorded the one asked for, and the bake used theirs)."""
    import threading as th

    gate = th.Event()

    class Slow(FileCamera):
        def isOpened(self):  # noqa: N802 - OpenCV's name
            gate.wait(10)
            return super().isOpened()

    session = start_live(cameras, lambda i: Slow(videos[i]))
    try:
        assert not bpy.ops.golem.record.poll()
        gate.set()
        running(session)
        assert bpy.ops.golem.record.poll()
    finally:
        gate.set()
        assert bpy.ops.golem.live_stop() == {"FINISHED"}


def test_a_recording_that_cannot_start_leaves_no_journal(ready, s, videos):
    from golem_addon.errors import GolemError

    use_videos(s, videos, realtime=False)
    bpy.ops.golem.live_start()
    session = live().active_session()
    try:
        running(session)
        first = session.start_recording("First", bpy.context)
        takes = common.user_dir("takes")
        before = sorted(takes.iterdir())
        with pytest.raises(GolemError, match="already recording the take 'First'"):
            session.start_recording("Second", bpy.context)
        assert sorted(takes.iterdir()) == before  # no empty 'Second' journal to recover
        session.stop_recording(bake=False)
        first.unlink()
    finally:
        assert bpy.ops.golem.live_stop() == {"FINISHED"}


def test_a_stalled_camera_reads_zero_fps(ready, s, videos, cameras):
    """The worker's rate changes only when it finishes a frame: when a camera stalls (no
    frame, no error yet), the panel's rate falls to 0 after a second (it kept the last
    rate until the camera's timeout)."""
    import threading as th

    stall = th.Event()

    class Stalling(FileCamera):
        def grab(self):
            if self.grabs >= 20:
                stall.wait(10)
            return super().grab()

    session = start_live(cameras, lambda i: Stalling(videos[i]))
    try:
        drive(session, until=lambda: session.worker.processed >= 15, timeout=15)
        w = session.worker
        assert live().STATUS.fps > 0
        # tick until 1.4 s after the last frame (the source gives up after 2 s)
        last, changed = w.processed, time.monotonic()
        while time.monotonic() - changed < 1.4:
            session.tick(bpy.context)
            if w.processed != last:
                last, changed = w.processed, time.monotonic()
            time.sleep(0.02)
        assert w.fps > 0 and w.state.value == "running"  # the worker's rate is the old one
        assert live().STATUS.fps == 0.0  # the panel's is not
    finally:
        stall.set()
        assert bpy.ops.golem.live_stop() == {"FINISHED"}


def test_a_bug_while_applying_a_pose_ends_the_session(ready, s, videos, monkeypatch):
    """An error that is not Golem's own in the tick (a bug) ends the session with a
    message: it escaped the tick, leaving the worker and the cameras running with
    nothing applying their poses."""
    use_videos(s, videos, realtime=False)
    bpy.ops.golem.live_start()
    session = live().active_session()
    drive(session, until=lambda: live().STATUS.applied >= 2)

    def broken(pose):
        raise ValueError("a bone went missing")

    monkeypatch.setattr(session.mapper, "apply", broken)
    drive(session)
    st = live().STATUS
    assert st.error.startswith("internal error applying the pose: ValueError('a bone went "
                               "missing')") and "Fix: start again" in st.error
    assert live().active_session() is None and not session.worker.alive


def test_armature_deleted_mid_session_ends_it_with_a_message(ready, s, videos):
    use_videos(s, videos, realtime=False)
    bpy.ops.golem.live_start()
    session = live().active_session()
    drive(session, until=lambda: live().STATUS.applied >= 3)
    bpy.data.objects.remove(s.armature)
    drive(session)
    st = live().STATUS
    assert "no longer exists" in st.error and not session.worker.alive
    # Start with no target: the rig is created from the asset (and kept for what follows).
    assert s.armature is None
    assert bpy.ops.golem.live_start() == {"FINISHED"}
    assert s.armature is not None and len(s.armature.data.bones) == 18
    assert bpy.ops.golem.live_stop() == {"FINISHED"}


# --- offline -------------------------------------------------------------------------------------
def test_process_videos_into_a_take(ready, s, take, videos):
    from golem_addon.blender.bake import action_frame_range

    s.offline_left, s.offline_right = (str(p) for p in videos)
    s.offline_background = "{}:{}".format(*take.ranges["background"])
    s.offline_reference = "{}:{}".format(*take.ranges["reference"])
    s.take_name = "Offline"
    assert bpy.ops.golem.process_videos() == {"FINISHED"}
    action = bpy.data.actions[s.export_action]
    first = take.ranges["reference"][1]
    assert action_frame_range(action, s.armature) == (1.0, float(take.n_frames - first))
    assert f"processed {take.n_frames - first} frames" in s.recording_status
    s.offline_reference = "200:300"
    with pytest.raises(RuntimeError, match="not valid"):
        bpy.ops.golem.process_videos()
    s.offline_background = ""
    with pytest.raises(RuntimeError, match="only one of the two frame ranges"):
        bpy.ops.golem.process_videos()
    # No ranges: the models learned in the panel, every frame of the videos.
    s.offline_reference = ""
    s.take_name = "Offline, learned models"
    assert bpy.ops.golem.process_videos() == {"FINISHED"}
    action = bpy.data.actions[s.export_action]
    assert action_frame_range(action, s.armature) == (1.0, float(take.n_frames))


def test_process_videos_gives_the_hands_hindsight(ready, s, take, videos, monkeypatch):
    """Process Videos knows the whole take before it bakes: its bodies go through hindsight
    (``pipeline.finish_take``, as in ``golem track``) and the status says how many frames
    it corrected (here a hindsight that exchanges the hands on every frame)."""
    from golem_addon.tracking import hindsight

    monkeypatch.setattr(hindsight, "hands_corrections", lambda traces: [3] * len(traces))
    s.offline_left, s.offline_right = (str(p) for p in videos)
    s.offline_background = "{}:{}".format(*take.ranges["background"])
    s.offline_reference = "{}:{}".format(*take.ranges["reference"])
    s.take_name = "Offline, hindsight"
    assert bpy.ops.golem.process_videos() == {"FINISHED"}
    n = take.n_frames - take.ranges["reference"][1]
    assert f"hindsight corrected the left/right labels in {n} frames" in \
        s.recording_status


def test_process_videos_says_when_the_light_changed(ready, s, take, tmp_path):
    """The take's lights turn up by 30 % five frames after the reference pose: the take is
    baked, and the status line names each camera's frames that no longer matched the
    background, with the fix."""
    import dataclasses

    from golem_addon.studio.take import write_take

    first = take.ranges["reference"][1] + 5
    gain = np.where(np.arange(take.n_frames) >= first, 1.3, 1.0)[:, None, None, None]
    lit = {side: np.clip(getattr(take, side) * gain, 0, 255).astype(np.uint8)
           for side in ("left", "right")}
    paths = write_take(dataclasses.replace(take, **lit), tmp_path)
    s.offline_left, s.offline_right = str(paths["left"]), str(paths["right"])
    s.offline_background = "{}:{}".format(*take.ranges["background"])
    s.offline_reference = "{}:{}".format(*take.ranges["reference"])
    s.take_name = "Offline, light"
    assert bpy.ops.golem.process_videos() == {"FINISHED"}
    for side in ("left", "right"):
        assert (f"{side} camera: frames {first} to the end: the scene did not match the "
                "learned background") in s.recording_status
    assert "learn the background again" in s.recording_status


def test_process_videos_says_how_the_input_was_read(ready, s, take, tmp_path):
    """Image sequences with one image lost on the right (after the reference pose): the take
    is baked, and the status line says which number is missing and which left image was
    left out, in full, as golem track does."""
    import cv2

    lost = take.ranges["reference"][1] + 3
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
        for i, img in enumerate(getattr(take, side)):
            if not (side == "right" and i == lost):
                cv2.imwrite(str(tmp_path / side / f"{i:04d}.png"), img)
    s.offline_left, s.offline_right = str(tmp_path / "left"), str(tmp_path / "right")
    s.offline_background = "{}:{}".format(*take.ranges["background"])
    s.offline_reference = "{}:{}".format(*take.ranges["reference"])
    s.take_name = "Offline, lost image"
    assert bpy.ops.golem.process_videos() == {"FINISHED"}
    assert (f"right image sequence: 1 frame missing before pair {lost} (number {lost}); the "
            f"left sequence's image {lost} is left out") in s.recording_status


# --- rig, recover, export ------------------------------------------------------------------------
def journal_of_truth(take, folder: Path, name="Truth take", torn=False) -> Path:
    """A journal holding the take's true part positions (an interrupted recording)."""
    from golem_addon.live.journal import JournalWriter, journal_path
    from golem_addon.tracking.types import BodyPoints

    a, b = take.ranges["motion"]
    path = journal_path(folder, name)
    w = JournalWriter(path, name, height=take.height, fps=take.fps,
                      smoothing={"min_cutoff": 1.0, "beta": 2.0})
    for i in range(a, b):
        w.append(BodyPoints(index=i, timestamp=i / take.fps, positions=take.truth.parts[i],
                            states=np.zeros(5, dtype=np.int8)))
    w.sync()  # never closed: the recording was interrupted
    if torn:
        with open(path, "a") as fh:
            fh.write('{"i": 999, "t": 3')
    return path


def test_recover_take_rebuilds_the_take(ready, s, take):
    from golem_addon.blender.bake import action_frame_range
    from golem_addon.body.stage import BodySettings, solve_points
    from golem_addon.live.journal import list_journals

    path = journal_of_truth(take, common.user_dir("takes"), torn=True)
    assert [j.path for j in list_journals(common.user_dir("takes"), unfinished_only=True)] \
        == [path]
    assert bpy.ops.golem.recover_take() == {"FINISHED"}  # the newest interrupted journal
    action = bpy.data.actions[s.export_action]
    a, b = take.ranges["motion"]
    assert action_frame_range(action, s.armature) == (1.0, float(b - a))
    assert f"recovered {b - a} frames" in s.recording_status and "damaged" in s.recording_status
    assert list_journals(common.user_dir("takes"), unfinished_only=True) == []
    # The baked take is the solved poses: compare the armature's joints at a frame.
    from golem_addon.tracking.types import BodyPoints

    pts = [BodyPoints(index=i, timestamp=i / take.fps, positions=take.truth.parts[i],
                      states=np.zeros(5, dtype=np.int8)) for i in range(a, b)]
    poses = solve_points(pts, BodySettings(height=take.height))
    k = (b - a) // 2
    bpy.context.scene.frame_set(1 + k)
    ob = s.armature
    head = np.array(ob.matrix_world @ ob.pose.bones["skullbase"].head)
    root = np.array(ob.matrix_world @ ob.pose.bones["humanoid_root"].head)
    from golem_addon.body.skeleton import JOINT_INDEX

    np.testing.assert_allclose(root, poses[k].joints[0], atol=2e-3)
    assert np.linalg.norm(head - poses[k].joints[JOINT_INDEX["skullbase"]]) < 0.05
    with pytest.raises(RuntimeError, match="no interrupted recording"):
        bpy.ops.golem.recover_take()


def test_export_fbx_and_bvh(ready, s, take, tmp_path):
    if not s.export_action:
        journal_of_truth(take, common.user_dir("takes"), name="For export")
        bpy.ops.golem.recover_take()
    fbx, bvh = tmp_path / "take.fbx", tmp_path / "take.bvh"
    assert bpy.ops.golem.export_fbx(filepath=str(fbx)) == {"FINISHED"}
    assert fbx.stat().st_size > 10_000 and s.export_status.startswith("wrote take.fbx")
    assert bpy.ops.golem.export_bvh(filepath=str(bvh)) == {"FINISHED"}
    text = bvh.read_text()
    assert "ROOT humanoid_root" in text and "JOINT l_radiocarpal" in text
    frames = int(text.split("Frames:")[1].split()[0])
    a, b = take.ranges["motion"]
    assert frames == b - a
    # a Blender-relative path ("//") is relative to the saved .blend file's folder
    saved = tmp_path / "saved"
    saved.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(saved / "scene.blend"))
    assert bpy.ops.golem.export_bvh(filepath="//relative.bvh") == {"FINISHED"}
    assert (saved / "relative.bvh").is_file()
    s.export_action = "no such take"
    with pytest.raises(RuntimeError, match="no take 'no such take'"):
        bpy.ops.golem.export_fbx(filepath=str(fbx))


def test_open_user_folder_show_preview_and_cancel_without_job(s, videos):
    use_videos(s, videos)
    bpy.ops.golem.test_cameras()  # makes the preview image
    assert bpy.ops.golem.open_user_folder() == {"FINISHED"}
    assert bpy.ops.golem.cancel_job(step="background") == {"CANCELLED"}
    assert bpy.data.images.get(common.PREVIEW_IMAGE) is not None
    assert bpy.ops.golem.show_preview() == {"CANCELLED"}  # headless: no Image Editor to use


def test_running_job_shows_progress_and_cancels(s):
    from golem_addon.live.jobs import Job
    from golem_addon.operators import jobop

    def slow(ctl):
        ctl.progress(0.4, "empty scene: frame 8 of 20")
        ctl.sleep(30)

    job = Job(slow, name="golem-background").start()
    jobop.JOBS["background"] = job  # what the modal operator does in the UI
    try:
        time.sleep(0.1)
        log = draw_panels(bpy.context)
        assert ("progress", "empty scene: frame 8 of 20") in log
        assert ("operator", "golem.learn_background") not in log  # replaced by the bar
        assert bpy.ops.golem.cancel_job(step="background") == {"FINISHED"}
        assert job.join(2) and job.cancelled
    finally:
        jobop.JOBS.pop("background", None)


def modal_job_operator(cls, reports):
    """A stand-in ``self`` for a JobOperator's modal path (Blender creates operator
    instances only in its event loop, which headless Blender does not have)."""
    op = types.SimpleNamespace(step=cls.step, status_prop=cls.status_prop,
                               bl_label=cls.bl_label, _timer=None,
                               report=lambda kind, text: reports.append((kind, text)))
    for name in ("_make", "make_job", "finish", "_status", "_conclude", "_conclude_here",
                 "_cleanup", "modal", "cancel"):
        setattr(op, name, types.MethodType(getattr(cls, name), op))
    return op


def test_a_job_finishing_after_a_scene_switch_lands_in_its_own_scene(ready, s, videos):
    """Learn Background pressed in the scene, the window switched to another scene while it
    ran: its result, status and report go to the scene it was started in (they went to
    whichever scene was active when it finished)."""
    from golem_addon.live.jobs import Job
    from golem_addon.operators import jobop
    from golem_addon.operators.background import GOLEM_OT_learn_background as cls

    use_videos(s, videos, realtime=False)
    here, other = bpy.context.scene, bpy.data.scenes.new("Another scene")
    kept = s.background_path, s.background_frames, s.background_start
    try:
        s.background_path, s.background_frames, s.background_start = "", 10, 0
        reports = []
        op = modal_job_operator(cls, reports)
        job = Job(op._make(bpy.context), name="golem-background").start()
        jobop.JOBS[cls.step] = op._job = job
        assert job.join(60)
        with bpy.context.temp_override(scene=other):  # what the window shows now
            result = op.modal(bpy.context, types.SimpleNamespace(type="TIMER", value="NOTHING"))
        assert result == {"FINISHED"}, reports
        assert here.golem.background_path and other.golem.background_path == ""
        assert here.golem.background_status and not other.golem.background_status
    finally:
        bpy.data.scenes.remove(other)
        path = s.background_path
        s.background_path, s.background_frames, s.background_start = kept
        s.background_path = path or kept[0]


def test_job_operator_modal_path_in_a_thread(ready, s, videos):
    from golem_addon.live.jobs import Job
    from golem_addon.operators import jobop
    from golem_addon.operators.background import GOLEM_OT_learn_background as cls

    use_videos(s, videos)
    s.background_frames = 20
    timer = types.SimpleNamespace(type="TIMER", value="NOTHING")
    reports = []
    op = modal_job_operator(cls, reports)
    job = Job(op._make(bpy.context), name="golem-background").start()  # what invoke does
    jobop.JOBS[cls.step] = op._job = job
    assert cls.poll(bpy.context) is False  # one job per step
    t0 = time.monotonic()
    while (result := op.modal(bpy.context, timer)) == {"PASS_THROUGH"}:
        assert time.monotonic() - t0 < 60
        time.sleep(0.05)
    assert result == {"FINISHED"} and "learned from 20 frames" in s.background_status
    assert cls.step not in jobop.JOBS and reports[-1][0] == {"INFO"}
    # ESC cancels; the next timer event concludes.
    job = Job(op._make(bpy.context), name="golem-background").start()
    jobop.JOBS[cls.step] = op._job = job
    assert op.modal(bpy.context, types.SimpleNamespace(type="ESC", value="PRESS")) \
        == {"RUNNING_MODAL"}
    while (result := op.modal(bpy.context, timer)) == {"PASS_THROUGH"}:
        time.sleep(0.05)
    assert result == {"CANCELLED"} and s.background_status == "cancelled"
    # Blender's cancel (file load): the job is stopped and forgotten.
    job = Job(op._make(bpy.context), name="golem-background").start()
    jobop.JOBS[cls.step] = op._job = job
    op.cancel(bpy.context)
    assert job.join(2) and cls.step not in jobop.JOBS


def test_threads_are_ours_only_while_needed():
    time.sleep(0.1)
    assert not [t.name for t in threading.enumerate() if t.name.startswith("golem-live")]


def test_recover_take_leaves_the_take_being_recorded_alone(ready, s, videos):
    """The take being recorded has an unfinished journal, like an interrupted one: Recover
    Take neither lists nor accepts it (recovering it baked a partial copy and wrote an end
    record the recorder then overwrote)."""
    from golem_addon.operators.recover import _journal_items

    use_videos(s, videos, realtime=False)
    s.take_name = "Still recording"
    bpy.ops.golem.live_start()
    session = live().active_session()
    try:
        running(session)
        assert bpy.ops.golem.record() == {"FINISHED"}
        path = session.worker.recording.journal.path
        assert str(path) not in [item[0] for item in _journal_items(None, bpy.context)]
        with pytest.raises(RuntimeError, match=f"{path.name} is the take being recorded now"):
            bpy.ops.golem.recover_take(filepath=str(path))
        session.stop_recording(bake=False)
        path.unlink()
    finally:
        assert bpy.ops.golem.live_stop() == {"FINISHED"}


def test_disabling_the_add_on_during_a_job_stops_it_and_its_timer(ready, s):
    """Blender frees a running modal operator with its class, without its cancel: the job
    and its window timer are stopped first (the timer kept firing, the progress cursor
    stuck)."""
    from golem_addon.live.jobs import Job
    from golem_addon.operators import jobop

    def endless(ctl):
        while True:
            ctl.check()
            time.sleep(0.01)

    wm = bpy.context.window_manager
    timer = wm.event_timer_add(0.1)  # what a modal job's invoke adds
    jobop.TIMERS.append((wm, timer))
    job = jobop.JOBS["offline"] = Job(endless, name="golem-offline").start()
    golem_addon.unregister()
    try:
        assert job.join(2) and job.cancelled
        assert jobop.JOBS == {} and jobop.TIMERS == []
    finally:
        golem_addon.register()


def test_a_cancel_after_the_jobs_last_check_still_cancels(ready, s):
    """ESC pressed while the job's last, unchecked step ran: its result is not used (it
    was baked as if nothing had been asked)."""
    from golem_addon.live.jobs import Job
    from golem_addon.operators.background import GOLEM_OT_learn_background as cls

    reports = []
    op = modal_job_operator(cls, reports)
    job = Job(lambda ctl: "done", name="golem-background").start()
    assert job.join(2) and job.error is None and not job.cancelled
    job.ctl.cancel()  # too late for the job to see it
    assert op._conclude(bpy.context, job) == {"CANCELLED"}
    assert s.background_status == "cancelled"


def test_process_videos_checks_the_armature_before_processing(ready, s, videos,
                                                             monkeypatch):
    """A target armature without the H-Anim bones is refused before the videos are
    processed (it was refused at the bake, after all the processing)."""
    from golem_addon.operators import jobop, offline

    made = []
    monkeypatch.setattr(offline, "offline_job", lambda *a, **k: made.append(a))

    data = bpy.data.armatures.new("Plain")
    plain = bpy.data.objects.new("Plain rig", data)
    bpy.context.scene.collection.objects.link(plain)
    rig = s.armature
    s.armature = plain
    s.offline_left, s.offline_right = (str(p) for p in videos)
    try:
        with pytest.raises(RuntimeError, match="H-Anim"):
            bpy.ops.golem.process_videos()
        assert made == [] and "offline" not in jobop.JOBS  # refused before any job
        assert "H-Anim" in s.recording_status
    finally:
        s.armature = rig
        bpy.data.objects.remove(plain)


def test_a_recovered_journal_that_cannot_be_marked_is_a_warning(ready, s, take,
                                                               monkeypatch):
    from golem_addon.operators import recover

    path = journal_of_truth(take, common.user_dir("takes"), name="Unmarked")

    def full(*_args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(recover, "mark_recovered", full)
    assert bpy.ops.golem.recover_take(filepath=str(path)) == {"FINISHED"}
    assert s.export_action.startswith("Unmarked")
    path.unlink()


def test_process_videos_cancels_while_it_learns(ready, s, videos, monkeypatch):
    """Learning the models (seconds on a real take) checks for a cancel on every frame it
    reads: cancelled on the first frame of the empty-scene range, the job reads no other
    (it read all 50 frames of both ranges and learned both models first: ESC took effect
    4.6 s later on this take)."""
    from golem_addon.live.jobs import Job
    from golem_addon.live.steps import offline_job
    from golem_addon.tracking import sources

    read, job = [], {}
    open_stereo = sources.open_stereo

    class Counting:  # the job's source, counting what is read and cancelling at once
        def __init__(self, src):
            self.src = src

        def __enter__(self):
            self.src.__enter__()
            return self

        def __exit__(self, *exc):
            return self.src.__exit__(*exc)

        def __getattr__(self, name):
            return getattr(self.src, name)

        def frames(self, *args):
            for pair in self.src.frames(*args):
                read.append(pair.index)
                if len(read) == 1:
                    job["job"].ctl.cancel()
                yield pair

    monkeypatch.setattr(sources, "open_stereo", lambda *a, **k: Counting(open_stereo(*a, **k)))
    fn = offline_job(str(videos[0]), str(videos[1]), bpy.path.abspath(s.calibration_path),
                     background_range="0:20", reference_range="20:50")
    job["job"] = Job(fn, name="golem-offline")
    assert job["job"].start().join(30) and job["job"].cancelled
    assert read == [0]
