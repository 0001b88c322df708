"""Stereo frame sources: synchronised ``FramePair`` s from two cameras, videos or image sequences.

Pure (numpy and OpenCV, never bpy). One interface, ``StereoSource``, three kinds:

* ``"camera"``: two live cameras by index. A capture thread grabs both cameras, then
  retrieves both (the modern form of the paper's wait/go synchronisation) and hands pairs
  over a small bounded queue, newest first; ``read(timeout)`` never waits longer than its
  timeout, so a camera stuck inside ``grab()`` cannot freeze the caller (Blender's UI).
* ``"video"``: two video files, decoded in parallel by two background threads that
  prefetch a few frames ahead (OpenCV releases the GIL while decoding).
* ``"images"``: two image sequences given as a printf pattern (``left_%04d.png``), a glob
  (``left/*.png``) or a directory, sorted naturally.

``open_stereo(left, right, ...)`` picks the kind from its arguments. Problems a user can
cause raise ``SourceError`` naming the side and the fix; problems that are not fatal
(dropped frames, a growing skew between the two cameras, a consumer too slow for a live
source, settings a camera did not accept) are recorded on ``source.events``.

Timestamps (``FramePair.t_left``/``t_right``) are seconds: stream time for files and
sequences, ``time.monotonic()`` for cameras and for files read in real-time mode.
"""

from __future__ import annotations

import atexit
import contextlib
import glob as _glob
import logging
import math
import os
import queue
import re
import sys
import threading
import time
import weakref
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from statistics import median
from typing import Any

import cv2
import numpy as np

from ..errors import SourceError
from .types import SIDES, FramePair

log = logging.getLogger("golem.sources")

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
DEFAULT_SIZE = (640, 480)
DEFAULT_FPS = 30.0
DEFAULT_PREFETCH = 4
_GLOB_CHARS = re.compile(r"[*?\[]")
_PRINTF = re.compile(r"%(0?\d*)d")
_END = object()  # a side's stream ended cleanly

CaptureFactory = Callable[[int], Any]  # index -> a cv2.VideoCapture-like object

_FIX_DROPPED = ("the camera or its USB bus cannot keep up: use MJPG, a lower resolution or "
                "frame rate, put the cameras on separate USB ports, or close busy programs")
_FIX_SKEW = ("the two cameras run on different clocks: use MJPG and a lower resolution so "
             "both keep up, put them on separate USB controllers, or restart capture")


# ---------------------------------------------------------------------------------------
# Events: what went wrong without being fatal.
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class SourceEvent:
    """One non-fatal incident. ``kind`` is one of ``SourceEvents.KINDS``.

    ``count`` is how many frames it concerns (dropped or late frames; 1 otherwise);
    ``value`` is kind-specific seconds (the gap for "dropped", the skew drift for "skew").
    """

    seq: int
    kind: str
    side: str | None  # "left", "right" or None for both
    index: int  # the pair index at which it was noticed
    count: int
    value: float
    message: str
    wall_time: float

    def __str__(self) -> str:
        return self.message


class SourceEvents:
    """Thread-safe record of a source's events: recent ones kept, totals kept for all.

    Poll new ones with ``since(seq)``; ``summary()`` is one human sentence for the UI/CLI.
    """

    KINDS = ("dropped", "late", "skew", "rate", "length", "settings")

    def __init__(self, maxlen: int = 256):
        self._lock = threading.Lock()
        self._recent: deque[SourceEvent] = deque(maxlen=maxlen)
        self._totals: Counter[tuple[str, str | None]] = Counter()
        self._occurrences: Counter[tuple[str, str | None]] = Counter()
        self._seq = 0
        self.max_skew_drift = 0.0  # seconds, largest |skew - initial skew| seen

    def add(self, kind: str, side: str | None, index: int, message: str, *, count: int = 1,
            value: float = 0.0) -> SourceEvent:
        if kind not in self.KINDS:
            raise ValueError(f"unknown source event kind {kind!r}")
        with self._lock:
            ev = SourceEvent(self._seq, kind, side, int(index), int(count), float(value),
                             message, time.monotonic())
            self._seq += 1
            self._recent.append(ev)
            self._totals[(kind, side)] += int(count)
            self._occurrences[(kind, side)] += 1
        log.info("%s", message)
        return ev

    def __iter__(self) -> Iterator[SourceEvent]:
        with self._lock:
            return iter(list(self._recent))

    def __len__(self) -> int:
        with self._lock:
            return len(self._recent)

    def __getitem__(self, i: int) -> SourceEvent:
        with self._lock:
            return self._recent[i]

    def since(self, seq: int) -> list[SourceEvent]:
        """Events with ``event.seq >= seq`` still kept (pass ``last.seq + 1`` to poll)."""
        with self._lock:
            return [e for e in self._recent if e.seq >= seq]

    def of(self, kind: str, side: str | None = "any") -> list[SourceEvent]:
        """Kept events of one kind; ``side`` "left"/"right", None (both sides) or "any"."""
        with self._lock:
            return [e for e in self._recent
                    if e.kind == kind and (side == "any" or e.side == side)]

    def total(self, kind: str, side: str | None = "any") -> int:
        """Frames concerned by all events of a kind ever recorded (``side`` as in ``of``)."""
        with self._lock:
            return sum(n for (k, s), n in self._totals.items()
                       if k == kind and (side == "any" or s == side))

    def note_skew_drift(self, drift: float) -> None:
        with self._lock:
            self.max_skew_drift = max(self.max_skew_drift, abs(float(drift)))

    def summary(self) -> str:
        with self._lock:
            totals = dict(self._totals)
            drift = self.max_skew_drift
        parts = []
        for side in SIDES:
            n = totals.get(("dropped", side), 0)
            if n:
                parts.append(f"{side}: {n} dropped frame{'s' * (n != 1)}")
        late = sum(n for (k, _s), n in totals.items() if k == "late")
        if late:
            parts.append(f"{late} pair{'s' * (late != 1)} skipped because processing was late")
        if drift > 0:
            parts.append(f"skew between the cameras drifted by up to {drift * 1000:.0f} ms")
        for kind in ("rate", "length", "settings"):
            n = sum(1 for (k, _s) in totals if k == kind)
            if n:
                parts.append(f"{n} {kind} warning{'s' * (n != 1)}")
        return "; ".join(parts) if parts else "no dropped frames, no skew drift"


