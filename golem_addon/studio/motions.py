"""Procedural motions on the LOA1 skeleton, and the registry of all motions. Pure (numpy).

A procedural motion is built as world-space targets (pelvis path and heading, foot plants,
hand targets) that are turned into a ``types.Pose`` sequence: world joint rotations from
analytic two-bone IK (legs always; arms for hand targets), converted to local rotations
and run through ``body.kinematics.forward_kinematics`` on ``skeleton_for_height(H)``. So
the truth of a procedural take also holds the exact pose (root translation + local
rotations) that produced the joints.

Gait: a walking segment moves the pelvis along a straight line with a smooth trapezoidal
speed profile; feet are planted (fixed on the floor, no sliding) and step one at a time
along the path, each swing lifting the foot on an arc with toe-off and heel-strike pitch;
knees bend through the IK since the pelvis drops a little while walking. Walking away from
the cameras is done backwards, so the performer keeps facing the cameras (the paper's
set-up); ``turn`` turns in place with stepping feet.

The performer's reference pose: upright, facing -Y, feet under the hips (hip width apart),
arms straight-ish and 25 degrees away from the body so the hands are clear of the hips.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import kinematics as kin
from ..body.skeleton import HAND_CENTRE_FROM_WRIST, JOINT_INDEX, N_JOINTS, RATIOS, Skeleton

J = JOINT_INDEX
FORWARD = np.array([0.0, -1.0, 0.0])
ARM_ABDUCTION_DEG = 25.0


# --- small vector helpers -------------------------------------------------------------------
def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rz(angle) -> np.ndarray:
    return kin.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.asarray(angle, dtype=np.float64))


def _rx(angle) -> np.ndarray:
    return kin.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.asarray(angle, dtype=np.float64))


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _frame(a, n):
    """Matrices (..., 3, 3) with columns a, n (made orthogonal to a), a x n."""
    a = _unit(a)
    n = _unit(n - np.sum(n * a, axis=-1, keepdims=True) * a)
    return np.stack([a, n, np.cross(a, n)], axis=-1)


def two_bone(root, target, l1: float, l2: float, pole):
    """Analytic two-bone IK (law of cosines). Returns unit upper and lower directions and
    the hinge axis (..., 3); the middle joint bends towards ``pole``."""
    d = np.asarray(target, float) - np.asarray(root, float)
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    dh = d / np.maximum(dist, 1e-9)
    dist_c = np.clip(dist, abs(l1 - l2) + 1e-4, l1 + l2 - 1e-4)
    cos_a = np.clip((l1 * l1 + dist_c * dist_c - l2 * l2) / (2 * l1 * dist_c), -1.0, 1.0)
    pole = np.broadcast_to(np.asarray(pole, float), d.shape)
    p_perp = pole - np.sum(pole * dh, axis=-1, keepdims=True) * dh
    p_perp = _unit(p_perp + 1e-9 * np.array([0.0, 0.0, -1.0]))
    u = dh * cos_a + p_perp * np.sqrt(1.0 - cos_a * cos_a)
    mid = l1 * u
    end = dh * dist_c
    low = _unit(end - mid)
    n = _unit(np.cross(dh, p_perp))
    return u, low, n


@dataclass(frozen=True)
class Limb:
    """Rest geometry of a two-bone limb for the IK: root, middle, end joint names."""

    root: str
    mid: str
    end: str
    l1: float
    l2: float
    u0: np.ndarray
    l0: np.ndarray
    n0: np.ndarray

    @classmethod
    def make(cls, skel: Skeleton, root: str, mid: str, end: str, rest_pole, extra: float = 0.0):
        r, m, e = skel.joint(root), skel.joint(mid), skel.joint(end)
        u0, l0 = _unit(m - r), _unit(e - m)
        d0 = _unit(e - r)
        p = np.asarray(rest_pole, float)
        n0 = _unit(np.cross(d0, _unit(p - np.dot(p, d0) * d0)))
        return cls(root, mid, end, float(np.linalg.norm(m - r)),
                   float(np.linalg.norm(e - m)) + extra, u0, l0, n0)

    def world_rotations(self, root_pos, target, pole):
        """World rotations (..., 4) of the root and middle joints reaching ``target``."""
        u, low, n = two_bone(root_pos, target, self.l1, self.l2, pole)
        F0u = _frame(self.u0, self.n0)
        F0l = _frame(self.l0, self.n0)
        Wu = _frame(u, n) @ np.swapaxes(F0u, -1, -2)
        Wl = _frame(low, n) @ np.swapaxes(F0l, -1, -2)
        return kin.from_matrix(Wu), kin.from_matrix(Wl)


class Rig:
    """Turns pelvis, feet and hand targets into a pose sequence on one skeleton."""

    def __init__(self, skel: Skeleton):
        self.skel = skel
        H = skel.height
        self.hand_extra = HAND_CENTRE_FROM_WRIST * RATIOS["hand"] * H
        back = np.array([0.0, 1.0, 0.0])
        self.legs = [Limb.make(skel, s + "hip", s + "knee", s + "talocrural", FORWARD)
                     for s in ("l_", "r_")]
        self.arms = [Limb.make(skel, s + "shoulder", s + "elbow", s + "radiocarpal", back,
                               extra=self.hand_extra) for s in ("l_", "r_")]
        rest = skel.rest
        self.rest_root = rest[0].copy()
        self.rest_ankle_rel = np.stack([rest[J[s + "talocrural"]] - rest[0] for s in ("l_", "r_")])
        self.offsets = skel.offsets()
        self.shoulder_rel = np.stack([rest[J[s + "shoulder"]] - rest[0] for s in ("l_", "r_")])

    # --- reference arms ---------------------------------------------------------------
    def neutral_hand_targets(self) -> np.ndarray:
        """Body-frame hand-centre targets (2, 3) relative to the shoulders for the
        reference pose: arm line 25 degrees from the body, elbow slightly bent."""
        a = np.radians(ARM_ABDUCTION_DEG)
        reach = 0.985 * (self.arms[0].l1 + self.arms[0].l2)
        out = []
        for side in (1.0, -1.0):
            out.append(reach * np.array([side * np.sin(a), -0.05, -np.cos(a)]))
        return np.array(out)

    def arm_pole(self, side: int) -> np.ndarray:
        """Body-frame elbow pole: back, out and down."""
        x = 0.45 if side == 0 else -0.45
        return _unit(np.array([x, 0.6, -0.65]))

    def arm_rotations(self, hand_rel, side: int, pole=None):
        """Body-frame world rotations (..., 4) of shoulder and elbow for hand-centre targets
        ``hand_rel`` (..., 3) given relative to the shoulder in the body frame."""
        hand_rel = np.asarray(hand_rel, float)
        pole = self.arm_pole(side) if pole is None else pole
        return self.arms[side].world_rotations(np.zeros_like(hand_rel), hand_rel, pole)

    # --- the pose ---------------------------------------------------------------------
    def build(self, root_xy, heading, z_off, ankles, foot_yaw, foot_pitch, arm_s, arm_e,
              lean=None):
        """Pose arrays for T frames.

        root_xy (T, 2), heading (T,), z_off (T,): pelvis; ankles (T, 2, 3) world ankle
        targets, foot_yaw/foot_pitch (T, 2): world foot orientation; arm_s/arm_e (T, 2, 4)
        shoulder/elbow rotations in the body frame (heading removed).
        Returns root_translation (T, 3), local rotations (T, 18, 4), joints (T, 18, 3).
        """
        T = len(heading)
        lean = np.zeros(T) if lean is None else np.asarray(lean, float)
        root = np.empty((T, 3))
        root[:, :2] = root_xy
        root[:, 2] = self.rest_root[2] + z_off
        Wh = _rz(heading)  # (T, 4)
        W = np.empty((T, N_JOINTS, 4))
        W[:] = kin.IDENTITY
        W[:, J["humanoid_root"]] = Wh
        W[:, J["sacroiliac"]] = Wh
        Wv = kin.multiply(Wh, _rx(lean))
        W[:, J["vl5"]] = Wv
        W[:, J["skullbase"]] = Wv
        off = self.offsets
        sacro = root + kin.rotate(Wh, off[J["sacroiliac"]])
        fwd = kin.rotate(Wh, FORWARD)
        for i, s in enumerate(("l_", "r_")):
            hip = sacro + kin.rotate(Wh, off[J[s + "hip"]])
            wu, wl = self.legs[i].world_rotations(hip, ankles[:, i], fwd)
            W[:, J[s + "hip"]] = wu
            W[:, J[s + "knee"]] = wl
            wf = kin.multiply(_rz(foot_yaw[:, i]), _rx(foot_pitch[:, i]))
            W[:, J[s + "talocrural"]] = wf
            W[:, J[s + "metatarsophalangeal_2"]] = wf
            W[:, J[s + "shoulder"]] = kin.multiply(Wh, arm_s[:, i])
            we = kin.multiply(Wh, arm_e[:, i])
            W[:, J[s + "elbow"]] = we
            W[:, J[s + "radiocarpal"]] = we
        local = kin.local_from_world(W)
        joints = kin.forward_kinematics(self.skel, root, local)
        return root, local, joints


def standing_pose(skel: Skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference pose on ``skel`` (see the module docstring), at the origin facing -Y:
    root translation (3,), local rotations (18, 4), joints (18, 3). Every take, procedural
    or mocap, starts from it."""
    track = Track(Rig(skel), 30.0)
    track.stand(1.0 / 30.0)
    root, local, joints = track.finish()
    return root[0], local[0], joints[0]


