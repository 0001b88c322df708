"""The IK geometry of one frame in plain Python floats (live use). Pure, no numpy in the loop.

``BodySolver._solve_arrays`` (``ik.py``) is the reference: the same steps, vectorised over
the frames of a take. For a single frame numpy's per-call overhead (about a microsecond a
call, a few hundred calls) would dominate, so the live path runs this transcription on
tuples instead; ``tests/test_ik.py`` checks the two agree to 1e-9 on studio and random
frames. Keep them in step: change both or neither.

Vectors are 3-tuples, matrices 9-tuples in row-major order, quaternions (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .skeleton import JOINT_INDEX, N_JOINTS

VL5 = JOINT_INDEX["vl5"]


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(a, k):
    return (a[0] * k, a[1] * k, a[2] * k)


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _mv(m, v):
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


def _mtv(m, v):
    """Transpose(m) @ v."""
    return (m[0] * v[0] + m[3] * v[1] + m[6] * v[2], m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
            m[2] * v[0] + m[5] * v[1] + m[8] * v[2])


def _mm(a, b):
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8)


def _frame(a, n):
    """Matrix with columns a, n, a x n."""
    c = _cross(a, n)
    return (a[0], n[0], c[0], a[1], n[1], c[1], a[2], n[2], c[2])


def _frame_t(a, n):
    """Transpose of ``_frame(a, n)``: rows a, n, a x n."""
    return (*a, *n, *_cross(a, n))


def _quat(m):
    """Rotation matrix to a unit quaternion with w >= 0, as ``kinematics.from_matrix``."""
    t = 1.0 + m[0] + m[4] + m[8]
    if t >= 0.12:
        s = 2.0 * math.sqrt(t)
        q = (0.25 * s, (m[7] - m[5]) / s, (m[2] - m[6]) / s, (m[3] - m[1]) / s)
    else:
        cands = (t, 1.0 + m[0] - m[4] - m[8], 1.0 - m[0] + m[4] - m[8],
                 1.0 - m[0] - m[4] + m[8])
        k = max(range(4), key=cands.__getitem__)
        s = 2.0 * math.sqrt(max(cands[k], 1e-300))
        d21, d02, d10 = m[7] - m[5], m[2] - m[6], m[3] - m[1]
        s01, s02, s12 = m[1] + m[3], m[2] + m[6], m[5] + m[7]
        q = ((s / 4, d21 / s, d02 / s, d10 / s), (d21 / s, s / 4, s01 / s, s02 / s),
             (d02 / s, s01 / s, s / 4, s12 / s), (d10 / s, s02 / s, s12 / s, s / 4))[k]
        if q[0] < 0:
            q = (-q[0], -q[1], -q[2], -q[3])
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _perpendicular(e):
    ref = (1.0, 0.0, 0.0) if abs(e[0]) < 0.9 else (0.0, 1.0, 0.0)
    return _cross(e, ref)


def two_bone(root, target, l1, l2, pole, fallback, fallback_below, margin=1e-6):
    """``ik._two_bone`` for one limb: (middle, end, residual, axis, flexion)."""
    r0, r1, r2 = root
    d0, d1, d2 = target[0] - r0, target[1] - r1, target[2] - r2
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if dist < 1e-9:
        e0, e1, e2 = 0.0, 0.0, -1.0
    else:
        inv = 1.0 / dist
        e0, e1, e2 = d0 * inv, d1 * inv, d2 * inv
    d = min(max(dist, abs(l1 - l2) + margin), l1 + l2 - margin)
    p0, p1, p2 = pole
    k = p0 * e0 + p1 * e1 + p2 * e2
    a0, a1, a2 = p0 - k * e0, p1 - k * e1, p2 - k * e2
    size = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    w = 1.0 - size / fallback_below
    if w > 0.0:
        w = min(w, 1.0)
        f0, f1, f2 = fallback
        k = f0 * e0 + f1 * e1 + f2 * e2
        a0, a1, a2 = a0 + w * (f0 - k * e0), a1 + w * (f1 - k * e1), a2 + w * (f2 - k * e2)
        size = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        if size < 1e-9:
            a0, a1, a2 = _perpendicular((e0, e1, e2))
            size = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    inv = 1.0 / size
    s0, s1, s2 = a0 * inv, a1 * inv, a2 * inv
    cos_a = min(max((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d), -1.0), 1.0)
    sin_a = math.sqrt(1.0 - cos_a * cos_a)
    c, s = l1 * cos_a, l1 * sin_a
    middle = (r0 + c * e0 + s * s0, r1 + c * e1 + s * s1, r2 + c * e2 + s * s2)
    cos_t = min(max((l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2), -1.0), 1.0)
    return (middle, (r0 + d * e0, r1 + d * e1, r2 + d * e2), abs(dist - d),
            (s1 * e2 - s2 * e1, s2 * e0 - s0 * e2, s0 * e1 - s1 * e0),
            math.pi - math.acos(cos_t))


def _rot_axis(k, b):
    """Row-major rotation matrix by angle b about unit axis k (Rodrigues)."""
    c, s = math.cos(b), math.sin(b)
    t = 1.0 - c
    x, y, z = k
    return (c + t * x * x, t * x * y - s * z, t * x * z + s * y,
            t * x * y + s * z, c + t * y * y, t * y * z - s * x,
            t * x * z - s * y, t * y * z + s * x, c + t * z * z)


@dataclass(frozen=True)
class FrameConstants:
    """The solver's rest-pose constants as tuples (built by ``BodySolver``)."""

    config: object  # SolverConfig
    height: float
    trunk_length: float
    pelvis_length: float
    chest_length: float
    trunk_reach: float
    trunk_fold: float
    spine_axis: tuple
    spine_flex0: float
    pelvis_rest_t: tuple  # matrix
    chest_rest_t: tuple  # matrix
    foot_length: float
    leg_rest: tuple
    leg_max: tuple
    yaw_vectors: tuple  # 13 vectors (BodySolver.yaw_vectors, V_* order)
    pelvis_offsets: tuple  # 3 vectors, PELVIS order
    chest_offsets: tuple  # 3 vectors, CHEST order
    trunk_vectors: tuple  # 4 vectors: elbow poles l, r, elbow fallbacks l, r
    l1: tuple
    reach2: tuple
    l2: tuple
    wrist_share: tuple
    flex0: tuple
    hinge_axis: tuple  # 4 vectors
    upper_rest_t: tuple  # 4 matrices
    shank_rest: tuple  # 2 matrices
    pelvis_idx: tuple
    chest_idx: tuple
    upper_idx: tuple
    middle_idx: tuple
    end_idx: tuple
    ankle_idx: tuple
    mtp_idx: tuple


