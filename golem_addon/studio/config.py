"""The studio's configuration and its two cameras. Pure (numpy).

The set-up follows the paper: two cameras about 4 m from the performer and 4 m from each
other, 1.3 m above the floor, looking at (0, 0, 0.9); the capture floor is the 3 x 3 m square
centred at the origin. The left camera is the one at -X. The horizontal field of view
(``StudioConfig.hfov_deg``, 80 degrees) is chosen so that the whole performer stays in both
images anywhere on that floor (``tests/test_studio.py`` checks the four corners).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..tracking.camera import Camera

# Colours are BGR (OpenCV order), 0-255, the surface's albedo under full light.
DEFAULT_COLOURS: dict[str, tuple[int, int, int]] = {
    "skin": (130, 165, 222),  # a light skin tone (RGB 222, 165, 130)
    "shirt": (165, 80, 40),  # blue long-sleeved shirt (RGB 40, 80, 165)
    "pants": (62, 52, 48),  # charcoal trousers
    "shoes": (50, 150, 30),  # green shoes (RGB 30, 150, 50): unlike pants, floor and skin
    "floor": (128, 132, 134),  # grey tiles
    "wall": (188, 182, 170),  # pale grey-blue walls
    "marker": (230, 40, 230),  # calibration markers: magenta, flat (unlit)
}

FLOOR_HALF = 1.5  # the capture floor is [-1.5, 1.5] x [-1.5, 1.5] m


@dataclass(frozen=True)
class StudioConfig:
    """Everything that determines a take (with the motion name and duration).

    ``background_frames``, ``reference_frames`` and ``transition_frames`` are counts of
    frames (at ``fps``): empty room, performer standing in the reference pose, and the
    smooth blend from the reference pose into the motion.
    """

    size: tuple[int, int] = (640, 480)  # (width, height) px
    fps: float = 30.0
    seed: int = 0
    noise_sigma: float = 2.0  # Gaussian sensor noise, grey levels (per channel)
    gain_right: float = 1.04  # the right camera's overall gain relative to the left
    cast_right: tuple[float, float, float] = (1.02, 1.0, 0.98)  # right camera's B, G, R cast
    colours: dict[str, tuple[int, int, int]] = field(
        default_factory=lambda: dict(DEFAULT_COLOURS))
    background_frames: int = 20
    reference_frames: int = 30
    transition_frames: int = 15
    height: float = 1.75  # performer height for procedural motions (mocap: the subject's)
    hfov_deg: float = 80.0
    baseline: float = 4.0  # distance between the two cameras, m
    camera_distance: float = 4.0  # each camera's distance from the target point, m
    camera_height: float = 1.3
    target: tuple[float, float, float] = (0.0, 0.0, 0.9)
    ambient: float = 0.45  # Lambert shading: ambient + diffuse * max(0, n . light)
    diffuse: float = 0.6
    light_dir: tuple[float, float, float] = (-0.35, -0.6, 0.72)  # towards the light
    shadow: float = 0.0  # floor darkening in the performer's shadow (0 none, e.g. 0.35)
    occlusion_threshold: float = 0.8  # occluded when visible < this x unoccluded pixels
    keep_labels: bool = True  # keep per-pixel primitive label maps in the take

    def __post_init__(self):
        object.__setattr__(self, "size", (int(self.size[0]), int(self.size[1])))
        cols = dict(DEFAULT_COLOURS)
        cols.update({k: tuple(int(c) for c in v) for k, v in dict(self.colours).items()})
        object.__setattr__(self, "colours", cols)
        if self.size[0] < 16 or self.size[1] < 12:
            raise ValueError(f"image size {self.size} is too small (at least 16x12)")
        if self.fps <= 0:
            raise ValueError(f"fps must be positive, got {self.fps}")

    def replace(self, **changes) -> StudioConfig:
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["size"] = list(self.size)
        d["colours"] = {k: list(v) for k, v in self.colours.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> StudioConfig:
        known = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in known}
        for k in ("size", "cast_right", "target", "light_dir"):
            if k in kw:
                kw[k] = tuple(kw[k])
        if "colours" in kw:
            kw["colours"] = {k: tuple(v) for k, v in kw["colours"].items()}
        return cls(**kw)


def camera_positions(config: StudioConfig) -> tuple[np.ndarray, np.ndarray]:
    """World centres of the left (-X) and right (+X) cameras."""
    tx, ty, _ = config.target
    half = 0.5 * config.baseline
    dy = np.sqrt(max(config.camera_distance ** 2 - half ** 2, 1e-6))
    left = np.array([tx - half, ty - dy, config.camera_height])
    right = np.array([tx + half, ty - dy, config.camera_height])
    return left, right


def studio_cameras(config: StudioConfig | None = None) -> tuple[Camera, Camera]:
    """The (left, right) cameras of the studio: left at -X, right at +X, OpenCV convention."""
    config = config or StudioConfig()
    cl, cr = camera_positions(config)
    kw = dict(size=config.size, hfov_deg=config.hfov_deg)
    return (Camera.look_at(cl, config.target, name="left", **kw),
            Camera.look_at(cr, config.target, name="right", **kw))
