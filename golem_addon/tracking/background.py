"""The learned background and the foreground test of the paper's equations (1)-(2). Pure.

``BackgroundModel.learn(frames)`` keeps, per pixel, the mean and the spread (standard
deviation, never below the mean over its 5x5 neighbourhood, since a spread from a few frames
is itself noisy) of N frames of the empty scene, in OpenCV's YUV (``cv2.COLOR_BGR2YUV``, U and V
offset by 128) and in the normalised chroma space ``(U/Y, V/Y)`` (U, V centred on 0) that
the paper uses for dark image portions. Learning refuses, with a ``LearningError`` that
names the problem and the fix, when there are too few frames, when something moved in
front of the camera (a localised cluster of changing pixels) or when the camera moved or
the light changed (changes everywhere).

The foreground test (``ForegroundConfig`` -> ``ForegroundThresholds``): a pixel p is
foreground against its background pixel b when

    m_FG(p, b)  = max(|Yp - Yb|, 4|Up - Ub|, 4|Vp - Vb|)          > theta(b)       (2)
 or m*_FG(p, b) = max(|Up/Yp - Ub/Yb|, |Vp/Yp - Vb/Yb|)           > theta*(b)      (1)

with per-pixel thresholds that default to ``sigmas`` times the learned spread (never below
a floor) and stay adjustable. The normalised test is applied where the background is dark
(learned Y below ``dark_level``), where the absolute chroma differences are too small to
see; elsewhere the YUV test decides. For speed the YUV test is written as three per-channel
integer comparisons, ``|dY| > theta``, ``|dU| > theta/4``, ``|dV| > theta/4``, which is the
same test for integer pixels.

**Lossy video (MJPG).** JPEG codes colour at half resolution and quantises it in blocks, so
a strongly coloured object smears its chroma a few pixels (up to a 16 px block) into the
background around it: a halo that differs from the background in chroma only, by a few
levels, enough for ``4|dU|`` to pass theta (a JPEG background's learned chroma spread is
about 0: its noise is quantised away). The full-frame test (``foreground``, used by the
learning) removes it with two rules:

* the **smear test** (``ForegroundConfig.smear_radius``; ``smear_sources``, ``smear_kept``):
  a pixel whose Y matches the background's is smear when its chroma lies on the way from
  its background's chroma to that of the most different pixel within the radius (its
  source), nearer the background. An object's own pixels are as far from their background
  as their source, or of another colour altogether (not on that way), and stay. (It also
  drops a weak chroma-only foreground near a strong source, e.g. a face in front of a
  poster of nearly its colour: the learning classifies parts on the plain test.)
* **hysteresis** (``strong_factor``, ``speck_area``): a small blob (a codec block or two)
  must hold a pixel beyond ``strong_factor`` times its threshold; the specks JPEG leaves
  away from the body never reach 3 theta, the body's pieces (a hand cut off at a wrist whose
  colour cancels the floor's) reach 6 theta and more.

The tracker's own per-frame test (``segment``) keeps the plain eqs. (1)-(2): its coarse
silhouette and topological filter drop specks, and its class pixels must match a colour
class, which the halo does not.

Files: ``save(path)`` writes one ``.npz`` (no pickle) holding the arrays and a JSON header
with a format name and version; ``load(path, expected_size=...)`` checks both and the
camera resolution.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import LearningError

FORMAT = "golem-background"
VERSION = 1
Y_FLOOR = 8.0  # Y below this is treated as this in U/Y and V/Y (avoids dividing by ~0)


def to_yuv(image: np.ndarray) -> np.ndarray:
    """BGR uint8 -> YUV uint8 (OpenCV's ``COLOR_BGR2YUV``; U and V are offset by 128)."""
    return cv2.cvtColor(image, cv2.COLOR_BGR2YUV)


def chroma(yuv: np.ndarray) -> np.ndarray:
    """Normalised chroma ``(U/Y, V/Y)`` with U, V centred on 0, float32, last axis 2."""
    yuv = np.asarray(yuv, dtype=np.float32)
    y = np.maximum(yuv[..., 0], Y_FLOOR)
    return (yuv[..., 1:3] - 128.0) / y[..., None]


@dataclass(frozen=True)
class BackgroundLearningConfig:
    """How learning decides that its frames show a static, empty scene.

    A pixel "changes" in a frame when its eq. (2) distance from the first frame or from the
    per-pixel median of all frames exceeds ``change_level``, or ``noise_factor`` times the
    distance's 20% quantile when that is higher (noisy cameras). A frame with more than
    ``max_changed_fraction`` of its pixels changed is rejected: if the changes cover more
    than ``moved_tile_fraction`` of the image's 8x6 tiles the camera moved (or the light
    changed), otherwise something moved in front of the camera.
    """

    min_frames: int = 4
    change_level: float = 40.0
    noise_factor: float = 7.0  # ... or this many times the typical (20% quantile) one
    max_changed_fraction: float = 0.002
    moved_tile_fraction: float = 0.5
    check_step: int = 2  # the change check reads every check_step-th pixel and row


@dataclass(frozen=True)
class ForegroundConfig:
    """Thresholds of the foreground test; per-pixel defaults from the learned spread.

    ``threshold``/``chroma_threshold`` set one global value instead (None: per pixel,
    ``max(min, sigmas * spread)``). The normalised test runs where the background's Y is
    below ``dark_level`` (256: everywhere, 0: never).
    """

    sigmas: float = 4.5
    min_threshold: float = 16.0  # eq. (2) units (grey levels)
    threshold: float | None = None
    chroma_sigmas: float = 4.5
    min_chroma_threshold: float = 0.08  # in U/Y units
    chroma_threshold: float | None = None
    dark_level: float = 60.0
    # Lossy video (MJPG): a pixel that differs from the background in chroma only is
    # codec smear when its chroma is nearer its background's than that of the most
    # different pixel within ``smear_radius`` px (0: no smear test). See the docstring.
    smear_radius: int = 8
    # Full-frame test (learning): a blob smaller than ``speck_area`` px must hold a pixel
    # beyond ``strong_factor`` times its threshold (0: off). Codec specks do not.
    strong_factor: float = 4.0
    speck_area: int = 64

    def replace(self, **changes) -> ForegroundConfig:
        from dataclasses import replace

        return replace(self, **changes)


@dataclass(frozen=True)
class ForegroundThresholds:
    """Per-pixel arrays the foreground test reads (full resolution, H x W)."""

    mean: np.ndarray  # (H, W, 3) uint8 YUV background
    limits: np.ndarray  # (H, W, 3) uint8: foreground when |dY|, |dU|, |dV| exceeds these
    dark: np.ndarray  # (H, W) bool: the normalised test applies here
    chroma_mean: np.ndarray  # (H, W, 2) float32
    chroma_limit: np.ndarray  # (H, W) float32
    smear_radius: int = 0  # px; 0: no smear test
    strong_factor: float = 0.0  # hysteresis of the full-frame test; 0: none
    speck_area: int = 0


def foreground_yuv(yuv: np.ndarray, mean: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """The eq. (2) test on aligned uint8 arrays (..., 3): uint8 mask, non-zero = foreground.

    Works on images ``(h, w, 3)`` and on gathered pixel blocks reshaped to ``(n, m, 3)``.
    """
    over = cv2.compare(cv2.absdiff(yuv, mean), limits, cv2.CMP_GT)
    # Any channel over its limit: the grey conversion of 0/255 channels is non-zero iff any is.
    return cv2.cvtColor(over, cv2.COLOR_BGR2GRAY)


def smear_sources(yuv: np.ndarray, mean: np.ndarray, radius: int) -> np.ndarray:
    """Per pixel of ``(h, w, 3)`` uint8 YUV, the pixel of largest chroma difference from the
    background within ``radius`` (its smear source), as the float32 key
    ``dC * 2^16 + U * 2^8 + V`` (dC the larger of |dU|, |dV|; exact in float32): one
    dilation finds it and carries its U, V (``source_uv``)."""
    d = cv2.absdiff(yuv[..., 1:3], mean[..., 1:3])
    dc = cv2.max(d[..., 0], d[..., 1]).astype(np.float32)
    key = dc * 65536.0 + yuv[..., 1].astype(np.float32) * 256.0 + yuv[..., 2]
    return cv2.dilate(key, _disc(radius))


def source_uv(src: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """U, V (float32) of ``smear_sources`` keys."""
    su = np.floor(src * (1.0 / 256.0))  # dC * 256 + U
    sv = src - su * 256.0
    su -= np.floor(su * (1.0 / 256.0)) * 256.0
    return su, sv


def smear_kept(yuv: np.ndarray, mean: np.ndarray, over_y: np.ndarray,
               src: np.ndarray) -> np.ndarray:
    """The chroma-smear test (see the module docstring) of aligned arrays: ``yuv`` and the
    background ``mean`` ``(h, w, 3)`` uint8, ``over_y`` (h, w) uint8 non-zero where |dY|
    exceeds its limit, ``src`` the pixels' ``smear_sources`` keys (h, w). Returns a uint8
    mask, 0 where a pixel is codec smear: its Y matches the background's and its chroma
    lies on the way from its background's chroma to its source's, nearer the background
    (L1 distances in U, V: ``d_b <= d_s`` and ``d_b + d_s <= 1.25 D + 4``, D the source's
    distance from the background).
    """
    su, sv = source_uv(src)
    u, v = yuv[..., 1].astype(np.float32), yuv[..., 2].astype(np.float32)
    ub, vb = mean[..., 1].astype(np.float32), mean[..., 2].astype(np.float32)
    d_b = cv2.absdiff(u, ub) + cv2.absdiff(v, vb)
    d_s = cv2.absdiff(u, su) + cv2.absdiff(v, sv)
    big = cv2.absdiff(su, ub) + cv2.absdiff(sv, vb)
    smear = cv2.bitwise_and(cv2.compare(d_b, d_s, cv2.CMP_LE),
                            cv2.compare(d_b + d_s, big * 1.25 + 4.0, cv2.CMP_LE))
    return cv2.bitwise_or(cv2.bitwise_not(smear), over_y)


@functools.lru_cache(maxsize=16)
def _disc(radius: int) -> np.ndarray:
    r = int(radius)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def foreground_chroma(yuv: np.ndarray, chroma_mean: np.ndarray,
                      chroma_limit: np.ndarray) -> np.ndarray:
    """The normalised test on gathered pixels ``(n, 3)`` uint8: bool (n,)."""
    d = np.abs(chroma(yuv) - chroma_mean)
    return np.maximum(d[:, 0], d[:, 1]) > chroma_limit


class BackgroundModel:
    """Per-pixel mean and spread of the empty scene in YUV and normalised chroma."""

    def __init__(self, mean_yuv: np.ndarray, sigma_yuv: np.ndarray, chroma_mean: np.ndarray,
                 chroma_sigma: np.ndarray, frames: int, side: str | None = None):
        mean_yuv = np.asarray(mean_yuv, dtype=np.uint8)
        h, w = mean_yuv.shape[:2]
        if mean_yuv.shape != (h, w, 3):
            raise ValueError(f"mean_yuv must be (H, W, 3), got {mean_yuv.shape}")
        self.mean_yuv = mean_yuv
        self.sigma_yuv = np.asarray(sigma_yuv, dtype=np.float32).reshape(h, w, 3)
        self.chroma_mean = np.asarray(chroma_mean, dtype=np.float32).reshape(h, w, 2)
        self.chroma_sigma = np.asarray(chroma_sigma, dtype=np.float32).reshape(h, w, 2)
        self.frames = int(frames)
        self.side = side

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the camera images this model was learned from."""
        return (self.mean_yuv.shape[1], self.mean_yuv.shape[0])

    def __repr__(self) -> str:
        w, h = self.size
        return f"BackgroundModel({w}x{h}, {self.frames} frames)"

    # --- learning -------------------------------------------------------------------------
    @classmethod
    def learn(cls, frames, config: BackgroundLearningConfig | None = None, *,
              side: str | None = None) -> BackgroundModel:
        """Learn from frames of the empty scene: a sequence or array of (H, W, 3) uint8 BGR."""
        config = config or BackgroundLearningConfig()
        frames = _check_frames(frames, config.min_frames, side)
        _check_static(frames, config, side)
        n = len(frames)
        h, w = frames[0].shape[:2]
        s1 = np.zeros((h, w, 3), np.float64)
        s2 = np.zeros((h, w, 3), np.float64)
        c1 = np.zeros((h, w, 2), np.float64)
        c2 = np.zeros((h, w, 2), np.float64)
        for f in frames:
            yuv = to_yuv(f).astype(np.float32)
            s1 += yuv
            s2 += yuv * yuv
            ch = chroma(yuv)
            c1 += ch
            c2 += ch * ch
        mean = s1 / n
        var = np.maximum(s2 / n - mean * mean, 0.0) * n / (n - 1)
        cmean = c1 / n
        cvar = np.maximum(c2 / n - cmean * cmean, 0.0) * n / (n - 1)
        # A spread from a few frames is itself noisy: never below its neighbourhood's (5x5).
        sigma = np.sqrt(np.maximum(var, cv2.blur(var.astype(np.float32), (5, 5))))
        csigma = np.sqrt(np.maximum(cvar, cv2.blur(cvar.astype(np.float32), (5, 5))))
        return cls(np.clip(np.rint(mean), 0, 255).astype(np.uint8), sigma, cmean, csigma, n,
                   side=side)

    # --- the foreground test --------------------------------------------------------------
    def thresholds(self, config: ForegroundConfig | None = None) -> ForegroundThresholds:
        """The per-pixel arrays of the foreground test for ``config``."""
        config = config or ForegroundConfig()
        if config.threshold is not None:
            theta = np.full(self.mean_yuv.shape[:2], float(config.threshold), np.float32)
        else:
            spread = np.maximum(self.sigma_yuv[..., 0],
                                4.0 * np.maximum(self.sigma_yuv[..., 1], self.sigma_yuv[..., 2]))
            theta = np.maximum(config.min_threshold, config.sigmas * spread)
        theta = np.clip(theta, 0, 255)
        limits = np.empty(self.mean_yuv.shape, np.uint8)
        limits[..., 0] = np.floor(theta)
        limits[..., 1] = np.floor(theta / 4.0)
        limits[..., 2] = limits[..., 1]
        if config.chroma_threshold is not None:
            climit = np.full(theta.shape, float(config.chroma_threshold), np.float32)
        else:
            climit = np.maximum(config.min_chroma_threshold,
                                config.chroma_sigmas * self.chroma_sigma.max(axis=2))
        dark = self.mean_yuv[..., 0].astype(np.float32) < config.dark_level
        return ForegroundThresholds(self.mean_yuv, limits, dark, self.chroma_mean,
                                    climit.astype(np.float32), int(config.smear_radius),
                                    float(config.strong_factor), int(config.speck_area))

    def foreground(self, image: np.ndarray, config: ForegroundConfig | None = None,
                   thresholds: ForegroundThresholds | None = None) -> np.ndarray:
        """Full-frame foreground mask (bool H x W) of a BGR image: eqs. (1)-(2), every pixel.

        The tracker never calls this per frame (it reads a small fraction of the pixels);
        learning and tests do.
        """
        self._check_image(image)
        th = thresholds or self.thresholds(config)
        yuv = to_yuv(image)
        d = cv2.absdiff(yuv, th.mean)
        over = cv2.compare(d, th.limits, cv2.CMP_GT)
        raw = cv2.cvtColor(over, cv2.COLOR_BGR2GRAY) > 0
        fg = raw.copy()
        strong = None
        if th.strong_factor > 0:
            lim = th.limits.astype(np.float32) * np.float32(th.strong_factor)
            strong = (d > lim).any(axis=2)
        if th.dark.any():
            ys, xs = np.nonzero(th.dark & ~raw)
            dc = np.abs(chroma(yuv[ys, xs]) - th.chroma_mean[ys, xs]).max(axis=1)
            lim = th.chroma_limit[ys, xs]
            fg[ys, xs] = dc > lim
            if strong is not None:
                strong[ys, xs] = dc > th.strong_factor * lim
        if th.smear_radius > 0:
            src = smear_sources(yuv, th.mean, th.smear_radius)
            fg &= smear_kept(yuv, th.mean, np.ascontiguousarray(over[..., 0]), src) > 0
        if strong is not None:  # hysteresis: a small blob must hold a strong pixel
            n, lab, stats, _ = cv2.connectedComponentsWithStats(fg.view(np.uint8),
                                                                connectivity=8)
            keep = stats[:, cv2.CC_STAT_AREA] >= th.speck_area
            keep[lab[strong & fg]] = True
            keep[0] = False
            fg = keep[lab]
        return fg

    def _check_image(self, image: np.ndarray) -> None:
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise LearningError(f"expected a (H, W, 3) uint8 BGR image, got {image.dtype} "
                                f"{image.shape}.", "pass camera frames as OpenCV delivers them.",
                                side=self.side)
        if (image.shape[1], image.shape[0]) != self.size:
            w, h = self.size
            raise LearningError(
                f"the image is {image.shape[1]}x{image.shape[0]} but the background model was "
                f"learned at {w}x{h}.",
                f"set the camera to {w}x{h} or learn the background again.", side=self.side)

    # --- files ----------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write one ``.npz`` file (no pickle); returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        header = {"format": FORMAT, "version": VERSION, "size": list(self.size),
                  "frames": self.frames, "side": self.side}
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            np.savez_compressed(
                fh, header=np.frombuffer(json.dumps(header).encode(), np.uint8),
                mean_yuv=self.mean_yuv, sigma_yuv=self.sigma_yuv.astype(np.float16),
                chroma_mean=self.chroma_mean.astype(np.float16),
                chroma_sigma=self.chroma_sigma.astype(np.float16))
        return path

    @classmethod
    def load(cls, path, expected_size: tuple[int, int] | None = None, *,
             side: str | None = None) -> BackgroundModel:
        """Read a model written by ``save``; ``expected_size`` (w, h) is the camera's now."""
        path = Path(path)
        fix = "learn the background again (empty scene, camera still)."
        header, arrays = _read_npz(path, FORMAT, ("mean_yuv", "sigma_yuv", "chroma_mean",
                                                  "chroma_sigma"), fix, side)
        model = cls(arrays["mean_yuv"], arrays["sigma_yuv"], arrays["chroma_mean"],
                    arrays["chroma_sigma"], header.get("frames", 0),
                    side=side or header.get("side"))
        if tuple(header.get("size", ())) != model.size:
            raise LearningError(f"background file {path} is inconsistent (header size "
                                f"{header.get('size')} vs arrays {model.size}).", fix, side=side)
        _check_size(model.size, expected_size, f"background model {path.name}", fix, side)
        return model


def _check_size(size, expected, what: str, fix: str, side) -> None:
    if expected is not None and tuple(int(v) for v in expected) != tuple(size):
        ew, eh = (int(v) for v in expected)
        raise LearningError(
            f"{what} was learned at {size[0]}x{size[1]} but the camera delivers {ew}x{eh}.",
            f"set the camera back to {size[0]}x{size[1]}, or {fix}", side=side)


def _read_npz(path: Path, fmt: str, names, fix: str, side) -> tuple[dict, dict]:
    if not path.is_file():
        raise LearningError(f"no file {path}.", fix, side=side)
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(bytes(data["header"]).decode())
            arrays = {k: data[k] for k in names}
    except Exception as exc:  # noqa: BLE001 - any unreadable file is reported the same way
        raise LearningError(f"{path} is not a readable Golem model file ({exc}).", fix,
                            side=side) from None
    if header.get("format") != fmt:
        raise LearningError(f"{path} is a {header.get('format')!r} file, not {fmt!r}.", fix,
                            side=side)
    if header.get("version") != VERSION:
        raise LearningError(f"{path} has format version {header.get('version')}; this Golem "
                            f"reads version {VERSION}.", fix, side=side)
    return header, arrays


def _check_frames(frames, min_frames: int, side) -> list[np.ndarray]:
    frames = list(frames) if not isinstance(frames, np.ndarray) else list(frames)
    fix_n = (f"record at least {min_frames} frames (about a second) of the empty scene with "
             "the camera still.")
    if len(frames) < max(2, min_frames):
        raise LearningError(f"too few frames to learn the background: got {len(frames)}, need "
                            f"at least {max(2, min_frames)}.", fix_n, side=side)
    first = frames[0]
    for i, f in enumerate(frames):
        if not isinstance(f, np.ndarray) or f.dtype != np.uint8 or f.ndim != 3 \
                or f.shape[2] != 3:
            raise LearningError(f"background frame {i} is not a (H, W, 3) uint8 BGR image.",
                                "pass camera frames as OpenCV delivers them.", side=side)
        if f.shape != first.shape:
            raise LearningError(f"background frame {i} is {f.shape[1]}x{f.shape[0]}, frame 0 is "
                                f"{first.shape[1]}x{first.shape[0]}.",
                                "keep the camera resolution fixed while learning.", side=side)
    return frames


def _check_static(frames: list[np.ndarray], config: BackgroundLearningConfig, side) -> None:
    """Reject frames where something moved (the scene was not empty) or the camera moved."""
    st = max(1, int(config.check_step))
    yuv = np.stack([to_yuv(np.ascontiguousarray(f[::st, ::st])) for f in frames]).astype(np.int16)
    # Against the first frame and against the median: a camera that moved half-way shows in
    # the first, an object passing by in both.
    # (the median rounded back to int16: its float64 difference would be 4x the frames)
    med = np.rint(np.median(yuv, axis=0)).astype(np.int16)
    d = np.maximum(np.abs(yuv - yuv[0]), np.abs(yuv - med))
    m = np.maximum(d[..., 0], 4 * np.maximum(d[..., 1], d[..., 2]))
    # A noisy camera is not a moving scene: the level follows the typical difference.
    # (Its low quantile: robust even when most pixels changed, as when the camera moved.)
    level = max(config.change_level, config.noise_factor * float(np.quantile(m, 0.2)))
    changed = m > level  # (n, h, w)
    frac = changed.mean(axis=(1, 2))
    bad = np.flatnonzero(frac > config.max_changed_fraction)
    if bad.size == 0:
        return
    n, h, w = changed.shape
    th, tw = max(1, h // 6), max(1, w // 8)
    tiles = changed[:, :th * 6, :tw * 8].reshape(n, 6, th, 8, tw).mean(axis=(2, 4)) > 0.02
    spread = tiles.reshape(n, -1).mean(axis=1)
    frames_txt = _frame_list(bad)
    if spread[bad].max() > config.moved_tile_fraction:
        raise LearningError(
            f"the camera moved or the light changed while learning the background: "
            f"{100 * frac[bad].max():.0f}% of the image changed ({frames_txt}).",
            "fix the camera firmly, keep the lighting constant (no auto exposure or white "
            "balance) and learn the background again.", side=side)
    raise LearningError(
        f"the scene was not empty while learning the background: something moved in "
        f"{100 * frac[bad].max():.1f}% of the image ({frames_txt}).",
        "step out of the cameras' view (nothing moving in front of them) and learn the "
        "background again.", side=side)


def _frame_list(idx: np.ndarray) -> str:
    shown = ", ".join(str(int(i)) for i in idx[:6])
    more = f" and {idx.size - 6} more" if idx.size > 6 else ""
    return f"frame{'s' if idx.size > 1 else ''} {shown}{more}"

