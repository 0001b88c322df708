"""The per-frame pipeline the live worker runs, and the learned models it needs. Pure.

frame pair -> ``Tracker2D`` per view (``ViewObservation``) -> ``StereoSolver``
(``BodyPoints``) -> ``BodyStage`` (One-Euro smoothing + IK: ``Pose``): the straight line of
``golem_addon.tracking.pipeline.Pipeline``, with ``BodyStage`` as its pose solver; a few
times per second also the tracker's overlay of both views for the preview.

``StereoModels`` holds what the Background, Performer and Calibration steps learned (one
background and one performer model per camera, the calibration, the performer's height)
and loads them from the files those steps saved, checking them against the cameras' size.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..body.stage import BodySettings, BodyStage
from ..errors import CalibrationError, LearningError
from ..tracking.types import SIDES, FramePair
from .steps import load_backgrounds, side_paths
from .worker import Processed


@dataclass
class StereoModels:
    backgrounds: tuple  # (left, right) BackgroundModel
    performers: tuple  # (left, right) PerformerModel
    calibration: object  # Calibration
    height: float

    @property
    def size(self) -> tuple[int, int]:
        return tuple(self.backgrounds[0].size)


def load_performers(stem: str | Path, size: tuple[int, int] | None = None):
    from ..tracking.colour import PerformerModel

    if not stem:
        raise LearningError("no performer learned yet.",
                            "learn the performer (Performer panel) in the reference pose.")
    return tuple(PerformerModel.load(p, expected_size=size, side=side)
                 for p, side in zip(side_paths(stem, ".json"), SIDES, strict=True))


def load_models(background: str, performer: str, calibration: str, height: float,
                size: tuple[int, int] | None = None) -> StereoModels:
    """The models saved by the panel's steps; LearningError/CalibrationError when one is
    missing or does not fit the cameras' ``size``."""
    from ..tracking.calibration import load_calibration

    if not calibration:
        raise CalibrationError("no calibration loaded.",
                               "load or make one in the Calibration panel.")
    backgrounds = load_backgrounds(background, size)
    size = size or tuple(backgrounds[0].size)
    performers = load_performers(performer, size)
    calib = load_calibration(calibration, (size, size))
    if not height or height <= 0:
        raise LearningError("the performer's height is unknown.",
                            "learn the performer (Performer panel) in the reference pose.")
    return StereoModels(backgrounds, performers, calib, float(height))


class _Tracker:
    """A ``Tracker2D`` whose ``debug`` layers (for the preview overlay) can be switched on
    per frame; everything else (``swap_labels``, ``reset``, ``size``) is the tracker's."""

    def __init__(self, tracker):
        self.tracker = tracker
        self.debug = False

    def track(self, image, index: int = 0, timestamp: float = 0.0):
        return self.tracker.track(image, index, timestamp, debug=self.debug)

    def __getattr__(self, name):
        return getattr(self.tracker, name)


class FrameProcessor:
    """``processor(pair, want_overlay) -> Processed``: one frame pair through the pipeline
    (``golem_addon.tracking.pipeline.Pipeline`` with ``BodyStage`` as its pose solver)."""

    def __init__(self, models: StereoModels, body: BodySettings | None = None):
        from ..tracking.pipeline import Models, Pipeline, make_trackers

        self.models = models
        self.body = BodyStage(body or BodySettings(height=models.height))
        trackers = make_trackers(Models(models.backgrounds, models.performers))
        self._switches = [_Tracker(t) for t in trackers]
        self.pipeline = Pipeline(models.calibration, self._switches, height=models.height,
                                 pose_solver=self.body)

    @property
    def trackers(self):
        return [s.tracker for s in self._switches]

    @property
    def scene_problem(self) -> str:
        """A view whose background no longer matches its scene (``BackgroundWatch``), or ""."""
        return self.pipeline.watch.problem

    def reset(self) -> None:
        self.pipeline.reset()
        self.body.reset()

    def process(self, pair: FramePair, debug: bool = False):
        """The pipeline's ``FrameResult`` (views with debug layers when ``debug``)."""
        for s in self._switches:
            s.debug = debug
        return self.pipeline.process(pair)

    def observe(self, pair: FramePair, debug: bool = False):
        """Only the 2D views of a pair (does not advance stereo or body state)."""
        return [s.tracker.track(pair.view(k), pair.index, (pair.t_left, pair.t_right)[k],
                                debug=debug) for k, s in enumerate(self._switches)]

    def points(self, pair: FramePair, debug: bool = False):
        r = self.process(pair, debug)
        return r.body, r.views

    def __call__(self, pair: FramePair, want_overlay: bool = False) -> Processed:
        r = self.process(pair, want_overlay)
        overlays = None
        if want_overlay:
            from ..tracking.overlay import draw_overlay

            overlays = (draw_overlay(pair.left, r.views[0]), draw_overlay(pair.right, r.views[1]))
        return Processed(points=r.body, pose=r.pose, overlays=overlays, stereo=r.stereo)
