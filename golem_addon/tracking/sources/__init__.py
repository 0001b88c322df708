"""Stereo frame sources: synchronised ``FramePair`` s from two cameras, videos or image sequences.

Pure (numpy and OpenCV, never bpy). One interface, ``StereoSource``, three kinds:

* ``"camera"``: two live cameras by index. A capture thread grabs both cameras, then
  retrieves both (the modern form of the paper's wait/go synchronisation) and hands pairs
  over a small bounded queue, newest first; ``read(timeout)`` never waits longer than its
  timeout, so a camera stuck inside ``grab()`` cannot freeze the caller (Blender's UI).
* ``"video"``: two video files, decoded in parallel by two background threads that
  prefetch a few frames ahead (OpenCV releases the GIL while decoding).
* ``"images"``: two image sequences given as a printf pattern (``left_%04d.png``, the
  width a minimum as in printf), a glob (``left/*.png``) or a directory, sorted naturally
  and paired by the number in the names (a number one side lacks is a dropped frame;
  ``pair_by="position"`` pairs them in order);
  16-bit images are read at their data's bit depth (10, 12, 14 or 16 bits).

``open_stereo(left, right, ...)`` picks the kind from its arguments. Problems a user can
cause raise ``SourceError`` naming the side and the fix; problems that are not fatal
(dropped frames, a growing skew between the two cameras, a consumer too slow for a live
source, settings a camera did not accept) are recorded on ``source.events``.

Timestamps (``FramePair.t_left``/``t_right``) are seconds: stream time for files and
sequences, ``time.monotonic()`` for cameras and for files read in real-time mode.

Real-time mode (``realtime=True`` on files) plays them as a camera would deliver them
(``realtime.py``): pairs come at the file's fps, ``read`` returns the newest one due and
decoded, and a pair is skipped (a "late" event, counted exactly) only when its successor
was already decoded and due before it was read, i.e. the consumer, or a decoder catching
up, was a frame or more behind. A decoder slower than the file (FFV1 at 640x480 can be)
delivers every pair it decodes, as it decodes it. The stamp is the moment the pair became
available: its due time, or the moment it was decoded when decoding ran late.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import cv2
import numpy as np

from ...errors import SourceError
from ..types import SIDES
from .base import DEFAULT_PREFETCH, StereoSource, parse_frame_range
from .cameras import CameraSettings, CameraStereoSource, CaptureFactory
from .events import SourceEvent, SourceEvents
from .files import _GLOB_CHARS, _PRINTF, IMAGE_EXTENSIONS, FileStereoSource, expand_image_pattern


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
                allow_length_mismatch: bool = False, pair_by: str = "number") -> StereoSource:
    """Open a stereo source, choosing its kind from the arguments.

    Integers, digit strings and ``/dev/videoN`` are camera indices; existing files are
    videos; printf patterns (``%04d``), globs and directories are image sequences. Both
    sides must be of the same kind. ``size`` ((w, h) or "WxH") and ``fps`` are requests
    for cameras; for
    files ``size`` is a check and ``fps`` overrides the rate (image sequences default to
    30 fps). ``realtime`` paces files like a camera (cameras are always live).
    ``pair_by`` is how two image sequences pair: "number" (the numbers in their names) or
    "position" (image k with image k, in order); other kinds pair in order.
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
                            allow_length_mismatch=allow_length_mismatch, pair_by=pair_by)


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
