"""Background jobs with progress and cancel, for the panel's longer steps. Pure.

Learning the background from N frames, learning the performer after a countdown, capturing
chessboard views and processing two video files into a take all take seconds and may wait on
a camera. The add-on runs each as a ``Job`` in a thread: the job function gets a
``JobControl`` to report progress (``ctl.progress(fraction, message)``) and to notice a cancel
(``ctl.check()`` raises ``Cancelled``); the operator's timer reads ``fraction`` and
``message`` for the progress bar and the panel, and collects ``result`` or ``error`` on the
main thread when ``done``. ``run_inline()`` runs the same function in the calling thread
(the operators' ``execute`` path, used by scripts and headless Blender).

A job function never touches bpy: it returns plain data that the operator applies.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from ..errors import GolemError


class Cancelled(Exception):
    """The user cancelled the job (ESC or the panel's Cancel)."""


class JobControl:
    """What a job function sees: progress reporting and the cancel flag."""

    def __init__(self, on_progress: Callable[[float, str], None] | None = None):
        self._cancel = threading.Event()
        self.fraction = 0.0
        self.message = ""
        self._on_progress = on_progress

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def cancel(self) -> None:
        self._cancel.set()

    def check(self) -> None:
        """Raise ``Cancelled`` when a cancel was asked for."""
        if self._cancel.is_set():
            raise Cancelled()

    def progress(self, fraction: float, message: str | None = None) -> None:
        self.fraction = min(1.0, max(0.0, float(fraction)))
        if message is not None:
            self.message = message
        if self._on_progress is not None:
            self._on_progress(self.fraction, self.message)
        self.check()

    def sleep(self, seconds: float) -> None:
        """Wait (a countdown), waking at once on cancel."""
        if self._cancel.wait(max(0.0, seconds)):
            raise Cancelled()


class Job:
    """``fn(ctl) -> result`` in a thread (``start``) or inline (``run_inline``)."""

    def __init__(self, fn: Callable[[JobControl], Any], name: str = "golem-job",
                 on_progress: Callable[[float, str], None] | None = None):
        self.fn = fn
        self.name = name
        self.ctl = JobControl(on_progress)
        self.result: Any = None
        self.error: GolemError | None = None
        self.cancelled = False
        self.done = False
        self.t_started = 0.0
        self.t_finished = 0.0
        self._thread: threading.Thread | None = None

    @property
    def fraction(self) -> float:
        return self.ctl.fraction

    @property
    def message(self) -> str:
        return self.ctl.message

    @property
    def seconds(self) -> float:
        end = self.t_finished if self.done else time.perf_counter()
        return end - self.t_started

    def _body(self) -> None:
        try:
            self.result = self.fn(self.ctl)
        except Cancelled:
            self.cancelled = True
        except GolemError as err:
            self.error = err
        except Exception as exc:  # a bug: report, never crash Blender
            traceback.print_exc()
            self.error = GolemError(f"internal error in {self.name}: {exc!r}.",
                                    "Please report this with the console output.")
        finally:
            self.t_finished = time.perf_counter()
            self.done = True

    def start(self) -> Job:
        self.t_started = time.perf_counter()
        self._thread = threading.Thread(target=self._body, name=self.name, daemon=True)
        self._thread.start()
        return self

    def run_inline(self) -> Job:
        self.t_started = time.perf_counter()
        self._body()
        return self

    def cancel(self, timeout: float = 5.0) -> bool:
        """Ask the job to stop and wait for it; True when it has ended."""
        self.ctl.cancel()
        return self.join(timeout)

    def join(self, timeout: float | None = None) -> bool:
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        return self.done
