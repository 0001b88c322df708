"""Symbolic stereo: labelled 2D parts of both views -> 3D parts (paper sections 3, 3.1, 4.1).

Pure (numpy). ``StereoSolver.solve(left, right)`` takes the two views' ``ViewObservation``
of one frame pair and returns a ``StereoResult`` holding ``BodyPoints``:

1. **Triangulation by label** (section 4.1): each part's centroids in the two views are
   triangulated with the calibration's model (affine or projective), giving a 3D point and
   its reprojection residual. The cross pairings of the hands and of the feet are
   triangulated in the same batch for step 2.
2. **Stereo-level label check** (section 3, "a further decision step occurring at the level
   of stereo triangulation"): for the hands and for the feet, four labellings are scored:
   as given, swapped in the left view, swapped in the right view, swapped in both. The
   score is the squared residuals in units of ``sigma_px`` plus the squared distance of
   each part to its 3D prediction in units of the prediction's uncertainty, plus the body
   implausibility. A labelling that is much better right now (a much smaller residual, or
   a jump undone) is adopted at once.
3. **Second recovery system** (section 3.1): a wrong match gives implausible 3D (a hand
   farther from its shoulder than an arm's length, a foot beyond a leg's length from its
   hip or above the hips: ``filter3d.BodyModel``). When another labelling with acceptable
   residuals is plausible while the current one is not, for ``persist_frames`` frames in a
   row, the labels are changed and the 3D tracks restarted or exchanged. The feet clean
   in one view and merged in the other (steps 2 and 3 need both views) get a check of
   their own (``_one_view_feet``): a planted foot's track lying on the other foot's clean
   ray exchanges them in that view at once; otherwise the clean view's rays meet the floor
   where planted feet are, and feet crossing the performer's left-right axis there for
   ``one_view_frames`` frames are exchanged in that view (at once when they cross by far
   right after a merge in that view). Feet that were clean in neither view (merged in
   both, where their 3D tracks drift with the merged regions) are judged, on their first
   frames clean in one view, by where the planted feet were when that began. Through a
   merge of the hands in one view, the label hypotheses' tracks follow the hands on the
   clean view's rays, so that ghosts (the pairs exchanged in one view) leaving the merge
   show as jumps; the clean view's labels are exchanged as soon as the labellings that
   exchange them lead (``follow_margin``), before the merged view is clean again.
4. **3D filter** (``filter3d.PartFilter``): a part seen cleanly in both views is
   ``tracked``; a part whose 2D region is merged with another, or predicted by the 2D
   tracker, is a low-weight measurement and ``predicted``; a part seen in one view only is
   measured by the point of that view's ray nearest its prediction (never triangulated
   from garbage) and ``predicted``; a part clean in one view and merged in the other by the
   point of the clean ray nearest the variance-weighted mean of its prediction and of its
   triangulation with the merged region (whose depth is that of the merged parts: bounded,
   where the prediction alone can drift along the ray); a
   part unmeasured for ``FilterConfig.max_gap`` is ``lost``.

Label changes are reported in ``StereoResult.swaps`` as ``(side, part_a, part_b)``: the
caller exchanges those labels in that view's 2D tracker so that the next frame arrives
corrected (``tracker.swap_labels(part_a, part_b)``). With ``own_labels=True`` the solver
instead keeps the permutation itself and applies it to every later observation (for 2D
trackers that cannot be told).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .calibration import Calibration
from .filter3d import CAND_LR, BodyModel, FilterConfig, PartFilter, PlausibilityConfig
from .types import FEET, HANDS, HEAD, N_PARTS, BodyPoints, PartState, ViewObservation

GROUPS: tuple[tuple[str, int, int], ...] = (("hands", *HANDS), ("feet", *FEET))
# Candidate labellings of a group: as given, swapped in the left view, in the right view, both.
CANDIDATES = ("as_given", "swap_left", "swap_right", "swap_both")
_SWAP_SIDES = {1: (0,), 2: (1,), 3: (0, 1)}

# Rows triangulated per frame: the five identity pairs, then per group (L[b], R[a]), (L[a], R[b]).
_LI = np.array([0, 1, 2, 3, 4, 2, 1, 4, 3])
_RI = np.array([0, 1, 2, 3, 4, 1, 2, 3, 4])
_PAIR_ROWS = np.stack([_LI, _RI + N_PARTS], axis=1)  # into concatenate((left, right)): (9, 2)
# Per group (hands, feet), per candidate, the rows measuring (left part, right part).
_CAND_ROWS = np.array(CAND_LR) + 1  # [[[1, 2], [5, 6], [6, 5], [2, 1]], [[3, 4], ...]]
_GROUP_PARTS_LIST = (HANDS, FEET)

TRACKED, PREDICTED, LOST = (int(PartState.TRACKED), int(PartState.PREDICTED),
                            int(PartState.LOST))


@dataclass(frozen=True)
class StereoConfig:
    # Residuals: these are widened by the calibration's reprojection RMS (see __init__).
    sigma_px: float = 1.5  # expected reprojection residual of a correct pair, px
    max_residual_px: float = 10.0  # a clean pair with a larger residual is not triangulated
    merged_residual_px: float = 25.0  # the same for a pair involving a merged/predicted region
    sigma_tracked: float = 0.012  # m, std of a clean triangulated part
    sigma_merged: float = 0.05  # m, std of a part triangulated from a merged region
    sigma_predicted2d: float = 0.08  # m, std of a part the 2D tracker only predicted
    sigma_single: float = 0.05  # m, std of a one-view measurement (across the ray)
    gate_sigmas: float = 5.0  # a measurement beyond this many sigmas of its prediction ...
    gate_min: float = 0.15  # ... and beyond this many metres is not fused ...
    gate_frames: int = 3  # ... unless it persists this many frames (the track restarts)
    merged_gate: float = 0.15  # m: a merged triangulation farther than this (and 3 sigma)
    #                            from the prediction does not pull the part's depth
    residual_cap: float = 400.0  # cap of one pair's squared residual score
    # Label hypotheses (see ``LabelHypotheses``): costs are in chi-square units (2 x the
    # negative log-likelihood).
    motion_cap: float = 25.0  # cap of one part's squared jump from its hypothesis track
    motion_sigma: float = 0.02  # m, std of a triangulated part about its track's prediction
    hypothesis_accel: float = 8.0  # m/s^2, acceleration noise of a hypothesis' track
    planted_margin: float = 0.03  # m above its standing height a foot counts as planted
    # m/s^2, acceleration noise of a foot on the floor (a stance foot may push off in an
    # unchecked frame: at 1 m/s^2 a step started inside a two-frame merge read as a jump) ...
    planted_accel: float = 3.0
    planted_speed: float = 0.4  # m/s ... moving slower than this (a stance foot)
    switch_cost: float = 3.0  # prior cost of a 2D tracker exchanging a group's labels in a
    #                           view right after trouble with the group (merge, occlusion) ...
    calm_switch_cost: float = 24.0  # ... and after calm_frames frames without trouble
    fresh_switch_cost: float = 0.5  # ... and while its labels are new (a part was lost)
    calm_frames: float = 30.0
    adopt_margin: float = 6.0  # cost by which another labelling must beat the given one
    # ... and, for a group followed through a merge in one view (``follow_merged``), by
    # which the labellings exchanged in the clean view must beat those as given there
    follow_margin: float = 4.5
    # A labelling exchanged in one view must also beat its mirror, exchanged in the other
    # view instead (the same points with their names exchanged), by this much; else which
    # hand (or foot) is which is in doubt, and the tracks hold (a tie that lasts is left to
    # the better of the two: the tracks coast meanwhile, 12 cm off in one frame on the
    # sample take, 95 cm in ten)
    mirror_margin: float = 3.0
    mirror_frames: int = 1  # ... for at most this many frames (then the better one is taken)
    doubt_margin: float = 3.0  # above this, the tracks stop following the given labels ...
    max_doubt_frames: int = 6  # ... for at most this many frames
    hypothesis_gap: float = 1.0  # s without a check after which a group's hypotheses restart
    # Per group (hands, feet): whether the hypotheses' tracks follow the group through a
    # merge in one view (the clean view's rays hold them; ``_check``). Hands cross briefly;
    # feet stay in contact for seconds (a turn), where the merged region's centroid, between
    # the feet, would draw both tracks together (measured: no gain on any take, turn worse).
    follow_merged: tuple[bool, bool] = (True, False)
    plausible: float = 1.0  # implausibility under which a labelling counts as plausible
    # The one-view check of the feet (``_one_view_feet``): clean in one view and not in the
    # other, the check above cannot run; each clean ray meets the floor at a standing
    # foot's height, and feet whose floor points cross the performer's left-right axis by
    # more than ``PlausibilityConfig.feet_side_margin`` plus this much per metre of
    # fore-aft span ...
    one_view_stride_slack: float = 0.5
    one_view_frames: int = 5  # ... in this many frames (not undone meanwhile) are exchanged
    # ... or at once, when crossed by this much more (m) within ``one_view_fresh`` frames
    # of a merge or an occlusion of the feet in the clean view (where its tracker mislabels;
    # only with a calibration whose RMS is within 1 px)
    one_view_strong: float = 0.1
    one_view_fresh: float = 3.0
    one_view_min_span: float = 0.15  # m: only while the heading is this well established
    one_view_reach: float = 0.6  # m: a floor point farther from the head (xy) is no evidence
    # m above a planted foot's height (``planted_margin`` over standing): while a foot's
    # track is higher, its floor point lies off along its ray, and the frame gives no floor
    # evidence (the count holds)
    one_view_lifted: float = 0.03
    # The feet are also exchanged in the clean view at once when a planted foot (its track
    # on the floor, slower than ``planted_speed``, known to ``anchor_sigma``) lies within
    # ``anchor_near`` of the other foot's clean ray and farther than ``anchor_far`` (and
    # ``anchor_ratio`` times that) from its own: a stance foot does not move, the 2D
    # tracker's labels did.
    anchor_sigma: float = 0.1
    anchor_near: float = 0.05
    anchor_far: float = 0.10
    anchor_ratio: float = 3.0
    smooth: bool = True  # report the filtered positions (False: the raw triangulation)
    # The feet clean in neither view (merged in both: the 3D tracks are drawn to the
    # merged regions' depth) for at most ``hypothesis_gap``, then clean in one: for the
    # first ``merge_anchor_frames`` frames of that, the planted feet's positions when the
    # feet stopped being clean in both views are the anchors of the check above (a stance
    # foot does not move; 0: off)
    merge_anchor_frames: int = 3


@dataclass(slots=True)
class StereoResult:
    body: BodyPoints
    raw: np.ndarray  # (5, 3) the triangulated measurement of each part (NaN if none)
    confidence: np.ndarray  # (5,) 0..1
    swaps: tuple[tuple[int, int, int], ...] = ()  # (side, part_a, part_b) to tell the trackers
    relabelled: tuple[str, ...] = ()  # groups relabelled by the second recovery system
    events: list[str] = field(default_factory=list)
    # For hindsight over a recorded take (``hindsight.py``): the hands' label hypotheses'
    # back-pointers this frame (``LabelHypotheses.trace``) and the labelling adopted (0-3);
    # where the feet's one-view check exchanged a view's labels, (1 left / 2 right, frames
    # that view has been clean); and every pair's triangulation (9, 3) (rows:
    # ``_PAIR_ROWS``), the exchanged pairs' included.
    trace: tuple = (None, 0)
    feet_one_view: tuple = ()
    pairs: np.ndarray | None = None


# Quality of a part's 2D data by (state + 3 * merged): tracked 1, predicted by the 2D tracker
# 0.25, lost 0; a tracked part sharing a merged region 0.5. (``Tracker2D`` reports a shared
# region's parts PREDICTED, so 0.25 as a prediction: where sharing a region matters, the
# ``merged`` ids are read too, ``_follows``. Scoring them 0.5 throughout was measured: end
# to end mocap_07_01 went from 0 to 2.5 % swapped frames.)
_QUALITY = (1.0, 0.25, 0.0, 0.5, 0.25, 0.0)


_ONES = (1.0,) * N_PARTS  # the qualities of a clean view
_ALL_LIST = (True,) * N_PARTS  # every part (the general path's masks are lists)


def _quality(obs: ViewObservation) -> list[float]:
    """Per part: 1 clean measurement, 0.5 merged region, 0.25 2D prediction, 0 nothing.
    Five parts: a list of floats (the general path of ``solve`` works on lists)."""
    # (a NaN centroid: nothing)
    return [_QUALITY[s + 3 * (m >= 0)] if c == c else 0.0 for s, m, c in zip(
        obs.states.tolist(), obs.merged.tolist(), obs.centroids[:, 0].tolist(), strict=True)]


_NO_MERGE_INT8 = np.full(N_PARTS, -1, dtype=np.int8).tobytes()
_NAN3, _ZERO3 = (math.nan,) * 3, (0.0,) * 3  # rows of floats: no point, no ray


def _follows(ql, qr, ml, mr, a, b) -> bool:
    """Whether group (a, b) is clean in one view and has regions in the other, one of them
    merged: the label hypotheses' tracks can follow it on the clean view's rays."""
    for qc, qm, mm in ((ql, qr, mr), (qr, ql, ml)):
        if qc[a] == 1 and qc[b] == 1 and qm[a] > 0 and qm[b] > 0 and \
                (mm[a] >= 0 or mm[b] >= 0) and (qm[a] == 1 or mm[a] >= 0) and \
                (qm[b] == 1 or mm[b] >= 0):
            return True
    return False


def _all_tracked(obs: ViewObservation) -> bool:
    """Every part tracked on its own region (quality 1, if its centroid is a number).
    Compared as bytes: far cheaper than two array reductions on five numbers."""
    s, m = obs.states, obs.merged
    if s.tobytes() != bytes(s.nbytes):  # not all TRACKED (0)
        return False
    if m.dtype.char == "b":  # int8
        return m.tobytes() == _NO_MERGE_INT8  # all -1
    return bool(m.max() < 0)


class StereoSolver:
    """Per-frame symbolic stereo with label checks and 3D filtering (see the module doc)."""

    def __init__(self, calibration: Calibration, config: StereoConfig | None = None,
                 filter_config: FilterConfig | None = None, height: float = 1.75,
                 plausibility: PlausibilityConfig | None = None, own_labels: bool = False):
        self.calibration = calibration
        self.config = config or StereoConfig()
        self.filter = PartFilter(filter_config)
        self.body = BodyModel(height, plausibility)
        self.own_labels = own_labels
        # The calibration's own reprojection RMS (large for the affine model on perspective
        # cameras) widens what counts as a correct pair's residual.
        rms = float(max(calibration.rms))
        cfg = self.config
        self._sigma_px = float(np.hypot(cfg.sigma_px, rms))
        self._max_res = cfg.max_residual_px + 3.0 * rms
        self._merged_res = cfg.merged_residual_px + 3.0 * rms
        # the feet's exchange at once on a strong floor crossing needs rays good to a few
        # mm: off under a calibration whose RMS is over 1 px (the affine model's floor
        # points err by several cm; on turn it exchanged right feet for 8 frames)
        self._one_view_strong = cfg.one_view_strong if rms <= 1.0 else 0.0
        self._sigma_clean = np.full(N_PARTS, cfg.sigma_tracked)
        self._r2_clean = self._sigma_clean * self._sigma_clean
        self._r2_clean_f = cfg.sigma_tracked * cfg.sigma_tracked
        self._gate2, self._gate_min2 = cfg.gate_sigmas**2, cfg.gate_min**2
        # the common path's constants as 0-d arrays (a Python float operand costs numpy a
        # conversion per call)
        self._k = {name: np.array(v, dtype=np.float64) for name, v in (
            ("gate2", cfg.gate_sigmas**2), ("gate_min2", cfg.gate_min**2))}
        self.labels = LabelHypotheses(cfg, self.filter.config)
        # a projective model with lens distortion: each frame's centroids are undistorted
        # once, on arrival (``Calibration.undistort_views``), and the geometry after that
        # (triangulation, one-view rays) takes the ideal cameras' pixels
        self._ideal = calibration.model != "affine" and calibration.distorted
        self.labels.planted_z = self.body.dims.foot_z + cfg.planted_margin
        self.reset()

    def reset(self) -> None:
        """Forget all tracks and label state (a new take)."""
        self.filter.reset()
        self.labels.reset()
        self.perm = [np.arange(N_PARTS), np.arange(N_PARTS)]
        self._doubt = [0, 0]  # per group: consecutive frames held in doubt
        self._mirror = [0, 0]  # per group: consecutive frames held on a mirror tie
        # per group and view (lists: 2 x 2 numbers are cheaper as floats than as arrays):
        self._calm = [[0.0, 0.0], [0.0, 0.0]]  # frames since the group was not clean
        self._fresh = [[False, False], [False, False]]  # labels not proven
        self._outliers = np.zeros(N_PARTS, dtype=np.int64)  # consecutive gated frames
        self._any_outliers = False  # _outliers.any()
        self._plaus = [[0.0] * 4, [0.0] * 4]  # the last implausibilities (2 x 4)
        self._one_view = [-1, 0]  # the feet's one-view check: its view and crossed frames
        # the feet's planted positions (or None) when they stopped being clean in both
        # views, and the one-view frames left to use them (``_one_view_feet``)
        self._merge_anchors: list | None = None
        self._merge_frames = 0
        self._merge_age = 0.0  # s the feet have been clean in neither view
        self.body.reset()

    def set_height(self, height: float) -> None:
        self.body.set_height(height)
        self.labels.planted_z = self.body.dims.foot_z + self.config.planted_margin

    # --- the frame -------------------------------------------------------------------
    def solve(self, left: ViewObservation, right: ViewObservation) -> StereoResult:
        """One frame pair (see the module doc).

        The arrays are tiny (5 parts, 9 pairs), so the cost is the number of numpy calls:
        the common frame (every part tracked on its own region in both views, no label
        change, every pair within its residual limit) takes a short path through the same
        arithmetic; anything else (merges, 2D predictions, one-view parts, doubt, label
        changes, gating, lost tracks) takes the general one. Both give the same numbers."""
        cfg = self.config
        f = self.filter
        if self.own_labels:
            pl, pr = self.perm
            cl, cr = left.centroids[pl], right.centroids[pr]
        else:
            cl, cr = left.centroids, right.centroids
        if self._ideal:
            cl, cr = self.calibration.undistort_views(cl, cr)
        cc = np.concatenate((cl, cr))
        # NaN if a centroid is (a float sum of 20 numbers: cheaper than a dot product or
        # the triangulation's own check; +inf and -inf would give NaN too, and the general
        # path the same numbers)
        total = sum(cc.ravel().tolist())
        finite = total == total
        # every part clean in both views (and no NaN centroid): all qualities are 1
        all_clean = finite and _all_tracked(left) and _all_tracked(right)
        if all_clean:
            ql = qr = _ONES
        else:
            ql, qr = _quality(left), _quality(right)
            if self.own_labels:
                ql, qr = [ql[i] for i in pl.tolist()], [qr[i] for i in pr.tolist()]
        X, res = self.calibration.triangulate_pairs(cc.take(_PAIR_ROWS, axis=0),
                                                    finite=finite, ideal=self._ideal)
        t = 0.5 * (left.timestamp + right.timestamp)
        dt = f.step_dt(t)
        if not all_clean:
            f.predict(dt)
        # (a clean frame's prediction waits for the label check: with no label change
        # nothing uses the tracks before the measurements, which may then be fused in
        # one pass, predict_fuse_all)

        calm, fresh = self._calm, self._fresh
        if all_clean:
            clean = None  # all
            checkable = followed = (True, True)
            gq = None  # (all 1)
            for row in calm:
                row[0] += 1.0
                row[1] += 1.0
            head = None  # X[HEAD]
        else:
            # (five parts: plain floats and bools, as the rest of the general path)
            qq = [a * b for a, b in zip(ql, qr, strict=True)]  # 1: clean in both views
            clean = cq = [v == 1 for v in qq]
            # per group (2 x 2 parts): the group's quality in each view (the lower of its
            # parts') and checkable (clean in both views)
            gq = [(min(ql[a], ql[b]), min(qr[a], qr[b])) for a, b in _GROUP_PARTS_LIST]
            checkable = tuple(cq[a] and cq[b] for a, b in _GROUP_PARTS_LIST)
            # the hypotheses' tracks also follow a group clean in one view and merged (one
            # region, both parts measured) in the other: the merged view cannot tell its
            # labels, but the clean view's rays keep the tracks on the parts through the
            # merge, so that a part leaving it elsewhere than it was heading shows
            # (a merged part: quality 0.5 if the 2D tracker reports it TRACKED, as the
            # synthetic views do, 0.25 if PREDICTED at its estimate inside the shared
            # region, as ``Tracker2D`` does: both have a region)
            ml, mr = left.merged.tolist(), right.merged.tolist()
            if self.own_labels:
                ml, mr = [ml[i] for i in pl.tolist()], [mr[i] for i in pr.tolist()]
            followed = tuple(c or (fo and _follows(ql, qr, ml, mr, a, b)) for c, fo, (a, b)
                             in zip(checkable, cfg.follow_merged, _GROUP_PARTS_LIST,
                                    strict=True))
            # A 2D tracker mislabels right after a merge or an occlusion of the group in
            # its view: count, per group and view, the frames since that last happened.
            for cg, fg, qg in zip(calm, fresh, gq, strict=True):
                for side, q in enumerate(qg):
                    cg[side] = cg[side] + 1.0 if q == 1 else 0.0
                    # a view that lost a part of the group starts its labels afresh:
                    # nothing is known of them until the group is checked against the
                    # other view
                    fg[side] = fg[side] or q == 0
            head = None if qq[HEAD] > 0 else f.x[HEAD]  # None: X[HEAD]
        choices, held = self._check(X, res, head, checkable, followed, gq, dt)
        self._trace = (self.labels.trace[0], choices[0])
        self._pairs = X
        self._feet_one_view = ()
        one_view = False
        if not checkable[1]:
            choice, anchored = self._one_view_feet(ql, qr, cl, cr,
                                                   X[HEAD] if head is None else head, dt)
            if choice:
                choices[1], one_view = choice, "planted" if anchored else "floor"
                self.labels.adopt(1, choice)
                self._feet_one_view = (choice, int(calm[1][choice - 1]))
        elif self._one_view[0] >= 0:
            self._one_view = [-1, 0]
        if self._merge_anchors is not None and checkable[1]:
            self._merge_anchors = None
        deferred = all_clean and choices[0] == 0 and choices[1] == 0
        if all_clean and not deferred:
            f.predict(dt)  # before the tracks restart from the adopted hypotheses
        for gi in (0, 1):
            if checkable[gi]:
                fresh[gi] = [False, False]
        swaps: list[tuple[int, int, int]] = []
        relabelled: list[str] = []
        events: list[str] = []
        doubt = None
        rows = use_l = use_r = None
        for gi in (0, 1):
            g, a, b = GROUPS[gi]
            choice = choices[gi]
            if choice == 0:
                # the given labels are no longer the best hypothesis: hold the tracks on
                # their prediction rather than follow measurements about to be undone
                if held[gi] and self._doubt[gi] < cfg.max_doubt_frames:
                    self._doubt[gi] += 1
                    if doubt is None:
                        doubt = [False] * N_PARTS
                    doubt[a] = doubt[b] = True
                else:
                    self._doubt[gi] = 0
                continue
            self._doubt[gi] = 0
            if rows is None:
                rows, use_l, use_r = np.arange(N_PARTS), np.arange(N_PARTS), np.arange(N_PARTS)
            rows[[a, b]] = _CAND_ROWS[gi, choice]
            for side in _SWAP_SIDES[choice]:
                swaps.append((side, a, b))
                (use_l if side == 0 else use_r)[[a, b]] = (b, a)
                if self.own_labels:
                    self.perm[side][[a, b]] = self.perm[side][[b, a]]
            if gi == 1 and one_view:
                if one_view == "floor":
                    # the tracks followed the clean view's rays under the old labels: each
                    # is now the other foot's (a planted foot's track is still its own)
                    f.swap(a, b)
                events.append(f"{g}: {CANDIDATES[choice]} (one view, {one_view})")
                continue
            # the 3D tracks followed the old labels: restart them from the adopted
            # hypothesis' own track (continuous under the new labels)
            hx, hv, hp = self.labels.track(gi)
            f.x[[a, b]] = hx
            f.v[[a, b]] = hv
            f.pxx[[a, b]] = hp[0] + cfg.sigma_tracked**2
            f.pxv[[a, b]] = hp[1]
            f.pvv[[a, b]] = hp[2] + 1.0
            f.alive[[a, b]] = True
            if choice == 3:  # the same points with their names exchanged: section 3.1
                relabelled.append(g)
            events.append(f"{g}: {CANDIDATES[choice]}" + (" (relabelled)" if choice == 3 else ""))

        # --- measurements -----------------------------------------------------------
        if rows is None:
            z, r, qa, qb = X[:N_PARTS], res[:N_PARTS], ql, qr
        else:
            z, r = X[rows], res[rows]
            qa, qb = [ql[i] for i in use_l.tolist()], [qr[i] for i in use_r.tolist()]
            clean = None if all_clean else [a * b == 1 for a, b in zip(qa, qb, strict=True)]
        if doubt is None and clean is None and \
                (max(self._res_list[:N_PARTS]) if rows is None else r.max()) <= self._max_res \
                and f.alive.tobytes() == _ALL_BYTES:
            # the common frame: five clean pairs within the limit, every track measured
            if deferred and f.predict_fuse_all(z, dt, self._r2_clean_f, self._gate2,
                                               self._gate_min2):
                if self._any_outliers:  # no measurement was gated
                    self._outliers[:] = 0
                    self._any_outliers = False
                return self._finish_clean(left.index, t, dt, z, r, None, None, swaps,
                                          relabelled, events)
            if deferred:
                f.predict(dt)
            return self._solve_clean(left.index, t, dt, z, r, swaps, relabelled, events)
        if deferred:
            f.predict(dt)
        # The general frame on plain floats and bools, per part (five parts: numpy's
        # per-call cost would dominate), the measurements as rows of floats Z.
        Z, R = z.tolist(), r.tolist()
        if clean is None:  # five clean pairs
            clean = _ALL_LIST
        paired, sigma, single = self._classify(qa, qb, R, clean, doubt)
        mask = paired
        if any(single):
            # one usable view (or a garbage pair): the point of that ray nearest the prediction
            # per part: clean in one view and merged/predicted in the other (half: only the
            # clean view's ray), and which views may be used
            half, va, vb = [], [], []
            for a, b, c in zip(qa, qb, clean, strict=True):
                h = not c and max(a, b) == 1 and min(a, b) > 0
                half.append(h)
                va.append(a == 1 if h else a > 0)
                vb.append(b == 1 if h else b > 0)
            cl_u = cl[use_l] if use_l is not None else cl
            cr_u = cr[use_r] if use_r is not None else cr
            Z, dirs = self._single_floats(Z, single, half, va, vb, cl_u, cr_u)
            f.unobserved(dirs, dt)  # the velocity along the ray is not measurable
            s1 = cfg.sigma_single
            sigma = [s1 if s else v for s, v in zip(single, sigma, strict=True)]
            # (a NaN point: no ray)
            mask = [p or (s and zi[0] == zi[0]) for p, s, zi in zip(paired, single, Z,
                                                                    strict=True)]
        if f.alive.tobytes() != _NONE_BYTES:  # f.alive.any()
            mask, paired = self._gate(Z, sigma, mask, paired)
        f.update(Z, sigma, mask, paired)
        lost = f.expire()

        # outputs: confidence 1.2 - r / max_res within [0, 1] times the lower quality for
        # a pair (numpy's clip: a NaN stays), else 0.3 measured by one view, 0.1 not
        mr = self._max_res
        states, conf, residuals, raw = [], [], [], []
        for p, c, m, a, b, v, zi in zip(paired, clean, mask, qa, qb, R, Z, strict=True):
            states.append(TRACKED if p and c else PREDICTED)
            if p:
                k = 1.2 - v / mr
                conf.append(min(a, b) * (0.0 if k < 0.0 else (1.0 if k > 1.0 else k)))
                residuals.append(v)
            else:
                conf.append(0.3 if m else 0.1)
                residuals.append(math.nan)
            raw += zi if m else _NAN3
        if cfg.smooth:
            pos = f.x.copy()
        else:
            pos = np.array([zi if s == TRACKED else xi for s, zi, xi in zip(
                states, Z, f.x.tolist(), strict=True)])
        if lost.tobytes() != _NONE_BYTES:  # lost.any()
            for i in np.flatnonzero(lost).tolist():
                states[i], conf[i] = LOST, 0.0
            pos[lost] = np.nan
        self._follow_heading(dt, checkable, [v == TRACKED for v in states], pos, swaps)
        body = BodyPoints(index=left.index, timestamp=t, positions=pos,
                          states=np.array(states, dtype=np.int8), residuals=np.array(residuals))
        return StereoResult(body=body, raw=np.array(raw).reshape(N_PARTS, 3),
                            confidence=np.array(conf), swaps=tuple(swaps),
                            relabelled=tuple(relabelled), events=events, trace=self._trace,
                            feet_one_view=self._feet_one_view, pairs=X)

    def _solve_clean(self, index, t, dt, z, r, swaps, relabelled, events) -> StereoResult:
        """The rest of ``solve`` for the common frame: five clean pairs within the residual
        limit, every track alive, no part in doubt. The general path's arithmetic with its
        masks all true: gate, fuse with ``sigma_tracked``, nothing lost, all tracked."""
        f = self.filter
        # innovation gating (``_gate``)
        y = z - f.x
        d2 = (y * y).sum(axis=1)
        k = self._k
        out = d2 > np.maximum(k["gate2"] * (f.pxx + self._r2_clean), k["gate_min2"])
        if out.tobytes() != _NONE_BYTES:  # out.any()
            mask = ~self._reject(out)  # the rejected ones are not fused
            f.update(z, self._sigma_clean, mask, mask)
            return self._finish_clean(index, t, dt, z, r, mask, f.expire(), swaps,
                                      relabelled, events)
        if self._any_outliers:
            self._outliers[:] = 0
            self._any_outliers = False
        f.update_all(z, self._r2_clean, y)
        return self._finish_clean(index, t, dt, z, r, None, None, swaps, relabelled, events)

    def _finish_clean(self, index, t, dt, z, r, mask, lost, swaps, relabelled, events
                      ) -> StereoResult:
        """Outputs of a frame with five clean pairs; ``mask`` the fused ones (None: all),
        ``lost`` the lost tracks (None: none). ``z`` and ``r`` are this frame's own arrays
        (rows of the triangulation): they are returned as they are."""
        cfg = self.config
        f = self.filter
        # confidence: 1.2 - r / max_res within [0, 1], on floats (numpy's clip: a NaN stays)
        mr, conf = self._max_res, []
        for v in r.tolist():
            c = 1.2 - v / mr
            conf.append(0.0 if c < 0.0 else (1.0 if c > 1.0 else c))
        conf = np.array(conf)
        if mask is None:
            states = np.zeros(N_PARTS, dtype=np.int8)  # all TRACKED
            pos = f.x.copy() if cfg.smooth else z.copy()
            residuals, raw = r, z
            tracked = (True,) * N_PARTS
        else:
            states = np.where(mask, TRACKED, PREDICTED).astype(np.int8)
            pos = f.x.copy() if cfg.smooth else np.where(mask[:, None], z, f.x)
            conf = np.where(mask, conf, 0.1)
            residuals = np.where(mask, r, np.nan)
            raw = np.where(mask[:, None], z, np.nan)
            if lost.any():
                states[lost] = LOST
                pos[lost] = np.nan
                conf[lost] = 0.0
            tracked = tuple(v == TRACKED for v in states.tolist())
        # (both groups were checked: every part is clean)
        self._follow_heading(dt, (True, True), tracked, pos, swaps)
        body = BodyPoints(index=index, timestamp=t, positions=pos, states=states,
                          residuals=residuals)
        return StereoResult(body=body, raw=raw, confidence=conf, swaps=tuple(swaps),
                            relabelled=tuple(relabelled), events=events, trace=self._trace,
                            feet_one_view=self._feet_one_view, pairs=self._pairs)

    def _follow_heading(self, dt, checkable, tracked, pos, swaps) -> None:
        """Follow the heading (``BodyModel.observe_body``) from the parts ``tracked``
        cleanly (per part) whose group's labels are trusted: checked, plausible, the given
        labels the best hypothesis, not exchanged this frame. ``pos`` the output positions
        (5, 3); the body model gets them as floats."""
        plaus, cost0, lim = self._plaus, self._cost0, self.config.plausible
        trusted = [checkable[0] and plaus[0][0] < lim and cost0[0] == 0.0,
                   checkable[1] and plaus[1][0] < lim and cost0[1] == 0.0]
        for sw in swaps:
            trusted[0 if sw[1] in HANDS else 1] = False
        hands = feet = vel = None
        pl = pos.tolist()
        if trusted[0] and tracked[1] and tracked[2]:
            hands = (pl[1], pl[2])
        if trusted[1] and tracked[3] and tracked[4]:
            feet = (pl[3], pl[4])
        if tracked[HEAD]:
            vel = self.filter.v[HEAD].tolist()
        if hands is not None or feet is not None or vel is not None:
            self.body.observe_body(dt, hands=hands, feet=feet, velocity=vel)

    def _gate(self, Z, sigma, mask, paired):
        """Innovation gating: a measurement far outside its prediction's uncertainty (a 2D
        tracker's wrong region, which the residual cannot see along an epipolar line) is
        not fused; if it persists for ``gate_frames`` frames the track restarts there.
        Five parts: ``Z`` rows of floats, ``sigma``, ``mask``, ``paired`` lists (returned
        as lists); the arithmetic of ``_solve_clean``'s array gate, in its order (max keeps
        a NaN limit, as np.maximum does)."""
        f = self.filter
        g2, gmin2 = self._gate2, self._gate_min2
        out = []
        for zi, xi, p, s, m, alive in zip(Z, f.x.tolist(), f.pxx.tolist(), sigma, mask,
                                          f.alive.tolist(), strict=True):
            if m and alive:
                d0, d1, d2 = zi[0] - xi[0], zi[1] - xi[1], zi[2] - xi[2]
                out.append(d0 * d0 + d1 * d1 + d2 * d2 > max(g2 * (p + s * s), gmin2))
            else:
                out.append(False)
        if not any(out):
            if self._any_outliers:
                self._outliers[:] = 0
                self._any_outliers = False
            return mask, paired
        reject = self._reject(np.array(out)).tolist()
        return ([m and not j for m, j in zip(mask, reject, strict=True)],
                [p and not j for p, j in zip(paired, reject, strict=True)])

    def _reject(self, out: np.ndarray) -> np.ndarray:
        """Count the consecutive gated frames of the parts ``out`` of their gates; those
        gated for ``gate_frames`` frames restart their track at the measurement, the others
        are rejected this frame (returned mask)."""
        self._outliers = np.where(out, self._outliers + 1, 0)
        restart = out & (self._outliers >= self.config.gate_frames)
        if restart.any():
            self.filter.alive[restart] = False  # update() starts these tracks there
            self._outliers[restart] = 0
        self._any_outliers = bool(self._outliers.any())
        return out & ~restart

    def _classify(self, qa, qb, r, clean, doubt):
        """Which parts are measured by their pair, with what std, and which fall back to a
        single view (see the module doc, step 4). Five parts: plain floats and bools in
        lists, in and out (the qualities are never NaN; a NaN residual is never within its
        limit, as in numpy); ``doubt`` None: no part held."""
        cfg = self.config
        max_res, merged_res = self._max_res, self._merged_res
        s_clean, s_merged, s_pred = cfg.sigma_tracked, cfg.sigma_merged, cfg.sigma_predicted2d
        paired, sigma, single = [], [], []
        for a, b, res, c, alive, held in zip(
                qa, qb, r, clean, self.filter.alive.tolist(),
                (False,) * N_PARTS if doubt is None else doubt, strict=True):
            lo = min(a, b)
            pair = a > 0 and b > 0 and res <= (max_res if c else merged_res)
            # a part clean in one view and merged/predicted in the other: the clean view's
            # ray through the prediction (the merged centroid would pull it off the part)
            half = not c and max(a, b) == 1 and lo > 0
            if alive and (half or held):
                pair = False
            paired.append(pair)
            sigma.append(s_clean if c else (s_merged if lo >= 0.5 else s_pred))
            single.append(not pair and (a > 0 or b > 0) and alive and not held)
        return paired, sigma, single

    # --- label checks ----------------------------------------------------------------
    def scores(self, X: np.ndarray, res: np.ndarray, head: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-frame costs (2 groups, 4 candidates) of the labellings of the hands and the
        feet: (total, residual term, implausibility); the pair residuals of each candidate
        are ``res[_CAND_ROWS]``. Continuity is judged by ``LabelHypotheses``."""
        total, rs, plaus = self._scores(X, res, head)
        return np.array(total), np.array(rs), np.array(plaus)

    def _scores(self, X, res, head) -> tuple[list, list, list]:
        """``scores`` as nested lists of floats (2 x 4): eight pairs are far too few for
        numpy calls to pay; the float arithmetic is the same. ``head`` None: X[HEAD]."""
        cfg = self.config
        inv = 1.0 / self._sigma_px
        cap = cfg.residual_cap
        rr = []
        rl = self._res_list = res.tolist()
        for v in rl[1:9]:  # rows 1-8: the pairs of the candidates
            v *= inv
            v *= v
            rr.append(v if v < cap or v != v else cap)  # capped; NaN stays NaN
        rs = []
        for cand in CAND_LR:
            row = []
            for i, j in cand:
                v = rr[i] + rr[j]
                row.append(v if v == v else 2 * cap)  # NaN: a pair not triangulated
            rs.append(row)
        xl = X.tolist()
        hx, hy, hz = xl[HEAD] if head is None else head.tolist()
        plaus = self.body.cost_lists(hx, hy, hz, xl[1:9])
        self._plaus = plaus
        (r0, r1), (p0, p1) = rs, plaus  # (written out: comprehensions of zips cost more)
        total = [[r0[0] + p0[0], r0[1] + p0[1], r0[2] + p0[2], r0[3] + p0[3]],
                 [r1[0] + p1[0], r1[1] + p1[1], r1[2] + p1[2], r1[3] + p1[3]]]
        return total, rs, plaus

    def _check(self, X, res, head, checkable, followed, gq, dt
               ) -> tuple[list[int], list[bool]]:
        """Per group: the labelling to adopt now (index into CANDIDATES, 0 = keep) and
        whether the given labels are in doubt (another hypothesis is ahead). The groups
        ``followed`` but not ``checkable`` (merged in one view) only move the hypotheses'
        tracks: no emission (a merged region's pairs say nothing of the labels); ``gq``
        the groups' quality per view (None: all clean), which tells their clean view."""
        cfg = self.config
        emission = self._scores(X, res, head)[0]
        if followed != checkable:
            emission = [e if c else [0.0] * 4 for e, c in zip(emission, checkable, strict=True)]
        # prior cost of a view's 2D tracker exchanging the group's labels this frame
        k = 1.0 / cfg.calm_frames
        sc, dc = cfg.switch_cost, cfg.calm_switch_cost - cfg.switch_cost
        switch = tuple(cfg.fresh_switch_cost if fr else sc + dc * (min(c, cfg.calm_frames) * k)
                       for cg, fg in zip(self._calm, self._fresh, strict=True)
                       for c, fr in zip(cg, fg, strict=True))
        self.labels.step(X.T.take(_PTS_ROWS, axis=1), emission, switch, followed, dt)
        cost = [row[:] for row in self.labels._cost_list]
        choices, held = [0, 0], [False, False]
        for gi in (0, 1):
            if not checkable[gi]:
                self._mirror[gi] = 0  # (a tie's hold counts consecutive checked frames)
                if followed[gi]:
                    # clean in one view, merged in the other: the merged view cannot tell
                    # its labels (its hypotheses pair off, equal but for their priors),
                    # the clean view can: exchange them there when every labelling that
                    # does is well ahead of every one that does not
                    k = 1 if gq[gi][0] == 1 else 2
                    c = cost[gi]
                    if min(c[0], c[3 - k]) - min(c[k], c[3]) > cfg.follow_margin:
                        choices[gi] = k
                        self.labels.adopt(gi, k)
                        cost[gi] = self.labels._cost_list[gi]
                continue
            c = cost[gi]
            n = c[0] + c[1] + c[2] + c[3]  # NaN if one is: then numpy's argmin rule
            best = c.index(min(c)) if n == n else int(np.argmin(c))
            # (a labelling exchanged in one view and its mirror, exchanged in the other,
            # pair the same points: only their names differ, so a near tie of the two is
            # a coin toss between right and left; NaN: no tie known)
            ahead = best != 0 and c[0] - c[best] > cfg.adopt_margin
            tie = ahead and best != 3 and c[3 - best] - c[best] <= cfg.mirror_margin
            if ahead and not (tie and self._mirror[gi] < cfg.mirror_frames):
                choices[gi] = best
                self.labels.adopt(gi, best)
                c[0] = c[best]  # the adopted hypothesis is now number 0
                self._mirror[gi] = 0
            else:
                held[gi] = c[0] - c[best] > cfg.doubt_margin
                self._mirror[gi] = self._mirror[gi] + 1 if tie else 0
        self._cost0 = (cost[0][0], cost[1][0])  # = labels.cost[:, 0]
        return choices, held

    def _one_view_feet(self, ql, qr, cl, cr, head, dt) -> tuple[int, bool]:
        """The feet's label check when they are clean in exactly one view (the other
        merged them, predicts them or lost one): (1 or 2 to exchange the labels in the left
        or the right view, else 0; whether the planted foot's evidence decided, which
        leaves the 3D tracks their own).

        The merged view cannot tell which foot is which, so the label check cannot run,
        and a long contact (a turn on the spot) is where a 2D tracker mixes the feet up.
        The clean view's two rays are fixed; where each meets the floor at a standing
        foot's height is where that foot is if it is planted (it is, through most of a
        turn). Feet whose floor points cross the performer's left-right axis (followed
        from the hands and the feet, ``BodyModel.lateral``) by more than the margin, in
        ``one_view_frames`` frames not undone by an uncrossed one in between, are
        exchanged in the clean view: a lifted foot's floor point lies off along its ray,
        which persistence outvotes.

        A walk's stance foot is surer evidence, and at once (``_anchored``): if a planted
        foot's track lies on the other foot's clean ray and well off its own, the clean
        view's labels are exchanged on that frame, before the tracks follow them."""
        cfg = self.config
        a, b = FEET
        clean = (ql[a] == 1 and ql[b] == 1, qr[a] == 1 and qr[b] == 1)
        state = self._one_view
        if clean[0] == clean[1]:
            if state[0] >= 0:
                self._one_view = [-1, 0]
            if cfg.merge_anchor_frames and not clean[0]:
                # clean in neither view: remember where the planted feet were before the
                # 3D tracks drift with the merged regions
                if self._merge_anchors is None:
                    self._merge_anchors, self._merge_age = self._planted_feet(), 0.0
                self._merge_age += dt
                # (a stance foot stays put for a step: older positions say nothing)
                self._merge_frames = cfg.merge_anchor_frames if \
                    self._merge_age <= cfg.hypothesis_gap else 0
            return 0, False
        side = 0 if clean[0] else 1
        if state[0] != side:
            state = self._one_view = [side, 0]
        # the feet's rays on floats (``Calibration.ray_floats``: a numpy call costs more
        # than a ray's arithmetic)
        o, d = self.calibration.ray_floats(side, (cl if side == 0 else cr)[[a, b]].tolist(),
                                           ideal=True)
        if self._merge_anchors is not None:
            self._merge_frames -= 1
            if self._merge_frames < 0:
                self._merge_anchors = None
            elif self._anchored(o, d, self._merge_anchors) and not self._own_rays(o, d):
                state[1] = 0
                self._merge_anchors = None
                return 1 + side, True
        if self._anchored(o, d):
            state[1] = 0
            return 1 + side, True
        body = self.body
        hx, hy = float(head[0]), float(head[1])
        if not (body.heading_span >= cfg.one_view_min_span and hx == hx):
            return 0, False
        (ox0, oy0, oz0), (ox1, oy1, oz1) = o
        (dx0, dy0, dz0), (dx1, dy1, dz1) = d
        if not (dz0 < -0.1 and dz1 < -0.1):  # (also False for NaN) too flat to meet the floor
            return 0, False
        if max(self.filter.x[FEET, 2].tolist()) > self.labels.planted_z + cfg.one_view_lifted:
            return 0, False  # a lifted foot's floor point lies off along its ray: no evidence
        z = body.dims.foot_z
        s0, s1 = (z - oz0) / dz0, (z - oz1) / dz1
        p0 = (ox0 + s0 * dx0, oy0 + s0 * dy0)
        p1 = (ox1 + s1 * dx1, oy1 + s1 * dy1)
        reach = cfg.one_view_reach
        if max(math.hypot(p0[0] - hx, p0[1] - hy), math.hypot(p1[0] - hx, p1[1] - hy)) > reach:
            return 0, False
        lx, ly = body.lateral_xy
        ex, ey = p0[0] - p1[0], p0[1] - p1[1]  # left foot minus right foot
        lat, fwd = ex * lx + ey * ly, abs(ey * lx - ex * ly)
        margin = body.config.feet_side_margin + cfg.one_view_stride_slack * fwd
        if lat > margin:
            state[1] = 0
        elif lat < -margin:
            state[1] += 1
            if state[1] >= cfg.one_view_frames or (
                    self._one_view_strong > 0.0 and lat < -margin - self._one_view_strong
                    and self._calm[1][side] <= cfg.one_view_fresh):
                state[1] = 0
                return 1 + side, False
        return 0, False

    def _planted_feet(self) -> list:
        """Per foot, its track's position (3 floats) if planted (on the floor, slower
        than ``planted_speed``, known to ``anchor_sigma``), else None."""
        cfg, f = self.config, self.filter
        lim_z = self.labels.planted_z
        s2, var = cfg.planted_speed**2, cfg.anchor_sigma**2
        alive, pxx, X, V = f.alive.tolist(), f.pxx.tolist(), f.x.tolist(), f.v.tolist()
        out = []
        for part in FEET:
            p, (vx, vy, _) = X[part], V[part]
            ok = alive[part] and not pxx[part] > var and p[2] < lim_z and vx * vx + vy * vy < s2
            out.append(p if ok else None)
        return out

    def _own_rays(self, o, d) -> bool:
        """Whether a foot planted now lies on its own ray of the clean view (``_anchored``'s
        veto): fresher evidence than the merge's anchors, which a foot may have left since."""
        return self._ray_evidence(o, d, self._planted_feet()) < 0

    def _anchored(self, o, d, planted: list | None = None) -> bool:
        """Whether the planted feet say the clean view's foot rays (origins o, unit
        directions d, 2 rows of 3 floats each, as labelled) are exchanged: a planted
        foot's track lies within ``anchor_near`` of the other foot's ray and beyond
        ``anchor_far`` (and ``anchor_ratio`` times as far) of its own, and no planted
        foot's track lies on its own ray in the same way. (Only evidence for an exchange:
        tracks that followed a consistent mislabelling would defend it.) ``planted``: the
        planted feet's positions to judge (``_planted_feet``; default: the tracks now)."""
        return self._ray_evidence(o, d, self._planted_feet() if planted is None
                                  else planted) > 0

    def _ray_evidence(self, o, d, planted: list) -> int:
        """``_anchored``'s rule for the feet's positions ``planted`` (None: no evidence):
        -1 if one lies on its own ray (no exchange), else 1 if one lies on the other's,
        else 0."""
        cfg = self.config
        near, far, ratio = cfg.anchor_near, cfg.anchor_far, cfg.anchor_ratio
        exchanged = 0
        for k, p in enumerate(planted):
            if p is None:
                continue
            x, y, z = p
            dist = []
            for (ox, oy, oz), (dx, dy, dz) in zip(o, d, strict=True):
                px, py, pz = x - ox, y - oy, z - oz
                t = px * dx + py * dy + pz * dz
                dist.append(math.sqrt(max(px * px + py * py + pz * pz - t * t, 0.0)))
            own, other = dist[k], dist[1 - k]
            if other < near and own > max(far, ratio * other):
                exchanged = 1
            elif own < near and other > max(far, ratio * own):
                return -1  # a planted foot is on its own ray: no exchange
        return exchanged

    def _single_floats(self, Z, single, half, va, vb, cl, cr):
        """The one-view measurements of the general path (``solve``), on plain floats (a
        part or two: numpy's per-call cost would dominate): the rows Z (5 lists of 3
        floats) with the parts ``single`` replaced by the point of their ray nearest an
        anchor, and the rays' directions (lists of floats; zero for the others).
        ``single``, ``half``, ``va``, ``vb``: lists of bools.

        The anchor: for a part merged in the other view (``half``), its triangulation
        with the merged region's centroid (whose depth is that of the merged parts,
        bounded; the prediction alone drifts along the ray) fused with the prediction by
        their variances, unless too far from it (a merged region may hold another part
        too); else the prediction."""
        f, cfg = self.filter, self.config
        merged2, gate2 = cfg.sigma_merged**2, cfg.merged_gate**2
        anchor = []
        for zi, xi, p, h, s in zip(Z, f.x.tolist(), f.pxx.tolist(), half, single,
                                   strict=True):
            if not s:  # (only the single parts' anchors are used)
                anchor.append(None)
                continue
            var = p + merged2
            dz0, dz1, dz2 = zi[0] - xi[0], zi[1] - xi[1], zi[2] - xi[2]
            # (max keeps a NaN first argument, as np.maximum does)
            if h and dz0 * dz0 + dz1 * dz1 + dz2 * dz2 <= max(9.0 * var, gate2):
                w = p / var
                anchor.append([xi[0] + w * dz0, xi[1] + w * dz1, xi[2] + w * dz2])
            else:
                anchor.append(xi)
        zs, dirs = self._single_view_lists(single, va, vb, cl, cr, anchor)
        return [a if s else b for a, b, s in zip(zs, Z, single, strict=True)], dirs

    def _single_view_lists(self, single, va, vb, cl, cr, anchor):
        """For parts usable in one view: the point on that view's ray nearest ``anchor``
        (a list of points), and the ray's direction; ``single``, ``va``, ``vb`` (which
        views may be used per part) lists of bools; returns lists. When both views may (a
        pair whose residual is over the limit), the view whose ray passes nearer the
        anchor wins."""
        # (rows left as they are: tuples, shared, never written to)
        out, dirs = [_NAN3] * N_PARTS, [_ZERO3] * N_PARTS
        best = [math.inf] * N_PARTS
        for side, v, uv in ((0, va, cl), (1, vb, cr)):
            parts = [i for i, (s, u) in enumerate(zip(single, v, strict=True)) if s and u]
            if not parts:
                continue
            uvl = uv.tolist()
            origins, ds = self.calibration.ray_floats(side, [uvl[i] for i in parts],
                                                      ideal=True)
            for i, (ox, oy, oz), (dx, dy, dz) in zip(parts, origins, ds, strict=True):
                px, py, pz = anchor[i]
                s = (px - ox) * dx + (py - oy) * dy + (pz - oz) * dz
                qx, qy, qz = ox + s * dx, oy + s * dy, oz + s * dz
                ex, ey, ez = qx - px, qy - py, qz - pz
                dist = math.sqrt(ex * ex + ey * ey + ez * ez)
                if dist < best[i]:  # (never for a NaN distance)
                    out[i], dirs[i], best[i] = [qx, qy, qz], [dx, dy, dz], dist
        return out, dirs


