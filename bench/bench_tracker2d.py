"""The 2D body tracker (issue 3) on the studio's takes: accuracy, occlusion recovery, speed.

``.venv/bin/python -m bench tracker2d`` (``--quick``: four short takes, two of them mocap).

Each take is rendered by the studio at 640x480 (both views); one ``Tracker2D`` per view
learns its background from the take's empty-room frames and the performer from its
reference frames, then tracks from the reference frames to the end. Scores are computed on
the transition and motion frames against the studio's exact truth, with the definitions of
``golem_addon/tracking/score2d.py``:

* **err med / p90**: centroid error (px) of TRACKED parts on *clear* frames (the part is
  visible, not occluded, and its colour region touches no other part of its colour class)
  against the truth's visible-region centroid.
* **labels**: the fraction of clear part-frames in which the part is TRACKED and labelled
  right (within its truth radius + 3 px, and nearer its own truth centroid than any other
  part of its class).
* **hand-hand, head-hand, foot-foot**: occlusion events (maximal runs of frames in which
  the pair's colour regions touch or one hides behind the other, runs one frame apart
  joined) recovered within 3 frames: both parts labelled right on every frame from the
  third to the seventh after the first separated frame (fewer when the take ends or the
  pair touches again). Shown as recovered/scored.
* **coverage**: the fraction of in-view frames in which a part has a position (not LOST),
  worst part; **read**: median fraction of the image's pixels read per frame (paper fig. 5).

**MJPG tables.** Real webcams deliver MJPG, and ``golem track`` reads MJPG videos (FFV1
decodes too slowly for 100 pairs/s). Each take is also written by the studio's MJPG writer
(``studio.take.write_video(..., codec="mjpg")``, OpenCV's MJPG at quality 95: 4:2:0 chroma
in quantised blocks, ~2.5 grey levels of mean error) and decoded back by OpenCV; learning
(background and performer) and tracking then read only the decoded frames, and are scored
against the same exact truth. A take whose learning fails is listed with the message and
not scored.

Timing: per-frame seconds of ``Tracker2D.track`` and of its stages on one core
(``cv2.setNumThreads(1)``), at 640x480 and at 160x120 (the paper's resolution). Each frame
is tracked in three passes over the take (tracker reset between passes) and its time is the
minimum of the three, which removes other processes' interference on a shared machine; the
table gives the median over frames. The targets: median 2 ms at 640x480, 0.3 ms at 160x120.

Subsets while iterating: ``GOLEM_BENCH_MOTIONS`` (comma-separated motion names of ``FULL``,
each at its ``FULL`` length) and ``GOLEM_BENCH_TRACKER2D`` (comma-separated sections among
``accuracy`` and ``timing``), e.g. ``GOLEM_BENCH_TRACKER2D=accuracy
GOLEM_BENCH_MOTIONS=wave,mocap_16_18 .venv/bin/python -m bench tracker2d``.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from bench.table import Table
from golem_addon.errors import LearningError
from golem_addon.studio import StudioConfig, render_take
from golem_addon.studio.take import read_video, write_video
from golem_addon.tracking import score2d
from golem_addon.tracking.background import BackgroundModel
from golem_addon.tracking.colour import learn_performer
from golem_addon.tracking.tracker2d import Tracker2D

FULL = [  # (motion, seconds of motion; None: the clip's natural length; longer: ping-pong)
    ("walk_depth", 8.0), ("side_steps", 6.0), ("wave", 6.0), ("hands_cross", 6.0),
    ("hand_face", 6.0), ("turn", 6.0), ("mocap_07_01", None), ("mocap_16_18", None),
    ("mocap_143_33", 10.0), ("mocap_143_30", None), ("mocap_115_06", None),
]
QUICK = [("hands_cross", 3.0), ("hand_face", 3.0), ("mocap_143_33", 4.0), ("mocap_07_01", 3.0)]
STAGES = ("search", "silhouette", "classes", "contour", "labelling", "output")
TARGETS = {"err": 2.0, "labels": 0.99, "hand-hand": 0.95, "head-hand": 0.99}


def trackers_for(take, side: int) -> tuple[Tracker2D, np.ndarray]:
    frames = take.left if side == 0 else take.right
    b0, b1 = take.ranges["background"]
    r0, r1 = take.ranges["reference"]
    bg = BackgroundModel.learn(frames[b0:b1], side=("left", "right")[side])
    perf = learn_performer(frames[r0:r1], bg)
    return Tracker2D(bg, perf), frames


def mjpg_take(take):
    """``take`` with both views written by the studio's MJPG writer and decoded back."""
    with tempfile.TemporaryDirectory(prefix="golem-mjpg-") as tmp:
        views = []
        for side, frames in (("left", take.left), ("right", take.right)):
            path = Path(tmp) / f"{side}.avi"
            write_video(path, frames, take.fps, codec="mjpg")
            views.append(read_video(path))
    if any(len(v) != len(take.left) for v in views):
        raise RuntimeError(f"MJPG round trip of {take.motion} lost frames")
    return dataclasses.replace(take, left=views[0], right=views[1])


