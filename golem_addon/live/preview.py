"""The live preview's pixels: both views' overlays side by side, ready for a Blender image.

Pure (numpy/OpenCV), run in the worker thread so the main thread only copies the buffer
into the image (``image.pixels.foreach_set(preview.pixels)``). Blender stores image pixels
as float RGBA rows from the bottom up, so the composite is converted BGR -> RGBA, flipped
vertically and scaled to 0..1 as float32, once, with array operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

GAP = 4  # px of dark gutter between the two views


@dataclass(slots=True)
class Preview:
    width: int
    height: int
    pixels: np.ndarray  # (height * width * 4,) float32, bottom row first, RGBA in 0..1


def side_by_side(left: np.ndarray, right: np.ndarray, width: int = 320) -> np.ndarray:
    """Both BGR images scaled to ``width`` px each, left | gap | right, as one BGR image."""
    h, w = left.shape[:2]
    width = max(16, int(width))
    height = max(1, round(h * width / w))
    interp = cv2.INTER_AREA if width < w else cv2.INTER_LINEAR
    out = np.zeros((height, 2 * width + GAP, 3), dtype=np.uint8)
    out[:, :width] = cv2.resize(left, (width, height), interpolation=interp)
    out[:, width + GAP:] = cv2.resize(right, (width, height), interpolation=interp)
    return out


def to_blender_pixels(bgr: np.ndarray) -> np.ndarray:
    """A BGR uint8 image as Blender's flat float32 RGBA buffer (bottom row first)."""
    rgba = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA)[::-1]
    return np.multiply(rgba, np.float32(1.0 / 255.0), dtype=np.float32).ravel()


def compose_preview(left: np.ndarray, right: np.ndarray, width: int = 320) -> Preview:
    img = side_by_side(left, right, width)
    return Preview(width=img.shape[1], height=img.shape[0], pixels=to_blender_pixels(img))