# XOR table of the candidate labellings (bit 0: left view swapped, bit 1: right view): going
# from hypothesis i to j exchanges the labels in the views of bits i ^ j.
_XOR = np.arange(4)[:, None] ^ np.arange(4)[None, :]
_NOT_STEPPED = (None, None)  # ``LabelHypotheses.trace`` of a frame that checked no group
# The tracks' points of each hypothesis as rows of the 9 triangulated pairs, in the layout of
# LabelHypotheses (part, group, hypothesis): X.T[:, _PTS_ROWS] is (3, 2, 2, 4).
_PTS_ROWS = _CAND_ROWS.transpose(2, 0, 1).copy()
# Flat indices spreading the points (3, 2, 2, 4 hypotheses h) and the predicted tracks'
# positions and variances (planes 0-2 and 9 of (10, 2, 2, 4 tracks h')) over (h, h').
_PTS_SPREAD = np.arange(48).reshape(3, 2, 2, 4, 1).repeat(4, axis=4)
_PRED_SPREAD = np.arange(160).reshape(10, 2, 2, 1, 4)[[0, 1, 2, 9]].repeat(4, axis=3)
# The plane each of the tracks' nine planes is predicted with (``_coefficients``' A): x
# with v, pxx and pxv with the next covariance term, v and pvv (factor 0) with themselves.
_PARTNER = np.array([3, 4, 5, 3, 4, 5, 7, 8, 8])
# Indices into ``_coefficients``' [0, a0, a1, 2 a0, 2 a1, a0^2, a1^2] (a_g the age of group
# g) of A (9, 2, 2, 4) (a for x and pxv, 2a for pxx, 0 for v and pvv) and of a^2 (2, 2, 4).
_A_IDX = np.zeros((9, 2, 2, 4), dtype=np.int64)
_A_IDX[0:3, :, 1], _A_IDX[6, :, 1], _A_IDX[7, :, 1] = 2, 4, 2
_A_IDX[0:3, :, 0], _A_IDX[6, :, 0], _A_IDX[7, :, 0] = 1, 3, 1
_A2_IDX = np.zeros((2, 2, 4), dtype=np.int64)
_A2_IDX[:, 0], _A2_IDX[:, 1] = 5, 6
# the bytes of a bool mask (5,) all true / all false
_ALL_BYTES, _NONE_BYTES = np.ones(N_PARTS, dtype=bool).tobytes(), bytes(N_PARTS)


