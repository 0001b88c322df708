"""Live puppeteering: the modal timer operator, its session, recording and the status readout.

Threads: capture and vision run in ``golem_addon.live.worker.LiveWorker`` (never bpy). The
main thread only runs ``LiveSession.tick``: take the newest ``LiveFrame`` (stale ones were
dropped by the hand-over), apply its pose with ``PoseMapper.apply`` (the one place that
writes pose bones), update ``STATUS`` (the panel's and the viewport readout's figures) and,
a few times per second, copy the preview pixels (made in the worker) into the image
"Golem Preview". ``tick`` is a plain method: in the UI the modal operator's timer calls it,
headless (no event loop) tests and benchmarks call it directly.

Ending: ESC or *Stop* (``GOLEM_OT_live_stop``), the end of a video source, a camera failure
(``STATUS.error`` says which camera and what to try, from the ``SourceError``), a file load
(a ``load_pre`` handler; Blender also calls the modal operator's ``cancel``) and unregister
all go through ``end_session``, which stops and joins the worker. A recording in progress
is baked into its take on *Stop*, at the end of a video and on a camera failure; on a file
load or unregister the data it would be baked into is going away, so its journal is left
open and *Recover Take* rebuilds it.

Names, not references: the session keeps the armature's *name* (``PoseMapper`` resolves it
on each apply) because undo and file loads invalidate Python references to Blender data.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import bpy
from bpy.app.handlers import persistent

from ..errors import GolemError, TakeError
from ..live.journal import JournalWriter, journal_path
from ..live.timeline import take_frames
from ..live.worker import LiveWorker, Recording, WorkerState
from ..tracking.hindsight import summary
from ..tracking.types import N_PARTS, PARTS, PartState
from . import jobop
from .common import PREVIEW_IMAGE, armature_of, fail, settings, tag_redraw, user_dir, write_image

TIMER_INTERVAL = 1.0 / 100.0  # s: the tick's period (latency adds at most this)
REDRAW_INTERVAL = 0.2  # s: panel and readout refresh
STALLED_AFTER = 1.0  # s without a frame after which the panel's rate reads 0
STOP_WAIT = 1.0  # s: how long Stop waits for the worker; a camera stuck in a driver call
# is left to its daemon thread (it closes the source itself) rather than freezing Blender


@dataclass
class LiveStatus:
    """Figures of the live session for the panel and the viewport readout (main thread)."""

    state: str = "idle"  # idle, starting, running, ended, failed, stopped
    message: str = ""  # one line: what happened last
    error: str = ""  # the failure and its fix (names the camera), kept after the end
    error_side: str = ""  # "left", "right" or "" when both or neither
    source: str = ""  # the source's own description (resolution and fps got)
    event: str = ""  # the source's last non-fatal event (dropped frames, skew)
    fps: float = 0.0  # tracking frames per second
    latency_ms: float = 0.0  # capture to applied pose, smoothed
    process_ms: float = 0.0  # vision time per frame in the worker
    tick_ms: float = 0.0  # main-thread cost of the last tick that applied a pose
    applied: int = 0  # poses applied this session
    dropped: int = 0  # results the main thread never saw (newer ones replaced them)
    part_states: list[str] = field(default_factory=lambda: ["lost"] * N_PARTS)
    recording: str = ""  # take being recorded
    recorded: int = 0  # frames in the recording so far
    journal_error: str = ""  # the recording's journal failed (disk full): memory only
    last_take: str = ""  # action of the last baked take

    def reset(self) -> None:
        self.__init__()


STATUS = LiveStatus()
_STATE_LABELS = [s.label for s in PartState]


class LiveSession:
    """One live run: the worker, the target armature's name and the per-tick work."""

    def __init__(self, worker: LiveWorker, armature_name: str, *, fps: float = 30.0,
                 preview: bool = True, take_meta: dict | None = None):
        from ..blender.posemap import PoseMapper

        ob = bpy.data.objects.get(armature_name)
        self.mapper = PoseMapper(ob)  # validates the bones now, raises TakeError
        self.worker = worker
        self.armature_name = armature_name
        self.fps = float(fps)
        self.preview = bool(preview)
        self.take_meta = dict(take_meta or {})
        self.ended = False
        self.end_reason = ""
        self._last_redraw = 0.0
        self._latency = None
        self._last_seen = None  # when the tick last got a frame (the worker's clock)
        self.last_frame = None  # the LiveFrame whose pose was applied last
        self.hindsight = 0  # frames of the last take whose labels hindsight corrected
        self.hindsight_note = ""  # why the last take got none, when hindsight failed
        self.journal_note = ""  # the last take's journal failed (a full disk)

    # --- the per-tick work (main thread) ----------------------------------------------------
    def tick(self, context=None) -> bool:
        """Apply the newest pose and refresh the figures; False when the session is over."""
        w = self.worker
        frame = w.frames.take()
        now = w.clock()
        if frame is not None:
            self._last_seen = now
            if frame.pose is not None and self.mapper.apply(frame.pose) is not False:
                STATUS.applied += 1
                self.last_frame = frame
            lat = (w.clock() - frame.t_captured) * 1e3
            self._latency = lat if self._latency is None else 0.8 * self._latency + 0.2 * lat
            STATUS.latency_ms = self._latency
            states = frame.states
            STATUS.part_states = [_STATE_LABELS[int(s)] for s in states]
            STATUS.tick_ms = (w.clock() - now) * 1e3
        STATUS.state = w.state.value
        # (the worker's rate changes only when a frame is done: a stalled camera shows 0)
        stalled = self._last_seen is not None and now - self._last_seen > STALLED_AFTER
        STATUS.fps = 0.0 if stalled else w.fps
        STATUS.process_ms = w.process_ms
        STATUS.dropped = w.frames.dropped
        rec = w.recording
        STATUS.recorded = rec.frames if rec is not None else 0
        broken = rec.journal.broken if rec is not None and rec.journal is not None else None
        if broken is not None and not STATUS.journal_error:
            STATUS.journal_error = str(broken)
            print(f"Golem: {broken}")
        if self.preview:
            p = w.previews.take()
            if p is not None:
                write_image(PREVIEW_IMAGE, p.width, p.height, p.pixels)
        if now - self._last_redraw >= REDRAW_INTERVAL:
            self._last_redraw = now
            STATUS.source = w.source_info
            STATUS.event = w.last_event
            tag_redraw(context)
        return not w.finished

    # --- recording -----------------------------------------------------------------------------
    @property
    def body_settings(self):
        """The ``BodySettings`` of the worker's body stage (None without one)."""
        return getattr(getattr(self.worker.process, "body", None), "settings", None)

    @property
    def take_fps(self) -> float:
        """The take's frame rate: what the source delivers (else what was asked for)."""
        return self.worker.source_fps or self.fps

    def start_recording(self, take: str, context) -> Path:
        # The journal records the body settings the worker really uses, so that Recover
        # Take solves the same poses.
        body = self.body_settings
        extra = body.header() if body is not None else {
            "height": settings(context).performer_height or None}
        path = journal_path(user_dir("takes"), take)
        journal = JournalWriter(path, take, fps=self.take_fps, armature=self.armature_name,
                                meta=self.take_meta, **extra)
        try:
            self.worker.start_recording(take, journal)
        except GolemError:
            journal.close(finished=False)  # nothing recorded: no empty take to recover
            path.unlink(missing_ok=True)
            raise
        STATUS.recording = take
        STATUS.recorded = 0
        return path

    def stop_recording(self, *, bake: bool = True):
        """Detach the recording and bake it; the action (None when nothing was baked)."""
        rec = self.worker.stop_recording()
        STATUS.recording = ""
        STATUS.journal_error = ""
        self.journal_note = ""
        if rec is None:
            return None
        if rec.journal is not None and rec.journal.broken is not None:
            self.journal_note = (f"; its journal holds only the first {rec.journal.synced} "
                                 "frames (the disk refused the rest)")
        if not bake:
            if rec.journal is not None:
                rec.journal.close(finished=False)  # left for Recover Take
            return None
        # the take known whole: hindsight on its labels, the corrected stretches' poses
        # solved again as the worker solves them (a worker without a body stage gives none
        # to solve with)
        self.hindsight, self.hindsight_note = 0, ""
        body = self.body_settings
        if body is not None:
            from ..body.stage import BodyStage

            try:
                self.hindsight = rec.hindsight(lambda: BodyStage(body))
            except Exception as err:  # noqa: BLE001 (an improvement, never a lost take)
                # the recording is untouched (hindsight replaces its lists at the end):
                # bake what was shown live, and say so
                self.hindsight_note = f"; hindsight skipped ({type(err).__name__}: {err})"
                print(f"Golem: {rec.take!r} baked without hindsight: {err!r}")
        try:  # (the armature renamed since: the mapper finds it and follows its name)
            self.armature_name = self.mapper.object.name
        except GolemError:
            pass  # (gone: bake_recording says so and keeps the journal)
        return bake_recording(rec, self.armature_name, self.take_fps)


