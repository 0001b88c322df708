"""The live worker: capture and vision in a thread that never touches bpy. Pure.

``LiveWorker(open_source, process)`` runs, in its own thread:

1. ``open_source()``: opens the stereo source *in the thread*, so Blender's UI never waits
   on a camera being opened (a camera can take seconds, or hang);
2. per frame pair: ``source.read(timeout)``, then ``process(pair, want_overlay)``, which
   returns a ``Processed`` (the frame's ``BodyPoints`` and ``Pose``, and the two views'
   overlay images when asked for, a few times per second);
3. hands a ``LiveFrame`` to the main thread over ``frames``, a ``Newest`` slot (stale frames
   are dropped, never queued), and a preview (pixels ready for a Blender image) over
   ``previews``;
4. while recording, appends every frame's points to the take journal (durable within half
   a second) and keeps every frame's pose for the bake: the recording sees all frames,
   the main thread only the newest.

It ends on ``stop()`` (an Event, checked between frames; ``read`` is given a timeout so the
thread always gets back to it), at the end of a video source (state ``ENDED``) or when the
source fails (state ``FAILED`` with the ``SourceError``, which names the camera and the fix).
A bug in processing is caught too (state ``FAILED``), so nothing a camera or a frame does can
reach Blender as a traceback. The main thread reads ``state``, ``error``, ``fps``,
``source_info`` and ``last_event``; nothing else is shared.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ..body.stage import any_seen
from ..errors import GolemError, SourceError
from ..tracking.hindsight import correct_labels
from ..tracking.types import N_PARTS, BodyPoints, FramePair, PartState, Pose
from .handover import Newest
from .journal import JournalWriter
from .preview import Preview, compose_preview

# the live panel's event once a stale background matches the scene again
BACKGROUND_MATCHES = "the scene matches the learned background again"


class WorkerState(StrEnum):
    STARTING = "starting"  # opening the source
    RUNNING = "running"
    ENDED = "ended"  # a video source reached its end
    FAILED = "failed"  # the source or processing failed: see ``error``
    STOPPED = "stopped"  # stop() was called


@dataclass(slots=True)
class Processed:
    """What ``process(pair, want_overlay)`` returns for one frame pair."""

    points: BodyPoints | None
    pose: Pose | None
    overlays: tuple[np.ndarray, np.ndarray] | None = None  # BGR overlay of each view
    stereo: object | None = None  # the frame's ``StereoResult`` (for a recording's hindsight)


@dataclass(slots=True)
class LiveFrame:
    """One processed frame handed to the main thread."""

    index: int
    timestamp: float  # the pair's own (stream or capture) time, seconds
    t_captured: float  # capture time (time.monotonic), or when read returned it
    t_ready: float  # worker clock when processing finished
    points: BodyPoints | None
    pose: Pose | None

    @property
    def states(self) -> np.ndarray:
        if self.points is None:
            return np.full(N_PARTS, PartState.LOST, dtype=np.int8)
        return self.points.states


@dataclass
class Recording:
    """A take being recorded: its journal and every frame's points, pose and stereo
    result (``stereo``: None where the processing gave none)."""

    take: str
    journal: JournalWriter | None
    points: list[BodyPoints] = field(default_factory=list)
    poses: list[Pose | None] = field(default_factory=list)
    stereo: list = field(default_factory=list)
    t_started: float = 0.0

    @property
    def frames(self) -> int:
        return len(self.points)

    def hindsight(self, new_stage: Callable[[], Callable[..., Pose | None]],
                  warm: int = 10, settle: int = 15) -> int:
        """Once recorded, before the bake (on Blender's main thread): the left/right labels
        with hindsight (``tracking.hindsight.correct_labels``, as ``golem track`` does),
        and the poses of the corrected stretches solved again, each by a fresh body stage
        from ``new_stage()`` started ``warm`` frames before it (its smoothing settles
        there) from the pose shown just before that (``stage(points, previous=pose)``: the
        heading is known there, a stage started cold mid-walk could face backwards) and
        run ``settle`` frames past it (where the smoothing catches up with the right
        labels); every other pose stays the one shown live. So the work is that of
        the corrected frames, not of the take: a long take does not freeze Blender. Nothing
        changes when a frame has no stereo result. Returns the number of frames corrected.
        (The journal keeps the points as they were recorded, and what hindsight needs:
        *Recover take* applies it too, ``Journal.hindsight``.)"""
        if not self.stereo or any(r is None for r in self.stereo):
            return 0
        bodies, fixed = correct_labels(self.stereo)
        if not fixed:
            return 0
        changed = [b is not r.body for b, r in zip(bodies, self.stereo, strict=True)]
        n, poses, i = len(bodies), list(self.poses), 0
        while i < n:
            if not changed[i]:
                i += 1
                continue
            j = i  # the stretch [i, j) and its settling frames, merged with the next ones
            while j < n and any(changed[j:j + settle]):
                j += 1
            stop = min(n, j + settle)
            stage = new_stage()
            start = max(0, i - warm)
            for k in range(start, stop):
                # (the pose shown live just before, if a part was seen there: before
                # anything is seen the solver gives the rest pose, no heading to go on)
                seed = poses[k - 1] if k == start and k > 0 and any_seen(bodies[k - 1]) else None
                pose = stage(bodies[k], previous=seed)
                if k >= i:
                    poses[k] = pose
            i = stop
        # (the corrected bodies in place of the recorded points; the rest stay as recorded)
        self.points = [b if c else p for b, c, p in zip(bodies, changed, self.points,
                                                        strict=True)]
        self.poses = poses
        return fixed


class LiveWorker:
    """Capture and process frame pairs in a thread; newest result for the main thread."""

    def __init__(self, open_source: Callable[[], object],
                 process: Callable[[FramePair, bool], Processed], *,
                 read_timeout: float = 2.0, preview_interval: float | None = 0.25,
                 preview_width: int = 320, clock: Callable[[], float] = time.monotonic,
                 name: str = "golem-live"):
        self._open_source = open_source
        self.process = process
        self.read_timeout = float(read_timeout)
        # Seconds between previews (overlays are drawn only for those frames); None: none.
        self.preview_interval = None if preview_interval is None else float(preview_interval)
        self.preview_width = int(preview_width)
        self.clock = clock
        self.frames: Newest[LiveFrame] = Newest()
        self.previews: Newest[Preview] = Newest()
        self.state = WorkerState.STARTING
        self.error: GolemError | None = None
        self.source_info: str = ""
        self.source_size: tuple[int, int] | None = None
        self.source_fps: float | None = None
        self.last_event: str = ""
        self.processed = 0
        self.fps = 0.0  # processed frames per second (smoothed)
        self.process_ms = 0.0  # processing time per frame (smoothed)
        self._stop = threading.Event()
        self._rec_lock = threading.Lock()
        self._recording: Recording | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    # --- control (main thread) ---------------------------------------------------------------
    def start(self) -> LiveWorker:
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    @property
    def finished(self) -> bool:
        return self.state in (WorkerState.ENDED, WorkerState.FAILED, WorkerState.STOPPED)

    def stop(self, timeout: float = 5.0) -> bool:
        """Ask the thread to end and wait for it; True when it has ended."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def join(self, timeout: float | None = None) -> bool:
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def recording(self) -> Recording | None:
        return self._recording

    def start_recording(self, take: str, journal: JournalWriter | None) -> Recording:
        with self._rec_lock:
            if self._recording is not None:
                raise GolemError(f"already recording the take {self._recording.take!r}.",
                                 "Stop the recording first.")
            self._recording = Recording(take=take, journal=journal, t_started=self.clock())
            return self._recording

    def stop_recording(self) -> Recording | None:
        """Detach the recording (its journal synced, still open: close it after the bake)."""
        with self._rec_lock:
            rec, self._recording = self._recording, None
        if rec is not None and rec.journal is not None and not rec.journal.closed:
            rec.journal.sync()
        return rec

    # --- the thread --------------------------------------------------------------------------
    def _fail(self, err: GolemError) -> None:
        self.error = err
        self.state = WorkerState.FAILED

    def _run(self) -> None:
        source = None
        try:
            try:
                source = self._open_source()
            except GolemError as err:
                self._fail(err)
                return
            self._describe(source)
            if self._stop.is_set():
                self.state = WorkerState.STOPPED
                return
            self.state = WorkerState.RUNNING
            self._loop(source)
        except GolemError as err:  # raised by process(): bad models, calibration ...
            self._fail(err)
        except Exception as exc:  # a bug: report it, keep Blender alive
            traceback.print_exc()
            self._fail(GolemError(f"internal error in the live worker: {exc!r}.",
                                  "Stop and start again; please report this with the "
                                  "console output."))
        finally:
            try:
                self._sync_journal()  # (a full disk breaks the journal, never raises)
            except Exception:  # the source must be closed whatever happens
                traceback.print_exc()
            if source is not None:
                close = getattr(source, "close", None)
                if close is not None:
                    try:
                        close()
                    except Exception:  # closing must never fail the stop
                        traceback.print_exc()

    def _describe(self, source) -> None:
        describe = getattr(source, "describe", None)
        self.source_info = str(describe()) if describe is not None else ""
        size = getattr(source, "size", None)
        self.source_size = tuple(size) if size is not None else None
        fps = getattr(source, "fps", None)
        self.source_fps = float(fps) if fps else None

    def _sync_journal(self) -> None:
        with self._rec_lock:
            rec = self._recording
            if rec is not None and rec.journal is not None and not rec.journal.closed:
                rec.journal.sync()

    def _loop(self, source) -> None:
        last_preview = -1e9
        last_done = None
        last_seq = -1
        last_problem = ""
        # Live cameras and real-time files stamp pairs on time.monotonic() at capture: the
        # latency then counts from the real capture. Other sources: from when read returned.
        stamped = bool(getattr(source, "live", False) or getattr(source, "realtime", False))
        stamped = stamped and self.clock is time.monotonic
        while not self._stop.is_set():
            try:
                pair = source.read(self.read_timeout)
            except StopIteration:
                pair = None
            except SourceError as err:
                self._fail(err)
                return
            if pair is None:
                self.state = WorkerState.ENDED
                return
            t_read = self.clock()
            t_captured = min(pair.t_left, pair.t_right, t_read) if stamped else t_read
            events = getattr(source, "events", None)
            if events:
                last = events[-1]
                seq = getattr(last, "seq", len(events))
                if seq != last_seq:
                    last_seq = seq
                    self.last_event = str(last)
            want_overlay = (self.preview_interval is not None
                            and t_read - last_preview >= self.preview_interval)
            result = self.process(pair, want_overlay)
            problem = getattr(self.process, "scene_problem", "")
            if problem and problem != last_problem:  # (a stale background: the panel says so)
                self.last_event = problem
            elif last_problem and not problem and self.last_event == last_problem:
                self.last_event = BACKGROUND_MATCHES
            last_problem = problem
            t_ready = self.clock()
            frame = LiveFrame(index=pair.index, timestamp=pair.timestamp,
                              t_captured=t_captured, t_ready=t_ready,
                              points=result.points, pose=result.pose)
            self._record(frame, result.stereo)
            self.frames.put(frame)
            if want_overlay and result.overlays is not None:
                last_preview = t_read
                self.previews.put(compose_preview(*result.overlays, width=self.preview_width))
            self.processed += 1
            dt_proc = (t_ready - t_read) * 1e3
            self.process_ms = dt_proc if self.processed == 1 else (
                0.9 * self.process_ms + 0.1 * dt_proc)
            if last_done is not None and t_ready > last_done:
                inst = 1.0 / (t_ready - last_done)
                self.fps = inst if self.fps == 0.0 else 0.9 * self.fps + 0.1 * inst
            last_done = t_ready
        self.state = WorkerState.STOPPED

    def _record(self, frame: LiveFrame, stereo) -> None:
        if self._recording is None:
            return
        with self._rec_lock:
            rec = self._recording
            if rec is None or frame.points is None:
                return
            if rec.journal is not None:
                rec.journal.append(frame.points, stereo)
            rec.points.append(frame.points)
            rec.poses.append(frame.pose)  # aligned with points; None where no pose solved
            rec.stereo.append(stereo)
