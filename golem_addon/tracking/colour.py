"""Colour classes of the paper's equations (3)-(4), learned from the reference pose. Pure.

A colour class c has a centre (mean Y, U, V and mean normalised chroma U/Y, V/Y) and two
thresholds. A pixel p belongs to c when both metrics accept it:

    m_CC(p, c)  = (Yp - Yc)^2 + 16 [(Up - Uc)^2 + (Vp - Vc)^2]      < theta_CC     (3)
    m*_CC(p, c) = (Up/Yp - u*c)^2 + (Vp/Yp - v*c)^2                < theta*_CC    (4)

The classes of interest are skin (face and hands) and shoes; shirt and pants are context
classes: a pixel accepted by several classes goes to the one it is relatively closest to
(``max(m/theta, m*/theta*)``), so a dark sleeve is never read as a shoe. Because the test
depends only on the pixel's colour, ``PerformerModel.lut()`` evaluates it once for every
colour on a 64^3 grid of (Y, U, V) (bin centres, 4 grey levels wide) and the tracker
classifies pixels with one table look-up.

``learn_performer(frames, background)`` reads frames of the performer standing in the
reference pose (upright, facing the cameras, arms about 25 degrees away from the body, feet
hip-width apart): it finds the silhouette with the background model, locates the face (top
of the silhouette), the hands (the lateral extremities at hip height, clear of the body)
and the shoes (the two lowest extremities) from its geometry alone, samples their colours
and the shirt's and pants', sets the thresholds from the samples' spread, and checks that
the classes are separable. It raises ``LearningError`` when the performer or a part cannot
be found (not in the reference pose) or when colours clash (skin-coloured clothing, shoes
the colour of the pants).

Lossy video (MJPG webcams, 320x240 views) shapes the learning:

* the silhouette comes from the background's full-frame test, which drops JPEG's chroma
  halo and its specks (``background``); sizeable pieces beside the body are kept (a hand
  whose wrist matched the floor), and a hand is the lowest end of its arm's pieces;
* the hands confirm the face's colour and give the skin class only their pixels that have
  it (a small hand's border is smeared with the sleeve and the floor); the shoe rows give
  the shoe class only the pixels the pants class does not claim (the shanks' ends);
* touching shoes (feet close, a low resolution, the gap smeared) are one region split in
  equal halves (better, measured, than between the two leg axes: feet turn out);
* the thresholds follow the samples' spread, which JPEG's chroma quantisation widens a lot
  for small parts; classes are then compared as the tracker uses them (each pixel to the
  relatively closest class): a clash is a class taking many of another's samples, not
  overlapping acceptance regions;
* ``near_lut`` marks the colours a class of interest nearly accepts, for the tracker's
  choice of blocks to look at closer (a small hand's one sampled pixel is often smeared
  with the sleeve or the floor); pixels are still classified with ``lut``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import LearningError
from .background import BackgroundModel, ForegroundConfig, chroma, to_yuv
from .types import N_PARTS, PARTS

FORMAT = "golem-performer"
VERSION = 1
CLASS_NAMES: tuple[str, ...] = ("skin", "shoes", "shirt", "pants")
CLASS_CODE: dict[str, int] = {n: i + 1 for i, n in enumerate(CLASS_NAMES)}  # 0 = no class
SKIN, SHOES, SHIRT, PANTS = (CLASS_CODE[n] for n in CLASS_NAMES)
INTEREST: tuple[str, ...] = ("skin", "shoes")
LUT_BITS = 6  # per channel
_LUT_SHIFT = 8 - LUT_BITS
NEAR = 0x80  # ``near_lut``: a colour close to a class of interest (code | NEAR)

_FIX_POSE = ("stand upright in the middle of the view, facing the cameras, arms hanging about "
             "25 degrees away from the body (hands clear of the hips), feet hip-width apart, "
             "and learn the performer again.")


@dataclass(frozen=True)
class ColourClass:
    """One colour class: its centre in YUV and normalised chroma, and its two thresholds."""

    name: str
    mean_yuv: tuple[float, float, float]  # Y, U, V (U, V offset by 128 as OpenCV's)
    mean_chroma: tuple[float, float]  # U/Y, V/Y with U, V centred on 0
    threshold: float  # theta_CC of eq. (3)
    chroma_threshold: float  # theta*_CC of eq. (4)
    samples: int = 0

    def metrics(self, yuv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m_CC, m*_CC) of pixels ``(..., 3)`` (uint8 or float YUV)."""
        yuv = np.asarray(yuv, dtype=np.float32)
        d = yuv - np.asarray(self.mean_yuv, np.float32)
        m = d[..., 0] ** 2 + 16.0 * (d[..., 1] ** 2 + d[..., 2] ** 2)
        dc = chroma(yuv) - np.asarray(self.mean_chroma, np.float32)
        return m, (dc ** 2).sum(axis=-1)

    def score(self, yuv: np.ndarray) -> np.ndarray:
        """``max(m/theta, m*/theta*)``: below 1 where eq. (4) accepts the pixel."""
        m, mc = self.metrics(yuv)
        return np.maximum(m / self.threshold, mc / self.chroma_threshold)

    def accepts(self, yuv: np.ndarray) -> np.ndarray:
        return self.score(yuv) < 1.0

    @classmethod
    def from_samples(cls, name: str, yuv: np.ndarray, config: ColourConfig) -> ColourClass:
        """Centre = the samples' mean; thresholds = ``margin`` x their spread, with floors."""
        yuv = np.asarray(yuv, dtype=np.float32).reshape(-1, 3)
        mean = yuv.mean(axis=0)
        cmean = chroma(yuv).mean(axis=0)
        probe = cls(name, tuple(float(v) for v in mean), tuple(float(v) for v in cmean), 1.0, 1.0)
        m, mc = probe.metrics(yuv)
        q = config.quantile
        theta = max(config.min_threshold, config.margin ** 2 * float(np.quantile(m, q)))
        ctheta = max(config.min_chroma_threshold,
                     config.margin ** 2 * float(np.quantile(mc, q)))
        return cls(name, probe.mean_yuv, probe.mean_chroma, theta, ctheta, int(len(yuv)))


