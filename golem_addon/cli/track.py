"""``golem track``: turn two videos into 3D tracks of head, hands and feet.

    golem track LEFT RIGHT --calib CALIB.json [--background A:B] [--reference C:D] -o OUTDIR
                [--blend FILE] [--fbx FILE] [--bvh FILE] [--fps F] [--stop N]
                [--allow-length-mismatch] [--pair-by-position] [--min-cutoff HZ]
                [--beta S_PER_M]

LEFT and RIGHT are video files, image-sequence patterns (``left/%06d.png``, a glob or a
folder; two sequences pair by the numbers in their names, or in order with
``--pair-by-position``) or camera indices. ``--background A:B`` is the frame range of the
empty scene and ``--reference C:D`` that of the performer standing in the reference pose
(0-based, end exclusive); when absent, both are found automatically at the start of the take. The
calibration must have been made at the videos' resolution.

Always writes, for every frame after the reference range (formats in
``golem_addon.takefiles``):

* ``OUTDIR/positions.csv``, ``frame,part,x,y,z,state``: ``frame`` is the 0-based input
  frame index (for two image sequences, paired by the numbers in their names: the index of
  the pair, counting the numbers both sides have; with ``--pair-by-position``, the
  position of the images in each sorted sequence), ``part`` one of head, l_hand, r_hand,
  l_foot, r_foot, ``state`` tracked, predicted or lost, x, y, z metres in the
  calibration's world frame (empty when lost);
* ``OUTDIR/joints.csv``, ``frame,joint,x,y,z``: the 18 H-Anim 2.0 joint centres of the
  solved pose (One-Euro smoothing, then the heuristic IK, on the performer's skeleton).

``--blend``, ``--fbx`` and ``--bvh`` also bake the poses onto the H-Anim rig at the
performer's height and write the Blender file and Blender's own FBX and BVH exports
(keyframe 1 is the first tracked frame). A progress bar with the frame rate is shown on a
terminal; bad input (ranges, calibration size mismatch, unreadable videos, ...) exits
non-zero with a one-line reason. Warnings go to stderr: the input's totals (dropped frames,
skew), then in full how the input was read (16-bit depth, clipping, the frames used when
the sides differ in length) and the first three dropped frames (which number is missing,
which image was left out), the rest counted.

For other tools: ``track_source(source, calibration, background, reference)`` runs the
pipeline and returns a ``TrackRun`` (per-frame results with their poses, ranges, timings).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from time import perf_counter

from ..body.stage import BodySettings, BodyStage
from ..errors import GolemError, LearningError, SourceError
from ..takefiles import write_joints, write_positions
from ..tracking.hindsight import summary
from .progress import Progress

DEFAULT_BODY = BodySettings()


@dataclass
class TrackRun:
    """The outcome of ``track_source``."""

    results: list  # pipeline.FrameResult per tracked frame, in order
    ranges: dict[str, tuple[int, int]]
    height: float | None  # performer height measured in the reference pose, m
    body: BodySettings | None = None  # what solved the poses (None: no poses)
    times: dict[str, float] = field(default_factory=dict)  # seconds per stage
    wall: float = 0.0  # seconds for the tracked frames (decoding included)
    learn: float = 0.0  # seconds for learning and the reference warm-up
    hindsight: int = 0  # frames whose left/right labels hindsight corrected
    live: list | None = None  # the bodies as output live, before hindsight (if kept)
    events: str = ""  # the source's summary of dropped frames, skew, ...
    event_details: list[str] = field(default_factory=list)  # SourceEvents.details()
    height_problem: str = ""  # why the height could not be measured (then body.height)
    scene: list = field(default_factory=list)  # backgrounds that no longer matched the scene

    @property
    def fps(self) -> float:
        return len(self.results) / self.wall if self.wall > 0 else 0.0


def track_source(source, calibration, background: tuple[int, int] | None = None,
                 reference: tuple[int, int] | None = None, *, stop: int | None = None,
                 progress: Callable[[int], None] | None = None,
                 body: BodySettings | None = DEFAULT_BODY, tracker_config=None,
                 stereo_config=None, on_start: Callable[[int], None] | None = None,
                 keep_live: bool = False) -> TrackRun:
    """Learn from the ranges, then track every frame after the reference range.

    The whole take is known before anything is written, so the left/right labels get
    hindsight (``tracking.hindsight``): where the solver changed them later, the frames
    since the 2D trackers exchanged them are put right too (``TrackRun.hindsight`` counts
    them). Each result then carries its ``pose`` solved by the body stage with ``body``'s
    smoothing and the height measured in the reference pose (``body.height`` when none
    could be measured); ``body=None`` skips the poses. ``progress(n)`` is called per
    tracked pair; ``on_start(first_frame)`` once learning is done (ranges given or
    detected); ``keep_live`` keeps the bodies as output live too (``TrackRun.live``)."""
    from ..tracking.pipeline import build_pipeline, detect_ranges, finish_take, run

    t0 = perf_counter()
    detected = []  # the ranges found in the take, for a learning error's message
    if background is None or reference is None:
        found = reference is None
        bg, ref = detect_ranges(source)
        detected = [(w, r) for w, r, given in (("background", bg, background),
                                               ("reference", ref, reference)) if given is None]
        background, reference = background or bg, reference or ref
        n = source.frame_count
        if found and stop is not None and stop <= reference[1] and (n is None or stop < n):
            # a --stop before the reference range found in the take: said before learning
            # (a take that ends there is the "no frame pairs" error after it)
            raise SourceError(f"--stop {stop} is not after the reference range "
                              f"{reference[0]}:{reference[1]} found in the take: no frame "
                              "would be tracked.",
                              f"give --stop above {reference[1]}, or omit it to track to the "
                              "end")
    try:
        pipe = build_pipeline(source, calibration, background, reference,
                              tracker_config=tracker_config, stereo_config=stereo_config)
    except LearningError as err:
        if not detected:
            raise
        found = " and ".join(f"{w} {r[0]}:{r[1]}" for w, r in detected)
        flags = " and ".join({"background": "--background A:B",
                              "reference": "--reference C:D"}[w] for w, _ in detected)
        raise LearningError(err.problem, _and_then(
            err.fix, f"The {found} frames were found in the take by themselves: if they are "
            f"not the empty room and the reference pose, give {flags}."),
            side=err.side) from None
    pipe.pose_solver = None  # the poses wait for hindsight
    start = pipe.ranges["reference"][1]
    pipe.times = dict.fromkeys(pipe.times, 0.0)
    if on_start is not None:
        on_start(start)
    t1 = perf_counter()
    results = list(run(pipe, source, start, stop, progress))
    live = [r.body for r in results] if keep_live else None
    if body is not None:
        body = replace(body, height=pipe.height or body.height)
    tp = perf_counter()
    corrected = finish_take(results, BodyStage(body) if body is not None else None)
    t2 = perf_counter()
    pipe.times["pose"] += t2 - tp
    return TrackRun(results=results, ranges=dict(pipe.ranges), height=pipe.height, body=body,
                    times=dict(pipe.times), wall=t2 - t1, learn=t1 - t0,
                    events=source.events.summary() if len(source.events) else "",
                    event_details=source.events.details(),
                    height_problem=str(pipe.height_problem or ""), hindsight=corrected,
                    scene=pipe.watch.summary(),
                    live=live)


def _and_then(fix: str | None, more: str) -> str:
    """An error's fix followed by another sentence."""
    fix = (fix or "").rstrip()
    return f"{fix}{'' if not fix or fix.endswith('.') else '.'} {more}".lstrip()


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
    try:
        a, b = parse_frame_range(text, source.frame_count)
    except SourceError as err:  # name the flag the range came from
        raise SourceError(f"--{what} {text}: {err.problem}", err.fix) from None
    if b is None or b - a < 1:
        raise SourceError(f"the --{what} range {text!r} is empty or open-ended.",
                          f"give --{what} START:STOP with STOP > START")
    return a, b


