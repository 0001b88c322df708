"""Errors that reach users: each names the problem and the fix.

Pure module (no bpy). The CLI prints ``str(err)`` and exits non-zero; the add-on reports it
in the panel. Never raise a bare exception for a condition a user can cause.
"""

from __future__ import annotations


class GolemError(Exception):
    """A problem a user can fix. ``side`` is "left"/"right" when one camera is concerned."""

    exit_code = 2

    def __init__(self, problem: str, fix: str | None = None, *, side: str | None = None):
        self.problem = problem
        self.fix = fix
        self.side = side
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = f"{self.side} camera: " if self.side else ""
        text = f"{where}{self.problem}"
        if self.fix:
            text += f" Fix: {self.fix}"
        return text


class SourceError(GolemError):
    """A frame source cannot be opened, disagrees with its twin, or stopped delivering."""


class LearningError(GolemError):
    """Background or performer learning could not produce a trustworthy model."""


class CalibrationError(GolemError):
    """Calibration input is degenerate, or a calibration file is invalid."""


class TakeError(GolemError):
    """A take, journal or export file is unusable."""


class BodyError(GolemError, ValueError):
    """A body setting (the performer's height, the smoothing) is out of range."""