class _Monitor:
    """Watches pair timestamps: gaps (dropped frames), delivery rate and skew drift."""

    BASELINE_PAIRS = 9

    def __init__(self, events: SourceEvents, fps: float, noun: str):
        self.events = events
        self.nominal = 1.0 / fps if fps and fps > 0 else None
        self.noun = noun  # "camera", "video", "image sequence"
        self._dts: tuple[deque[float], deque[float]] = (deque(maxlen=31), deque(maxlen=31))
        self._rate_warned = [False, False]
        self.reset()

    def reset(self) -> None:
        self._last: list[float | None] = [None, None]
        self._skews: list[float] = []
        self._baseline: float | None = None
        self._level = 0

    def period(self, side: int) -> float | None:
        d = self._dts[side]
        if len(d) >= 3:
            return median(d)
        return self.nominal

    def observe(self, pair: FramePair) -> None:
        for side, t in enumerate((pair.t_left, pair.t_right)):
            self._observe_side(side, t, pair.index)
        self._observe_skew(pair)

    def _observe_side(self, side: int, t: float, index: int) -> None:
        last, self._last[side] = self._last[side], t
        if last is None:
            return
        dt = t - last
        p = self.period(side)
        name = SIDES[side]
        if p and dt > 1.5 * p:
            n = max(1, round(dt / p) - 1)
            self.events.add(
                "dropped", name, index,
                f"{name} {self.noun}: {n} frame{'s' * (n != 1)} missing before pair {index} "
                f"(a {dt * 1000:.0f} ms gap, {dt / p:.1f} frame periods). "
                + (f"Fix: {_FIX_DROPPED}." if self.noun == "camera" else
                   "The file itself has a gap (a recording that lost frames)."),
                count=n, value=dt)
            return
        if dt > 0:
            self._dts[side].append(dt)
        d = self._dts[side]
        if (self.noun == "camera" and self.nominal and not self._rate_warned[side]
                and len(d) == d.maxlen):
            rate = 1.0 / median(d)
            nominal = 1.0 / self.nominal
            if abs(rate - nominal) > 0.25 * nominal:
                self._rate_warned[side] = True
                self.events.add(
                    "rate", name, index,
                    f"{name} camera delivers {rate:.1f} fps, not the {nominal:.0f} fps it "
                    "negotiated. Fix: add light or turn off automatic exposure (long "
                    "exposures lower the frame rate), or ask for a lower frame rate.",
                    value=rate)

    def _observe_skew(self, pair: FramePair) -> None:
        skew = pair.skew
        periods = [p for p in (self.period(0), self.period(1)) if p]
        p = sum(periods) / len(periods) if periods else None
        if self._baseline is None:
            self._skews.append(skew)
            if len(self._skews) < self.BASELINE_PAIRS:
                return
            self._baseline = median(self._skews)
            if p and abs(self._baseline) > p:
                self.events.add(
                    "skew", None, pair.index,
                    f"the two {self.noun}s are {self._baseline * 1000:+.0f} ms apart "
                    f"(right minus left) from the start, {abs(self._baseline) / p:.1f} frame "
                    f"periods. Fix: {_FIX_SKEW}.", value=self._baseline)
            return
        drift = skew - self._baseline
        self.events.note_skew_drift(drift)
        if not p:
            return
        level = int(abs(drift) / (0.5 * p))
        if level > self._level:
            self._level = level
            self.events.add(
                "skew", None, pair.index,
                f"the skew between the {self.noun}s grew to {skew * 1000:+.0f} ms at pair "
                f"{pair.index} ({drift * 1000:+.0f} ms since the start, {abs(drift) / p:.1f} "
                f"frame periods). Fix: {_FIX_SKEW}.", value=drift)


# ---------------------------------------------------------------------------------------
# The interface.
# ---------------------------------------------------------------------------------------
_OPEN_SOURCES: weakref.WeakSet = weakref.WeakSet()


@atexit.register
def _close_open_sources() -> None:
    """Stop capture/decoder threads before the interpreter goes: a thread still inside
    OpenCV while Python shuts down can abort the process."""
    for src in list(_OPEN_SOURCES):
        with contextlib.suppress(Exception):
            src.close()


class StereoSource:
    """Synchronised frame pairs. A context manager and an iterator of ``FramePair``.

    Attributes: ``kind`` ("camera", "video", "images"), ``size`` (w, h) of both sides,
    ``fps``, ``frame_count`` (None for live), ``events`` (``SourceEvents``), ``timeout``
    (the default for ``read``), ``realtime``.
    """

    kind: str = ""

    def __init__(self, *, fps: float, size: tuple[int, int], frame_count: int | None,
                 timeout: float, realtime: bool):
        self.fps = float(fps)
        self.size = (int(size[0]), int(size[1]))
        self.frame_count = frame_count
        self.timeout = float(timeout)
        self.realtime = bool(realtime)
        self.events = SourceEvents()
        self._closed = False
        _OPEN_SOURCES.add(self)

    # --- to implement ---------------------------------------------------------------
    def read(self, timeout: float | None = None) -> FramePair | None:
        """The next pair, or None at a clean end. Waits at most ``timeout`` seconds
        (default ``self.timeout``) for a frame, then raises ``SourceError``."""
        raise NotImplementedError

    def seek(self, index: int) -> None:
        """Make ``index`` the next pair read (files and sequences only)."""
        raise SourceError(
            f"a live {self.kind} source cannot jump to frame {index}.",
            "record the take to two video files first, or use the frames as they come.")

    def describe(self) -> str:
        raise NotImplementedError

    def close(self) -> None:
        self._closed = True

    # --- shared -----------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def live(self) -> bool:
        return self.frame_count is None

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[FramePair]:
        """Pairs with ``start <= index < stop`` (0-based, end exclusive; None = to the end).

        Files and sequences seek to ``start``. Live cameras have no frame numbers to seek
        to: they skip the next ``start`` pairs and then yield ``stop - start`` pairs.
        """
        start, stop = _check_range(start, stop, self.frame_count)
        if self.live:
            yield from self._live_frames(start, stop)
            return
        self.seek(start)
        while True:
            pair = self.read()
            if pair is None or (stop is not None and pair.index >= stop):
                return
            yield pair
            if stop is not None and pair.index >= stop - 1:
                return

    def _live_frames(self, start: int, stop: int | None) -> Iterator[FramePair]:
        n = 0
        while stop is None or n < stop:
            pair = self.read()
            if pair is None:
                return
            if n >= start:
                yield pair
            n += 1

    def _check_open(self) -> None:
        if self._closed:
            raise SourceError("this frame source is closed.", "open the source again.")

    def __iter__(self) -> Iterator[FramePair]:
        while True:
            pair = self.read()
            if pair is None:
                return
            yield pair

    def __enter__(self) -> StereoSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        with contextlib.suppress(Exception):
            self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.describe()}>"


def parse_frame_range(text: str, frame_count: int | None = None) -> tuple[int, int | None]:
    """Parse ``"A:B"`` (0-based, end exclusive; ``"A:"``, ``":B"`` allowed) into (A, B)."""
    m = re.fullmatch(r"\s*(\d*)\s*:\s*(\d*)\s*", str(text))
    if not m:
        raise SourceError(f"cannot read the frame range {text!r}.",
                          "write it as START:STOP, 0-based with STOP excluded, e.g. 0:30.")
    start = int(m.group(1)) if m.group(1) else 0
    stop = int(m.group(2)) if m.group(2) else None
    return _check_range(start, stop, frame_count)


