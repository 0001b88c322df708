"""Motion registry: procedural motions and mocap clips. Pure (numpy)."""

from __future__ import annotations

from ..errors import GolemError
from .config import StudioConfig
from .motions import PROCEDURAL, PerformerMotion, procedural_motion


class MotionError(GolemError):
    """An unknown motion name."""


def list_motions() -> dict[str, str]:
    """Motion name -> one-line description."""
    return {k: d for k, (_, d) in PROCEDURAL.items()}


def resolve_motion(name: str, config: StudioConfig, seconds: float | None) -> PerformerMotion:
    if name in PROCEDURAL:
        return procedural_motion(name, config.fps, config.height, seconds,
                                 config.transition_frames)
    known = ", ".join(sorted(list_motions()))
    raise MotionError(f"unknown motion {name!r}.", f"Use one of: {known}.")
