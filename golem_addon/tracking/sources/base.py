"""The ``StereoSource`` interface, frame ranges and helpers the source kinds share."""

from __future__ import annotations

import atexit
import contextlib
import re
import weakref
from collections.abc import Iterator

import cv2
import numpy as np

from ...errors import SourceError
from ..types import FramePair
from .events import SourceEvents

DEFAULT_SIZE = (640, 480)
DEFAULT_FPS = 30.0
DEFAULT_PREFETCH = 4


def _ocv_message(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[-1].strip() if text else type(err).__name__


def _fourcc_text(value: float) -> str:
    code = int(value or 0)
    if code <= 0:
        return "?"
    text = "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4))
    return text if text.isprintable() else f"0x{code:08x}"


def _natural_key(path: str) -> list:
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", path)]


def data_bits(max_value: int) -> int:
    """The bit depth of 16-bit pixel data whose largest value is ``max_value``: the
    smallest of 10, 12, 14 and 16 bits that holds it (cameras and raw converters store
    10-, 12- and 14-bit data in 16-bit files, in the low bits)."""
    for bits in (10, 12, 14):
        if int(max_value) < 1 << bits:
            return bits
    return 16


def pixel_format(frame: np.ndarray) -> str:
    """``frame``'s pixel format in words, e.g. "16-bit unsigned, 4 channels"."""
    dt = frame.dtype
    kind = {"u": "unsigned", "i": "signed", "f": "floating-point"}.get(dt.kind, dt.kind)
    channels = frame.shape[2] if frame.ndim == 3 else 1
    return f"{dt.itemsize * 8}-bit {kind}, {channels} channel{'s' * (channels != 1)}"


def to_bgr8(frame: np.ndarray, bits: int = 16) -> np.ndarray | None:
    """8-bit BGR from a gray, BGR or BGRA frame of 8 or 16 bits; None for any other pixel
    format. 16-bit data holds ``bits`` bits: 0 .. 2**bits - 1 becomes 0 .. 255 (larger
    values saturate at 255)."""
    if frame.dtype not in (np.uint8, np.uint16) or frame.ndim not in (2, 3):
        return None
    channels = frame.shape[2] if frame.ndim == 3 else 1
    if channels == 1:
        frame = cv2.cvtColor(frame.reshape(frame.shape[:2]), cv2.COLOR_GRAY2BGR)
    elif channels == 4:
        frame = cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    elif channels != 3:
        return None
    if frame.dtype == np.uint16:
        frame = cv2.convertScaleAbs(frame, alpha=255.0 / ((1 << bits) - 1))
    return frame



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