def _check_range(start: int, stop: int | None, count: int | None) -> tuple[int, int | None]:
    start = int(start)
    stop = None if stop is None else int(stop)
    if count is not None and stop is None:
        stop = count
    bad = start < 0 or (stop is not None and stop < start)
    if count is not None and stop is not None and stop > count:
        bad = True
    if bad:
        within = f" within 0:{count}" if count is not None else ""
        have = f" (the take has {count} frames)" if count is not None else ""
        raise SourceError(f"the frame range {start}:{stop} is not valid{have}.",
                          f"use START:STOP with 0 <= START <= STOP{within}; STOP is excluded.")
    return start, stop


# ---------------------------------------------------------------------------------------
# Files and sequences: one reader per side.
# ---------------------------------------------------------------------------------------
def _ocv_message(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[-1].strip() if text else type(err).__name__


class _SideReader:
    """Sequential frames from one file or sequence: ``read() -> (pos, frame, t) | _END``."""

    noun = ""

    def __init__(self, side: str):
        self.side = side
        self.pos = 0  # index of the next frame read
        self.size: tuple[int, int] = (0, 0)
        self.fps = DEFAULT_FPS
        self.count = 0
        self.name = ""

    def read(self):  # pragma: no cover - interface
        raise NotImplementedError

    def seek(self, index: int) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:
        pass

    def error(self, problem: str, fix: str) -> SourceError:
        return SourceError(f"{self.noun} {problem}", fix, side=self.side)


class _VideoReader(_SideReader):
    noun = "video"

    def __init__(self, path: Path, side: str, fps: float | None):
        super().__init__(side)
        self.path = path
        self.name = str(path)
        self.cap = self._open()
        cap = self.cap
        self.codec = _fourcc_text(cap.get(cv2.CAP_PROP_FOURCC))
        file_fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps_assumed = False
        if fps:
            self.fps = float(fps)
        elif file_fps and 0 < file_fps < 1000:
            self.fps = float(file_fps)
        else:
            self.fps, self.fps_assumed = DEFAULT_FPS, True
        first = self._read_raw()
        if first is _END:
            self.cap.release()
            raise self.error(f"{path} opened but no frame could be decoded from it.",
                             "check that it plays in a video player, or re-encode it, e.g. "
                             "ffmpeg -i IN -c:v ffv1 OUT.mkv.")
        self._pending = first
        h, w = first[1].shape[:2]
        self.size = (w, h)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.count = n if n > 0 else self._count_by_decoding()

    def _count_by_decoding(self) -> int:
        """Frame count of a file whose header does not say (grab through a second reader)."""
        cap = self._open()
        n = 0
        try:
            while cap.grab():
                n += 1
        except cv2.error:
            pass
        finally:
            cap.release()
        return n

    def _open(self):
        try:
            cap = cv2.VideoCapture(str(self.path))
        except cv2.error as err:  # pragma: no cover - OpenCV raises only on odd builds
            raise self.error(f"{self.path} could not be opened ({_ocv_message(err)}).",
                             "check the file is a video OpenCV can read (mkv, avi, mp4).") from None
        if not cap.isOpened():
            cap.release()
            raise self.error(f"{self.path} is not a video OpenCV can open.",
                             "check the file is a complete video (mkv, avi, mp4) that plays in "
                             "a video player; for an image sequence pass a pattern like "
                             "left_%04d.png, a glob 'left/*.png' or a directory.")
        return cap

    def _read_raw(self):
        try:
            ok, frame = self.cap.read()
        except cv2.error as err:
            raise self.error(f"{self.path}: decoding frame {self.pos} failed "
                             f"({_ocv_message(err)}).",
                             "the file may be damaged: re-encode it or record it again.") from None
        if not ok or frame is None:
            return _END
        if frame.ndim == 2:
            frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        ms = self.cap.get(cv2.CAP_PROP_POS_MSEC)
        t = ms / 1000.0 if ms is not None and math.isfinite(ms) and ms >= 0 else self.pos / self.fps
        item = (self.pos, frame, t)
        self.pos += 1
        return item

    def read(self):
        if self._pending is not None:
            item, self._pending = self._pending, None
            return item
        return self._read_raw()

    def seek(self, index: int) -> None:
        self._pending = None
        if index == self.pos:
            return
        ok = False
        with contextlib.suppress(cv2.error):
            ok = self.cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            ok = ok and int(round(self.cap.get(cv2.CAP_PROP_POS_FRAMES))) == index
        if not ok:  # exact fallback: reopen and skip forward
            self.cap.release()
            self.cap = self._open()
            for _ in range(index):
                if not self.cap.grab():
                    break
        self.pos = index

    def close(self) -> None:
        self.cap.release()


def _fourcc_text(value: float) -> str:
    code = int(value or 0)
    if code <= 0:
        return "?"
    text = "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4))
    return text if text.isprintable() else f"0x{code:08x}"


def _natural_key(path: str) -> list:
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", path)]


def _last_number(path: str) -> int | None:
    nums = re.findall(r"\d+", Path(path).stem)
    return int(nums[-1]) if nums else None


def expand_image_pattern(pattern: str | os.PathLike, side: str | None = None) -> list[str]:
    """The image files a printf pattern, a glob or a directory names, sorted naturally.

    Raises ``SourceError`` when there are none.
    """
    text = str(pattern)
    p = Path(text)
    if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS:
        files, how = [text], ""
    elif p.is_dir():
        files = [str(f) for f in p.iterdir()
                 if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS]
        how = f"the directory {text} holds no images ({', '.join(IMAGE_EXTENSIONS[:4])}...)"
        files.sort(key=_natural_key)
    elif _PRINTF.search(p.name):
        m = _PRINTF.search(p.name)
        width = m.group(1)
        digits = rf"\d{{{int(width)}}}" if width.startswith("0") and len(width) > 1 else r"\d+"
        rx = re.compile(re.escape(p.name[:m.start()]) + f"({digits})"
                        + re.escape(p.name[m.end():]) + r"\Z")
        parent = p.parent if str(p.parent) else Path(".")
        found = []
        if parent.is_dir():
            for f in parent.iterdir():
                mm = rx.match(f.name)
                if mm and f.is_file():
                    found.append((int(mm.group(1)), str(f)))
        found.sort()
        files = [f for _n, f in found]
        how = f"no file matches the pattern {text}"
    elif _GLOB_CHARS.search(text):
        files = sorted((f for f in _glob.glob(text) if os.path.isfile(f)), key=_natural_key)
        how = f"no file matches the glob {text}"
    else:
        files = []
        how = f"{text} does not exist"
    if not files:
        raise SourceError(
            f"image sequence: {how}.",
            "check the path; a sequence is a printf pattern (left_%04d.png), a quoted glob "
            "('left/*.png') or a directory of images.", side=side)
    return files


class _ImageReader(_SideReader):
    noun = "image sequence"

    def __init__(self, pattern: str, side: str, fps: float | None):
        super().__init__(side)
        self.pattern = pattern
        self.name = str(pattern)
        self.paths = expand_image_pattern(pattern, side)
        self.fps = float(fps) if fps else DEFAULT_FPS
        self.fps_assumed = not fps
        self.count = len(self.paths)
        self.codec = Path(self.paths[0]).suffix.lstrip(".").upper()
        # Timestamps follow the numbers in the names, so a missing number is a gap (a
        # dropped frame); the usual step between numbers is one frame period.
        nums = [_last_number(f) for f in self.paths]
        steps = [b - a for a, b in pairwise(nums)] if None not in nums else [0]
        if steps and min(steps) > 0:
            step = Counter(steps).most_common(1)[0][0]
            self.numbers = [(n - nums[0]) / step for n in nums]
        else:
            self.numbers = [float(i) for i in range(len(self.paths))]
        first = self._load(0)
        self.size = (first.shape[1], first.shape[0])
        self._cache = (0, first)

    def _load(self, i: int) -> np.ndarray:
        path = self.paths[i]
        img = None
        try:
            img = cv2.imread(path, cv2.IMREAD_COLOR)
            if img is None and os.path.isfile(path):  # non-ASCII paths on Windows
                img = cv2.imdecode(np.fromfile(path, dtype=np.uint8), cv2.IMREAD_COLOR)
        except (cv2.error, OSError, ValueError) as err:
            raise self.error(f"{path} could not be read ({_ocv_message(err)}).",
                             "replace or re-export the damaged image.") from None
        if img is None:
            raise self.error(f"{path} is missing or not an image OpenCV can read.",
                             "check the file (PNG, JPEG, BMP or TIFF), or re-export it.")
        if self.size != (0, 0) and (img.shape[1], img.shape[0]) != self.size:
            w, h = self.size
            raise self.error(f"{path} is {img.shape[1]}x{img.shape[0]} but the sequence "
                             f"started at {w}x{h}.",
                             "export every image of the sequence at the same size.")
        return img

    def read(self):
        i = self.pos
        if i >= len(self.paths):
            return _END
        if self._cache is not None and self._cache[0] == i:
            img = self._cache[1]
            self._cache = None
        else:
            img = self._load(i)
        self.pos += 1
        return (i, img, self.numbers[i] / self.fps)

    def seek(self, index: int) -> None:
        self.pos = index


class _Prefetcher:
    """A background thread decoding one side ahead into a bounded queue."""

    def __init__(self, reader: _SideReader, depth: int):
        self.reader = reader
        self.q: queue.Queue = queue.Queue(maxsize=max(1, depth))
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True,
                                       name=f"golem-{reader.side}-{reader.noun}")
        self.thread.start()

    def _run(self) -> None:
        try:
            while not self.stop.is_set():
                item = self.reader.read()
                self._put(item)
                if item is _END:
                    return
        except SourceError as err:
            self._put(err)
        except Exception as err:  # noqa: BLE001 - report in the caller's thread, with the side
            self._put(self.reader.error(f"{self.reader.name}: reading failed "
                                        f"({_ocv_message(err)}).",
                                        "check the file, or re-encode/re-export it."))

    def _put(self, item) -> None:
        while not self.stop.is_set():
            try:
                self.q.put(item, timeout=0.05)
                return
            except queue.Full:
                continue

    def get(self, timeout: float):
        return self.q.get(timeout=timeout)

    def shutdown(self) -> bool:
        self.stop.set()
        with contextlib.suppress(queue.Empty):
            while True:
                self.q.get_nowait()
        self.thread.join(timeout=2.0)
        return not self.thread.is_alive()


