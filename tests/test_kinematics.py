import numpy as np
import pytest

from golem_addon.body import kinematics as kin
from golem_addon.body.skeleton import JOINT_INDEX, N_JOINTS, skeleton_for_height

rng = np.random.default_rng(7)


def random_quats(n):
    return kin.normalize(rng.normal(size=(n, 4)))


def test_matrix_round_trip_and_rotate_agree():
    q = random_quats(200)
    m = kin.to_matrix(q)
    assert np.allclose(m @ np.swapaxes(m, -1, -2), np.eye(3), atol=1e-12)
    back = kin.from_matrix(m)
    assert np.allclose(np.abs(np.sum(back * q, -1)), 1.0, atol=1e-9)  # same rotation (+-q)
    v = rng.normal(size=(200, 3))
    assert np.allclose(kin.rotate(q, v), np.einsum("nij,nj->ni", m, v), atol=1e-12)


def test_multiply_composes_like_matrices():
    a, b = random_quats(50), random_quats(50)
    assert np.allclose(kin.to_matrix(kin.multiply(a, b)), kin.to_matrix(a) @ kin.to_matrix(b))


def test_between_and_slerp():
    a, b = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    q = kin.between(a, b)
    rotated = kin.rotate(q, a)
    assert np.allclose(rotated / np.linalg.norm(rotated, axis=1, keepdims=True),
                       b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-9)
    opp = kin.between([[1.0, 0, 0]], [[-1.0, 0, 0]])
    assert np.allclose(kin.rotate(opp, [1.0, 0, 0]), [[-1, 0, 0]], atol=1e-9)
    qa, qb = random_quats(10), random_quats(10)
    assert np.allclose(np.abs(np.sum(kin.slerp(qa, qb, 0.0) * qa, -1)), 1)
    assert np.allclose(np.abs(np.sum(kin.slerp(qa, qb, 1.0) * qb, -1)), 1)
    half = kin.slerp(kin.IDENTITY, kin.from_axis_angle([0, 0, 1], np.pi / 2), 0.5)
    assert kin.angle(half) == pytest.approx(np.pi / 4)


def test_forward_kinematics_rest_and_rigid_motion():
    s = skeleton_for_height(1.7)
    rest = kin.forward_kinematics(s, s.rest[0], kin.identity(N_JOINTS))
    assert np.allclose(rest, s.rest)
    rot = kin.identity(N_JOINTS)
    rot[0] = kin.from_axis_angle([0, 0, 1], np.radians(90))  # turn the whole body left
    moved = kin.forward_kinematics(s, s.rest[0] + [1, 2, 0], rot)
    expect = kin.rotate(rot[0], s.rest - s.rest[0]) + s.rest[0] + [1, 2, 0]
    assert np.allclose(moved, expect)
    # Bending the left elbow moves only the wrist, and keeps the forearm length.
    rot = kin.identity(N_JOINTS)
    rot[JOINT_INDEX["l_elbow"]] = kin.from_axis_angle([1, 0, 0], np.radians(90))
    bent = kin.forward_kinematics(s, s.rest[0], rot)
    changed = np.flatnonzero(np.any(np.abs(bent - s.rest) > 1e-12, axis=1))
    assert changed.tolist() == [JOINT_INDEX["l_radiocarpal"]]
    e, w = JOINT_INDEX["l_elbow"], JOINT_INDEX["l_radiocarpal"]
    assert np.linalg.norm(bent[w] - bent[e]) == pytest.approx(s.length("forearm"))


def test_batched_fk_and_local_world_round_trip():
    s = skeleton_for_height(1.8)
    local = random_quats(3 * N_JOINTS).reshape(3, N_JOINTS, 4)
    world = kin.world_rotations(local)
    back = kin.local_from_world(world)
    assert np.allclose(np.abs(np.sum(back * local, -1)), 1.0)
    joints = kin.forward_kinematics(s, np.zeros((3, 3)), local)
    single = kin.forward_kinematics(s, np.zeros(3), local[1])
    assert joints.shape == (3, N_JOINTS, 3) and np.allclose(joints[1], single)


def test_from_matrix_is_exact_near_half_turns_and_keeps_w_non_negative():
    # The direct (trace) formula serves most rotations; near 180 degrees Shepperd's method
    # takes over: both must give the same rotation to full precision, with w >= 0.
    axes = rng.normal(size=(4000, 3))
    angles = np.concatenate([rng.uniform(0, np.pi, 2000), np.pi - rng.uniform(0, 0.3, 2000)])
    q = kin.from_axis_angle(axes, angles)
    back = kin.from_matrix(kin.to_matrix(q))
    assert np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(np.abs(np.sum(back * q, -1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(kin.to_matrix(back), kin.to_matrix(q), atol=1e-12)
    half = kin.from_matrix(np.diag([1.0, -1.0, -1.0]))  # exactly pi about x
    np.testing.assert_allclose(np.abs(half), [0.0, 1.0, 0.0, 0.0], atol=1e-12)