@dataclass(frozen=True)
class ColourConfig:
    """How thresholds follow the samples: ``margin**2 x quantile(metric)``, never below floors.

    The floors are in the metrics' own units: ``min_threshold`` = 50^2 (a Y difference of
    50 grey levels, or 12.5 in U or V: Lambert shading moves Y a lot) for eq. (3);
    ``min_chroma_threshold`` for eq. (4).
    ``max_clash`` is the largest fraction of a class's samples that may be classified as
    another class (``PerformerModel.classify``: each pixel to its relatively closest class);
    ``max_shoe_claim`` the largest fraction of the shoe rows' pixels the pants class may
    accept (more: the shoes are the pants' colour).
    """

    quantile: float = 0.95
    margin: float = 1.8
    min_threshold: float = 50.0 ** 2
    min_chroma_threshold: float = 0.05 ** 2
    max_clash: float = 0.2
    max_shoe_claim: float = 0.3  # the pants class may claim this much of the shoe rows
    max_frames: int = 12  # reference frames read (spread over those given)


@dataclass(frozen=True)
class ReferenceGeometry:
    """What the performer looked like in the reference pose (means over the frames)."""

    bbox: tuple[float, float, float, float]  # silhouette x0, y0, x1, y1 (px)
    centroids: np.ndarray = field(default_factory=lambda: np.full((N_PARTS, 2), np.nan))
    areas: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS))

    @property
    def height(self) -> float:
        return self.bbox[3] - self.bbox[1] + 1.0