class FileStereoSource(StereoSource):
    """Two video files (kind "video") or two image sequences (kind "images").

    ``prefetch`` > 0 decodes each side in its own background thread, that many frames
    ahead (both sides in parallel); 0 reads both sides in the caller's thread, one after
    the other (no timeout protection). ``realtime`` paces delivery at the file's fps on
    ``time.monotonic()``: timestamps become the wall-clock time each frame is due, and
    frames whose successor is already due when the consumer asks are skipped (recorded
    as "late" events), as with a camera. ``allow_length_mismatch`` uses the shorter side's
    length (with a "length" event) instead of raising.
    """

    def __init__(self, left, right, *, kind: str, fps: float | None = None,
                 size: tuple[int, int] | None = None, realtime: bool = False,
                 timeout: float = 2.0, prefetch: int = DEFAULT_PREFETCH,
                 allow_length_mismatch: bool = False):
        if kind not in ("video", "images"):
            raise ValueError(f"kind must be 'video' or 'images', not {kind!r}")
        self.kind = kind
        make = (lambda p, s: _VideoReader(Path(p), s, fps)) if kind == "video" else \
            (lambda p, s: _ImageReader(str(p), s, fps))
        readers: list[_SideReader] = []
        try:
            for arg, side in zip((left, right), SIDES, strict=True):
                readers.append(make(arg, side))
        except BaseException:
            for r in readers:
                r.close()
            raise
        self._readers = readers
        lr, rr = readers
        try:
            self._check_pair(lr, rr, size, allow_length_mismatch)
        except BaseException:
            lr.close()
            rr.close()
            raise
        count = min(lr.count, rr.count)
        super().__init__(fps=lr.fps, size=lr.size, frame_count=count, timeout=timeout,
                         realtime=realtime)
        if lr.count != rr.count:
            self.events.add("length", None, 0,
                            f"the left {lr.noun} has {lr.count} frames and the right one "
                            f"{rr.count}: using the first {count}.")
        self.prefetch = max(0, int(prefetch))
        self._workers: list[_Prefetcher] | None = None
        self._broken: SourceError | None = None
        self._ended = False
        self._monitor = _Monitor(self.events, self.fps, lr.noun)
        self._rt_origin: tuple[float, float] | None = None
        self._position = 0

    @staticmethod
    def _check_pair(lr: _SideReader, rr: _SideReader, size, allow_length_mismatch) -> None:
        noun = lr.noun
        if lr.size != rr.size:
            raise SourceError(
                f"the left {noun} is {lr.size[0]}x{lr.size[1]} but the right {noun} is "
                f"{rr.size[0]}x{rr.size[1]}.",
                "record or export both sides at the same resolution (or resize one, e.g. "
                "ffmpeg -i right.mkv -vf scale=W:H -c:v ffv1 right_resized.mkv).")
        if size is not None and tuple(size) != lr.size:
            raise SourceError(
                f"the {noun}s are {lr.size[0]}x{lr.size[1]} but {size[0]}x{size[1]} was asked.",
                "omit the size for files, or use files of the size you ask for.")
        if abs(lr.fps - rr.fps) > 1e-3 * max(lr.fps, rr.fps):
            raise SourceError(
                f"the left {noun} runs at {lr.fps:g} fps but the right one at {rr.fps:g} fps.",
                "record both sides at the same frame rate (or pass fps= to override both).")
        if lr.count != rr.count and not allow_length_mismatch:
            raise SourceError(
                f"the left {noun} has {lr.count} frames but the right {noun} has {rr.count}.",
                "trim both to the same length (the same first frame on both sides), or allow "
                "the mismatch to use the first "
                f"{min(lr.count, rr.count)} frames of each.")

    # --- reading ----------------------------------------------------------------------
    @property
    def position(self) -> int:
        """Index of the next pair ``read`` returns (before real-time skipping)."""
        return self._position

    def _next_item(self, k: int, timeout: float):
        reader = self._readers[k]
        if self._workers is None:
            return reader.read()
        try:
            item = self._workers[k].get(timeout)
        except queue.Empty:
            raise SourceError(
                f"{reader.noun} stopped delivering: no frame decoded from {reader.name} "
                f"within {timeout:g} s.",
                "check the disk or network share holding it is responsive, or copy the "
                "files to a local disk.", side=reader.side) from None
        if isinstance(item, SourceError):
            raise item
        return item

    def _next_stream_pair(self, timeout: float) -> FramePair | None:
        if self._ended:
            return None
        if self._position >= self.frame_count:
            self._ended = True
            return None
        if self._workers is None and self.prefetch > 0:
            self._workers = [_Prefetcher(r, self.prefetch) for r in self._readers]
        items = [self._next_item(k, timeout) for k in (0, 1)]
        ends = [it is _END for it in items]
        if all(ends):
            self._ended = True
            self._note_short_end()
            return None
        if any(ends):
            short, long_ = (0, 1) if ends[0] else (1, 0)
            r = self._readers[short]
            raise SourceError(
                f"{r.noun} {r.name} ended after {self._position} frames but the "
                f"{SIDES[long_]} one goes on (its header promised {r.count}).",
                "the file is truncated or damaged: re-export or re-encode both sides with the "
                "same length.", side=SIDES[short])
        (il, fl, tl), (ir, fr, tr) = items
        if il != ir:  # cannot happen with both readers seeked together; guard the contract
            raise SourceError(f"the sides lost sync (left frame {il}, right frame {ir}).",
                              "reopen the source.")
        self._position = il + 1
        pair = FramePair(il, fl, fr, tl, tr)
        self._monitor.observe(pair)
        return pair

    def _note_short_end(self) -> None:
        n = self._position
        if n < self.frame_count:
            self.events.add("length", None, n,
                            f"the {self._readers[0].noun}s held {n} frames, not the "
                            f"{self.frame_count} their headers promised.")
            self.frame_count = n

    def read(self, timeout: float | None = None) -> FramePair | None:
        self._check_open()
        if self._broken is not None:
            raise self._broken
        timeout = self.timeout if timeout is None else float(timeout)
        try:
            if not self.realtime:
                return self._next_stream_pair(timeout)
            return self._read_paced(timeout)
        except SourceError as err:
            self._broken = err
            self._stop_workers()
            raise

    def _read_paced(self, timeout: float) -> FramePair | None:
        period = 1.0 / self.fps
        skipped: list[int] = []
        while True:
            pair = self._next_stream_pair(timeout)
            if pair is None:
                return None
            now = time.monotonic()
            if self._rt_origin is None:
                self._rt_origin = (now, pair.t_left)
            t0, s0 = self._rt_origin
            due = t0 + (pair.t_left - s0)
            if now >= due + period and pair.index + 1 < self.frame_count:
                skipped.append(pair.index)  # its successor is already due: a camera would
                continue  # have overwritten it
            break
        if skipped:
            n = len(skipped)
            self.events.add(
                "late", None, pair.index,
                f"real-time playback skipped {n} pair{'s' * (n != 1)} ({skipped[0]}"
                f"{'-' + str(skipped[-1]) if n > 1 else ''}): processing was slower than "
                f"{self.fps:g} fps.", count=n)
        if due > now:
            time.sleep(due - now)
        return FramePair(pair.index, pair.left, pair.right, due, due + pair.skew)

    def seek(self, index: int) -> None:
        self._check_open()
        index = int(index)
        if not 0 <= index <= self.frame_count:
            raise SourceError(
                f"cannot go to frame {index}: the take has {self.frame_count} frames.",
                f"use a frame between 0 and {self.frame_count - 1}.")
        if self._stop_workers():
            raise self._broken
        try:
            for r in self._readers:
                r.seek(index)
        except cv2.error as err:
            raise SourceError(f"seeking to frame {index} failed ({_ocv_message(err)}).",
                              "re-encode the videos with an intra-frame codec (FFV1, MJPG).") \
                from None
        self._broken = None
        self._position = index
        self._ended = False
        self._monitor.reset()
        self._rt_origin = None

    def _stop_workers(self) -> list[str]:
        """Stop the decoder threads; the sides whose thread is stuck (then broken)."""
        workers, self._workers = self._workers, None
        stuck = [w.reader.side for w in workers if not w.shutdown()] if workers else []
        if stuck:
            self._broken = SourceError(
                f"the {' and '.join(stuck)} {self._readers[0].noun} reader is stuck and did "
                "not stop.", "close the source and open it again.")
        return stuck

    def describe(self) -> str:
        lr, rr = self._readers
        w, h = self.size
        what = "videos" if self.kind == "video" else "image sequences"
        fps = f"{self.fps:g} fps" + (" (assumed; pass fps= to set it)"
                                     if lr.fps_assumed else "")
        how = (f"decoding in parallel, prefetch {self.prefetch}" if self.prefetch
               else "decoding sequentially")
        rt = "; real-time pacing" if self.realtime else ""
        return (f"{what} {lr.name} and {rr.name}: {w}x{h}, {fps}, {self.frame_count} frames "
                f"({lr.codec}); {how}{rt}")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        workers, self._workers = self._workers, None
        alive = [w.shutdown() for w in workers] if workers else [True, True]
        for r, ok in zip(self._readers, alive, strict=True):
            if ok:  # never release a capture a stuck thread may still be using
                r.close()