def bake_recording(rec: Recording, armature_name: str, fps: float):
    """Bake a recording's poses into an action named after its take; closes its journal."""
    from ..blender.bake import bake_poses

    poses = take_frames(rec.poses, [p.timestamp for p in rec.points], fps)
    if not poses:
        if rec.journal is not None:
            rec.journal.close(finished=True)
        raise TakeError(f"the take {rec.take!r} has no solved poses (the performer was not "
                        "tracked while recording).",
                        "Check the Tracking panel's part states before recording.")
    ob = bpy.data.objects.get(armature_name)
    if ob is None:
        if rec.journal is not None:
            rec.journal.close(finished=False)
        raise TakeError(f"the armature {armature_name!r} is gone: the take {rec.take!r} was "
                        "not baked.", "Use Recover Take with a target armature.")
    try:
        action = bake_poses(ob, poses, rec.take, fps)
    except GolemError:
        if rec.journal is not None:
            rec.journal.close(finished=False)
        raise
    if rec.journal is not None:
        rec.journal.close(finished=True)
    STATUS.last_take = action.name
    return action


# --- the single active session ------------------------------------------------------------------
_session: LiveSession | None = None


def active_session() -> LiveSession | None:
    return _session


def start_session(context, worker_factory, *, fps: float = 30.0) -> LiveSession:
    """Create the session for the scene's armature and start its worker."""
    global _session
    if _session is not None:
        raise GolemError("live tracking is already running.", "Stop it first.")
    ob = armature_of(context)
    if ob is None:
        raise TakeError("no target armature.", "Pick one in the Tracking panel, or press "
                        "Create Rig.")
    s = settings(context)
    worker = worker_factory()
    session = LiveSession(worker, ob.name, fps=fps, preview=s.show_preview)
    STATUS.reset()
    STATUS.state = "starting"
    STATUS.message = "opening the cameras ..."
    worker.start()
    _session = session
    _add_draw_handler()
    return session


