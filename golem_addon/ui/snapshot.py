"""Pictures of the add-on, made headless: the sidebar's panels and the live avatar.

Headless Blender has no windows, so the sidebar cannot be screenshotted. ``panel_picture``
runs the panels' real ``draw`` code into ``LayoutSketch`` (it answers the ``UILayout`` calls
the panels make and records them as a tree), then paints that tree the way Blender lays
out a sidebar: a schematic drawn from the live panel state (labels, values, buttons,
progress bars, swatches), not a screenshot. ``render_view`` renders the scene with
Workbench through one of the tracking cameras (OpenCV K, R, t turned into a Blender camera).

``python -m golem_addon.ui.snapshot docs`` writes ``docs/golem_panel.png`` and
``docs/golem_live.png`` after running the whole workflow on a studio take (background,
calibration from the studio's points, performer, live tracking with the real pipeline).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import bpy
import cv2
import numpy as np

# Blender's default dark theme, BGR.
BG = (40, 40, 40)
HEADER = (56, 56, 56)
FIELD = (84, 84, 84)
BUTTON = (92, 92, 92)
PRESSED = (160, 110, 70)
TEXT = (225, 225, 225)
DIM = (150, 150, 150)
ALERT = (70, 70, 230)
BAR = (185, 130, 70)
ROW = 24
PAD = 6
FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass
class Node:
    kind: str  # column, row, box, grid, label, prop, button, progress, swatch
    text: str = ""
    value: str = ""
    icon: str = ""
    alert: bool = False
    pressed: bool = False
    enabled: bool = True
    factor: float = 0.0
    colour: tuple = ()
    scale: float = 1.0
    columns: int = 0
    children: list = field(default_factory=list)


class LayoutSketch:
    """Answers the ``UILayout`` calls Golem's panels make, recording a tree of ``Node``."""

    def __init__(self, node: Node):
        self._node = node
        self.use_property_split = False
        self.use_property_decorate = False
        self.enabled = True
        self.active = True

    # Attributes the panels set on a sub-layout apply to what it holds.
    @property
    def alert(self):
        return self._node.alert

    @alert.setter
    def alert(self, value):
        self._node.alert = bool(value)

    @property
    def scale_y(self):
        return self._node.scale

    @scale_y.setter
    def scale_y(self, value):
        self._node.scale = float(value)

    def _child(self, kind: str, **kw) -> LayoutSketch:
        node = Node(kind, **kw)
        node.alert = node.alert or self._node.alert
        node.scale = self._node.scale
        node.enabled = self.enabled and self._node.enabled
        self._node.children.append(node)
        return LayoutSketch(node)

    def row(self, **kw):
        return self._child("row")

    def column(self, heading: str = "", **kw):
        sub = self._child("column")
        if heading:
            sub._child("heading", text=heading)
        return sub

    def box(self):
        return self._child("box")

    def grid_flow(self, columns: int = 2, **kw):
        return self._child("grid", columns=columns)

    def label(self, text: str = "", icon: str = "", **kw):
        self._child("label", text=text, icon=icon)

    def separator(self, **kw):
        self._child("label")

    def progress(self, factor: float = 0.0, text: str = "", **kw):
        self._child("progress", text=text, factor=factor)

    def operator(self, idname: str, text: str | None = None, icon: str = "",
                 depress: bool = False, **kw):
        mod, _, op = idname.partition(".")
        label = text
        if label is None:
            label = getattr(getattr(bpy.ops, mod), op).get_rna_type().name
        self._child("button", text=label, icon=icon, pressed=depress)
        return type("OperatorProperties", (), {})()

    def prop(self, data, name: str, text: str | None = None, expand: bool = False, **kw):
        rna = data.bl_rna.properties[name]
        label = rna.name if text is None else text
        value = getattr(data, name)
        if rna.type == "ENUM" and expand:
            row = self._child("row")
            for item in rna.enum_items:
                row._child("button", text=item.name, pressed=item.identifier == value)
        elif rna.type == "BOOLEAN":
            self._child("prop", text=label, value="[x]" if value else "[ ]")
        elif rna.type == "FLOAT" and getattr(rna, "subtype", "") in ("COLOR", "COLOR_GAMMA"):
            self._child("swatch", text=label, colour=tuple(value))
        elif rna.type == "POINTER":
            self._child("prop", text=label, value=value.name if value is not None else "")
        elif rna.type == "ENUM":
            self._child("prop", text=label, value=rna.enum_items[value].name)
        elif rna.type == "FLOAT":
            unit = " m" if getattr(rna, "unit", "") == "LENGTH" else ""
            vals = value if rna.is_array else (value,)
            self._child("prop", text=label, value=", ".join(f"{v:.{rna.precision}f}{unit}"
                                                             for v in vals))
        elif rna.type == "STRING" and rna.subtype == "FILE_PATH":
            self._child("prop", text=label, value=Path(value).name if value else "")
        else:
            self._child("prop", text=label, value=str(value))

    def prop_search(self, data, name, search_data, search_name, text: str | None = None,
                    **kw):
        self.prop(data, name, text=text)


