"""Synthetic 2D observations from exact 3D truth, with the 2D tracker's kinds of error.

Used by ``tests/test_stereo.py`` and ``bench/bench_stereo.py`` to test the symbolic stereo,
its label check and the recovery systems in isolation from the 2D tracker (whose own
errors are then injected on purpose, with known ground truth):

* pixel noise on every centroid (and, when given, the studio's visible-region centroids in
  place of the projected part centres, which is what a real tracker measures);
* merges: two parts whose image regions overlap (``PART_RADIUS``) share one region
  (both report its centroid with a common ``merged`` id, or with ``merged_px`` each its
  own position with that much noise, as ``Tracker2D`` estimates each part inside the
  region; state TRACKED, or PREDICTED as ``Tracker2D`` reports a shared region's parts
  with ``tracker2d_merges``); when they separate, the labels come out exchanged with
  probability ``p_swap_after_merge`` (the 2D tracker's first recovery system failing);
* spontaneous swaps of the hands (or feet) in one view at given frames;
* parts dropped from one view (``states`` lost) for a few frames.

A ``SyntheticTracker`` keeps its (possibly wrong) labelling until told ``swap_labels(a, b)``,
as the real 2D tracker does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from golem_addon.tracking.types import (
    FEET,
    HANDS,
    HEAD,
    N_PARTS,
    PartState,
    ViewObservation,
)

PAIRS = {"hands": HANDS, "feet": FEET}
# Approximate radius of each part's image region, metres at the part's depth (head, hands,
# shoes seen from the front): two regions merge when their centres come closer than the sum.
PART_RADIUS = np.array([0.10, 0.05, 0.05, 0.05, 0.05])


@dataclass
class ErrorModel:
    noise_px: float = 0.7
    merge: bool = False  # merge parts whose image regions overlap (PART_RADIUS)
    tracker2d_merges: bool = False  # merged parts PREDICTED (Tracker2D's report), not TRACKED
    merged_px: float | None = None  # merged parts at their own position, this noise (px)
    p_swap_after_merge: float = 0.0
    swaps: list[tuple[int, int, str]] = field(default_factory=list)  # (frame, side, group)
    drops: list[tuple[int, int, int, int]] = field(default_factory=list)  # frame, side, part, n
    seed: int = 0


class SyntheticTracker:
    """One view's fake 2D tracker over precomputed true pixel positions (T, 5, 2)."""

    def __init__(self, side: int, uv: np.ndarray, size: tuple[int, int], fps: float,
                 errors: ErrorModel, visible: np.ndarray | None = None,
                 scale: np.ndarray | None = None):
        self.side = side
        self.uv = uv
        self.size = size
        self.fps = fps
        self.errors = errors
        self.visible = visible  # (T, 5) bool or None
        self.scale = scale  # (T, 5) pixels per metre at each part's depth
        self.rng = np.random.default_rng(errors.seed * 2 + side)
        self.perm = np.arange(N_PARTS)  # reported part p shows true part perm[p]
        self._was_merged: dict[tuple[int, int], bool] = {}
        self.injected: list[tuple[int, str]] = []  # (frame, what)

    def swap_labels(self, a: int, b: int) -> None:
        self.perm[[a, b]] = self.perm[[b, a]]

    def _exchange(self, a: int, b: int, frame: int, why: str) -> None:
        ia, ib = int(np.flatnonzero(self.perm == a)[0]), int(np.flatnonzero(self.perm == b)[0])
        self.perm[[ia, ib]] = self.perm[[ib, ia]]
        self.injected.append((frame, why))

    def track(self, index: int) -> ViewObservation:
        e = self.errors
        true = self.uv[index].copy()
        w, h = self.size
        states = np.full(N_PARTS, PartState.TRACKED, dtype=np.int8)
        merged = np.full(N_PARTS, -1, dtype=np.int8)
        inside = (true[:, 0] >= 0) & (true[:, 0] < w) & (true[:, 1] >= 0) & (true[:, 1] < h)
        states[~inside] = PartState.LOST
        if self.visible is not None:
            states[~self.visible[index]] = PartState.LOST
        for frame, side, group in e.swaps:
            if frame == index and side == self.side:
                self._exchange(*PAIRS[group], index, f"swap {group}")
        meas = true + self.rng.normal(0.0, e.noise_px, true.shape)
        if e.merge:
            gid = 0
            for a, b in ((HANDS[0], HANDS[1]), (HEAD, HANDS[0]), (HEAD, HANDS[1]),
                         (FEET[0], FEET[1])):
                reach = PART_RADIUS[a] + PART_RADIUS[b]
                close = bool(np.linalg.norm(true[a] - true[b]) < reach * self.scale[index, b])
                if close:
                    if e.merged_px is None:  # both at the region's centroid
                        m = 0.5 * (meas[a] + meas[b])
                        meas[a] = meas[b] = m
                    else:  # each at its own position (an estimate inside the region)
                        meas[a] = true[a] + self.rng.normal(0.0, e.merged_px, 2)
                        meas[b] = true[b] + self.rng.normal(0.0, e.merged_px, 2)
                    merged[a] = merged[b] = gid
                    gid += 1
                    if e.tracker2d_merges:
                        for p in (a, b):
                            if states[p] == PartState.TRACKED:
                                states[p] = PartState.PREDICTED
                elif self._was_merged.get((a, b)) and a != HEAD and \
                        self.rng.random() < e.p_swap_after_merge:
                    self._exchange(a, b, index, "swap after merge")
                self._was_merged[(a, b)] = close
        for frame, side, part, n in e.drops:
            if side == self.side and frame <= index < frame + n:
                states[part] = PartState.LOST
        cent = meas[self.perm]
        st = states[self.perm]
        mg = merged[self.perm]
        cent[st == PartState.LOST] = np.nan
        return ViewObservation(index=index, timestamp=index / self.fps, size=self.size,
                               centroids=cent, states=st, merged=mg, found=True,
                               confidence=np.where(st == PartState.TRACKED, 1.0, 0.0),
                               areas=np.where(st == PartState.LOST, 0.0, 400.0))


