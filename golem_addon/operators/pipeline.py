"""The live worker for the scene's settings: the learned models and the source, wired up."""

from __future__ import annotations

from ..body.stage import BodySettings
from ..live.process import FrameProcessor, load_models
from ..live.worker import LiveWorker
from .common import abspath, settings
from .sources import source_opener

READ_TIMEOUT = 2.0  # s without a frame pair before the camera is declared stopped
PREVIEW_INTERVAL = 0.25  # s: the preview image is refreshed four times per second


def live_worker(context) -> LiveWorker:
    """A (not yet started) worker: models loaded now (GolemError when one is missing),
    the source opened later, in the worker's thread."""
    s = settings(context)
    models = load_models(s.background_path, s.performer_path, abspath(s.calibration_path),
                         s.performer_height)
    body = BodySettings(height=models.height, min_cutoff=s.min_cutoff, beta=s.beta)
    return LiveWorker(source_opener(context, timeout=READ_TIMEOUT),
                      FrameProcessor(models, body), read_timeout=READ_TIMEOUT,
                      preview_interval=PREVIEW_INTERVAL if s.show_preview else None,
                      preview_width=s.preview_width)
