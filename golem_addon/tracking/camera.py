"""A compact pinhole camera in OpenCV's convention (pure: numpy and OpenCV).

``x_cam = R @ X + t``; the camera looks along +z_cam with +y_cam down the image;
``(u, v, 1) ~ K @ x_cam`` before distortion; ``P = K @ [R | t]`` (3x4). World points are
metres in Golem's Z-up world. ``dist`` holds OpenCV's (k1, k2, p1, p2, k3).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


def _as(a, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != shape:
        arr = arr.reshape(shape)
    return arr


@dataclass(frozen=True)
class Camera:
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: tuple[int, int]  # (width, height) in pixels
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "K", _as(self.K, (3, 3)))
        object.__setattr__(self, "R", _as(self.R, (3, 3)))
        object.__setattr__(self, "t", _as(self.t, (3,)))
        object.__setattr__(self, "dist", np.asarray(self.dist, dtype=np.float64).ravel())
        object.__setattr__(self, "size", (int(self.size[0]), int(self.size[1])))
        # kept for ``rays`` (per frame): numpy.linalg.inv of a 3x3 wakes OpenBLAS's helper
        # threads, which then spin through the next frames
        object.__setattr__(self, "_kinv_t", np.linalg.inv(self.K).T)
        # (asked per frame by ``undistort`` and ``rays``: two numpy calls, each time)
        object.__setattr__(self, "_has_distortion", bool(np.any(self.dist != 0)))

    # --- construction -----------------------------------------------------------------
    @classmethod
    def look_at(
        cls,
        position,
        target,
        *,
        size: tuple[int, int] = (640, 480),
        hfov_deg: float = 60.0,
        up=(0.0, 0.0, 1.0),
        name: str = "",
    ) -> Camera:
        """A distortion-free camera at ``position`` looking at ``target`` (world Z up)."""
        c = np.asarray(position, dtype=np.float64)
        z = np.asarray(target, dtype=np.float64) - c
        z /= np.linalg.norm(z)
        x = np.cross(z, np.asarray(up, dtype=np.float64))
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("camera looks straight along 'up'; choose another up vector")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)  # image down
        R = np.stack([x, y, z])
        w, h = size
        f = 0.5 * w / np.tan(np.radians(hfov_deg) / 2)
        K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
        return cls(K=K, R=R, t=-R @ c, size=size, name=name)

    # --- derived ----------------------------------------------------------------------
    @property
    def P(self) -> np.ndarray:
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def centre(self) -> np.ndarray:
        return -self.R.T @ self.t

    @property
    def has_distortion(self) -> bool:
        return self._has_distortion

    # --- geometry ---------------------------------------------------------------------
    def to_camera(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        return X @ self.R.T + self.t

    def depth(self, X) -> np.ndarray:
        """Distance along the optical axis (positive in front of the camera)."""
        return self.to_camera(X)[..., 2]

    def project(self, X) -> np.ndarray:
        """World points (..., 3) to pixels (..., 2), with distortion when the model has it."""
        X = np.asarray(X, dtype=np.float64)
        shape = X.shape[:-1]
        pts = X.reshape(-1, 3)
        if self.has_distortion:
            rvec, _ = cv2.Rodrigues(self.R)
            uv, _ = cv2.projectPoints(pts, rvec, self.t, self.K, self.dist)
            uv = uv.reshape(-1, 2)
        else:
            xc = pts @ self.R.T + self.t
            with np.errstate(divide="ignore", invalid="ignore"):
                uv = (xc[:, :2] / xc[:, 2:3]) @ self.K[:2, :2].T + self.K[:2, 2]
        return uv.reshape(*shape, 2)

    def undistort(self, uv) -> np.ndarray:
        """Pixels (..., 2) to the pixels an ideal (distortion-free) camera with ``K`` sees."""
        uv = np.asarray(uv, dtype=np.float64)
        if not self.has_distortion:
            return uv
        shape = uv.shape
        out = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist, P=self.K)
        return out.reshape(shape)

    def rays(self, uv) -> np.ndarray:
        """Unit world directions of the rays through pixels (..., 2)."""
        uv = self.undistort(uv)
        ones = np.ones(uv.shape[:-1] + (1,))
        d = np.concatenate([uv, ones], axis=-1) @ self._kinv_t @ self.R
        # np.linalg.norm's own arithmetic, without its Python wrapper (called per frame)
        return d / np.sqrt(np.add.reduce(d * d, axis=-1, keepdims=True))

    # --- serialisation ----------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "image_size": list(self.size),
            "K": self.K.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "dist": self.dist.tolist(),
            "P": self.P.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        return cls(
            K=d["K"],
            R=d["R"],
            t=d["t"],
            size=tuple(d["image_size"]),
            dist=d.get("dist", np.zeros(5)),
            name=d.get("name", ""),
        )
