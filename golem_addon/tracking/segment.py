"""Multi-resolution segmentation of the performer (paper section 3, step 1). Pure.

The paper scans the 160x120 image recursively: a 7x5 search until the performer is found,
then region growing from a single foreground point at a resolution chosen per colour class,
stopping where pixels match the learned background. This module keeps the economy with
array operations instead of the recursion, and reads only a small fraction of the pixels:

1. **Search** (performer not found): the foreground test of eqs. (1)-(2) on a 7x5 grid of
   pixels, then 14x10 and 28x20 if nothing was hit (735 pixels in all).
2. **Silhouette** on a coarse grid of one pixel per ``step x step`` block
   (``cv2.resize(..., INTER_NEAREST_EXACT)`` reads just those pixels), restricted to a
   region of interest around the previous silhouette. Growing from a seed until background
   is met gives the connected component of the foreground that holds the seed, so the
   silhouette is the largest foreground component (``connectedComponentsWithStats``) plus
   the sizeable ones beside it; specks of noise are dropped (the topological clean-up). If
   the silhouette touches the region's border the full grid is scanned again.
3. **Colour classes**: the coarse silhouette samples are classified with the performer's
   look-up table (eqs. (3)-(4)). The blocks holding skin or shoe samples (or, for skin,
   samples nearly skin: ``PerformerModel.near_lut``, since JPEG smears a small hand's
   chroma and the one sampled pixel may miss the few that keep it), and their
   neighbours, are gathered at the class's own resolution (``refine_steps``: 1 = every
   pixel) straight from a ``(H/s, s, W/s, s, 3)`` strided view of the frame, converted to
   YUV, tested against the background and classified; per-block pixel counts and sums give
   full-resolution areas and centroids without building a full-resolution mask. Regions are
   the 8-connected components of the class pixels; the shoes' are 4-connected, so that two
   feet side by side do not merge through one diagonal pixel (lossy video smears the gap
   between them into the shoes' colour); a frame's single shoe region is also cut where it
   is only a strip one or two pixels thick (``SegmentConfig.shoe_open_area``).

``step`` defaults to ``round(width / 160)``: 1 at 160x120 (every pixel of the region of
interest, as the paper), 4 at 640x480 (a 160x120 grid). ``Segmentation.pixels_read`` counts
every raw pixel read, for the paper's figure 5 (fraction of the image analysed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from time import perf_counter

import cv2
import numpy as np

from .background import (
    BackgroundModel,
    ForegroundConfig,
    ForegroundThresholds,
    foreground_chroma,
    foreground_yuv,
)
from .colour import _LUT_SHIFT, CLASS_CODE, INTEREST, LUT_BITS, NEAR, SHOES, PerformerModel
from .types import L_FOOT, R_FOOT

_EMPTY2 = np.zeros((0, 2), np.float32)


@dataclass(frozen=True)
class SegmentConfig:
    """Resolution and region-of-interest settings of the segmentation."""

    step: int | None = None  # coarse grid step in pixels; None: round(width / 160)
    search_grid: tuple[int, int] = (7, 5)  # the paper's very low resolution search
    search_levels: int = 3  # 7x5, then 14x10, then 28x20
    refine_steps: tuple[int, ...] = (1, 1)  # per class in INTEREST (skin, shoes)
    min_silhouette: float = 0.002  # smallest performer, fraction of the image area
    min_region: float = 3e-5  # smallest colour region, fraction of the image area
    min_region_px: int = 2
    roi_margin: float = 0.15  # region of interest around the silhouette, x its height
    roi_margin_cells: int = 3
    # Two feet side by side in one shoe region: lossy video smears the gap between them into
    # a strip of shoe colour one or two pixels thick. When the shoes are at least
    # ``shoe_open_area`` px at their resolution and a frame has a single shoe region, it is
    # opened with a 3x3 cross; if that cuts it into pieces of at least ``shoe_piece`` of its
    # area each, the pieces are the regions (the strip is dropped).
    shoe_open_area: float = 40.0
    # A block is refined when its sample's colour is near a class of interest (its score
    # below this, per class in INTEREST; 1: only when the class accepts it): JPEG smears a
    # small hand's chroma, and the one pixel sampled per block may miss the few that keep
    # the skin's. (The shoes' class is wide already: more would gather the smeared floor.)
    near_relax: tuple[float, ...] = (3.0, 1.0)
    shoe_piece: float = 0.2
    foreground: ForegroundConfig = field(default_factory=ForegroundConfig)


@dataclass(slots=True)
class ClassRegions:
    """The regions of one colour class: 8-connected components of its pixels.

    ``label_image`` holds the components at the class's resolution over a window of the
    image: pixel ``(x, y)`` of it is image pixel ``origin + scale * (x, y)``; region ``k``
    is label ``labels[k]`` there (for splitting merged regions). The per-region values are
    short Python lists (a handful of regions; the labelling reads them as plain floats).
    """

    code: int
    areas: list[float]  # px, full-resolution units
    centroids: list[tuple[float, float]]  # px
    bboxes: list[tuple[float, float, float, float]]  # x0, y0, x1, y1 px
    label_image: np.ndarray | None = None
    labels: list[int] = field(default_factory=list)  # label of each region in label_image
    origin: tuple[float, float] = (0.0, 0.0)
    scale: int = 1

    @classmethod
    def empty(cls, code: int) -> ClassRegions:
        return cls(code, [], [], [])

    def __len__(self) -> int:
        return len(self.areas)

    def pixels(self, k: int) -> np.ndarray:
        """(n, 2) image coordinates of region k's pixels (at the class's resolution)."""
        ys, xs = np.nonzero(self.label_image == self.labels[k])
        return np.stack([self.origin[0] + self.scale * xs,
                         self.origin[1] + self.scale * ys], 1).astype(np.float64)


@dataclass(slots=True)
class Segmentation:
    """What one frame's segmentation found. Coordinates are full-resolution pixels."""

    found: bool
    step: int
    size: tuple[int, int]
    pixels_read: int = 0
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)  # cell rows r0:r1, cols c0:c1
    silhouette: np.ndarray | None = None  # (r1-r0, c1-c0) uint8 coarse mask inside roi
    bbox: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))  # silhouette px
    contours: list = field(default_factory=list)  # [(N, 2) int32 cell coordinates (roi)]
    regions: dict = field(default_factory=dict)  # class code -> ClassRegions
    class_pixels: np.ndarray | None = None  # debug: (n, 2) px
    class_codes: np.ndarray | None = None  # debug: (n,)
    times: dict = field(default_factory=dict)  # stage -> seconds, for the benchmark
    sil_cells: tuple[int, int, int, int] = (0, 0, 0, 0)  # silhouette box in roi cells, x1/y1 excl.

    @property
    def fraction_analysed(self) -> float:
        return self.pixels_read / float(self.size[0] * self.size[1])

    def to_pixels(self, cells_xy: np.ndarray) -> np.ndarray:
        """Cell coordinates inside the roi (x, y) -> pixel coordinates of the samples (float)."""
        s = self.step
        out = np.asarray(cells_xy, np.float64) * s
        out += (self.roi[2] * s + s // 2, self.roi[0] * s + s // 2)
        return out


def auto_step(size: tuple[int, int]) -> int:
    return max(1, int(round(size[0] / 160.0)))


class Segmenter:
    """Per-camera segmentation state: precomputed background grids and the region of interest."""

    def __init__(self, background: BackgroundModel, performer: PerformerModel,
                 config: SegmentConfig | None = None):
        self.config = config or SegmentConfig()
        self.size = background.size
        w, h = self.size
        s = self.config.step or auto_step(self.size)
        if s < 1 or s > min(w, h) // 4:
            raise ValueError(f"segmentation step {s} does not fit a {w}x{h} image")
        self.step = s
        self.gw, self.gh = w // s, h // s
        o = s // 2
        th = background.thresholds(self.config.foreground)

        def coarse(a):  # the sample pixel of each block
            return np.ascontiguousarray(a[o::s, o::s][: self.gh, : self.gw])

        self._mean_c, self._lim_c = coarse(th.mean), coarse(th.limits)
        self._dark_c = coarse(th.dark)
        self._cmean_c, self._clim_c = coarse(th.chroma_mean), coarse(th.chroma_limit)
        self._any_dark = bool(self._dark_c.any())
        self.lut = performer.lut()
        self._lut_flat = self.lut.reshape(-1)
        # The coarse samples choose the blocks to refine: colours near a class of interest
        # count (``PerformerModel.near_lut``); at step 1 there is nothing to refine.
        relax = tuple(self.config.near_relax)
        self._coarse_lut_flat = (performer.near_lut(relax).reshape(-1)
                                 if s > 1 and max(relax) > 1 else self._lut_flat)
        self._lut_w = np.array([[1 << (2 * LUT_BITS), 1 << LUT_BITS, 1]], np.float32)
        self.codes = tuple(CLASS_CODE[n] for n in INTEREST)
        steps = tuple(self.config.refine_steps) + (1,) * len(INTEREST)
        steps = tuple(int(r) for r in steps[: len(INTEREST)])
        for r in steps:
            if r < 1 or s % r:
                raise ValueError(f"refine step {r} must divide the grid step {s}")
        self.refine_steps = steps
        # Classes refined at the same resolution share one gather. Per group: the step, its
        # class codes, a 256-entry table selecting them, and the background in block-major
        # layout (gh*gw, m, m, ...) at that resolution, so a gather is one ``take``.
        self._groups = []
        if s > 1:
            for r in sorted(set(steps)):
                codes = tuple(c for c, rr in zip(self.codes, steps, strict=True) if rr == r)
                table = np.zeros(256, np.uint8)
                table[list(codes)] = 255
                table[[c | NEAR for c in codes]] = 255
                m = s // r

                def blocks(a, r=r, m=m):
                    a = a[: self.gh * s, : self.gw * s][r // 2::r, r // 2::r]
                    a = a.reshape(self.gh, m, self.gw, m, *a.shape[2:]).swapaxes(1, 2)
                    return np.ascontiguousarray(a.reshape(self.gh * self.gw, m, m,
                                                          *a.shape[4:]))

                dark = blocks(th.dark).reshape(self.gh * self.gw, m * m)
                self._groups.append(_RefineGroup(
                    r, m, codes, table, blocks(th.mean), blocks(th.limits), dark,
                    bool(dark.any()), blocks(th.chroma_mean).reshape(-1, m * m, 2),
                    blocks(th.chroma_limit).reshape(-1, m * m)))
        self.min_cells = max(4, int(self.config.min_silhouette * self.gw * self.gh))
        self.min_region = max(self.config.min_region_px, self.config.min_region * w * h)
        areas = performer.reference.areas
        shoe = min(float(areas[L_FOOT]), float(areas[R_FOOT]))
        r_shoes = steps[self.codes.index(SHOES)] if SHOES in self.codes else 1
        self._open_shoes = (s > 1 and shoe / (r_shoes * r_shoes) >= self.config.shoe_open_area)
        self._cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
        self._search = self._search_grids(th)
        self.roi: tuple[int, int, int, int] | None = None
        self._kernel = np.ones((3, 3), np.uint8)

    # --- public -----------------------------------------------------------------------------
    def reset(self) -> None:
        self.roi = None

    def segment(self, image: np.ndarray, debug: bool = False) -> Segmentation:
        """Segment one BGR frame (the size the models were learned at)."""
        t0 = perf_counter()
        seg = Segmentation(False, self.step, self.size)
        times = seg.times
        full = (0, self.gh, 0, self.gw)
        roi = self.roi
        if roi is None:
            hit, n = self._run_search(image)
            seg.pixels_read += n
            t1 = perf_counter()
            times["search"] = t1 - t0
            t0 = t1
            if not hit:
                return seg
            roi = full
        yuv = self._silhouette(image, roi, seg)
        if yuv is None and roi != full:
            yuv = self._silhouette(image, full, seg)
        t1 = perf_counter()
        times["silhouette"] = t1 - t0
        if yuv is None:
            self.roi = None
            return seg
        self._classes(image, yuv, seg, debug)
        times["classes"] = perf_counter() - t1
        return seg

    # --- stages -----------------------------------------------------------------------------
    def _search_grids(self, th: ForegroundThresholds):
        """Pixel positions and background values of the 7x5, 14x10, ... search grids."""
        w, h = self.size
        gx, gy = self.config.search_grid
        levels = []
        for k in range(self.config.search_levels):
            nx, ny = gx << k, gy << k
            us = ((np.arange(nx) + 0.5) * w / nx).astype(np.intp)
            vs = ((np.arange(ny) + 0.5) * h / ny).astype(np.intp)
            vv, uu = (a.ravel() for a in np.meshgrid(vs, us, indexing="ij"))
            levels.append((vv, uu, th.mean[vv, uu][None], th.limits[vv, uu][None],
                           th.dark[vv, uu], th.chroma_mean[vv, uu], th.chroma_limit[vv, uu]))
        return levels

    def _run_search(self, image) -> tuple[bool, int]:
        n = 0
        for vv, uu, mean, lim, dark, cmean, clim in self._search:
            n += len(vv)
            yuv = cv2.cvtColor(image[vv, uu][None], cv2.COLOR_BGR2YUV)
            fg = foreground_yuv(yuv, mean, lim)[0] > 0
            if dark.any():
                fg[dark] |= foreground_chroma(yuv[0][dark], cmean[dark], clim[dark])
            if fg.any():
                return True, n
        return False, n

    def _silhouette(self, image, roi, seg: Segmentation) -> np.ndarray | None:
        """Coarse foreground in roi, silhouette components, contour. Fills seg.

        Returns the roi's coarse YUV samples, or None when the performer was not found in
        the roi or touches its border (then the caller scans the full grid).
        """
        r0, r1, c0, c1 = roi
        s = self.step
        if s > 1:
            sub = cv2.resize(image[r0 * s:r1 * s, c0 * s:c1 * s], (c1 - c0, r1 - r0),
                             interpolation=cv2.INTER_NEAREST_EXACT)
        else:
            sub = image[r0:r1, c0:c1]
        seg.pixels_read += (r1 - r0) * (c1 - c0)
        yuv = cv2.cvtColor(sub, cv2.COLOR_BGR2YUV)
        fg = foreground_yuv(yuv, self._mean_c[r0:r1, c0:c1], self._lim_c[r0:r1, c0:c1])
        if self._any_dark:
            self._dark_test(yuv, fg, roi)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
        if n < 2:
            return None
        areas = stats[1:, cv2.CC_STAT_AREA]
        main = int(areas.argmax()) + 1
        if areas[main - 1] < self.min_cells:
            return None
        x, y, bw, bh, amain = (int(v) for v in stats[main])
        if n == 2:
            sil = fg
            box = (x, y, x + bw, y + bh)
        else:
            # Sizeable components beside the main one belong to the performer too (a hand
            # whose forearm matched the background); specks are noise (topological filter).
            # Grown twice from the main one's box, so a piece beside a kept piece is kept.
            st = stats[1:]
            big = areas >= max(2, 0.004 * amain)
            bx0, by0, bx1, by1 = x, y, x + bw, y + bh
            for _ in range(2):
                pad = 0.2 * (by1 - by0)
                near = (big & (st[:, 0] + st[:, 2] > bx0 - pad) & (st[:, 0] < bx1 + pad)
                        & (st[:, 1] + st[:, 3] > by0 - pad) & (st[:, 1] < by1 + pad))
                ks = st[near]
                bx0, by0 = int(ks[:, 0].min()), int(ks[:, 1].min())
                bx1, by1 = int((ks[:, 0] + ks[:, 2]).max()), int((ks[:, 1] + ks[:, 3]).max())
            keep = np.flatnonzero(near) + 1
            if len(keep) == 1:
                sil = (lab == main).view(np.uint8)
                box = (x, y, x + bw, y + bh)
            else:
                table = np.zeros(n, np.uint8)
                table[keep] = 1
                sil = table[lab]
                ks = stats[keep]
                box = (int(ks[:, 0].min()), int(ks[:, 1].min()),
                       int((ks[:, 0] + ks[:, 2]).max()), int((ks[:, 1] + ks[:, 3]).max()))
        bx0, by0, bx1, by1 = box
        h_roi, w_roi = fg.shape
        if ((bx0 == 0 and c0 > 0) or (by0 == 0 and r0 > 0) or (bx1 == w_roi and c1 < self.gw)
                or (by1 == h_roi and r1 < self.gh)):
            return None
        seg.found = True
        seg.roi = roi
        seg.silhouette = sil
        seg.sil_cells = box
        seg.bbox = np.array([(c0 + bx0) * s, (r0 + by0) * s, (c0 + bx1) * s - 1,
                             (r0 + by1) * s - 1], float)
        contours, _ = cv2.findContours(sil, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        seg.contours = [c.reshape(-1, 2) for c in contours if len(c) >= 4]
        # Next frame's region of interest: the silhouette and a margin for its motion.
        m = int(self.config.roi_margin * (by1 - by0)) + self.config.roi_margin_cells
        self.roi = (max(0, r0 + by0 - m), min(self.gh, r0 + by1 + m),
                    max(0, c0 + bx0 - m), min(self.gw, c0 + bx1 + m))
        return yuv

    def _dark_test(self, yuv, fg, roi) -> None:
        """The normalised test (eq. 1) where the background is dark, in place on ``fg``."""
        r0, r1, c0, c1 = roi
        dk = self._dark_c[r0:r1, c0:c1]
        if not dk.any():
            return
        ys, xs = np.nonzero(dk & (fg == 0))
        if len(ys):
            hit = foreground_chroma(yuv[ys, xs], self._cmean_c[r0 + ys, c0 + xs],
                                    self._clim_c[r0 + ys, c0 + xs])
            fg[ys[hit], xs[hit]] = 255

    def _classes(self, image, yuv, seg: Segmentation, debug: bool) -> None:
        """Classify the silhouette's samples (one look-up each), then refine per class."""
        bx0, by0, bx1, by1 = seg.sil_cells
        if self.step > 1:  # one cell of margin: refined blocks may lie just outside
            h_roi, w_roi = seg.silhouette.shape
            bx0, by0 = max(0, bx0 - 1), max(0, by0 - 1)
            bx1, by1 = min(w_roi, bx1 + 1), min(h_roi, by1 + 1)
        sil = seg.silhouette[by0:by1, bx0:bx1]
        q = yuv[by0:by1, bx0:bx1] >> _LUT_SHIFT
        codes = self._coarse_lut_flat[cv2.transform(q.astype(np.float32), self._lut_w)
                               .astype(np.intp)]
        codes = cv2.bitwise_and(codes, codes, mask=sil)
        cell0 = (seg.roi[2] + bx0, seg.roi[0] + by0)  # (col, row) of codes[0, 0]
        dbg = [] if debug else None
        if self.step == 1:
            for code in self.codes:
                mask = cv2.compare(codes, code, cv2.CMP_EQ)
                seg.regions[code] = self._components(code, mask, cell0, 1, 1)
                if debug:
                    ys, xs = np.nonzero(mask)
                    dbg.append((np.stack([xs + cell0[0], ys + cell0[1]], 1), code))
        else:
            for group in self._groups:
                self._refine(image, seg, group, codes, cell0, dbg)
        if debug:
            seg.class_pixels = (np.concatenate([d[0] for d in dbg]).astype(np.float32)
                                if dbg else _EMPTY2)
            seg.class_codes = (np.concatenate([np.full(len(d[0]), d[1], np.uint8)
                                               for d in dbg]) if dbg
                               else np.zeros(0, np.uint8))

    def _refine(self, image, seg, group: _RefineGroup, codes, cell0, dbg) -> None:
        """Gather the group's candidate blocks (and neighbours) at its resolution; classify."""
        s, r, m = self.step, group.step, group.m
        for code in group.codes:
            seg.regions[code] = ClassRegions.empty(code)
        # Candidate cells and their neighbours (a part's border falls in blocks whose
        # sample missed it).
        pts = cv2.findNonZero(cv2.dilate(cv2.LUT(codes, group.table), self._kernel))
        if pts is None:
            return
        pts = pts.reshape(-1, 2)
        gc = pts[:, 0] + cell0[0]
        gr = pts[:, 1] + cell0[1]
        flat = gr * self.gw + gc
        nb = len(flat)
        st = image.strides
        view = np.lib.stride_tricks.as_strided(
            image, (self.gh, s, self.gw, s, 3), (s * st[0], st[0], s * st[1], st[1], st[2]),
            writeable=False)
        o = r // 2
        blk = view[gr, :, gc] if r == 1 else view[gr, o::r, gc][:, :, o::r]
        seg.pixels_read += nb * m * m
        yuv = cv2.cvtColor(blk.reshape(nb * m, m, 3), cv2.COLOR_BGR2YUV)
        fg = foreground_yuv(yuv, group.mean[flat].reshape(nb * m, m, 3),
                            group.limits[flat].reshape(nb * m, m, 3)).reshape(nb, m * m)
        if group.any_dark:
            q = np.nonzero(group.dark[flat] & (fg == 0))
            if len(q[0]):
                hit = foreground_chroma(yuv.reshape(nb, m * m, 3)[q], group.chroma_mean[flat][q],
                                        group.chroma_limit[flat][q])
                fg[q] = np.where(hit, 255, 0)
        idx = cv2.transform((yuv >> _LUT_SHIFT).astype(np.float32), self._lut_w)
        pix = cv2.bitwise_and(self._lut_flat[idx.astype(np.intp)],
                              cv2.LUT(fg.reshape(nb * m, m), _FG_TO_FF))  # codes where fg
        pix = pix.reshape(nb, m * m)
        for code in group.codes:
            # Scatter the class's blocks into a small mask over their own bounding box.
            pk = cv2.compare(pix, code, cv2.CMP_EQ)
            sel = np.flatnonzero(cv2.reduce(pk, 1, cv2.REDUCE_MAX))
            if len(sel) == 0:
                continue
            gcs, grs = gc[sel], gr[sel]
            x0, y0 = int(gcs.min()), int(grs.min())
            hb, wb = int(grs.max()) - y0 + 1, int(gcs.max()) - x0 + 1
            img = np.zeros((hb, m, wb, m), np.uint8)
            img[grs - y0, :, gcs - x0, :] = pk[sel].reshape(-1, m, m)
            mask = img.reshape(hb * m, wb * m)
            origin = (x0 * s + o, y0 * s + o)
            seg.regions[code] = self._components(code, mask, origin, r, r * r)
            if dbg is not None:
                ys, xs = np.nonzero(mask)
                dbg.append((np.stack([origin[0] + r * xs, origin[1] + r * ys], 1), code))

    def _components(self, code, mask, origin, scale, unit) -> ClassRegions:
        """Regions: components of ``mask`` (image px = origin + scale * xy), 8-connected (the
        shoes' 4-connected)."""
        conn = 4 if code == SHOES else 8
        n, lab, stats, cents = cv2.connectedComponentsWithStatsWithAlgorithm(
            mask, conn, cv2.CV_32S, cv2.CCL_BBDT if conn == 8 else cv2.CCL_SAUF)
        if code == SHOES and self._open_shoes and n > 1:
            big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] * unit >= self.min_region)
            if len(big) == 1:
                lab, n, stats, cents = self._split_strip(mask, lab, n, stats, cents,
                                                         int(big[0]) + 1)
        ox, oy = origin
        areas, cs, boxes, labels = [], [], [], []
        min_area = self.min_region
        for k, ((x, y, w, h, a), (cx, cy)) in enumerate(zip(stats.tolist()[1:],
                                                          cents.tolist()[1:],
                                                          strict=True), start=1):
            area = a * unit
            if area < min_area:
                continue
            areas.append(float(area))
            cs.append((ox + scale * cx, oy + scale * cy))
            boxes.append((ox + scale * x, oy + scale * y, ox + scale * (x + w - 1),
                          oy + scale * (y + h - 1)))
            labels.append(k)
        return ClassRegions(code, areas, cs, boxes, lab, labels, (ox, oy), scale)


    def _split_strip(self, mask, lab, n, stats, cents, k):
        """Shoe component k cut at thin strips (see ``SegmentConfig.shoe_open_area``).

        The component is eroded with a 3x3 cross; when that leaves two or more sizeable
        cores, each core takes back the pixels next to it that no other core claims (the
        strip's pixels between two cores are dropped), and the components are found again.
        """
        x, y, w, h, a = (int(v) for v in stats[k])
        x0, y0 = max(0, x - 1), max(0, y - 1)
        x1, y1 = min(mask.shape[1], x + w + 1), min(mask.shape[0], y + h + 1)
        sub = (lab[y0:y1, x0:x1] == k).view(np.uint8)
        core = cv2.erode(sub, self._cross, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        m, clab, cst, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
            core, 4, cv2.CV_16U, cv2.CCL_SAUF)
        if m < 3:
            return lab, n, stats, cents
        sizes = cst[1:, cv2.CC_STAT_AREA]
        if (sizes >= self.config.shoe_piece * sizes.sum()).sum() < 2:
            return lab, n, stats, cents
        hi = cv2.dilate(clab, self._cross, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        clab[clab == 0] = 0xFFFF
        lo = cv2.erode(clab, self._cross, borderType=cv2.BORDER_CONSTANT, borderValue=0xFFFF)
        drop = (sub > 0) & ((hi == 0) | (hi != lo))
        out = mask.copy()
        out[y0:y1, x0:x1][drop] = 0
        n, lab, stats, cents = cv2.connectedComponentsWithStatsWithAlgorithm(
            out, 4, cv2.CV_32S, cv2.CCL_SAUF)
        return lab, n, stats, cents


# Foreground masks are 0/255 from foreground_yuv; this maps any non-zero to 0xFF.
_FG_TO_FF = np.full(256, 255, np.uint8)
_FG_TO_FF[0] = 0


@dataclass(frozen=True)
class _RefineGroup:
    step: int
    m: int
    codes: tuple[int, ...]
    table: np.ndarray
    mean: np.ndarray
    limits: np.ndarray
    dark: np.ndarray
    any_dark: bool
    chroma_mean: np.ndarray
    chroma_limit: np.ndarray
