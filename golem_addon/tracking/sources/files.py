"""Video files and image sequences: a reader per side, parallel prefetching decoders,
real-time pacing (``realtime.Player``)."""

from __future__ import annotations

import contextlib
import glob as _glob
import itertools
import math
import os
import queue
import re
import threading
import time
import weakref
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import cv2
import numpy as np

from ...errors import SourceError
from ..types import SIDES, FramePair
from .base import (
    DEFAULT_FPS,
    DEFAULT_PREFETCH,
    StereoSource,
    _fourcc_text,
    _natural_key,
    _ocv_message,
    data_bits,
    pixel_format,
    to_bgr8,
)
from .events import _Monitor
from .realtime import END as _PLAYER_END
from .realtime import Player, Stopped

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
_GLOB_CHARS = re.compile(r"[*?\[]")
_PRINTF = re.compile(r"%(0?\d*)d")
_END = object()  # a side's stream ended cleanly
DEPTH_SAMPLES = (0.0, 0.25, 0.5, 0.75, 1.0)  # where 16-bit images are sampled for their depth


# ---------------------------------------------------------------------------------------
# Files and sequences: one reader per side.
# ---------------------------------------------------------------------------------------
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
        self.sample_max: int | None = None  # 16-bit images: the sampled ones' largest value
        self.sampled = 0  # how many images ``sample_max`` looked at
        self.clipped: tuple[int, str, int] | None = None  # the first image above ``bits``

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
        self.fps_given = bool(fps)  # an override: its clock, not the file's, stamps frames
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
        ms = None if self.fps_given else self.cap.get(cv2.CAP_PROP_POS_MSEC)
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
        files = [str(f) for f in p.iterdir()  # (not hidden files: macOS's ._0001.png)
                 if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS
                 and not f.name.startswith(".")]
        how = f"the directory {text} holds no images ({', '.join(IMAGE_EXTENSIONS[:4])}...)"
        files.sort(key=_natural_key)
    elif _PRINTF.search(p.name):
        m = _PRINTF.search(p.name)
        width = m.group(1)
        n = int(width or 0)
        # printf's width is a minimum: %04d writes 0001, 9999, then 10000 (longer names
        # never start with a zero)
        digits = rf"\d{{{n}}}|[1-9]\d{{{n},}}" if width.startswith("0") and n > 1 else r"\d+"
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
            numbers = [(n - nums[0]) / step for n in nums]
            self.file_numbers: list[int] | None = nums  # rising: pairs go by them
        else:
            numbers = [float(i) for i in range(len(self.paths))]
            self.file_numbers = None
        self.times = [n / self.fps for n in numbers]
        first = self._load(0)
        self.size = (first.shape[1], first.shape[0])
        if first.dtype == np.uint16:  # (a dark first image, a black start-up frame, is
            # not the data's depth: look at images spread over the sequence)
            spread = sorted({round((len(self.paths) - 1) * q) for q in DEPTH_SAMPLES} - {0})
            imgs = [first, *(self._load(i) for i in spread)]
            self.sample_max = max(int(im.max()) for im in imgs if im.dtype == np.uint16)
            self.sampled = len(imgs)
        self.bits = 16 if self.sample_max is None else data_bits(self.sample_max)  # 16-bit
        self._cache = (0, first)

    def use_bits(self, bits: int) -> None:
        """Read 16-bit images as ``bits``-bit data (0 .. 2**bits - 1 -> 0 .. 255)."""
        self.bits = int(bits)

    def _load(self, i: int) -> np.ndarray:
        """Image ``i`` as the file holds it: BGR, 8 or 16 bits."""
        path = self.paths[i]
        img = None
        flags = cv2.IMREAD_COLOR | cv2.IMREAD_ANYDEPTH
        try:
            img = cv2.imread(path, flags)
            if img is None and os.path.isfile(path):  # non-ASCII paths on Windows
                img = cv2.imdecode(np.fromfile(path, dtype=np.uint8), flags)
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
        if img.dtype not in (np.uint8, np.uint16):
            raise self.error(f"{path} holds {pixel_format(img)} pixels; Golem reads 8- and "
                             "16-bit images.",
                             "export the sequence as 8- or 16-bit PNG or TIFF images.")
        return img

    def _bgr8(self, i: int, img: np.ndarray) -> np.ndarray:
        if img.dtype == np.uint16 and self.bits < 16 and self.clipped is None:
            top = int(img.max())
            if top >= 1 << self.bits:
                self.clipped = (i, self.paths[i], top)
        return to_bgr8(img, self.bits)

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
        return (i, self._bgr8(i, img), self.times[i])

    def seek(self, index: int) -> None:
        self.pos = index

    def select(self, keep: list[int], times: list[float]) -> None:
        """Read only the images at positions ``keep`` (of ``paths``), stamped ``times``."""
        first = self._cache[1] if self._cache is not None and keep[0] == 0 else None
        self.paths = [self.paths[i] for i in keep]
        self.file_numbers = [self.file_numbers[i] for i in keep]
        self.times = list(times)
        self.count = len(self.paths)
        self._cache = None if first is None else (0, first)