# --- timelines ------------------------------------------------------------------------------
@dataclass
class State:
    xy: np.ndarray  # root xy
    heading: float


def _profile(n: int, ramp_frac: float = 0.2) -> np.ndarray:
    """Progress sigma (n,) from 0 to 1 with a smooth trapezoidal speed profile."""
    if n <= 1:
        return np.ones(max(n, 0))
    fine = np.linspace(0.0, 1.0, 2001)
    v = np.minimum(smoothstep(fine / ramp_frac), smoothstep((1.0 - fine) / ramp_frac)) + 1e-6
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    s /= s[-1]
    return np.interp(np.linspace(0.0, 1.0, n), fine, s)


class Track:
    """Accumulates per-frame pelvis, feet and arm channels for a procedural motion."""

    def __init__(self, rig: Rig, fps: float):
        self.rig = rig
        self.fps = float(fps)
        self.state = State(np.zeros(2), 0.0)
        self.ch: dict[str, list[np.ndarray]] = {k: [] for k in (
            "xy", "heading", "z", "ankles", "yaw", "pitch", "walking")}
        self.arm_actions: list[tuple[int, int, int, callable]] = []

    @property
    def n(self) -> int:
        return sum(len(a) for a in self.ch["heading"])

    def _neutral_ankles(self, xy, heading):
        q = _rz(heading)
        rel = kin.rotate(q[:, None, :], self.rig.rest_ankle_rel[None])
        out = rel.copy()
        out[..., :2] += xy[:, None, :]
        out[..., 2] = self.rig.rest_ankle_rel[:, 2] + self.rig.rest_root[2]
        return out

    def stand(self, seconds: float) -> None:
        n = max(1, int(round(seconds * self.fps)))
        xy = np.repeat(self.state.xy[None], n, 0)
        hd = np.full(n, self.state.heading)
        self._append(xy, hd, np.zeros(n), self._neutral_ankles(xy, hd),
                     np.repeat(hd[:, None], 2, 1), np.zeros((n, 2)), np.zeros(n))

    def _append(self, xy, hd, z, ankles, yaw, pitch, walking):
        for k, v in zip(("xy", "heading", "z", "ankles", "yaw", "pitch", "walking"),
                        (xy, hd, z, ankles, yaw, pitch, walking), strict=True):
            self.ch[k].append(np.asarray(v, float))

    def walk(self, to_xy, *, turn_deg: float = 0.0, gait: str = "walk", step: float = 0.42,
             step_time: float = 0.55, lift: float = 0.07) -> None:
        """Step to ``to_xy`` (root), turning by ``turn_deg`` (positive = to the left)."""
        a = self.state.xy.copy()
        b = np.asarray(to_xy, float)
        h0 = self.state.heading
        h1 = h0 + np.radians(turn_deg)
        dist = float(np.linalg.norm(b - a))
        nstep = max(2, int(np.ceil(dist / step)), int(np.ceil(abs(turn_deg) / 30.0)))
        if gait == "side":
            nstep += nstep % 2
        n = max(2, int(round((nstep * step_time + 0.3) * self.fps)))
        sig = _profile(n, ramp_frac=min(0.3, 1.0 / nstep))
        xy = a + sig[:, None] * (b - a)
        hd = h0 + sig * (h1 - h0)
        # Lead foot: the side of motion / of the turn.
        body_left = np.array([np.cos(h0), np.sin(h0)])  # heading 0: left = +X
        move = b - a
        if gait == "side":
            lead = 0 if np.dot(move, body_left) >= 0 else 1
        elif abs(turn_deg) > 1e-6 and dist < 1e-6:
            lead = 0 if turn_deg > 0 else 1
        else:
            lead = 0
        targets = []
        for k in range(nstep):
            if gait == "side":
                st = min(1.0, (k + 2) / nstep) if k % 2 == 0 else (k + 1) / nstep
            else:
                st = 1.0 if k >= nstep - 2 else min(1.0, (k + 1.5) / nstep)
            targets.append(st)

        def neutral_at(s):
            p = a + s * (b - a)
            h = h0 + s * (h1 - h0)
            return self._neutral_ankles(p[None], np.array([h]))[0], h

        ankles = np.repeat(self._neutral_ankles(a[None], np.array([h0])), n, 0)
        yaw = np.full((n, 2), h0)
        pitch = np.zeros((n, 2))
        z = np.zeros(n)
        prev = {0: (neutral_at(0.0)), 1: (neutral_at(0.0))}
        m = 0.08 / nstep
        for k in range(nstep):
            foot = lead if k % 2 == 0 else 1 - lead
            s0 = k / nstep + m
            s1 = (k + 1) / nstep - m
            lin = np.clip((sig - s0) / (s1 - s0), 0.0, 1.0)
            s = smoothstep((lin - 0.1) / 0.8)  # the foot lifts before it moves
            new = neutral_at(targets[k])
            pa, ha = prev[foot]
            pb, hb = new
            ankles[:, foot] += s[:, None] * (pb[foot] - pa[foot])
            ankles[:, foot, 2] += lift * np.sin(np.pi * lin)
            yaw[:, foot] += s * (hb - ha)
            pitch[:, foot] += 0.2 * np.sin(2 * np.pi * lin) * (gait == "walk")
            z += 0.02 * np.sin(np.pi * lin)
            prev[foot] = new
        ramp = smoothstep(np.minimum(sig, 1 - sig) * nstep)
        drop = 0.06 if gait == "walk" else 0.03
        z = z - drop * ramp
        self._append(xy, hd, z, ankles, yaw, pitch, ramp * (gait == "walk"))
        self.state = State(b, h1)

    def arm(self, side: int, start: int, stop: int, fn) -> None:
        """An arm action over frames [start, stop): ``fn(t_local (n,)) -> hand targets
        (n, 3)`` relative to the shoulder in the body frame; blended in and out."""
        self.arm_actions.append((side, start, stop, fn))

    def finish(self):
        cat = {k: np.concatenate(v) for k, v in self.ch.items()}
        T = len(cat["heading"])
        rig = self.rig
        neutral = rig.neutral_hand_targets()
        arm_s = np.empty((T, 2, 4))
        arm_e = np.empty((T, 2, 4))
        # Walking arm swing: opposite to the legs.
        fwd = np.stack([np.sin(cat["heading"]), -np.cos(cat["heading"])], -1)
        dl = np.sum((cat["ankles"][:, 0, :2] - cat["ankles"][:, 1, :2]) * fwd, -1)
        for side in (0, 1):
            swing = (-0.6 if side == 0 else 0.6) * dl * cat["walking"]
            base = np.repeat(neutral[side][None], T, 0)
            # rotate the neutral target about the body's left axis (x) by the swing
            c, s = np.cos(swing), np.sin(swing)
            y, zz = base[:, 1], base[:, 2]
            base = np.stack([base[:, 0], c * y + s * zz, -s * y + c * zz], -1)
            # Actions blend the hand *target* in and out (a straight, natural hand path),
            # then one IK solve gives the arm.
            for sd, a, b, fn in self.arm_actions:
                if sd != side:
                    continue
                n = b - a
                t = np.arange(n) / self.fps
                target = fn(t)
                ramp_n = min(n / 2.0, 0.6 * self.fps)
                env = smoothstep(np.minimum(np.arange(n), n - 1 - np.arange(n)) / ramp_n)
                base[a:b] = base[a:b] + env[:, None] * (target - base[a:b])
            qs, qe = rig.arm_rotations(base, side)
            arm_s[:, side] = qs
            arm_e[:, side] = qe
        return rig.build(cat["xy"], cat["heading"], cat["z"], cat["ankles"], cat["yaw"],
                         cat["pitch"], arm_s, arm_e, lean=0.04 * cat["walking"])


