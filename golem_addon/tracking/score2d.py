"""Scoring the 2D tracker against the studio's exact truth (benchmark and tests). Pure.

Everything is per view (one camera) and per part, in full-resolution pixels. The truth is a
``studio.Take``: ``truth.visible`` / ``truth.centroid`` (the part's visible pixels and their
mean), ``truth.unoccluded``, ``truth.occluded`` and the per-pixel label maps
``take.labels`` (label = part index + 1).

Definitions (used by ``bench/bench_tracker2d.py`` and the tests):

* **Contact** of two parts of one colour class (head-hand, hand-hand, foot-foot) in a
  frame: their visible pixels are 8-adjacent in the label map (their colour regions touch,
  so no tracker can see two regions), or one of them is occluded (``truth.occluded``) and
  their projected centres are closer than the sum of their unoccluded radii
  (``sqrt(unoccluded / pi)``), i.e. one hides behind the other.
* **Clear** part-frame: the part is visible, not occluded, and in contact with no part of
  its colour class. Centroid errors and the labelling rate are measured on clear frames.
* A part is **labelled right** in a frame when it is not LOST, its reported centroid is
  within ``r + 3`` px of its truth centroid (``r = sqrt(visible / pi)``), and nearer to its
  own truth centroid than to that of any other visible part of its class. On clear frames
  the labelling rate also requires the state TRACKED.
* An **occlusion event** of a pair is a maximal run of contact frames (runs separated by a
  single frame are joined). The hands (or head and hand) **separate** at the first frame
  ``s`` after the run. The event is **recovered within 3 frames** when each part is
  labelled right on its first five frames from ``s + 3`` on in which it is not occluded
  (a part still hidden by something else, e.g. behind the body, cannot be labelled by any
  tracker; fewer frames when the take ends or the pair touches again first). Events with
  no such frame to check are not scored.
* **Coverage** of a part: the fraction of frames with the part in view in which the tracker
  gives it a position (state not LOST); ``measured`` counts TRACKED only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .types import HEAD, L_FOOT, L_HAND, N_PARTS, PARTS, R_FOOT, R_HAND, PartState

PAIRS: tuple[tuple[int, int], ...] = ((HEAD, L_HAND), (HEAD, R_HAND), (L_HAND, R_HAND),
                                      (L_FOOT, R_FOOT))
PAIR_KIND = {(HEAD, L_HAND): "head-hand", (HEAD, R_HAND): "head-hand",
             (L_HAND, R_HAND): "hand-hand", (L_FOOT, R_FOOT): "foot-foot"}
CLASS_OF = (0, 0, 0, 1, 1)
GRACE = 3  # frames after separation before the labels must be right
CHECK = 5  # frames checked from then on


@dataclass
class ViewTrack:
    """What a tracker reported for consecutive frames of one view."""

    frames: np.ndarray  # (n,) frame indices into the take
    centroids: np.ndarray  # (n, 5, 2)
    states: np.ndarray  # (n, 5) PartState codes
    merged: np.ndarray  # (n, 5)
    found: np.ndarray  # (n,) bool
    fraction: np.ndarray  # (n,) fraction of pixels read


def run_tracker(tracker, images, frames) -> ViewTrack:
    """Track ``images[i]`` for i in ``frames`` (in order) and collect the observations."""
    frames = np.asarray(list(frames), int)
    n = len(frames)
    out = ViewTrack(frames, np.full((n, N_PARTS, 2), np.nan), np.full((n, N_PARTS), 2, np.int8),
                    np.full((n, N_PARTS), -1, np.int8), np.zeros(n, bool), np.zeros(n))
    for k, i in enumerate(frames):
        obs = tracker.track(images[i], int(i), float(i) / 30.0)
        out.centroids[k] = obs.centroids
        out.states[k] = obs.states
        out.merged[k] = obs.merged
        out.found[k] = obs.found
        out.fraction[k] = obs.fraction_analysed
    return out


@dataclass
class Event:
    kind: str
    pair: tuple[int, int]
    start: int  # first contact frame
    end: int  # last contact frame
    recovered: bool | None  # None: nothing to check after it


@dataclass
class ViewScore:
    """Scores of one view of one take."""

    errors: list = field(default_factory=lambda: [[] for _ in range(N_PARTS)])  # clear, TRACKED
    clear: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS, int))
    right: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS, int))
    in_view: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS, int))
    covered: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS, int))
    measured: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS, int))
    events: list = field(default_factory=list)
    fraction: list = field(default_factory=list)
    wrong: list = field(default_factory=list)  # (frame, part) clear but not labelled right


def contacts(take, side: int, frames) -> np.ndarray:
    """(n, len(PAIRS)) bool: the pair's colour regions touch or one hides the other."""
    t = take.truth
    frames = np.asarray(list(frames), int)
    out = np.zeros((len(frames), len(PAIRS)), bool)
    kernel = np.ones((3, 3), np.uint8)
    h, w = take.labels.shape[2:]
    for k, f in enumerate(frames):
        vis = t.visible[f, side]
        un = t.unoccluded[f, side]
        occ = t.occluded[f, side]
        ppx = t.parts_px[f, side]
        rad = np.sqrt(np.maximum(un, 0) / np.pi)
        for j, (a, b) in enumerate(PAIRS):
            if not (np.isfinite(ppx[a]).all() and np.isfinite(ppx[b]).all()):
                continue
            dist = float(np.linalg.norm(ppx[a] - ppx[b]))
            if (occ[a] or occ[b]) and dist < rad[a] + rad[b]:
                out[k, j] = True
                continue
            if vis[a] == 0 or vis[b] == 0 or dist > 2.5 * (rad[a] + rad[b]) + 6:
                continue
            half = 2.5 * max(rad[a], rad[b]) + 6
            cx, cy = 0.5 * (ppx[a] + ppx[b])
            half += 0.5 * dist
            x0, x1 = int(max(0, cx - half)), int(min(w, cx + half + 1))
            y0, y1 = int(max(0, cy - half)), int(min(h, cy + half + 1))
            crop = take.labels[side, f, y0:y1, x0:x1]
            ma = (crop == a + 1).view(np.uint8)
            mb = crop == b + 1
            if ma.any() and mb.any():
                out[k, j] = bool((cv2.dilate(ma, kernel).view(bool) & mb).any())
    return out


