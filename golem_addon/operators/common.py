"""Shared helpers of the operators: settings, the user data folder, reports, redraws, images.

The user data folder (background models, calibrations, performer models, take journals) is
the extension's own, ``bpy.utils.extension_path_user(<package>, create=True)``: never next
to ``__file__``. When the add-on is not running as an installed extension (a plain import
from a source checkout, as the tests do) that call raises ``ValueError`` and Blender's user
data folder ``<config>/datafiles/golem`` is used. ``set_user_dir(path)`` or the environment
variable ``GOLEM_USER_DIR`` override both (tests point them at a temporary folder).
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy
import numpy as np

from ..errors import GolemError

# "bl_ext.user_default.golem" when installed as an extension, "golem_addon" from a checkout.
ROOT_PACKAGE = __name__.rsplit(".", 2)[0]
PREVIEW_IMAGE = "Golem Preview"
USER_SUBDIRS = ("backgrounds", "calibrations", "performers", "takes")

_user_dir_override: Path | None = None


def settings(context):
    """The scene's ``GolemSettings``."""
    return context.scene.golem


def set_user_dir(path: str | os.PathLike | None) -> None:
    """Put the user data folder somewhere else (None: back to the extension's own)."""
    global _user_dir_override
    _user_dir_override = Path(path) if path is not None else None


def user_root() -> Path:
    if _user_dir_override is not None:
        return _user_dir_override
    env = os.environ.get("GOLEM_USER_DIR")
    if env:
        return Path(env)
    try:
        return Path(bpy.utils.extension_path_user(ROOT_PACKAGE, create=True))
    except ValueError:  # not a bl_ext.* package: running from a source checkout
        return Path(bpy.utils.user_resource("DATAFILES", path="golem", create=True))


def user_dir(kind: str) -> Path:
    """A subfolder of the user data folder (created): backgrounds, calibrations, ..."""
    if kind not in USER_SUBDIRS:
        raise ValueError(f"unknown user data folder {kind!r}")
    path = user_root() / kind
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise GolemError(f"cannot create the user data folder {path}: {err.strerror}.",
                         "Check the permissions of Blender's user folder.") from err
    return path


def abspath(path: str) -> str:
    """A Blender path (maybe ``//relative``) as an absolute file-system path; '' stays ''."""
    return bpy.path.abspath(path) if path else ""


def fail(op, err: Exception, level: str = "ERROR") -> set[str]:
    """Report ``err`` on the operator (the status bar and the Info log); CANCELLED."""
    op.report({level}, str(err))
    return {"CANCELLED"}


def tag_redraw(context=None, types: tuple[str, ...] = ("VIEW_3D", "IMAGE_EDITOR")) -> None:
    """Redraw the areas that show Golem's panel, status or preview."""
    wm = bpy.context.window_manager if context is None else context.window_manager
    if wm is None:
        return
    for window in wm.windows:
        screen = window.screen
        if screen is None:
            continue
        for area in screen.areas:
            if area.type in types:
                area.tag_redraw()


def ensure_image(name: str, width: int, height: int):
    """An image datablock of this size (created or resized), for previews."""
    image = bpy.data.images.get(name)
    if image is not None and tuple(image.size) != (width, height):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, width, height, alpha=True)
        image.use_fake_user = False
    return image


def write_image(name: str, width: int, height: int, pixels: np.ndarray):
    """Copy a flat float32 RGBA buffer (bottom row first) into the named image."""
    image = ensure_image(name, width, height)
    image.pixels.foreach_set(pixels)
    image.update()
    return image


def armature_of(context):
    """The target armature object (the panel's choice), or None."""
    ob = settings(context).armature
    return ob if ob is not None and ob.type == "ARMATURE" else None


def view3d_override(context) -> dict | None:
    """Keyword arguments for ``context.temp_override`` with a 3D View, when there is one."""
    wm = context.window_manager
    for window in wm.windows if wm else ():
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                region = next((r for r in area.regions if r.type == "WINDOW"), None)
                return {"window": window, "area": area, "region": region}
    return None
