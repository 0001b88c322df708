"""Stereo rig calibration and triangulation (pure: numpy and OpenCV).

Two camera models, one file format:

* **affine** (the paper's section 4.1): each camera is a 2x4 matrix ``A`` with
  ``(u, v) = A @ (X, Y, Z, 1)``, estimated by linear least squares from at least 4 known,
  non-coplanar 3D points and their pixel positions. Triangulation solves the 4-equation,
  3-unknown linear system of a labelled pair. Exact for parallel projection; a systematic
  error grows with the depth range of the scene.
* **projective** (beyond the paper): each camera is a full pinhole ``Camera`` (K, R, t and
  OpenCV distortion). From at least 6 known points: normalised DLT, then Levenberg-Marquardt
  on the reprojection error, then an RQ split of ``P`` into ``K [R | t]`` (K may keep a tiny
  skew: it is the exact P). From chessboard videos: OpenCV's ``findChessboardCorners`` +
  ``cornerSubPix``, ``calibrateCamera`` per camera (k1, k2, p1, p2), ``stereoCalibrate``
  for the right camera's pose relative to the left, and one board view lying on the floor
  for the world frame (see ``calibrate_board``). Triangulation: undistort, linear DLT, then
  Gauss-Newton on the reprojection error.

The calibration file (``Calibration.save``/``load_calibration``) is JSON::

    {"format": "golem-calibration", "version": 1, "model": "projective" | "affine",
     "created": ISO-8601 UTC, "world": text, "method": {"source": "points" | "board", ...},
     "cameras": {"left": CAM, "right": CAM}, "warnings": [text, ...]}

    CAM (projective) = {"image_size": [w, h], "rms_px": float, "K": 3x3, "R": 3x3,
                        "t": [3], "dist": [k1, k2, p1, p2, k3], "P": 3x4}
    CAM (affine)     = {"image_size": [w, h], "rms_px": float, "A": 2x4}

``rms_px`` is the camera's reprojection RMS on its calibration data. Loading checks every
field and raises ``CalibrationError`` naming the field, the camera side and the fix.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np

from ..atomic import write_text_atomic
from ..errors import CalibrationError
from .camera import Camera
from .types import SIDES

FORMAT = "golem-calibration"
VERSION = 1
MODELS = ("affine", "projective")
MIN_POINTS = {"affine": 4, "projective": 6}
RMS_WARN_PX = 1.0
WORLD_TEXT = "right-handed, Z up, metres, floor z = 0"
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
# A point set thinner than this fraction of its extent is treated as coplanar (collinear
# for the second axis): the DLT (and the affine fit) is then undetermined or ill-posed.
FLAT_RATIO = 0.01
MIN_BOARD_VIEWS = 5  # per camera, for calibrateCamera
MIN_STEREO_VIEWS = 3  # board seen by both cameras at once, for stereoCalibrate
MAX_BOARD_VIEWS = 40  # views handed to calibrateCamera (evenly spread over the video)


# --- the affine camera -------------------------------------------------------------------
@dataclass(frozen=True)
class AffineCamera:
    """The paper's affine camera: ``(u, v) = A @ (X, Y, Z, 1)``."""

    A: np.ndarray  # (2, 4)
    size: tuple[int, int]  # (width, height)
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "A", np.asarray(self.A, dtype=np.float64).reshape(2, 4))
        object.__setattr__(self, "size", (int(self.size[0]), int(self.size[1])))
        d = np.cross(self.A[0, :3], self.A[1, :3])
        object.__setattr__(self, "_direction", d / np.linalg.norm(d))
        # kept for ``ray_origins`` (per frame): pinv of a 3x3 wakes OpenBLAS's threads
        object.__setattr__(self, "_pinv_t", np.linalg.pinv(self.A[:, :3]).T)

    has_distortion = False

    def project(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        return X @ self.A[:, :3].T + self.A[:, 3]

    def undistort(self, uv) -> np.ndarray:
        return np.asarray(uv, dtype=np.float64)

    @property
    def direction(self) -> np.ndarray:
        """Unit direction of the (parallel) projection rays, pointing away from the camera
        in the sense of the right-handed image frame (u right, v down, rays forward)."""
        return self._direction.copy()

    def ray_origins(self, uv) -> np.ndarray:
        """The points (N, 3) of the rays through pixels uv (N, 2) nearest the origin."""
        return (np.asarray(uv, dtype=np.float64) - self.A[:, 3]) @ self._pinv_t

    def to_dict(self) -> dict:
        return {"name": self.name, "image_size": list(self.size), "A": self.A.tolist()}


# --- validation helpers ------------------------------------------------------------------
def _array(value, shape: tuple[int, ...], what: str, side: str | None,
           fix: str = "recalibrate or repair the file") -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"'{what}' is not a list of numbers.", fix, side=side) from None
    if arr.shape != shape:
        raise CalibrationError(
            f"'{what}' has shape {list(arr.shape)}, expected {list(shape)}.", fix, side=side)
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(f"'{what}' contains a non-finite number.", fix, side=side)
    return arr


def _size(value, what: str, side: str | None) -> tuple[int, int]:
    arr = _array(value, (2,), what, side)
    if np.any(arr < 1) or np.any(arr != np.round(arr)):
        raise CalibrationError(f"'{what}' must be two positive integers (width, height), got "
                               f"{arr.tolist()}.", "recalibrate or repair the file", side=side)
    return int(arr[0]), int(arr[1])


def _check_flat(xyz: np.ndarray, model: str) -> None:
    c = xyz - xyz.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    extent = s[0]
    if extent <= 0:
        raise CalibrationError("all calibration points are at the same place.",
                               "measure points spread over the whole capture volume")
    if s[1] < FLAT_RATIO * extent:
        raise CalibrationError(
            f"the {len(xyz)} calibration points are collinear: the {model} model cannot be "
            "determined from points on one line.",
            "add points off that line, at several heights and depths")
    if s[2] < FLAT_RATIO * extent:
        raise CalibrationError(
            f"the {len(xyz)} calibration points are coplanar (their thickness is "
            f"{100 * s[2] / extent:.2f}% of their extent): the {model} model cannot be "
            "determined from points in one plane.",
            "add points off that plane (e.g. at several heights, not only on the floor)")