# --- painting ---------------------------------------------------------------------------------
def _text(img, text, x, y, colour=TEXT, scale=0.42, limit=None):
    if limit is not None:
        while text and cv2.getTextSize(text, FONT, scale, 1)[0][0] > limit:
            text = text[:-2] + "~" if len(text) > 2 else ""
    cv2.putText(img, text, (int(x), int(y)), FONT, scale, colour, 1, cv2.LINE_AA)


def _icon(img, icon: str, x: int, y: int) -> int:
    """Draw a small glyph for a Blender icon name at (x, y) = its centre; its width."""
    if icon in ("CHECKMARK",):
        cv2.polylines(img, [np.array([[x - 5, y], [x - 1, y + 4], [x + 6, y - 5]])], False,
                      (120, 200, 120), 2, cv2.LINE_AA)
    elif icon == "ERROR":
        cv2.fillPoly(img, [np.array([[x, y - 6], [x - 6, y + 5], [x + 6, y + 5]])],
                     (40, 150, 240), cv2.LINE_AA)
    elif icon in ("X", "CANCEL"):
        cv2.line(img, (x - 4, y - 4), (x + 4, y + 4), (90, 90, 230), 2, cv2.LINE_AA)
        cv2.line(img, (x - 4, y + 4), (x + 4, y - 4), (90, 90, 230), 2, cv2.LINE_AA)
    elif icon == "TIME":
        cv2.circle(img, (x, y), 5, (80, 190, 230), 1, cv2.LINE_AA)
    elif icon in ("REC", "PLAY", "PAUSE"):
        if icon == "REC":
            cv2.circle(img, (x, y), 5, (60, 60, 220), -1, cv2.LINE_AA)
        elif icon == "PLAY":
            cv2.fillPoly(img, [np.array([[x - 4, y - 5], [x - 4, y + 5], [x + 5, y]])], TEXT)
        else:
            cv2.rectangle(img, (x - 4, y - 5), (x - 1, y + 5), TEXT, -1)
            cv2.rectangle(img, (x + 2, y - 5), (x + 5, y + 5), TEXT, -1)
    elif icon in ("", "NONE", "BLANK1"):
        return 0 if icon != "BLANK1" else 14
    else:
        cv2.circle(img, (x, y), 3, DIM, -1, cv2.LINE_AA)
    return 14


def _height(node: Node) -> int:
    h = int(ROW * node.scale)
    if node.kind in ("label", "prop", "button", "progress", "swatch", "heading"):
        return h
    if node.kind == "row":
        return max([_height(c) for c in node.children] or [0])
    if node.kind == "grid":
        n = max(1, node.columns)
        rows = [node.children[i:i + n] for i in range(0, len(node.children), n)]
        return sum(max(_height(c) for c in r) for r in rows)
    inner = sum(_height(c) for c in node.children)
    return inner + (2 * PAD if node.kind == "box" else 0)


