"""Heuristic IK (golem_addon.body.ik) and height measurement, on FK poses and studio motions."""

import math

import numpy as np
import pytest

from golem_addon.body import kinematics as kin
from golem_addon.body.height import measure_height
from golem_addon.body.ik import (
    LIMB_NAMES,
    BodySolver,
    SolverConfig,
    heading_of_joints,
    pose_heading,
    two_bone,
)
from golem_addon.body.skeleton import JOINT_INDEX, N_JOINTS, part_centres, skeleton_for_height
from golem_addon.errors import LearningError
from golem_addon.studio import StudioConfig, motion_truth
from golem_addon.tracking.types import BodyPoints, PartState, Pose

J = JOINT_INDEX
rng = np.random.default_rng(11)


def _angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def _studio_truth(name: str):
    """Joints (T, 18, 3), height and fps of a studio motion: reference frames then motion."""
    mt = motion_truth(name, config=StudioConfig(background_frames=0, reference_frames=10))
    return mt.joints, mt.height, mt.fps


def _points(parts: np.ndarray, fps: float) -> list[BodyPoints]:
    out = []
    for i, p in enumerate(parts):
        states = np.where(np.isnan(p).any(1), PartState.LOST, PartState.TRACKED).astype(np.int8)
        out.append(BodyPoints(index=i, timestamp=i / fps, positions=p.copy(), states=states))
    return out


def _flexion(joints, a, b, c):
    u = joints[..., J[b], :] - joints[..., J[a], :]
    v = joints[..., J[c], :] - joints[..., J[b], :]
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


# --- two-bone ---------------------------------------------------------------------------------

def test_two_bone_reaches_reachable_targets_exactly():
    n = 2000
    root = rng.normal(size=(n, 3))
    l1, l2 = rng.uniform(0.2, 0.5, n), rng.uniform(0.2, 0.5, n)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    dist = rng.uniform(np.abs(l1 - l2) + 1e-3, l1 + l2 - 1e-3)
    target = root + direction * dist[:, None]
    pole = rng.normal(size=(n, 3))
    tb = two_bone(root, target, l1, l2, pole)
    np.testing.assert_allclose(tb.end, target, atol=1e-9)
    np.testing.assert_allclose(tb.residual, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(tb.middle - root, axis=1), l1, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(tb.end - tb.middle, axis=1), l2, rtol=1e-9)
    # The middle joint bends towards the pole (or the fallback when the pole is along the
    # limb), never away from it.
    across = pole - np.sum(pole * direction, 1, keepdims=True) * direction
    side = np.sum((tb.middle - root) * across, axis=1)
    clear = np.linalg.norm(across, axis=1) > 0.3 * np.linalg.norm(pole, axis=1)
    assert np.all(side[clear] > 0)
    # Flexion is the angle between the bones' directions, from the law of cosines.
    u, v = tb.middle - root, tb.end - tb.middle
    geo = np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.sum(u * v, axis=1))
    np.testing.assert_allclose(tb.flexion, geo, atol=1e-6)