def make_trackers(cameras, truth: np.ndarray, fps: float, errors: ErrorModel,
                  uv: tuple[np.ndarray, np.ndarray] | None = None,
                  visible: tuple[np.ndarray, np.ndarray] | None = None):
    """Two ``SyntheticTracker`` from truth part centres (T, 5, 3) seen by ``cameras``.

    ``uv`` may give the measured pixel positions per view instead (e.g. the studio's
    visible-region centroids); ``visible`` per-view (T, 5) visibility.
    """
    if uv is None:
        uv = tuple(cam.project(truth) for cam in cameras)
    scale = [cam.K[0, 0] / cam.depth(truth) for cam in cameras]
    return tuple(SyntheticTracker(side, uv[side], cameras[side].size, fps, errors,
                                  None if visible is None else visible[side], scale[side])
                 for side in (0, 1))


def label_errors(positions: np.ndarray, truth: np.ndarray, margin: float = 0.1) -> np.ndarray:
    """Frames (T,) where the hands or the feet come out with left and right exchanged."""
    bad = np.zeros(len(truth), dtype=bool)
    for a, b in (HANDS, FEET):
        pa, pb = positions[:, a], positions[:, b]
        ta, tb = truth[:, a], truth[:, b]
        right = np.linalg.norm(pa - ta, axis=1) + np.linalg.norm(pb - tb, axis=1)
        crossed = np.linalg.norm(pa - tb, axis=1) + np.linalg.norm(pb - ta, axis=1)
        with np.errstate(invalid="ignore"):
            bad |= crossed + margin < right
    return bad


def occlusion_events(cameras, truth: np.ndarray, a: int, b: int) -> list[tuple[int, int]]:
    """(start, stop) frame ranges where the regions of parts a and b overlap in a view."""
    close = np.zeros(len(truth), dtype=bool)
    for cam in cameras:
        u = cam.project(truth)
        px = (PART_RADIUS[a] + PART_RADIUS[b]) * cam.K[0, 0] / cam.depth(truth[:, b])
        close |= np.linalg.norm(u[:, a] - u[:, b], axis=1) < px
    ev, start = [], None
    for i, c in enumerate(close):
        if c and start is None:
            start = i
        elif not c and start is not None:
            ev.append((start, i))
            start = None
    if start is not None:
        ev.append((start, len(close)))
    return ev


def recovery_frames(bad: np.ndarray, stop: int, hold: int = 10) -> int | None:
    """Frames after ``stop`` until the labels are right and stay right for ``hold`` frames."""
    n = len(bad)
    for k in range(stop, n):
        if not bad[k:min(n, k + hold)].any():
            return k - stop
    return None
