"""The stereo source the panel's Cameras step describes, as a plain opener for threads."""

from __future__ import annotations

from functools import partial

from ..errors import SourceError
from .common import abspath, settings

_capture_factory = None  # index -> a cv2.VideoCapture-like camera; None: OpenCV's own


def set_capture_factory(factory) -> None:
    """Open cameras through ``factory(index)`` instead of ``cv2.VideoCapture`` (tests play
    video files as cameras; None restores OpenCV's)."""
    global _capture_factory
    _capture_factory = factory


def source_opener(context, *, realtime: bool | None = None, timeout: float = 2.0):
    """``() -> StereoSource`` for the scene's Cameras settings (opened later, in a thread).

    Every setting is read now, on the main thread (``bpy`` is not thread-safe).
    """
    from ..tracking.sources import open_stereo

    s = settings(context)
    if s.source_kind == "CAMERAS":
        if s.left_camera == s.right_camera:
            raise SourceError(f"both cameras are device {s.left_camera}.",
                              "give the left and right cameras different device indices",
                              side="right")
        return partial(open_stereo, s.left_camera, s.right_camera,
                       size=(s.width, s.height), fps=s.fps, timeout=timeout,
                       capture_factory=_capture_factory)
    left, right = abspath(s.left_video), abspath(s.right_video)
    for side, path in (("left", left), ("right", right)):
        if not path:
            raise SourceError("no video file chosen.", "pick the video in the Cameras panel",
                              side=side)
    rt = s.realtime if realtime is None else realtime
    return partial(open_stereo, left, right, realtime=rt, timeout=timeout)