# --- the procedural motions -------------------------------------------------------------------
def _frames(track: Track, seconds: float) -> int:
    return max(1, int(round(seconds * track.fps)))


def _wave_fn(rig: Rig, side: int, cycles_per_s: float = 1.6):
    sx = 1.0 if side == 0 else -1.0

    def fn(t):
        osc = np.sin(2 * np.pi * cycles_per_s * t)
        return np.stack([sx * (0.30 + 0.12 * osc), np.full_like(t, -0.12),
                         0.42 + 0.03 * np.cos(4 * np.pi * cycles_per_s * t)], -1)
    return fn


def _wave_action(track: Track, side: int, seconds: float):
    start = track.n
    track.stand(seconds)
    track.arm(side, start, track.n, _wave_fn(track.rig, side))


def _cross_action(track: Track, seconds: float, cycles: int = 2):
    start = track.n
    track.stand(seconds)
    n = track.n - start
    period = n / track.fps / cycles

    def make(side):
        sx = 1.0 if side == 0 else -1.0
        depth = -0.42 if side == 0 else -0.32  # the left hand passes in front

        def fn(t):
            ph = 0.5 - 0.5 * np.cos(2 * np.pi * t / period)  # 0 -> 1 -> 0
            x = sx * (0.22 - 0.45 * ph)  # from the own side to across the midline
            return np.stack([x - sx * 0.0, np.full_like(t, depth), -0.33 + 0.0 * t], -1)
        return fn

    # targets are relative to each shoulder: shift so the hands cross in front of the body
    rig = track.rig
    sw = abs(rig.shoulder_rel[0, 0])
    for side in (0, 1):
        base = make(side)
        sx = 1.0 if side == 0 else -1.0

        def fn(t, base=base, sx=sx):
            p = base(t)
            p[:, 0] -= sx * sw  # relative to the shoulder: x of the hand minus the shoulder's
            return p
        track.arm(side, start, track.n, fn)