@dataclass
class _Pairing:
    """Two image sequences paired by the numbers in their file names."""

    numbers: list[int]  # the numbers both sides have: pair k holds numbers[k]
    keep: tuple[list[int], list[int]]  # each side's images in the pairs (positions)
    times: list[float]  # each pair's timestamp on both sides
    gaps: dict[int, list[tuple[str, int, list[int], list[int], float]]]  # before pair k:
    # (side, how many numbers it lacks, the first of them, the other side's images left
    # out, seconds since the pair before)
    trimmed: str | None  # what a side has before or after the common numbers


_BY_POSITION = "or pair the images in order with --pair-by-position (open_stereo(..., " \
    "pair_by=\"position\"))"


def _shift_text(ln: list[int], rn: list[int]) -> str:
    """What two sequences numbered alike but for a constant shift look like (each
    camera's own counter, or frames deleted to sync them), or ""."""
    if len(ln) != len(rn):
        return ""
    shifts = {b - a for a, b in zip(ln, rn, strict=True)}
    if len(shifts) != 1 or 0 in shifts:
        return ""
    return (f"the right sequence's numbers look shifted by {shifts.pop()} from the left's: "
            "if the cameras' counters differ, use --pair-by-position")


def _pair_by_number(lr: _SideReader, rr: _SideReader, fps: float,
                    allow_length_mismatch: bool) -> _Pairing | None:
    """The pairs of two numbered image sequences (None when a side has fewer than two
    images, or names without rising numbers: they pair by position)."""
    nums = [getattr(r, "file_numbers", None) for r in (lr, rr)]
    if any(n is None or len(n) < 2 for n in nums):
        return None
    ln, rn = nums
    sets = (set(ln), set(rn))
    common = sorted(sets[0] & sets[1])
    spans = (f"the left image sequence is numbered {ln[0]} to {ln[-1]} and the right one "
             f"{rn[0]} to {rn[-1]}")
    shift = _shift_text(ln, rn)
    shifted = f" ({shift})" if shift else ""
    if not common:
        raise SourceError(
            f"{spans}: no frame number is on both sides (the images of two sequences are "
            f"paired by the number in their names){shifted}.",
            "number both sequences alike, the same number for the same moment (rename or "
            f"export one side again), {_BY_POSITION}.")
    lo, hi = common[0], common[-1]
    if (ln[0], ln[-1]) != (rn[0], rn[-1]):
        if not allow_length_mismatch:
            raise SourceError(
                f"{spans}{shifted}.",
                "trim both to the same frames, allow the mismatch (golem track "
                "--allow-length-mismatch, open_stereo(..., allow_length_mismatch=True)) to "
                f"use the frames both have, numbers {lo} to {hi}, {_BY_POSITION}.")
        trimmed = (f"{spans}: using the frames both have, numbers {lo} to {hi}"
                   + (f". But {shift}." if shift else "."))
    else:
        trimmed = None
    union = sorted(sets[0] | sets[1])
    step = Counter(b - a for a, b in pairwise(union)).most_common(1)[0][0]
    times = [(n - lo) / step / fps for n in common]
    gaps: dict[int, list] = {}
    for k, (a, b) in enumerate(pairwise(common), start=1):
        expected = range(a + step, b, step)  # (not listed: the numbers may jump far)
        inside = [sorted(n for n in side if a < n < b) for side in (ln, rn)]
        for side, mine, theirs in ((0, inside[0], inside[1]), (1, inside[1], inside[0])):
            have = set(mine)
            lacking = [n for n in theirs if n not in expected]  # off the usual step
            count = len(expected) - sum(n in expected for n in mine) + len(lacking)
            if count:
                first = sorted([*itertools.islice((n for n in expected if n not in have), 5),
                                *lacking])[:5]
                gaps.setdefault(k, []).append((SIDES[side], count, first, theirs,
                                               times[k] - times[k - 1]))
    both = set(common)
    keep = ([i for i, n in enumerate(ln) if n in both], [i for i, n in enumerate(rn) if n in both])
    return _Pairing(common, keep, times, gaps, trimmed)