# ---------------------------------------------------------------------------------------
# Live cameras.
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class CameraSettings:
    """What one camera was asked for or negotiated (``fps`` 0 when it does not say)."""

    width: int
    height: int
    fps: float
    fourcc: str
    backend: str = ""

    def __str__(self) -> str:
        fps = f"{self.fps:g} fps" if self.fps > 0 else "? fps"
        be = f" via {self.backend}" if self.backend else ""
        return f"{self.width}x{self.height} @ {fps} {self.fourcc}{be}"


def _video_devices() -> list[str]:
    return sorted(_glob.glob("/dev/video*"), key=_natural_key)


def _camera_open_fix(index: int) -> str:
    tips = ["try another index", "close other programs using the camera (browser, video "
            "call, another Blender)", "check the operating system lets this program use the "
            "camera (privacy settings)"]
    if sys.platform.startswith("linux"):
        devices = _video_devices()
        dev = f"/dev/video{index}"
        if dev in devices and not os.access(dev, os.R_OK | os.W_OK):
            tips.insert(0, f"you lack permission on {dev}: add yourself to its group "
                           "(usually 'video') and log in again")
        if devices:
            tips.append(f"on Linux the devices present are {', '.join(devices)} (a USB "
                        "webcam often shows two nodes; only the first of each pair "
                        "captures: `v4l2-ctl --list-devices` shows which)")
        else:
            tips.append("on Linux no /dev/video* device exists: plug a camera in or load "
                        "its driver")
    return "; ".join(tips) + "."