def end_session(reason: str, *, bake: bool = True) -> tuple[LiveSession | None, object]:
    """Stop the active session (worker joined); bake a recording when ``bake``.

    Returns the session and the baked action (or None). Never raises: a failure to bake is
    reported in ``STATUS.error`` (the journal stays recoverable).
    """
    global _session
    session, _session = _session, None
    _remove_draw_handler()
    if session is None:
        return None, None
    session.ended = True
    session.end_reason = reason
    w = session.worker
    joined = w.stop(timeout=STOP_WAIT)
    action = kept = bake_error = None
    if w.recording is not None:
        rec = w.recording
        try:
            action = session.stop_recording(bake=bake)
        except GolemError as err:
            bake_error = str(err)
        except Exception as exc:  # noqa: BLE001 (a bug: the journal still holds the take)
            import traceback

            traceback.print_exc()
            if rec.journal is not None:
                rec.journal.close(finished=False)
            bake_error = (f"internal error while baking the take {rec.take!r}: {exc!r}. "
                          "Fix: use Recover Take (its journal keeps it); please report this "
                          "with the console output.")
        if not bake and rec.journal is not None:
            kept = rec.take
        if bake:
            _take_status(rec.take, action, bake_error, session)
    STATUS.state = w.state.value if w.finished else "stopped"
    # both failures, when both happened: the worker's (why tracking stopped) and the bake's
    # (what became of the take)
    errors = [str(w.error)] if w.error is not None else []
    errors += [bake_error] if bake_error else []
    if errors:
        STATUS.error = " ".join(errors)
        STATUS.error_side = (w.error.side or "") if w.error is not None else ""
    STATUS.message = reason + ("" if joined else " (the camera thread is still closing)")
    if action is not None:
        STATUS.message += f"; take baked into {action.name!r}"
    if kept is not None:
        STATUS.message += (f"; the take {kept!r} was recording: its journal keeps it, and "
                           "Recover Take (Recording panel) rebuilds it")
    STATUS.fps = 0.0
    tag_redraw()
    return session, action


def _take_status(take: str, action, error: str | None, session: LiveSession) -> None:
    """The Recording panel's line (and the take to export) for a recording that stopped:
    with Record, or with the session (Stop, ESC, the video's end, a failed camera)."""
    try:
        s = settings(bpy.context)
    except (AttributeError, ReferenceError):  # no scene (the file is closing)
        return
    if action is not None:
        s.recording_status = (f"take baked into {action.name!r}" + summary(session.hindsight)
                              + session.hindsight_note + session.journal_note)
        s.export_action = action.name
    else:
        s.recording_status = error or f"the take {take!r} was not baked"


# --- the viewport readout ------------------------------------------------------------------------
_draw_handle = None


