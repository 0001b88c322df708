"""``make demo``: Golem's main job on the bundled synthetic sample take, results in out/.

The sample take is rendered deterministically by the synthetic studio (seed 0), so no
camera is needed. The demo then runs exactly the commands a user would run:

    golem studio render demo --codec mjpg -o out/sample
    golem calibrate points out/sample/calib_points.json -o out/calib.json
    golem track out/sample/left.avi out/sample/right.avi --calib out/calib.json \
        --background A:B --reference C:D -o out --blend out/take.blend \
        --fbx out/take.fbx --bvh out/take.bvh

and finally compares what was tracked with the studio's ground truth (``out/report.txt``)
and draws what the tracker sees on one frame (``out/overlay.png``).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from golem_addon.cli import main as golem  # noqa: E402
from golem_addon.tracking.types import PARTS  # noqa: E402


def run(*args: str) -> None:
    print("$ golem " + " ".join(shlex.quote(a) for a in args), flush=True)
    rc = golem(list(args))
    if rc:
        raise SystemExit(f"demo: 'golem {args[0]}' failed with exit status {rc}")


def report(out: Path, sample: Path) -> str:
    """Accuracy of the run against the studio's truth, as a small text table."""
    from golem_addon.body.skeleton import JOINTS
    from golem_addon.takefiles import read_joints, read_positions

    truth = np.load(sample / "truth.npz")
    frames, pos, states = read_positions(out / "positions.csv")
    err = np.linalg.norm(pos - truth["parts"][frames], axis=-1) * 100
    lines = ["Golem demo: tracked vs the studio's ground truth", "",
             "3D part positions (cm)    median   p90   tracked",
             "-----------------------------------------------"]
    for p, name in enumerate(PARTS):
        e = err[:, p][np.isfinite(err[:, p])]
        tracked = np.mean(states[:, p] == 0) * 100
        lines.append(f"{name:24s}{np.median(e):8.2f}{np.percentile(e, 90):7.2f}"
                     f"{tracked:8.1f}%")
    jf, joints = read_joints(out / "joints.csv")
    jerr = np.linalg.norm(joints - truth["joints"][jf], axis=-1) * 100
    lines += ["", f"H-Anim joints: MPJPE {np.nanmean(jerr):.2f} cm over {len(jf)} frames "
              f"and {len(JOINTS)} joints"]
    return "\n".join(lines) + "\n"


def overlay(out: Path, sample: Path, meta: dict) -> Path:
    """What the tracker sees on one motion frame of both views (the paper's figure 4)."""
    import cv2

    from golem_addon.tracking.overlay import draw_overlay
    from golem_addon.tracking.pipeline import learn_models, make_trackers
    from golem_addon.tracking.sources import open_stereo

    r = meta["ranges"]
    with open_stereo(sample / "left.avi", sample / "right.avi") as src:
        models = learn_models(src, tuple(r["background"]), tuple(r["reference"]))
        trackers = make_trackers(models)
        a, b = r["motion"]
        show = a + (b - a) // 2
        views = []
        for pair in src.frames(r["reference"][0], show + 1):
            obs = [t.track(pair.view(s), pair.index, pair.timestamp, debug=pair.index == show)
                   for s, t in enumerate(trackers)]
        views = [draw_overlay(pair.view(s), obs[s]) for s in range(2)]
    path = out / "overlay.png"
    cv2.imwrite(str(path), np.hstack(views))
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="out", help="output folder (default: out)")
    args = p.parse_args(argv)
    out = Path(args.out)
    sample = out / "sample"
    run("studio", "render", "demo", "--codec", "mjpg", "-o", str(sample))
    meta = json.loads((sample / "take.json").read_text())
    r = meta["ranges"]
    run("calibrate", "points", str(sample / "calib_points.json"), "-o", str(out / "calib.json"))
    run("track", str(sample / "left.avi"), str(sample / "right.avi"),
        "--calib", str(out / "calib.json"),
        "--background", "{}:{}".format(*r["background"]),
        "--reference", "{}:{}".format(*r["reference"]),
        "-o", str(out), "--blend", str(out / "take.blend"),
        "--fbx", str(out / "take.fbx"), "--bvh", str(out / "take.bvh"))
    text = report(out, sample)
    (out / "report.txt").write_text(text)
    print(text)
    print(f"wrote {overlay(out, sample, meta)}")
    print(f"demo: all results are in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
