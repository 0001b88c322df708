"""Hindsight over a recorded take: left and right put right on frames already output
(pure, numpy).

Live, the stereo solver (``stereo.py``) must decide each frame's labels when the frame
arrives; the evidence that they were exchanged often comes frames later. A take processed
as a whole (``golem track``, a stopped recording, Process Videos) can use it:

* **The hands**: the label hypotheses (``LabelHypotheses``) are a Viterbi recursion. When
  the solver adopts another labelling (the hands parting after a merge in both views, say),
  the adopted hypothesis' chain of best predecessors says since when it was the better
  explanation, and the frames on that chain get it too. Per frame, ``StereoResult.trace``
  holds the hands' back-pointers and the labelling adopted (``LabelHypotheses.trace``).
  Walking back from the last frame with the labels as given, each frame's hypothesis is
  its successor's best predecessor (renamed through the adoptions: hypotheses are relative
  to the labels in use). Only stretches that end in an adoption are corrected.
* **The feet**: their label changes also come from checks outside the hypotheses (the
  one-view floor and planted-foot checks, ``StereoSolver._one_view_feet``), which their
  chains know nothing of (traced back the same way they made swapped frames of right ones:
  mocap_07_01 0 -> 0.5 %, turn 0.3 -> 2.5 % on the label benchmark). Those checks exchange
  the labels of the view that sees the feet apart, and a 2D tracker exchanges labels only
  when it has trouble with them (a merge, an occlusion): so the labels were exchanged since
  that view's last trouble with the feet, ``StereoResult.feet_one_view`` = (labelling,
  frames since), at most ``FEET_BACK`` frames back and not past the solver's own last
  change of that view's labels.

A correction is ``swap_both`` (the two parts' names exchanged: positions, states and
residuals exchange) or ``swap_left`` / ``swap_right`` (one view's labels exchanged: the
parts are then the triangulations of the pairs exchanged in that view, from
``StereoResult.pairs``; a part without such a pair keeps its output). The pairs are
named by the labels the frame was given, its output by those it adopted: on a frame that
changed a group's labels itself, the pairs to use are those of the correction composed
with that change.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from .filter3d import CAND_LR
from .types import FEET, HANDS, N_PARTS, BodyPoints

FEET_BACK = 30  # frames: how far back a one-view exchange of the feet reaches at most

# per group (hands, feet), the rows of ``StereoResult.pairs`` measuring its (left, right)
# part under each labelling, and the parts' order with the group's two exchanged
_ROWS = tuple(tuple((a + 1, b + 1) for a, b in cands) for cands in CAND_LR)
_GROUPS = (HANDS, FEET)


def _exchanged(a: int, b: int) -> np.ndarray:
    idx = np.arange(N_PARTS)
    idx[[a, b]] = b, a
    return idx


_EXCHANGE = tuple(_exchanged(a, b) for a, b in _GROUPS)


def hands_corrections(traces: Sequence[tuple]) -> list[int]:
    """Per frame, the labelling (0 as output, 1 swap_left, 2 swap_right, 3 swap_both)
    that hindsight gives the hands, from each frame's ``StereoResult.trace`` (back-pointers:
    4 ints, ``()`` started afresh, None not checked; and the labelling adopted)."""
    out = [0] * len(traces)
    b, active = 0, False  # the hypothesis on the chain (in the frame's adopted naming)
    for s in range(len(traces) - 1, -1, -1):
        prev, adopted = traces[s]
        if b == 0:
            active = False
        out[s] = b
        pre = b ^ adopted  # the hypothesis in the naming before this frame's adoption
        if adopted and b == 0:
            active = True  # a change of labels: its chain may reach back
        if prev is None:  # not checked this frame: the hypotheses carry over
            b = pre
        elif prev == ():  # started afresh: nothing before it
            b = 0
        else:
            b = prev[pre]
        if not active:
            b = 0
    return out


def feet_corrections(marks: Sequence[tuple], changed: Sequence[tuple] | None = None
                     ) -> list[int]:
    """Per frame, the labelling hindsight gives the feet (as ``hands_corrections``), from
    each frame's ``StereoResult.feet_one_view``: ``(k, n)`` where a one-view check
    exchanged the labels (k 1 left, 2 right) of a view clean for the last n frames, the
    frames before it in that stretch had that view's labels exchanged; ``()`` elsewhere.
    The stretch reaches at most ``FEET_BACK`` frames back, and not past the last frame
    whose output already had that view's labels changed by the solver (``changed``: per
    frame, the views (0, 1) whose feet labels the solver exchanged, ``StereoResult.swaps``).
    Both views' stretches overlapping make swap_both."""
    out = [0] * len(marks)
    last = [0, 0]  # per view: the first frame output with the view's current labels
    for t, m in enumerate(marks):
        if m:
            k, n = m
            for s in range(max(0, t - min(n, FEET_BACK + 1) + 1, last[k - 1]), t):
                out[s] ^= k
        for v in (changed[t] if changed is not None else ()):
            last[v] = t
    return out


