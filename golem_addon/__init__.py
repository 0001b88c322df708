"""Golem: two-camera markerless full-body motion capture for Blender.

This package is both the Blender extension (``register``/``unregister`` below) and the
headless library behind the ``golem`` command. Its pure parts (``tracking``, ``body``,
``studio``, ``live``, ``errors``) never import bpy, so nothing here imports bpy at module
level: the Blender-side modules are imported inside ``register``.

Installed as an extension the package is ``bl_ext.<repository>.golem``; every import inside
it is relative, so the same code runs from a checkout (``golem_addon``) and installed.
"""

from __future__ import annotations

# Blender-side modules, in registration order (rigify style: each exposes ``register``/
# ``unregister`` or a ``classes`` tuple); unregistered in reverse. The settings come first
# (operators and panels read them), the panels last (they name the operators).
_BLENDER_MODULES: tuple[str, ...] = (
    "props",
    "operators.misc",
    "operators.cameras",
    "operators.background",
    "operators.calibration",
    "operators.performer",
    "operators.rig",
    "operators.live",
    "operators.offline",
    "operators.recover",
    "operators.export",
    "ui.panels",
)

_registered: list = []  # modules registered so far, for a clean unregister after a failure


def _modules():
    import importlib

    return [importlib.import_module(f"{__name__}.{m}") for m in _BLENDER_MODULES]


def _register_module(mod) -> None:
    if hasattr(mod, "register"):
        mod.register()
        return
    import bpy

    for cls in mod.classes:
        bpy.utils.register_class(cls)


def _unregister_module(mod) -> None:
    if hasattr(mod, "unregister"):
        mod.unregister()
        return
    import bpy

    for cls in reversed(mod.classes):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)


def register() -> None:
    if _registered:  # already registered (a second call must not undo the first)
        return
    try:
        for mod in _modules():
            _register_module(mod)
            _registered.append(mod)
    except Exception:
        unregister()  # leave nothing half-registered behind
        raise


def unregister() -> None:
    if _registered:
        # the running jobs first: their modal operators go with their classes, unasked
        from .operators import jobop

        jobop.shutdown()
    while _registered:
        _unregister_module(_registered.pop())