def _paint(img, node: Node, x: int, y: int, w: int) -> int:
    h = _height(node)
    colour = ALERT if node.alert else (TEXT if node.enabled else DIM)
    cy = y + h // 2 + 4
    if node.kind == "label":
        dx = _icon(img, node.icon, x + 8, y + h // 2) if node.icon else 0
        _text(img, node.text, x + 4 + dx + (2 if dx else 0), cy, colour, limit=w - dx - 6)
    elif node.kind == "heading":
        _text(img, node.text, x + 4, cy, DIM, 0.4)
    elif node.kind == "prop":
        split = int(w * 0.42)
        _text(img, node.text, x + 4, cy, DIM, limit=split - 8)
        cv2.rectangle(img, (x + split, y + 2), (x + w - 2, y + h - 3), FIELD, -1)
        _text(img, node.value, x + split + 5, cy, colour, limit=w - split - 10)
    elif node.kind == "swatch":
        b, g, r = (int(255 * c) for c in node.colour[::-1])
        cv2.rectangle(img, (x + 2, y + 2), (x + w - 2, y + h - 3), (b, g, r), -1)
    elif node.kind == "button":
        fill = PRESSED if node.pressed else BUTTON
        cv2.rectangle(img, (x + 2, y + 2), (x + w - 2, y + h - 3), fill, -1, cv2.LINE_AA)
        size = cv2.getTextSize(node.text, FONT, 0.42, 1)[0][0]
        dx = 16 if node.icon else 0
        x0 = x + max(4 + dx, (w - size - dx) // 2 + dx)
        if node.icon:
            _icon(img, node.icon, x0 - 10, y + h // 2)
        _text(img, node.text, x0, cy, colour, limit=w - dx - 8)
    elif node.kind == "progress":
        cv2.rectangle(img, (x + 2, y + 2), (x + w - 2, y + h - 3), FIELD, -1)
        cv2.rectangle(img, (x + 2, y + 2), (x + 2 + int((w - 4) * node.factor), y + h - 3),
                      BAR, -1)
        _text(img, node.text, x + 6, cy, TEXT, limit=w - 10)
    elif node.kind == "row":
        # Icon-only buttons keep their small width (as in Blender); the rest share the row.
        small = [c.kind == "button" and not c.text and bool(c.icon) for c in node.children]
        fixed = 26 * sum(small)
        n = max(1, len(node.children) - sum(small))
        xx = x
        for c, is_small in zip(node.children, small, strict=True):
            cw = 26 if is_small else (w - fixed) // n
            _paint(img, c, xx, y, cw)
            xx += cw
    elif node.kind == "grid":
        n = max(1, node.columns)
        yy = y
        for i in range(0, len(node.children), n):
            r = node.children[i:i + n]
            for k, c in enumerate(r):
                _paint(img, c, x + k * w // n, yy, w // n)
            yy += max(_height(c) for c in r)
    else:  # column, box
        if node.kind == "box":
            cv2.rectangle(img, (x + 1, y + 1), (x + w - 1, y + h - 1), (60, 60, 60), -1)
            x, w, y = x + PAD, w - 2 * PAD, y + PAD
        yy = y
        for c in node.children:
            yy += _paint(img, c, x, yy, w)
    return h


def panel_tree(context) -> list[tuple[str, str, Node]]:
    """(label, header icon, tree) of each Golem panel, drawn by its real ``draw``."""
    import types

    from .panels import classes

    out = []
    for cls in classes:
        root = Node("column")
        panel = types.SimpleNamespace(layout=LayoutSketch(root), done_icon=cls.done_icon)
        panel.state = types.MethodType(cls.state, panel)
        state = cls.state(panel, context)
        icon = "" if not state else ("ERROR" if state == "warn" else cls.done_icon)
        cls.draw(panel, context)
        out.append((cls.bl_label, icon, root))
    return out


def panel_picture(context, width: int = 330) -> np.ndarray:
    """The Golem sidebar tab as an image (BGR), from the panels' current state."""
    panels = panel_tree(context)
    height = 30 + sum(ROW + 8 + _height(t) + 2 * PAD for _, _, t in panels)
    img = np.full((height, width, 3), BG, np.uint8)
    cv2.rectangle(img, (0, 0), (width, 26), (30, 30, 30), -1)
    _text(img, "Golem", 10, 18, TEXT, 0.5)
    y = 30
    for label, icon, tree in panels:
        cv2.rectangle(img, (2, y), (width - 3, y + ROW), HEADER, -1)
        cv2.fillPoly(img, [np.array([[10, y + 9], [18, y + 9], [14, y + 15]])], DIM)
        _text(img, label, 26, y + 16, TEXT, 0.45)
        if icon:
            _icon(img, icon, width - 18, y + ROW // 2)
        y += ROW + PAD
        y += _paint(img, tree, 8, y, width - 16) + PAD + 8
    return img


# --- the avatar through a tracking camera -----------------------------------------------------
def blender_camera(camera, name: str = "Golem View"):
    """A Blender camera object equal to an OpenCV ``Camera`` (K, R, t, image size)."""
    from mathutils import Matrix

    data = bpy.data.cameras.get(name) or bpy.data.cameras.new(name)
    ob = bpy.data.objects.get(name) or bpy.data.objects.new(name, data)
    w, h = camera.size
    K = camera.K
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = 36.0
    data.lens = K[0, 0] * data.sensor_width / w
    data.shift_x = -(K[0, 2] - w / 2) / w
    data.shift_y = (K[1, 2] - h / 2) / w
    # OpenCV camera axes (x right, y down, z forward) -> Blender's (x right, y up, -z forward)
    R = np.asarray(camera.R, dtype=np.float64)
    c = -R.T @ np.asarray(camera.t, dtype=np.float64)
    rot = R.T @ np.diag([1.0, -1.0, -1.0])
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, c
    ob.matrix_world = Matrix(m.tolist())
    return ob


def render_view(scene, camera, path: Path) -> np.ndarray:
    """Workbench render of ``scene`` through an OpenCV camera; the image (BGR)."""
    ob = blender_camera(camera)
    if ob.name not in scene.collection.objects:
        scene.collection.objects.link(ob)
    scene.camera = ob
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    r.resolution_x, r.resolution_y = camera.size
    r.resolution_percentage = 100
    r.film_transparent = False
    r.image_settings.file_format = "PNG"
    r.filepath = str(path)
    if scene.world is None:
        scene.world = bpy.data.worlds.new("Golem Snapshot")
    scene.world.color = (0.05, 0.05, 0.055)
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "OBJECT"
    bpy.ops.render.render(write_still=True)
    return cv2.imread(str(path))


# --- the documentation pictures ---------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    import tempfile
    import time

    from .. import register, unregister
    from ..operators import common
    from ..operators import live as live_mod
    from ..studio import StudioConfig, render_take  # a source checkout (not in the zip)
    from ..studio.take import write_take

    out = Path((argv or sys.argv[1:] or ["docs"])[0])
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="golem-snapshot-"))
    take = render_take("wave", 3.0, StudioConfig(keep_labels=False))
    paths = write_take(take, tmp / "take")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    common.set_user_dir(tmp / "user")
    register()
    try:
        s = bpy.context.scene.golem
        s.source_kind = "FILES"
        s.left_video, s.right_video = str(paths["left"]), str(paths["right"])
        s.realtime = False
        bpy.ops.golem.test_cameras()
        s.background_frames = take.ranges["background"][1]
        bpy.ops.golem.learn_background()
        s.points_path = str(paths["calib_points"])
        bpy.ops.golem.calibrate_points()
        s.reference_start, s.performer_frames = take.ranges["reference"][0], 15
        bpy.ops.golem.learn_performer()
        bpy.ops.golem.create_rig()
        s.take_name = "Wave"
        bpy.ops.golem.live_start()
        session = live_mod.active_session()
        target = take.ranges["motion"][0] + 28  # the left hand up, waving
        while session.tick(bpy.context):
            if session.last_frame is not None and session.last_frame.index >= target:
                break
            if session.worker.recording is None and session.worker.processed > 40:
                bpy.ops.golem.record()
            time.sleep(0.005)
        index = session.last_frame.index
        session._last_redraw = -1.0  # refresh every figure now
        session.tick(bpy.context)
        # The session is still running: the panel shows its live figures (the worker runs
        # as fast as it can on video files, so its fps is not a camera's 30).
        cv2.imwrite(str(out / "golem_panel.png"), panel_picture(bpy.context))
        session.worker.stop()
        # The avatar where the left camera sees the performer, beside what the tracker saw.
        from ..tracking.overlay import draw_overlay

        obs = session.worker.process.observe(
            next(iter(_pairs(paths, index))), debug=True)[0]
        seen = draw_overlay(take.left[index], obs)
        bpy.ops.mesh.primitive_plane_add(size=3.0)  # the studio's capture floor
        bpy.context.object.color = (0.35, 0.35, 0.37, 1.0)
        avatar = render_view(bpy.context.scene, take.cameras[0], tmp / "avatar.png")
        both = np.hstack([seen, np.full((seen.shape[0], 6, 3), 30, np.uint8), avatar])
        small = cv2.resize(both, (both.shape[1] // 2, both.shape[0] // 2),
                           interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(out / "golem_live.png"), small)
        live_mod.end_session("snapshot taken")
    finally:
        unregister()
        common.set_user_dir(None)
    print(f"wrote {out / 'golem_panel.png'} and {out / 'golem_live.png'}")
    return 0


def _pairs(paths, index):
    from ..tracking.sources import open_stereo

    with open_stereo(paths["left"], paths["right"]) as src:
        yield from src.frames(index, index + 1)


if __name__ == "__main__":
    sys.exit(main())