class LabelHypotheses:
    """The four labellings of the hands and of the feet, followed over time (section 3).

    Per group (hands, feet) and hypothesis h (``CANDIDATES``: the given labels, swapped in
    the left view, in the right view, in both), relative to the labels the solver currently
    uses: a cumulative cost and a 3D track of the group's two parts (constant-velocity
    Kalman filter). Each checked frame is one Viterbi step (and each frame a group is
    ``followed`` through a merge in one view, with no emission: ``StereoSolver._check``)::

        cost[h] = min over h' of (cost[h'] + switch(h' -> h) + jump(h' -> h)) + emission[h]

    where ``switch`` is the prior cost of a 2D tracker exchanging the labels in the views
    that differ (cheap right after a merge or an occlusion in that view, dear in a calm
    view), ``jump`` the squared distance of hypothesis h's points to hypothesis h''s track
    prediction (a 3D track does not jump: a one-view swap shows as a jump and residuals that
    grow), and ``emission`` the residual and implausibility terms of ``StereoSolver.scores``.
    Each hypothesis keeps the track of its best predecessor, so the continuity of a wrong
    labelling is never borrowed from the right one (or the reverse): the labels the solver
    followed do not bias the check. Costs are kept relative to the best hypothesis.
    When the solver adopts hypothesis k, the hypotheses are renamed (h -> h ^ k).

    ``trace`` holds the last step's back-pointers per group: each hypothesis' best
    predecessor (4 ints, before any renaming that frame), ``()`` for a group started
    afresh, None for a group not stepped. Traced back over a recorded take, they give the
    labels the hypotheses now favour for frames already output (``hindsight.py``).
    """

    def __init__(self, config: StereoConfig, filter_config: FilterConfig):
        self.config = config
        self._q2 = config.hypothesis_accel**2
        self._q2_planted = config.planted_accel**2
        self._r2 = config.motion_sigma**2
        self._v0 = filter_config.init_speed_sigma**2
        self._init = np.array([0.0] * 3 + [self._r2, 0.0, self._v0])[:, None, None, None]
        self._switch: tuple | None = None  # the last switch costs and their table T
        self._T = [[(0.0,) * 4] * 4] * 2
        self._coef: dict = {}  # prediction coefficients per (ages, planted feet)
        self._q_idx: dict = {}  # the process terms' indices per planted feet
        self._cap = np.array(config.motion_cap, dtype=np.float64)  # 0-d: cheaper operands
        self._r2_0d = np.array(self._r2)
        self._one = np.array(1.0)
        self._speed2 = config.planted_speed**2
        self.planted_z = 0.07  # m: a foot centre lower than this is planted (set_height)
        # The step's scratch arrays and their views, made once (making a view is a numpy
        # call, and these are used every frame): the predicted tracks (10 planes: x, v,
        # pxx, pxv, pvv as in ``_s``, then pxx + r2), flat, without plane 9; the
        # predicted positions and variances spread over the points' hypotheses (h, h')
        # for the jumps (same-shape operands: a broadcast one costs numpy four times as
        # much as a take)
        self._pz = pz = np.empty((10, 2, 2, 4))
        self._pz_flat, self._pz9, self._pz_var = pz.reshape(10, 16), pz[:9], pz[6]
        self._pz_r = pz[9]
        self._pe = pe = np.empty((4, 2, 2, 4, 4))
        self._pe_x, self._pe_var = pe[0:3], pe[3]
        # the jumps (3, 2, 2, h, h'), their sum over the coordinates and over the parts
        self._d = d = np.empty((3, 2, 2, 4, 4))
        self._d2 = d2 = np.empty((2, 2, 4, 4))
        self._total = np.empty((2, 4, 4))
        self._dv, self._d2v = (d[0], d[1], d[2]), (d2[0], d2[1])
        # the predictions the hypotheses' tracks continue from (taken out of pz), their
        # planes as the update uses them, and the gains of position and velocity
        self._zg_flat = zgf = np.empty((10, 16))
        zg = zgf.reshape(10, 2, 2, 4)
        self._zg = (zg[0:3], zg[0:6], zg[6], zg[7], zg[8], zg[9])
        self._k = k = np.empty((2, 2, 2, 4))
        self._k_b, self._kx, self._kv = k[:, None], k[0], k[1]
        # the updated tracks are written into one of two buffers, the one not holding the
        # current tracks (which the step reads), with their views: x and v as (2, 3, ...)
        # for the gains' product, pxx, pxv, pvv
        self._bufs = tuple((b, b[0:6], b[0:6].reshape(2, 3, 2, 2, 4), b[6], b[7], b[8])
                           for b in (np.empty((9, 2, 2, 4)), np.empty((9, 2, 2, 4))))
        self.reset()

    @property
    def planted_z(self) -> float:
        return self._planted_z

    @planted_z.setter
    def planted_z(self, z: float) -> None:
        self._planted_z = float(z)

    @property
    def cost(self) -> np.ndarray:
        """The cumulative costs (2 groups, 4 hypotheses) (kept as lists, ``_cost_list``)."""
        return np.array(self._cost_list)

    def reset(self) -> None:
        self._cost_list = [[0.0] * 4, [0.0] * 4]
        self.trace: list | tuple = _NOT_STEPPED
        # the tracks, one per part, group and hypothesis: x (3), v (3), pxx, pxv, pvv as
        # planes of one (9, 2 parts, 2 groups, 4 hypotheses) array, so that the step's
        # arithmetic is on contiguous same-shape blocks (numpy's cheapest kind of call)
        self._s = np.zeros((9, 2, 2, 4))
        self.alive = [False, False]
        self.age = [0.0, 0.0]  # s since the group's last check

    # the tracks (views of the storage, overwritten by the step after next): positions,
    # velocities (2 groups, 4 hypotheses, 2 parts, 3) and (pxx, pxv, pvv) (3, 2, 4, 2)
    x = property(lambda self: self._s[0:3].transpose(2, 3, 1, 0))
    v = property(lambda self: self._s[3:6].transpose(2, 3, 1, 0))
    p = property(lambda self: self._s[6:9].transpose(0, 2, 3, 1))

    def _switch_table(self, switch) -> list:
        """T[g][h][h']: the switch cost of going from h' to h, from ``switch`` (the cost of
        a label exchange per group and view, 4 numbers), as tuples of floats (the Viterbi
        step runs on floats); kept while they do not change."""
        key = switch if type(switch) is tuple else \
            tuple(np.asarray(switch, dtype=np.float64).ravel().tolist())
        if key != self._switch:
            # T[g][h][h'] = left cost * (bit 0 of h' ^ h) + right cost * (bit 1), that is
            # 0, left, right or left + right (symmetric in h and h')
            T = []
            for g in (0, 1):
                b1, b2 = key[2 * g], key[2 * g + 1]
                b0, b3 = 0.0, b1 + b2
                T.append(((b0, b1, b2, b3), (b1, b0, b3, b2), (b2, b3, b0, b1),
                          (b3, b2, b1, b0)))
            self._T = T
            self._switch = key
        return self._T

    def _planted(self) -> int:
        """The planted feet's tracks as bits (part * 4 + hypothesis): a foot track lower
        than ``planted_z`` moving horizontally slower than ``planted_speed`` (hands are
        never planted). Eight tracks: plain floats, in numpy's order of the arithmetic."""
        z, vx, vy = self._s[2:5, :, 1].tolist()  # (2 parts, 4 hypotheses) each
        lim, s2 = self._planted_z, self._speed2
        bits, bit = 0, 1
        for zp, xp, yp in zip(z, vx, vy, strict=True):
            for zh, xh, yh in zip(zp, xp, yp, strict=True):
                if zh < lim and xh * xh + yh * yh < s2:
                    bits |= bit
                bit <<= 1
        return bits

    def _coefficients(self, age: tuple[float, float], planted: int):
        """The prediction's coefficients for the groups' ages a and the planted tracks
        (``_planted``), as full planes of the tracks' layout: A (9, 2, 2, 4), the factor of
        each plane's partner (``_PARTNER``: a for x, 0 for v, 2a for pxx, a for pxv, 0 for
        pvv); a^2 (2, 2, 4), the factor of pvv in pxx; and Q (9, 2, 2, 4), the process
        terms (q a^4 / 4, q a^3 / 2, q a^2 for pxx, pxv, pvv, 0 for x and v, with q of a
        free or of a planted track). Frame intervals take few distinct values and few
        tracks are planted at a time: kept per (ages, planted)."""
        key = (age, planted)
        c = self._coef.get(key)
        if c is None:
            if len(self._coef) > 256:
                self._coef.clear()
            # the few distinct numbers on plain floats, spread over the planes by one take
            # each (a frame interval often differs in its last digits from the last one:
            # this runs on many frames, and numpy converts a long list slowly)
            a0, a1 = age
            vals = np.array([0.0, a0, a1, 2 * a0, 2 * a1, a0 * a0, a1 * a1])
            A, a2 = vals.take(_A_IDX), vals.take(_A2_IDX)
            # q a^2 of a hand's, a free foot's and a planted foot's track, and the process
            # terms q a^4 / 4, q a^3 / 2, q a^2 of each
            qa2 = (self._q2 * (a0 * a0), self._q2 * (a1 * a1), self._q2_planted * (a1 * a1))
            ages = (a0, a1, a1)
            Q = np.array([0.0] + [q * ((a * a) * 0.25) for q, a in zip(qa2, ages, strict=True)]
                         + [q * (a * 0.5) for q, a in zip(qa2, ages, strict=True)]
                         + list(qa2)).take(self._q_index(planted))
            c = self._coef[key] = (A, a2, Q)
        return c

    def _q_index(self, planted: int) -> np.ndarray:
        """Indices (9, 2, 2, 4) into ``_coefficients``' process terms [0, q a^4 / 4 of a
        hand, a free foot, a planted foot, then q a^3 / 2 and q a^2 of each] for the planted
        tracks ``planted`` (``_planted``'s bits); kept per bits."""
        idx = self._q_idx.get(planted)
        if idx is None:
            kind = np.zeros((2, 2, 4), dtype=np.int64)  # hand 0, free foot 1, planted 2
            kind[:, 1] = 1 + ((planted >> np.arange(8)) & 1).reshape(2, 4)
            idx = np.zeros((9, 2, 2, 4), dtype=np.int64)
            idx[6], idx[7], idx[8] = 1 + kind, 4 + kind, 7 + kind
            self._q_idx[planted] = idx
        return idx

    def step(self, pts: np.ndarray, emission, switch, live, dt: float) -> list:
        """One frame: ``pts`` (3, 2 parts, 2 groups, 4 hypotheses) each hypothesis' points
        (``X.T[:, _PTS_ROWS]``), ``emission`` (2, 4), ``switch`` (2 groups, 2 views) the
        cost of a label exchange per view, ``live`` (2,) the groups checked this frame.
        Returns the costs (2 x 4, lists).

        A slow foot on the floor is planted (the stance foot of a step): its track expects
        little acceleration (``planted_accel``), so a walk's stance foot pins the feet's
        labels through a merge far better than a constant-velocity guess."""
        cfg = self.config
        age = (self.age[0] + dt, self.age[1] + dt)
        self.age = list(age)
        gap = cfg.hypothesis_gap
        alive = [self.alive[0] and age[0] <= gap, self.alive[1] and age[1] <= gap]
        self.alive = alive
        live = (bool(live[0]), bool(live[1]))
        if not (live[0] or live[1]):
            self.trace = _NOT_STEPPED
            return self._cost_list
        T = self._switch_table(switch)
        A, a2, Q = self._coefficients(age, self._planted())
        S = self._s
        # every track predicted by its group's age: x + v a, v, and pxx + 2a pxv + a^2 pvv
        # + q a^4 / 4, pxv + a pvv + q a^3 / 2, pvv + q a^2 (each in its own formula's
        # order), as whole-array operations on all nine planes: each plane plus A times
        # its partner plane (0 for v and pvv: adding 0 leaves them exact), pxx's a^2 pvv,
        # then Q (0 for x and v); plane 9: the variance + r2
        np.multiply(A, S.take(_PARTNER, axis=0), out=self._pz9)
        self._pz9 += S
        self._pz_var += a2 * S[8]
        self._pz9 += Q
        np.add(self._pz_var, self._r2_0d, out=self._pz_r)
        # the jumps: each hypothesis h's points against each track h' (3, 2, 2, h, h'),
        # squared, summed over the coordinates, over the variance, capped, summed over the
        # parts (into the scratch arrays, through their views)
        d, d2, total = self._d, self._d2, self._total
        self._pz_flat.take(_PRED_SPREAD, out=self._pe, mode="clip")  # (valid indices)
        np.subtract(pts.take(_PTS_SPREAD), self._pe_x, out=d)
        d *= d
        dx, dy, dz = self._dv
        np.add(dx, dy, out=d2)
        d2 += dz
        d2 /= self._pe_var
        np.minimum(d2, self._cap, out=d2)
        np.add(*self._d2v, out=total)  # (2, h, h')
        # The Viterbi step on plain floats (32 sums, 2 x 4 minima: far too few for numpy
        # calls to pay): (jump + switch) + cost, the first minimum (min and index give the
        # first of equal ones, and keep a NaN in first place, as a loop of "<" would).
        # Hypotheses h and h ^ 3 pair the same points with their names exchanged: they
        # share one track (the better one's, mirrored), so that continuity favours
        # neither on frames where the labels stay put; only a label exchange (a jump
        # under one naming and none under the other) and the layout tell them apart.
        costs, idx, prevs = [], [0] * 16, []
        for g, (tg, sg, cg, eg) in enumerate(zip(total.tolist(), T, self._cost_list,
                                                 emission, strict=True)):
            prev, cost_g = [], []
            c0, c1, c2, c3 = cg
            for (j0, j1, j2, j3), (s0, s1, s2, s3), e in zip(tg, sg, eg, strict=True):
                v = ((j0 + s0) + c0, (j1 + s1) + c1, (j2 + s2) + c2, (j3 + s3) + c3)
                best = min(v)
                prev.append(v.index(best))  # hypothesis h's best predecessor
                cost_g.append(best + e)
            for h in range(4):
                # the source of h's track: h or its mirror h ^ 3 (parts exchanged), and
                # the source's predecessor; flat index of (part, group, h) in a plane
                m = 3 - h
                flip = not cost_g[h] <= cost_g[m]
                ps = prev[m] if flip else prev[h]
                idx[g * 4 + h] = (8 if flip else 0) + g * 4 + ps
                idx[8 + g * 4 + h] = (0 if flip else 8) + g * 4 + ps
            costs.append(cost_g)
            prevs.append(prev)
        # each hypothesis' track: its source's predecessor's prediction updated with its
        # points (the mirror's points, exchanged, are its own)
        self._pz_flat.take(idx, axis=1, out=self._zg_flat, mode="clip")  # (valid)
        x, xv, pxx, pxv, pvv, var = self._zg
        # position and velocity gains (2, 2, 2, 4) (plane by plane: a broadcast operand
        # costs numpy four times a same-shape one)
        kx, kv = self._kx, self._kv
        np.divide(pxx, var, out=kx)
        np.divide(pxv, var, out=kv)
        y = pts - x
        new, new_xv, new_xv2, new_pxx, new_pxv, new_p2 = self._bufs[self._bufs[0][0] is S]
        np.multiply(self._k_b, y, out=new_xv2)  # kx y, kv y
        new_xv += xv
        om = self._one - kx
        np.multiply(pxx, om, out=new_pxx)
        np.multiply(pxv, om, out=new_pxv)
        np.subtract(pvv, kv * pxv, out=new_p2)
        # a group checked for the first time (or after a long gap) starts from the given
        # labels' prior: switching views costs as usual, no track to jump from
        fresh = [live[0] and not alive[0], live[1] and not alive[1]]
        self.trace = prevs
        if fresh[0] or fresh[1]:
            for g in (0, 1):
                if fresh[g]:
                    costs[g] = [t + e for t, e in zip(T[g][0], emission[g], strict=True)]
                    prevs[g] = ()
            init = np.concatenate((pts, np.broadcast_to(self._init, (6,) + pts.shape[1:])))
            new = np.where(np.array(fresh)[:, None], init, new)
        if not (live[0] and live[1]):
            for g in (0, 1):
                if not live[g]:
                    costs[g] = self._cost_list[g]
                    prevs[g] = None
            new = np.where(np.array(live)[:, None], new, S)
            self.age = [0.0 if live[g] else age[g] for g in (0, 1)]
        else:
            self.age = [0.0, 0.0]
        for g, cg in enumerate(costs):
            m = min(cg)
            costs[g] = [cg[0] - m, cg[1] - m, cg[2] - m, cg[3] - m]
        self._cost_list = costs
        self._s = new
        self.alive = [alive[0] or live[0], alive[1] or live[1]]
        return costs

    def adopt(self, group: int, k: int) -> None:
        """The solver now uses hypothesis k's labels: rename h -> h ^ k."""
        idx = _XOR[k]
        c = self._cost_list[group]
        self._cost_list[group] = [c[i] for i in idx.tolist()]
        self._s[:, :, group] = self._s[:, :, group, idx]

    def track(self, group: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hypothesis 0's track of the group: positions (2, 3), velocities (2, 3) and
        (pxx, pxv, pvv) (3, 2)."""
        z = self._s[:, :, group, 0]  # (9, 2)
        return z[0:3].T.copy(), z[3:6].T.copy(), z[6:9].copy()
