"""The typed results that flow down Golem's pipeline. Pure (numpy only).

frame pair -> per-view 2D observations -> 3D part positions -> pose

Conventions used everywhere:

* Images are ``(H, W, 3) uint8`` in OpenCV's BGR order. Pixel ``(u, v)``: ``u`` to the right,
  ``v`` down, the centre of the top-left pixel is ``(0, 0)``.
* The world is right-handed, Z up, metres, the floor at ``z = 0`` (Blender's frame). The
  performer's reference pose faces -Y, towards the cameras, so the performer's own left
  is +X and appears on the right of both images.
* Body parts are always indexed in the order of ``PARTS``. ``l_`` is the performer's own left.
* Per-part arrays put NaN where a value is unknown (a lost part has NaN coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

PARTS: tuple[str, ...] = ("head", "l_hand", "r_hand", "l_foot", "r_foot")
PART_INDEX: dict[str, int] = {name: i for i, name in enumerate(PARTS)}
N_PARTS = len(PARTS)
HEAD, L_HAND, R_HAND, L_FOOT, R_FOOT = range(N_PARTS)
HANDS = (L_HAND, R_HAND)
FEET = (L_FOOT, R_FOOT)
SIDES: tuple[str, str] = ("left", "right")


class PartState(IntEnum):
    """How a part's value was obtained this frame (written as its lower-case name)."""

    TRACKED = 0  # measured this frame
    PREDICTED = 1  # not measured (occluded, merged, one view only): predicted from history
    LOST = 2  # no usable value

    @property
    def label(self) -> str:
        return self.name.lower()

    @classmethod
    def parse(cls, text: str) -> PartState:
        try:
            return cls[text.strip().upper()]
        except KeyError:
            names = ", ".join(s.label for s in cls)
            raise ValueError(f"unknown part state {text!r}; expected one of {names}") from None


def _nan(*shape: int) -> np.ndarray:
    return np.full(shape, np.nan)


def _lost() -> np.ndarray:
    return np.full(N_PARTS, PartState.LOST, dtype=np.int8)


@dataclass(slots=True)
class FramePair:
    """Two synchronised images. Timestamps are seconds on one clock (capture or stream time)."""

    index: int
    left: np.ndarray
    right: np.ndarray
    t_left: float
    t_right: float

    @property
    def timestamp(self) -> float:
        return 0.5 * (self.t_left + self.t_right)

    @property
    def skew(self) -> float:
        """Right minus left capture time, seconds."""
        return self.t_right - self.t_left

    def view(self, side: int) -> np.ndarray:
        return self.left if side == 0 else self.right


@dataclass(slots=True)
class ViewObservation:
    """What the 2D tracker found in one image. Arrays are indexed by ``PARTS``."""

    index: int
    timestamp: float
    size: tuple[int, int]  # (width, height) of the analysed image
    centroids: np.ndarray = field(default_factory=lambda: _nan(N_PARTS, 2))  # px
    areas: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS))  # px, full-res units
    bboxes: np.ndarray = field(default_factory=lambda: _nan(N_PARTS, 4))  # x0, y0, x1, y1 px
    velocities: np.ndarray = field(default_factory=lambda: np.zeros((N_PARTS, 2)))  # px/frame
    states: np.ndarray = field(default_factory=_lost)  # PartState codes, int8
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(N_PARTS))  # 0..1
    # Parts sharing one merged region (hand over face, hands together) carry the same
    # non-negative group id; -1 when the part's region is its own.
    merged: np.ndarray = field(default_factory=lambda: np.full(N_PARTS, -1, dtype=np.int8))
    found: bool = False  # the performer's silhouette was found
    fraction_analysed: float = 0.0  # raw pixels read / pixels in the image
    coverage: float = 0.0  # share of the image the coarse silhouette covers (a stale
    # background makes it the whole image: ``pipeline.BackgroundWatch``)
    hot_spots: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # px
    debug: object | None = None  # intermediate layers for the overlay, only when asked for


@dataclass(slots=True)
class BodyPoints:
    """3D positions of the five parts in the world frame (metres)."""

    index: int
    timestamp: float
    positions: np.ndarray = field(default_factory=lambda: _nan(N_PARTS, 3))
    states: np.ndarray = field(default_factory=_lost)
    residuals: np.ndarray = field(default_factory=lambda: _nan(N_PARTS))  # reprojection, px


@dataclass(slots=True)
class Pose:
    """A solved body pose on the H-Anim LOA1 skeleton (``golem_addon.body.skeleton``).

    ``rotations[j]`` is joint j's rotation relative to its parent, as a unit quaternion
    (w, x, y, z), expressed in axes parallel to the world's at the rest pose: the world
    rotation of joint j is ``W[j] = W[parent] * rotations[j]`` and, with ``rest`` the rest
    joint centres, ``joints[c] = joints[j] + W[j] @ (rest[c] - rest[j])`` for each child c.
    The rest pose (all identity, ``root_translation == rest[0]``) is the skeleton's
    standing pose facing -Y.
    """

    index: int
    timestamp: float
    root_translation: np.ndarray  # (3,) world position of humanoid_root
    rotations: np.ndarray  # (n_joints, 4) quaternions w, x, y, z
    joints: np.ndarray  # (n_joints, 3) world joint centres