def _check_plane_plus_one(xyz: np.ndarray) -> None:
    """The projective model needs two points off any plane holding the others: points on a
    plane fix 8 of a camera's 11 degrees of freedom (a homography), each point off it 2
    more, so one point off a plane leaves the camera undetermined (a fit that reprojects
    exactly and triangulates metres off)."""
    for i in range(len(xyz)):
        rest = np.delete(xyz, i, axis=0)
        c = rest - rest.mean(axis=0)
        s = np.linalg.svd(c, compute_uv=False)
        if s[2] < FLAT_RATIO * s[0]:
            raise CalibrationError(
                f"{len(xyz) - 1} of the {len(xyz)} calibration points are coplanar and only "
                f"point {i} lies off their plane: the projective model needs at least two "
                "points off it.",
                "add more points off that plane (e.g. at several heights, not only on the "
                "floor)")


def _check_inside(uv: np.ndarray, size: tuple[int, int], side: str) -> None:
    w, h = size
    bad = ~((uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5)
            & (uv[:, 1] <= h - 0.5))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise CalibrationError(
            f"calibration point {i} at pixel ({uv[i, 0]:.1f}, {uv[i, 1]:.1f}) is outside the "
            f"{w}x{h} image ({int(bad.sum())} point(s) outside).",
            "check the point's pixel coordinates and the image size", side=side)


def _rms(err: np.ndarray) -> float:
    """RMS of pixel error vectors (N, 2)."""
    return float(np.sqrt(np.mean(np.sum(err**2, axis=-1)))) if len(err) else 0.0


# --- per-camera fits ---------------------------------------------------------------------
def fit_affine(xyz, uv, size: tuple[int, int], name: str = "") -> tuple[AffineCamera, float]:
    """Least-squares 2x4 affine camera from >= 4 non-coplanar points; returns (camera, rms)."""
    xyz = np.asarray(xyz, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    H = np.hstack([xyz, np.ones((len(xyz), 1))])
    A, *_ = np.linalg.lstsq(H, uv, rcond=None)
    cam = AffineCamera(A.T, size, name)
    return cam, _rms(cam.project(xyz) - uv)


def _normaliser(pts: np.ndarray) -> np.ndarray:
    """Hartley's similarity: centroid to the origin, mean distance sqrt(dim)."""
    d = pts.shape[1]
    c = pts.mean(axis=0)
    s = math.sqrt(d) / max(np.mean(np.linalg.norm(pts - c, axis=1)), 1e-12)
    T = np.eye(d + 1)
    T[:d, :d] *= s
    T[:d, d] = -s * c
    return T


def _dlt(xyz: np.ndarray, uv: np.ndarray) -> np.ndarray:
    T3, T2 = _normaliser(xyz), _normaliser(uv)
    X = np.hstack([xyz, np.ones((len(xyz), 1))]) @ T3.T
    x = np.hstack([uv, np.ones((len(uv), 1))]) @ T2.T
    n = len(xyz)
    M = np.zeros((2 * n, 12))
    M[0::2, 0:4] = X
    M[0::2, 8:12] = -x[:, 0:1] * X
    M[1::2, 4:8] = X
    M[1::2, 8:12] = -x[:, 1:2] * X
    _, _, vt = np.linalg.svd(M)
    Pn = vt[-1].reshape(3, 4)
    P = np.linalg.inv(T2) @ Pn @ T3
    return P / np.linalg.norm(P)


def _project_P(P: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    h = xyz @ P[:, :3].T + P[:, 3]
    return h[..., :2] / h[..., 2:3]


def _refine_P(P: np.ndarray, xyz: np.ndarray, uv: np.ndarray, iters: int = 50) -> np.ndarray:
    """Levenberg-Marquardt on the 12 entries of P minimising the reprojection error."""
    X = np.hstack([xyz, np.ones((len(xyz), 1))])
    p = P.ravel().copy()

    def cost(p):
        return float(np.sum((_project_P(p.reshape(3, 4), xyz) - uv) ** 2))

    lam = 1e-3
    c = cost(p)
    for _ in range(iters):
        Pm = p.reshape(3, 4)
        w = X @ Pm[2]
        uvp = np.stack([X @ Pm[0], X @ Pm[1]], axis=1) / w[:, None]
        r = (uvp - uv).ravel()
        J = np.zeros((2 * len(X), 12))
        J[0::2, 0:4] = X / w[:, None]
        J[0::2, 8:12] = -uvp[:, 0:1] * X / w[:, None]
        J[1::2, 4:8] = X / w[:, None]
        J[1::2, 8:12] = -uvp[:, 1:2] * X / w[:, None]
        JtJ, g = J.T @ J, J.T @ r
        improved = False
        for _ in range(10):
            step = np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), -g)
            q = p + step
            q /= np.linalg.norm(q)
            cq = cost(q)
            if cq < c:
                improved = c - cq > 1e-14 * max(c, 1e-30)
                p, c, lam = q, cq, max(lam / 10, 1e-12)
                break
            lam *= 10
        if not improved:
            break
    return p.reshape(3, 4)


