"""The vision, kinematics and studio code never imports bpy: import it with bpy blocked."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PURE_PACKAGES = ("golem_addon.tracking", "golem_addon.body", "golem_addon.studio",
                 "golem_addon.live")
PURE_MODULES = ("golem_addon", "golem_addon.errors", "golem_addon.takefiles",
                "golem_addon.cli.progress", "golem_addon.atomic")

SCRIPT = r"""
import importlib, pkgutil, sys

class BlockBpy:
    def find_spec(self, name, path=None, target=None):
        if name == "bpy" or name.startswith(("bpy.", "bpy_extras", "mathutils", "bmesh")):
            raise ImportError(f"blocked import of {name}: pure module must not need Blender")
        return None

sys.meta_path.insert(0, BlockBpy())
imported = []
for name in MODULES:
    importlib.import_module(name)
    imported.append(name)
for pkg_name in PACKAGES:
    pkg = importlib.import_module(pkg_name)
    for info in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
        importlib.import_module(info.name)
        imported.append(info.name)
assert "bpy" not in sys.modules
print("\n".join(imported))
"""


def test_pure_modules_import_without_bpy():
    code = f"MODULES = {PURE_MODULES!r}\nPACKAGES = {PURE_PACKAGES!r}\n" + SCRIPT
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    imported = proc.stdout.split()
    # The walk really found the modules (a test that imports nothing could not fail).
    assert "golem_addon.tracking.types" in imported
    assert "golem_addon.body.skeleton" in imported