def _face_action(track: Track, side: int, seconds: float, passes: int = 2):
    """A hand sweeps across in front of the face (about 0.16 m in front of it)."""
    rig = track.rig
    start = track.n
    track.stand(seconds)
    n = track.n - start
    period = n / track.fps / passes
    sx = 1.0 if side == 0 else -1.0
    sw = abs(rig.shoulder_rel[0, 0])
    skel = rig.skel
    head_rel = skel.joint("skullbase") - skel.joint(("l_" if side == 0 else "r_") + "shoulder")

    def fn(t):
        ph = 0.5 - 0.5 * np.cos(2 * np.pi * t / period)
        x = sx * (0.28 - 0.56 * ph) - sx * sw
        y = np.full_like(t, head_rel[1] - 0.17)
        zc = head_rel[2] + 0.02 * skel.height
        return np.stack([x, y, np.full_like(t, zc)], -1)
    track.arm(side, start, track.n, fn)


def walk_depth(track: Track):
    track.stand(0.4)
    track.walk((0.0, 1.1))  # backwards, away from the cameras
    track.stand(0.3)
    track.walk((0.0, -1.1))  # towards the cameras
    track.stand(0.3)
    track.walk((0.0, 0.0))
    track.stand(0.4)


def side_steps(track: Track):
    track.stand(0.4)
    track.walk((1.0, 0.0), gait="side", step=0.32)
    track.stand(0.3)
    track.walk((-1.0, 0.0), gait="side", step=0.32)
    track.stand(0.3)
    track.walk((0.0, 0.0), gait="side", step=0.32)
    track.stand(0.4)


