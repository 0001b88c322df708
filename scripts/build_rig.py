"""Build ``assets/hanim_rig.blend`` from the skeleton definition (never edit it by hand).

Usage: ``make rig``, or ``PYTHON scripts/build_rig.py [--out PATH] [--height METRES]`` with
the ``bpy`` module of Blender 4.2 (the oldest supported: it cannot read files that 5.0
saves; ``make rig`` installs it in ``.venv-rig``). The file holds one scene with the
armature ``Golem_HAnim`` (H-Anim 2.0 bone names, see ``golem_addon/blender/rig.py`` for
the bone layout and rolls) and its skinned body ``Golem_HAnim_body``, for a 1.75 m
performer by default.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def build(out: Path, height: float) -> Path:
    import bpy

    from golem_addon.blender.rig import build_rig_in_scene
    from golem_addon.body.skeleton import skeleton_for_height

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.name = "Golem H-Anim rig"
    build_rig_in_scene(scene, skeleton_for_height(height))
    out.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out), compress=True, check_existing=False)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "assets" / "hanim_rig.blend")
    p.add_argument("--height", type=float, default=1.75, help="performer height, metres")
    args = p.parse_args(argv)
    path = build(args.out.resolve(), args.height)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
