"""The extension package: manifest, a zip built and validated by Blender's own builder,
installed into a throw-away Blender user folder, enabled, used, disabled, removed; twice."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import build_extension  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.slow]


def test_manifest_follows_the_schema_rules():
    m = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert m["schema_version"] == "1.0.0" and m["type"] == "add-on"
    assert m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert len(m["tagline"]) <= 64 and m["tagline"][-1].isalnum()
    assert set(m["permissions"]) == {"camera", "files"}
    for reason in m["permissions"].values():
        assert len(reason) <= 64 and not reason.endswith(".")
    assert m["platforms"] == ["windows-x64", "macos-arm64", "macos-x64", "linux-x64"]
    for platform in m["platforms"]:
        wheel = build_extension.wheel_for(platform, m["wheels"])
        assert wheel.startswith("./wheels/opencv_python_headless-4.11.0.86-")
    assert len(m["wheels"]) == 4


def test_staged_manifest_keeps_only_the_chosen_platform():
    text = build_extension.staged_manifest_text(["linux-x64"])
    m = tomllib.loads(text)
    assert m["platforms"] == ["linux-x64"] and len(m["wheels"]) == 1
    assert "manylinux" in m["wheels"][0]
    assert m["permissions"] == tomllib.loads(
        (ROOT / "blender_manifest.toml").read_text())["permissions"]


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    """A linux-x64 zip built and validated by Blender's builder (the wheel downloaded with
    pip into wheels/ when missing)."""
    out = tmp_path_factory.mktemp("extension")
    zips = build_extension.build(["linux-x64"], out_dir=out, verbose=False)
    assert len(zips) == 1
    return zips[0]


def test_zip_layout(linux_zip):
    with zipfile.ZipFile(linux_zip) as z:
        names = set(z.namelist())
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    assert "__init__.py" in names and "blender_manifest.toml" in names  # the zip's root
    assert "assets/hanim_rig.blend" in names
    assert {"live/worker.py", "operators/live.py", "ui/panels.py", "props.py"} <= names
    assert any(n.startswith("wheels/opencv_python_headless-4.11.0.86-") for n in names)
    assert not any(n.startswith(("studio/", "cli/", "tests/", "bench/")) for n in names)
    assert not any("__pycache__" in n for n in names)
    assert manifest["platforms"] == ["linux-x64"]


def test_validator_rejects_a_bad_manifest(tmp_path):
    """Blender's validator really runs: a tagline ending in a full stop is refused."""
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "__init__.py").write_text("")
    text = (ROOT / "blender_manifest.toml").read_text()
    text = text.split("platforms = [")[0]  # no platforms or wheels needed for this
    m = tomllib.loads(text)
    (bad / "blender_manifest.toml").write_text(
        text.replace(f'tagline = "{m["tagline"]}"', 'tagline = "Ends with a full stop."'))
    with pytest.raises(build_extension.BuildError, match="tagline"):
        build_extension.validate(bad)
    (bad / "blender_manifest.toml").write_text(text)
    build_extension.validate(bad)  # the same manifest with the real tagline passes