def _default_capture_factory(backend: int) -> CaptureFactory:
    def make(index: int):
        level = None
        with contextlib.suppress(Exception):  # OpenCV logs noisy warnings for bad indices
            level = cv2.getLogLevel()
            cv2.setLogLevel(0)  # LOG_LEVEL_SILENT; our SourceError says what went wrong
        try:
            return cv2.VideoCapture(index, backend)
        finally:
            if level is not None:
                with contextlib.suppress(Exception):
                    cv2.setLogLevel(level)
    return make


class _CameraClock:
    """Maps a camera's own timestamps (``CAP_PROP_POS_MSEC``) onto ``time.monotonic()``.

    Driver timestamps already on the monotonic clock (Linux V4L2) are used as they are;
    others are offset so their first frame lands at its host arrival time; cameras that
    give none are stamped with the host time at which ``grab()`` returned.
    """

    def __init__(self):
        self.mode: str | None = None
        self.offset = 0.0

    def stamp(self, cap, host_t: float) -> float:
        ms = -1.0
        with contextlib.suppress(Exception):
            ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))
        if self.mode is None:
            if not (math.isfinite(ms) and ms > 0):
                self.mode = "host"
            elif abs(ms / 1000.0 - host_t) < 1.0:
                self.mode = "driver"
            else:
                self.mode, self.offset = "mapped", host_t - ms / 1000.0
        if self.mode == "host" or not (math.isfinite(ms) and ms > 0):
            return host_t
        return ms / 1000.0 + self.offset


class _CameraWorker:
    """Owns both captures; runs in its own thread; never touched by the caller's thread
    except through the queue and a few plain attributes."""

    def __init__(self, indices, factory: CaptureFactory, requested: CameraSettings,
                 events: SourceEvents, queue_size: int, timeout: float):
        self.indices = indices
        self.factory = factory
        self.requested = requested
        self.events = events
        self.timeout = timeout
        self.q: queue.Queue = queue.Queue(maxsize=max(1, queue_size))
        self.stop = threading.Event()
        self.ready = threading.Event()
        self.go = threading.Event()  # set by the source once it is ready to be read
        self.stage = ("opening", "left")  # what the thread is doing now, for timeouts
        self.failure: SourceError | None = None
        self.negotiated: list[CameraSettings | None] = [None, None]
        self.size: tuple[int, int] | None = None
        self.captured = 0
        self.late = 0
        self.caps: list = []
        self.clocks = [_CameraClock(), _CameraClock()]
        self.monitor: _Monitor | None = None
        self.thread = threading.Thread(target=self._run, daemon=True, name="golem-cameras")
        self.thread.start()

    # --- thread side ------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._open()
            self._loop()
        except SourceError as err:
            self._fail(err)
        except Exception as err:  # noqa: BLE001 - wrap everything OpenCV or a driver throws
            side = self.stage[1]
            self._fail(SourceError(
                f"capture failed while {self.stage[0]} ({_ocv_message(err)}).",
                "unplug and replug the camera, close other programs using it, then start "
                "capture again.", side=side))
        finally:
            for cap in self.caps:  # before ``ready``: nobody may exit while we release
                with contextlib.suppress(Exception):
                    cap.release()
            self.ready.set()

    def _fail(self, err: SourceError) -> None:
        self.failure = err
        self._offer(err)

    def _open(self) -> None:
        failed = []
        for side, index in zip(SIDES, self.indices, strict=True):
            self.stage = ("opening", side)
            cap = self.factory(index)
            self.caps.append(cap)
            if cap is None or not cap.isOpened():
                failed.append((side, index))
        if failed:
            if len(failed) == 2:
                raise SourceError(
                    f"neither camera can be opened (left index {self.indices[0]}, right "
                    f"index {self.indices[1]}).", _camera_open_fix(self.indices[0]))
            side, index = failed[0]
            raise SourceError(f"camera index {index} cannot be opened.",
                              _camera_open_fix(index), side=side)
        req = self.requested
        for k, cap in enumerate(self.caps):
            self.stage = ("negotiating settings", SIDES[k])
            self.negotiated[k] = self._configure(cap, req)
        frames = []
        for k, cap in enumerate(self.caps):
            self.stage = ("reading its first frame", SIDES[k])
            ok = cap.grab()
            ok, frame = cap.retrieve() if ok else (False, None)
            if not ok or frame is None:
                raise SourceError(
                    f"camera index {self.indices[k]} opened but delivered no frame.",
                    _camera_open_fix(self.indices[k]), side=SIDES[k])
            frames.append(frame)
        sizes = [(f.shape[1], f.shape[0]) for f in frames]
        if sizes[0] != sizes[1]:
            (lw, lh), (rw, rh) = sizes
            raise SourceError(
                f"the left camera delivers {lw}x{lh} but the right camera {rw}x{rh}.",
                "ask both for a size both support (e.g. 640x480); `v4l2-ctl --list-formats-ext` "
                "on Linux lists each camera's sizes.")
        self.size = sizes[0]
        for k, neg in enumerate(self.negotiated):
            if (neg.width, neg.height) != self.size:
                self.negotiated[k] = CameraSettings(self.size[0], self.size[1], neg.fps,
                                                    neg.fourcc, neg.backend)
        self.ready.set()

    @staticmethod
    def _configure(cap, req: CameraSettings) -> CameraSettings:
        def setp(prop, value):
            with contextlib.suppress(Exception):
                cap.set(prop, value)

        def getp(prop) -> float:
            try:
                v = float(cap.get(prop))
            except Exception:  # noqa: BLE001
                return 0.0
            return v if math.isfinite(v) else 0.0

        if req.fourcc:  # the format first: V4L2 picks sizes per format
            setp(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*req.fourcc))
        setp(cv2.CAP_PROP_FRAME_WIDTH, req.width)
        setp(cv2.CAP_PROP_FRAME_HEIGHT, req.height)
        if req.fps > 0:
            setp(cv2.CAP_PROP_FPS, req.fps)
        setp(cv2.CAP_PROP_BUFFERSIZE, 1)  # fresher frames, less skew (V4L2 honours it)
        backend = ""
        with contextlib.suppress(Exception):
            backend = str(cap.getBackendName())
        return CameraSettings(int(getp(cv2.CAP_PROP_FRAME_WIDTH)),
                              int(getp(cv2.CAP_PROP_FRAME_HEIGHT)),
                              getp(cv2.CAP_PROP_FPS), _fourcc_text(getp(cv2.CAP_PROP_FOURCC)),
                              backend)

    def _loop(self) -> None:
        left, right = self.caps
        while not self.go.wait(0.05):
            if self.stop.is_set():
                return
        while not self.stop.is_set():
            self.stage = ("waiting for a frame (grab)", "left")
            ok_l = left.grab()
            t_l = time.monotonic()
            self.stage = ("waiting for a frame (grab)", "right")
            ok_r = right.grab()
            t_r = time.monotonic()
            if self.stop.is_set():
                return
            for ok, side, index in ((ok_l, "left", self.indices[0]),
                                    (ok_r, "right", self.indices[1])):
                if not ok:
                    raise SourceError(
                        f"camera index {index} stopped delivering frames (grab failed after "
                        f"{self.captured} pairs).",
                        "check its cable and USB port (was it unplugged?), close other "
                        "programs using it, then start capture again.", side=side)
            frames = []
            for k, cap in enumerate(self.caps):
                self.stage = ("decoding a frame (retrieve)", SIDES[k])
                ok, frame = cap.retrieve()
                if not ok or frame is None:
                    raise SourceError(
                        f"camera index {self.indices[k]} returned an empty frame after "
                        f"{self.captured} pairs.",
                        "use MJPG or a lower resolution, check the cable, then start capture "
                        "again.", side=SIDES[k])
                if frame.ndim == 2:
                    frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
                if (frame.shape[1], frame.shape[0]) != self.size:
                    raise SourceError(
                        f"camera index {self.indices[k]} changed its size to "
                        f"{frame.shape[1]}x{frame.shape[0]} (was {self.size[0]}x"
                        f"{self.size[1]}).", "start capture again.", side=SIDES[k])
                frames.append(frame)
            self.stage = ("handing over a pair", None)
            pair = FramePair(self.captured, frames[0], frames[1],
                             self.clocks[0].stamp(left, t_l), self.clocks[1].stamp(right, t_r))
            self.captured += 1
            if self.monitor is not None:
                self.monitor.observe(pair)
            self._offer(pair)

    def _offer(self, item) -> None:
        """Queue ``item``; a full queue drops its oldest pair (the consumer is late)."""
        while True:
            try:
                self.q.put_nowait(item)
                return
            except queue.Full:
                with contextlib.suppress(queue.Empty):
                    old = self.q.get_nowait()
                    if isinstance(old, FramePair):
                        self.late += 1  # reported by the reader, one event per read
                    elif isinstance(old, SourceError):  # never lose an error
                        with contextlib.suppress(queue.Full):
                            self.q.put_nowait(old)
                        return


