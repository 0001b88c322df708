"""Hindsight over a recorded take: the hands' labels traced back (pure, numpy).

Live, the stereo solver (``stereo.py``) must decide each frame's labels when the frame
arrives. Its label hypotheses (``LabelHypotheses``) are a Viterbi recursion: when it later
adopts another labelling of the hands (the evidence, such as the hands parting after a
merge in both views, came frames after the 2D trackers exchanged them), the adopted
hypothesis' chain of best predecessors says since when that labelling was the better
explanation. A take processed as a whole (``golem track``) can use that: the frames on
the chain before the change get the adopted labels too.

Per frame, ``StereoResult.trace`` holds the hands' back-pointers and the labelling adopted
(``LabelHypotheses.trace``), and ``StereoResult.pairs`` every pair's triangulation. Walking
back from the last frame with the labels as given, each frame's hypothesis is its
successor's best predecessor (renamed through the adoptions: hypotheses are relative to
the labels in use). Only stretches that end in an adoption are corrected: elsewhere the
live labels stand. A correction is ``swap_both`` (the two hands' names exchanged: their
positions and states exchange) or ``swap_left`` / ``swap_right`` (one view's labels
exchanged: the hands are then the triangulations of the pairs exchanged in that view).

Only the hands: the feet's label changes also come from checks outside the hypotheses (the
one-view floor and planted-foot checks, ``StereoSolver._one_view_feet``), which their
chains know nothing of; traced back the same way, they made swapped frames of right ones
(measured on the label benchmark, merged parts at the centroid: mocap_07_01 0 -> 0.5 %,
turn 0.3 -> 2.5 %), while the hands' went from 1.3 % to 0 on mocap_143_33.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from .filter3d import CAND_LR
from .types import HANDS, N_PARTS, BodyPoints

# rows of ``StereoResult.pairs`` measuring (left hand, right hand) per labelling
_HAND_ROWS = tuple((a + 1, b + 1) for a, b in CAND_LR[0])
_EXCHANGE = np.arange(N_PARTS)  # the parts in order with the hands exchanged
_EXCHANGE[list(HANDS)] = HANDS[::-1]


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


def correct_hands(results: Sequence) -> tuple[list[BodyPoints], int]:
    """The bodies of a take's ``StereoResult``s with the hands' labels as hindsight gives
    them (``hands_corrections``), and the number of frames corrected. Bodies not
    corrected are the results' own."""
    fix = hands_corrections([r.trace for r in results])
    bodies, n = [], 0
    a, b = HANDS
    for r, k in zip(results, fix, strict=True):
        body = r.body
        if k == 3:  # the same points, their names exchanged
            body = replace(body, positions=body.positions[_EXCHANGE],
                           states=body.states[_EXCHANGE], residuals=body.residuals[_EXCHANGE])
            n += 1
        elif k and r.pairs is not None:
            # one view exchanged: the pairs exchanged in that view measure the hands (a
            # hand without such a pair keeps its output)
            pos, res = body.positions.copy(), body.residuals.copy()
            pts = r.pairs[list(_HAND_ROWS[k])]
            ok = ~np.isnan(pts).any(axis=1)
            pos[[a, b]] = np.where(ok[:, None], pts, pos[[a, b]])
            res[[a, b]] = np.where(ok, np.nan, res[[a, b]])
            body = replace(body, positions=pos, residuals=res)
            n += 1
        bodies.append(body)
    return bodies, n
