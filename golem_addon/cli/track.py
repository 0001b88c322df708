"""``golem track``: turn two videos into 3D tracks of head, hands and feet.

    golem track LEFT RIGHT --calib CALIB.json [--background A:B] [--reference C:D] -o OUTDIR
                [--fps F] [--stop N]

LEFT and RIGHT are video files, image-sequence patterns (``left/%06d.png``, a glob or a
folder) or camera indices. ``--background A:B`` is the frame range of the empty scene and
``--reference C:D`` that of the performer standing in the reference pose (0-based, end
exclusive); when absent, both are found automatically at the start of the take. The
calibration must have been made at the videos' resolution.

Writes ``OUTDIR/positions.csv``::

    frame,part,x,y,z,state

one row per part for every frame after the reference range: ``frame`` is the 0-based
input frame index, ``part`` one of head, l_hand, r_hand, l_foot, r_foot, ``state`` tracked,
predicted or lost, and x, y, z metres in the calibration's world frame (empty when lost).
A progress bar with the frame rate is shown on a terminal; bad input (ranges, calibration
size mismatch, unreadable videos, ...) exits non-zero with a one-line reason.

For other tools: ``track_source(source, calibration, background, reference)`` runs the
pipeline and returns a ``TrackRun`` (per-frame results, ranges, timings); ``write_positions``
writes the CSV. Further outputs (joints, .blend, FBX, BVH) plug in after ``track_source``.
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from time import perf_counter

import numpy as np

from ..errors import SourceError
from ..tracking.types import PARTS, PartState
from .progress import Progress

POSITIONS_HEADER = ("frame", "part", "x", "y", "z", "state")


@dataclass
class TrackRun:
    """The outcome of ``track_source``."""

    results: list  # pipeline.FrameResult per tracked frame, in order
    ranges: dict[str, tuple[int, int]]
    height: float | None  # performer height measured in the reference pose, m
    times: dict[str, float] = field(default_factory=dict)  # seconds per stage
    wall: float = 0.0  # seconds for the tracked frames (decoding included)
    learn: float = 0.0  # seconds for learning and the reference warm-up
    events: str = ""  # the source's summary of dropped frames, skew, ...

    @property
    def fps(self) -> float:
        return len(self.results) / self.wall if self.wall > 0 else 0.0


def track_source(source, calibration, background: tuple[int, int] | None = None,
                 reference: tuple[int, int] | None = None, *, stop: int | None = None,
                 progress: Callable[[int], None] | None = None, pose_solver=None,
                 tracker_config=None, stereo_config=None,
                 on_start: Callable[[int], None] | None = None) -> TrackRun:
    """Learn from the ranges, then track every frame after the reference range.

    ``progress(n)`` is called per tracked pair; ``on_start(first_frame)`` once learning is
    done (ranges given or detected)."""
    from ..tracking.pipeline import build_pipeline, run

    t0 = perf_counter()
    pipe = build_pipeline(source, calibration, background, reference, pose_solver=pose_solver,
                          tracker_config=tracker_config, stereo_config=stereo_config)
    start = pipe.ranges["reference"][1]
    pipe.times = dict.fromkeys(pipe.times, 0.0)
    if on_start is not None:
        on_start(start)
    t1 = perf_counter()
    results = list(run(pipe, source, start, stop, progress))
    t2 = perf_counter()
    return TrackRun(results=results, ranges=dict(pipe.ranges), height=pipe.height,
                    times=dict(pipe.times), wall=t2 - t1, learn=t1 - t0,
                    events=source.events.summary() if len(source.events) else "")


def write_positions(path, results) -> Path:
    """Write ``positions.csv`` (see the module doc) from pipeline results."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(POSITIONS_HEADER)
        for r in results:
            body = r.body
            for p, name in enumerate(PARTS):
                state = PartState(int(body.states[p]))
                x, y, z = body.positions[p]
                if state == PartState.LOST or not np.isfinite([x, y, z]).all():
                    w.writerow((r.index, name, "", "", "", PartState.LOST.label))
                else:
                    w.writerow((r.index, name, f"{x:.5f}", f"{y:.5f}", f"{z:.5f}", state.label))
    return path