def wave(track: Track):
    track.stand(0.4)
    _wave_action(track, 0, 2.6)
    track.stand(0.3)
    _wave_action(track, 1, 2.6)
    track.stand(0.4)


def hands_cross(track: Track):
    track.stand(0.4)
    _cross_action(track, 4.0, cycles=2)
    track.stand(0.4)


def hand_face(track: Track):
    track.stand(0.4)
    _face_action(track, 1, 3.0)
    track.stand(0.3)
    _face_action(track, 0, 3.0)
    track.stand(0.4)


def turn(track: Track):
    track.stand(0.4)
    track.walk(track.state.xy, turn_deg=100.0)
    track.stand(0.4)
    track.walk(track.state.xy, turn_deg=-100.0)
    track.stand(0.3)
    track.walk(track.state.xy, turn_deg=-100.0)
    track.stand(0.4)
    track.walk(track.state.xy, turn_deg=100.0)
    track.stand(0.4)


def demo(track: Track):
    track.stand(0.3)
    track.walk((0.0, -0.8))
    _wave_action(track, 1, 1.8)
    _cross_action(track, 2.4, cycles=1)
    track.walk((0.0, 0.3))
    track.stand(0.3)


PROCEDURAL: dict[str, tuple[callable, str]] = {
    "walk_depth": (walk_depth, "walking away from and towards the cameras (depth change)"),
    "side_steps": (side_steps, "sideways steps at constant depth"),
    "wave": (wave, "waving the left hand, then the right"),
    "hands_cross": (hands_cross, "hands crossing in front of the body (hand-hand occlusion)"),
    "hand_face": (hand_face, "a hand passing in front of the face (head-hand occlusion)"),
    "turn": (turn, "turning in place, 100 degrees left and right"),
    "demo": (demo, "the sample take: walking, waving and hands crossing"),
}


