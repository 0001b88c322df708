"""Body model, IK and smoothing: accuracy against the studio's truth, and speed.

``python -m bench body`` (``--quick``: fewer takes and repetitions). Tables:

1. IK from perfect part centres (the studio's truth head/hands/feet) on every motion:
   MPJPE, knee and elbow flexion error, heading error, the measured height.
2. The same errors per joint (cm).
3. Smoothing: truth + Gaussian noise, for several One-Euro settings: residual noise,
   jitter (RMS acceleration), lag (cross-correlation of velocities), and the IK's MPJPE.
4. Speed: single-frame IK, smoothing, both (the live path), and the take solve.

The accuracy functions take any ``BodyPoints`` sequence (or a positions array) and the
truth joints, so the same figures can be reported on tracked input::

    from bench.bench_body import evaluate, accuracy_row
    result = evaluate(points, truth_joints, reference=slice(0, 30))
    row = accuracy_row("my take", result)   # columns: ACCURACY_COLUMNS
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bench.table import Table
from golem_addon.body.height import measure_height
from golem_addon.body.ik import BodySolver, SolverConfig, heading_of_joints
from golem_addon.body.skeleton import JOINT_INDEX, JOINTS, Skeleton, skeleton_for_height
from golem_addon.body.smoothing import OneEuroParams, PointSmoother, smooth_positions
from golem_addon.studio import MotionTruth, StudioConfig, motion_truth
from golem_addon.tracking.types import BodyPoints

J = JOINT_INDEX
MOTIONS = ("walk_depth", "side_steps", "wave", "hands_cross", "hand_face", "turn",
           "mocap_07_01", "mocap_16_18", "mocap_143_33", "mocap_143_30", "mocap_115_06")
QUICK = ("walk_depth", "wave", "turn", "mocap_16_18", "mocap_115_06")
SMOOTHING_SETTINGS = ((0.5, 1.0), (0.5, 4.0), (1.0, 1.0), (1.0, 2.0), (1.0, 4.0), (1.5, 4.0),
                      (2.0, 4.0), (1.0, 8.0))
FLEXION = {"knee": ("hip", "knee", "talocrural"), "elbow": ("shoulder", "elbow", "radiocarpal")}
ACCURACY_COLUMNS = ["take", "frames", "H true m", "H meas m", "MPJPE cm", "p95 cm",
                    "knee deg", "elbow deg", "heading med", "heading p90", "reach miss cm"]


def studio_truth(name: str, config: StudioConfig | None = None) -> MotionTruth:
    """The truth of a studio take of ``name`` from its reference pose on (no rendering)."""
    return motion_truth(name, config=config).performer()


def _reference(mt: MotionTruth) -> slice:
    return slice(*mt.ranges["reference"])


@dataclass
class Evaluation:
    height_true: float | None
    height: float
    frames: int
    error: np.ndarray  # (T, 18) joint-centre error, m (evaluated frames only)
    flexion_error: dict[str, np.ndarray]  # "l_knee" ... -> (T,) |solved - truth|, degrees
    heading_error: np.ndarray  # (T,) degrees
    residuals: np.ndarray  # (T, 4) m


def _flexion(joints: np.ndarray, side: str, names: tuple[str, str, str]) -> np.ndarray:
    a, b, c = (joints[..., J[side + n], :] for n in names)
    u, v = b - a, c - b
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1),
                                 np.sum(u * v, axis=-1)))


def _positions(points) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(points, np.ndarray):
        return points, np.arange(len(points)) / 30.0
    return (np.array([p.positions for p in points]),
            np.array([p.timestamp for p in points], dtype=np.float64))


def evaluate(points: Sequence[BodyPoints] | np.ndarray, truth_joints: np.ndarray, *,
             reference: slice, timestamps: np.ndarray | None = None,
             height: float | None = None, height_true: float | None = None,
             config: SolverConfig | None = None,
             skeleton: Skeleton | None = None) -> Evaluation:
    """Solve ``points`` (any source) and compare with ``truth_joints`` (T, 18, 3).

    The performer's height is measured on the ``reference`` frames unless given (or a
    ``skeleton`` is given, which replaces ``skeleton_for_height``); errors are taken on the
    frames after the reference.
    """
    pos, ts = _positions(points)
    if timestamps is not None:
        ts = np.asarray(timestamps, dtype=np.float64)
    if skeleton is not None:
        height = skeleton.height
    elif height is None:
        height = measure_height(pos[reference]).height
    solver = BodySolver(skeleton or skeleton_for_height(height), config)
    sol = solver.solve_take(positions=pos, timestamps=ts)
    keep = slice(reference.stop, None)
    return compare_joints(sol.joints[keep], truth_joints[keep], height=height,
                          height_true=height_true, residuals=sol.residuals[keep])


def compare_joints(solved: np.ndarray, truth: np.ndarray, *, height: float,
                   height_true: float | None = None,
                   residuals: np.ndarray | None = None) -> Evaluation:
    """Errors of solved joint centres (T, 18, 3) against the truth's, frame by frame."""
    flex = {}
    for side in ("l_", "r_"):
        for name, chain in FLEXION.items():
            flex[side + name] = np.abs(_flexion(solved, side, chain) - _flexion(truth, side, chain))
    d = heading_of_joints(solved) - heading_of_joints(truth)
    heading = np.degrees(np.abs((d + np.pi) % (2 * np.pi) - np.pi))
    if residuals is None:
        residuals = np.zeros((len(truth), 4))
    return Evaluation(height_true=height_true, height=float(height), frames=len(truth),
                      error=np.linalg.norm(solved - truth, axis=-1), flexion_error=flex,
                      heading_error=heading, residuals=residuals)