def score_take(take) -> tuple[list[score2d.ViewScore], float]:
    scores = []
    t_track = 0.0
    r0, r1 = take.ranges["reference"]
    for side in (0, 1):
        tracker, frames = trackers_for(take, side)
        t0 = time.perf_counter()
        track = score2d.run_tracker(tracker, frames, range(r0, len(frames)))
        t_track += time.perf_counter() - t0
        scores.append(score2d.score_view(track, take, side, frames=range(r1, len(frames))))
    return scores, t_track


def _events(summary, kind: str) -> str:
    rec, scored, _ = summary.events.get(kind, (0, 0, 0))
    return f"{rec}/{scored}" if scored else "-"


def _per_take_table(title: str) -> Table:
    return Table(title, ["motion", "frames", "err med px", "err p90 px", "labels %",
                         "hand-hand", "head-hand", "foot-foot", "coverage %", "read %"])


def _add_take(per: Table, motion: str, frames: int, s) -> None:
    per.add(motion, frames, s.median_error, s.p90_error, 100 * s.label_rate,
            _events(s, "hand-hand"), _events(s, "head-hand"), _events(s, "foot-foot"),
            100 * float(s.coverage.min()), 100 * s.fraction_median)


def _totals(title: str, all_scores) -> Table:
    tot = Table(title, ["measure", "value", "target", "met"])
    if not all_scores:
        tot.notes.append("nothing to score: learning failed on every take.")
        return tot
    s = score2d.summarise(all_scores)

    def rate(kind):
        rec, scored, _ = s.events.get(kind, (0, 0, 0))
        return rec / scored if scored else float("nan"), scored

    tot.add("median centroid error, clear frames (px)", s.median_error, "<= 2",
            s.median_error <= TARGETS["err"])
    tot.add("p90 centroid error (px)", s.p90_error, "-", "")
    tot.add("labelled right, clear frames (%)", 100 * s.label_rate, ">= 99",
            s.label_rate >= TARGETS["labels"])
    for kind, target in (("hand-hand", "hand-hand"), ("head-hand", "head-hand")):
        r, n = rate(kind)
        tot.add(f"{kind} events recovered within 3 frames (%, of {n})", 100 * r,
                f">= {100 * TARGETS[target]:.0f}", r >= TARGETS[target])
    r, n = rate("foot-foot")
    tot.add(f"foot-foot events recovered within 3 frames (%, of {n})", 100 * r, "-", "")
    for p, name in enumerate(("head", "l_hand", "r_hand", "l_foot", "r_foot")):
        tot.add(f"coverage {name} (% of in-view frames; TRACKED %)",
                f"{100 * s.coverage[p]:.1f} ({100 * s.measured[p]:.1f})", "-", "")
    tot.add("pixels read per frame, median / max (%)",
            f"{100 * s.fraction_median:.2f} / {100 * s.fraction_max:.2f}", "< 10 (fig. 5)",
            s.fraction_max < 0.10)
    tot.add("clear part-frames scored", s.clear, "-", "")
    return tot


def _motions(quick: bool) -> list[tuple[str, float | None]]:
    motions = QUICK if quick else FULL
    names = [m.strip() for m in os.environ.get("GOLEM_BENCH_MOTIONS", "").split(",")
             if m.strip()]
    if names:
        known = dict(FULL)
        unknown = [m for m in names if m not in known]
        if unknown:
            raise SystemExit(f"GOLEM_BENCH_MOTIONS: unknown motion(s) {unknown}; choose among "
                             f"{', '.join(known)}")
        motions = [(m, known[m]) for m in names]
    return motions


def _sections() -> set[str]:
    sections = {"accuracy", "timing"}
    if os.environ.get("GOLEM_BENCH_TRACKER2D"):
        chosen = {x.strip() for x in os.environ["GOLEM_BENCH_TRACKER2D"].split(",")}
        if chosen - sections:
            raise SystemExit(f"GOLEM_BENCH_TRACKER2D: unknown section(s) "
                             f"{sorted(chosen - sections)}; choose among accuracy, timing")
        sections = chosen
    return sections


