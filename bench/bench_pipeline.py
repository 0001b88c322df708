"""The whole job, end to end: studio videos -> ``golem track``'s pipeline -> poses.

``python -m bench pipeline`` (``--quick``: fewer and shorter takes). For each motion the
studio renders a take, writes it as MJPG videos (what webcams deliver) and its known
calibration points; the projective calibration is made from those points; then
``golem_addon.cli.track.track_source`` runs exactly what ``golem track`` runs (frame
sources with decoding, background and performer learning, the 2D trackers, symbolic stereo
with the label checks and the 3D filter, One-Euro smoothing and the IK). Tables:

1. Accuracy from tracked input (issue 5: "from tracked input (the full pipeline): report
   the same figures; target MPJPE at most 6 cm"): MPJPE, knee and elbow flexion error,
   heading error, measured height; plus the median 3D error of the five parts.
2. Speed: frame pairs per second end to end (decoding included) and milliseconds per
   stage per frame pair.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from bench.bench_body import ACCURACY_COLUMNS, accuracy_row, compare_joints
from bench.table import Table
from golem_addon.cli.track import track_source
from golem_addon.studio import StudioConfig, render_take, write_take
from golem_addon.tracking.calibration import calibrate_points, load_points
from golem_addon.tracking.sources import open_stereo
from golem_addon.tracking.types import PARTS

MOTIONS = ("walk_depth", "side_steps", "wave", "hands_cross", "hand_face", "turn",
           "mocap_07_01", "mocap_16_18", "mocap_143_33", "mocap_143_30", "mocap_115_06")
QUICK = ("walk_depth", "wave", "mocap_143_33")


def track_take(motion: str, seconds: float | None, config: StudioConfig, folder: Path):
    take = render_take(motion, seconds, config)
    paths = write_take(take, folder, codec="mjpg")
    xyz, uvl, uvr, _ = load_points(paths["calib_points"])
    calib = calibrate_points(xyz, uvl, uvr, (config.size, config.size))
    with open_stereo(paths["left"], paths["right"]) as src:
        run = track_source(src, calib, take.ranges["background"], take.ranges["reference"])
    return take, run


def run(quick: bool = False) -> list[Table]:
    config = StudioConfig()
    motions = QUICK if quick else MOTIONS
    seconds = 4.0 if quick else None
    acc = Table("Whole pipeline: IK from tracked input (640x480 MJPG videos, projective "
                "calibration from the take's points)",
                [*ACCURACY_COLUMNS[:-1], *(f"{p} cm" for p in PARTS)])
    speed = Table("Whole pipeline: speed (decoding included)",
                  ["take", "pairs", "pairs/s", "track L ms", "track R ms", "stereo ms",
                   "pose ms", "other ms"])
    with tempfile.TemporaryDirectory(prefix="golem-bench-pipeline-") as tmp:
        for motion in motions:
            take, tr = track_take(motion, seconds, config, Path(tmp) / motion)
            frames = np.array([r.index for r in tr.results])
            motion_start = take.ranges["reference"][1]
            keep = frames >= motion_start
            solved = np.array([r.pose.joints for r in tr.results])[keep]
            truth = take.truth.joints[frames[keep]]
            ev = compare_joints(solved, truth, height=tr.body.height,
                                height_true=float(take.truth.height))
            pos = np.array([r.body.positions for r in tr.results])[keep]
            perr = np.linalg.norm(pos - take.truth.parts[frames[keep]], axis=-1) * 100
            acc.add(*accuracy_row(motion, ev)[:-1],
                    *(float(np.nanmedian(perr[:, p])) for p in range(len(PARTS))))
            n = len(tr.results)
            ms = {k: 1000 * v / n for k, v in tr.times.items()}
            other = 1000 * tr.wall / n - sum(ms.values())
            speed.add(motion, n, tr.fps, ms["track_left"], ms["track_right"], ms["stereo"],
                      ms["pose"], other)
    acc.notes += [
        "Errors on the frames after the reference pose (the transition and the motion), "
        "against the studio's truth joints and part centres.",
        "Target (issue 5): MPJPE <= 6 cm from tracked input.",
    ]
    speed.notes += [
        "'other': decoding the two MJPG streams (in the sources' reader threads) and "
        "bookkeeping. Target (issue 4): golem track >= 100 frame pairs/s at 640x480.",
    ]
    return [acc, speed]