def decompose_P(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split P into K (upper triangular, positive diagonal, K[2,2] = 1), R (proper), t."""
    P = np.asarray(P, dtype=np.float64)
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    K, R = _rq(P[:, :3])
    D = np.diag(np.sign(np.diag(K)))
    K, R = K @ D, D @ R  # D @ D = I keeps K @ R
    t = np.linalg.solve(K, P[:, 3])
    s = K[2, 2]
    return K / s, R, t


def _rq(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    Pm = np.flipud(np.eye(3))
    q, r = np.linalg.qr((Pm @ M).T)
    return Pm @ r.T @ Pm, Pm @ q.T


def fit_projective(xyz, uv, size: tuple[int, int], name: str = "") -> tuple[Camera, float]:
    """Pinhole camera from >= 6 non-coplanar points: normalised DLT then LM refinement."""
    xyz = np.asarray(xyz, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    P = _refine_P(_dlt(xyz, uv), xyz, uv)
    K, R, t = decompose_P(P)
    cam = Camera(K=K, R=R, t=t, size=size, name=name)
    return cam, _rms(cam.project(xyz) - uv)


# --- the calibrated rig --------------------------------------------------------------------
@dataclass
class Calibration:
    """A calibrated stereo rig: two cameras (``Camera`` or ``AffineCamera``) in one world."""

    model: str
    cameras: tuple  # (left, right)
    rms: tuple[float, float]  # reprojection RMS per camera on the calibration data, px
    method: dict = field(default_factory=dict)
    created: str = ""
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self):
        if self.model not in MODELS:
            raise CalibrationError(f"unknown camera model {self.model!r}.",
                                   f"use one of {', '.join(MODELS)}")
        if not self.created:
            self.created = datetime.now(UTC).replace(microsecond=0).isoformat()
        self.rms = (float(self.rms[0]), float(self.rms[1]))
        for side, r in zip(SIDES, self.rms, strict=True):
            msg = (f"{side} camera: reprojection RMS is {r:.2f} px (above {RMS_WARN_PX:g} px): "
                   "3D positions will be less accurate; check the point measurements or "
                   "recalibrate")
            if r > RMS_WARN_PX and msg not in self.warnings:
                self.warnings.append(msg)
        self._prepare()

    def _prepare(self) -> None:
        L, R = self.cameras
        if self.model == "affine":
            M = np.vstack([L.A[:, :3], R.A[:, :3]])  # (4, 3)
            self._b0 = np.concatenate([L.A[:, 3], R.A[:, 3]])
            self._M = M
            self._pinv = np.linalg.pinv(M)
        else:
            self._P = np.stack([L.P, R.P])  # (2, 3, 4)
            self._tri = _TriangulationTerms(self._P)
            self._centres = (L.centre, R.centre)  # for ``ray`` (per frame)
        self._distorted = bool(L.has_distortion or R.has_distortion)
        # ``ray_floats``' terms per camera, as floats: the centre, K^-1' and R (the ideal
        # camera's, which a distorted camera's pixels reach through ``undistort_views``);
        # for the affine model A's last column, pinv(A[:, :3])' and the rays' direction
        if self.model == "affine":
            self._ray_terms = tuple(
                (tuple(cam.A[:, 3].tolist()), cam._pinv_t.tolist(),
                 tuple(cam.direction.tolist())) for cam in self.cameras)
        else:
            self._ray_terms = tuple(
                (tuple(c.tolist()), np.linalg.inv(cam.K).T.tolist(), cam.R.tolist())
                for cam, c in zip(self.cameras, self._centres, strict=True))

    # --- geometry ---------------------------------------------------------------------
    @property
    def sizes(self) -> tuple[tuple[int, int], tuple[int, int]]:
        return self.cameras[0].size, self.cameras[1].size

    def project(self, side: int, X) -> np.ndarray:
        """World points (..., 3) to pixels (..., 2) of camera ``side`` (0 left, 1 right)."""
        return self.cameras[side].project(X)

    def triangulate(self, uv_left, uv_right, refine: bool = True
                    ) -> tuple[np.ndarray, np.ndarray]:
        """3D points (N, 3) from pixel pairs (N, 2) and their reprojection residual (N,) px.

        The residual is the RMS over the two views of the reprojection distance. Rows with a
        NaN pixel give NaN. Projective: undistort, linear DLT, then ``refine`` Gauss-Newton.
        """
        ul = np.asarray(uv_left, dtype=np.float64).reshape(-1, 2)
        ur = np.asarray(uv_right, dtype=np.float64).reshape(-1, 2)
        if self.model == "affine":
            b = np.hstack([ul, ur]) - self._b0  # (N, 4)
            X = b @ self._pinv.T
            e = X @ self._M.T - b
            res = np.sqrt(0.5 * np.sum(e**2, axis=1))
            return X, res
        if self._distorted:
            ul = self.cameras[0].undistort(ul)
            ur = self.cameras[1].undistort(ur)
        return triangulate_projective(self._P, ul, ur, iterations=1 if refine else 0)

    @property
    def distorted(self) -> bool:
        """Whether a camera has lens distortion (its pixels need ``undistort_views``)."""
        return self._distorted

    def undistort_views(self, uv_left, uv_right) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (..., 2) of each view to those its ideal (distortion-free) camera sees:
        what ``triangulate_pairs`` and ``ray_floats`` take with ``ideal``. Once per frame
        for all of its points, where each use would undistort its own (NaN stays NaN)."""
        return self.cameras[0].undistort(uv_left), self.cameras[1].undistort(uv_right)

    def triangulate_pairs(self, uv: np.ndarray, finite: bool = False, ideal: bool = False
                          ) -> tuple[np.ndarray, np.ndarray]:
        """``triangulate`` for pixel pairs given as one array (N, 2 views, 2); ``finite``:
        the caller knows that no pixel is NaN (the check is skipped); ``ideal``: the pixels
        are already undistorted (``undistort_views``)."""
        if self.model == "affine":
            return self.triangulate(uv[:, 0], uv[:, 1])
        if self._distorted and not ideal:
            uv = np.stack([self.cameras[0].undistort(uv[:, 0]),
                           self.cameras[1].undistort(uv[:, 1])], axis=1)
            finite = False
        return _triangulate_uv(self._P, uv, 1, self._tri, finite)

    def ray(self, side: int, uv) -> tuple[np.ndarray, np.ndarray]:
        """Origins (N, 3) and unit directions (N, 3) of the rays through pixels (N, 2)."""
        cam = self.cameras[side]
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if self.model == "affine":
            origin = cam.ray_origins(uv)
            return origin, np.broadcast_to(cam.direction, origin.shape).copy()
        origin = np.empty((len(uv), 3))
        origin[:] = self._centres[side]  # (np.broadcast_to's Python wrapper costs more)
        return origin, cam.rays(uv)

    def ray_floats(self, side: int, uv: list, ideal: bool = False
                   ) -> tuple[list, list] | None:
        """``ray`` on plain floats for a few pixels uv (a list of (u, v)): the rays'
        origins and unit directions (lists of 3 floats each), the arithmetic of
        ``Camera.rays`` and ``AffineCamera.ray_origins`` in Python (a handful of rays:
        numpy's per-call cost would dominate). ``ideal``: the pixels are already
        undistorted (``undistort_views``); None for a distorted camera's raw pixels."""
        if not ideal and self.cameras[side].has_distortion:
            return None
        if self.model == "affine":
            (b0, b1), (p0, p1), d = self._ray_terms[side]
            return ([((u - b0) * p0[0] + (v - b1) * p1[0], (u - b0) * p0[1] + (v - b1) * p1[1],
                      (u - b0) * p0[2] + (v - b1) * p1[2]) for u, v in uv], [d] * len(uv))
        origin, (k0, k1, k2), (r0, r1, r2) = self._ray_terms[side]
        dirs = []
        for u, v in uv:
            # (u, v, 1) K^-1' R, normalised
            a0 = u * k0[0] + v * k1[0] + k2[0]
            a1 = u * k0[1] + v * k1[1] + k2[1]
            a2 = u * k0[2] + v * k1[2] + k2[2]
            d0 = a0 * r0[0] + a1 * r1[0] + a2 * r2[0]
            d1 = a0 * r0[1] + a1 * r1[1] + a2 * r2[1]
            d2 = a0 * r0[2] + a1 * r1[2] + a2 * r2[2]
            n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            dirs.append((d0 / n, d1 / n, d2 / n))
        return [origin] * len(uv), dirs

    # --- checks ----------------------------------------------------------------------
    def check_sizes(self, left: tuple[int, int], right: tuple[int, int]) -> None:
        """Raise ``CalibrationError`` unless the cameras in use have the calibrated sizes."""
        for side, have, want in zip(SIDES, (left, right), self.sizes, strict=True):
            have = (int(have[0]), int(have[1]))
            if have != tuple(want):
                raise CalibrationError(
                    f"the video is {have[0]}x{have[1]} but the calibration was made at "
                    f"{want[0]}x{want[1]}.",
                    f"set the camera to {want[0]}x{want[1]} or recalibrate at "
                    f"{have[0]}x{have[1]}", side=side)

    # --- file ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        cams = {}
        for side, cam, r in zip(SIDES, self.cameras, self.rms, strict=True):
            d = cam.to_dict()
            d["name"] = side
            d["rms_px"] = r
            cams[side] = d
        return {
            "format": FORMAT,
            "version": VERSION,
            "model": self.model,
            "created": self.created,
            "world": WORLD_TEXT,
            "method": self.method,
            "cameras": cams,
            "warnings": list(self.warnings),
        }

    def save(self, path) -> Path:
        """Write the file (through a temporary file beside it, renamed over the target, so
        a failed write never leaves a half-written calibration)."""
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(path, json.dumps(self.to_dict(), indent=2) + "\n")
        except OSError as err:
            raise CalibrationError(f"cannot write the calibration file {path}: "
                                   f"{err.strerror or err}.",
                                   "choose a writable location for the calibration file "
                                   "(golem calibrate: -o FILE)") from None
        return path

    @classmethod
    def from_dict(cls, d) -> Calibration:
        return _parse(d)


def triangulate_projective(P: np.ndarray, ul: np.ndarray, ur: np.ndarray,
                           iterations: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Linear triangulation with ideal cameras P (2, 3, 4), then Gauss-Newton steps.

    The linear step solves the inhomogeneous 4x3 DLT system (X_h[3] = 1) by its normal
    equations; each Gauss-Newton step minimises the sum of squared reprojection errors
    (one step from the DLT solution is converged to well below a micrometre for
    well-conditioned pairs). Rows with a NaN pixel give NaN. Written with a few batched
    array operations: it runs once per frame on a handful of points.
    """
    return _triangulate_uv(P, np.stack([ul, ur], axis=1), iterations)


class _TriangulationTerms:
    """Constant arrays of ``_triangulate_uv`` for cameras P (2, 3, 4), computed once.

    ``_triangulate_uv`` works on planes: each quantity is an array (k, N) whose row is one
    number of all N pixel pairs, so that nearly every step is one numpy operation on
    contiguous arrays of the same shape (numpy's cheapest kind of call: a broadcast or a
    strided operand costs it four times as much on arrays this small).

    ``basis_t`` (16, 9) gives the DLT's 4x4 Gram matrices (normal equations with the
    right-hand side, negated), one column per pixel pair, as ``basis_t @ c`` for the
    coefficients ``c = [u0^2, v0^2, u1^2, v1^2, u0, v0, u1, v1, 1]`` (9, N) of the pairs:
    the rows ``u p3 - p1`` and ``v p3 - p2`` of view k contribute
    ``(u^2 + v^2) p3 p3' - u (p3 p1' + p1 p3') - v (p3 p2' + p2 p3') + p1 p1' + p2 p2'``.
    ``proj_rows`` (8, 4) projects homogeneous points (4, N): the numerators of (u0, v0, u1,
    v1), then their denominators (w0, w0, w1, w1); ``gn_rows`` (32, 4) the same with both
    blocks repeated four times (the projections once for the residual and once per
    coordinate of the Jacobian, in the Jacobian's (coordinate, row) order).
    """

    def __init__(self, P: np.ndarray):
        P = np.asarray(P, dtype=np.float64)
        basis = np.zeros((9, 4, 4))  # coefficients u0^2, v0^2, u1^2, v1^2, u0, v0, u1, v1, 1
        for k in (0, 1):
            p1, p2, p3 = P[k]
            basis[2 * k] = basis[2 * k + 1] = np.outer(p3, p3)
            basis[4 + 2 * k] = -(np.outer(p3, p1) + np.outer(p1, p3))
            basis[5 + 2 * k] = -(np.outer(p3, p2) + np.outer(p2, p3))
            basis[8] += np.outer(p1, p1) + np.outer(p2, p2)
        basis[:, :3, 3] *= -1  # the right-hand side negated: the solution is +adj rhs / det
        self.basis_t = np.ascontiguousarray(basis.reshape(9, 16).T)  # (16, 9)
        num = P[:, :2].reshape(4, 4)  # the rows of u0, v0, u1, v1
        den = P[[0, 0, 1, 1], 2]  # their denominators' rows
        self.proj_rows = np.concatenate((num, den))
        self.gn_rows = np.concatenate((np.tile(num, (4, 1)), np.tile(den, (4, 1))))
        # the Jacobian's constants (coordinate c, row r): the row's and its denominator's
        # c-th coefficients
        self._num_c, self._den_c = num[:, :3].T.reshape(12, 1), den[:, :3].T.reshape(12, 1)
        self._planes: dict[int, tuple] = {}  # per N: the constant planes (``planes``)

    def planes(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The coefficients' last row (1, n) of ones and the Jacobian's constant planes
        (12, n) (see ``_triangulate_uv``), for n pairs (made once per n)."""
        c = self._planes.get(n)
        if c is None:
            c = self._planes[n] = (np.ones((1, n)), np.repeat(self._num_c, n, axis=1),
                                   np.repeat(self._den_c, n, axis=1))
        return c

    def coefficients(self, uv: np.ndarray) -> np.ndarray:
        """The DLT coefficients c (9, N) of pixel pairs uv (N, 2, 2) as planes (one
        concatenation: fewer numpy calls than filling an array row by row)."""
        n = len(uv)
        flat = uv.reshape(n, 4).T  # (u0, v0, u1, v1) planes
        return np.concatenate((flat * flat, flat, self.planes(n)[0]))


# Indices into the planes (16, N) of row-major 4x4 Gram matrices G (``_solve_gram``). The
# adjugate of G's 3x3 block (symmetric): adj[i, j] = G[i+1, j+1] G[i+2, j+2] - G[i+1, j+2]
# G[i+2, j+1] (indices mod 3; the rows of adj are cross products of the block's rows), as
# (factor, term, k, i) so that both terms' products are one multiplication, with i beyond
# 2 repeating adj[k, 0]; and the factors multiplying it: the right-hand side G[k, 3] for
# i < 3, the block's first row G[0, k] beyond (adj @ row 0 = det at index 0). Summed over
# k: adj @ rhs (= det x) in rows 0-2, det in the rows beyond. _ADJ7 and _FAC7 give det in
# four rows (x / det with a fourth row det / det = 1: the homogeneous point), _ADJ6 and
# _FAC6 in three.
_I3 = np.arange(3)
_ADJ_IDX = np.stack([4 * ((_I3[:, None] + di) % 3) + (_I3[None, :] + dj) % 3
                     for di, dj in ((1, 1), (2, 1), (2, 2), (1, 2))]).reshape(2, 2, 3, 3)
_ADJ7 = np.concatenate([_ADJ_IDX] + [_ADJ_IDX[..., :1]] * 4, axis=-1)  # (2, 2, 3, 7)
_FAC7 = np.concatenate([np.repeat((4 * _I3 + 3)[:, None], 3, axis=1),
                        np.repeat(_I3[:, None], 4, axis=1)], axis=1)  # (3, 7)
_ADJ6, _FAC6 = _ADJ7[..., :6].copy(), _FAC7[:, :6].copy()
# The Gauss-Newton Gram matrix of [J | e] (planes (4 columns, 4 rows, N)): the factors
# (a, r) and (b, r) of each entry (a, b), per row r: (2, 4 rows, 16 entries).
_GN_FACTORS = np.array([[[4 * a + r for a in range(4) for _ in range(4)] for r in range(4)],
                        [[4 * b + r for _ in range(4) for b in range(4)] for r in range(4)]])
_HALF4 = np.full(4, 0.5)


def _solve_gram(G: np.ndarray, adj_idx: np.ndarray = _ADJ6, fac_idx: np.ndarray = _FAC6
                ) -> np.ndarray:
    """x (3, N) solving G[:3, :3] x = G[:3, 3] for Gram matrices G given as planes (16, N)
    (row-major 4x4 each, symmetric positive definite block), in closed form:
    adj(G3) G[:3, 3] / det(G3); with ``_ADJ7``/``_FAC7`` the homogeneous (x, 1) (4, N).
    Every step is a whole-plane operation (``take`` gathers the factors; indexing with an
    index array costs three times more), where ``numpy.linalg.solve`` costs several
    microseconds of call overhead (and LAPACK) for a batch of tiny systems."""
    F = G.take(adj_idx, axis=0)  # (2 factors, 2 terms, 3, i, N)
    T = F[0] * F[1]
    s = (T[0] - T[1]) * G.take(fac_idx, axis=0)  # (3 k, i, N)
    num = s[0] + s[1]
    num += s[2]
    m = len(fac_idx[0]) - 3  # the rows of det
    return num[:m] / num[3:]


def _triangulate_uv(P: np.ndarray, uv: np.ndarray, iterations: int,
                    terms: _TriangulationTerms | None = None, finite: bool = False
                    ) -> tuple[np.ndarray, np.ndarray]:
    n = len(uv)
    tt = terms if terms is not None else _TriangulationTerms(P)
    bad = None
    if not finite:
        s = uv.sum()
        if s != s:  # a NaN pixel
            bad = np.isnan(uv).any(axis=(1, 2))
            uv = np.where(bad[:, None, None], 0.0, uv)
    # DLT: the normal equations of the rows u * p3 - p1, v * p3 - p2 of each view (X_h[3] = 1)
    c = tt.coefficients(uv)
    uvp = c[4:8]  # the pixels as planes (u0, v0, u1, v1)
    # (ndarray.dot: the matrix product without matmul's generalised-ufunc machinery)
    Xh = _solve_gram(tt.basis_t.dot(c), _ADJ7, _FAC7)  # (x, y, z, 1) planes
    if iterations:
        _, num_c, den_c = tt.planes(n)
        Je = np.empty((16, n))  # [J | e] as (column, row) planes
        J, e = Je[:12], Je[12:]
    for _ in range(iterations):
        # Gauss-Newton: d proj / dX = (P[:3] - proj * P3[:3]) / w per row (u or v of a
        # view), with the residual as a fourth column: one Gram matrix holds J'J and J'e
        h = tt.gn_rows.dot(Xh)  # 4 x the numerators, 4 x the denominators
        proj = h[:16] / h[16:]  # 4 x the projections (u0, v0, u1, v1)
        np.subtract(proj[:4], uvp, out=e)
        np.multiply(proj[4:], den_c, out=J)
        np.subtract(num_c, J, out=J)
        J /= h[20:]
        g = Je.take(_GN_FACTORS, axis=0)
        g = g[0] * g[1]  # (4 rows, 16 entries, N)
        G = g[0] + g[1]
        G += g[2]
        G += g[3]
        Xh[:3] -= _solve_gram(G)
    h = tt.proj_rows.dot(Xh)
    e = h[:4] / h[4:] - uvp
    e *= e
    res = np.sqrt(_HALF4.dot(e))  # RMS over the two views
    X = Xh[:3].T.copy()
    if bad is not None:
        X[bad] = np.nan
        res[bad] = np.nan
    return X, res


# --- calibration from known points ------------------------------------------------------
def calibrate_points(xyz, uv_left, uv_right, sizes, model: str = "projective",
                     source: str | None = None) -> Calibration:
    """Calibrate both cameras from known 3D points (N, 3) and their pixels (N, 2) per view.

    ``sizes`` = ((w, h) left, (w, h) right). Refuses too few points, collinear or coplanar
    points, pixels outside the image; warns (``Calibration.warnings``) when RMS > 1 px.
    """
    if model not in MODELS:
        raise CalibrationError(f"unknown camera model {model!r}.",
                               f"use --model {' or --model '.join(MODELS)}")
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    uvs = [np.asarray(u, dtype=np.float64).reshape(-1, 2) for u in (uv_left, uv_right)]
    n, need = len(xyz), MIN_POINTS[model]
    for side, uv in zip(SIDES, uvs, strict=True):
        if len(uv) != n:
            raise CalibrationError(f"{len(uv)} pixel positions for {n} 3D points.",
                                   "give each 3D point one pixel position in each view",
                                   side=side)
    if n < need:
        raise CalibrationError(
            f"{n} calibration point(s) given; the {model} model needs at least {need}.",
            f"measure at least {need} points (more, spread over the volume, is better)")
    if not (np.all(np.isfinite(xyz)) and all(np.all(np.isfinite(u)) for u in uvs)):
        raise CalibrationError("a calibration point has a non-finite coordinate.",
                               "fix or remove that point")
    distinct = len(np.unique(xyz, axis=0))
    if distinct < need:
        raise CalibrationError(
            f"{n} calibration points given, but only {distinct} distinct 3D positions (the "
            f"others repeat one); the {model} model needs at least {need}.",
            f"measure at least {need} different points (more, spread over the volume, is "
            "better)")
    _check_flat(xyz, model)
    if model == "projective":
        _check_plane_plus_one(xyz)
    sizes = tuple((int(s[0]), int(s[1])) for s in sizes)
    for side, uv, size in zip(SIDES, uvs, sizes, strict=True):
        _check_inside(uv, size, side)
    fit = fit_affine if model == "affine" else fit_projective
    fits = [fit(xyz, uv, size, side) for side, uv, size in zip(SIDES, uvs, sizes, strict=True)]
    method = {"source": "points", "n_points": n}
    if source:
        method["file"] = str(source)
    return Calibration(model=model, cameras=(fits[0][0], fits[1][0]),
                       rms=(fits[0][1], fits[1][1]), method=method)


def load_points(path) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple | None]:
    """Read a calibration point file: ``{"units": "m", "points": [{"xyz", "left", "right"}]}``.

    Optional ``"image_size": [w, h]`` (both cameras) or ``"image_sizes": {"left": [w, h],
    "right": [w, h]}``. Returns xyz (metres), uv_left, uv_right, sizes or None.
    """
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"calibration point file {path} does not exist.",
                               "check the path") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CalibrationError(f"cannot read calibration point file {path}: {err}.",
                               "give a JSON file with a 'points' list") from None
    if not isinstance(d, dict) or not isinstance(d.get("points"), list):
        raise CalibrationError(f"{path} has no 'points' list.",
                               'write {"units": "m", "points": [{"xyz": [x, y, z], '
                               '"left": [u, v], "right": [u, v]}, ...]}')
    units = d.get("units", "m")
    if units not in UNITS:
        raise CalibrationError(f"{path}: unknown units {units!r}.",
                               f"use one of {', '.join(UNITS)}")
    xyz, ul, ur = [], [], []
    for i, p in enumerate(d["points"]):
        try:
            xyz.append(_array(p["xyz"], (3,), f"points[{i}].xyz", None,
                              "give three numbers per point"))
            ul.append(_array(p["left"], (2,), f"points[{i}].left", None, "give [u, v]"))
            ur.append(_array(p["right"], (2,), f"points[{i}].right", None, "give [u, v]"))
        except (KeyError, TypeError):
            raise CalibrationError(f"{path}: point {i} lacks 'xyz', 'left' or 'right'.",
                                   "give every point its 3D position and both pixels") from None
    sizes = None
    if "image_sizes" in d:
        s = d["image_sizes"]
        sizes = tuple(_size(s.get(side) if isinstance(s, dict) else None,
                            f"image_sizes.{side}", side) for side in SIDES)
    elif "image_size" in d:
        s = _size(d["image_size"], "image_size", None)
        sizes = (s, s)
    n = len(xyz)
    xyz = np.array(xyz).reshape(n, 3) * UNITS[units]
    return xyz, np.array(ul).reshape(n, 2), np.array(ur).reshape(n, 2), sizes


