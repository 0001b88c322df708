"""The 2D body tracker of the paper's section 3: one per camera. Pure (numpy/OpenCV).

``Tracker2D(background, performer).track(image, index, timestamp)`` runs, per frame:

1. ``segment.Segmenter``: the multi-resolution scan (7x5 search until found, coarse
   silhouette in a region of interest, colour-class blocks refined at full resolution),
2. ``contour.hot_spots``: the contour's short-range curves (head, hand and foot tips),
3. ``labelling.Labeller``: assignment of colour regions to head, hands and feet, 2D
   prediction, merges and occlusion matching, recovery of lost parts,

and returns a ``types.ViewObservation``. ``track(..., debug=True)`` also keeps the
intermediate layers (``DebugLayers``) in ``obs.debug`` for ``overlay.draw_overlay``.

What the observation's per-part values mean:

* TRACKED: the part has a colour region of its own; ``centroids`` is that region's
  full-resolution centroid, ``areas`` its pixel count, ``bboxes`` its box (block accurate),
  ``confidence`` 0.5-1 (lower when its area is far from the part's usual area).
* PREDICTED with ``merged >= 0``: the part shares a region with the parts of the same
  ``merged`` id (hand over face, hands or feet together); ``centroids`` is its estimate
  inside the region, ``areas`` its share; ``confidence`` 0.5 when its own lobe is seen,
  0.3 when it is hidden behind the others.
* PREDICTED with ``merged == -1``: no region (hidden behind the body, or too small this
  frame): the 2D prediction, for at most ``LabelConfig.max_predict_frames`` frames; area 0,
  confidence decaying from 0.3.
* LOST: NaN centroid and box, area, velocity and confidence 0.

``velocities`` are the filter's px/frame; ``hot_spots`` the contour's tips (px);
``fraction_analysed`` the fraction of the image's pixels read this frame; ``coverage`` the
share of the image the coarse silhouette covers (a performer at 4 m: about a tenth; a
background that no longer matches the scene: nearly all).
``Tracker2D.times``, when set to a dict, accumulates seconds per stage (the benchmark's
breakdown). One tracker per camera; ``reset()`` forgets the tracks (a new take).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from time import perf_counter

import numpy as np

from ..errors import LearningError, SourceError
from .background import BackgroundModel
from .colour import PerformerModel
from .contour import ContourConfig, hot_spots
from .labelling import LabelConfig, Labeller
from .segment import SegmentConfig, Segmenter
from .types import ViewObservation

_NO_SPOTS = np.zeros((0, 2))


@dataclass(frozen=True)
class TrackerConfig:
    """All the 2D tracker's settings, by stage."""

    segment: SegmentConfig = field(default_factory=SegmentConfig)
    contour: ContourConfig = field(default_factory=ContourConfig)
    label: LabelConfig = field(default_factory=LabelConfig)


@dataclass(slots=True)
class DebugLayers:
    """One frame's intermediate layers (paper fig. 4), in full-resolution pixels."""

    step: int
    roi: tuple[int, int, int, int]  # cell rows r0:r1, cols c0:c1 of ``silhouette``
    silhouette: np.ndarray | None  # coarse mask (uint8, 0/1) of the roi
    contours: list  # [(N, 2) float32 px]
    class_pixels: np.ndarray  # (n, 2) px of colour-class pixels
    class_codes: np.ndarray  # (n,) their class codes (colour.CLASS_CODE)
    regions: dict  # class code -> segment.ClassRegions
    bbox: np.ndarray  # silhouette x0, y0, x1, y1


def _coverage(seg, w: int, h: int) -> float:
    """The share of the image (w x h px) the coarse silhouette's cells cover."""
    if seg.silhouette is None or not seg.found:
        return 0.0
    return min(1.0, float(np.count_nonzero(seg.silhouette)) * seg.step * seg.step / (w * h))


class Tracker2D:
    """Tracks head, hands and feet in one camera's images."""

    def __init__(self, background: BackgroundModel, performer: PerformerModel,
                 config: TrackerConfig | None = None, *, side: str | None = None):
        self.side = side or background.side or performer.side
        if tuple(background.size) != tuple(performer.size):
            raise LearningError(
                f"the background model is {background.size[0]}x{background.size[1]} but the "
                f"performer model is {performer.size[0]}x{performer.size[1]}.",
                "learn both at the camera's current resolution.", side=self.side)
        self.config = config or TrackerConfig()
        self.size = background.size
        self.segmenter = Segmenter(background, performer, self.config.segment)
        self.labeller = Labeller(performer, self.config.label)
        self.times: dict[str, float] | None = None

    @property
    def step(self) -> int:
        return self.segmenter.step

    def reset(self) -> None:
        self.segmenter.reset()
        self.labeller.reset()

    def track(self, image: np.ndarray, index: int = 0, timestamp: float = 0.0,
              debug: bool = False) -> ViewObservation:
        w, h = self.size
        if image.shape != (h, w, 3) or image.dtype != np.uint8:
            raise SourceError(
                f"the frame is {image.dtype} {image.shape}, the tracker expects {w}x{h} BGR "
                "uint8 images.",
                f"set the camera to {w}x{h} or learn background and performer again at its "
                "resolution.", side=self.side)
        seg = self.segmenter.segment(image, debug)
        t0 = perf_counter()
        spots = _NO_SPOTS
        contours_px = []
        if seg.found:
            height_steps = seg.sil_cells[3] - seg.sil_cells[1]
            found = []
            for c in seg.contours:
                idx, _ = hot_spots(c, height_steps, self.config.contour)
                if len(idx):
                    found.append(c[idx])
                if debug:
                    contours_px.append(seg.to_pixels(c))
            if found:
                spots = seg.to_pixels(np.concatenate(found)).astype(np.float64)
        t1 = perf_counter()
        parts = self.labeller.update(seg, spots, index)
        t2 = perf_counter()
        obs = ViewObservation(
            index=index, timestamp=timestamp, size=(w, h), centroids=parts.centroids,
            areas=parts.areas, bboxes=parts.bboxes, velocities=parts.velocities,
            states=parts.states, confidence=parts.confidence, merged=parts.merged,
            found=seg.found, fraction_analysed=seg.fraction_analysed, hot_spots=spots,
            coverage=_coverage(seg, w, h))
        if debug:
            obs.debug = DebugLayers(
                seg.step, seg.roi, seg.silhouette, contours_px,
                seg.class_pixels if seg.class_pixels is not None else np.zeros((0, 2)),
                seg.class_codes if seg.class_codes is not None else np.zeros(0, np.uint8),
                seg.regions, seg.bbox)
        if self.times is not None:
            t = self.times
            for k, v in seg.times.items():
                t[k] = t.get(k, 0.0) + v
            t["contour"] = t.get("contour", 0.0) + (t1 - t0)
            t["labelling"] = t.get("labelling", 0.0) + (t2 - t1)
            t["output"] = t.get("output", 0.0) + (perf_counter() - t2)
        return obs