def _apply(body: BodyPoints, pairs, group: int, k: int, own: int) -> BodyPoints:
    """``body`` with the group's labelling k (relative to the body's labels) applied; the
    frame's own label change ``own`` (the labelling its output adopted, relative to the
    labels its ``pairs`` were triangulated under) names the pairs: relative to theirs,
    the corrected labelling is ``k ^ own``."""
    if k == 3:  # the same points, their names exchanged
        idx = _EXCHANGE[group]
        return replace(body, positions=body.positions[idx], states=body.states[idx],
                       residuals=body.residuals[idx])
    a, b = _GROUPS[group]
    pos, res = body.positions.copy(), body.residuals.copy()
    pts = pairs[list(_ROWS[group][k ^ own])]
    ok = ~np.isnan(pts).any(axis=1)
    pos[[a, b]] = np.where(ok[:, None], pts, pos[[a, b]])
    res[[a, b]] = np.where(ok, np.nan, res[[a, b]])
    return replace(body, positions=pos, residuals=res)


def summary(corrected: int) -> str:
    """What the user is told of hindsight's work ("" when it corrected nothing): the
    ``golem track`` summary line and the Recording panel's status append it."""
    if not corrected:
        return ""
    return (f"; hindsight corrected the left/right labels in {corrected} "
            f"frame{'s' if corrected != 1 else ''}")


def _own(swaps, group: int) -> int:
    """The labelling a frame's output adopted for the group (1 left, 2 right, 3 both
    views' labels exchanged), from its ``StereoResult.swaps``."""
    parts = _GROUPS[group]
    k = 0
    for side, a, _ in swaps:
        if a in parts:
            k ^= 1 << side
    return k


def correct_labels(results: Sequence) -> tuple[list[BodyPoints], int]:
    """The bodies of a take's ``StereoResult``s with left and right as hindsight gives
    them (``hands_corrections``, ``feet_corrections``), and the number of frames whose
    positions changed. Bodies not changed are the results' own."""
    feet = set(FEET)
    fixes = (hands_corrections([r.trace for r in results]),
             feet_corrections([r.feet_one_view for r in results],
                              [tuple(v for v, a, _ in r.swaps if a in feet) for r in results]))
    bodies, n = [], 0
    for i, r in enumerate(results):
        body = r.body
        for g in (0, 1):
            k = fixes[g][i]
            if k == 3 or (k and r.pairs is not None):
                body = _apply(body, r.pairs, g, k, _own(r.swaps, g))
        if body is not r.body and np.array_equal(body.states, r.body.states) and \
                np.array_equal(body.positions, r.body.positions, equal_nan=True):
            body = r.body  # (no pairs to use, or the two parts alike)
        if body is not r.body:
            n += 1
        bodies.append(body)
    return bodies, n