# --- calibration from chessboard views -------------------------------------------------
def board_points(board: tuple[int, int], square: float) -> np.ndarray:
    """Inner-corner coordinates in the board frame, in OpenCV's detection order (cols fast)."""
    cols, rows = board
    g = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float64) * square
    return np.hstack([g, np.zeros((len(g), 1))])


# Image stretches (fx, fy) tried in turn when the board is not found as is: a board lying
# on the floor is seen at a grazing angle, its squares squashed vertically; stretching the
# image vertically restores their shape enough for the detector.
_DETECT_SCALES = ((1, 1), (1, 2), (1, 3), (2, 4), (2, 6))


def detect_board(image: np.ndarray, board: tuple[int, int], stretch: bool = True
                 ) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 2) of a chessboard in an image, or None if not found.

    OpenCV's ``findChessboardCorners`` (then ``findChessboardCornersSB``), on the image and,
    with ``stretch``, failing that, on vertically stretched copies of it (for the board
    lying on the floor, seen at a grazing angle); ``cornerSubPix`` with a window scaled to
    the squares' size. An image without a board costs about 0.2 s at 640x480 without
    ``stretch`` and about 3 s with it (the stretched copies are up to 1280x2880), so
    callers stretch only where the floor view is expected. The corners are returned in a
    canonical order: rows of ``board[0]`` corners running left to right in the image, rows
    ordered top to bottom, so that two cameras looking at the same board from the same side
    label it alike.
    """
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    cols, rows = int(board[0]), int(board[1])
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    c = None
    for fx, fy in _DETECT_SCALES if stretch else _DETECT_SCALES[:1]:
        g = gray if (fx, fy) == (1, 1) else cv2.resize(gray, None, fx=fx, fy=fy,
                                                        interpolation=cv2.INTER_CUBIC)
        ok, corners = cv2.findChessboardCorners(g, (cols, rows), flags=flags)
        if not ok:
            ok, corners = cv2.findChessboardCornersSB(g, (cols, rows), flags=0)
        if ok:
            c = corners.reshape(rows, cols, 2)
            break
    if c is None:
        return None
    step = np.median(np.linalg.norm(np.diff(c, axis=0), axis=-1))
    step = min(step, np.median(np.linalg.norm(np.diff(c, axis=1), axis=-1)))
    win = int(np.clip(0.4 * step, 2, 7))
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    c = cv2.cornerSubPix(g, c.reshape(-1, 1, 2).astype(np.float32), (win, win), (-1, -1),
                         crit).reshape(rows, cols, 2).astype(np.float64)
    c /= np.array([fx, fy], dtype=np.float64)
    c += np.array([(1 - fx) / (2 * fx), (1 - fy) / (2 * fy)])  # pixel-centre convention
    if np.mean(c[:, -1, 0] - c[:, 0, 0]) < 0:  # rows run right to left
        c = c[:, ::-1]
    if np.mean(c[-1, :, 1] - c[0, :, 1]) < 0:  # rows ordered bottom to top
        c = c[::-1]
    return c.reshape(-1, 2)


def _kabsch(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (proper) and translation t minimising sum |R a + t - b|^2."""
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cb - R @ ca