def solve_frame(k: FrameConstants, p: list, theta: float, sway: tuple[float, float]):
    """One frame of the five parts ``p`` (lists of floats): root (3,), rotations (18, 4),
    joints (18, 3), residuals (4,) arrays."""
    cfg = k.config
    head, lh, rh, lf, rf = p
    c, s = math.cos(theta), math.sin(theta)
    yv = [(c * x - s * y, s * x + c * y, z) for x, y, z in k.yaw_vectors]
    rz = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    # 1. root, horizontally
    w = 1.0 - cfg.root_under_head
    rx = head[0] - yv[1][0] - w * sway[0]
    ry = head[1] - yv[1][1] - w * sway[1]
    ox, oy = head[0] - rx, head[1] - ry
    rho2 = ox * ox + oy * oy
    lim2 = (0.95 * k.trunk_length) ** 2
    if rho2 > lim2:
        f = math.sqrt(min(lim2 / max(rho2, 1e-12), 1.0))
        rx, ry = head[0] - f * ox, head[1] - f * oy
        rho2 = lim2
    # 2. feet
    feet = (lf, rf)
    smax = math.sin(cfg.max_foot_pitch)
    pitch, ankles, toes = [], [], []
    for i in range(2):
        foot = feet[i]
        lift = max(foot[2] - feet[1 - i][2] - cfg.foot_lift_dead_zone, 0.0)
        along = (foot[0] - rx) * s - (foot[1] - ry) * c
        pivot = (cfg.toe_pivot if along < 0.0 else -cfg.heel_pivot) * k.foot_length
        b = math.asin(min(max(lift / pivot, -smax), smax)) * min(abs(along) / cfg.foot_pitch_full,
                                                                 1.0)
        m = _rot_axis(yv[10 + i], b)
        pitch.append(m)
        ankles.append(_add(foot, _mv(m, yv[2 + i])))
        toes.append(_mv(m, yv[4 + i]))
    # 3. root height
    z_head = head[2] - math.sqrt(k.trunk_length ** 2 - rho2)
    z_leg = math.inf
    for i in range(2):
        a = ankles[i]
        hv = yv[8 + i]
        dx, dy = rx + hv[0] - a[0], ry + hv[1] - a[1]
        d2 = dx * dx + dy * dy
        lr, lm = k.leg_rest[i], k.leg_max[i]
        if d2 < lm * lm:
            up = math.sqrt(lr * lr - d2) if d2 < lr * lr else math.sqrt(lm * lm - d2)
            z_leg = min(z_leg, a[2] + up - hv[2])
    if z_leg == math.inf:
        z_leg = z_head
    lean = math.sqrt(sway[0] * sway[0] + sway[1] * sway[1])
    lo, hi = cfg.bend_lean
    bend = (lean / k.height - lo) / (hi - lo)
    lo, hi = cfg.bend_below_hips
    bend = min(max(bend, ((z_leg + yv[8][2] - head[2]) / k.height - lo) / (hi - lo), 0.0), 1.0)
    gap = z_leg - z_head
    take = cfg.legs_share * gap
    if gap > 0.0:
        take = min(take, cfg.trunk_drop * k.height + cfg.lean_drop * lean)
    z = z_head + take + bend * (gap - take)
    reach = math.sqrt(k.trunk_reach ** 2 - rho2)
    z = min(max(z, head[2] - reach), head[2] + reach)
    fold = math.sqrt(max(k.trunk_fold ** 2 - rho2, 0.0))
    z = max(z, head[2] + fold) if z > head[2] else min(z, head[2] - fold)
    z = max(z, max(ankles[0][2], ankles[1][2]) - yv[8][2])
    root = (rx, ry, z)
    # 4. trunk
    # the spine's pole: backwards of the root -> head line, in the plane of the heading
    ex, ey, ez = head[0] - rx, head[1] - ry, head[2] - z
    bx, by, bz = -ez * s, ez * c, ex * s - ey * c  # (e x left), left = (c, s, 0)
    nb = math.sqrt(bx * bx + by * by + bz * bz)
    nb = 1.0 / nb if nb > 1e-12 else 0.0
    vl5, hend, _, tax, tflex = two_bone(root, head, k.pelvis_length, k.chest_length,
                                        (bx * nb, by * nb, bz * nb),
                                        (0.0, 0.0, 1.0), cfg.pole_fallback_below)
    wp = _mm(_frame(_scale(_sub(vl5, root), 1.0 / k.pelvis_length), tax), k.pelvis_rest_t)
    wc = _mm(_frame(_scale(_sub(hend, vl5), 1.0 / k.chest_length), tax), k.chest_rest_t)
    pelvis = [_add(root, _mv(wp, v)) for v in k.pelvis_offsets]
    chest = [_add(vl5, _mv(wc, v)) for v in k.chest_offsets]
    tv = [_mv(wc, v) for v in k.trunk_vectors]
    # 5. limbs
    uppers = (chest[1], chest[2], pelvis[1], pelvis[2])
    parents = (wc, wc, wp, wp)
    targets = (lh, rh, ankles[0], ankles[1])
    poles = (tv[0], tv[1], yv[6], yv[7])
    fallbacks = (tv[2], tv[3], (0.0, 0.0, 1.0), (0.0, 0.0, 1.0))
    mids, ends, res, quats, hinges = [], [], [], [], []
    for i in range(4):
        upper = uppers[i]
        mid, end, r, axis, flex = two_bone(upper, targets[i], k.l1[i], k.reach2[i], poles[i],
                                           fallbacks[i], cfg.pole_fallback_below)
        mids.append(mid)
        ends.append(_add(mid, _scale(_sub(end, mid), k.wrist_share[i])))
        res.append(r)
        bone = _scale(_sub(mid, upper), 1.0 / k.l1[i])
        pm = parents[i]
        quats.append(_quat(_mm(_frame(_mtv(pm, bone), _mtv(pm, axis)), k.upper_rest_t[i])))
        half = 0.5 * (flex - k.flex0[i])
        sn = math.sin(half)
        n0 = k.hinge_axis[i]
        hinges.append((math.cos(half), sn * n0[0], sn * n0[1], sn * n0[2]))
        if i >= 2:
            shank = _scale(_sub(end, mid), 1.0 / k.l2[i])
            m = _mm(_mm(k.shank_rest[i - 2], _frame_t(shank, axis)), _mm(pitch[i - 2], rz))
            quats.append(_quat(m))
    rotations = [(1.0, 0.0, 0.0, 0.0)] * N_JOINTS
    joints = [None] * N_JOINTS
    rotations[0] = _quat(wp)
    half = 0.5 * (tflex - k.spine_flex0)
    sn = math.sin(half)
    n0 = k.spine_axis
    rotations[VL5] = (math.cos(half), sn * n0[0], sn * n0[1], sn * n0[2])
    joints[0] = root
    joints[VL5] = vl5
    for j, v in zip(k.pelvis_idx, pelvis, strict=True):
        joints[j] = v
    for j, v in zip(k.chest_idx, chest, strict=True):
        joints[j] = v
    for i in range(4):
        rotations[k.upper_idx[i]] = quats[i if i < 2 else 2 * i - 2]
        rotations[k.middle_idx[i]] = hinges[i]
        joints[k.middle_idx[i]] = mids[i]
        joints[k.end_idx[i]] = ends[i]
    for i in range(2):
        rotations[k.ankle_idx[i]] = quats[3 + 2 * i]
        joints[k.mtp_idx[i]] = _add(ends[2 + i], toes[i])
    flat = list(root)  # one array for all outputs (one conversion instead of four)
    for q in rotations:
        flat.extend(q)
    for v in joints:
        flat.extend(v)
    flat.extend(res)
    a = np.array(flat)
    n4, n3 = 3 + 4 * N_JOINTS, 3 + 7 * N_JOINTS
    return a[:3], a[3:n4].reshape(N_JOINTS, 4), a[n4:n3].reshape(N_JOINTS, 3), a[n3:]