class CameraStereoSource(StereoSource):
    """Two live cameras by index, synchronised by grabbing both, then retrieving both.

    ``size``/``fps``/``fourcc`` are requests; ``negotiated`` holds what each camera accepted
    (``size`` is the size actually delivered). ``capture_factory(index)`` returns a
    ``cv2.VideoCapture``-like object (``isOpened, set, get, grab, retrieve, release``);
    the default opens ``cv2.VideoCapture(index, backend)``. Opening and every read happen in
    a capture thread: the constructor waits at most ``open_timeout`` for the cameras to open
    and deliver their first frames, ``read`` at most ``timeout`` for a pair.
    """

    kind = "camera"

    def __init__(self, left: int, right: int, *, size: tuple[int, int] | None = None,
                 fps: float | None = None, fourcc: str | None = "MJPG", timeout: float = 2.0,
                 open_timeout: float = 10.0, capture_factory: CaptureFactory | None = None,
                 backend: int = cv2.CAP_ANY, queue_size: int = 2):
        left, right = int(left), int(right)
        if left == right:
            raise SourceError(f"the left and right cameras are both index {left}.",
                              "give two different camera indices (e.g. 0 and 2).")
        w, h = size or DEFAULT_SIZE
        self.requested = CameraSettings(int(w), int(h), float(fps or DEFAULT_FPS),
                                        fourcc or "")
        self.indices = (left, right)
        factory = capture_factory or _default_capture_factory(backend)
        events = SourceEvents()
        worker = _CameraWorker(self.indices, factory, self.requested, events, queue_size,
                               timeout)
        if not worker.ready.wait(open_timeout):
            worker.stop.set()  # it releases the captures itself if the call ever returns
            what, side = worker.stage
            raise SourceError(
                f"camera index {self.indices[SIDES.index(side)]} did not finish {what} "
                f"within {open_timeout:g} s.", _camera_open_fix(self.indices[0]), side=side)
        if worker.failure is not None:
            worker.stop.set()
            worker.thread.join(timeout=2.0)
            raise worker.failure
        neg = worker.negotiated
        rates = [n.fps for n in neg if n.fps > 0]
        super().__init__(fps=min(rates) if rates else self.requested.fps, size=worker.size,
                         frame_count=None, timeout=timeout, realtime=True)
        self.events = events
        self.negotiated: tuple[CameraSettings, CameraSettings] = (neg[0], neg[1])
        worker.monitor = _Monitor(events, self.fps, "camera")
        self._worker = worker
        self._late_seen = 0
        self._note_settings()
        worker.go.set()

    def _note_settings(self) -> None:
        req = self.requested
        for side, n in zip(SIDES, self.negotiated, strict=True):
            diffs = []
            if (n.width, n.height) != (req.width, req.height):
                diffs.append(f"{n.width}x{n.height} instead of {req.width}x{req.height}")
            if n.fps > 0 and abs(n.fps - req.fps) > 0.5:
                diffs.append(f"{n.fps:g} fps instead of {req.fps:g}")
            if req.fourcc and n.fourcc not in ("?", req.fourcc):
                diffs.append(f"{n.fourcc} instead of {req.fourcc}")
            if diffs:
                self.events.add("settings", side, 0,
                                f"{side} camera negotiated {', '.join(diffs)}.")

    @property
    def captured(self) -> int:
        """Pairs captured so far (read or overwritten)."""
        return self._worker.captured

    def read(self, timeout: float | None = None) -> FramePair:
        self._check_open()
        w = self._worker
        if w.failure is not None and w.q.empty():
            raise w.failure
        timeout = self.timeout if timeout is None else float(timeout)
        try:
            item = w.q.get(timeout=timeout)
        except queue.Empty:
            what, side = w.stage
            if side is None:  # the thread is between cameras: blame neither
                raise SourceError(f"no frame pair arrived within {timeout:g} s.",
                                  "restart capture.") from None
            index = self.indices[SIDES.index(side)]
            raise SourceError(
                f"camera index {index} stopped delivering: no frame for {timeout:g} s "
                f"(stuck {what}).",
                "check its cable and USB port, close other programs using it, lower the "
                "resolution or use MJPG if both cameras share a USB hub, then start capture "
                "again.", side=side) from None
        if isinstance(item, SourceError):
            raise item
        late, self._late_seen = w.late - self._late_seen, w.late
        if late > 0:
            self.events.add("late", None, item.index,
                            f"{late} live pair{'s' * (late != 1)} overwritten before pair "
                            f"{item.index} was read: processing is slower than the cameras.",
                            count=late)
        return item

    def describe(self) -> str:
        l_, r_ = self.negotiated
        return (f"cameras {self.indices[0]} (left) and {self.indices[1]} (right): asked "
                f"{self.requested}; got left {l_}, right {r_}; delivering "
                f"{self.size[0]}x{self.size[1]}")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        w = getattr(self, "_worker", None)
        if w is None:
            return
        w.stop.set()
        with contextlib.suppress(queue.Empty):
            while True:
                w.q.get_nowait()
        # The thread releases the captures itself; one stuck in grab() is left to finish
        # on its own (a daemon thread), rather than releasing a capture it still uses.
        w.thread.join(timeout=1.0)


