"""Contour analysis (paper section 3, step 2.1): the silhouette's short-range curves. Pure.

The silhouette contour (``cv2.findContours`` on the coarse mask) is scanned for points of
high convex curvature, the "hot spots" where a limb or the head ends: head top, hand and
foot tips. The measure is the k-curvature: at contour point ``p_i`` the angle between
``p_{i-k} - p_i`` and ``p_{i+k} - p_i``; a hot spot is a convex point whose angle is below
``max_angle_deg`` and the sharpest within ``k`` points along the contour. ``k`` follows the
silhouette's size (``k_fraction`` of its height in contour steps), so the same limbs are
found whatever the performer's distance from the camera. Vectorised over the contour
points; a sliding maximum (``cv2.dilate`` on a 1-row image) does the non-maximum
suppression.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class ContourConfig:
    k_fraction: float = 0.07  # k = k_fraction x silhouette height (contour steps)
    min_k: int = 2
    max_angle_deg: float = 70.0
    max_spots: int = 10
    min_points: int = 12  # contours shorter than this have no hot spots


def hot_spots(contour: np.ndarray, height_steps: float,
              config: ContourConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Hot spots of one closed contour ``(N, 2)`` (any integer or float coordinates).

    Returns ``(indices (K,), sharpness (K,))``: the contour indices of the hot spots, and
    ``cos(angle)`` at each (1 = a needle, 0 = a right angle), sharpest first.
    """
    config = config or ContourConfig()
    n = len(contour)
    if n < config.min_points:
        return np.zeros(0, np.intp), np.zeros(0)
    k = int(max(config.min_k, round(config.k_fraction * height_steps)))
    k = min(k, (n - 1) // 3)
    if k < 1:
        return np.zeros(0, np.intp), np.zeros(0)
    p = np.ascontiguousarray(contour.reshape(-1, 2), dtype=np.float32)
    z = p.view(np.complex64)[:, 0]  # x + i y
    ext = np.concatenate((z[-k:], z, z[:k]))
    # conj(a) * b = a.b + i (a x b), with a, b the vectors to the points k before and after.
    w = np.conj(ext[:n] - z) * (ext[2 * k:] - z)
    score = w.real / (np.abs(w) + 1e-6)
    # Convex points turn the same way as the contour's orientation (its signed area).
    score[w.imag * cv2.contourArea(p, oriented=True) >= 0] = -1.0
    # Non-maximum suppression over +-k contour points (circular).
    ext = np.concatenate((score[-k:], score, score[:k]))[None]
    local = cv2.dilate(ext, _kernel(k))[0, k:k + n]
    cand = np.flatnonzero((score >= local) & (score > _cos(config.max_angle_deg)))
    if len(cand) == 0:
        return np.zeros(0, np.intp), np.zeros(0)
    if len(cand) == 1:
        return cand, score[cand].astype(float)
    # Plateaus give neighbouring equal maxima: keep one per k-neighbourhood.
    order = sorted(cand.tolist(), key=lambda i: -score[i])
    kept: list[int] = []
    for i in order:
        if all(min(abs(i - j), n - abs(i - j)) > k for j in kept):
            kept.append(i)
            if len(kept) == config.max_spots:
                break
    idx = np.array(kept, np.intp)
    return idx, score[idx].astype(float)


@functools.lru_cache(maxsize=64)
def _kernel(k: int) -> np.ndarray:
    return np.ones((1, 2 * k + 1), np.uint8)


@functools.lru_cache(maxsize=16)
def _cos(deg: float) -> float:
    return float(np.cos(np.radians(deg)))
