"""Two live cameras: a capture thread grabs both, then retrieves both; reads time out."""

from __future__ import annotations

import contextlib
import glob as _glob
import math
import os
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ...errors import SourceError
from ..types import SIDES, FramePair
from .base import (
    DEFAULT_FPS,
    DEFAULT_SIZE,
    StereoSource,
    _fourcc_text,
    _natural_key,
    _ocv_message,
    pixel_format,
    to_bgr8,
)
from .events import SourceEvents, _Monitor

_FIX_FORMAT = ("set the camera to an 8-bit colour format, MJPG or YUYV (on Linux: v4l2-ctl "
               "-d /dev/videoN --set-fmt-video=pixelformat=MJPG), and leave OpenCV's "
               "conversion to colour on (CAP_PROP_CONVERT_RGB)")
CaptureFactory = Callable[[int], Any]  # index -> a cv2.VideoCapture-like object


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
            if getattr(frame, "dtype", None) == np.uint16:
                self.events.add(
                    "settings", SIDES[k], 0,
                    f"{SIDES[k]} camera delivers 16-bit frames ({pixel_format(frame)}): "
                    "read as 16-bit data, 0-65535 scaled to 0-255 (10- or 12-bit data then "
                    f"looks dark). Fix: {_FIX_FORMAT}.")
            frames.append(self._bgr8(k, frame))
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

    def _bgr8(self, k: int, frame) -> np.ndarray:
        """``frame`` as 8-bit BGR (gray, BGRA and 16-bit frames converted)."""
        out = to_bgr8(frame) if isinstance(frame, np.ndarray) else None
        if out is None:
            what = pixel_format(frame) if isinstance(frame, np.ndarray) else type(frame).__name__
            raise SourceError(
                f"camera index {self.indices[k]} delivers frames in a pixel format Golem "
                f"cannot use ({what}; it reads 8- or 16-bit gray, colour or colour with "
                "alpha).", f"{_FIX_FORMAT}, then start capture again.", side=SIDES[k])
        return out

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
                frame = self._bgr8(k, frame)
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
            index = self.indices[SIDES.index(side)]
            raise SourceError(
                f"camera index {index} did not finish {what} within {open_timeout:g} s.",
                _camera_open_fix(index), side=side)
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
        total = w.late  # once: the capture thread may add to it between two reads
        late, self._late_seen = total - self._late_seen, total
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
