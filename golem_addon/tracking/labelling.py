"""Labelling, prediction and occlusion matching (paper section 3 step 2.2-2.3, section 3.1).

Pure. The colour-class regions of a frame (``segment.ClassRegions``) are assigned to the
five parts: skin regions to head, l_hand, r_hand; shoe regions to l_foot, r_foot.

**Prediction.** Each part keeps a constant-velocity (alpha-beta) filter over its last
frames: position, velocity (px/frame) and its typical unmerged area. A measured part
reports its region's own centroid (full-resolution pixels); the filter gives the velocity
and the next prediction.

**Assignment.** Per class, parts are assigned to regions (a part to one region or to none;
several parts to one region = a merge) by minimising a cost that sums, per part, the
distance of its predicted position to its region (normalised by its uncertainty, which
grows with speed and with frames unseen) and, per region, how well the region's area fits
the expected areas of its parts (a merged region must be about as large as its parts
together), with penalties for merges, missing parts and unexplained regions. With at most
three parts and the few largest regions this is solved exactly by enumeration, vectorised.
The common unambiguous frame (every region explained by the nearest tracked parts, with
plausible areas) takes a fast path. Lost parts (no usable history) are recovered from
unexplained regions with the paper's cues: heuristics about relative positions (the head is
the top skin region, the performer's left hand and foot are on its left, i.e. on the
image's right while the performer faces the cameras), areas, and the contour's hot spots
(large clusters of remaining pixels near a hot spot are preferred); two feet recovered at
once (no track says which is which) take the regions in their facing order.

**Merges and occlusions (section 3.1).** When parts share a region (hand over face, hands
together) both are kept, marked with one ``merged`` group id and state PREDICTED, and
followed inside the merged region by a size-aware hard EM (each part a blob of its own
typical size, started from its prediction). A part whose lobe is resolved (apart from the
others, and the region large enough to show it) is corrected towards it; a hidden one keeps
moving as predicted (hands crossing keep their velocity), kept inside the region (a hidden
foot within its own half-size of it: it overlaps the one in front, and is not dragged along
by it). Same-size
twins (the hands, the feet) take the lobes in the order closest to their predictions, a
prediction farther from a lobe than the two lobes are apart counting as that far (a twin
that moved while hidden is far from both: its stale prediction does not outvote the
other's). When
the region splits again, parts are matched to the new regions by the same cost: position
(current and predicted), velocity (through the prediction) and area statistics; a hand
coming out from behind something (unseen last frame) may take a region smaller than its
usual area at no area cost (it shows only some of itself).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .colour import SHOES, SKIN, PerformerModel
from .segment import ClassRegions, Segmentation
from .types import HEAD, L_FOOT, L_HAND, N_PARTS, R_FOOT, R_HAND, PartState

GROUPS: tuple[tuple[int, tuple[int, ...]], ...] = (
    (SKIN, (HEAD, L_HAND, R_HAND)), (SHOES, (L_FOOT, R_FOOT)))
TWIN = {L_HAND: R_HAND, R_HAND: L_HAND, L_FOOT: R_FOOT, R_FOOT: L_FOOT}
LEFT_PARTS = (L_HAND, L_FOOT)
TRACKED, PREDICTED, LOST = (int(PartState.TRACKED), int(PartState.PREDICTED),
                            int(PartState.LOST))
NAN = float("nan")


@dataclass(frozen=True)
class LabelConfig:
    """Costs and filter gains of the labelling (positions in units of the uncertainty)."""

    velocity_gain: float = 0.5  # beta of the alpha-beta filter
    merged_gain: float = 0.8  # how much a resolved in-merge lobe corrects the prediction
    merged_velocity_gain: float = 0.4
    velocity_damping: float = 0.95  # per frame while a part is unseen (not in a merge)
    merged_damping: float = 0.5  # per frame while hidden in a merge (hands stop there)
    feet_merged_damping: float = 0.95  # a foot hidden behind the other keeps walking
    max_predict_frames: int = 12  # then the part is lost
    sigma: float = 0.025  # base position uncertainty, x silhouette height
    min_sigma: float = 1.5  # px
    speed_sigma: float = 0.6  # extra uncertainty per px/frame of speed
    merged_sigma: float = 0.5  # extra uncertainty (x base) per frame spent in a merge
    head_merged_gain: float = 0.1  # the head moves little: its in-merge lobe counts less
    front_weight: float = 4.0  # a part seen whole lately is the one in front of a full overlap
    speed_match: float = 2.0  # px/frame: a full overlap moves with the part in front
    floor_cost: float = 1.0  # ... and for feet it is the lower one in the image
    gate: float = 3.0  # fast path: a region within this many sigmas of its part
    miss_cost: float = 8.0  # a tracked part left without a region
    lost_miss_cost: float = 5.0  # a lost part left lost
    recover_cost: float = 3.0  # a lost part taking a region
    side_cost: float = 4.0  # ... on the wrong side of its twin (or of the body axis)
    hand_side_cost: float = 2.0  # tracked hands taking regions in crossed order
    hand_side_rate: float = 1.0  # ... plus this per frame both were in a merge, after
    hand_side_delay: int = 6  # ... this many frames (a quick crossing keeps its tracks)
    hand_side_max: float = 10.0
    hot_spot_bonus: float = 1.5  # ... near one of the contour's hot spots
    head_top_cost: float = 8.0  # the head recovered far below the silhouette's top
    extra_cost: float = 12.0  # a sizeable region explained by no part
    merge_cost: float = 3.0  # per extra part in one region
    overlap_cost: float = 12.0  # a merge whose area says one part hides the other entirely
    coast_merge_cost: float = 8.0  # a part unseen last frame joining a merge
    area_sigma: float = 0.5  # log area ratio at one unit of cost
    area_cap: float = 8.0
    area_rate: float = 0.15  # EMA rate of the typical area
    max_regions_extra: int = 2  # regions considered per class: parts + this many
    # A part shows a lobe of its own in a merge when the region is larger than the others
    # by this fraction of its area (a foot hidden behind the other shows slivers: stricter).
    hands_show: float = 0.4
    feet_show: float = 0.6
    em_iterations: int = 4
    em_max_points: int = 600


@dataclass(slots=True)
class PartsEstimate:
    """Per-part results of one frame (``PARTS`` order), as ``ViewObservation`` wants them."""

    centroids: np.ndarray
    areas: np.ndarray
    bboxes: np.ndarray
    velocities: np.ndarray
    states: np.ndarray
    confidence: np.ndarray
    merged: np.ndarray


_COMBOS: dict[tuple[int, int], tuple] = {}


def _combos(p: int, r: int):
    """All assignments of p parts to r regions or none (index r), with derived tables."""
    key = (p, r)
    if key not in _COMBOS:
        combos = np.array(list(itertools.product(range(r + 1), repeat=p)), np.intp)
        onehot = combos[:, :, None] == np.arange(r)[None, None, :]  # (M, P, R)
        count = onehot.sum(1)  # (M, R)
        padded = np.concatenate([count, np.zeros((len(combos), 1), count.dtype)], 1)
        hosts = np.where(combos < r, np.take_along_axis(padded, combos, 1), 0)
        _COMBOS[key] = (combos, onehot, count, hosts)
    return _COMBOS[key]


class Labeller:
    """Per-camera part tracks: prediction, assignment, merges, recovery.

    The per-part state is kept in small Python lists (five parts: plain floats are much
    cheaper than numpy scalars); numpy is used where arrays are large (EM on a merged
    region's pixels) or many (the enumeration of assignments).
    """

    def __init__(self, performer: PerformerModel, config: LabelConfig | None = None):
        self.config = config or LabelConfig()
        ref = performer.reference
        self.ref_height = max(1.0, float(ref.height))
        areas = [float(a) for a in ref.areas]
        good = [a for a in areas if a > 0]
        fallback = sum(good) / len(good) if good else 50.0
        self.ref_areas = [a if a > 0 else fallback for a in areas]
        self.size = performer.size
        self.reset()

    def reset(self) -> None:
        self.pos = [[NAN, NAN] for _ in range(N_PARTS)]
        self.vel = [[0.0, 0.0] for _ in range(N_PARTS)]
        self.alive = [False] * N_PARTS
        self.miss = [0] * N_PARTS
        self.merged_frames = [0] * N_PARTS  # consecutive unresolved frames inside a merge
        self.merge_age = [0] * N_PARTS  # consecutive frames inside a merge
        self.front = [1.0] * N_PARTS  # how visible the part was lately (share / expected)
        self.extent = [None] * N_PARTS  # typical half width, half height of its region (px)
        self.merge_seen: dict[tuple, tuple] = {}  # parts -> (frame, centroid) of their merge
        self.area = [0.0] * N_PARTS
        self.facing = 1.0  # +1: the performer faces the cameras (own left on image right)
        self.last_index: int | None = None

    # --- one frame ----------------------------------------------------------------------------
    def update(self, seg: Segmentation, hot_spots: np.ndarray, index: int) -> PartsEstimate:
        cfg = self.config
        dt = 1.0 if self.last_index is None else float(min(10, max(1, index - self.last_index)))
        self.last_index = index
        res = _Result()
        if not seg.found:
            self._coast(range(N_PARTS), dt, res)
            return res.arrays(self.vel)
        h_sil = max(4.0, float(seg.bbox[3] - seg.bbox[1] + 1))
        k_area = (h_sil / self.ref_height) ** 2
        alive = self.alive
        expected = [self.area[p] if alive[p] and self.area[p] > 0 else self.ref_areas[p] * k_area
                    for p in range(N_PARTS)]
        pred = [[x + vx * dt, y + vy * dt] for (x, y), (vx, vy) in zip(self.pos, self.vel,
                                                                     strict=True)]
        base = max(cfg.min_sigma, cfg.sigma * h_sil)
        sigma = [base * (1 + self.miss[p] + cfg.merged_sigma * self.merged_frames[p])
                 + cfg.speed_sigma * dt * math.hypot(*self.vel[p]) for p in range(N_PARTS)]
        group_id = 0
        for code, parts in GROUPS:
            regions = seg.regions.get(code)
            if regions is None or len(regions) == 0:
                self._coast(parts, dt, res)
                continue
            n_max = len(parts) + cfg.max_regions_extra
            if len(regions) > n_max:
                order = sorted(range(len(regions)), key=lambda k: -regions.areas[k])[:n_max]
            else:
                order = list(range(len(regions)))
            areas = [regions.areas[k] for k in order]
            cents = [regions.centroids[k] for k in order]
            boxes = [regions.bboxes[k] for k in order]
            assign = self._fast(parts, areas, cents, boxes, pred, sigma, expected)
            if assign is None:
                assign = self._enumerate(parts, areas, cents, boxes, pred, sigma, expected,
                                         seg, hot_spots, h_sil)
            group_id = self._apply(parts, regions, order, assign, areas, cents, boxes, pred,
                                   sigma, expected, dt, res, group_id)
        self._update_facing(res, h_sil)
        return res.arrays(self.vel)

    # --- assignment ---------------------------------------------------------------------------
    def _fast(self, parts, areas, cents, boxes, pred, sigma, expected) -> list[int] | None:
        """The unambiguous case, in plain Python; None sends the frame to ``_enumerate``.

        Every tracked part takes the region it is in or nearest to (within ``gate``
        sigmas); every sizeable region must be so explained, with plausible areas; lost
        parts stay lost (no region is left for them).
        """
        gate2 = self.config.gate ** 2
        assign = []
        hosted: dict[int, list[int]] = {}
        for p in parts:
            if not self.alive[p]:
                assign.append(-1)
                continue
            px, py = pred[p]
            s2 = sigma[p] * sigma[p]
            best, key = -1, None
            for j, (x0, y0, x1, y1) in enumerate(boxes):
                dx = max(x0 - px, 0.0, px - x1)
                dy = max(y0 - py, 0.0, py - y1)
                cx, cy = cents[j]
                k = (dx * dx + dy * dy, (cx - px) ** 2 + (cy - py) ** 2)
                if key is None or k < key:
                    best, key = j, k
            if key[0] > gate2 * s2:
                return None
            assign.append(best)
            hosted.setdefault(best, []).append(p)
        if (L_HAND in parts and self.merge_age[L_HAND] and self.merge_age[R_HAND]
                and assign[parts.index(L_HAND)] >= 0 and assign[parts.index(R_HAND)] >= 0
                and assign[parts.index(L_HAND)] != assign[parts.index(R_HAND)]):
            dx = cents[assign[parts.index(L_HAND)]][0] - cents[assign[parts.index(R_HAND)]][0]
            if dx * self.facing < 0:  # hands out of a merge in crossed order: weigh it
                return None
        smallest = min(expected[p] for p in parts)
        for j, area in enumerate(areas):
            ps = hosted.get(j)
            if not ps:
                if area > 0.3 * smallest:
                    return None
                continue
            if len(ps) == 1:
                p = ps[0]
                cx, cy = cents[j]
                px, py = pred[p]
                ratio = area / expected[p]
                if ((cx - px) ** 2 + (cy - py) ** 2 > gate2 * sigma[p] ** 2
                        or not 0.5 < ratio < 2.0):
                    return None
            else:  # a merge that shows every part (a full overlap is for _enumerate)
                ex = sorted(expected[p] for p in ps)
                if not ex[-1] + 0.4 * ex[0] < area < 1.5 * sum(ex):
                    return None
        return assign

    def _enumerate(self, parts, areas, cents, boxes, pred, sigma, expected, seg, hot_spots,
                   h_sil) -> list[int]:
        """Exact minimum-cost assignment over all combinations (vectorised)."""
        cfg = self.config
        P, R = len(parts), len(areas)
        parts_l = list(parts)
        alive = np.array([self.alive[p] for p in parts_l])
        p_hat = np.array([pred[p] if self.alive[p] else (0.0, 0.0) for p in parts_l])
        sig = np.array([sigma[p] for p in parts_l])
        exp_a = np.array([expected[p] for p in parts_l])
        a_reg = np.asarray(areas)
        cent = np.asarray(cents)
        bbox = np.asarray(boxes)
        inv = 1.0 / (sig[:, None] ** 2)
        d2 = ((cent[None, :, :] - p_hat[:, None, :]) ** 2).sum(2) * inv
        qx = np.minimum(np.maximum(p_hat[:, None, 0], bbox[None, :, 0]), bbox[None, :, 2])
        qy = np.minimum(np.maximum(p_hat[:, None, 1], bbox[None, :, 1]), bbox[None, :, 3])
        e2 = ((qx - p_hat[:, None, 0]) ** 2 + (qy - p_hat[:, None, 1]) ** 2) * inv
        miss = np.where(alive, cfg.miss_cost, cfg.lost_miss_cost)
        # A part already unseen (hidden by something) does not slip into another's region
        # without evidence: its prediction is vague, so it would fit any region.
        e2 = e2 + cfg.coast_merge_cost * np.array([self.miss[p] > 0 for p in parts_l])[:, None]
        if not alive.all():
            prior = self._recovery_prior(parts_l, cent, bbox, pred, seg, hot_spots, h_sil)
            d2 = np.where(alive[:, None], d2, prior)
            e2 = np.where(alive[:, None], e2, prior + 2.0 * cfg.merge_cost)
        combos, onehot, count, hosts = _combos(P, R)
        cols = np.minimum(combos, R - 1)
        rows = np.arange(P)[None, :]
        pos_cost = np.where(hosts >= 2, e2[rows, cols], d2[rows, cols])
        pos_cost = np.where(combos == R, miss[None, :], pos_cost).sum(1)
        # Area costs per region: one part explains a region of its size; several parts at
        # least the largest of them and at most about their sum.
        w = onehot * exp_a[None, :, None]  # (M, P, R)
        total = w.sum(1)
        biggest = w.max(1)
        a = a_reg[None, :]
        lr1 = np.log(a / np.maximum(total, 1e-9))
        hidden = [p < L_FOOT and self.alive[p] and self.miss[p] > 0 for p in parts_l]
        if any(hidden):
            # A hand coming out from behind something (unseen last frame) shows only some of
            # itself: a region smaller than its usual area is no evidence against it. (Not
            # the feet: a foot behind the other would take the smeared slivers beside it.)
            emerging = (onehot & np.array(hidden)[None, :, None]).any(1)
            lr1 = np.where(emerging & (lr1 < 0), 0.0, lr1)
        lo, hi = 0.6 * biggest, 1.15 * total
        lrm = np.where(a > hi, np.log(a / np.maximum(hi, 1e-9)),
                       np.where(a < lo, np.log(np.maximum(lo, 1e-9) / a), 0.0))
        area1 = np.minimum(cfg.area_cap, (lr1 / cfg.area_sigma) ** 2)
        # The smaller the merged region, the more its parts must overlap: a full overlap
        # (one hidden behind the other) is a strong claim, a coasting part explains it too.
        overlap = np.clip((total - a) / np.maximum(total - biggest, 1e-9), 0.0, 1.0)
        overlap = np.clip((overlap - 0.7) / 0.3, 0.0, 1.0)  # only nearly full overlaps
        aream = (np.minimum(cfg.area_cap, (lrm / cfg.area_sigma) ** 2)
                 + cfg.merge_cost * (count - 1) + cfg.overlap_cost * overlap)
        extra = cfg.extra_cost * np.minimum(1.0, a_reg / (0.5 * exp_a.min()))
        area_cost = np.where(count == 0, extra[None, :], np.where(count == 1, area1, aream))
        cost = pos_cost + area_cost.sum(1)
        if L_HAND in parts_l and R_HAND in parts_l and cfg.hand_side_cost:
            # Hands usually stay on their own side (the performer's left hand on the image's
            # right while facing the cameras): a weak prior for ambiguous separations.
            il, ir = parts_l.index(L_HAND), parts_l.index(R_HAND)
            jl, jr = combos[:, il], combos[:, ir]
            both = (jl < R) & (jr < R) & (jl != jr)
            xs = np.append(cent[:, 0], 0.0)
            crossed = both & ((xs[jl] - xs[jr]) * self.facing < 0)
            # The longer the hands were lost in a merge, the less their tracks say, and the
            # more this prior counts.
            unseen = max(0, min(self.merge_age[L_HAND], self.merge_age[R_HAND])
                         - cfg.hand_side_delay)
            weight = min(cfg.hand_side_max, cfg.hand_side_cost + cfg.hand_side_rate * unseen)
            cost = cost + weight * crossed
        if (L_FOOT in parts_l and not self.alive[L_FOOT] and not self.alive[R_FOOT]
                and cfg.side_cost):
            # Both feet recovered at once (the first frame): no track says which is which,
            # only their order (the performer's left foot on the image's right while facing
            # the cameras). Their priors against the body axis cannot tell when both lie on
            # one side of it.
            il, ir = parts_l.index(L_FOOT), parts_l.index(R_FOOT)
            jl, jr = combos[:, il], combos[:, ir]
            xs = np.append(cent[:, 0], 0.0)
            crossed = (jl < R) & (jr < R) & (jl != jr) & ((xs[jl] - xs[jr]) * self.facing < 0)
            cost = cost + cfg.side_cost * crossed
        best = combos[int(np.argmin(cost))]
        return [int(j) if j < R else -1 for j in best]

    def _recovery_prior(self, parts, cent, bbox, pred, seg, hot_spots, h_sil) -> np.ndarray:
        """Costs (P, R) for lost parts to take each region: relative positions, hot spots."""
        cfg = self.config
        P, R = len(parts), len(cent)
        prior = np.full((P, R), cfg.recover_cost)
        if len(hot_spots):
            lo = bbox[:, None, :2] - 0.06 * h_sil
            hi = bbox[:, None, 2:] + 0.06 * h_sil
            near = ((hot_spots[None] >= lo) & (hot_spots[None] <= hi)).all(2).any(1)
            prior -= cfg.hot_spot_bonus * near[None, :]
        top = seg.bbox[1]
        axis = pred[HEAD][0] if self.alive[HEAD] else 0.5 * (seg.bbox[0] + seg.bbox[2])
        for k, p in enumerate(parts):
            if self.alive[p]:
                continue
            if p == HEAD:
                depth = (cent[:, 1] - top) / h_sil
                prior[k] += cfg.head_top_cost * np.clip(depth - 0.12, 0.0, 1.0)
                continue
            twin = TWIN[p]
            sign = self.facing if p in LEFT_PARTS else -self.facing
            ref_x = pred[twin][0] if self.alive[twin] else axis
            if p in (L_HAND, R_HAND) and not self.alive[HEAD]:
                # While the head is missing, a hand is not the top skin region.
                prior[k] += 0.5 * cfg.head_top_cost * (cent[:, 1] < top + 0.1 * h_sil)
            wrong = (cent[:, 0] - ref_x) * sign < 0
            prior[k] += np.where(wrong, cfg.side_cost if self.alive[twin]
                                 else 0.5 * cfg.side_cost, 0.0)
        return prior

    # --- applying the assignment --------------------------------------------------------------
    def _apply(self, parts, regions, order, assign, areas, cents, boxes, pred, sigma,
               expected, dt, res, group_id) -> int:
        cfg = self.config
        hosted: dict[int, list[int]] = {}
        unassigned = []
        for p, j in zip(parts, assign, strict=True):
            if j < 0:
                unassigned.append(p)
            else:
                hosted.setdefault(j, []).append(p)
        g = cfg.velocity_gain
        for j, ps in hosted.items():
            area = areas[j]
            if len(ps) == 1:
                p = ps[0]
                cx, cy = cents[j]
                if self.alive[p]:
                    px, py = pred[p]
                    v = self.vel[p]
                    self.vel[p] = [v[0] + g * (cx - px) / dt, v[1] + g * (cy - py) / dt]
                    if 0.5 * self.area[p] < area < 2.0 * self.area[p]:
                        self.area[p] += cfg.area_rate * (area - self.area[p])
                else:
                    self.vel[p] = [0.0, 0.0]
                    self.area[p] = area
                self.pos[p] = [cx, cy]
                self.alive[p] = True
                self.miss[p] = 0
                self.merged_frames[p] = 0
                self.merge_age[p] = 0
                self.front[p] = 1.0
                bx0, by0, bx1, by1 = boxes[j]
                hw, hh = 0.5 * (bx1 - bx0 + 1), 0.5 * (by1 - by0 + 1)
                e = self.extent[p]
                self.extent[p] = ((hw, hh) if e is None else
                                  (e[0] + 0.2 * (hw - e[0]), e[1] + 0.2 * (hh - e[1])))
                lr = math.log(max(area, 1e-6) / max(expected[p], 1e-6)) / cfg.area_sigma
                res.set(p, cx, cy, area, boxes[j], TRACKED,
                        min(1.0, max(0.5, math.exp(-0.5 * lr * lr))), -1)
            else:
                self._apply_merge(regions, int(order[j]), ps, boxes[j], pred, sigma,
                                  expected, dt, res, group_id)
                group_id += 1
        if unassigned:
            self._coast(unassigned, dt, res)
        return group_id

    def _apply_merge(self, regions, rj, ps, box, pred, sigma, expected, dt, res,
                     group_id) -> None:
        cfg = self.config
        est, share, resolved, lobes = self._split(regions, rj, ps, pred, sigma, expected)
        x0, y0, x1, y1 = box
        for k, p in enumerate(ps):
            ex, ey = est[k]
            if not self.alive[p]:  # recovered straight into a merge
                self.pos[p] = [ex, ey]
                self.vel[p] = [0.0, 0.0]
                self.area[p] = expected[p]
            elif resolved[k]:  # its own lobe: a (weaker) measurement
                px, py = pred[p]
                ix, iy = ex - px, ey - py
                gain = cfg.head_merged_gain if p == HEAD else cfg.merged_gain
                self.pos[p] = [px + gain * ix, py + gain * iy]
                v = self.vel[p]
                gv = (0.0 if p == HEAD else cfg.merged_velocity_gain) / dt
                damp = cfg.velocity_damping if p == HEAD else 1.0
                self.vel[p] = [damp * v[0] + gv * ix, damp * v[1] + gv * iy]
            else:  # hidden in the merge: keep moving, slowing down, inside the region
                v = self.vel[p]
                if p >= L_FOOT:
                    d = cfg.feet_merged_damping ** dt
                elif HEAD in ps and p != HEAD:
                    d = 0.0  # a hand lost in front of the face: hold where it went in
                else:
                    d = cfg.merged_damping ** dt
                px, py = self.pos[p][0] + d * v[0] * dt, self.pos[p][1] + d * v[1] * dt
                # Its centre stays within its own half-size of the region (a foot behind
                # the other overlaps it; it is not dragged along by the one in front).
                ex, ey = self.extent[p] if p >= L_FOOT and self.extent[p] else (0.0, 0.0)
                qx = min(max(px, x0 - ex), x1 + ex)
                qy = min(max(py, y0 - ey), y1 + ey)
                self.vel[p] = [d * v[0] if qx == px else 0.0, d * v[1] if qy == py else 0.0]
                self.pos[p] = [qx, qy]
            self.alive[p] = True
            self.miss[p] = 0
            self.merged_frames[p] = 0 if resolved[k] else self.merged_frames[p] + 1
            self.merge_age[p] += 1
            if lobes:  # how much of each part the region shows (not a guess of the front)
                frac = min(1.2, share[k] / max(expected[p], 1.0))
                self.front[p] += 0.5 * (frac - self.front[p])
            x, y = self.pos[p]
            r = math.sqrt(max(expected[p], 1.0) / math.pi)
            res.set(p, x, y, float(share[k]), (x - r, y - r, x + r, y + r), PREDICTED,
                    0.5 if resolved[k] else 0.3, group_id)

    def _split(self, regions: ClassRegions, rj: int, ps: list[int], pred, sigma, expected):
        """Locate the parts of a merged region: estimates, area shares, resolved, lobes.

        When the region is hardly larger than its largest part, one part hides the others
        (a hand behind the other, a foot behind the other): the part in front is the one
        whose prediction and size best explain the region (and that was visible lately);
        it takes the region's centroid, the hidden ones are unresolved (they keep moving as
        predicted).
        Otherwise a size-aware hard EM splits the region's pixels into the parts' lobes,
        started from the predictions; a lobe is resolved when it is farther than the larger
        radius from every other and holds at least 40% of its part's expected area. Twins
        (the two hands, the two feet) are the same size, so which lobe is whose is decided
        by the predictions (the assignment closest to them).
        """
        cfg = self.config
        area = regions.areas[rj]
        c = regions.centroids[rj]
        a = np.maximum([expected[p] for p in ps], 1.0)
        key = tuple(ps)
        before = self.merge_seen.get(key)
        self.merge_seen[key] = (self.last_index, np.asarray(c, float))
        order = np.argsort(-a)
        show = cfg.feet_show if ps[0] >= L_FOOT else cfg.hands_show
        if area < a[order[0]] + show * a[order[1:]].min():
            mu = np.array([pred[p] if self.alive[p] else c for p in ps], float)

            # The region moves with the part in front (what it shows is that part).
            last = before
            moved = (np.asarray(c) - last[1]) if last and last[0] == self.last_index - 1 \
                else None

            def unlikely(k: int) -> float:  # the region is part k alone
                d2 = ((mu[k] - c) ** 2).sum() / sigma[ps[k]] ** 2
                cost = (d2 + (math.log(area / a[k]) / cfg.area_sigma) ** 2
                        - cfg.front_weight * self.front[ps[k]])
                if moved is not None:
                    cost += ((moved - self.vel[ps[k]]) ** 2).sum() / cfg.speed_match ** 2
                if ps[0] >= L_FOOT and mu[k, 1] < mu[1 - k, 1] - 1.0:
                    # Feet stand on the floor: the one nearer the camera is lower.
                    cost += cfg.floor_cost
                return cost

            front = min(range(len(ps)), key=unlikely)
            mu[front] = c
            share = np.zeros(len(ps))
            share[front] = area
            resolved = [k == front for k in range(len(ps))]
            return mu.tolist(), share, resolved, False
        pts = regions.pixels(rj)
        if len(pts) > cfg.em_max_points:
            pts = pts[:: int(math.ceil(len(pts) / cfg.em_max_points))]
        unit = area / max(len(pts), 1)
        x0, y0, x1, y1 = regions.bboxes[rj]
        p_hat = np.array([pred[p] if self.alive[p] else c for p in ps], float)
        mu = np.stack([np.clip(p_hat[:, 0], x0, x1), np.clip(p_hat[:, 1], y0, y1)], 1)
        if len(ps) == 2 and ps[0] >= L_FOOT and len(pts) >= 4:
            # The feet: find the region's two lobes by themselves (started at the two ends of
            # its long axis), then give them their owners from the predictions: a swinging
            # foot is far from its prediction, its lobe is not.
            m = pts.mean(0)
            cov = np.cov((pts - m).T)
            w, v = np.linalg.eigh(cov)
            e = v[:, 1] * math.sqrt(max(w[1], 1e-6))
            mu = np.stack([m - e, m + e])
        # With the head in the merge, the pixels inside its expected footprint (its usual
        # ellipse around its prediction) are the head's: a hand's lobe there says nothing.
        head_k = ps.index(HEAD) if HEAD in ps else -1
        free = np.ones(len(pts), bool)
        if head_k >= 0 and self.extent[HEAD] is not None and self.alive[HEAD]:
            ex, ey = self.extent[HEAD]
            d = (pts - p_hat[head_k]) / (ex, ey)
            free = (d * d).sum(1) > 1.0
        var = a / (4.0 * np.pi)
        bias = np.log(var) - np.log(a / a.sum())
        lab = np.zeros(len(pts), np.intp)
        cost_bias = bias.copy()
        if head_k >= 0 and not free.all():
            cost_bias[head_k] = np.inf  # outside the footprint: the hands' pixels
        for _ in range(cfg.em_iterations):
            d2 = ((pts[:, None, :] - mu[None]) ** 2).sum(2)
            lab = np.argmin(d2 / (2.0 * var) + cost_bias, axis=1)
            if head_k >= 0 and not free.all():
                lab[~free] = head_k
            for k in range(len(ps)):
                sel = lab == k
                if sel.any():
                    mu[k] = pts[sel].mean(0)
        share = np.bincount(lab, minlength=len(ps)) * unit
        # Lobes farther apart than the parts' own half-size along the line between them
        # (their usual box when known: a foot is long; else the radius of their area).
        half = np.array([self.extent[p] if self.extent[p] is not None else
                         (math.sqrt(a[k] / math.pi),) * 2 for k, p in enumerate(ps)])
        diff = mu[:, None] - mu[None]
        sep = np.linalg.norm(diff, axis=2)
        np.fill_diagonal(sep, np.inf)
        u = np.abs(diff) / np.where(np.isfinite(sep), np.maximum(sep, 1e-9), 1.0)[..., None]
        reach = (u * half[:, None, :]).sum(2)  # part i's half-size towards part j
        need = 0.9 * np.maximum(reach, reach.T)
        resolved = ((sep > need).all(1) & (share >= show * a)).tolist()
        for p in (L_HAND, L_FOOT):
            if p in ps and TWIN[p] in ps:
                i, j = ps.index(p), ps.index(TWIN[p])
                if resolved[i] or resolved[j]:
                    self._order_twins(p, i, j, mu, share, resolved, p_hat, sigma)
        if ps[0] >= L_FOOT and a.sum() - area > 0.3 * a.min():
            # Feet overlapping a lot: the upper one (farther from the camera) is behind, what
            # shows of it is a sliver; it keeps its prediction. (After the lobes have their
            # owners: lobe k is part k's.)
            up = int(np.argmin(p_hat[:, 1]))
            if abs(p_hat[0, 1] - p_hat[1, 1]) > 1.0:
                resolved[up] = False
        return mu.tolist(), share, resolved, True

    def _order_twins(self, p, i, j, mu, share, resolved, p_hat, sigma) -> None:
        """Which twin owns which lobe (in place): closest to the predictions, and for the
        hands their own-side prior once both have been hidden a while. A lobe that is not
        resolved stands for its prediction."""
        cfg = self.config
        si, sj = sigma[p] ** 2, sigma[TWIN[p]] ** 2

        # A prediction farther from a lobe than the two lobes are apart says nothing more
        # about which is its own: a twin that moved while hidden behind the other (a foot
        # swinging behind the planted one, a hand behind the other) is far from both, its
        # prediction stale; then the other twin decides.
        cap = float(((mu[i] - mu[j]) ** 2).sum())

        def cost(a: int, b: int) -> float:  # twin p takes lobe a, its twin lobe b
            c = 0.0
            if resolved[a]:
                c += min(cap, float(((mu[a] - p_hat[i]) ** 2).sum())) / si
            if resolved[b]:
                c += min(cap, float(((mu[b] - p_hat[j]) ** 2).sum())) / sj
            if p == L_HAND:  # the own-side prior, as strong as the tracks are stale
                xa = mu[a, 0] if resolved[a] else p_hat[i, 0]
                xb = mu[b, 0] if resolved[b] else p_hat[j, 0]
                c += stale * ((xa - xb) * self.facing < 0)
            return c

        stale = min(cfg.hand_side_max, cfg.hand_side_rate * max(0, min(
            self.merge_age[L_HAND], self.merge_age[R_HAND]) - cfg.hand_side_delay))

        if cost(j, i) < cost(i, j):
            mu[[i, j]] = mu[[j, i]]
            share[[i, j]] = share[[j, i]]
            resolved[i], resolved[j] = resolved[j], resolved[i]

    def _coast(self, parts, dt, res) -> None:
        """Parts without a region: predicted for a while, then lost."""
        cfg = self.config
        w, h = self.size
        damp = cfg.velocity_damping ** dt
        for p in parts:
            if not self.alive[p]:
                continue
            self.miss[p] += 1
            (x, y), (vx, vy) = self.pos[p], self.vel[p]
            x, y = x + vx * dt, y + vy * dt
            if (self.miss[p] > cfg.max_predict_frames
                    or not (-0.1 * w < x < 1.1 * w and -0.1 * h < y < 1.1 * h)):
                self.alive[p] = False
                self.pos[p] = [NAN, NAN]
                self.vel[p] = [0.0, 0.0]
                continue
            self.pos[p] = [x, y]
            self.vel[p] = [vx * damp, vy * damp]
            r = math.sqrt(max(self.area[p], 1.0) / math.pi)
            res.set(p, x, y, 0.0, (x - r, y - r, x + r, y + r), PREDICTED,
                    0.3 * (1.0 - self.miss[p] / (cfg.max_predict_frames + 1)), -1)

    def _update_facing(self, res: _Result, h_sil: float) -> None:
        """Which way the performer faces, from the image order of left and right parts."""
        votes = []
        for lp, rp in ((L_HAND, R_HAND), (L_FOOT, R_FOOT)):
            if res.states[lp] == TRACKED and res.states[rp] == TRACKED:
                dx = res.xy[lp][0] - res.xy[rp][0]
                if abs(dx) > 0.05 * h_sil:
                    votes.append(1.0 if dx > 0 else -1.0)
        if len(votes) == 2 and votes[0] == votes[1]:
            self.facing = votes[0]


class _Result:
    """Per-part outputs collected as Python values, turned into arrays once."""

    __slots__ = ("xy", "areas", "boxes", "states", "conf", "merged")

    def __init__(self):
        self.xy = [(NAN, NAN)] * N_PARTS
        self.areas = [0.0] * N_PARTS
        self.boxes = [(NAN, NAN, NAN, NAN)] * N_PARTS
        self.states = [LOST] * N_PARTS
        self.conf = [0.0] * N_PARTS
        self.merged = [-1] * N_PARTS

    def set(self, p, x, y, area, box, state, conf, merged) -> None:
        self.xy[p] = (x, y)
        self.areas[p] = area
        self.boxes[p] = tuple(box)
        self.states[p] = state
        self.conf[p] = conf
        self.merged[p] = merged

    def arrays(self, vel) -> PartsEstimate:
        return PartsEstimate(
            np.array(self.xy, float), np.array(self.areas, float), np.array(self.boxes, float),
            np.array(vel, float), np.array(self.states, np.int8), np.array(self.conf, float),
            np.array(self.merged, np.int8))
