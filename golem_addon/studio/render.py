"""A numpy ray caster of analytic primitives, with a static textured room. Pure (numpy).

Each camera keeps its per-pixel ray directions (world, scaled so the ray parameter ``t`` is
the depth along the optical axis) and its background image, computed once. A frame is made
by intersecting each primitive only with the rays of the pixels inside its projected
bounding box (vectorised over those pixels), combining with a z-buffer, shading the winners
(Lambert + ambient) and writing them over the background. Surface points below the floor
(z < 0) are hidden by the floor. The ray through pixel (u, v) passes through the pixel
centre, so a pixel is "covered" by a primitive when its centre ray hits it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tracking.camera import Camera
from .body import LABELS, MATERIAL, Primitives

N_LABELS = len(LABELS)


@dataclass
class ViewRender:
    """One camera's render of one frame (before gain and noise)."""

    image: np.ndarray  # (H, W, 3) uint8 BGR, noise-free, camera gain applied
    labels: np.ndarray  # (H, W) uint8, LABELS index of the nearest primitive (0 none)
    unoccluded: np.ndarray  # (N_LABELS,) pixels each primitive covers alone (above floor)


def pixel_rays(camera: Camera) -> np.ndarray:
    """(H, W, 3) world ray directions with unit depth: ``X = C + t d`` has depth t."""
    w, h = camera.size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    uv = np.stack([u, v], axis=-1)
    if camera.has_distortion:
        uv = camera.undistort(uv)
    Kinv = np.linalg.inv(camera.K)
    dc = np.concatenate([uv, np.ones((h, w, 1))], axis=-1) @ Kinv.T  # camera frame, z = 1
    return dc @ camera.R  # rows: R^T dc


# --- textured room ------------------------------------------------------------------------
ROOM = {"back": 3.2, "side": 3.6, "ceiling": 3.0}  # back wall y, side walls |x|, ceiling z


