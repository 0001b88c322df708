"""Blender glue (bpy): the rig, the one pose-to-bones mapping, baking and export."""
