"""Recover Take: rebuild a take from the journal of a recording that was interrupted."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty

from ..errors import GolemError, TakeError
from ..live.journal import list_journals, mark_recovered, read_journal
from ..live.solve import BodySettings, solve_points
from ..live.timeline import take_frames
from .common import abspath, armature_of, fail, settings, user_dir

_items_cache: list[tuple[str, str, str]] = []  # Blender needs the enum strings kept alive


def _journal_items(_self, _context):
    _items_cache.clear()
    for info in list_journals(user_dir("takes"), unfinished_only=True):
        size = f"{info.size / 1024:.0f} KB"
        _items_cache.append((str(info.path), f"{info.take} ({info.created[:16]})",
                             f"{info.path.name}, {size}, interrupted"))
    if not _items_cache:
        _items_cache.append(("NONE", "No interrupted takes", "Every recording was baked"))
    return _items_cache


def recover_take(context, path: Path):
    """Bake the journal at ``path`` into an action; (action, journal)."""
    from ..blender.bake import bake_poses
    from ..blender.rig import load_rig

    journal = read_journal(path)
    if not journal.points:
        raise TakeError(f"the journal {path.name} holds no frames (the recording stopped "
                        "before the first frame reached the disk).", "Nothing to recover.")
    body = BodySettings.from_header(journal.header)
    poses = solve_points(journal.points, body)
    fps = journal.fps or context.scene.render.fps / context.scene.render.fps_base
    frames = take_frames(poses, [p.timestamp for p in journal.points], fps)
    s = settings(context)
    ob = bpy.data.objects.get(journal.header.get("armature") or "")
    if ob is None or ob.type != "ARMATURE":
        ob = armature_of(context)
    if ob is None:
        ob = load_rig(context.scene, height=body.height)
        s.armature = ob
    action = bake_poses(ob, frames, journal.take, fps)
    mark_recovered(path, len(journal.points))
    return action, journal


class GOLEM_OT_recover_take(bpy.types.Operator):
    """Rebuild a take whose recording was interrupted (a crash, a file load) from its
    journal: the tracks on disk are solved again and baked into an action"""

    bl_idname = "golem.recover_take"
    bl_label = "Recover Take"
    bl_options = {"REGISTER", "UNDO"}

    journal: EnumProperty(name="Journal", description="Interrupted recording to recover",
                          items=_journal_items)
    filepath: StringProperty(name="Journal File", description="A journal file to recover "
                             "instead (a .golemtake file)", subtype="FILE_PATH")

    def invoke(self, context, event):
        if self.filepath:
            return self.execute(context)
        return context.window_manager.invoke_props_dialog(self, width=420)

    def draw(self, context):
        self.layout.prop(self, "journal")

    def execute(self, context):
        s = settings(context)
        try:
            if self.filepath:
                path = Path(abspath(self.filepath))
            else:
                choice = self.journal
                if choice in ("", "NONE"):
                    raise TakeError("there is no interrupted recording to recover.",
                                    "Nothing was lost: every take was baked.")
                path = Path(choice)
            action, journal = recover_take(context, path)
        except GolemError as err:
            s.recording_status = str(err)
            return fail(self, err)
        damaged = ""
        if journal.torn or journal.skipped:
            damaged = f"; dropped {int(journal.torn) + journal.skipped} damaged line(s)"
        s.recording_status = (f"recovered {len(journal.points)} frames "
                              f"({journal.duration:.1f} s) into {action.name!r}{damaged}")
        s.export_action = action.name
        self.report({"INFO"}, f"Recovered take {action.name!r}: {len(journal.points)} frames"
                    f"{damaged}")
        return {"FINISHED"}


classes = (GOLEM_OT_recover_take,)
