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
   row, the labels are changed and the 3D tracks restarted or exchanged.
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

from dataclasses import dataclass, field

import numpy as np

from .calibration import Calibration
from .filter3d import BodyModel, FilterConfig, PartFilter, PlausibilityConfig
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
_CAND_ROWS = np.array([[[1, 2], [5, 6], [6, 5], [2, 1]],
                       [[3, 4], [7, 8], [8, 7], [4, 3]]])
_GROUP_PARTS = np.array([HANDS, FEET])  # (2, 2)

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
    continuity_cap: float = 16.0  # cap of one part's squared prediction distance score
    swap_evidence: float = 30.0  # accumulated score advantage that adopts an alternative
    evidence_drift: float = 3.0  # per-frame advantage needed for evidence to build up
    doubt_evidence: float = 8.0  # evidence above which the tracks stop following the labels
    max_doubt_frames: int = 6
    plausible: float = 1.0  # implausibility under which a labelling counts as plausible
    implausible: float = 4.0  # implausibility above which the current labelling is wrong
    persist_frames: int = 5  # frames of implausibility before relabelling (section 3.1)
    calm_penalty: float = 6.0  # score cost of swapping a view whose tracker had no trouble ...
    calm_frames: float = 30.0  # ... with the group (merge, occlusion) for this many frames
    smooth: bool = True  # report the filtered positions (False: the raw triangulation)


@dataclass(slots=True)
class StereoResult:
    body: BodyPoints
    raw: np.ndarray  # (5, 3) the triangulated measurement of each part (NaN if none)
    confidence: np.ndarray  # (5,) 0..1
    swaps: tuple[tuple[int, int, int], ...] = ()  # (side, part_a, part_b) to tell the trackers
    relabelled: tuple[str, ...] = ()  # groups relabelled by the second recovery system
    events: list[str] = field(default_factory=list)


# Quality of a part's 2D data by (state + 3 * merged): tracked 1, predicted by the 2D tracker
# 0.25, lost 0; a tracked part sharing a merged region 0.5.
_QUALITY = np.array([1.0, 0.25, 0.0, 0.5, 0.25, 0.0])


