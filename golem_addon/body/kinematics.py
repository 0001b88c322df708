"""Quaternions and forward kinematics on the LOA1 skeleton. Pure (numpy), vectorised.

Quaternions are arrays (..., 4) in (w, x, y, z) order, unit length. Rotation matrices act
on column vectors (``v' = M @ v``). Forward kinematics follows ``types.Pose``: a joint's
world rotation is its parent's times its local rotation, and every offset is the rest
offset rotated by the parent joint's world rotation.
"""

from __future__ import annotations

import numpy as np

from .skeleton import N_JOINTS, PARENTS, Skeleton

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def identity(*shape: int) -> np.ndarray:
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    return q


def normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def conjugate(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (apply b first, then a)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def from_axis_angle(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([np.cos(half), axis * np.sin(half)], axis=-1)


def to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to unit quaternions with w >= 0.

    Rotations of less than about 160 degrees (w > 0.17) take the direct formula from the
    trace; the others Shepperd's method (the largest component first), so every rotation
    is converted to full precision.
    """
    m = np.asarray(m, dtype=np.float64)
    t = 1.0 + m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]  # 4 w^2
    s = 2.0 * np.sqrt(np.maximum(t, 0.12))  # 4 w where the direct formula is used
    q = np.stack([0.25 * s, (m[..., 2, 1] - m[..., 1, 2]) / s,
                  (m[..., 0, 2] - m[..., 2, 0]) / s, (m[..., 1, 0] - m[..., 0, 1]) / s], -1)
    near_pi = t < 0.12
    if np.any(near_pi):
        q[near_pi] = _from_matrix_shepperd(m[near_pi])
    return normalize(q)


def _from_matrix_shepperd(m: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to unit quaternions with w >= 0 (any angle)."""
    # Shepperd's method, vectorised: pick the largest of w, x, y, z per matrix.
    t = np.stack(
        [
            1 + m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2],
            1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
            1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
            1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2],
        ],
        axis=-1,
    )
    k = np.argmax(t, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(t, k[..., None], -1)[..., 0], 1e-300)) * 2
    d21 = m[..., 2, 1] - m[..., 1, 2]
    d02 = m[..., 0, 2] - m[..., 2, 0]
    d10 = m[..., 1, 0] - m[..., 0, 1]
    s01 = m[..., 0, 1] + m[..., 1, 0]
    s02 = m[..., 0, 2] + m[..., 2, 0]
    s12 = m[..., 1, 2] + m[..., 2, 1]
    cands = np.stack(
        [
            np.stack([s / 4, d21 / s, d02 / s, d10 / s], -1),
            np.stack([d21 / s, s / 4, s01 / s, s02 / s], -1),
            np.stack([d02 / s, s01 / s, s / 4, s12 / s], -1),
            np.stack([d10 / s, s02 / s, s12 / s, s / 4], -1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(cands, k[..., None, None], -2)[..., 0, :]
    q = np.where(q[..., :1] < 0, -q, q)
    return normalize(q)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by quaternions q (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = q[..., 1:]
    w = q[..., :1]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def between(a, b) -> np.ndarray:
    """The shortest rotation taking direction a to direction b (..., 3)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    c = np.cross(a, b)
    d = np.sum(a * b, axis=-1, keepdims=True)
    q = np.concatenate([1.0 + d, c], axis=-1)
    # Opposite directions: rotate by pi about any axis perpendicular to a.
    opposite = (1.0 + d[..., 0]) < 1e-9
    if np.any(opposite):
        ref = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        perp = np.cross(a, ref)
        perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
        q = np.where(opposite[..., None], np.concatenate([np.zeros_like(d), perp], -1), q)
    return normalize(q)


def angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in radians, in [0, pi]."""
    w = np.abs(np.clip(np.asarray(q, dtype=np.float64)[..., 0], -1.0, 1.0))
    return 2.0 * np.arccos(w)


def slerp(a: np.ndarray, b: np.ndarray, t) -> np.ndarray:
    a = normalize(a)
    b = normalize(b)
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    t = np.asarray(t, dtype=np.float64)[..., None]
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(small, 1.0, sin))
    wb = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, sin))
    return normalize(wa * a + wb * b)


def world_rotations(rotations: np.ndarray) -> np.ndarray:
    """Local rotations (..., N_JOINTS, 4) to world rotations, following ``PARENTS``."""
    rotations = np.asarray(rotations, dtype=np.float64)
    world = np.empty_like(rotations)
    world[..., 0, :] = rotations[..., 0, :]
    for j in range(1, N_JOINTS):
        world[..., j, :] = multiply(world[..., PARENTS[j], :], rotations[..., j, :])
    return world


def forward_kinematics(skeleton: Skeleton, root_translation: np.ndarray,
                       rotations: np.ndarray) -> np.ndarray:
    """World joint centres (..., N_JOINTS, 3) of a pose (see ``types.Pose``).

    ``root_translation`` (..., 3) is the world position of humanoid_root; ``rotations``
    (..., N_JOINTS, 4) the local rotations. Batched over any leading axes.
    """
    world = world_rotations(rotations)
    offsets = skeleton.offsets()
    joints = np.empty(world.shape[:-1] + (3,))
    joints[..., 0, :] = root_translation
    for j in range(1, N_JOINTS):
        p = PARENTS[j]
        joints[..., j, :] = joints[..., p, :] + rotate(world[..., p, :], offsets[j])
    return joints


def local_from_world(world: np.ndarray) -> np.ndarray:
    """World rotations (..., N_JOINTS, 4) back to local rotations."""
    world = np.asarray(world, dtype=np.float64)
    local = np.empty_like(world)
    local[..., 0, :] = world[..., 0, :]
    local[..., 1:, :] = multiply(conjugate(world[..., PARENTS[1:], :]), world[..., 1:, :])
    return local
