"""Build Golem's Blender extension zip(s) with Blender's own builder, then validate them.

``make extension`` runs this. Steps:

1. download the ``opencv-python-headless==4.11.0.86`` wheel of each selected platform into
   ``wheels/`` with pip (``--only-binary=:all: --python-version 3.11 --platform ...``), unless
   it is already there; the wheels are used unmodified and never committed;
2. stage the extension under ``build/extension/stage/``: the add-on package's files at the
   root (the zip's root must hold ``__init__.py`` and ``blender_manifest.toml``), the manifest
   (its ``platforms`` and ``wheels`` cut down to the selected platforms), the rig asset as
   ``assets/hanim_rig.blend`` and the wheels as ``wheels/``; tests, benchmarks, the studio and
   the command line are left out (Blender never uses them);
3. run Blender's builder (``blender --command extension build`` when a ``blender`` binary is
   given or on PATH, otherwise the same script inside the ``bpy`` wheel,
   ``bpy/<ver>/scripts/addons_core/bl_pkg/cli/blender_ext.py``) with ``--split-platforms`` when
   asked, and its validator on every zip it wrote.

Usage::

    python scripts/build_extension.py                      # all four platforms, one zip
    python scripts/build_extension.py --split-platforms    # one zip per platform
    python scripts/build_extension.py --platform linux-x64 # just Linux (what the tests build)

Exit status 0 when every zip was built and validated; the zips' paths are printed.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "blender_manifest.toml"
PACKAGE = ROOT / "golem_addon"
RIG_ASSET = ROOT / "assets" / "hanim_rig.blend"
WHEELS = ROOT / "wheels"
OUT = ROOT / "build" / "extension"

OPENCV = "opencv-python-headless==4.11.0.86"
# Blender platform -> the pip --platform tag whose wheel the registry has for it.
PIP_PLATFORM = {
    "windows-x64": "win_amd64",
    "macos-arm64": "macosx_13_0_arm64",
    "macos-x64": "macosx_13_0_x86_64",
    "linux-x64": "manylinux2014_x86_64",
}
# Blender platform -> (operating system, machine) parts of its wheel's platform tag.
WHEEL_TAG = {
    "windows-x64": ("win", "amd64"),
    "macos-arm64": ("macosx", "arm64"),
    "macos-x64": ("macosx", "x86_64"),
    "linux-x64": ("linux", "x86_64"),
}
# Subpackages of golem_addon that Blender never imports (the headless studio and CLI).
EXCLUDED_SUBPACKAGES = ("studio", "cli")


class BuildError(Exception):
    """A step of the build failed; the message says which and what to do."""


def manifest() -> dict:
    with MANIFEST.open("rb") as fh:
        return tomllib.load(fh)


def wheel_for(platform: str, wheels: list[str]) -> str:
    """The manifest's wheel path (``./wheels/...``) for a Blender platform."""
    system, machine = WHEEL_TAG[platform]

    def fits(wheel: str) -> bool:
        # The platform tag, e.g. "manylinux_2_17_x86_64.manylinux2014_x86_64": its first
        # part names the operating system first and the machine last.
        tag = Path(wheel).name.removesuffix(".whl").split("-")[-1].split(".")[0]
        return system in tag.split("_")[0] and tag.endswith(machine)

    hits = [w for w in wheels if fits(w)]
    if len(hits) != 1:
        raise BuildError(f"the manifest lists {len(hits)} wheels for {platform} (expected 1); "
                         "fix the wheels list in blender_manifest.toml")
    return hits[0]


def download_wheels(platforms: list[str], wheels: list[str], dest: Path = WHEELS,
                    download: bool = True) -> list[Path]:
    """Make sure each platform's wheel is in ``dest``; pip-download the missing ones."""
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for platform in platforms:
        name = Path(wheel_for(platform, wheels)).name
        path = dest / name
        if not path.exists():
            if not download:
                raise BuildError(f"missing wheel {path}; run without --no-download "
                                 "(needs network access to PyPI)")
            print(f"downloading {OPENCV} for {platform} ...", flush=True)
            cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:",
                   "--python-version", "3.11", "--platform", PIP_PLATFORM[platform],
                   "--no-deps", "--dest", str(dest), OPENCV]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise BuildError(f"pip could not download the {platform} wheel: "
                                 f"{proc.stderr.strip()[-400:]}")
            if not path.exists():
                got = sorted(p.name for p in dest.glob("opencv_python_headless-*.whl"))
                raise BuildError(f"pip downloaded a wheel for {platform} whose name is not the "
                                 f"manifest's {name} (found {got}); update blender_manifest.toml")
        out.append(path)
    return out


def _toml_list(key: str, values: list[str]) -> str:
    items = "".join(f'  "{v}",\n' for v in values)
    return f"{key} = [\n{items}]"


def staged_manifest_text(platforms: list[str]) -> str:
    """The repository's manifest with ``platforms`` and ``wheels`` cut to ``platforms``."""
    text = MANIFEST.read_text(encoding="utf-8")
    data = tomllib.loads(text)
    wheels = [wheel_for(p, data["wheels"]) for p in platforms]
    text, n1 = re.subn(r"(?m)^platforms\s*=\s*\[[^\]]*\]", _toml_list("platforms", platforms),
                       text)
    text, n2 = re.subn(r"(?m)^wheels\s*=\s*\[[^\]]*\]", _toml_list("wheels", wheels), text)
    if n1 != 1 or n2 != 1:
        raise BuildError("blender_manifest.toml must have one 'platforms = [...]' and one "
                         "'wheels = [...]' entry")
    staged = tomllib.loads(text)  # still valid TOML, and says what we meant
    assert staged["platforms"] == platforms and staged["wheels"] == wheels
    return text