def _quality(obs: ViewObservation) -> np.ndarray:
    """Per part: 1 clean measurement, 0.5 merged region, 0.25 2D prediction, 0 nothing."""
    q = _QUALITY[obs.states + 3 * (obs.merged >= 0)]
    c = obs.centroids[:, 0]
    return np.where(c == c, q, 0.0)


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
        self._sigma_clean = np.full(N_PARTS, cfg.sigma_tracked)
        self.reset()

    def reset(self) -> None:
        """Forget all tracks and label state (a new take)."""
        self.filter.reset()
        self.perm = [np.arange(N_PARTS), np.arange(N_PARTS)]
        self._evidence = np.zeros((2, 4))  # CUSUM per group and candidate
        self._persist = [[0, 0], [0, 0]]  # per group: [candidate, frames] (second system)
        self._doubt = [0, 0]  # per group: consecutive frames held in doubt
        self._calm = np.zeros((2, 2))  # per group and view: frames since it was not clean
        self._outliers = np.zeros(N_PARTS, dtype=np.int64)  # consecutive gated frames
        self._plaus = np.zeros((2, 4))
        self.body.reset()

    def set_height(self, height: float) -> None:
        self.body.set_height(height)

    # --- the frame -------------------------------------------------------------------
    def solve(self, left: ViewObservation, right: ViewObservation) -> StereoResult:
        cfg = self.config
        f = self.filter
        ql, qr = _quality(left), _quality(right)
        if self.own_labels:
            pl, pr = self.perm
            cl, cr, ql, qr = left.centroids[pl], right.centroids[pr], ql[pl], qr[pr]
        else:
            cl, cr = left.centroids, right.centroids
        X, res = self.calibration.triangulate_pairs(np.concatenate((cl, cr))[_PAIR_ROWS])
        t = 0.5 * (left.timestamp + right.timestamp)
        dt = f.step_dt(t)
        f.predict(dt)

        qq = ql * qr  # 1: clean in both views
        clean = qq == 1
        checkable = clean[_GROUP_PARTS].all(axis=1)  # (2,)
        # A 2D tracker mislabels right after a merge or an occlusion of the group in its view:
        # count, per group and view, the frames since that last happened.
        calm_now = np.stack([ql[_GROUP_PARTS], qr[_GROUP_PARTS]], axis=1).min(axis=-1) == 1
        self._calm = np.where(calm_now, self._calm + 1, 0.0)
        swaps: list[tuple[int, int, int]] = []
        relabelled: list[str] = []
        events: list[str] = []
        doubt = None
        rows = use_l = use_r = None
        if checkable.any():
            head = X[HEAD] if qq[HEAD] > 0 else f.x[HEAD]
            for gi, (choice, restart) in enumerate(self._check(X, res, head, checkable)):
                g, a, b = GROUPS[gi]
                if choice == 0:
                    # evidence against the given labels is building up: hold the tracks on
                    # their prediction rather than follow measurements about to be undone
                    if checkable[gi] and self._evidence[gi].max() > cfg.doubt_evidence and \
                            self._doubt[gi] < cfg.max_doubt_frames:
                        self._doubt[gi] += 1
                        if doubt is None:
                            doubt = np.zeros(N_PARTS, dtype=bool)
                        doubt[[a, b]] = True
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
                if restart:
                    relabelled.append(g)
                    if choice == 3:
                        f.swap(a, b)
                    else:
                        f.alive[[a, b]] = False
                else:  # the last frames' measurements may have been wrong: loosen the tracks
                    f.pxx[[a, b]] += cfg.sigma_merged**2
                    f.pvv[[a, b]] += 1.0
                events.append(f"{g}: {CANDIDATES[choice]}" + (" (relabelled)" if restart else ""))
        else:
            self._evidence[:] = 0.0
            self._persist = [[0, 0], [0, 0]]
            self._doubt = [0, 0]

        # --- measurements -----------------------------------------------------------
        if rows is None:
            z, r, qa, qb = X[:N_PARTS], res[:N_PARTS], ql, qr
        else:
            z, r, qa, qb = X[rows], res[rows], ql[use_l], qr[use_r]
            clean = (qa * qb) == 1
        if doubt is None and clean.all():  # the common case: five clean pairs
            paired = r <= self._max_res
            sigma = self._sigma_clean
            single = None
            if not paired.all():
                single = ~paired & f.alive
        else:
            paired, sigma, single = self._classify(qa, qb, r, clean, doubt)
        mask = paired
        if single is not None and single.any():
            # one usable view (or a garbage pair): the point of that ray nearest the prediction
            half = ~clean & (np.maximum(qa, qb) == 1) & (np.minimum(qa, qb) > 0)
            va = np.where(half, qa == 1, qa > 0)
            vb = np.where(half, qb == 1, qb > 0)
            # the point the ray should pass nearest: for a part merged in the other view, the
            # triangulation with the merged region's centroid (its depth is that of the merged
            # parts, bounded; the prediction alone drifts along the ray); else the prediction
            # fused with the prediction by their variances, unless too far from it (a merged
            # region may hold another part too)
            var = f.pxx + cfg.sigma_merged**2
            d2 = ((z - f.x) ** 2).sum(axis=1)
            near = half & (d2 <= np.maximum(9.0 * var, cfg.merged_gate**2))
            w = (f.pxx / var)[:, None]
            anchor = np.where(near[:, None], f.x + w * (z - f.x), f.x)
            zs, dirs = self._single_view(single, va, vb,
                                         cl[use_l] if use_l is not None else cl,
                                         cr[use_r] if use_r is not None else cr, anchor)
            z = np.where(single[:, None], zs, z)
            f.unobserved(dirs, dt)  # the velocity along the ray is not measurable
            sigma = np.where(single, cfg.sigma_single, sigma)
            mask = paired | (single & ~np.isnan(z[:, 0]))
        if f.alive.any():
            mask, paired = self._gate(z, sigma, mask, paired)
        f.update(z, sigma, mask, paired)
        lost = f.expire()

        states = np.where(paired & clean, TRACKED, PREDICTED).astype(np.int8)
        pos = f.x.copy() if cfg.smooth else np.where((states == TRACKED)[:, None], z, f.x)
        conf = np.where(paired, np.minimum(qa, qb) * np.clip(1.2 - r / self._max_res, 0.0, 1.0),
                        np.where(mask, 0.3, 0.1))
        if lost.any():
            states[lost] = LOST
            pos[lost] = np.nan
            conf[lost] = 0.0
        # follow the heading from feet tracked cleanly, with labels judged plausible
        if checkable[1] and states[3] == TRACKED and states[4] == TRACKED and \
                not any(sw[1] in FEET for sw in swaps) and self._plaus[1, 0] < cfg.plausible:
            self.body.observe(pos[3], pos[4], dt)
        body = BodyPoints(index=left.index, timestamp=t, positions=pos, states=states,
                          residuals=np.where(paired, r, np.nan))
        raw = np.where(mask[:, None], z, np.nan)
        return StereoResult(body=body, raw=raw, confidence=conf, swaps=tuple(swaps),
                            relabelled=tuple(relabelled), events=events)

    def _gate(self, z, sigma, mask, paired):
        """Innovation gating: a measurement far outside its prediction's uncertainty (a 2D
        tracker's wrong region, which the residual cannot see along an epipolar line) is
        not fused; if it persists for ``gate_frames`` frames the track restarts there."""
        cfg = self.config
        f = self.filter
        d2 = ((z - f.x) ** 2).sum(axis=1)
        limit = np.maximum(cfg.gate_sigmas**2 * (f.pxx + sigma * sigma), cfg.gate_min**2)
        out = mask & f.alive & (d2 > limit)
        if not out.any():
            self._outliers[:] = 0
            return mask, paired
        self._outliers = np.where(out, self._outliers + 1, 0)
        restart = out & (self._outliers >= cfg.gate_frames)
        if restart.any():
            f.alive[restart] = False  # update() starts these tracks at the measurement
            self._outliers[restart] = 0
        reject = out & ~restart
        return mask & ~reject, paired & ~reject

    def _classify(self, qa, qb, r, clean, doubt):
        """Which parts are measured by their pair, with what std, and which fall back to a
        single view (see the module doc, step 4)."""
        cfg = self.config
        f = self.filter
        both = (qa > 0) & (qb > 0)
        limit = np.where(clean, self._max_res, self._merged_res)
        paired = both & (r <= limit)
        lo = np.minimum(qa, qb)
        sigma = np.where(clean, cfg.sigma_tracked,
                         np.where(lo >= 0.5, cfg.sigma_merged, cfg.sigma_predicted2d))
        # a part clean in one view and merged/predicted in the other: the clean view's ray
        # through the prediction (the merged centroid would pull it off the part)
        half = ~clean & (np.maximum(qa, qb) == 1) & (lo > 0)
        paired &= ~(half & f.alive)
        if doubt is not None:
            paired &= ~(doubt & f.alive)
        single = ~paired & ((qa > 0) | (qb > 0)) & f.alive
        if doubt is not None:
            single &= ~doubt
        return paired, sigma, single

    # --- label checks ----------------------------------------------------------------
    def scores(self, X: np.ndarray, res: np.ndarray, head: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Scores (2 groups, 4 candidates) of the labellings of the hands and the feet.

        Returns (total, residual term, continuity term, implausibility), each (2, 4); the
        pair residuals of each candidate are ``res[_CAND_ROWS]``.
        """
        cfg = self.config
        f = self.filter
        pts = X[_CAND_ROWS]  # (2, 4, 2, 3)
        rr = res[_CAND_ROWS]  # (2, 4, 2)
        rs = np.minimum((rr * (1.0 / self._sigma_px)) ** 2, cfg.residual_cap).sum(-1)
        rs = np.where(rs == rs, rs, 2 * cfg.residual_cap)  # NaN: a pair not triangulated
        pred = f.x[_GROUP_PARTS]  # (2, 2, 3)
        var = f.pxx[_GROUP_PARTS] + cfg.sigma_tracked**2  # (2, 2)
        d2 = ((pts - pred[:, None]) ** 2).sum(-1) / var[:, None]  # (2, 4, 2)
        alive = f.alive[_GROUP_PARTS][:, None]  # (2, 1, 2)
        cont = np.where(alive & (d2 == d2), np.minimum(d2, cfg.continuity_cap), 0.0).sum(-1)
        plaus = self.body.cost_groups(head, X)
        self._plaus = plaus
        # prior: a view whose 2D tracker had no trouble with the group lately is less likely
        # to be the one that swapped it
        calm = np.minimum(self._calm, cfg.calm_frames) * (cfg.calm_penalty / cfg.calm_frames)
        prior = np.stack([np.zeros(2), calm[:, 0], calm[:, 1], calm.sum(axis=1)], axis=1)
        return rs + cont + plaus + prior, rs, cont, plaus

    def _check(self, X, res, head, checkable) -> list[tuple[int, bool]]:
        """Per group: the labelling to adopt now (index into CANDIDATES) and whether it is
        a relabelling by the second recovery system (the 3D tracks must then follow)."""
        cfg = self.config
        score, rs, _, plaus = self.scores(X, res, head)
        # Sequential evidence (CUSUM) for each alternative: one frame with an overwhelming
        # advantage, or a steady advantage over a few frames, adopts it.
        acc = np.maximum(0.0, self._evidence + (score[:, :1] - score) - cfg.evidence_drift)
        acc[:, 0] = 0.0
        acc[~checkable] = 0.0
        self._evidence = acc
        best = acc.argmax(axis=1)
        out = [(0, False), (0, False)]
        for gi in (0, 1):
            if not checkable[gi]:
                self._persist[gi] = [0, 0]
                continue
            if acc[gi, best[gi]] > cfg.swap_evidence:
                acc[gi] = 0.0
                self._persist[gi] = [0, 0]
                out[gi] = (int(best[gi]), False)
                continue
            # Second system: the current labelling is implausible, another one plausible, for
            # persist_frames frames in a row. The 3D tracks are assumed to have followed the
            # wrong labels, so continuity has no say: exchanging the labels in both views
            # keeps the same points and is preferred; swapping one view (other points) needs
            # residuals at least as good as the current pairs'.
            if plaus[gi, 0] <= cfg.implausible:
                self._persist[gi] = [0, 0]
                continue
            rr = res[_CAND_ROWS[gi]]  # (4, 2)
            good = (rr <= self._max_res).all(axis=1) & (plaus[gi] < cfg.plausible)
            good[1:3] &= rs[gi, 1:3] <= rs[gi, 0] + 1.0
            good[0] = False
            if not good.any():
                self._persist[gi] = [0, 0]
                continue
            alt = 3 if good[3] else int(1 + np.argmin(plaus[gi, 1:3] + rs[gi, 1:3]
                                                      + np.where(good[1:3], 0.0, np.inf)))
            prev, count = self._persist[gi]
            count = count + 1 if prev == alt else 1
            if count >= cfg.persist_frames:
                self._persist[gi] = [0, 0]
                acc[gi] = 0.0
                out[gi] = (alt, True)
            else:
                self._persist[gi] = [alt, count]
        return out

    def _single_view(self, single, va, vb, cl, cr, anchor) -> np.ndarray:
        """For parts usable in one view: the point on that view's ray nearest ``anchor``.

        ``va``/``vb``: which views may be used per part. When both may (a pair whose
        residual is over the limit), the view whose ray passes nearer the anchor wins.
        """
        pred = anchor
        out = np.full((N_PARTS, 3), np.nan)
        dirs = np.zeros((N_PARTS, 3))
        best_d = np.full(N_PARTS, np.inf)
        for side, v, uv in ((0, va, cl), (1, vb, cr)):
            m = single & v
            if not m.any():
                continue
            o, d = self.calibration.ray(side, np.where(m[:, None], uv, 0.0))
            s = np.sum((pred - o) * d, axis=1)
            p = o + s[:, None] * d
            dist = np.linalg.norm(p - pred, axis=1)
            take = m & np.isfinite(dist) & (dist < best_d)
            out[take] = p[take]
            dirs[take] = d[take]
            best_d[take] = dist[take]
        return out, dirs
