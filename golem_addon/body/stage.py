"""The body stage: 3D tracks to poses, frame by frame or for a whole take. Pure.

The last stage of the pipeline (``tracking.pipeline``'s pose solver), shared by the add-on's
live session, *Recover Take* and ``golem track``: One-Euro smoothing of the five part positions
(``golem_addon.body.smoothing``), then the heuristic IK (``golem_addon.body.ik``) on the
performer's skeleton. The take journal stores the tracks *before* this stage, with the
height and smoothing parameters in its header, so *Recover Take* solves a recording with
exactly the settings the live session used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import BodyError, TakeError
from ..tracking.types import BodyPoints, Pose
from .ik import BodySolver
from .skeleton import HEIGHT_RANGE, height_ok, skeleton_for_height
from .smoothing import DEFAULT_BETA, DEFAULT_MIN_CUTOFF, PointSmoother

DEFAULT_HEIGHT = 1.75  # m, when no performer was learned


@dataclass(frozen=True)
class BodySettings:
    height: float = DEFAULT_HEIGHT
    min_cutoff: float = DEFAULT_MIN_CUTOFF
    beta: float = DEFAULT_BETA

    @classmethod
    def from_header(cls, header: dict) -> BodySettings:
        """The settings a take journal's header recorded (defaults where absent)."""
        sm = header.get("smoothing") or {}
        try:
            out = cls(height=float(header.get("height") or DEFAULT_HEIGHT),
                      min_cutoff=float(sm.get("min_cutoff", DEFAULT_MIN_CUTOFF)),
                      beta=float(sm.get("beta", DEFAULT_BETA)))
        except (TypeError, ValueError, AttributeError):
            out = None
        if out is None or not (height_ok(out.height) and out.min_cutoff > 0
                               and out.beta >= 0):
            lo, hi = HEIGHT_RANGE
            raise BodyError(f"the take's header has no usable body settings (height "
                            f"{header.get('height')!r}, smoothing {sm!r}).",
                            "the file is damaged: repair its first line (height in metres "
                            f"within {lo}-{hi}, min_cutoff > 0, beta >= 0)")
        return out

    def header(self) -> dict:
        return {"height": self.height,
                "smoothing": {"min_cutoff": self.min_cutoff, "beta": self.beta}}


class BodyStage:
    """Frame by frame: ``body(points) -> Pose`` (keeps the filter and solver state).

    A stage started mid-take (a stretch solved again, a recovered take) is best started from
    a known state: ``body(points, previous=pose)`` continues the solver from ``pose`` (its
    heading and parts), ``warm_start(points)`` from the first frames solved backwards."""

    def __init__(self, settings: BodySettings | None = None):
        self.settings = settings or BodySettings()
        s = self.settings
        self.smoother = PointSmoother(min_cutoff=s.min_cutoff, beta=s.beta)
        self.solver = BodySolver(skeleton_for_height(s.height))
        self._seed: Pose | None = None

    def reset(self) -> None:
        self.smoother.reset()
        self.solver.reset()
        self._seed = None

    def __call__(self, points: BodyPoints, previous: Pose | None = None) -> Pose:
        if previous is None and self._seed is not None and any_seen(points):
            previous, self._seed = self._seed, None
        return self.solver.solve(self.smoother(points), previous)

    def warm_start(self, points: Sequence[BodyPoints], frames: int = 45) -> None:
        """Start the next frame from the state a fresh stage reaches at ``points[0]`` when
        run backwards in time over the first ``frames`` (the heading settles there, with
        the take itself to go on), instead of from nothing: a take that starts mid-walk.
        (Frames before the first part is seen keep the rest pose, as from nothing.)"""
        first = next((k for k, p in enumerate(points) if any_seen(p)), len(points))
        head = list(points[first:first + max(1, int(frames))])
        if len(head) < 2:
            return
        back = BodyStage(self.settings)
        pose = None
        for p in reversed(head):  # time reversed: timestamps negated, so they increase
            pose = back(BodyPoints(index=p.index, timestamp=-float(p.timestamp),
                                   positions=p.positions, states=p.states,
                                   residuals=p.residuals))
        t0, t1 = float(head[0].timestamp), float(head[1].timestamp)
        step = t1 - t0 if t1 > t0 else 1.0 / self.solver.config.frame_rate
        self._seed = Pose(index=int(head[0].index) - 1, timestamp=t0 - step,
                          root_translation=pose.root_translation, rotations=pose.rotations,
                          joints=pose.joints)


def any_seen(points: BodyPoints) -> bool:
    """Whether any part of ``points`` has a position (before that, a solver gives the rest
    pose: nothing to start from)."""
    return bool(np.isfinite(np.asarray(points.positions, dtype=np.float64)).all(axis=-1).any())


def solve_points(points: Sequence[BodyPoints], settings: BodySettings | None = None
                 ) -> list[Pose]:
    """The poses of a whole take of tracks, as ``BodyStage`` would have produced them."""
    if not points:
        raise TakeError("the take has no frames.", "record at least one frame.")
    body = BodyStage(settings)
    return [body(p) for p in points]