def accuracy_row(name: str, ev: Evaluation) -> list:
    """One row of ``ACCURACY_COLUMNS``."""
    cm = 100.0 * ev.error
    knee = np.median(np.concatenate([ev.flexion_error["l_knee"], ev.flexion_error["r_knee"]]))
    elbow = np.median(np.concatenate([ev.flexion_error["l_elbow"],
                                      ev.flexion_error["r_elbow"]]))
    h_true = "-" if ev.height_true is None else round(ev.height_true, 3)
    return [name, ev.frames, h_true, round(ev.height, 3), float(cm.mean()),
            float(np.percentile(cm, 95)), float(knee), float(elbow),
            float(np.median(ev.heading_error)), float(np.percentile(ev.heading_error, 90)),
            float(100.0 * ev.residuals.max())]


# --- smoothing ------------------------------------------------------------------------------

def _lag_ms(truth: np.ndarray, signal: np.ndarray, fps: float, max_lag: int = 10) -> float:
    """Delay (ms) of ``signal`` behind ``truth`` (T, ...): the shift maximising the
    correlation of their velocities, refined by a parabola through the peak."""
    vt = np.diff(truth, axis=0).reshape(len(truth) - 1, -1)
    vs = np.diff(signal, axis=0).reshape(len(signal) - 1, -1)
    vt = vt - vt.mean(0)
    vs = vs - vs.mean(0)
    n = len(vt)
    shifts = np.arange(-max_lag, max_lag + 1)
    corr = np.array([np.sum(vt[max(0, -k): n - max(0, k)] * vs[max(0, k): n - max(0, -k)])
                     for k in shifts])
    i = int(np.argmax(corr))
    lag = float(shifts[i])
    if 0 < i < len(shifts) - 1:
        a, b, c = corr[i - 1], corr[i], corr[i + 1]
        lag += 0.5 * (a - c) / (a - 2 * b + c)
    return 1000.0 * lag / fps


def _rms_acceleration(x: np.ndarray, fps: float) -> float:
    acc = np.diff(x, n=2, axis=0) * fps * fps
    return float(np.sqrt(np.mean(np.sum(acc * acc, axis=-1))))


def smoothing_rows(st: MotionTruth, sigma: float, settings, seed: int = 0) -> list[list]:
    rng = np.random.default_rng(seed)
    noisy = st.parts + rng.normal(0.0, sigma, st.parts.shape)
    ts = st.timestamps
    reference = _reference(st)
    keep = slice(reference.stop, None)
    # Still: parts whose truth moves less than 2 cm/s (standing feet, resting hands).
    speed = np.linalg.norm(np.gradient(st.parts, axis=0), axis=-1) * st.fps
    still = speed[keep] < 0.02

    def row(label, x):
        ev = evaluate(x, st.joints, reference=reference, timestamps=ts,
                      height=st.height, height_true=st.height)
        d = np.linalg.norm(x[keep] - st.parts[keep], axis=-1)
        moving = d[~still] if (~still).any() else d
        return [st.motion, label, float(100 * np.sqrt(np.mean(d[still] ** 2))),
                float(100 * np.sqrt(np.mean(moving ** 2))),
                _rms_acceleration(x[keep], st.fps), _lag_ms(st.parts[keep], x[keep], st.fps),
                float(100 * ev.error.mean())]

    rows = [row("truth", st.parts), row(f"truth + {100 * sigma:.1f} cm noise", noisy)]
    for p in settings:
        label = f"One-Euro min_cutoff={p.min_cutoff:g} beta={p.beta:g}"
        if p == OneEuroParams():
            label += " (default)"
        rows.append(row(label, smooth_positions(noisy, ts, p)))
    return rows


# --- speed ----------------------------------------------------------------------------------

