"""Recover Take: rebuild a take from the journal of a recording that was interrupted."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty

from ..body.stage import BodySettings, BodyStage
from ..errors import TakeError
from ..live.journal import Journal, list_journals, mark_recovered, read_journal
from ..live.timeline import take_frames
from ..props import PATH_OPTIONS
from ..tracking.hindsight import summary
from .common import abspath, armature_of, settings, user_dir
from .jobop import JobOperator

_items_cache: list[tuple[str, str, str]] = []  # Blender needs the enum strings kept alive


def _recording_now() -> Path | None:
    """The journal of the take being recorded live (unfinished, but not interrupted)."""
    from .live import active_session

    session = active_session()
    rec = session.worker.recording if session is not None else None
    return rec.journal.path if rec is not None and rec.journal is not None else None


def _journal_items(_self, _context):
    _items_cache.clear()
    now = _recording_now()
    for info in list_journals(user_dir("takes"), unfinished_only=True):
        if now is not None and info.path == now:
            continue
        size = f"{info.size / 1024:.0f} KB"
        _items_cache.append((str(info.path), f"{info.take} ({info.created[:16]})",
                             f"{info.path.name}, {size}, interrupted"))
    if not _items_cache:
        _items_cache.append(("NONE", "No interrupted takes", "Every recording was baked"))
    return _items_cache


@dataclass
class Recovered:
    journal: Journal
    body: BodySettings
    frames: list  # one Pose per frame of the take's timeline
    fps: float
    hindsight: int = 0  # frames whose left/right labels hindsight corrected


def recover_job(path: Path, default_fps: float):
    """Read the journal, put its left/right labels right with hindsight (as a stopped
    recording does: ``Journal.hindsight``) and solve its tracks again (as the live session
    did), in a job."""
    def run(ctl) -> Recovered:
        ctl.progress(0.0, f"reading {path.name} ...")
        journal = read_journal(path)
        if not journal.points:
            raise TakeError(f"the journal {path.name} holds no frames (the recording stopped "
                            "before the first frame reached the disk).", "Nothing to recover.")
        body = BodySettings.from_header(journal.header)
        solve = BodyStage(body)
        points, fixed = journal.hindsight()
        solve.warm_start(points)  # from a settled state, not cold (a take begun mid-walk)
        poses = []
        n = len(points)
        for k, p in enumerate(points):
            poses.append(solve(p))
            if k % 200 == 0:
                ctl.progress(0.05 + 0.9 * k / n, f"solving frame {k + 1} of {n}")
        fps = journal.fps or default_fps
        frames = take_frames(poses, [p.timestamp for p in points], fps)
        return Recovered(journal=journal, body=body, frames=frames, fps=fps, hindsight=fixed)
    return run


class GOLEM_OT_recover_take(JobOperator, bpy.types.Operator):
    """Rebuild a take whose recording was interrupted (a crash, a file load) from its
    journal: the tracks on disk are solved again and baked into an action"""

    bl_idname = "golem.recover_take"
    bl_label = "Recover Take"
    bl_options = {"REGISTER", "UNDO"}
    step = "recover"
    status_prop = "recording_status"

    journal: EnumProperty(name="Journal", description="Interrupted recording to recover",
                          items=_journal_items)
    filepath: StringProperty(name="Journal File", description="A journal file to recover "
                             "instead (a .golemtake file)", subtype="FILE_PATH",
                             options=PATH_OPTIONS)
    from_dialog: BoolProperty(name="From Dialog", description="Internal: confirmed in the "
                              "journal dialog", options={"HIDDEN", "SKIP_SAVE"})

    def invoke(self, context, event):
        if self.filepath:
            return JobOperator.invoke(self, context, event)
        self.from_dialog = True
        return context.window_manager.invoke_props_dialog(self, width=420)

    def draw(self, context):
        self.layout.prop(self, "journal")

    def _path(self) -> Path:
        if self.filepath:
            path = Path(abspath(self.filepath))
        elif self.journal in ("", "NONE"):
            raise TakeError("there is no interrupted recording to recover.",
                            "Nothing was lost: every take was baked.")
        else:
            path = Path(self.journal)
        now = _recording_now()
        if now is not None and path.resolve() == now.resolve():
            raise TakeError(f"{path.name} is the take being recorded now.",
                            "Stop the recording: it is baked then, nothing to recover.")
        return path

    def execute(self, context):
        if self.from_dialog and not self.filepath and context.window is not None:
            # Confirmed in the dialog: solve in the background with progress and cancel.
            try:
                path = self._path()
            except TakeError as err:
                settings(context).recording_status = str(err)
                self.report({"ERROR"}, str(err))
                return {"CANCELLED"}
            started = bpy.ops.golem.recover_take("INVOKE_DEFAULT", filepath=str(path))
            # (this operator is done: the one started runs the job; RUNNING_MODAL from an
            # execute would keep this one alive)
            return {"FINISHED"} if started & {"RUNNING_MODAL", "FINISHED"} else {"CANCELLED"}
        return JobOperator.execute(self, context)

    def make_job(self, context):
        scene = context.scene
        return recover_job(self._path(), scene.render.fps / scene.render.fps_base)

    def finish(self, context, result: Recovered):
        from ..blender.bake import bake_poses
        from ..blender.rig import load_rig

        s = settings(context)
        journal = result.journal
        ob = bpy.data.objects.get(journal.header.get("armature") or "")
        if ob is None or ob.type != "ARMATURE":
            ob = armature_of(context)
        if ob is None:
            ob = load_rig(context.scene, height=result.body.height)
            s.armature = ob
        action = bake_poses(ob, result.frames, journal.take, result.fps)
        try:
            mark_recovered(journal.path, len(journal.points))
        except OSError as err:  # the take is baked: say the journal still looks interrupted
            self.report({"WARNING"}, f"Recovered, but {journal.path.name} could not be marked "
                        f"as recovered ({err.strerror or err}): it is still listed; delete it "
                        "from the data folder's takes/")
        damaged = ""
        if journal.torn or journal.skipped:
            damaged = f"; dropped {int(journal.torn) + journal.skipped} damaged line(s)"
        s.recording_status = (f"recovered {len(journal.points)} frames "
                              f"({journal.duration:.1f} s) into {action.name!r}{damaged}"
                              + summary(result.hindsight))
        s.export_action = action.name
        self.report({"INFO"}, f"Recovered take {action.name!r}: {len(journal.points)} frames"
                    f"{damaged}" + summary(result.hindsight))
        return {"FINISHED"}


classes = (GOLEM_OT_recover_take,)