def _writable(out: Path) -> None:
    """Create the output folder and check that files can be written in it, before hours
    of tracking."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise SourceError(f"cannot create the output folder {out} ({err}).",
                          "choose a writable folder with -o") from None
    probe = out / ".golem-write-test"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise SourceError(f"cannot write into the output folder {out} "
                          f"({err.strerror or err}).",
                          "choose a writable folder with -o") from None


def _run(args) -> int:
    from ..tracking.calibration import load_calibration
    from ..tracking.sources import open_stereo

    if not args.min_cutoff > 0 or not args.beta >= 0:
        raise GolemError(f"smoothing --min-cutoff {args.min_cutoff:g} / --beta {args.beta:g} "
                         "is out of range.", "give --min-cutoff > 0 (Hz) and --beta >= 0")
    if args.fps is not None and not args.fps > 0:
        raise SourceError(f"--fps {args.fps:g} is not a frame rate.",
                          "give the image sequences' frame rate in frames per second, e.g. "
                          "--fps 30")
    for flag, ext in (("blend", ".blend"), ("fbx", ".fbx"), ("bvh", ".bvh")):
        name = getattr(args, flag)
        suffix = Path(name).suffix if name else ""
        if suffix and suffix.lower() != ext:  # (none: the exporter adds it)
            raise GolemError(f"--{flag} {name} ends in {suffix}, not {ext}.",
                             f"name it {Path(name).stem}{ext}")
    body = BodySettings(min_cutoff=args.min_cutoff, beta=args.beta)
    calib = load_calibration(args.calib)
    out = Path(args.output)
    with open_stereo(args.left, args.right, fps=args.fps,
                     allow_length_mismatch=args.allow_length_mismatch,
                     pair_by="position" if args.pair_by_position else "number") as src:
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
        if args.stop is not None and ref is not None and args.stop <= ref[1]:
            raise SourceError(f"--stop {args.stop} is not after the reference range "
                              f"{ref[0]}:{ref[1]}: no frame would be tracked.",
                              f"give --stop above {ref[1]}, or omit it to track to the end")
        _writable(out)
        n = src.frame_count
        end = n if args.stop is None or n is None else min(n, args.stop)
        bar = _LazyProgress(end, "tracking", ref[1] if ref is not None else None)
        try:
            fps = src.fps
            tr = track_source(src, calib, bg, ref, stop=end, progress=bar.update, body=body,
                              on_start=bar.start)
        except LearningError as err:
            if bg is None and ref is None:
                raise
            # learning failed on ranges the user chose: they are the first suspects
            given = " and ".join(f"--{w} {r[0]}:{r[1]}" for w, r in
                                 (("background", bg), ("reference", ref)) if r is not None)
            raise LearningError(err.problem, _and_then(
                err.fix, f"Also check {given}: the background range must show only the empty "
                "scene, the reference range the performer standing in the reference pose."),
                side=err.side) from None
        finally:
            bar.finish()
    if not tr.results:
        a, b = tr.ranges["reference"]
        raise SourceError(f"no frame pairs after the reference range {a}:{b}: the take (or "
                          "--stop) ends there, so nothing was tracked or written.",
                          "give a take that goes on after the reference pose, a reference "
                          "range that ends earlier, or a later --stop")
    files = [write_positions(out / "positions.csv", [r.body for r in tr.results]),
             write_joints(out / "joints.csv", [r.pose for r in tr.results])]
    files += _export(tr, fps, blend=args.blend, fbx=args.fbx, bvh=args.bvh)
    r = tr.ranges
    msg = (f"tracked {len(tr.results)} frame pairs ({tr.fps:.1f} pairs/s) after background "
           f"{r['background'][0]}:{r['background'][1]} and reference "
           f"{r['reference'][0]}:{r['reference'][1]}")
    if tr.height is not None:
        msg += f"; performer height {tr.height:.2f} m"
    print(msg + summary(tr.hindsight))
    if tr.events:
        print(f"golem track: warning: {tr.events}", file=sys.stderr)
    for line in tr.event_details:
        print(f"golem track: warning: {line}", file=sys.stderr)
    for line in tr.scene:
        print(f"golem track: warning: {line}", file=sys.stderr)
    if tr.height_problem and tr.body is not None:
        print(f"golem track: warning: {tr.height_problem} The poses use a "
              f"{tr.body.height:.2f} m performer.", file=sys.stderr)
    for f in files:
        print(f"wrote {f}")
    return 0


def _export(tr: TrackRun, fps: float, **paths) -> list[Path]:
    """Bake the take onto the rig and write the .blend/FBX/BVH asked for (needs bpy)."""
    if not any(paths.values()) or not tr.results:
        return []
    from ..blender.export import export_take
    from ..body.skeleton import skeleton_for_height
    from ..live.timeline import take_frames

    # one pose per regular frame of the take's time (a dropped frame or a gap in an image
    # sequence keeps its place, as in the add-on's bakes)
    poses = take_frames([r.pose for r in tr.results], [r.timestamp for r in tr.results], fps)
    print(f"baking {len(poses)} poses onto the H-Anim rig "
          f"(height {tr.body.height:.2f} m) and exporting", file=sys.stderr)
    written = export_take(poses, skeleton_for_height(tr.body.height), fps, **paths)
    return list(written.values())


def register(subparsers) -> None:
    p = subparsers.add_parser("track", help="track head, hands and feet in 3D from two videos",
                              description=__doc__.split("\n\n")[0].replace("``", ""))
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
                   help="frame rate of image sequences (default 30); for videos, an override "
                        "of the files' own (frames are then timed by it)")
    p.add_argument("--allow-length-mismatch", action="store_true",
                   help="track videos of different lengths over the first frames of each "
                        "(both must start on the same moment), image sequences numbered "
                        "differently over the numbers both have")
    p.add_argument("--pair-by-position", action="store_true",
                   help="pair two image sequences in order (the k-th image of each), not by "
                        "the numbers in their names: for sequences numbered by each camera's "
                        "own counter, or synced by deleting frames at one end")
    p.add_argument("--stop", type=int, default=None, metavar="N",
                   help="stop before frame N (default: the end of the take)")
    p.add_argument("--blend", metavar="FILE", help="also write a .blend with the baked take")
    p.add_argument("--fbx", metavar="FILE", help="also export the take as FBX")
    p.add_argument("--bvh", metavar="FILE", help="also export the take as BVH")
    p.add_argument("--min-cutoff", type=float, default=BodySettings.min_cutoff, metavar="HZ",
                   help="One-Euro smoothing: cutoff at rest, Hz (lower: steadier, more lag; "
                        f"default {BodySettings.min_cutoff:g})")
    p.add_argument("--beta", type=float, default=BodySettings.beta, metavar="S_PER_M",
                   help="One-Euro smoothing: speed coefficient (higher: less lag in fast "
                        f"moves; default {BodySettings.beta:g})")
    p.set_defaults(func=_run)