def _best(fn, reps: int) -> tuple[float, float]:
    """Best wall-clock and best CPU time (s) of ``fn()`` over ``reps`` runs."""
    wall, cpu = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def speed_rows(st: MotionTruth, reps: int) -> list[list]:
    pts = [BodyPoints(index=i, timestamp=float(t), positions=p.copy())
           for i, (p, t) in enumerate(zip(st.parts, st.timestamps, strict=True))]
    n = len(pts)
    solver = BodySolver(skeleton_for_height(st.height))
    smoother = PointSmoother()

    def ik():
        solver.reset()
        for p in pts:
            solver.solve(p)

    def smooth():
        smoother.reset()
        for p in pts:
            smoother(p)

    def live():
        solver.reset()
        smoother.reset()
        for p in pts:
            solver.solve(smoother(p))

    def take():
        solver.solve_take(pts)

    rows = []
    for label, fn in (("IK, one frame (live)", ik), ("One-Euro, one frame (live)", smooth),
                      ("smoothing + IK, one frame (live)", live),
                      ("IK, whole take (batch)", take)):
        wall, cpu = _best(fn, reps)
        rows.append([label, n, float(cpu / n * 1e6), float(wall / n * 1e6), float(n / cpu)])
    return rows


# --- the benchmark --------------------------------------------------------------------------

def run(quick: bool) -> list[Table]:
    names = QUICK if quick else MOTIONS
    truths = {n: studio_truth(n) for n in names}
    acc = Table("IK from perfect end effectors (studio truth part centres)", ACCURACY_COLUMNS)
    per_joint = Table("Mean joint-centre error per joint, cm (perfect end effectors)",
                      ["joint", *names])
    evals = {}
    for n, st in truths.items():
        ev = evaluate(st.parts, st.joints, reference=_reference(st), timestamps=st.timestamps,
                      height_true=st.height)
        evals[n] = ev
        acc.add(*accuracy_row(n, ev))
    for j, name in enumerate(JOINTS):
        per_joint.add(name, *(float(100 * evals[n].error[:, j].mean()) for n in names))
    acc.notes += [
        "Input: the truth part centres of studio.motion_truth (the take without rendering). "
        "Height measured on the reference frames from head and feet (height.py); errors on "
        "the transition and motion frames. knee/elbow: median |flexion error| of both sides.",
        "heading: yaw of hips + shoulders, solved vs truth. reach miss: largest unreached "
        "distance of a hand or foot (limb clamped).",
        "Mocap takes: real CMU motion retargeted onto the standard anthropometric performer "
        "at the subject's height (studio/mocap.py), so every joint is an H-Anim joint of the "
        "IK's own skeleton; what is left is the error of the heuristics.",
        "Targets (issue 5): MPJPE <= 4 cm, knee and elbow <= 8 deg on walking, waving and "
        "mocap takes; heading median <= 10 deg on turn and mocap_16_18.",
    ]
    own = Table("Per joint and take: median |flexion error|, deg (perfect end effectors)",
                ["take", "l_knee", "r_knee", "l_elbow", "r_elbow"])
    for n in names:
        fe = evals[n].flexion_error
        own.add(n, *(float(np.median(fe[k])) for k in ("l_knee", "r_knee", "l_elbow",
                                                        "r_elbow")))
    smooth = Table("One-Euro smoothing on truth + Gaussian noise (per part, 3D)",
                   ["take", "input", "still err cm", "moving err cm", "RMS accel m/s2",
                    "lag ms", "IK MPJPE cm"])
    settings = [OneEuroParams(min_cutoff=mc, beta=b) for mc, b in SMOOTHING_SETTINGS]
    if OneEuroParams() not in settings:
        settings.append(OneEuroParams())
    for n in ("walk_depth", "mocap_07_01") if not quick else ("walk_depth",):
        st = truths.get(n) or studio_truth(n)
        for r in smoothing_rows(st, 0.015, settings):
            smooth.add(*r)
    smooth.notes += ["err: RMS 3D distance to the truth part centres, on parts that stand "
                     "still (jitter) and on moving ones (jitter + lag). RMS accel: "
                     "frame-to-frame jitter. lag: delay of the smoothed velocities behind "
                     "the truth's (cross-correlation).",
                     "IK MPJPE with the true height, so only the points' noise differs."]
    speed = Table("Speed (one thread)",
                  ["what", "frames", "CPU us/frame", "wall us/frame", "frames/s (CPU)"])
    for r in speed_rows(truths[names[0]], 3 if quick else 7):
        speed.add(*r)
    speed.notes += ["Best of several runs over the take; target: smoothing + IK <= 200 us per "
                    "frame. CPU time is what the process used; wall time also counts waiting "
                    "for the CPU on a shared machine."]
    return [acc, per_joint, own, smooth, speed]