# ---------------------------------------------------------------------------------------
# The factory.
# ---------------------------------------------------------------------------------------
def _camera_index(arg) -> int | None:
    if isinstance(arg, bool):
        return None
    if isinstance(arg, int | np.integer):
        return int(arg)
    if isinstance(arg, str):
        s = arg.strip()
        if s.isdigit():
            return int(s)
        m = re.fullmatch(r"/dev/video(\d+)", s)
        if m and not os.path.isfile(s):
            return int(m.group(1))
    return None


def parse_size(size) -> tuple[int, int] | None:
    """``(w, h)``, ``"WxH"`` or None -> ``(w, h)`` or None; ``SourceError`` when unusable."""
    if size is None:
        return None
    try:
        if isinstance(size, str):
            w, h = (int(v) for v in re.fullmatch(r"\s*(\d+)\s*[xX*,]\s*(\d+)\s*",
                                                 size).groups())
        else:
            w, h = (int(v) for v in size)
    except (AttributeError, TypeError, ValueError):
        raise SourceError(f"cannot read the image size {size!r}.",
                          "give it as WIDTHxHEIGHT, e.g. 640x480.") from None
    if w < 16 or h < 12 or w > 16384 or h > 16384:
        raise SourceError(f"the image size {w}x{h} is not usable.",
                          "give a size between 16x12 and 16384x16384, e.g. 640x480.")
    return w, h


def source_kind(arg, side: str = "left") -> str:
    """What ``open_stereo`` makes of one argument: "camera", "video" or "images"."""
    if _camera_index(arg) is not None:
        return "camera"
    if not isinstance(arg, str | os.PathLike):
        raise SourceError(f"cannot use {arg!r} as a frame source.",
                          "give a camera index, a video file or an image pattern.", side=side)
    text = os.fspath(arg)
    p = Path(text)
    if p.is_dir() or _PRINTF.search(p.name) or (_GLOB_CHARS.search(text) and not p.exists()):
        return "images"
    if p.is_file():
        if p.suffix.lower() in IMAGE_EXTENSIONS:
            return "images"  # a one-image "sequence"
        if not os.access(text, os.R_OK):
            raise SourceError(f"video {text} cannot be read (permission denied).",
                              "give yourself read permission on it (chmod u+r) or copy it.",
                              side=side)
        return "video"
    if p.exists():
        raise SourceError(f"{text} is neither a video file nor a directory of images.",
                          "give a video file, an image pattern or a camera index.", side=side)
    raise SourceError(f"video {text} does not exist.",
                      "check the path (relative paths start from the current directory); "
                      "for an image sequence pass a pattern like left_%04d.png, a quoted "
                      "glob 'left/*.png' or a directory; for a camera pass its index.",
                      side=side)


def open_stereo(left, right, *, size: tuple[int, int] | None = None, fps: float | None = None,
                realtime: bool = False, timeout: float = 2.0,
                prefetch: int = DEFAULT_PREFETCH, fourcc: str | None = "MJPG",
                capture_factory: CaptureFactory | None = None, backend: int = cv2.CAP_ANY,
                open_timeout: float = 10.0, queue_size: int = 2,
                allow_length_mismatch: bool = False) -> StereoSource:
    """Open a stereo source, choosing its kind from the arguments.

    Integers, digit strings and ``/dev/videoN`` are camera indices; existing files are
    videos; printf patterns (``%04d``), globs and directories are image sequences. Both
    sides must be of the same kind. ``size`` ((w, h) or "WxH") and ``fps`` are requests
    for cameras; for
    files ``size`` is a check and ``fps`` overrides the rate (image sequences default to
    30 fps). ``realtime`` paces files like a camera (cameras are always live).
    """
    kinds = [source_kind(a, s) for a, s in zip((left, right), SIDES, strict=True)]
    if kinds[0] != kinds[1]:
        names = {"camera": "a camera", "video": "a video file", "images": "an image sequence"}
        raise SourceError(f"the left source is {names[kinds[0]]} but the right one is "
                          f"{names[kinds[1]]}.",
                          "give two cameras, two video files or two image sequences.")
    kind = kinds[0]
    size = parse_size(size)
    if kind == "camera":
        return CameraStereoSource(_camera_index(left), _camera_index(right), size=size,
                                  fps=fps, fourcc=fourcc, timeout=timeout,
                                  open_timeout=open_timeout, capture_factory=capture_factory,
                                  backend=backend, queue_size=queue_size)
    return FileStereoSource(left, right, kind=kind, fps=fps, size=size, realtime=realtime,
                            timeout=timeout, prefetch=prefetch,
                            allow_length_mismatch=allow_length_mismatch)


__all__ = [
    "CameraSettings",
    "CameraStereoSource",
    "FileStereoSource",
    "SourceEvent",
    "SourceEvents",
    "StereoSource",
    "expand_image_pattern",
    "open_stereo",
    "parse_frame_range",
    "parse_size",
    "source_kind",
]
