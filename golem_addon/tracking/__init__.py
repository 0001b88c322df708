"""Golem's vision and stereo pipeline: pure numpy/OpenCV, never imports bpy.

Stages, each a module with a small typed result (see ``types``):
frame pair (``sources``) -> per-view 2D observations (``tracker2d``) ->
3D part positions (``stereo``) -> pose (``golem_addon.body``).
"""