def _numbers_text(first: list[int], count: int) -> str:
    """"3", "10, 11", "1, 2, 3, 4, 5 and 7 more": ``count`` numbers, the ``first`` ones."""
    shown = first[:5]
    more = f" and {count - len(shown)} more" if count > len(shown) else ""
    return ", ".join(str(n) for n in shown) + more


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

    def get(self, timeout: float | None, stop: threading.Event | None = None):
        """The next item; ``queue.Empty`` after ``timeout`` s (None: no limit, then
        ``stop`` must be given); ``Stopped`` once ``stop`` is set."""
        if stop is None:
            return self.q.get(timeout=timeout)
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            if stop.is_set():
                raise Stopped
            wait = 0.05 if end is None else min(0.05, end - time.monotonic())
            if wait <= 0:
                raise queue.Empty
            with contextlib.suppress(queue.Empty):
                return self.q.get(timeout=wait)

    def stop_soon(self) -> None:
        """Ask the thread to stop (it does once its current decode returns)."""
        self.stop.set()
        with contextlib.suppress(queue.Empty):
            while True:
                self.q.get_nowait()


ReaderFactory = Callable[[object, str, str, float | None], _SideReader]


def open_side_reader(arg, side: str, kind: str, fps: float | None) -> _SideReader:
    """The reader of one side: a ``_VideoReader`` (kind "video") or an ``_ImageReader``
    ("images"). ``FileStereoSource(reader_factory=...)`` can wrap it (tests slow it down
    to stand for a slow decoder)."""
    if kind == "video":
        return _VideoReader(Path(arg), side, fps)
    return _ImageReader(str(arg), side, fps)