class PerformerModel:
    """The performer's colour classes and reference geometry, for one camera."""

    def __init__(self, size: tuple[int, int], classes: dict[str, ColourClass],
                 reference: ReferenceGeometry, frames: int = 0, side: str | None = None):
        missing = [n for n in CLASS_NAMES if n not in classes]
        if missing:
            raise ValueError(f"performer model lacks classes {missing}")
        self.size = (int(size[0]), int(size[1]))
        self.classes = {n: classes[n] for n in CLASS_NAMES}
        self.reference = reference
        self.frames = int(frames)
        self.side = side
        self._lut: np.ndarray | None = None
        self._near: dict[tuple, np.ndarray] = {}

    def __repr__(self) -> str:
        return f"PerformerModel({self.size[0]}x{self.size[1]}, {self.frames} frames)"

    # --- classification -------------------------------------------------------------------
    def classify(self, yuv: np.ndarray) -> np.ndarray:
        """Exact class codes (0 none, ``CLASS_CODE``) of YUV pixels ``(..., 3)``."""
        scores = np.stack([self.classes[n].score(yuv) for n in CLASS_NAMES])
        best = scores.argmin(axis=0)
        ok = np.take_along_axis(scores, best[None], 0)[0] < 1.0
        return np.where(ok, best + 1, 0).astype(np.uint8)

    def lut(self) -> np.ndarray:
        """(64, 64, 64) uint8 class codes indexed by ``(Y >> 2, U >> 2, V >> 2)``."""
        if self._lut is None:
            self._lut = self.classify(_lut_grid())
        return self._lut

    def near_lut(self, relax: tuple[float, ...]) -> np.ndarray:
        """``lut()`` where colours no class accepts but a class of ``INTEREST`` nearly
        does (its score below that class's ``relax``, ``INTEREST`` order) get that class's
        code plus ``NEAR``.

        For choosing where to look closer, never for classifying: JPEG smears a small
        part's chroma, so the one pixel sampled per block may miss the few that keep it.
        """
        key = tuple(float(r) for r in relax)
        if key not in self._near:
            grid = _lut_grid()
            lut = self.lut().copy()
            scores = np.stack([self.classes[n].score(grid) / r
                               for n, r in zip(INTEREST, key, strict=True)])
            best = scores.argmin(axis=0)
            near = (lut == 0) & (np.take_along_axis(scores, best[None], 0)[0] < 1.0)
            codes = np.array([CLASS_CODE[n] | NEAR for n in INTEREST], np.uint8)
            lut[near] = codes[best[near]]
            self._near[key] = lut
        return self._near[key]

    # --- files ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        ref = self.reference
        return {
            "format": FORMAT, "version": VERSION, "size": list(self.size),
            "frames": self.frames, "side": self.side,
            "classes": {n: {"mean_yuv": list(c.mean_yuv), "mean_chroma": list(c.mean_chroma),
                            "threshold": c.threshold, "chroma_threshold": c.chroma_threshold,
                            "samples": c.samples} for n, c in self.classes.items()},
            "reference": {"bbox": list(ref.bbox),
                          "centroids": {p: _nan_list(ref.centroids[i]) for i, p in
                                        enumerate(PARTS)},
                          "areas": {p: float(ref.areas[i]) for i, p in enumerate(PARTS)}},
        }

    def save(self, path) -> Path:
        """Write a small JSON file; returns the path written."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def load(cls, path, expected_size: tuple[int, int] | None = None, *,
             side: str | None = None) -> PerformerModel:
        path = Path(path)
        fix = "learn the performer again (reference pose)."
        if not path.is_file():
            raise LearningError(f"no file {path}.", fix, side=side)
        try:
            d = json.loads(path.read_text())
            fmt, version = d.get("format"), d.get("version")
        except Exception as exc:  # noqa: BLE001
            raise LearningError(f"{path} is not a readable performer file ({exc}).", fix,
                                side=side) from None
        if fmt != FORMAT:
            raise LearningError(f"{path} is a {fmt!r} file, not {FORMAT!r}.", fix, side=side)
        if version != VERSION:
            raise LearningError(f"{path} has format version {version}; this Golem reads "
                                f"version {VERSION}.", fix, side=side)
        try:
            classes = {n: ColourClass(n, tuple(c["mean_yuv"]), tuple(c["mean_chroma"]),
                                      float(c["threshold"]), float(c["chroma_threshold"]),
                                      int(c.get("samples", 0)))
                       for n, c in d["classes"].items()}
            r = d["reference"]
            ref = ReferenceGeometry(
                tuple(float(v) for v in r["bbox"]),
                np.array([[np.nan if v is None else v for v in r["centroids"][p]]
                          for p in PARTS], float),
                np.array([r["areas"][p] for p in PARTS], float))
            model = cls(tuple(d["size"]), classes, ref, d.get("frames", 0),
                        side=side or d.get("side"))
        except (KeyError, TypeError, ValueError) as exc:
            raise LearningError(f"{path} is incomplete or damaged ({exc}).", fix,
                                side=side) from None
        from .background import _check_size

        _check_size(model.size, expected_size, f"performer model {path.name}", fix, side)
        return model


@functools.lru_cache(maxsize=1)
def _lut_grid() -> np.ndarray:
    """(64, 64, 64, 3) float32 YUV bin centres of the look-up tables."""
    n = 1 << LUT_BITS
    c = (np.arange(n, dtype=np.float32) * (1 << _LUT_SHIFT)) + ((1 << _LUT_SHIFT) - 1) / 2
    grid = np.stack(np.meshgrid(c, c, c, indexing="ij"), axis=-1)
    grid.flags.writeable = False
    return grid


def _nan_list(v) -> list:
    return [None if not np.isfinite(x) else float(x) for x in v]


# ---------------------------------------------------------------------------------------
# Learning from the reference pose
# ---------------------------------------------------------------------------------------
@dataclass
class _Samples:
    face: list = field(default_factory=list)
    hands: list = field(default_factory=lambda: [[], []])  # image-left, image-right
    shoes: list = field(default_factory=lambda: [[], []])
    shirt: list = field(default_factory=list)
    pants: list = field(default_factory=list)
    bboxes: list = field(default_factory=list)


def learn_performer(frames, background: BackgroundModel, config: ColourConfig | None = None,
                    *, foreground: ForegroundConfig | None = None,
                    side: str | None = None) -> PerformerModel:
    """Learn the colour classes from frames of the performer in the reference pose."""
    config = config or ColourConfig()
    side = side or background.side
    frames = list(frames)
    if not frames:
        raise LearningError("no reference frames were given.", _FIX_POSE, side=side)
    pick = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), config.max_frames))
                     .round().astype(int))
    th = background.thresholds(foreground)
    # The geometry reads the foreground cleaned of codec smear and specks; the parts'
    # pixels are classified on the plain test near the silhouette, as the tracker sees them
    # (the smear test also drops a face's pixels whose colour is close to the poster behind).
    plain = dataclasses.replace(th, smear_radius=0, strong_factor=0.0)
    near = np.ones((2 * max(1, th.smear_radius) + 1,) * 2, np.uint8)
    samples = _Samples()
    masks = []
    for i in pick:
        img = frames[i]
        background._check_image(img)
        fg = background.foreground(img, thresholds=th)
        yuv = to_yuv(img)
        loc = _sample_reference(fg, yuv, samples, side)
        body = cv2.dilate(loc.sil.view(np.uint8), near).view(bool)
        masks.append((yuv, body & background.foreground(img, thresholds=plain)))
    cat = {k: np.concatenate(getattr(samples, k)) for k in ("face", "shirt", "pants")}
    hands = [np.concatenate(h) for h in samples.hands]
    shoes = [np.concatenate(s) for s in samples.shoes]
    face = ColourClass.from_samples("skin", _trim(cat["face"]), config)
    # Both hands must look like the face: otherwise they were not found (or wear gloves).
    # Lossy video smears a small hand's colour with its neighbours': the hand's own pixels
    # are those that have the face's colour.
    own = []
    for k, h in enumerate(hands):
        # Shading changes Y a lot between face and hands: compare the normalised chroma.
        _, mc = face.metrics(h)
        agree = mc < 4.0 * face.chroma_threshold
        if agree.mean() < 0.5:
            where = "image-left" if k == 0 else "image-right"
            raise LearningError(
                f"the {where} hand was not found where the reference pose puts it: the "
                "lateral extremity at hip height does not have the face's colour.",
                _FIX_POSE + " Hands must be bare (only the face and hands skin-coloured).",
                side=side)
        own.append(h[agree])
    skin_samples = np.concatenate([cat["face"], *own])
    pants = ColourClass.from_samples("pants", _trim(cat["pants"]), config)
    # The shoe rows also hold the shanks' ends (and, in lossy video, their colour smeared
    # into the shoes'): the shoes' own pixels are those the pants do not claim. If the pants
    # claim many of them, the shoes are the pants' colour.
    shoe_all = np.concatenate(shoes)
    free = ~pants.accepts(shoe_all)
    if free.mean() < 1.0 - config.max_shoe_claim:
        problem, fix = _CLASHES[("shoes", "pants")]
        raise LearningError(f"{problem} ({100 * (1 - free.mean()):.0f}% of the shoes' pixels "
                            "have the pants' colour).", f"{fix}, and learn the performer again.",
                            side=side)
    shoe_samples = _trim(shoe_all[free])
    classes = {
        "skin": ColourClass.from_samples("skin", _trim(skin_samples), config),
        "shoes": ColourClass.from_samples("shoes", shoe_samples, config),
        "shirt": ColourClass.from_samples("shirt", _trim(cat["shirt"]), config),
        "pants": pants,
    }
    all_samples = {"skin": skin_samples, "shoes": shoe_samples,
                   "shirt": cat["shirt"], "pants": cat["pants"]}
    _check_clashes(classes, all_samples, config, side)
    bbox = tuple(float(v) for v in np.mean(samples.bboxes, axis=0))
    model = PerformerModel(background.size, classes, ReferenceGeometry(bbox), len(pick), side)
    ref = _reference_parts(model, masks, bbox, side)
    model.reference = ref
    return model


@dataclass
class _Located:
    """Where the reference pose puts the parts in one frame (full-resolution masks)."""

    sil: np.ndarray
    bbox: tuple[int, int, int, int]  # x0, y0, x1, y1
    masks: dict  # face, hand0, hand1, shoe0, shoe1 (image-left first), shirt, pants


def _sample_reference(fg: np.ndarray, yuv: np.ndarray, s: _Samples, side) -> _Located:
    """Locate face, hands, shoes, shirt and pants in one frame and append their pixels."""
    loc = _locate_reference(fg, side)
    m = loc.masks
    s.face.append(yuv[m["face"]])
    for k in range(2):
        s.hands[k].append(yuv[m[f"hand{k}"]])
        s.shoes[k].append(yuv[m[f"shoe{k}"]])
    s.shirt.append(yuv[m["shirt"]])
    s.pants.append(yuv[m["pants"]])
    s.bboxes.append(loc.bbox)
    return loc


def _locate_reference(fg: np.ndarray, side) -> _Located:
    """Find face, hands, shoes, shirt and pants from the silhouette's geometry alone."""
    h_img, w_img = fg.shape
    n, lab, stats, _ = cv2.connectedComponentsWithStats(fg.astype(np.uint8), connectivity=8)
    if n < 2 or stats[1:, cv2.CC_STAT_AREA].max() < 0.003 * fg.size:
        raise LearningError("no performer found in the reference frames (the foreground is "
                            "empty or tiny).", "stand in the cameras' view, about 4 m away, "
                            "and learn the performer again (learn the background first, with "
                            "the scene empty).", side=side)
    main = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    # The body may fall apart into a few sizeable pieces (clothing matching the background
    # in a band): keep those beside the largest one, drop specks.
    mx, my, mw, mh, ma = (int(v) for v in stats[main])
    pad = 0.5 * mh
    st = stats[1:]
    keep = np.flatnonzero((st[:, 4] >= 0.005 * ma) & (st[:, 0] + st[:, 2] > mx - pad)
                          & (st[:, 0] < mx + mw + pad) & (st[:, 1] + st[:, 3] > my - pad)
                          & (st[:, 1] < my + mh + pad)) + 1
    sil = np.isin(lab, keep)
    ks = stats[keep]
    x0, y0 = int(ks[:, 0].min()), int(ks[:, 1].min())
    x1, y1 = int((ks[:, 0] + ks[:, 2]).max()) - 1, int((ks[:, 1] + ks[:, 3]).max()) - 1
    bw, bh = x1 - x0 + 1, y1 - y0 + 1
    if x0 == 0 or y0 == 0 or x1 == w_img - 1 or y1 == h_img - 1:
        raise LearningError("the performer is cut off by the image border in the reference "
                            "frames.", "step back or to the middle of the view so the whole "
                            "body is visible, and learn the performer again.", side=side)
    if bh < 1.2 * bw or bh < 24:
        raise LearningError(f"the silhouette ({bw}x{bh} px) is not an upright person in the "
                            "reference pose.", _FIX_POSE, side=side)
    rows = lambda a, b: slice(y0 + int(round(a * bh)), y0 + int(round(b * bh)) + 1)  # noqa: E731
    # Head: the top of the silhouette (shoulders start below 0.15 h).
    head = np.zeros_like(sil)
    head[rows(0.02, 0.10)] = sil[rows(0.02, 0.10)]
    hy, hx = np.nonzero(head)
    if hx.size < 4:
        raise LearningError("no head at the top of the silhouette.", _FIX_POSE, side=side)
    axis = float(np.median(hx))
    head_w = hx.max() - hx.min() + 1
    if head_w > 0.3 * bh:
        raise LearningError("the top of the silhouette is too wide for a head (arms raised?).",
                            _FIX_POSE, side=side)
    # Hands: lateral components of the silhouette at hip height, clear of the body.
    band_rows = rows(0.40, 0.64)
    band = sil[band_rows].astype(np.uint8)
    nb, lb, sb, _ = cv2.connectedComponentsWithStats(band, connectivity=8)
    centre = None
    for k in range(1, nb):
        bx0, bx1 = sb[k, 0], sb[k, 0] + sb[k, 2] - 1
        if bx0 <= axis <= bx1 and (centre is None or sb[k, 4] > sb[centre, 4]):
            centre = k
    if centre is None:
        raise LearningError("no body at hip height below the head.", _FIX_POSE, side=side)
    cx0, cx1 = sb[centre, 0], sb[centre, 0] + sb[centre, 2] - 1
    min_area = max(2, int(0.0015 * bh * bh))
    hand_masks = []
    for k_side, test in ((0, lambda k: sb[k, 0] + sb[k, 2] - 1 < cx0),
                         (1, lambda k: sb[k, 0] > cx1)):
        # The arm on that side may come in pieces (a wrist whose colour matched the
        # background): the hand is the lowest end of all of them.
        cands = [k for k in range(1, nb) if k != centre and test(k)
                 and sb[k, 4] >= 0.25 * min_area]
        if not cands or sum(int(sb[k, 4]) for k in cands) < min_area:
            where = "image-left" if k_side == 0 else "image-right"
            raise LearningError(f"the {where} hand is not clear of the body at hip height in "
                                "the reference frames.", _FIX_POSE, side=side)
        comp = np.isin(lb, cands)
        bottom = max(int(sb[k, 1] + sb[k, 3]) - 1 for k in cands)
        comp[: max(0, bottom - max(1, int(round(0.045 * bh))) + 1)] = False
        m = np.zeros_like(sil)
        m[band_rows] = comp
        hand_masks.append(m)
    # Shoes: the two lowest extremities. When they touch (feet close together, a low
    # resolution, lossy video smearing the gap) their one region is split in halves.
    shoe_rows = rows(0.955, 1.0)
    low = sil[shoe_rows].astype(np.uint8)
    ns, ls, ss, _ = cv2.connectedComponentsWithStats(low, connectivity=8)
    feet = sorted(range(1, ns), key=lambda k: -ss[k, 4])[:2]
    if not feet:
        raise LearningError("no feet at the bottom of the silhouette.", _FIX_POSE, side=side)
    if len(feet) == 2 and ss[feet[1], 4] >= 0.2 * ss[feet[0], 4]:
        feet.sort(key=lambda k: ss[k, 0])
        halves = [ls == k for k in feet]
    else:
        halves = _split_region(ls == feet[0])
    shoe_masks = []
    for part in halves:
        m = np.zeros_like(sil)
        m[shoe_rows] = part
        shoe_masks.append(m)
    # Context: the chest's centre (shirt) and the thighs (pants).
    er = cv2.erode(sil.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    shirt = np.zeros_like(sil)
    half = max(1, int(round(0.05 * bh)))
    ax = int(round(axis))
    shirt[rows(0.22, 0.36), max(0, ax - half):ax + half + 1] = True
    pants = np.zeros_like(sil)
    pants[rows(0.66, 0.85), int(cx0):int(cx1) + 1] = True
    # Inside the silhouette, away from its border (unless that leaves nothing: tiny views).
    shirt = shirt & er if (shirt & er).sum() >= 12 else shirt & sil
    pants = pants & er if (pants & er).sum() >= 12 else pants & sil
    if shirt.sum() < 4 or pants.sum() < 4:
        raise LearningError("the silhouette has no chest or legs where the reference pose "
                            "puts them.", _FIX_POSE, side=side)
    masks = {"face": head & er if (head & er).sum() >= 12 else head, "shirt": shirt,
             "pants": pants}
    for k in range(2):
        masks[f"hand{k}"] = hand_masks[k]
        masks[f"shoe{k}"] = shoe_masks[k]
    return _Located(sil, (x0, y0, x1, y1), masks)


def _split_region(mask: np.ndarray) -> list[np.ndarray]:
    """One region of two touching shoes, split into equal halves at its median column
    (image-left part first). Measured on the studio's reference frames (both views, 320 and
    640 px, lossless and MJPG) this places the shoes better than the middle of the two leg
    axes extended down: feet turn out from the legs' line."""
    cut = float(np.median(np.nonzero(mask)[1]))
    cols = np.arange(mask.shape[1])[None, :]
    return [mask & (cols < cut), mask & (cols >= cut)]


def _trim(yuv: np.ndarray, keep: float = 0.8) -> np.ndarray:
    """Drop the samples farthest (in normalised chroma) from the median: boundary pixels."""
    yuv = np.asarray(yuv).reshape(-1, 3)
    if len(yuv) < 10:
        return yuv
    c = chroma(yuv)
    d = np.linalg.norm(c - np.median(c, axis=0), axis=1)
    return yuv[d <= np.quantile(d, keep)]


# (class a, class b): the problem as the user sees it, and the fix.
_CLASHES = {
    ("skin", "shirt"): ("skin-coloured clothing: the shirt cannot be told apart from the skin",
                        "wear a long-sleeved shirt that is not skin-coloured"),
    ("skin", "pants"): ("skin-coloured clothing: the pants cannot be told apart from the skin",
                        "wear pants that are not skin-coloured"),
    ("skin", "shoes"): ("skin-coloured shoes: the shoes cannot be told apart from the skin",
                        "wear shoes that are not skin-coloured"),
    ("shoes", "pants"): ("the shoes are the colour of the pants: the feet cannot be told apart "
                         "from the legs", "wear shoes of a colour clearly different from the "
                         "pants"),
    ("shoes", "shirt"): ("the shoes are the colour of the shirt",
                         "wear shoes of a colour clearly different from the shirt"),
}


def _check_clashes(classes: dict[str, ColourClass], samples: dict[str, np.ndarray],
                   config: ColourConfig, side) -> None:
    """The classes must tell their samples apart as the tracker will: each pixel goes to the
    class it is relatively closest to (``PerformerModel.classify``). Lossy video widens the
    classes until their acceptance regions overlap; what counts is how many of a class's
    samples the other class takes."""
    probe = PerformerModel((1, 1), classes, ReferenceGeometry((0.0, 0.0, 1.0, 1.0)))
    codes = {n: probe.classify(samples[n]) for n in CLASS_NAMES}
    for (a, b), (problem, fix) in _CLASHES.items():
        clash = max(float((codes[b] == CLASS_CODE[a]).mean()),
                    float((codes[a] == CLASS_CODE[b]).mean()))
        if clash > config.max_clash:
            raise LearningError(f"{problem} ({100 * clash:.0f}% of the pixels of one are read "
                                "as the other).", f"{fix}, and learn the performer again.",
                                side=side)


def _reference_parts(model: PerformerModel, masks, bbox, side) -> ReferenceGeometry:
    """Classify the reference frames with the learned classes; find the five parts.

    ``masks`` holds (yuv, performer's pixels) per frame. Hands are the largest skin regions
    at hip height on each side of the face; touching shoes are split in halves.
    """
    x0, y0, x1, y1 = bbox
    bh = y1 - y0 + 1
    cents, areas = [], []
    for yuv, sil in masks:
        ys, xs = np.nonzero(sil)
        codes = model.classify(yuv[ys, xs])
        c = np.full((N_PARTS, 2), np.nan)
        a = np.zeros(N_PARTS)
        for code, parts in ((SKIN, (0, 1, 2)), (SHOES, (3, 4))):
            m = np.zeros(sil.shape, np.uint8)
            sel = codes == code
            m[ys[sel], xs[sel]] = 1
            n, lab, st, ce = cv2.connectedComponentsWithStats(m, connectivity=8)
            order = sorted(range(1, n), key=lambda k: -st[k, 4])
            found = []  # (centroid, area) per part of the group
            if code == SKIN:
                top = [k for k in order if ce[k, 1] < y0 + 0.2 * bh]
                mid = [k for k in order if y0 + 0.35 * bh < ce[k, 1] < y0 + 0.75 * bh]
                axis = ce[top[0], 0] if top else np.nan
                sides = [[k for k in mid if ce[k, 0] < axis], [k for k in mid if ce[k, 0] > axis]]
                if not top or not sides[0] or not sides[1]:
                    raise LearningError("with the learned colours the face and both hands "
                                        "are not all visible in the reference pose.",
                                        _FIX_POSE, side=side)
                found = [(ce[k], st[k, 4]) for k in (top[0], sides[0][0], sides[1][0])]
            else:
                low = [k for k in order if ce[k, 1] > y0 + 0.85 * bh]
                if not low:
                    raise LearningError("with the learned colours the shoes are not visible "
                                        "in the reference pose.", _FIX_POSE, side=side)
                if len(low) >= 2 and st[low[1], 4] > 0.3 * st[low[0], 4]:
                    found = [(ce[k], st[k, 4]) for k in low[:2]]
                else:  # the two shoes touch: split in halves
                    for half in _split_region(lab == low[0]):
                        yy, xx = np.nonzero(half)
                        found.append((np.array([xx.mean(), yy.mean()]), float(len(xx))))
            # Facing the cameras the performer's own left is on the image's right: sort
            # hands and shoes by decreasing x (the head stays first).
            rest = sorted(found[len(parts) - 2:], key=lambda f: -f[0][0])
            for p, (cen, area) in zip(parts, found[: len(parts) - 2] + rest, strict=True):
                c[p] = cen
                a[p] = area
        cents.append(c)
        areas.append(a)
    return ReferenceGeometry(tuple(float(v) for v in bbox), np.mean(cents, axis=0),
                             np.mean(areas, axis=0))