def read_positions(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read ``positions.csv`` back: frames (N,), positions (N, 5, 3), states (N, 5)."""
    rows = list(csv.DictReader(Path(path).open(newline="")))
    frames = sorted({int(r["frame"]) for r in rows})
    at = {f: i for i, f in enumerate(frames)}
    pos = np.full((len(frames), len(PARTS), 3), np.nan)
    st = np.full((len(frames), len(PARTS)), int(PartState.LOST), dtype=np.int8)
    for r in rows:
        i, p = at[int(r["frame"])], PARTS.index(r["part"])
        st[i, p] = int(PartState.parse(r["state"]))
        if r["x"] != "":
            pos[i, p] = (float(r["x"]), float(r["y"]), float(r["z"]))
    return np.array(frames), pos, st


class _LazyProgress:
    """A ``Progress`` bar started when tracking starts (after learning), not before."""

    def __init__(self, end: int | None, label: str, start: int | None):
        self.end, self.label, self.first = end, label, start
        self.bar: Progress | None = None

    def start(self, first: int) -> None:
        print(f"learned background and performer; tracking from frame {first}",
              file=sys.stderr)
        total = self.end - first if self.end is not None else None
        self.bar = Progress(total, self.label, unit="frame pairs")

    def update(self, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def finish(self) -> None:
        if self.bar is not None:
            self.bar.finish(ok=self.end is None or self.bar.done >= (self.bar.total or 0))


def _range(text, source, what):
    from ..tracking.sources import parse_frame_range

    if text is None:
        return None
    a, b = parse_frame_range(text, source.frame_count)
    if b is None or b - a < 1:
        raise SourceError(f"the --{what} range {text!r} is empty or open-ended.",
                          f"give --{what} START:STOP with STOP > START")
    return a, b


def _run(args) -> int:
    from ..tracking.calibration import load_calibration
    from ..tracking.sources import open_stereo

    calib = load_calibration(args.calib)
    out = Path(args.output)
    with open_stereo(args.left, args.right, fps=args.fps) as src:
        calib.check_sizes(src.size, src.size)
        bg = _range(args.background, src, "background")
        ref = _range(args.reference, src, "reference")
        if bg is not None and ref is not None and ref[0] < bg[1] and bg[0] < ref[1]:
            raise SourceError(f"the background {bg[0]}:{bg[1]} and reference {ref[0]}:{ref[1]} "
                              "ranges overlap.",
                              "the background range must show the empty scene, the reference "
                              "range the performer standing still")
        if args.stop is not None and args.stop < 0:
            raise SourceError(f"--stop {args.stop} is negative.", "give a 0-based frame index")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SourceError(f"cannot create the output folder {out} ({err}).",
                              "choose a writable folder with -o") from None
        n = src.frame_count
        end = n if args.stop is None or n is None else min(n, args.stop)
        bar = _LazyProgress(end, "tracking", ref[1] if ref is not None else None)
        try:
            tr = track_source(src, calib, bg, ref, stop=end, progress=bar.update,
                              on_start=bar.start)
        finally:
            bar.finish()
    path = write_positions(out / "positions.csv", tr.results)
    r = tr.ranges
    msg = (f"tracked {len(tr.results)} frame pairs ({tr.fps:.1f} pairs/s) after background "
           f"{r['background'][0]}:{r['background'][1]} and reference "
           f"{r['reference'][0]}:{r['reference'][1]}")
    if tr.height is not None:
        msg += f"; performer height {tr.height:.2f} m"
    print(msg)
    if tr.events:
        print(f"golem track: warning: {tr.events}", file=sys.stderr)
    print(f"wrote {path}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("track", help="track head, hands and feet in 3D from two videos",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("left", metavar="LEFT", help="left video, image sequence or camera index")
    p.add_argument("right", metavar="RIGHT", help="right video, image sequence or camera index")
    p.add_argument("--calib", required=True, metavar="CALIB.json",
                   help="calibration file ('golem calibrate')")
    p.add_argument("--background", metavar="A:B",
                   help="frames of the empty scene (0-based, end exclusive); default: detected")
    p.add_argument("--reference", metavar="C:D",
                   help="frames of the reference pose (0-based, end exclusive); default: "
                        "detected")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of image sequences (default 30)")
    p.add_argument("--stop", type=int, default=None, metavar="N",
                   help="stop before frame N (default: the end of the take)")
    p.set_defaults(func=_run)