class FileStereoSource(StereoSource):
    """Two video files (kind "video") or two image sequences (kind "images").

    ``prefetch`` > 0 decodes each side in its own background thread, that many frames
    ahead (both sides in parallel); 0 reads both sides in the caller's thread, one after
    the other (no timeout protection). ``allow_length_mismatch`` uses the shorter side's
    length (with a "length" event) instead of raising.

    Two image sequences whose names carry rising numbers are paired by those numbers:
    pair k holds the images of the k-th number both sides have (``frame_numbers[k]``), a
    number only one side has (or neither, inside the span) is a "dropped" event for the
    side lacking it, and both sides are stamped by the number. Sequences that start or end
    on different numbers are a length mismatch (``allow_length_mismatch``: the numbers both
    have); sequences sharing no number are refused. Others pair by position, and so do
    all with ``pair_by="position"`` (image k of each side, in order: for sequences each
    numbered by its own camera's counter, or synced by deleting frames at one end).

    ``realtime`` plays the files as a camera would deliver them (``realtime.Player``, a
    thread; with ``prefetch`` 0 it decodes both sides itself): a pair is due at the file's
    fps on ``time.monotonic()``; ``read`` returns the newest pair due and decoded. A pair
    is skipped only when its successor is already decoded and due before it is read (the
    consumer, or a decoder catching up, is a frame or more behind): a "late" event counts
    exactly the skipped pairs. A decoder slower than the file does not starve the consumer:
    it gets every pair as soon as it is decoded (playback then runs behind the schedule).
    Timestamps are the moment each pair became available, ``max(due, decoded)``.
    ``reader_factory(arg, side, kind, fps)`` makes each side's reader (default
    ``open_side_reader``).
    """

    def __init__(self, left, right, *, kind: str, fps: float | None = None,
                 size: tuple[int, int] | None = None, realtime: bool = False,
                 timeout: float = 2.0, prefetch: int = DEFAULT_PREFETCH,
                 allow_length_mismatch: bool = False, pair_by: str = "number",
                 reader_factory: ReaderFactory | None = None):
        if kind not in ("video", "images"):
            raise ValueError(f"kind must be 'video' or 'images', not {kind!r}")
        if pair_by not in ("number", "position"):
            raise ValueError(f"pair_by must be 'number' or 'position', not {pair_by!r}")
        self.kind = kind
        make = reader_factory or open_side_reader
        readers: list[_SideReader] = []
        try:
            for arg, side in zip((left, right), SIDES, strict=True):
                readers.append(make(arg, side, kind, fps))
        except BaseException:
            for r in readers:
                r.close()
            raise
        self._readers = readers
        lr, rr = readers
        try:
            pairing = (_pair_by_number(lr, rr, lr.fps, allow_length_mismatch)
                       if kind == "images" and pair_by == "number" else None)
            if pairing is not None:
                for r, keep in zip(readers, pairing.keep, strict=True):
                    r.select(keep, pairing.times)
            self._check_pair(lr, rr, size, allow_length_mismatch)
        except BaseException:
            lr.close()
            rr.close()
            raise
        count = min(lr.count, rr.count)
        super().__init__(fps=lr.fps, size=lr.size, frame_count=count, timeout=timeout,
                         realtime=realtime)
        self._clip_noted: set[str] = set()
        self._note_depth()
        self._pairing = pairing
        # image sequences: the number in the names of pair k's images (None: by position)
        self.frame_numbers = None if pairing is None else pairing.numbers
        if pairing is not None and pairing.trimmed:
            self.events.add("length", None, 0, pairing.trimmed)
        if lr.count != rr.count:
            self.events.add("length", None, 0,
                            f"the left {lr.noun} has {lr.count} frames and the right one "
                            f"{rr.count}: using the first {count}.")
        self.prefetch = max(0, int(prefetch))
        self._workers: list[_Prefetcher] | None = None
        self._player: Player | None = None
        self._retired: list[tuple[tuple[str, ...], threading.Thread]] = []  # stopping
        self._broken: SourceError | None = None
        self._ended = False
        self.allow_length_mismatch = bool(allow_length_mismatch)  # a side may end early
        self._monitor = _Monitor(self.events, self.fps, lr.noun)
        self._stream_pos = 0  # next pair the decoders hand over
        self._position = 0  # next pair ``read`` returns (before real-time skipping)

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
                "record both sides at the same frame rate (or override both: golem track "
                "--fps F, open_stereo(..., fps=F)).")
        if lr.count != rr.count and not allow_length_mismatch:
            raise SourceError(
                f"the left {noun} has {lr.count} frames but the right {noun} has {rr.count}.",
                "trim both to the same length (the same first frame on both sides), or allow "
                "the mismatch (golem track --allow-length-mismatch, open_stereo(..., "
                f"allow_length_mismatch=True)) to use the first {min(lr.count, rr.count)} "
                "frames of each.")

    def _note_depth(self) -> None:
        """Both sides' 16-bit images read at one bit depth: the smallest of 10, 12, 14
        and 16 bits holding the largest value of the images sampled over each sequence
        (the first, the last and three between; a settings event when below 16)."""
        highs = [r for r in self._readers if r.sample_max is not None]
        if not highs:
            return
        top = max(r.sample_max for r in highs)
        n = sum(r.sampled for r in highs)
        bits = data_bits(top)
        for r in highs:
            r.use_bits(bits)
        if bits < 16:
            which = ("the image sequences hold" if len(highs) == 2 else
                     f"the {highs[0].side} image sequence holds")
            self.events.add(
                "settings", None if len(highs) == 2 else highs[0].side, 0,
                f"{which} 16-bit images whose values reach {top} (in {n} images sampled from "
                f"first to last): read as {bits}-bit data (0-{(1 << bits) - 1} scaled to "
                "0-255). If they look too dark or too bright, export them as 8-bit images.")

    def _note_clipping(self, index: int) -> None:
        """A settings event for the first image brighter than its side's bit depth, with
        the pair holding it (the decoders may be reading ahead)."""
        for r in self._readers:
            if (r.clipped is not None and r.clipped[0] <= index
                    and r.side not in self._clip_noted):
                self._clip_noted.add(r.side)
                i, path, top = r.clipped
                self.events.add(
                    "settings", r.side, i,
                    f"{r.side} image sequence: {path} has values up to {top}, above the "
                    f"{r.bits}-bit range of the images sampled at opening: its brighter "
                    "pixels are clipped to white. Fix: export the sequences as 8-bit images.")

    # --- reading ----------------------------------------------------------------------
    @property
    def position(self) -> int:
        """Index of the next pair ``read`` returns (before real-time skipping)."""
        return self._position

    def _stalled(self, k: int, timeout: float) -> SourceError:
        reader = self._readers[k]
        return SourceError(
            f"{reader.noun} stopped delivering: no frame decoded from {reader.name} "
            f"within {timeout:g} s.",
            "check the disk or network share holding it is responsive, or copy the "
            "files to a local disk.", side=reader.side)

    def _next_item(self, k: int, timeout: float | None, workers: list[_Prefetcher] | None,
                   stop: threading.Event | None = None):
        if workers is None:
            return self._readers[k].read()
        try:
            item = workers[k].get(timeout, stop)
        except queue.Empty:
            raise self._stalled(k, timeout) from None
        if isinstance(item, SourceError):
            raise item
        return item

    def _next_stream_pair(self, get: Callable[[int], object]) -> FramePair | None:
        """The stream's next pair (None at its end); ``get(k)`` gives side k's next item."""
        if self._ended:
            return None
        if self._stream_pos >= self.frame_count:
            self._ended = True
            return None
        items = [get(k) for k in (0, 1)]
        ends = [it is _END for it in items]
        if all(ends):
            self._ended = True
            self._note_short_end()
            return None
        if any(ends):
            short, long_ = (0, 1) if ends[0] else (1, 0)
            r = self._readers[short]
            if self.allow_length_mismatch:  # the take ends with the shorter side
                self._ended = True
                self._note_short_end()
                return None
            raise SourceError(
                f"{r.noun} {r.name} ended after {self._stream_pos} frames but the "
                f"{SIDES[long_]} one goes on (its header promised {r.count}).",
                "the file is truncated or damaged: re-export or re-encode both sides with the "
                f"same length, or track the first {self._stream_pos} frames (golem track "
                f"--stop {self._stream_pos}, or --allow-length-mismatch).", side=SIDES[short])
        (il, fl, tl), (ir, fr, tr) = items
        if il != ir:  # cannot happen with both readers seeked together; guard the contract
            raise SourceError(f"the sides lost sync (left frame {il}, right frame {ir}).",
                              "reopen the source.")
        self._stream_pos = il + 1
        self._note_clipping(il)
        pair = FramePair(il, fl, fr, tl, tr)
        if self._pairing is None:
            self._monitor.observe(pair)
        else:  # paired by number: the gaps are known from the names
            self._note_gaps(il)
        return pair

    def _note_gaps(self, index: int) -> None:
        """"dropped" events for the numbers missing before pair ``index``, once, when
        that pair is first read."""
        gaps = self._pairing.gaps.pop(index, ())
        for side, n, first, theirs, dt in gaps:
            other = SIDES[1 - SIDES.index(side)]
            m = len(theirs)
            why = (f"; the {other} sequence's image{'s' * (m != 1)} {_numbers_text(theirs, m)} "
                   f"{'is' if m == 1 else 'are'} left out, with no {side} partner" if theirs
                   else "; the files themselves have a gap (a recording that lost frames)")
            self.events.add(
                "dropped", side, index,
                f"{side} image sequence: {n} frame{'s' * (n != 1)} missing before pair "
                f"{index} (number{'s' * (n != 1)} {_numbers_text(first, n)}){why}.",
                count=n, value=dt)

    def _note_short_end(self) -> None:
        n = self._stream_pos
        if n < self.frame_count:
            self.events.add("length", None, n,
                            f"the {self._readers[0].noun}s held {n} frames, not the "
                            f"{self.frame_count} their headers promised.")
            self.frame_count = n

    def _start_workers(self) -> list[_Prefetcher] | None:
        if self._workers is None and self.prefetch > 0:
            self._workers = [_Prefetcher(r, self.prefetch) for r in self._readers]
        return self._workers

    def read(self, timeout: float | None = None) -> FramePair | None:
        self._check_open()
        if self._broken is not None:
            raise self._broken
        timeout = self.timeout if timeout is None else float(timeout)
        try:
            if not self.realtime:
                workers = self._start_workers()
                pair = self._next_stream_pair(lambda k: self._next_item(k, timeout, workers))
            else:
                pair = self._read_paced(timeout)
        except SourceError as err:
            self._broken = err
            self._stop_threads(wait=0.0)  # raise now; seek and close wait for them
            raise
        if pair is not None:
            self._position = pair.index + 1
        return pair

    # --- real time --------------------------------------------------------------------
    def _start_player(self) -> Player:
        workers = self._start_workers()
        ref = weakref.ref(self)  # a source dropped without close() still stops playing

        def pull(player: Player) -> FramePair | None:
            src = ref()
            if src is None:
                raise Stopped

            def get(k: int):
                player.stage = ("decoding", k, player.clock())
                if player.stop.is_set():
                    raise Stopped
                return src._next_item(k, None, workers, player.stop)
            return src._next_stream_pair(get)

        self._player = Player(pull, f"golem-{self.kind}-player")
        return self._player

    def _read_paced(self, timeout: float) -> FramePair | None:
        player = self._player or self._start_player()
        item, extra = player.take(timeout)
        if item is None:  # nothing within the timeout
            what, k, _t = extra
            if what == "decoding":
                raise self._stalled(k, timeout)
            raise SourceError(f"real-time playback delivered no pair within {timeout:g} s.",
                              "close the source and open it again.")
        if item is _PLAYER_END:
            return None
        if isinstance(item, SourceError):
            raise item
        if extra is not None:
            first, last, n = extra
            self.events.add(
                "late", None, item.index,
                f"real-time playback skipped {n} pair{'s' * (n != 1)} ({first}"
                f"{'-' + str(last) if n > 1 else ''}) before pair {item.index}: each was "
                "replaced by a newer pair, decoded and due, before it was read (reading and "
                f"processing fell a frame or more behind the {self.fps:g} fps playback).",
                count=n)
        return item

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
        self._position = self._stream_pos = index
        self._ended = False
        self._monitor.reset()

    def _stop_threads(self, wait: float = 2.0) -> list[str]:
        """Stop the player and decoder threads and wait up to ``wait`` s for every thread
        still stopping; the sides whose reader a thread still holds (stuck in a decode)."""
        player, self._player = self._player, None
        workers, self._workers = self._workers, None
        if player is not None:
            player.stop.set()  # before the decoders: it leaves its wait on them
            # with prefetch 0 it decodes both sides itself
            self._retired.append((SIDES if workers is None else (), player.thread))
        for w in workers or ():
            w.stop_soon()
            self._retired.append(((w.reader.side,), w.thread))
        end = time.monotonic() + wait
        for _sides, thread in self._retired:
            if thread is not threading.current_thread():  # (garbage-collected in it)
                thread.join(max(0.0, end - time.monotonic()))
        self._retired = [(sd, t) for sd, t in self._retired if t.is_alive()]
        return [side for side in SIDES if any(side in sd for sd, _t in self._retired)]

    def _stop_workers(self) -> list[str]:
        """Stop the threads; the sides whose reader is stuck (the source is then broken)."""
        stuck = self._stop_threads()
        if stuck:
            self._broken = SourceError(
                f"the {' and '.join(stuck)} {self._readers[0].noun} reader is stuck and did "
                "not stop.", "close the source and open it again.")
        return stuck

    def describe(self) -> str:
        lr, rr = self._readers
        w, h = self.size
        what = "videos" if self.kind == "video" else "image sequences"
        fps = f"{self.fps:g} fps" + (" (assumed; --fps F or fps=F sets it)"
                                     if lr.fps_assumed else "")
        how = (f"decoding in parallel, prefetch {self.prefetch}" if self.prefetch
               else "decoding sequentially")
        rt = "; real-time pacing" if self.realtime else ""
        nums = self.frame_numbers
        paired = (f", paired by the numbers in their names ({nums[0]} to {nums[-1]})"
                  if nums else ", paired in order" if self.kind == "images" else "")
        return (f"{what} {lr.name} and {rr.name}: {w}x{h}, {fps}, {self.frame_count} frames "
                f"({lr.codec}){paired}; {how}{rt}")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        stuck = self._stop_threads()
        for r in self._readers:
            if r.side not in stuck:  # never release a capture a stuck thread may still use
                r.close()