INSTALL = r"""
import json, os, sys, threading
import bpy, addon_utils

zip_path, user_data = sys.argv[-2], sys.argv[-1]
MOD = "bl_ext.user_default.golem"
report = []


def golem_types():
    return sorted(n for n in dir(bpy.types) if n.startswith(("GOLEM_OT_", "GOLEM_PT_",
                                                            "GolemSettings")))


for round_ in range(2):
    r = {}
    res = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                   enable_on_install=True)
    r["install"] = sorted(res)
    r["enabled"] = MOD in {a.module for a in bpy.context.preferences.addons}
    import importlib
    pkg = importlib.import_module(MOD)
    classes = []
    for name in pkg._BLENDER_MODULES:
        mod = importlib.import_module(f"{MOD}.{name}")
        classes += list(getattr(mod, "classes", ()))
    r["expected"] = sorted(c.__name__ for c in classes)
    r["registered"] = sorted(c.__name__ for c in classes if c.is_registered)
    r["in_bpy_types"] = golem_types()
    r["scene_prop"] = hasattr(bpy.types.Scene, "golem")
    r["handlers"] = sum(f.__module__.startswith(MOD) for f in bpy.app.handlers.load_pre)
    common = importlib.import_module(MOD + ".operators.common")
    r["user_root"] = str(common.user_root())
    r["extension_path_user"] = bpy.utils.extension_path_user(MOD, create=True)
    # Use it: the rig comes from the asset inside the installed extension.
    res = bpy.ops.golem.create_rig()
    ob = bpy.context.scene.golem.armature
    r["rig"] = [sorted(res), ob.name if ob else None, len(ob.data.bones) if ob else 0]
    rig = importlib.import_module(MOD + ".blender.rig")
    r["asset"] = str(rig.asset_path())
    import cv2  # noqa: F401  (Blender puts the extension's wheels on sys.path)
    site = os.path.join(bpy.utils.user_resource("EXTENSIONS"), ".local", "lib",
                        "python3.11", "site-packages")
    r["wheel_extracted"] = os.path.isdir(os.path.join(site, "cv2"))
    bpy.data.objects.remove(ob)
    # Disable: nothing of Golem may stay behind.
    res = bpy.ops.preferences.addon_disable(module=MOD)
    r["disable"] = sorted(res)
    r["after_disable"] = golem_types() + [c.__name__ for c in classes if c.is_registered]
    r["scene_prop_after"] = hasattr(bpy.types.Scene, "golem")
    r["handlers_after"] = sum(f.__module__.startswith(MOD) for f in bpy.app.handlers.load_pre)
    r["threads_after"] = [t.name for t in threading.enumerate() if t.name.startswith("golem")]
    repo = next(x for x in bpy.context.preferences.extensions.repos
                if x.module == "user_default")
    res = bpy.ops.extensions.package_uninstall(repo_directory=repo.directory, pkg_id="golem")
    r["uninstall"] = sorted(res)
    r["left_in_repo"] = sorted(n for n in os.listdir(repo.directory) if not n.startswith("."))
    report.append(r)
print("REPORT " + json.dumps(report))
"""


def test_install_enable_disable_uninstall_twice(linux_zip, tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    env = dict(os.environ, HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"))
    for key in [k for k in env if k.startswith("BLENDER_USER_") or k == "GOLEM_USER_DIR"]:
        del env[key]
    proc = subprocess.run([sys.executable, "-c", INSTALL, str(linux_zip), str(home)],
                          env=env, capture_output=True, text=True, timeout=300)
    line = [x for x in proc.stdout.splitlines() if x.startswith("REPORT ")]
    assert proc.returncode == 0 and line, proc.stdout[-2000:] + proc.stderr[-3000:]
    rounds = json.loads(line[0][len("REPORT "):])
    assert len(rounds) == 2
    for r in rounds:
        assert r["install"] == ["FINISHED"] and r["enabled"]
        assert r["registered"] == r["expected"] and len(r["expected"]) >= 20
        assert set(r["in_bpy_types"]) == {n for n in r["expected"] if n.startswith("GOLEM_")}
        assert any(n.startswith("GOLEM_PT_") for n in r["registered"])
        assert r["scene_prop"] and r["handlers"] == 1
        # User data lives in the extension's own user folder, inside the temporary home.
        assert r["user_root"] == r["extension_path_user"]
        assert r["user_root"].startswith(str(home)) and "/.user/" in r["user_root"]
        assert r["rig"][0] == ["FINISHED"] and r["rig"][2] == 18
        assert r["asset"].startswith(str(home)) and r["asset"].endswith(
            "user_default/golem/assets/hanim_rig.blend")
        assert r["wheel_extracted"]
        assert r["disable"] == ["FINISHED"]
        assert r["after_disable"] == [] and not r["scene_prop_after"]
        assert r["handlers_after"] == 0 and r["threads_after"] == []
        assert r["uninstall"] == ["FINISHED"] and r["left_in_repo"] == []
