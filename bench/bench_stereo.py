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
   ~4 s, over five seeds of the error model; merged parts are reported as ``Tracker2D``
   reports them (PREDICTED, with their region's ``merged`` id), once both at the region's
   centroid and once each at its own position (2 px noise), as ``Tracker2D`` estimates
   them.
   Swapped frames (hands or feet exchanged in 3D) and hand-hand occlusion events
   recovered within 30 frames.
3. **End to end**: studio takes written as lossless videos and run through
   ``golem track``'s pipeline (sources -> real 2D tracker -> stereo): error against the
   truth centres (the tracker measures the *visible* region's centroid, which biases 3D a
   little; the table also gives the error of triangulating the truth visible centroids),
   label errors, and the frame rate with its breakdown (decoding measured separately).
4. **Speed** of stereo + label check + 3D filter per frame pair (CPU time of the solver's
   thread, independent of OpenBLAS's thread count).
5. **The paper's Table 2 protocol**: one body part moved along a known trajectory (a rigid
   translation), at constant depth and at varying depth, triangulated from its exact
   projections and with 0.5 px noise, at 640x480 and at the paper's 160x120, with the affine
   model calibrated where the part moves and with the projective model. The paper's 3.5 cm
   at constant depth is a single part's error on such a trajectory; section 1 measures whole
   bodies, head to feet, over the motion.

Subsets while iterating (the full run takes about ten minutes): ``GOLEM_BENCH_MOTIONS``
(comma-separated motion names) and ``GOLEM_BENCH_STEREO`` (comma-separated sections among
``accuracy``, ``labels``, ``e2e``, ``speed``, ``protocol``), e.g.
``GOLEM_BENCH_STEREO=labels,speed GOLEM_BENCH_MOTIONS=hands_cross .venv/bin/python -m bench
stereo``.
"""

from __future__ import annotations

import os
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
from golem_addon.errors import GolemError
from golem_addon.studio import StudioConfig, render_board_views, render_take, studio_cameras
from golem_addon.studio.calib import calibration_points
from golem_addon.studio.mocap import resolve_motion
from golem_addon.tracking.calibration import (
    calibrate_board,
    calibrate_points,
    detect_board_views,
)
from golem_addon.tracking.hindsight import correct_labels
from golem_addon.tracking.stereo import StereoSolver
from golem_addon.tracking.types import HANDS, HEAD, L_HAND, R_HAND

MOTIONS = ("side_steps", "wave", "hands_cross", "hand_face", "turn", "walk_depth",
           "mocap_07_01", "mocap_16_18", "mocap_143_33", "mocap_143_30", "mocap_115_06")
QUICK = ("side_steps", "hands_cross", "walk_depth", "mocap_143_33")
FPS = 30.0
LABEL_SEEDS = (2, 3, 4, 5, 6)  # error-model seeds of the label section (seed 2 first)
GROUPS = {"head": [HEAD], "hands": list(HANDS), "feet": [3, 4]}


def _truth(motion: str, seconds: float | None, config: StudioConfig):
    """Part centres of a take as the studio renders it: the reference pose (1 s), the
    transition, then the motion; and the index where the motion starts."""
    pm = resolve_motion(motion, config, seconds)
    joints = np.concatenate([np.repeat(pm.reference[None], int(config.reference_frames), 0),
                             pm.transition, pm.motion])
    return part_centres(joints, pm.height), pm.height, len(joints) - len(pm.motion)


def _calibrations(config: StudioConfig, cams, local_box=None) -> dict:
    X = calibration_points()
    size = (cams[0].size, cams[1].size)
    out = {"projective (markers)": calibrate_points(X, cams[0].project(X), cams[1].project(X),
                                                    size),
           "affine (markers)": calibrate_points(X, cams[0].project(X), cams[1].project(X),
                                                size, model="affine")}
    if local_box is not None:
        out["affine (local)"] = _local_affine(cams, local_box)
    return out


def _local_affine(cams, box, min_extent: float = 1.0):
    """The affine model calibrated from the markers of a 3x3x3 grid over ``box`` (lo, hi),
    widened to at least ``min_extent`` m along each axis, that both cameras see (a marker
    outside an image could not be measured). Without the widening a take at constant depth
    gets a grid a few cm deep: the fit then barely sees depth and triangulates it badly
    (side_steps: 35 cm instead of 32, wave 7.3 cm instead of 4.2)."""
    lo, hi = box
    mid, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 0.5 * min_extent)
    lo, hi = mid - half, mid + half
    g = np.stack(np.meshgrid(*[np.linspace(lo[k], hi[k], 3) for k in range(3)],
                             indexing="ij"), -1).reshape(-1, 3)
    uv = [c.project(g) for c in cams]
    w, h = cams[0].size
    seen = np.all([(u[:, 0] >= 0) & (u[:, 0] <= w - 1) & (u[:, 1] >= 0) & (u[:, 1] <= h - 1)
                   for u in uv], axis=0)
    return calibrate_points(g[seen], uv[0][seen], uv[1][seen], (cams[0].size, cams[1].size),
                            model="affine")


def _board_calibration(config: StudioConfig):
    left, right, _ = render_board_views(config, (9, 6), 0.12, 16)
    lv, rv, sizes = detect_board_views(zip(left, right, strict=True), (9, 6))
    return calibrate_board(lv, rv, (9, 6), 0.12, sizes=sizes)


def _solve(calib, height, trackers, n, timing=None):
    solver = StereoSolver(calib, height=height)
    if timing is not None:
        # let OpenBLAS's helper threads, woken by the calibration and the trackers' set-up,
        # go back to sleep: spinning on the other core, they slow this one's timed frames
        time.sleep(0.3)
    out = np.full((n, 5, 3), np.nan)
    st = np.zeros((n, 5), np.int8)
    cpu = 0.0
    results = []
    for i in range(n):
        obs = trackers[0].track(i), trackers[1].track(i)
        t0 = time.thread_time()
        r = solver.solve(*obs)
        cpu += time.thread_time() - t0
        for side, a, b in r.swaps:
            trackers[side].swap_labels(a, b)
        out[i], st[i] = r.body.positions, r.body.states
        results.append(r)
    if timing is not None:
        timing.append((cpu, n))
    return out, st, results


def label_trackers(cams, truth, m0: int, seed: int, merged_px: float | None = None):
    """The label section's synthetic 2D trackers for a take's ``truth`` (motion from frame
    ``m0``): labels exchanged after a merge with probability 0.3, a one-view swap every 4 s
    (hands and feet, left and right view in turn), merged parts as ``Tracker2D`` reports
    them (at the region's centroid, or at their own estimates with ``merged_px`` noise)."""
    swaps = [(f, k % 2, ("hands", "feet")[(k // 2) % 2])
             for k, f in enumerate(range(m0 + 30, len(truth), 120))]
    return make_trackers(cams, truth, FPS, ErrorModel(
        noise_px=0.5, merge=True, tracker2d_merges=True, merged_px=merged_px,
        p_swap_after_merge=0.3, swaps=swaps, seed=seed))


def _hindsight(results) -> np.ndarray:
    """The positions (T, 5, 3) ``golem track`` writes: the labels with hindsight."""
    return np.array([b.positions for b in correct_labels(results)[0]])


def _errors(out, truth) -> dict:
    e = np.linalg.norm(out - truth, axis=-1)
    res = {g: float(np.nanmedian(e[:, idx])) * 100 for g, idx in GROUPS.items()}
    res["all"] = float(np.nanmedian(e)) * 100
    return res


def _model_error(calib, cams, truth) -> float:
    """Median 3D error (cm) of the part centres triangulated from their exact pixels: the
    calibration model's own error, no noise, no tracking (0 where the model is exact)."""
    pts = truth.reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    X, _ = calib.triangulate(cams[0].project(pts), cams[1].project(pts))
    return 100 * float(np.median(np.linalg.norm(X - pts, axis=1)))


def _recovery(cams, truth, out) -> tuple[int, int]:
    """Hand-hand occlusion events (regions overlapping in a view) that end at least 30
    frames before the take does, and how many of them had their labels right within 30
    frames of the end (and for 10 frames in a row)."""
    bad = label_errors(out, truth)
    events = [e for e in occlusion_events(cams, truth, L_HAND, R_HAND)
              if e[1] + 30 <= len(truth)]
    ok = sum(1 for _, stop in events if (k := recovery_frames(bad, stop)) is not None and k <= 30)
    return ok, len(events)


def _depth_kind(truth) -> str:
    y = truth[:, HEAD, 1]
    return "varying" if np.nanmax(y) - np.nanmin(y) > 0.4 else "constant"


SECTIONS = ("accuracy", "labels", "e2e", "speed", "protocol")
# The paper's Table 2 protocol (section 5): one part's trajectories through the studio's
# centre at the part's height (head 1.6 m, hand 1.2 m, foot 0.06 m), 300 points each; at
# constant depth parallel to the cameras' baseline (y = 0), at varying depth towards the
# cameras: (part, depth, trajectory(s) for s in [0, 1] -> (x, y, z)).
_HEIGHTS = {"head": 1.6, "hand": 1.2, "foot": 0.06}


def _line(part: str, dx: float, dy: float):
    z = _HEIGHTS[part]
    return lambda s: (dx * (s - 0.5), dy * (s - 0.5), z + 0 * s)


PROTOCOL_PATHS = {
    "head, lateral line 1 m": ("head", "constant", _line("head", 1.0, 0.0)),
    "hand, lateral line 1 m": ("hand", "constant", _line("hand", 1.0, 0.0)),
    "hand, circle 0.6 m across": ("hand", "constant", lambda s: (
        0.3 * np.cos(2 * np.pi * s), 0 * s, 1.2 + 0.3 * np.sin(2 * np.pi * s))),
    "hand, lateral line 1.5 m": ("hand", "constant", _line("hand", 1.5, 0.0)),
    "foot, lateral line 1 m": ("foot", "constant", _line("foot", 1.0, 0.0)),
    "head, depth line 2 m": ("head", "varying", _line("head", 0.0, 2.0)),
    "hand, depth line 1 m": ("hand", "varying", _line("hand", 0.0, 1.0)),
    "hand, depth line 2 m": ("hand", "varying", _line("hand", 0.0, 2.0)),
    "foot, depth line 2 m": ("foot", "varying", _line("foot", 0.0, 2.0)),
}
PROTOCOL_SIZES = ((640, 480), (160, 120))



def _selection(quick: bool) -> tuple[tuple[str, ...], set[str]]:
    motions = QUICK if quick else MOTIONS
    if os.environ.get("GOLEM_BENCH_MOTIONS"):
        motions = tuple(m.strip() for m in os.environ["GOLEM_BENCH_MOTIONS"].split(",")
                        if m.strip())
    sections = set(SECTIONS)
    if os.environ.get("GOLEM_BENCH_STEREO"):
        sections = {x.strip() for x in os.environ["GOLEM_BENCH_STEREO"].split(",")}
        unknown = sections - set(SECTIONS)
        if unknown:
            raise SystemExit(f"GOLEM_BENCH_STEREO: unknown section(s) {sorted(unknown)}; "
                             f"choose among {', '.join(SECTIONS)}")
    return motions, sections


def run(quick: bool = False) -> list:
    config = StudioConfig()
    cams = studio_cameras(config)
    motions, sections = _selection(quick)
    seconds = 6.0 if quick else 20.0
    timing: list = []

    acc = Table("Stereo alone: median 3D error (cm) from truth-derived observations "
                "(0.5 px noise, merges)",
                ["motion", "depth", "calibration", "head", "hands", "feet", "all", "swaps %",
                 "exact pixels, all"])
    lab = Table("Label errors under injected 2D errors (swap after merge p=0.3, one-view "
                f"swaps), projective (markers), {len(LABEL_SEEDS)} error seeds",
                ["motion", "merged parts at", "frames", "injected",
                 "live: swapped frames % (seed 2)",
                 "mean % (seeds)", "worst seed %", "hand-hand events",
                 "recovered <= 30 frames", "golem track: mean %", "worst %",
                 "recovered", "all (cm)"])
    board = _board_calibration(config) if "accuracy" in sections else None
    for motion in motions:
        truth, height, m0 = _truth(motion, None if motion.startswith("mocap") else seconds,
                                   config)
        n = len(truth)
        tm = truth[m0:]  # scored: the motion frames
        pts = tm.reshape(-1, 3)
        box = (np.nanmin(pts, 0) - 0.1, np.nanmax(pts, 0) + 0.1)
        calibs = _calibrations(config, cams, box)
        if "accuracy" in sections:
            calibs = {**dict(list(calibs.items())[:1]), "projective (board)": board,
                      **dict(list(calibs.items())[1:])}
            kind = _depth_kind(tm)
            for name, calib in calibs.items():
                trk = make_trackers(cams, truth, FPS, ErrorModel(noise_px=0.5, merge=True,
                                                                 seed=1))
                out = _solve(calib, height, trk, n, timing)[0][m0:]
                e = _errors(out, tm)
                acc.add(motion, kind, name, e["head"], e["hands"], e["feet"], e["all"],
                        100 * float(label_errors(out, tm).mean()), _model_error(calib, cams, tm))
        if not sections & {"labels", "speed"}:
            continue
        for where, merged_px in (("centroid", None), ("own (2 px)", 2.0)):
            rates, injected, ok, events, err = [], 0, 0, 0, []
            off_rates, off_ok = [], 0
            for seed in LABEL_SEEDS:
                trk = label_trackers(cams, truth, m0, seed, merged_px)
                out, _, results = _solve(calibs["projective (markers)"], height, trk, n,
                                         timing)
                out, off = out[m0:], _hindsight(results)[m0:]
                k, e = _recovery(cams, tm, out)
                ok, events = ok + k, events + e
                off_ok += _recovery(cams, tm, off)[0]
                rates.append(100 * float(label_errors(out, tm).mean()))
                off_rates.append(100 * float(label_errors(off, tm).mean()))
                injected += len(trk[0].injected) + len(trk[1].injected)
                err.append(_errors(out, tm)["all"])
            lab.add(motion, where, n - m0, injected, rates[0], float(np.mean(rates)),
                    max(rates), events, f"{ok}/{events}", float(np.mean(off_rates)),
                    max(off_rates), f"{off_ok}/{events}", float(np.median(err)))
    acc.notes += ["paper Table 2 (affine): 3.3-3.6 cm at constant depth, 10.3-11.0 cm at "
                  "varying depth", "targets: projective <= 2 cm constant / <= 3 cm varying "
                  "depth; affine <= 3.5 cm constant depth",
                  "affine (local): markers on a 3x3x3 grid over the take's working volume, at "
                  "least 1 m along each axis (those both cameras see); the affine camera's "
                  "error grows with the volume's width: side_steps crosses 3 m",
                  "exact pixels, all (cm): the part centres triangulated from their exact "
                  "projections, no noise and no tracking: the calibration model's own error. "
                  "The paper has it null at constant depth ('the stereo computation solution "
                  "being the same as with the full perspective model'); with the studio's "
                  "cameras 60 degrees apart, a take at constant depth from the rig still "
                  "moves up to 0.75 m in depth from each camera for every 1.5 m across",
                  "each take starts with the studio's 1 s reference pose and transition; "
                  "errors over the motion frames",
                  "truth-derived: exact part centres projected, 0.5 px noise, overlapping "
                  "regions merged (both parts report the merged centroid)",
                  "swaps %: frames whose hands or feet lie nearer the other side's truth; "
                  "under the affine model at varying depth that mostly measures its "
                  "position error (tens of cm), not the solver's label decisions"]
    lab.notes += ["targets: swapped frames <= 0.5 %; hand-hand occlusions recovered within "
                  "30 frames in 100 % of events",
                  "merged parts come as Tracker2D reports them (PREDICTED, with the region's "
                  "merged id): both at the region's centroid, or each at its own position "
                  "with 2 px noise (Tracker2D's own estimate inside the region); the two "
                  "draw different noise, so their seeds differ in which merges come out "
                  "exchanged",
                  "live: each frame's labels as the solver outputs them when the frame "
                  "arrives (the Blender panel, the recording); golem track: the whole take "
                  "known, the labels with hindsight (tracking.hindsight: where the solver "
                  "changes them, the frames since the 2D trackers exchanged them get the "
                  "adopted labels too)",
                  f"error seeds {', '.join(map(str, LABEL_SEEDS))} (which merges come out "
                  "exchanged); injected, events and recovered are summed over the seeds, "
                  "all (cm) is the median of the seeds' medians"]
    tables = [t for t, name in ((acc, "accuracy"), (lab, "labels")) if name in sections]
    if "protocol" in sections:
        tables.append(_paper_protocol())
    if "e2e" in sections:
        tables.append(_end_to_end(config, motions, 4.0 if quick else 10.0))
    if "speed" not in sections:
        return tables
    cpu, frames = map(sum, zip(*timing, strict=True))
    speed = Table("Speed: stereo + label check + 3D filter per frame pair",
                  ["frames", "CPU us/frame", "numpy add (5,) us", "frame / numpy add",
                   "target us"])
    add = _numpy_add_us()
    speed.add(frames, 1e6 * cpu / frames, add, 1e6 * cpu / frames / add, 200)
    speed.notes += ["CPU time of StereoSolver.solve in its own thread (time.thread_time): "
                    "the solver's few BLAS calls (matrix products of a dozen rows) run in the "
                    "calling thread whatever OPENBLAS_NUM_THREADS says, while process CPU time "
                    "also counts OpenBLAS helper threads spinning after LAPACK or large "
                    "products elsewhere (numpy.linalg.inv of a 3x3 wakes them; the solver makes "
                    "no such call per frame any more: it used to double the figure with 2 BLAS "
                    "threads)",
                    "the 'numpy add' column is the cost of one tiny numpy operation at the same "
                    "time, a yardstick for the machine's load (about 0.5 us on an idle core); "
                    "'frame / numpy add' is the frame's cost in those units, a rough "
                    "host-normalised figure (the yardstick is measured once, after the frames, "
                    "and is noisy itself: 159 in two full runs, 169 and 214 in two speed-only "
                    "runs of the same code)"]
    tables.append(speed)
    return tables


def _paper_protocol(noise_px: float = 0.5, repeats: int = 5) -> Table:
    """The paper's Table 2 protocol (module doc, section 5): per trajectory and image size,
    the median 3D error (cm) from the exact projections (the model's own error) and with
    ``noise_px`` Gaussian noise (``repeats`` draws of the whole trajectory, pooled)."""
    t = Table("The paper's Table 2 protocol: one part along a known trajectory (rigid "
              "translation), median 3D error (cm)",
              ["trajectory", "depth", "image", "affine (local): exact pixels",
               f"affine (local): {noise_px} px noise", f"projective (markers): {noise_px} px "
               "noise", "paper (affine, rigid)"])
    paper = {("head", "constant"): 3.5, ("hand", "constant"): 3.3, ("foot", "constant"): 3.6,
             ("head", "varying"): 10.3, ("hand", "varying"): 10.4, ("foot", "varying"): 11.0}
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, 300)
    X = calibration_points()
    for size in PROTOCOL_SIZES:
        cams = studio_cameras(StudioConfig(size=size))
        projective = calibrate_points(X, cams[0].project(X), cams[1].project(X),
                                      (size, size))
        for name, (part, kind, path) in PROTOCOL_PATHS.items():
            pts = np.stack(path(s), axis=1)
            affine = _local_affine(cams, (pts.min(0) - 0.1, pts.max(0) + 0.1))
            uv = [c.project(pts) for c in cams]
            row = [name, kind, f"{size[0]}x{size[1]}",
                   100 * float(np.median(np.linalg.norm(affine.triangulate(*uv)[0] - pts,
                                                        axis=1)))]
            for calib in (affine, projective):
                err = [np.linalg.norm(calib.triangulate(
                    *[u + rng.normal(0.0, noise_px, u.shape) for u in uv])[0] - pts, axis=1)
                    for _ in range(repeats)]
                row.append(100 * float(np.median(np.concatenate(err))))
            t.add(*row, paper[part, kind])
    t.notes += ["the paper's Table 2 measures one tracked part (head, hand or foot) moving "
                "along a known trajectory (rigid: a translation without change of shape) "
                "with the affine model, at 160x120, with its tracker's 2D errors: 3.3-3.6 cm "
                "at constant depth, 10.3-11.0 cm at varying depth (the non-rigid hand, its "
                "fingers opening and closing, 4.7 / 11.6 cm, is not reproduced here); the "
                "paper gives no trajectory lengths",
                "trajectories through the studio's centre at the part's height (head 1.6 m, "
                "hand 1.2 m, foot 0.06 m); constant depth: parallel to the cameras' "
                "baseline; affine (local): calibrated from "
                "markers on a 3x3x3 grid over the trajectory's box, at least 1 m along each "
                "axis (as in section 1); projective: the studio's 18 markers",
                "section 1 is the issue's measure (head, hands and feet of whole takes): a "
                "body spans 1.7 m in height and the cameras are 60 degrees apart, so the "
                "affine model's own error there is larger than on one part's trajectory"]
    return t


def _numpy_add_us(n: int = 20000) -> float:
    a = np.zeros(5)
    t0 = time.thread_time()
    for _ in range(n):
        a + 1.0
    return 1e6 * (time.thread_time() - t0) / n


def _end_to_end(config: StudioConfig, motions, seconds: float) -> Table:
    from golem_addon.cli.track import track_source
    from golem_addon.studio import write_take
    from golem_addon.tracking.sources import open_stereo

    t = Table("End to end (sources -> real 2D tracker -> stereo), projective (markers), "
              f"{config.size[0]}x{config.size[1]}",
              ["motion", "video", "frames", "all (cm)", "head", "hands", "feet",
               "visible-centroid floor (cm)", "swaps %", "live swaps %",
               "hindsight frames", "lost %", "pairs/s", "decode ms", "track L+R ms",
               "stereo ms"])
    cams = studio_cameras(config)
    X = calibration_points()
    calib = calibrate_points(X, cams[0].project(X), cams[1].project(X),
                             (cams[0].size, cams[1].size))
    for motion in motions:
        take = render_take(motion, None if motion.startswith("mocap") else seconds, config)
        for codec in ("ffv1", "mjpg"):
            with tempfile.TemporaryDirectory() as tmp:
                paths = write_take(take, Path(tmp), codec=codec)
                with open_stereo(paths["left"], paths["right"]) as src:
                    t0 = time.perf_counter()
                    n_dec = sum(1 for _ in src.frames(0, None))
                    decode = (time.perf_counter() - t0) / n_dec
                    try:
                        run = track_source(src, calib, take.ranges["background"],
                                           take.ranges["reference"], keep_live=True)
                    except GolemError as err:  # e.g. learning refuses the lossy frames
                        t.add(motion, codec, "-", f"failed: {err.problem[:60]}", *[""] * 9,
                              1000 * decode, "", "")
                        continue
            idx = np.array([r.index for r in run.results])
            out = np.array([r.body.positions for r in run.results])
            live = np.array([b.positions for b in run.live])
            states = np.array([r.body.states for r in run.results])
            keep = idx >= take.ranges["motion"][0]
            truth = take.truth.parts[idx[keep]]
            e = _errors(out[keep], truth)
            vis = take.truth.centroid[idx[keep]]
            Xv, _ = calib.triangulate(vis[:, 0].reshape(-1, 2), vis[:, 1].reshape(-1, 2))
            floor = _errors(Xv.reshape(-1, 5, 3), truth)["all"]
            n = len(run.results)
            tm = run.times
            t.add(motion, codec, int(keep.sum()), e["all"], e["head"], e["hands"], e["feet"],
                  floor, 100 * float(label_errors(out[keep], truth).mean()),
                  100 * float(label_errors(live[keep], truth).mean()), run.hindsight,
                  100 * float((states[keep] == 2).mean()), run.fps, 1000 * decode,
                  1000 * (tm["track_left"] + tm["track_right"]) / n, 1000 * tm["stereo"] / n)
    t.notes += ["swaps %: what golem track writes (with hindsight); live swaps %: each "
                "frame as output when it arrived; hindsight frames: how many it corrected",
                "pairs/s: the tracked frames through the whole pipeline, decoding included "
                "(target >= 100 pairs/s); decode: reading one pair alone; ffv1 is the "
                "studio's lossless codec (slow to decode), mjpg what webcams deliver",
                "track/stereo ms: wall time per pair inside the pipeline (the decoding "
                "threads share the 2 cores)",
                "visible-centroid floor: triangulating the truth visible-region centroids "
                "(what a perfect 2D tracker measures)"]
    return t
