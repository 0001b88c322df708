"""Symbolic stereo: 3D accuracy, label errors, occlusion recovery and speed.

``.venv/bin/python -m bench stereo [--quick]``

1. **Stereo alone**, from truth-derived observations (the studio's exact part centres
   projected into both cameras, 0.5 px noise, regions merged where they overlap), with
   four calibrations: projective from the studio's 18 markers (``calib_points.json``),
   projective from the studio's chessboard views (the board route), affine from the same
   18 markers spread over the whole 3 x 3 m floor (the paper's model, globally), and affine
   from markers in the take's own working volume (how the paper's model is meant to be
   used: calibrated where the performer moves). The error is the median over the motion
   frames of the distance to the truth part centres.
2. **Label errors and recovery** under injected 2D tracker errors: after every merge the
   labels come out exchanged with probability 0.3, plus spontaneous one-view swaps every
   ~4 s. Swapped frames (hands or feet exchanged in 3D) and hand-hand occlusion events
   recovered within 30 frames.
3. **End to end**: studio takes written as lossless videos and run through
   ``golem track``'s pipeline (sources -> real 2D tracker -> stereo): error against the
   truth centres (the tracker measures the *visible* region's centroid, which biases 3D a
   little; the table also gives the error of triangulating the truth visible centroids),
   label errors, and the frame rate with its breakdown (decoding measured separately).
4. **Speed** of stereo + label check + 3D filter per frame pair (CPU time).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from bench.stereo_views import (
    ErrorModel,
    label_errors,
    make_trackers,
    occlusion_events,
    recovery_frames,
)
from bench.table import Table
from golem_addon.body.skeleton import part_centres
from golem_addon.studio import StudioConfig, render_board_views, render_take, studio_cameras
from golem_addon.studio.calib import calibration_points
from golem_addon.studio.mocap import resolve_motion
from golem_addon.tracking.calibration import (
    calibrate_board,
    calibrate_points,
    detect_board_views,
)
from golem_addon.tracking.stereo import StereoSolver
from golem_addon.tracking.types import HANDS, HEAD, L_HAND, R_HAND

MOTIONS = ("side_steps", "wave", "hands_cross", "hand_face", "turn", "walk_depth",
           "mocap_07_01", "mocap_16_18", "mocap_143_33", "mocap_143_30", "mocap_115_06")
QUICK = ("side_steps", "hands_cross", "walk_depth", "mocap_143_33")
FPS = 30.0
GROUPS = {"head": [HEAD], "hands": list(HANDS), "feet": [3, 4]}


def _truth(motion: str, seconds: float | None, config: StudioConfig):
    pm = resolve_motion(motion, config, seconds)
    return part_centres(pm.motion, pm.height), pm.height


def _calibrations(config: StudioConfig, cams, local_box=None) -> dict:
    X = calibration_points()
    size = (cams[0].size, cams[1].size)
    out = {"projective (markers)": calibrate_points(X, cams[0].project(X), cams[1].project(X),
                                                    size),
           "affine (markers)": calibrate_points(X, cams[0].project(X), cams[1].project(X),
                                                size, model="affine")}
    if local_box is not None:
        lo, hi = local_box
        g = np.stack(np.meshgrid(*[np.linspace(lo[k], hi[k], 3) for k in range(3)],
                                 indexing="ij"), -1).reshape(-1, 3)
        out["affine (local)"] = calibrate_points(g, cams[0].project(g), cams[1].project(g),
                                                 size, model="affine")
    return out


def _board_calibration(config: StudioConfig):
    left, right, _ = render_board_views(config, (9, 6), 0.12, 16)
    lv, rv, sizes = detect_board_views(zip(left, right, strict=True), (9, 6))
    return calibrate_board(lv, rv, (9, 6), 0.12, sizes=sizes)


def _solve(calib, height, trackers, n, timing=None):
    solver = StereoSolver(calib, height=height)
    out = np.full((n, 5, 3), np.nan)
    st = np.zeros((n, 5), np.int8)
    cpu = 0.0
    for i in range(n):
        obs = trackers[0].track(i), trackers[1].track(i)
        t0 = time.process_time()
        r = solver.solve(*obs)
        cpu += time.process_time() - t0
        for side, a, b in r.swaps:
            trackers[side].swap_labels(a, b)
        out[i], st[i] = r.body.positions, r.body.states
    if timing is not None:
        timing.append((cpu, n))
    return out, st


def _errors(out, truth) -> dict:
    e = np.linalg.norm(out - truth, axis=-1)
    res = {g: float(np.nanmedian(e[:, idx])) * 100 for g, idx in GROUPS.items()}
    res["all"] = float(np.nanmedian(e)) * 100
    return res


def _recovery(cams, truth, out) -> tuple[int, int]:
    bad = label_errors(out, truth)
    events = occlusion_events(cams, truth, L_HAND, R_HAND)
    ok = sum(1 for _, stop in events if (k := recovery_frames(bad, stop)) is not None and k <= 30)
    return ok, len(events)


def _depth_kind(truth) -> str:
    y = truth[:, HEAD, 1]
    return "varying" if np.nanmax(y) - np.nanmin(y) > 0.4 else "constant"


def run(quick: bool = False) -> list:
    config = StudioConfig()
    cams = studio_cameras(config)
    motions = QUICK if quick else MOTIONS
    seconds = 6.0 if quick else 20.0
    timing: list = []

    acc = Table("Stereo alone: median 3D error (cm) from truth-derived observations "
                "(0.5 px noise, merges)",
                ["motion", "depth", "calibration", "head", "hands", "feet", "all", "swaps %"])
    lab = Table("Label errors under injected 2D errors (swap after merge p=0.3, one-view "
                "swaps), projective (markers)",
                ["motion", "frames", "injected", "swapped frames %", "hand-hand events",
                 "recovered <= 30 frames", "all (cm)"])
    board = _board_calibration(config)
    for motion in motions:
        truth, height = _truth(motion, None if motion.startswith("mocap") else seconds, config)
        n = len(truth)
        pts = truth.reshape(-1, 3)
        box = (np.nanmin(pts, 0) - 0.1, np.nanmax(pts, 0) + 0.1)
        calibs = _calibrations(config, cams, box)
        calibs = {**dict(list(calibs.items())[:1]), "projective (board)": board,
                  **dict(list(calibs.items())[1:])}
        kind = _depth_kind(truth)
        for name, calib in calibs.items():
            trk = make_trackers(cams, truth, FPS, ErrorModel(noise_px=0.5, merge=True, seed=1))
            out, _ = _solve(calib, height, trk, n, timing)
            e = _errors(out, truth)
            acc.add(motion, kind, name, e["head"], e["hands"], e["feet"], e["all"],
                    100 * float(label_errors(out, truth).mean()))
        swaps = [(f, s, g) for k, f in enumerate(range(60, n, 120))
                 for s, g in [((k % 2), ("hands", "feet")[(k // 2) % 2])]]
        trk = make_trackers(cams, truth, FPS, ErrorModel(noise_px=0.5, merge=True,
                                                         p_swap_after_merge=0.3, swaps=swaps,
                                                         seed=2))
        out, _ = _solve(calibs["projective (markers)"], height, trk, n, timing)
        ok, events = _recovery(cams, truth, out)
        lab.add(motion, n, len(trk[0].injected) + len(trk[1].injected),
                100 * float(label_errors(out, truth).mean()), events, f"{ok}/{events}",
                _errors(out, truth)["all"])
    acc.notes += ["paper Table 2 (affine): 3.3-3.6 cm at constant depth, 10.3-11.0 cm at "
                  "varying depth", "targets: projective <= 2 cm constant / <= 3 cm varying "
                  "depth; affine <= 3.5 cm constant depth",
                  "affine (local): 27 markers on a grid over the take's working volume"]
    lab.notes += ["targets: swapped frames <= 0.5 %; hand-hand occlusions recovered within "
                  "30 frames in 100 % of events"]
    tables = [acc, lab, _end_to_end(config, motions, 4.0 if quick else 10.0)]
    cpu, frames = map(sum, zip(*timing, strict=True))
    speed = Table("Speed: stereo + label check + 3D filter per frame pair",
                  ["frames", "CPU us/frame", "target us"])
    speed.add(frames, 1e6 * cpu / frames, 200)
    speed.notes.append("CPU time (time.process_time) of StereoSolver.solve; the machine is "
                       "shared, so wall times vary more")
    tables.append(speed)
    return tables


def _end_to_end(config: StudioConfig, motions, seconds: float) -> Table:
    from golem_addon.cli.track import track_source
    from golem_addon.studio import write_take
    from golem_addon.tracking.sources import open_stereo

    t = Table("End to end (sources -> real 2D tracker -> stereo), projective (markers), "
              f"{config.size[0]}x{config.size[1]}",
              ["motion", "frames", "all (cm)", "head", "hands", "feet",
               "visible-centroid floor (cm)", "swaps %", "lost %", "pairs/s",
               "decode ms", "track L+R ms", "stereo ms"])
    cams = studio_cameras(config)
    X = calibration_points()
    calib = calibrate_points(X, cams[0].project(X), cams[1].project(X),
                             (cams[0].size, cams[1].size))
    for motion in motions:
        take = render_take(motion, None if motion.startswith("mocap") else seconds, config)
        with tempfile.TemporaryDirectory() as tmp:
            paths = write_take(take, Path(tmp))
            with open_stereo(paths["left"], paths["right"]) as src:
                t0 = time.perf_counter()
                n_dec = sum(1 for _ in src.frames(0, None))
                decode = (time.perf_counter() - t0) / n_dec
                run = track_source(src, calib, take.ranges["background"],
                                   take.ranges["reference"])
        idx = np.array([r.index for r in run.results])
        out = np.array([r.body.positions for r in run.results])
        states = np.array([r.body.states for r in run.results])
        m0 = take.ranges["motion"][0]
        keep = idx >= m0
        truth = take.truth.parts[idx[keep]]
        e = _errors(out[keep], truth)
        vis = take.truth.centroid[idx[keep]]
        Xv, _ = calib.triangulate(vis[:, 0].reshape(-1, 2), vis[:, 1].reshape(-1, 2))
        floor = _errors(Xv.reshape(-1, 5, 3), truth)["all"]
        n = len(run.results)
        tm = run.times
        t.add(motion, int(keep.sum()), e["all"], e["head"], e["hands"], e["feet"], floor,
              100 * float(label_errors(out[keep], truth).mean()),
              100 * float((states[keep] == 2).mean()), run.fps, 1000 * decode,
              1000 * (tm["track_left"] + tm["track_right"]) / n, 1000 * tm["stereo"] / n)
    t.notes += ["pairs/s: the tracked frames through the whole pipeline, decoding included "
                "(target >= 100 pairs/s); decode: reading one pair alone",
                "visible-centroid floor: triangulating the truth visible-region centroids "
                "(what a perfect 2D tracker measures)"]
    return t
