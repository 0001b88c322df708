"""The per-frame pipeline the live worker runs, and the learned models it needs. Pure.

frame pair -> ``Tracker2D`` per view (``ViewObservation``) -> ``StereoSolver``
(``BodyPoints``) -> ``LiveBody`` (One-Euro smoothing + IK: ``Pose``); a few times per second
also the tracker's overlay of both views for the preview.

``StereoModels`` holds what the Background, Performer and Calibration steps learned (one
background and one performer model per camera, the calibration, the performer's height)
and loads them from the files those steps saved, checking them against the cameras' size.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import CalibrationError, LearningError
from ..tracking.types import SIDES, FramePair
from .solve import BodySettings, LiveBody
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


class FrameProcessor:
    """``processor(pair, want_overlay) -> Processed``: one frame pair through the pipeline."""

    def __init__(self, models: StereoModels, body: BodySettings | None = None):
        from ..tracking.stereo import StereoSolver
        from ..tracking.tracker2d import Tracker2D

        self.models = models
        self.trackers = [Tracker2D(bg, pf, side=side) for bg, pf, side in
                         zip(models.backgrounds, models.performers, SIDES, strict=True)]
        # The trackers cannot be told about a stereo-level relabelling: the solver keeps
        # the label permutation itself.
        self.stereo = StereoSolver(models.calibration, height=models.height, own_labels=True)
        self.body = LiveBody(body or BodySettings(height=models.height))

    def reset(self) -> None:
        for t in self.trackers:
            t.reset()
        self.stereo.reset()
        self.body.reset()

    def observe(self, pair: FramePair, debug: bool = False):
        return [t.track(pair.view(k), pair.index, (pair.t_left, pair.t_right)[k], debug=debug)
                for k, t in enumerate(self.trackers)]

    def points(self, pair: FramePair, debug: bool = False):
        obs = self.observe(pair, debug)
        return self.stereo.solve(*obs).body, obs

    def __call__(self, pair: FramePair, want_overlay: bool = False) -> Processed:
        points, obs = self.points(pair, want_overlay)
        pose = self.body(points)
        overlays = None
        if want_overlay:
            from ..tracking.overlay import draw_overlay

            overlays = (draw_overlay(pair.left, obs[0]), draw_overlay(pair.right, obs[1]))
        return Processed(points=points, pose=pose, overlays=overlays)