def _hash_noise(i: np.ndarray, j: np.ndarray, seed: int) -> np.ndarray:
    """A deterministic pseudo-random value in [0, 1) per integer lattice cell."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663) ^ (seed * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return (h & 0xFFFF) / 65536.0


def _value_noise(x: np.ndarray, y: np.ndarray, scale: float, seed: int) -> np.ndarray:
    """Smooth value noise in [0, 1) with features of size ``scale`` (metres)."""
    xs, ys = x / scale, y / scale
    i0, j0 = np.floor(xs), np.floor(ys)
    fx, fy = xs - i0, ys - j0
    fx = fx * fx * (3 - 2 * fx)
    fy = fy * fy * (3 - 2 * fy)
    n00 = _hash_noise(i0, j0, seed)
    n10 = _hash_noise(i0 + 1, j0, seed)
    n01 = _hash_noise(i0, j0 + 1, seed)
    n11 = _hash_noise(i0 + 1, j0 + 1, seed)
    return (n00 * (1 - fx) + n10 * fx) * (1 - fy) + (n01 * (1 - fx) + n11 * fx) * fy


def _floor_texture(x, y, base):
    """Grey tiles (0.5 m) with dark grout, per-tile tone and a fine mottle."""
    tile = 0.5
    ti, tj = np.floor(x / tile), np.floor(y / tile)
    tone = 0.86 + 0.22 * _hash_noise(ti, tj, 11)
    fx, fy = x / tile - ti, y / tile - tj
    grout = (np.minimum(np.minimum(fx, 1 - fx), np.minimum(fy, 1 - fy)) < 0.02)
    mottle = 0.9 + 0.2 * _value_noise(x, y, 0.05, 3) * _value_noise(x, y, 0.21, 4)
    f = np.where(grout, 0.55, tone * mottle)
    col = f[..., None] * np.asarray(base, float)
    # a slight warm/cool variation between tiles
    col[..., 0] *= 0.97 + 0.06 * _hash_noise(ti, tj, 12)
    return col


def _wall_texture(s, z, base, seed):
    """Wallpaper: vertical panels, a stripe pattern, a skirting board and a few posters."""
    panel = 0.8
    pi = np.floor(s / panel)
    tone = 0.92 + 0.1 * _hash_noise(pi, np.zeros_like(pi), seed)
    stripes = 0.94 + 0.06 * (np.sin(s * 2 * np.pi / 0.09) > 0.3)
    mottle = 0.93 + 0.12 * _value_noise(s, z, 0.15, seed + 1)
    f = tone * stripes * mottle
    f = np.where(np.abs(s / panel - np.round(s / panel)) < 0.008, 0.7, f)
    col = f[..., None] * np.asarray(base, float)
    skirting = z < 0.12
    col[skirting] = np.array([90.0, 95.0, 100.0]) * (0.95 + 0.1 * _value_noise(
        s[skirting], z[skirting], 0.05, seed + 2))[..., None]
    # posters: coloured rectangles with inner stripes (textured, not flat)
    posters = [(-2.2, 1.3, 0.7, 0.9, (60, 110, 160)), (0.9, 1.5, 0.9, 0.6, (150, 120, 70)),
               (2.6, 1.1, 0.5, 0.7, (90, 70, 140))]
    for cx, cz, w, h, pc in posters:
        m = (np.abs(s - cx - 0.3 * seed) < w / 2) & (np.abs(z - cz) < h / 2)
        if np.any(m):
            band = 0.75 + 0.25 * (np.sin((z[m] - cz) * 40.0 + s[m] * 7.0) > 0)
            col[m] = np.asarray(pc, float) * band[..., None]
    return col


def room_background(camera: Camera, colours: dict, light_dir) -> tuple[np.ndarray, np.ndarray]:
    """Float background image (H, W, 3) BGR and the world hit points (H, W, 3) of the room."""
    d = pixel_rays(camera)
    c = camera.centre
    inf = np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d[..., 2] < 0, -c[2] / d[..., 2], inf)
        t_ceil = np.where(d[..., 2] > 0, (ROOM["ceiling"] - c[2]) / d[..., 2], inf)
        t_back = np.where(d[..., 1] > 0, (ROOM["back"] - c[1]) / d[..., 1], inf)
        t_right = np.where(d[..., 0] > 0, (ROOM["side"] - c[0]) / d[..., 0], inf)
        t_left = np.where(d[..., 0] < 0, (-ROOM["side"] - c[0]) / d[..., 0], inf)
        t_front = np.where(d[..., 1] < 0, (-ROOM["back"] - 1.5 - c[1]) / d[..., 1], inf)
    ts = np.stack([t_floor, t_ceil, t_back, t_right, t_left, t_front])
    which = np.argmin(ts, axis=0)
    t = np.min(ts, axis=0)
    p = c + t[..., None] * d
    img = np.zeros(d.shape)
    floor_col = colours["floor"]
    wall_col = colours["wall"]
    m = which == 0
    img[m] = _floor_texture(p[m][:, 0], p[m][:, 1], floor_col)
    m = which == 1
    img[m] = np.asarray(wall_col, float) * 1.05
    m = which == 2
    img[m] = _wall_texture(p[m][:, 0], p[m][:, 2], wall_col, 0)
    m = which == 3
    img[m] = _wall_texture(p[m][:, 1], p[m][:, 2], wall_col, 1) * 0.93
    m = which == 4
    img[m] = _wall_texture(-p[m][:, 1], p[m][:, 2], wall_col, 2) * 0.97
    m = which == 5
    img[m] = _wall_texture(p[m][:, 0], p[m][:, 2], wall_col, 3) * 0.9
    # soft lighting: brighter near the middle of the room, darker with distance
    r = np.hypot(p[..., 0], p[..., 1] - 0.5)
    img *= (1.05 - 0.12 * np.clip(r / 4.0, 0, 1))[..., None]
    return img, p


# --- ray casting --------------------------------------------------------------------------
def _bbox(camera: Camera, corners: np.ndarray) -> tuple[int, int, int, int] | None:
    """Pixel box (u0, v0, u1, v1), end exclusive, of world box corners (8, 3); None if off."""
    uv = camera.project(corners)
    if not np.all(np.isfinite(uv)) or np.any(camera.depth(corners) <= 0):
        return None
    w, h = camera.size
    u0 = max(0, int(np.floor(uv[:, 0].min())))
    v0 = max(0, int(np.floor(uv[:, 1].min())))
    u1 = min(w, int(np.ceil(uv[:, 0].max())) + 1)
    v1 = min(h, int(np.ceil(uv[:, 1].max())) + 1)
    if u1 <= u0 or v1 <= v0:
        return None
    return u0, v0, u1, v1


def _hit_ellipsoid(o, d, centre, axes, semi):
    """Depths t (n,) (inf for a miss) and normals (n, 3) of rays o + t d with an ellipsoid."""
    M = axes / semi[:, None]
    op = M @ (o - centre)
    dp = d @ M.T
    a = np.einsum("ij,ij->i", dp, dp)
    b = dp @ op
    c = op @ op - 1.0
    disc = b * b - a * c
    hit = disc > 0
    t = np.full(len(d), np.inf)
    t[hit] = (-b[hit] - np.sqrt(disc[hit])) / a[hit]
    t[t <= 0] = np.inf
    pp = op + t[:, None] * dp
    n = np.where(np.isfinite(t)[:, None], pp, 0.0) @ M
    return t, n


def _hit_sphere(o, d, s, r):
    os_ = o - s
    a = np.einsum("ij,ij->i", d, d)
    b = d @ os_
    c = os_ @ os_ - r * r
    disc = b * b - a * c
    t = np.full(len(d), np.inf)
    ok = disc > 0
    t[ok] = (-b[ok] - np.sqrt(disc[ok])) / a[ok]
    return t


def _hit_capsule(o, d, a, b, r):
    """Depths (n,) and normals (n, 3) of rays with the capsule segment a-b, radius r."""
    L = np.linalg.norm(b - a)
    w = (b - a) / L
    oa = o - a
    oa_p = oa - (oa @ w) * w
    d_w = d @ w
    d_p = d - d_w[:, None] * w
    A = np.maximum(np.einsum("ij,ij->i", d_p, d_p), 1e-12)
    B = d_p @ oa_p
    C = oa_p @ oa_p - r * r
    disc = B * B - A * C
    t = np.full(len(d), np.inf)
    ok = disc > 0
    t[ok] = (-B[ok] - np.sqrt(disc[ok])) / A[ok]
    y = (oa @ w) + t * d_w
    caps = np.nonzero(ok & ((y < 0) | (y > L)))[0]
    t[~ok | (t <= 0)] = np.inf
    if len(caps):
        s = np.where((y[caps] < 0)[:, None], a, b)  # the end cap the cylinder hit is beyond
        dc = d[caps]
        os_ = o - s
        aa = np.einsum("ij,ij->i", dc, dc)
        bb = np.einsum("ij,ij->i", dc, os_)
        cc = np.einsum("ij,ij->i", os_, os_) - r * r
        disc2 = bb * bb - aa * cc
        tc = np.full(len(caps), np.inf)
        okc = disc2 > 0
        tc[okc] = (-bb[okc] - np.sqrt(disc2[okc])) / aa[okc]
        tc[tc <= 0] = np.inf
        t[caps] = tc
    x = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    y = np.clip((x - a) @ w, 0.0, L)
    n = x - (a + y[:, None] * w)
    return t, n


def _ray_segment_distance(P: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray,
                          length: float = 10.0) -> np.ndarray:
    """Distances (n,) between the rays P + s d (s in [0, length], |d| = 1) and segment a-b."""
    e = b - a
    ee = e @ e
    de = d @ e
    w0 = P - a  # (n, 3)
    wd = w0 @ d
    we = w0 @ e
    den = ee - de * de  # |d| = 1
    s = (de * we - ee * wd) / den if den > 1e-12 else -wd  # parallel: any s works
    s = np.clip(s, 0.0, length)
    u = np.clip((we + s * de) / ee, 0.0, 1.0)
    s = np.clip(u * de - wd, 0.0, length)  # re-solve s for the clamped u
    diff = w0 + s[:, None] * d - u[:, None] * e
    return np.linalg.norm(diff, axis=1)


class ViewRenderer:
    """Renders primitives for one camera over its static background."""

    def __init__(self, camera: Camera, colours: dict, *, gain=(1.0, 1.0, 1.0),
                 ambient: float = 0.45, diffuse: float = 0.6, light_dir=(-0.35, -0.6, 0.72)):
        self.camera = camera
        self.gain = np.asarray(gain, dtype=np.float64)
        self.rays = pixel_rays(camera)
        self.centre = camera.centre
        self.ambient = float(ambient)
        self.diffuse = float(diffuse)
        ld = np.asarray(light_dir, dtype=np.float64)
        self.light = ld / np.linalg.norm(ld)
        bg, pts = room_background(camera, colours, self.light)
        self.background = np.clip(bg * self.gain + 0.5, 0, 255).astype(np.uint8)
        self.floor_pts = pts.astype(np.float32)
        self.is_floor = np.abs(pts[..., 2]) < 1e-6
        self.shadow = 0.0  # darkening of the floor in the performer's shadow (0: none)
        # Albedo per label (BGR), with the camera gain.
        alb = np.zeros((len(LABELS), 3))
        for i, name in enumerate(LABELS):
            if name in MATERIAL:
                alb[i] = colours[MATERIAL[name]]
        self.albedo = alb * self.gain

    def boxes(self, prims: Primitives) -> np.ndarray:
        """Pixel boxes (P, 4) u0, v0, u1, v1 (end exclusive) of the primitives, ellipsoids
        first; empty boxes (u1 <= u0) for primitives off the image or behind the camera."""
        cam = self.camera
        corners = prims.bounds()
        P = len(corners)
        flat = corners.reshape(-1, 3)
        xc = flat @ cam.R.T + cam.t
        if cam.has_distortion:
            uv = cam.project(flat)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                uv = (xc[:, :2] / xc[:, 2:3]) @ cam.K[:2, :2].T + cam.K[:2, 2]
        uv = uv.reshape(P, 8, 2)
        ok = np.all(xc[:, 2].reshape(P, 8) > 1e-6, axis=1) & np.all(np.isfinite(uv), (1, 2))
        w, h = cam.size
        lo = np.floor(np.nan_to_num(uv.min(axis=1), nan=0.0))
        hi = np.ceil(np.nan_to_num(uv.max(axis=1), nan=-1.0)) + 1
        box = np.stack([np.clip(lo[:, 0], 0, w), np.clip(lo[:, 1], 0, h),
                        np.clip(hi[:, 0], 0, w), np.clip(hi[:, 1], 0, h)], -1).astype(int)
        box[~ok] = 0
        return box

    def shadow_factor(self, prims: Primitives):
        """The performer's shadow on the floor: ``(box, factor)`` with the pixel box
        (u0, v0, u1, v1) and the per-pixel brightness factor (h, w) there, or None.

        Each floor pixel's point is tested with a ray towards the (directional) light
        against every primitive; the hard mask is softened a little (penumbra)."""
        L = self.light
        if self.shadow <= 0 or L[2] <= 0.05:
            return None
        corners = prims.bounds().reshape(-1, 3)
        flo = corners - (corners[:, 2:3] / L[2]) * L  # along the light onto z = 0
        cam = self.camera
        uv = cam.project(np.concatenate([flo, corners * [1, 1, 0]]))
        if not np.all(np.isfinite(uv)):
            return None
        w, h = cam.size
        u0, v0 = np.clip(np.floor(uv.min(0)).astype(int) - 2, 0, [w, h])
        u1, v1 = np.clip(np.ceil(uv.max(0)).astype(int) + 3, 0, [w, h])
        if u1 <= u0 or v1 <= v0:
            return None
        floor = self.is_floor[v0:v1, u0:u1]
        if not floor.any():
            return None
        P = self.floor_pts[v0:v1, u0:u1][floor].astype(np.float64)
        lit = np.ones(len(P), bool)
        for k in range(len(prims.ell_label)):
            M = prims.ell_axes[k] / prims.ell_semi[k][:, None]
            op = (P - prims.ell_centre[k]) @ M.T
            dp = M @ L
            a = dp @ dp
            b = op @ dp
            c = np.einsum("ij,ij->i", op, op) - 1.0
            disc = b * b - a * c
            lit &= ~((disc > 0) & (-b + np.sqrt(np.maximum(disc, 0.0)) > 0))
        for k in range(len(prims.cap_label)):
            lit &= _ray_segment_distance(P, L, prims.cap_a[k], prims.cap_b[k]) > prims.cap_r[k]
        mask = np.zeros(floor.shape, np.float32)
        mask[floor] = (~lit).astype(np.float32)
        import cv2

        k = max(3, int(round(w / 160)) * 2 + 1)
        mask = cv2.GaussianBlur(mask, (k, k), 0) * floor
        return (u0, v0, u1, v1), 1.0 - self.shadow * mask

    def render(self, prims: Primitives) -> ViewRender:
        cam = self.camera
        w, h = cam.size
        image = self.background.copy()
        sh = self.shadow_factor(prims)
        if sh is not None:
            (a0, b0, a1, b1), f = sh
            image[b0:b1, a0:a1] = np.clip(image[b0:b1, a0:a1] * f[..., None] + 0.5, 0,
                                          255).astype(np.uint8)
        labels = np.zeros((h, w), dtype=np.uint8)
        unocc = np.zeros(N_LABELS, dtype=np.int64)
        boxes = self.boxes(prims)
        valid = (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
        if not np.any(valid):
            return ViewRender(image, labels, unocc)
        U0, V0 = boxes[valid, 0].min(), boxes[valid, 1].min()
        U1, V1 = boxes[valid, 2].max(), boxes[valid, 3].max()
        rw = U1 - U0
        zbuf = np.full((V1 - V0) * rw, np.inf)
        lbuf = np.zeros((V1 - V0) * rw, dtype=np.uint8)
        sbuf = np.zeros((V1 - V0) * rw)
        o = self.centre
        n_ell = len(prims.ell_label)
        for k in np.nonzero(valid)[0]:
            u0, v0, u1, v1 = boxes[k]
            d = self.rays[v0:v1, u0:u1].reshape(-1, 3)
            if k < n_ell:
                t, n = _hit_ellipsoid(o, d, prims.ell_centre[k], prims.ell_axes[k],
                                      prims.ell_semi[k])
                label = prims.ell_label[k]
            else:
                c = k - n_ell
                t, n = _hit_capsule(o, d, prims.cap_a[c], prims.cap_b[c], prims.cap_r[c])
                label = prims.cap_label[c]
            t[o[2] + t * d[:, 2] < 0] = np.inf  # below the floor: the floor hides it
            hit = np.nonzero(np.isfinite(t))[0]
            if len(hit) == 0:
                continue
            unocc[label] += len(hit)
            bw = u1 - u0
            idx = (hit // bw + (v0 - V0)) * rw + (hit % bw + (u0 - U0))
            th = t[hit]
            win = th < zbuf[idx]
            if not np.any(win):
                continue
            idx = idx[win]
            nn = n[hit[win]]
            nn /= np.linalg.norm(nn, axis=1, keepdims=True)
            zbuf[idx] = th[win]
            lbuf[idx] = label
            sbuf[idx] = self.ambient + self.diffuse * np.maximum(nn @ self.light, 0.0)
        fg = np.nonzero(lbuf)[0]
        roi = image[V0:V1, U0:U1].reshape(-1, 3)
        roi[fg] = np.clip(self.albedo[lbuf[fg]] * sbuf[fg][:, None] + 0.5, 0, 255).astype(
            np.uint8)
        image[V0:V1, U0:U1] = roi.reshape(V1 - V0, rw, 3)
        labels[V0:V1, U0:U1] = lbuf.reshape(V1 - V0, rw)
        return ViewRender(image, labels, unocc)


class NoiseBank:
    """Cheap deterministic sensor noise: a pool of Gaussian values, read at seeded offsets."""

    def __init__(self, shape: tuple[int, int, int], sigma: float, seed: int):
        self.shape = shape
        self.size = int(np.prod(shape))
        self.sigma = float(sigma)
        self.seed = int(seed)
        rng = np.random.default_rng([self.seed, 7919])
        self.span = 1 << 16
        pool = rng.standard_normal(self.size + self.span, dtype=np.float32) * self.sigma
        self.pool = np.clip(np.rint(pool), -127, 127).astype(np.int16)

    def noise(self, frame: int, side: int) -> np.ndarray:
        rng = np.random.default_rng([self.seed, int(frame), int(side)])
        off = int(rng.integers(0, self.span))
        return self.pool[off:off + self.size].reshape(self.shape)

    def apply(self, image: np.ndarray, frame: int, side: int) -> np.ndarray:
        if self.sigma <= 0:
            return image
        out = image.astype(np.int16)
        out += self.noise(frame, side)
        np.clip(out, 0, 255, out=out)
        return out.astype(np.uint8)