def _ignore(directory: str, names: list[str]) -> set[str]:
    skip = {n for n in names if n == "__pycache__" or n.startswith(".") or n.endswith(".pyc")}
    if Path(directory).resolve() == PACKAGE.resolve():
        skip |= {n for n in names if n in EXCLUDED_SUBPACKAGES}
    return skip


def stage(platforms: list[str], stage_dir: Path, wheel_dir: Path = WHEELS) -> Path:
    """Assemble the extension's files in ``stage_dir`` (emptied first)."""
    if not RIG_ASSET.exists():
        raise BuildError(f"missing rig asset {RIG_ASSET}; build it first "
                         "(python scripts/build_rig.py)")
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    shutil.copytree(PACKAGE, stage_dir, ignore=_ignore)
    (stage_dir / "blender_manifest.toml").write_text(staged_manifest_text(platforms),
                                                    encoding="utf-8")
    (stage_dir / "assets").mkdir(exist_ok=True)
    shutil.copy2(RIG_ASSET, stage_dir / "assets" / RIG_ASSET.name)
    (stage_dir / "wheels").mkdir(exist_ok=True)
    for platform in platforms:
        name = Path(wheel_for(platform, manifest()["wheels"])).name
        shutil.copy2(wheel_dir / name, stage_dir / "wheels" / name)
    return stage_dir


def blender_ext_script() -> Path:
    """Blender's extension builder/validator script inside the installed ``bpy`` wheel."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError("neither a blender binary nor the bpy module was found; install bpy "
                         "(make test does) or pass --blender /path/to/blender")
    base = Path(next(iter(spec.submodule_search_locations)))
    hits = sorted(glob.glob(str(base / "*" / "scripts/addons_core/bl_pkg/cli/blender_ext.py")))
    if not hits:
        raise BuildError(f"blender_ext.py not found under {base}; reinstall bpy")
    return Path(hits[-1])


def _ext_command(blender: str | None) -> list[str]:
    if blender:
        return [blender, "--factory-startup", "--command", "extension"]
    return [sys.executable, str(blender_ext_script())]


def _run(cmd: list[str], what: str) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    out = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0:
        raise BuildError(f"{what} failed:\n{out}")
    return out


def validate(zip_path: Path, blender: str | None = None) -> str:
    """Run Blender's validator on a built zip; BuildError with its message when it fails."""
    return _run([*_ext_command(blender), "validate", str(zip_path)], f"validating {zip_path.name}")


def build(platforms: list[str] | None = None, *, split: bool = False, out_dir: Path = OUT,
          wheel_dir: Path = WHEELS, download: bool = True, blender: str | None = None,
          verbose: bool = True) -> list[Path]:
    """Download, stage, build and validate; the validated zips' paths."""
    data = manifest()
    platforms = list(platforms or data["platforms"])
    unknown = [p for p in platforms if p not in data["platforms"]]
    if unknown:
        raise BuildError(f"unknown platform(s) {unknown}; choose from {data['platforms']}")
    if blender is None:
        blender = shutil.which("blender")
    download_wheels(platforms, data["wheels"], wheel_dir, download)
    stage_dir = stage(platforms, out_dir / "stage", wheel_dir)
    zips_dir = out_dir / "dist"
    zips_dir.mkdir(parents=True, exist_ok=True)
    for old in zips_dir.glob(f"{data['id']}-*.zip"):
        old.unlink()
    cmd = [*_ext_command(blender), "build", "--source-dir", str(stage_dir),
           "--output-dir", str(zips_dir)]
    if split:
        cmd.append("--split-platforms")
    log = _run(cmd, "Blender's extension builder")
    if verbose:
        print(log.splitlines()[-1] if log else "built", flush=True)
    zips = sorted(zips_dir.glob(f"{data['id']}-*.zip"))
    if not zips:
        raise BuildError(f"the builder wrote no zip into {zips_dir}:\n{log}")
    for z in zips:
        validate(z, blender)
        if verbose:
            print(f"validated {z.relative_to(ROOT) if z.is_relative_to(ROOT) else z} "
                  f"({z.stat().st_size / 1e6:.1f} MB)", flush=True)
    return zips


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--platform", action="append", dest="platforms", metavar="PLATFORM",
                   choices=sorted(PIP_PLATFORM), help="build for this platform only "
                   "(repeatable; default: all the manifest lists)")
    p.add_argument("--split-platforms", action="store_true",
                   help="one zip per platform instead of one zip for all")
    p.add_argument("--out", type=Path, default=OUT, help=f"output folder (default {OUT})")
    p.add_argument("--no-download", action="store_true",
                   help="fail instead of downloading missing wheels")
    p.add_argument("--blender", default=None,
                   help="a blender binary to build with (default: blender on PATH, else the "
                   "builder inside the bpy module)")
    args = p.parse_args(argv)
    try:
        zips = build(args.platforms, split=args.split_platforms, out_dir=args.out,
                     download=not args.no_download, blender=args.blender)
    except BuildError as err:
        print(f"build_extension: error: {err}", file=sys.stderr)
        return 1
    for z in zips:
        print(z)
    return 0


if __name__ == "__main__":
    sys.exit(main())