def accuracy_tables(quick: bool) -> list[Table]:
    """Per-take and total tables on the lossless takes, then the same on their MJPG copies."""
    motions = _motions(quick)
    per = _per_take_table("2D tracker accuracy per take (640x480, both views, lossless)")
    per_j = _per_take_table("2D tracker accuracy per take on MJPG (640x480, both views, "
                            "the studio's MJPG writer, quality 95, decoded by OpenCV)")
    all_scores, all_j = [], []
    mocap = 0
    failed = []
    for motion, seconds in motions:
        take = render_take(motion, seconds, StudioConfig(size=(640, 480)))
        mocap += motion.startswith("mocap")
        n = len(take) - take.ranges["reference"][1]
        scores, _ = score_take(take)
        all_scores += scores
        _add_take(per, motion, n, score2d.summarise(scores))
        take = mjpg_take(take)
        try:
            scores, _ = score_take(take)
        except LearningError as err:  # reported, the table goes on
            failed.append(f"{motion}: {err}")
            per_j.add(motion, n, *(["learning failed"] + ["-"] * 7))
        else:
            all_j += scores
            _add_take(per_j, motion, n, score2d.summarise(scores))
        del take
    note = (f"{len(motions)} takes, {mocap} driven by CMU mocap clips; events are "
            "recovered/scored (see the docstring for the definitions).")
    per.notes.append(note)
    per_j.notes.append(note + " Learning (background and performer) and tracking both "
                       "read the decoded MJPG frames; the truth is the lossless render's.")
    per_j.notes += [f"learning failed (not scored) on {f}" for f in failed]
    return [per, _totals("2D tracker accuracy, all takes, against issue 3's targets "
                         "(lossless)", all_scores),
            per_j, _totals("2D tracker accuracy on MJPG, all takes, against issue 3's "
                           "targets", all_j)]


def time_take(take, passes: int = 3) -> tuple[np.ndarray, dict[str, np.ndarray], float,
                                               np.ndarray]:
    """Per-frame best-of-``passes`` seconds (total and per stage), left view; the median
    single-pass time; per-frame best-of-``passes`` seconds with ``debug=True``."""
    tracker, frames = trackers_for(take, 0)
    r0 = take.ranges["reference"][0]
    idx = list(range(r0, len(frames)))
    best = np.full(len(idx), np.inf)
    best_debug = np.full(len(idx), np.inf)
    stages = {k: np.zeros(len(idx)) for k in STAGES}
    wall = []
    for _ in range(passes):
        tracker.reset()
        for k, i in enumerate(idx):
            tracker.times = {}
            t0 = time.perf_counter()
            obs = tracker.track(frames[i], i)
            dt = time.perf_counter() - t0
            wall.append(dt)
            if dt < best[k]:
                best[k] = dt
                for st in STAGES:
                    stages[st][k] = tracker.times.get(st, 0.0)
        tracker.times = None
        tracker.reset()
        for k, i in enumerate(idx):
            t0 = time.perf_counter()
            obs = tracker.track(frames[i], i, debug=True)
            best_debug[k] = min(best_debug[k], time.perf_counter() - t0)
    del obs
    return best, stages, float(np.median(wall)), best_debug


def timing_table(quick: bool) -> Table:
    cv2.setNumThreads(1)
    t = Table("2D tracker time per frame and view, one core (median over frames of the "
              "best of 3 passes)",
              ["size", "frames", "total ms", "p90 ms", "single-pass median ms",
               *[f"{s} ms" for s in STAGES], "debug=True ms", "target ms"])
    seconds = 3.0 if quick else 6.0
    for size, target in (((640, 480), 2.0), ((160, 120), 0.3)):
        take = render_take("mocap_143_33", seconds, StudioConfig(size=size))
        best, stages, wall, debug = time_take(take)
        t.add(f"{size[0]}x{size[1]}", len(best), 1e3 * np.median(best),
              1e3 * np.percentile(best, 90), 1e3 * wall,
              *[1e3 * float(np.median(stages[s])) for s in STAGES],
              1e3 * float(np.median(debug)), target)
        del take
    t.notes.append("take: mocap_143_33 (peek-a-boo), tracked from the reference frames. "
                   "Stage medians do not add up to the total median (different frames). "
                   "debug=True: the same with the overlay's layers kept (the add-on's "
                   "preview). Measured on a machine shared with other jobs: re-measure on an "
                   "idle one.")
    return t


def run(quick: bool) -> list[Table]:
    sections = _sections()
    return [*(accuracy_tables(quick) if "accuracy" in sections else []),
            *([timing_table(quick)] if "timing" in sections else [])]