def status_lines() -> list[str]:
    """The readout's lines (also used by tests and the panel)."""
    s = STATUS
    head = f"Golem  {s.state.upper()}"
    if s.state == "running":
        head += f"   {s.fps:4.1f} fps   {s.latency_ms:3.0f} ms"
    if s.recording:
        head += f"   REC {s.recording} ({s.recorded})"
        if s.journal_error:
            head += " MEMORY ONLY"
    parts = "  ".join(f"{name} {st[0].upper()}" for name, st in zip(PARTS, s.part_states,
                                                                      strict=True))
    lines = [head, parts]
    if s.error:
        lines.append(s.error)
    elif s.event:
        lines.append(s.event)
    return lines


def readout(ui_scale: float = 1.0) -> list[tuple[str, tuple, float, float]]:
    """The viewport readout as (text, RGBA colour, x, y) lines, bottom-left of the view."""
    out = []
    y = 60 * ui_scale
    for i, line in enumerate(reversed(status_lines())):
        colour = (1.0, 0.45, 0.35, 1.0) if (i == 0 and STATUS.error) else (1.0, 1.0, 1.0, 0.9)
        out.append((line[:120], colour, 20 * ui_scale, y))
        y += 18 * ui_scale
    return out


def _draw_status() -> None:
    import blf  # draws with the GPU: only ever called by the 3D View (never headless)

    font = 0
    ui = bpy.context.preferences.system.ui_scale
    blf.size(font, 13 * ui)
    for text, colour, x, y in readout(ui):
        blf.color(font, *colour)
        blf.position(font, x, y, 0)
        blf.draw(font, text)


def _add_draw_handler() -> None:
    global _draw_handle
    if bpy.app.background or _draw_handle is not None:
        return  # no viewport (and no GPU for blf) in headless Blender
    _draw_handle = bpy.types.SpaceView3D.draw_handler_add(_draw_status, (), "WINDOW",
                                                          "POST_PIXEL")


def _remove_draw_handler() -> None:
    global _draw_handle
    if _draw_handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_draw_handle, "WINDOW")
        _draw_handle = None


# --- operators -----------------------------------------------------------------------------------
def _worker_factory(context):
    """The live worker for the scene's settings (models loaded now, on the main thread)."""
    from .pipeline import live_worker

    return live_worker(context)


def safe_tick(session: LiveSession, context) -> bool:
    """``session.tick``, with a user-fixable failure (an armature deleted mid-session, a
    bad pose) ending the session with its message instead of a traceback; a bug ends it
    too (a tick that raised would leave the worker running with nothing applying poses)."""
    try:
        return session.tick(context)
    except GolemError as err:
        STATUS.error = str(err)
        return False
    except Exception as exc:  # noqa: BLE001
        import traceback

        traceback.print_exc()
        STATUS.error = (f"internal error applying the pose: {exc!r}. Fix: start again; "
                        "please report this with the console output.")
        return False


def _timer_tick():
    """``bpy.app.timers`` driver for sessions started from scripts (``execute``)."""
    session = _session
    if session is None or session.ended:
        return None
    going = safe_tick(session, bpy.context)
    if not going:
        conclude(session)
        return None
    return TIMER_INTERVAL


def conclude(session: LiveSession):
    """End a session whose tick returned False (video ended, camera failed); the action
    its recording was baked into, or None."""
    if _session is not session:
        return None
    return end_session(_finish_reason(session))[1]


def _finish_reason(session: LiveSession) -> str:
    w = session.worker
    if w.state == WorkerState.ENDED:
        return "the video ended"
    if w.state == WorkerState.FAILED:
        return "tracking stopped: " + (w.error.problem.rstrip(".") if w.error else
                                       "the source failed")
    return "stopped"