def _board_pose(obj, left, right, Ks, dists, Rlr, Tlr) -> tuple[np.ndarray, np.ndarray]:
    """Board-to-left-camera pose of one view: from both cameras when both saw the board
    (its corners triangulated by the calibrated pair, then a rigid fit of the board model,
    far steadier than one camera's PnP for a board seen at a grazing angle), else PnP."""
    if left is not None and right is not None:
        ul = cv2.undistortPoints(left.reshape(-1, 1, 2), Ks[0], dists[0]).reshape(-1, 2)
        ur = cv2.undistortPoints(right.reshape(-1, 1, 2), Ks[1], dists[1]).reshape(-1, 2)
        P = np.stack([np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([Rlr, Tlr[:, None]])])
        X, _ = triangulate_projective(P, ul, ur, iterations=1)
        return _kabsch(obj, X)
    if left is not None:
        _, rvec, tvec = cv2.solvePnP(obj, left, Ks[0], dists[0])
        return cv2.Rodrigues(rvec)[0], tvec.ravel()
    _, rvec, tvec = cv2.solvePnP(obj, right, Ks[1], dists[1])
    Rb, tb = cv2.Rodrigues(rvec)[0], tvec.ravel()
    return Rlr.T @ Rb, Rlr.T @ (tb - Tlr)


