"""Golem: two-camera markerless full-body motion capture for Blender.

This package is both the Blender extension (``register``/``unregister`` below) and the
headless library behind the ``golem`` command. Its pure parts (``tracking``, ``body``,
``studio``, ``errors``) never import bpy, so nothing here imports bpy at module level:
the Blender-side modules are imported inside ``register``.
"""

from __future__ import annotations

# Blender-side modules, in registration order (each exposes ``register``/``unregister`` or a
# ``classes`` tuple); unregistered in reverse.
_BLENDER_MODULES: tuple[str, ...] = ()


def _modules():
    import importlib

    return [importlib.import_module(f"{__name__}.{m}") for m in _BLENDER_MODULES]


def register() -> None:
    for mod in _modules():
        mod.register()


def unregister() -> None:
    for mod in reversed(_modules()):
        mod.unregister()