@dataclass
class PerformerMotion:
    """Joint centres for the reference pose, the transition and the motion of a take."""

    height: float
    reference: np.ndarray  # (18, 3) joints of the reference pose
    transition: np.ndarray  # (n_t, 18, 3)
    motion: np.ndarray  # (n_m, 18, 3)
    # Exact pose channels for procedural motions (None for mocap): per frame of
    # reference + transition + motion (1 + n_t + n_m).
    root_translation: np.ndarray | None = None
    rotations: np.ndarray | None = None
    source: str = "procedural"


def procedural_motion(name: str, fps: float, height: float, seconds: float | None,
                      transition_frames: int) -> PerformerMotion:
    from ..body.skeleton import skeleton_for_height

    fn, _ = PROCEDURAL[name]
    skel = skeleton_for_height(height)
    track = Track(Rig(skel), fps)
    fn(track)
    if seconds is not None:
        want = max(1, int(round(seconds * fps)))
        while track.n < want:  # repeat the motion from its start (it ends where it began)
            fn(track)
    root, local, joints = track.finish()
    if seconds is not None:
        root, local, joints = root[:want], local[:want], joints[:want]
    # The motion starts from the reference pose (the neutral standing pose): the transition
    # holds it (procedural motions begin at rest).
    nt = int(transition_frames)
    ref_root, ref_local, ref_joints = root[:1], local[:1], joints[:1]
    roots = np.concatenate([ref_root, np.repeat(ref_root, nt, 0), root])
    rots = np.concatenate([ref_local, np.repeat(ref_local, nt, 0), local])
    return PerformerMotion(height=float(height), reference=ref_joints[0],
                           transition=np.repeat(ref_joints, nt, 0), motion=joints,
                           root_translation=roots, rotations=rots)