def _floor_transform(obj: np.ndarray, Rb: np.ndarray, tb: np.ndarray, K: np.ndarray,
                     board: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """World-from-board map ``X_w = S X_b - o`` for the floor view (see
    ``calibrate_board``), given the board's pose (Rb, tb) in the left camera."""
    cols, _ = board
    # Board x axis (along the `cols` corners) as seen in the left image: make it point right.
    ends = (obj[[0, cols - 1]] @ Rb.T + tb) @ K.T
    sx = 1.0 if ends[1, 0] / ends[1, 2] >= ends[0, 0] / ends[0, 2] else -1.0
    sz = 1.0 if (-Rb.T @ tb)[2] > 0 else -1.0  # board z towards the camera = up
    S = np.diag([sx, sx * sz, sz])  # a proper rotation (det +1)
    o = (obj @ S).min(axis=0)  # the front-left inner corner goes to the origin
    o[2] = 0.0
    return S, o


def calibrate_board(left_views: Sequence[np.ndarray | None],
                    right_views: Sequence[np.ndarray | None],
                    board: tuple[int, int], square: float, size: tuple[int, int] | None = None,
                    floor_view: int = 0, sizes=None, source: dict | None = None) -> Calibration:
    """Projective calibration from chessboard corners detected in synchronised views.

    ``left_views``/``right_views``: per view index, the corners (N, 2) from ``detect_board``
    or None where the board was not found (see ``detect_board_views``). ``sizes`` =
    ((w, h) left, (w, h) right) (``size`` if both are the same).

    The world frame comes from view ``floor_view``, in which the board lies flat on the
    floor: +X runs along the board's first pattern dimension (the ``board[0]`` corners of
    a row, e.g. the 9 of 9x6), signed to point right in the left image (increasing u); +Z
    is the board's normal on the cameras' side (up); +Y = Z x X (away from the cameras);
    the origin is the inner corner with the smallest X and Y, i.e. the front-left inner
    corner as seen from the cameras. Metres. (The studio's floor board follows the same
    convention: its corner (0, 0) at the origin, its x along +X.)
    """
    sizes = sizes or (size, size)
    if sizes[0] is None:
        raise CalibrationError("image size unknown.", "pass the views' image size")
    sizes = tuple((int(s[0]), int(s[1])) for s in sizes)
    n_views = len(left_views)
    if len(right_views) != n_views:
        raise CalibrationError(f"{n_views} left views but {len(right_views)} right views.",
                               "give synchronised board videos of the same length")
    if not (0 <= floor_view < n_views):
        raise CalibrationError(f"floor view {floor_view} is not among the {n_views} views.",
                               f"choose a floor frame between 0 and {n_views - 1}")
    if not (square > 0):
        raise CalibrationError(f"square size {square} is not positive.",
                               "give the chessboard square's side in metres, e.g. 0.06")
    obj = board_points(board, square)
    found = [[i for i, c in enumerate(v) if c is not None] for v in (left_views, right_views)]
    Ks, dists, rmss = [], [], []
    for side, views, idx, sz in zip(SIDES, (left_views, right_views), found, sizes, strict=True):
        if len(idx) < MIN_BOARD_VIEWS:
            raise CalibrationError(
                f"the {board[0]}x{board[1]} board was found in {len(idx)} of {n_views} views; "
                f"calibration needs at least {MIN_BOARD_VIEWS}.",
                "film the whole board, sharp and well lit, in more poses (tilted, near and "
                "far), and check --board counts inner corners", side=side)
        use = _spread(idx, MAX_BOARD_VIEWS, keep=floor_view)
        rms, K, dist, _, _ = cv2.calibrateCamera(
            [obj.astype(np.float32)] * len(use), [views[i].astype(np.float32) for i in use],
            sz, None, None, flags=cv2.CALIB_FIX_K3)
        Ks.append(K)
        dists.append(dist.ravel())
        rmss.append(float(rms))
    both = [i for i in found[0] if i in set(found[1])]
    if len(both) < MIN_STEREO_VIEWS:
        raise CalibrationError(
            f"the board was seen by both cameras at once in {len(both)} "
            f"view{'' if len(both) == 1 else 's'}; the stereo "
            f"pose needs at least {MIN_STEREO_VIEWS}.",
            "film the board where both cameras see all of it")
    use = _spread(both, MAX_BOARD_VIEWS, keep=floor_view)
    stereo_rms, *_, Rlr, Tlr, _, _ = cv2.stereoCalibrate(
        [obj.astype(np.float32)] * len(use),
        [left_views[i].astype(np.float32) for i in use],
        [right_views[i].astype(np.float32) for i in use],
        Ks[0], dists[0], Ks[1], dists[1], sizes[0], flags=cv2.CALIB_FIX_INTRINSIC)
    Tlr = Tlr.ravel()
    # World frame from the floor view.
    fl, fr = left_views[floor_view], right_views[floor_view]
    if fl is None and fr is None:
        raise CalibrationError(
            f"the board was not found in floor view {floor_view}, which defines the world "
            "frame.", "choose a view where the board lies flat on the floor and is seen "
            "whole (--floor-frame N)")
    Rb, tb = _board_pose(obj, fl, fr, Ks, dists, Rlr, Tlr)
    S, o = _floor_transform(obj, Rb, tb, Ks[0], board)
    R_l = Rb @ S.T  # x_l = Rb S^T (X_w + o) + tb
    t_l = tb + R_l @ o
    R_r, t_r = Rlr @ R_l, Rlr @ t_l + Tlr
    cams = (Camera(K=Ks[0], R=R_l, t=t_l, size=sizes[0], dist=dists[0], name="left"),
            Camera(K=Ks[1], R=R_r, t=t_r, size=sizes[1], dist=dists[1], name="right"))
    method = {"source": "board", "board": [int(board[0]), int(board[1])],
              "square_m": float(square), "views": n_views,
              "views_found": {"left": len(found[0]), "right": len(found[1])},
              "views_both": len(both), "floor_view": int(floor_view),
              "stereo_rms_px": float(stereo_rms),
              "world_origin": "front-left inner corner of the floor board seen from the "
                              "cameras; +X along the board's first dimension, pointing "
                              "right in the left image; +Z up; +Y away from the cameras"}
    if source:
        method.update(source)
    return Calibration(model="projective", cameras=cams, rms=tuple(rmss), method=method)


def detect_board_views(pairs: Iterable, board: tuple[int, int], floor_view: int | None = 0
                       ) -> tuple[list, list, tuple | None]:
    """Detect the board in each (left, right) image pair; returns corner lists and sizes.

    Only view ``floor_view`` (the board on the floor, ``calibrate_board``'s world) is also
    searched in stretched copies (``detect_board``); None stretches every view."""
    left, right, sizes = [], [], None
    for i, (pl, pr) in enumerate(pairs):
        if sizes is None:
            sizes = ((pl.shape[1], pl.shape[0]), (pr.shape[1], pr.shape[0]))
        stretch = floor_view is None or i == floor_view
        left.append(detect_board(pl, board, stretch))
        right.append(detect_board(pr, board, stretch))
    return left, right, sizes


def _spread(idx: list[int], k: int, keep: int | None = None) -> list[int]:
    if len(idx) <= k:
        return list(idx)
    pick = [idx[int(round(j))] for j in np.linspace(0, len(idx) - 1, k)]
    if keep is not None and keep in idx and keep not in pick:
        pick[0] = keep
    return sorted(set(pick))


# --- loading and validation -------------------------------------------------------------
def load_calibration(path, sizes=None) -> Calibration:
    """Read and validate a calibration file; ``sizes`` checks the cameras in use."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"calibration file {path} does not exist.",
                               "run 'golem calibrate points' or 'golem calibrate board' "
                               "first, or check the path") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CalibrationError(f"cannot read calibration file {path}: {err}.",
                               "give a file written by 'golem calibrate'") from None
    calib = _parse(d)
    if sizes is not None:
        calib.check_sizes(*sizes)
    return calib


def _parse(d) -> Calibration:
    fix = "give a file written by 'golem calibrate'"
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise CalibrationError(f"not a Golem calibration file ('format' is not {FORMAT!r}).",
                               fix)
    if d.get("version") != VERSION:
        raise CalibrationError(f"calibration file version {d.get('version')!r} is not "
                               f"supported (this Golem reads version {VERSION}).",
                               "recalibrate with this version of Golem")
    model = d.get("model")
    if model not in MODELS:
        raise CalibrationError(f"'model' is {model!r}; expected one of {', '.join(MODELS)}.",
                               fix)
    cams_d = d.get("cameras")
    if not isinstance(cams_d, dict):
        raise CalibrationError("'cameras' is missing." if cams_d is None else
                               "'cameras' is not an object with 'left' and 'right'.", fix)
    cams, rms = [], []
    for side in SIDES:
        c = cams_d.get(side)
        if not isinstance(c, dict):
            raise CalibrationError(f"'cameras.{side}' is missing.", fix, side=side)
        cams.append(_parse_camera(c, model, side))
        r = c.get("rms_px")
        if not isinstance(r, int | float) or not math.isfinite(r) or r < 0:
            raise CalibrationError(f"'cameras.{side}.rms_px' must be a non-negative number.",
                                   fix, side=side)
        rms.append(float(r))
    method = d.get("method", {})
    warnings = d.get("warnings", [])
    return Calibration(model=model, cameras=tuple(cams), rms=tuple(rms),
                       method=method if isinstance(method, dict) else {},
                       created=str(d.get("created", "")),
                       warnings=[str(w) for w in warnings] if isinstance(warnings, list) else [])


def _parse_camera(c: dict, model: str, side: str):
    pre = f"cameras.{side}"
    fix = "recalibrate or repair the file"
    size = _size(c.get("image_size"), f"{pre}.image_size", side)
    if model == "affine":
        A = _array(c.get("A"), (2, 4), f"{pre}.A", side)
        s = np.linalg.svd(A[:, :3], compute_uv=False)
        if s[1] <= 1e-9 * max(s[0], 1e-300):
            raise CalibrationError(f"'{pre}.A' is degenerate (rank < 2).", fix, side=side)
        return AffineCamera(A, size, side)
    K = _array(c.get("K"), (3, 3), f"{pre}.K", side)
    R = _array(c.get("R"), (3, 3), f"{pre}.R", side)
    t = _array(c.get("t"), (3,), f"{pre}.t", side)
    dist = None
    if isinstance(c.get("dist", []), list):
        try:
            dist = np.asarray(c.get("dist", [0.0] * 5), dtype=np.float64)
        except (TypeError, ValueError):  # not numbers, or ragged
            dist = None
    if dist is None or dist.ndim != 1 or dist.size not in (4, 5, 8, 12, 14) or \
            not np.all(np.isfinite(dist)):
        raise CalibrationError(f"'{pre}.dist' must be 4, 5, 8, 12 or 14 finite numbers "
                               "(OpenCV's distortion coefficients).", fix, side=side)
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise CalibrationError(f"'{pre}.K' has a non-positive focal length "
                               f"(fx={K[0, 0]:g}, fy={K[1, 1]:g}).", fix, side=side)
    if not (np.allclose(K[2], [0, 0, 1]) and abs(K[1, 0]) + abs(K[2, 0]) + abs(K[2, 1]) == 0):
        raise CalibrationError(f"'{pre}.K' is not an upper-triangular intrinsic matrix with "
                               "K[2] = [0, 0, 1].", fix, side=side)
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
        raise CalibrationError(f"'{pre}.R' is not a proper rotation (orthonormal, det +1).",
                               fix, side=side)
    cam = Camera(K=K, R=R, t=t, size=size, dist=dist, name=side)
    if "P" in c:
        P = _array(c["P"], (3, 4), f"{pre}.P", side)
        if not np.allclose(P, cam.P, rtol=1e-6, atol=1e-6 * np.abs(cam.P).max()):
            raise CalibrationError(f"'{pre}.P' disagrees with K [R | t].",
                                   "remove 'P' (it is derived) or recalibrate", side=side)
    return cam