class GOLEM_OT_live_start(bpy.types.Operator):
    """Start live tracking: the cameras drive the target armature (the H-Anim rig is
    created when there is none); ESC or Stop ends it"""

    bl_idname = "golem.live_start"
    bl_label = "Start Live"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if _session is not None:
            cls.poll_message_set("Live tracking is already running")
            return False
        return True

    def _start(self, context) -> LiveSession | None:
        s = settings(context)
        try:
            # the models first: a step not done yet is said before a rig is made for nothing
            worker = _worker_factory(context)
            if armature_of(context) is None:  # no target yet: the H-Anim rig from the asset
                from ..blender.rig import load_rig

                height = s.performer_height if s.performer_height > 0 else None
                s.armature = load_rig(context.scene, height=height)
                self.report({"INFO"}, f"Created the rig {s.armature.name!r} as the target")
            return start_session(context, lambda: worker, fps=s.fps)
        except GolemError as err:
            STATUS.error = str(err)
            fail(self, err)
            return None

    def execute(self, context):
        # Scripts and headless Blender: no modal loop; a timer drives the session in the UI,
        # and headless callers (tests, benchmarks) call active_session().tick() themselves.
        session = self._start(context)
        if session is None:
            return {"CANCELLED"}
        if not bpy.app.background:
            bpy.app.timers.register(_timer_tick, first_interval=TIMER_INTERVAL)
        self.report({"INFO"}, "Live tracking started")
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        session = self._start(context)
        if session is None:
            return {"CANCELLED"}
        self._session = session
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_INTERVAL, window=context.window)
        jobop.TIMERS.append((wm, self._timer))  # (removed at unregister: see jobop)
        wm.modal_handler_add(self)
        self.report({"INFO"}, "Live tracking started: ESC or Stop ends it")
        return {"RUNNING_MODAL"}

    def _remove_timer(self, context) -> None:
        timer, self._timer = getattr(self, "_timer", None), None
        if timer is not None:  # (no progress of its own: a job's may be showing)
            jobop.remove_timer(context.window_manager, timer, progress=False)

    def modal(self, context, event):
        session = self._session
        if _session is not session:  # ended elsewhere: Stop, file load, unregister
            self._remove_timer(context)
            return {"FINISHED"}
        if event.type == "ESC" and event.value == "PRESS":
            self._remove_timer(context)
            _, action = end_session("stopped with ESC")
            self._report_end(action)
            return {"FINISHED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if safe_tick(session, context):
            return {"PASS_THROUGH"}
        self._remove_timer(context)
        action = conclude(session)
        self._report_end(action)
        return {"FINISHED"} if not STATUS.error else {"CANCELLED"}

    def _report_end(self, action) -> None:
        if STATUS.error:
            self.report({"ERROR"}, STATUS.error)
        else:
            self.report({"INFO"}, STATUS.message)

    def cancel(self, context):
        # Blender calls this when a file is loaded or the window closes.
        self._remove_timer(context)
        if _session is getattr(self, "_session", None):
            end_session("cancelled", bake=False)


class GOLEM_OT_live_stop(bpy.types.Operator):
    """Stop live tracking (a recording in progress is baked into its take)"""

    bl_idname = "golem.live_stop"
    bl_label = "Stop Live"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if _session is None:
            cls.poll_message_set("Live tracking is not running")
            return False
        return True

    def execute(self, context):
        _, action = end_session("stopped")
        if STATUS.error:
            self.report({"WARNING"}, STATUS.error)
        elif action is not None:
            self.report({"INFO"}, f"Live tracking stopped; take baked into {action.name!r}")
        else:
            self.report({"INFO"}, "Live tracking stopped")
        return {"FINISHED"}


class GOLEM_OT_record(bpy.types.Operator):
    """Record while live: every frame's 3D tracks go to a journal on disk (at most half a
    second can be lost in a crash); stopping bakes the take into an action"""

    bl_idname = "golem.record"
    bl_label = "Record"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if _session is None:
            cls.poll_message_set("Start live tracking first")
            return False
        if _session.worker.recording is None and \
                _session.worker.state != WorkerState.RUNNING:
            # (the journal records the frame rate the cameras deliver: known once open)
            cls.poll_message_set("Wait for the cameras to open")
            return False
        return True

    def execute(self, context):
        session = _session
        s = settings(context)
        try:
            if session.worker.recording is None:
                take = s.take_name.strip() or "Take"
                path = session.start_recording(take, context)
                s.recording_status = f"recording {take!r} (journal {path.name})"
                self.report({"INFO"}, f"Recording {take!r}")
                return {"FINISHED"}
            action = session.stop_recording(bake=True)
        except GolemError as err:
            s.recording_status = str(err)
            return fail(self, err)
        _take_status(action.name, action, None, session)
        self.report({"INFO"}, f"Take baked into {action.name!r}")
        return {"FINISHED"}


@persistent
def _on_load_pre(*_args) -> None:
    """A file is being loaded: end live tracking (its data is going away) and cancel jobs."""
    from .jobop import cancel_all

    if _session is not None:
        end_session("a file was loaded", bake=False)
    cancel_all()


classes = (GOLEM_OT_live_start, GOLEM_OT_live_stop, GOLEM_OT_record)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)
    if _on_load_pre not in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.append(_on_load_pre)


def unregister() -> None:
    from .jobop import cancel_all

    if _on_load_pre in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_on_load_pre)
    if _session is not None:
        end_session("the add-on was disabled", bake=False)
    cancel_all()
    if bpy.app.timers.is_registered(_timer_tick):
        bpy.app.timers.unregister(_timer_tick)
    _remove_draw_handler()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)