def test_two_bone_clamps_unreachable_targets_and_reports_the_residual():
    root = np.zeros(3)
    far = np.array([0.0, 0.0, -1.5])
    tb = two_bone(root, far, 0.4, 0.45, [0.0, -1.0, 0.0])
    assert tb.residual == pytest.approx(1.5 - 0.85, abs=1e-5)
    np.testing.assert_allclose(tb.end, [0.0, 0.0, -0.85], atol=1e-5)
    assert tb.flexion == pytest.approx(0.0, abs=0.01)  # straight, not bent backwards
    near = np.array([0.0, 0.0, -0.01])  # closer than |l1 - l2|
    tb = two_bone(root, near, 0.4, 0.45, [0.0, -1.0, 0.0])
    assert tb.residual == pytest.approx(0.05 - 0.01, abs=1e-5)
    assert np.linalg.norm(tb.end) == pytest.approx(0.05, abs=1e-5)
    # Pole exactly along the limb: the fallback (or any perpendicular) decides, no NaN.
    tb = two_bone(root, [0.0, 0.0, -0.6], 0.4, 0.45, [0.0, 0.0, -1.0])
    assert np.all(np.isfinite(tb.middle)) and tb.residual == pytest.approx(0.0, abs=1e-9)
    tb = two_bone(root, [0.0, 0.0, -0.6], 0.4, 0.45, [0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    assert tb.middle[0] > 0.1


# --- the solver on poses of the skeleton ------------------------------------------------------

def _random_poses(skel, n):
    """Plausible poses by FK: hips/shoulders swing, knees/elbows bend, body turns and leans."""
    rot = kin.identity(n, N_JOINTS)
    rot[:, 0] = kin.multiply(kin.from_axis_angle([0, 0, 1], rng.uniform(-np.pi, np.pi, n)),
                             kin.from_axis_angle([1, 0, 0], rng.uniform(-0.15, 0.15, n)))
    for side, s in (("l_", 1.0), ("r_", -1.0)):
        rot[:, J[side + "hip"]] = kin.from_axis_angle([1, 0, 0], rng.uniform(-0.6, 0.3, n))
        rot[:, J[side + "knee"]] = kin.from_axis_angle([1, 0, 0], rng.uniform(0.0, 1.2, n))
        rot[:, J[side + "shoulder"]] = kin.multiply(
            kin.from_axis_angle([1, 0, 0], rng.uniform(-0.8, 0.8, n)),
            kin.from_axis_angle([0, 1, 0], s * rng.uniform(-0.6, 0.0, n)))
        rot[:, J[side + "elbow"]] = kin.from_axis_angle([-1, 0, 0], rng.uniform(0.0, 1.4, n))
    root = skel.rest[0] + np.c_[rng.uniform(-1, 1, (n, 2)), np.zeros(n)]
    return kin.forward_kinematics(skel, root, rot)


def test_solved_poses_are_consistent_with_forward_kinematics_and_reach_the_parts():
    skel = skeleton_for_height(1.8)
    joints = _random_poses(skel, 200)
    parts = part_centres(joints, skel.height)
    sol = BodySolver(skel).solve_take(positions=parts)
    fk = kin.forward_kinematics(skel, sol.root_translation, sol.rotations)
    np.testing.assert_allclose(fk, sol.joints, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(sol.rotations, axis=-1), 1.0, atol=1e-12)
    solved_parts = part_centres(sol.joints, skel.height)
    np.testing.assert_allclose(solved_parts[:, 0], parts[:, 0], atol=1e-9)  # the head
    # Each hand and foot is reached exactly unless its limb was clamped, and a clamped
    # limb says by how much it missed.
    err = np.linalg.norm(solved_parts - parts, axis=-1)
    reached = sol.residuals < 1e-9
    assert reached.sum(axis=0).min() > 20
    assert err[:, 1:][reached].max() < 1e-9
    np.testing.assert_allclose(err[:, 1:3], sol.residuals[:, :2], atol=1e-9)


def test_knees_and_elbows_never_bend_backwards_for_any_target():
    skel = skeleton_for_height(1.7)
    solver = BodySolver(skel)
    n = 3000
    base = part_centres(skel.rest, skel.height)
    parts = np.repeat(base[None], n, 0)
    parts[:, 1:] += rng.uniform(-0.8, 0.8, (n, 4, 3))  # hands and feet anywhere near
    parts[:, 0] += rng.uniform(-0.3, 0.3, (n, 3))
    sol = solver.solve_take(positions=parts)
    assert np.all(np.isfinite(sol.joints)) and np.all(np.isfinite(sol.rotations))
    world = kin.world_rotations(sol.rotations)
    for k, name in enumerate(LIMB_NAMES):
        upper, middle, end = solver.limb_idx[k]
        axis = kin.rotate(world[:, upper], solver.hinge_axis[k])  # the limb's own bend axis
        u = sol.joints[:, middle] - sol.joints[:, upper]
        v = sol.joints[:, end] - sol.joints[:, middle]
        signed = np.arctan2(np.sum(np.cross(u, v) * axis, axis=1), np.sum(u * v, axis=1))
        assert signed.min() > -1e-9, name  # flexion about the bend axis is never negative
        # and the knee/elbow local rotation is a pure hinge about the rest bend axis
        q = sol.rotations[:, middle]
        np.testing.assert_allclose(np.abs(np.sum(q[:, 1:] * solver.hinge_axis[k], 1)),
                                   np.linalg.norm(q[:, 1:], axis=1), atol=1e-9)


def test_heading_follows_a_rotated_body():
    skel = skeleton_for_height(1.75)
    headings = np.linspace(-np.pi, np.pi, 37)[:-1]
    rot = kin.identity(len(headings), N_JOINTS)
    rot[:, 0] = kin.from_axis_angle([0, 0, 1], headings)
    joints = kin.forward_kinematics(skel, skel.rest[0] + [0.3, -0.2, 0.0], rot)
    parts = part_centres(joints, skel.height)
    solver = BodySolver(skel)
    pivot = skel.rest[0] + [0.3, -0.2, 0.0]
    facing = None
    for theta, p in zip(headings, parts, strict=True):
        solver.reset()  # no history: from the layout of hands and feet alone
        pose = solver.solve(BodyPoints(0, 0.0, p))
        assert _angle_diff(heading_of_joints(pose.joints), theta) < math.radians(1.0)
        # The whole solution turns with the body.
        unturned = kin.rotate(kin.from_axis_angle([0, 0, 1], -theta), pose.joints - pivot)
        facing = unturned if facing is None else facing
        np.testing.assert_allclose(unturned, facing, atol=1e-9)
    # The rest pose comes back (the elbows bend in the pole's plane, slightly outward).
    back = np.linalg.norm(facing + pivot - (skel.rest + [0.3, -0.2, 0.0]), axis=1)
    assert back.max() < 0.015 and np.delete(back, [J["l_elbow"], J["r_elbow"]]).max() < 0.004
    # A body turning on the spot at 90 deg/s for 2 s: followed with a small lag.
    t = np.arange(61) / 30.0
    turning = np.radians(90.0) * t
    rot = kin.identity(len(t), N_JOINTS)
    rot[:, 0] = kin.from_axis_angle([0, 0, 1], turning)
    joints = kin.forward_kinematics(skel, np.broadcast_to(skel.rest[0], (len(t), 3)), rot)
    sol = solver.solve_take(positions=part_centres(joints, skel.height), timestamps=t)
    assert np.degrees(_angle_diff(sol.heading, turning)).max() < 12.0
    assert np.degrees(_angle_diff(sol.heading[-1], turning[-1])) < 8.0


@pytest.mark.parametrize("motion", ["mocap_07_01", "mocap_16_18"])
def test_a_solver_started_mid_walk_never_locks_onto_a_backwards_heading(motion):
    """A body stage started at any frame of a real walk (a hindsight stretch, a recovered
    take): mid-stride the feet's layout is up to 90 degrees off the heading, and the travel
    direction must be taken forwards, not whichever way the first guess points."""
    joints, H, fps = _studio_truth(motion)
    truth = heading_of_joints(joints)
    skel = skeleton_for_height(H)
    noisy = part_centres(joints, H) + np.random.default_rng(1).normal(0, 0.01, (len(joints), 5, 3))
    worst = []
    for start in range(10, len(joints) - 45):
        sol = BodySolver(skel).solve_take(positions=noisy[start:],
                                          timestamps=np.arange(start, len(joints)) / fps)
        err = np.degrees(_angle_diff(sol.heading, truth[start:]))
        worst.append(err[30:].max())  # a second after the start
    assert max(worst) < 45.0, (int(np.argmax(worst)) + 10, max(worst))


def test_a_heading_seeded_backwards_turns_round():
    """Continuing from a pose that faces the wrong way (``previous``): the feet's and the
    hands' layouts (hanging low, swinging) point left, so the heading is turned round
    within a few frames, walking. (On mocap_143_33 the hands are at the face: without
    their evidence the heading is not turned, as the next test needs.)"""
    for motion in ("mocap_07_01", "walk_depth"):
        joints, H, fps = _studio_truth(motion)
        truth = heading_of_joints(joints)
        parts = part_centres(joints, H) + rng.normal(0, 0.01, (len(joints), 5, 3))
        skel = skeleton_for_height(H)
        half_turn = kin.from_axis_angle([0, 0, 1], np.pi)
        for start in range(20, len(joints) - 30, 10):
            solver = BodySolver(skel)
            prev = solver.solve(BodyPoints(start - 1, (start - 1) / fps, parts[start - 1]))
            c = prev.joints[0]
            backwards = Pose(index=start - 1, timestamp=prev.timestamp, root_translation=c,
                             rotations=prev.rotations,
                             joints=kin.rotate(half_turn, prev.joints - c) + c)
            solver.reset()
            pose = backwards
            errs = []
            for k in range(start, start + 30):
                pose = solver.solve(BodyPoints(k, k / fps, parts[k]),
                                    previous=backwards if k == start else None)
                errs.append(_angle_diff(heading_of_joints(pose.joints), truth[k]))
            assert np.degrees(max(errs[15:])) < 30.0, (motion, start)


@pytest.mark.parametrize("case", ["feet exchanged", "feet crossed"])
def test_the_feet_alone_never_turn_the_body_round(case):
    """Standing facing the cameras with the hands giving no cue (held together in front, or
    raised above the head), the feet's layout points right for a second or more: the 2D
    tracker exchanged the feet, or the legs are crossed. The heading stays (it turned 180
    degrees within 12 frames when the feet's layout alone could turn it)."""
    skel = skeleton_for_height(1.75)
    rest = part_centres(skel.rest, 1.75)
    left = rest[3] - rest[4]
    left[2] = 0.0
    left /= np.linalg.norm(left)
    solver = BodySolver(skel)
    noise = np.random.default_rng(0)
    worst = 0.0
    for i in range(120):
        p = rest.copy()
        if case == "feet exchanged":
            p[1], p[2] = rest[0] + [0.05, 0.0, -0.35], rest[0] + [-0.05, 0.0, -0.35]
            if 30 <= i < 60:
                p[[3, 4]] = p[[4, 3]]
        elif i >= 30:
            p[1], p[2] = rest[0] + [0, 0, 0.25] + 0.15 * left, rest[0] + [0, 0, 0.25] - 0.15 * left
            p[3], p[4] = rest[3] - 0.8 * left, rest[4] + 0.8 * left
        p = p + noise.normal(0, 0.005, p.shape)
        pose = solver.solve(BodyPoints(i, i / 30, p))
        worst = max(worst, abs(_angle_diff(pose_heading(pose), 0.0)))
    assert np.degrees(worst) < 20.0


def _median_flexion_error(solved, truth, limbs):
    """Median |flexion error| (degrees) over the frames of both sides' limbs together."""
    return np.degrees(np.median(np.concatenate(
        [np.abs(_flexion(solved, a, b, c) - _flexion(truth, a, b, c)) for a, b, c in limbs])))


KNEES = (("l_hip", "l_knee", "l_talocrural"), ("r_hip", "r_knee", "r_talocrural"))
ELBOWS = (("l_shoulder", "l_elbow", "l_radiocarpal"), ("r_shoulder", "r_elbow", "r_radiocarpal"))


@pytest.mark.parametrize("motion", ["walk_depth", "wave", "turn", "mocap_143_33",
                                    "mocap_16_18", "mocap_115_06"])
def test_studio_motions_meet_loose_error_floors(motion):
    joints, H, fps = _studio_truth(motion)
    parts = part_centres(joints, H)
    height = measure_height(parts[:10]).height
    assert height == pytest.approx(H, abs=0.002)
    solver = BodySolver(skeleton_for_height(height))
    sol = solver.solve_take(positions=parts, timestamps=np.arange(len(parts)) / fps)
    err = np.linalg.norm(sol.joints - joints, axis=-1)
    heading = np.degrees(_angle_diff(heading_of_joints(sol.joints), heading_of_joints(joints)))
    if motion.startswith("mocap"):  # real motion (retargeted onto the IK's own skeleton)
        assert err.mean() < 0.035 and np.median(heading) < 10.0
        assert _median_flexion_error(sol.joints, joints, KNEES) < 10.0
        assert _median_flexion_error(sol.joints, joints, ELBOWS) < 10.0
    else:
        assert err.mean() < 0.025 and err.max() < 0.15 and np.median(heading) < 5.0
        assert _median_flexion_error(sol.joints, joints, KNEES[:1]) < 5.0
        assert _median_flexion_error(sol.joints, joints, ELBOWS[1:]) < 5.0
    # The live path (one frame at a time) gives the same poses as the take solve.
    solver.reset()
    live = [solver.solve(p) for p in _points(parts, fps)]
    np.testing.assert_allclose(np.array([p.joints for p in live]), sol.joints, atol=1e-9)
    np.testing.assert_allclose(np.array([p.rotations for p in live]), sol.rotations,
                               atol=1e-9)


def test_a_standing_lean_bends_the_spine_over_feet_that_stay():
    """Bending forward from the hips' top (vl5) with the legs at rest: the pelvis stays over
    the feet, the spine takes a forward bend, the head is reached exactly."""
    skel = skeleton_for_height(1.75)
    n = 21
    bend = np.radians(np.linspace(0.0, 40.0, n))
    rot = kin.identity(n, N_JOINTS)
    rot[:, J["vl5"]] = kin.from_axis_angle([1.0, 0.0, 0.0], bend)  # about +X: forwards
    joints = kin.forward_kinematics(skel, np.broadcast_to(skel.rest[0], (n, 3)), rot)
    assert joints[-1, J["skullbase"], 1] < joints[0, J["skullbase"], 1] - 0.3  # forwards
    parts = part_centres(joints, skel.height)
    sol = BodySolver(skel).solve_take(positions=parts)
    np.testing.assert_allclose(sol.joints[:, 0, :2], joints[:, 0, :2], atol=1e-6)
    np.testing.assert_allclose(part_centres(sol.joints, skel.height)[:, 0], parts[:, 0],
                               atol=1e-9)
    spine = kin.rotate(sol.rotations[:, J["vl5"]], [0.0, 0.0, 1.0])
    solved = np.degrees(np.arctan2(-spine[:, 1], spine[:, 2]))  # forward bend of vl5
    assert np.all(np.diff(solved) > 0)  # bends further as the truth does
    # The head's drop is shared between the spine and the knees (legs_share): half of the
    # bend is the spine's; all of it with the legs alone deciding the root's height.
    assert 0.4 * 40 < solved[-1] < 0.8 * 40
    sol = BodySolver(skel, SolverConfig(legs_share=1.0)).solve_take(positions=parts)
    arms = [J[s + j] for s in ("l_", "r_") for j in ("elbow", "radiocarpal")]
    np.testing.assert_allclose(np.delete(sol.joints, arms, axis=1),
                               np.delete(joints, arms, axis=1), atol=1e-4)
    # (the elbows bend in their pole's plane, as in the rest pose)
    assert np.linalg.norm(sol.joints[:, arms] - joints[:, arms], axis=-1).max() < 0.015


def _hip_hinge(skel, degrees):
    """A straight-legged forward bend (touching the toes) by forward kinematics: the pelvis
    pitches forward about the hips, the legs stay vertical, the feet planted."""
    n = len(degrees)
    q = kin.from_axis_angle([1.0, 0.0, 0.0], np.radians(degrees))
    rot = kin.identity(n, N_JOINTS)
    rot[:, 0] = q
    for h in ("l_hip", "r_hip"):
        rot[:, J[h]] = kin.conjugate(q)
    joints = kin.forward_kinematics(skel, np.broadcast_to(skel.rest[0], (n, 3)), rot)
    hips = 0.5 * (joints[:, J["l_hip"]] + joints[:, J["r_hip"]])
    return joints + (0.5 * (skel.rest[J["l_hip"]] + skel.rest[J["r_hip"]]) - hips)[:, None]


def test_a_straight_legged_bend_keeps_the_legs_and_a_squat_the_trunk():
    """A head far forward, or below the hips, is a bend at the hips: the legs stay at rest
    and the root may be above the head (it used to go below it, the knees bending up to
    155 degrees and the pelvis under the floor at 150 degrees); a head that drops straight
    down is a squat: the root drops with it and the spine stays straight (it used to take
    half the drop, bending 62 degrees)."""
    skel = skeleton_for_height(1.75)
    degrees = np.arange(0.0, 151.0, 2.0)
    joints = _hip_hinge(skel, degrees)
    parts = part_centres(joints, skel.height)
    sol = BodySolver(skel).solve_take(positions=parts)
    hips = [J["l_hip"], J["r_hip"]]
    assert np.abs(sol.joints[:, hips, 2] - joints[:, hips, 2]).max() < 0.1
    # (the root is placed for a level pelvis: the hips' 9 cm above it, turned by the bend,
    # put the true root up to 16 cm higher at 150 degrees)
    assert np.abs(sol.joints[:, 0, 2] - joints[:, 0, 2]).max() < 0.17
    assert sol.joints[..., 2].min() > -0.005  # nothing under the floor
    knee = [_flexion(j, "l_hip", "l_knee", "l_talocrural") for j in (sol.joints, joints)]
    assert np.degrees(np.abs(knee[0] - knee[1])).max() < 35.0
    solver = BodySolver(skel)  # the live path agrees
    live = np.array([solver.solve(p).joints for p in _points(parts, 30.0)])
    np.testing.assert_allclose(live, sol.joints, atol=1e-9)
    rest = part_centres(skel.rest, skel.height)
    for drop in (0.1, 0.2, 0.4):
        parts = np.repeat(rest[None], 5, axis=0)
        parts[:, :3, 2] -= drop  # head and hands straight down, feet planted
        sol = BodySolver(skel).solve_take(positions=parts)
        assert skel.rest[0, 2] - sol.joints[-1, 0, 2] == pytest.approx(drop, abs=0.005)
        spine = 2.0 * np.degrees(np.arccos(min(abs(sol.rotations[-1, J["vl5"], 0]), 1.0)))
        assert spine < 2.0


def test_the_root_height_heuristics_on_real_motion():
    """Crouching to pick a box up (115_06) and standing (143_33): the root height from the
    legs and the head together keeps the crouch and the standing knees; from the head alone
    (a rigid trunk, legs_share=0) it drops far too low."""
    for motion, knee in (("mocap_115_06", 8.0), ("mocap_143_33", 8.0)):
        joints, H, fps = _studio_truth(motion)
        parts = part_centres(joints, H)
        ts = np.arange(len(parts)) / fps
        both = BodySolver(skeleton_for_height(H)).solve_take(positions=parts, timestamps=ts)
        head = BodySolver(skeleton_for_height(H), SolverConfig(legs_share=0.0)).solve_take(
            positions=parts, timestamps=ts)
        z = np.abs(both.joints[:, 0, 2] - joints[:, 0, 2])
        z_head = np.abs(head.joints[:, 0, 2] - joints[:, 0, 2])
        assert z.max() < 0.06 and z.max() < 0.5 * z_head.max(), motion
        assert _median_flexion_error(both.joints, joints, KNEES) < knee
        assert _median_flexion_error(head.joints, joints, KNEES) > knee


def test_raised_feet_pitch_on_ball_and_heel_in_a_real_walk():
    joints, H, fps = _studio_truth("mocap_16_18")
    parts = part_centres(joints, H)
    ts = np.arange(len(parts)) / fps
    ankles = [J["l_talocrural"], J["r_talocrural"]]
    err = {}
    for pitch in (SolverConfig().max_foot_pitch, 0.0):
        sol = BodySolver(skeleton_for_height(H), SolverConfig(max_foot_pitch=pitch)).solve_take(
            positions=parts, timestamps=ts)
        err[pitch] = np.linalg.norm(sol.joints[:, ankles] - joints[:, ankles], axis=-1)
        # the feet still reach their centres exactly (the pitch is the foot's own)
        reached = sol.residuals[:, 2:] < 1e-9
        solved = part_centres(sol.joints, H)[:, 3:]
        assert np.abs(solved - parts[:, 3:])[reached].max() < 1e-9
    pitched, flat = err[SolverConfig().max_foot_pitch], err[0.0]
    assert pitched.mean() < 0.8 * flat.mean() and np.percentile(pitched, 95) < 0.06


# --- lost parts -------------------------------------------------------------------------------

def test_lost_parts_never_produce_nan_and_hold_relative_to_the_body():
    joints, H, fps = _studio_truth("walk_depth")
    parts = part_centres(joints, H)
    lossy = parts.copy()
    lossy[40:60, 1] = np.nan  # left hand lost for 20 frames
    lossy[50:55, 0] = np.nan  # head lost
    lossy[70:75, 3:] = np.nan  # both feet lost
    lossy[90, :] = np.nan  # everything lost for one frame
    solver = BodySolver(skeleton_for_height(H))
    sol = solver.solve_take(positions=lossy, timestamps=np.arange(len(parts)) / fps)
    assert np.all(np.isfinite(sol.joints)) and np.all(np.isfinite(sol.rotations))
    err = np.linalg.norm(sol.joints - joints, axis=-1)
    assert err[40:95].mean() < 0.08  # the held parts stay near the truth
    # Live: the same, frame by frame, and a solver that never saw a part places it.
    solver.reset()
    live = [solver.solve(p) for p in _points(lossy, fps)]
    assert all(np.all(np.isfinite(p.joints)) for p in live)
    first = parts[0].copy()
    first[[1, 3]] = np.nan  # left hand and left foot never seen yet
    solver.reset()
    pose = solver.solve(BodyPoints(0, 0.0, first))
    assert np.all(np.isfinite(pose.joints))
    assert pose.joints[J["l_radiocarpal"], 0] > 0.1 and pose.joints[J["l_talocrural"], 0] > 0
    solver.reset()
    nothing = solver.solve(BodyPoints(0, 0.0))  # nothing at all: the rest pose
    np.testing.assert_allclose(nothing.joints, solver.skeleton.rest, atol=1e-9)


def test_previous_pose_carries_the_history():
    joints, H, fps = _studio_truth("turn")
    parts = part_centres(joints, H)
    solver = BodySolver(skeleton_for_height(H))
    k = 150  # mid-turn
    poses = [solver.solve(p) for p in _points(parts[: k + 1], fps)]
    other = BodySolver(skeleton_for_height(H))
    lost = parts[k + 1].copy()
    lost[1:3] = np.nan
    resumed = other.solve(BodyPoints(k + 1, (k + 1) / fps, lost), previous=poses[-1])
    assert _angle_diff(heading_of_joints(resumed.joints), heading_of_joints(joints[k + 1])) < 0.2
    hands = part_centres(resumed.joints, H)[1:3]
    assert np.linalg.norm(hands - parts[k + 1, 1:3], axis=1).max() < 0.08


# --- height -----------------------------------------------------------------------------------

@pytest.mark.parametrize("height", [1.52, 1.75, 1.95])
def test_height_from_the_reference_pose(height):
    skel = skeleton_for_height(height)
    parts = part_centres(skel.rest, height)
    noisy = parts + rng.normal(0.0, 0.01, (30, 5, 3))
    noisy[5] += [0.0, 0.0, 0.5]  # a mislabelled frame
    m = measure_height(noisy)
    assert m.height == pytest.approx(height, abs=0.02) and m.frames >= 25
    pts = _points(noisy, 30.0)
    pts[3].states[0] = PartState.PREDICTED  # not measured: not used
    assert measure_height(pts).frames < m.frames + 1


def test_height_from_the_head_and_one_foot_when_the_other_is_lost():
    skel = skeleton_for_height(1.65)
    parts = part_centres(skel.rest, 1.65) + rng.normal(0.0, 0.01, (30, 5, 3))
    pts = _points(parts, 30.0)
    for p in pts:  # the right foot lost in every reference frame
        p.states[4] = PartState.LOST
        p.positions[4] = np.nan
    m = measure_height(pts)
    assert m.height == pytest.approx(1.65, abs=0.02) and m.method == "head and one foot"
    assert measure_height(_points(parts, 30.0)).method == "head and both feet"
    for p in pts:  # both feet lost: nothing to measure from
        p.states[3] = PartState.LOST
    with pytest.raises(LearningError, match="cannot measure the performer's height"):
        measure_height(pts)


def test_height_measurement_refuses_bad_input():
    skel = skeleton_for_height(1.75)
    parts = np.repeat(part_centres(skel.rest, 1.75)[None], 10, 0)
    lifted = parts.copy()
    lifted[:, 3, 2] += 0.3  # standing on one leg: not a reference pose
    with pytest.raises(LearningError, match="height"):
        measure_height(lifted)
    with pytest.raises(LearningError, match="outside"):
        measure_height(parts * [1.0, 1.0, 0.4])


def test_solver_config_changes_the_heuristics():
    joints, H, fps = _studio_truth("walk_depth")
    parts = part_centres(joints, H)
    skel = skeleton_for_height(H)
    a = BodySolver(skel).solve_take(positions=parts)
    b = BodySolver(skel, SolverConfig(elbow_pole=(0.0, 1.0, 1.0))).solve_take(positions=parts)
    elbow = J["l_elbow"]
    assert np.abs(a.joints[:, elbow] - b.joints[:, elbow]).max() > 0.01