def _right(c, p, f, side, truth, strict_state=None) -> bool:
    """Part p's reported centroid c is its own (see the module docstring)."""
    if not np.isfinite(c).all():
        return False
    vis = truth.visible[f, side]
    tc = truth.centroid[f, side]
    r = np.sqrt(vis[p] / np.pi)
    d = float(np.hypot(*(c - tc[p])))
    if d > r + 3.0:
        return False
    for q in range(N_PARTS):
        if q != p and CLASS_OF[q] == CLASS_OF[p] and vis[q] > 0:
            if float(np.hypot(*(c - tc[q]))) < d:
                return False
    return True


def score_view(track: ViewTrack, take, side: int, frames=None) -> ViewScore:
    """Score ``track`` on the frames ``frames`` (default: all tracked frames)."""
    truth = take.truth
    sel = np.ones(len(track.frames), bool) if frames is None else np.isin(track.frames, frames)
    idx = np.flatnonzero(sel)
    fr = track.frames[idx]
    touch = contacts(take, side, fr)
    score = ViewScore()
    score.fraction = track.fraction[idx].tolist()
    # Clear frames: errors and labelling rate.
    for k, f in enumerate(fr):
        t = idx[k]
        vis = truth.visible[f, side]
        occ = truth.occluded[f, side]
        inv = truth.in_view[f, side]
        busy = np.zeros(N_PARTS, bool)
        for j, (a, b) in enumerate(PAIRS):
            if touch[k, j]:
                busy[a] = busy[b] = True
        for p in range(N_PARTS):
            st = int(track.states[t, p])
            if inv[p]:
                score.in_view[p] += 1
                score.covered[p] += st != PartState.LOST
                score.measured[p] += st == PartState.TRACKED
            if vis[p] == 0 or occ[p] or busy[p]:
                continue
            score.clear[p] += 1
            c = track.centroids[t, p]
            if st == PartState.TRACKED:
                score.errors[p].append(float(np.hypot(*(c - truth.centroid[f, side, p]))))
            if st == PartState.TRACKED and _right(c, p, f, side, truth):
                score.right[p] += 1
            else:
                score.wrong.append((int(f), PARTS[p], st))
    # Occlusion events.
    pos = {int(f): k for k, f in enumerate(fr)}
    for j, pair in enumerate(PAIRS):
        runs = _runs(touch[:, j])
        for s0, s1 in runs:
            start, end = int(fr[s0]), int(fr[s1])
            nxt = [r for r in runs if r[0] > s1]
            stop = int(fr[nxt[0][0]]) if nxt else int(fr[-1]) + 1
            sep = end + 1
            checked, ok = 0, True
            for p in pair:
                n = 0
                for f in range(sep + GRACE, stop):
                    if n == CHECK:
                        break
                    if f not in pos or truth.visible[f, side, p] == 0 \
                            or truth.occluded[f, side, p]:
                        continue  # hidden by something else: no tracker can tell
                    n += 1
                    t = idx[pos[f]]
                    ok &= _right(track.centroids[t, p], p, f, side, truth) and \
                        int(track.states[t, p]) != PartState.LOST
                checked += n
            score.events.append(Event(PAIR_KIND[pair], pair, start, end,
                                      ok if checked else None))
    return score


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True (index ranges, inclusive), joining runs one frame apart."""
    idx = np.flatnonzero(flags)
    if len(idx) == 0:
        return []
    runs = [[int(idx[0]), int(idx[0])]]
    for i in idx[1:]:
        if i - runs[-1][1] <= 2:
            runs[-1][1] = int(i)
        else:
            runs.append([int(i), int(i)])
    return [tuple(r) for r in runs]


@dataclass
class Summary:
    """Scores of several views/takes together."""

    median_error: float
    p90_error: float
    label_rate: float
    clear: int
    events: dict  # kind -> (recovered, scored)
    coverage: np.ndarray  # (5,)
    measured: np.ndarray  # (5,)
    fraction_median: float
    fraction_max: float
    part_errors: np.ndarray  # (5,) median per part


def summarise(scores: list[ViewScore]) -> Summary:
    errs = [e for s in scores for p in range(N_PARTS) for e in s.errors[p]]
    part_err = np.array([np.median([e for s in scores for e in s.errors[p]])
                         if any(s.errors[p] for s in scores) else np.nan
                         for p in range(N_PARTS)])
    clear = sum(int(s.clear.sum()) for s in scores)
    right = sum(int(s.right.sum()) for s in scores)
    in_view = np.sum([s.in_view for s in scores], axis=0)
    covered = np.sum([s.covered for s in scores], axis=0)
    measured = np.sum([s.measured for s in scores], axis=0)
    events: dict[str, list[int]] = {}
    for s in scores:
        for e in s.events:
            rec = events.setdefault(e.kind, [0, 0, 0])
            if e.recovered is None:
                rec[2] += 1
            else:
                rec[1] += 1
                rec[0] += bool(e.recovered)
    frac = [f for s in scores for f in s.fraction]
    with np.errstate(invalid="ignore", divide="ignore"):
        return Summary(
            float(np.median(errs)) if errs else np.nan,
            float(np.percentile(errs, 90)) if errs else np.nan,
            right / clear if clear else np.nan, clear,
            {k: tuple(v) for k, v in events.items()},
            covered / np.maximum(in_view, 1), measured / np.maximum(in_view, 1),
            float(np.median(frac)) if frac else np.nan, float(np.max(frac)) if frac else np.nan,
            part_err)
