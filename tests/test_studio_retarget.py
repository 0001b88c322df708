"""The mocap retarget: real CMU motion on the studio's standard anthropometric performer."""

import numpy as np
import pytest

from golem_addon.body import kinematics as kin
from golem_addon.body.skeleton import (
    JOINT_INDEX,
    PARENTS,
    _foot_axes,
    skeleton_for_height,
)
from golem_addon.studio import StudioConfig, motion_truth, render_take, studio_cameras
from golem_addon.studio.body import performer_primitives
from golem_addon.studio.mocap import (
    CLIPS,
    _natural,
    _sample,
    load_subject,
    mocap_motion,
    mocap_placement,
)

J = JOINT_INDEX


def _performer(name):
    return motion_truth(name).performer()


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_segments_are_the_anthropometric_skeletons_on_every_frame(name):
    mt = _performer(name)
    rest = skeleton_for_height(mt.height).rest
    want = np.linalg.norm(rest[1:] - rest[PARENTS[1:]], axis=-1)
    got = np.linalg.norm(mt.joints[:, 1:] - mt.joints[:, PARENTS[1:]], axis=-1)
    np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), atol=1e-9)


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_forward_kinematics_of_the_truth_pose_gives_the_truth_joints(name):
    mt = _performer(name)
    fk = kin.forward_kinematics(skeleton_for_height(mt.height), mt.root_translation,
                                mt.rotations)
    np.testing.assert_allclose(fk, mt.joints, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(mt.rotations, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(mt.root_translation, mt.joints[:, 0], atol=1e-12)


def test_rendered_mocap_take_carries_the_pose():
    config = StudioConfig(size=(96, 72), background_frames=2, reference_frames=2,
                          transition_frames=3)
    take = render_take("mocap_143_30", seconds=0.3, config=config)
    t = take.truth
    a = take.ranges["reference"][0]
    assert np.all(np.isnan(t.rotations[:a])) and np.all(np.isfinite(t.rotations[a:]))
    fk = kin.forward_kinematics(skeleton_for_height(t.height), t.root_translation[a:],
                                t.rotations[a:])
    np.testing.assert_allclose(fk, t.joints[a:], atol=1e-9)
    # motion_truth is the same truth, without rendering
    mt = motion_truth("mocap_143_30", 0.3, config)
    assert mt.ranges == take.ranges and mt.fps == take.fps and mt.height == t.height
    for k in ("joints", "parts", "root_translation", "rotations"):
        np.testing.assert_array_equal(getattr(mt, k), getattr(t, k))


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_left_is_left_facing_the_cameras_and_along_the_feet(name):
    mt = _performer(name)
    ref = mt.joints[0]
    for s in ("hip", "knee", "talocrural", "shoulder", "elbow", "radiocarpal"):
        assert ref[J["l_" + s], 0] > ref[J["r_" + s], 0] + 0.05, s  # left on +X
    # On every frame the body's left lies to the left of where the toes point (a mirrored
    # retarget would put it on the right).
    f = sum(_foot_axes(mt.joints[:, J[s + "talocrural"]],
                       mt.joints[:, J[s + "metatarsophalangeal_2"]])[0] for s in ("l_", "r_"))
    left = (mt.joints[:, J["l_hip"]] - mt.joints[:, J["r_hip"]]
            + mt.joints[:, J["l_shoulder"]] - mt.joints[:, J["r_shoulder"]])
    assert np.all(np.cross(f, left)[:, 2] > 0)


def _lowest_points(joints, height):
    """Exact lowest z (F, primitives) of every body primitive (ellipsoids, then capsules)."""
    pr = performer_primitives(joints, height)
    ell = pr.ell_centre[..., 2] - np.sqrt(np.sum((pr.ell_semi * pr.ell_axes[..., 2]) ** 2, -1))
    cap = np.minimum(pr.cap_a[..., 2], pr.cap_b[..., 2]) - pr.cap_r
    return ell, cap, pr.ell_label


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_feet_stay_on_the_floor(name):
    mt = _performer(name)
    ell, cap, labels = _lowest_points(mt.joints, mt.height)
    shoes = np.isin(labels, (4, 5))  # l_foot, r_foot
    np.testing.assert_allclose(ell[:, shoes].min(axis=1), 0.0, atol=1e-9)  # never float
    assert ell.min() > -1e-9 and cap.min() > -0.01  # nothing sinks into the floor
    if name in ("mocap_143_33", "mocap_143_30", "mocap_115_06"):  # standing: both planted
        # (within 2 cm: the clips' own planted feet differ in height by up to 1.5 cm)
        both = ell[:, shoes].max(axis=1) < 0.02
        assert both.mean() > 0.9


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_the_clips_own_motion_is_kept(name):
    """Segment directions, timing and the root path are the clip's own (placed)."""
    filename = CLIPS[name][0]
    sub = load_subject(filename)
    clip = sub.clip
    world_q, root, place = _natural(filename, 30.0)
    quats = kin.from_matrix(clip.local_rotations(slice(1, None)))
    q, r = _sample(quats, clip.root_positions(slice(1, None)),
                   np.arange(len(world_q)) / 30.0 * clip.fps)
    pos = place.points(sub.cmu_world(q, r)[0])
    joints = kin.forward_kinematics(sub.skeleton, root, kin.local_from_world(world_q))
    n = clip.names
    for (a, b), (ca, cb) in ((("l_hip", "l_knee"), ("LeftUpLeg", "LeftLeg")),
                             (("r_knee", "r_talocrural"), ("RightLeg", "RightFoot")),
                             (("l_shoulder", "l_elbow"), ("LeftArm", "LeftForeArm")),
                             (("r_elbow", "r_radiocarpal"), ("RightForeArm", "RightHand"))):
        d = joints[:, J[b]] - joints[:, J[a]]
        e = pos[:, n.index(cb)] - pos[:, n.index(ca)]
        cos = np.sum(d * e, -1) / np.linalg.norm(d, axis=-1) / np.linalg.norm(e, axis=-1)
        assert cos.min() > 1.0 - 1e-9, (a, b)
    hip = 0.5 * (joints[:, J["l_hip"]] + joints[:, J["r_hip"]])
    cmu_hip = 0.5 * (pos[:, n.index("LeftUpLeg")] + pos[:, n.index("RightUpLeg")])
    np.testing.assert_allclose(hip[:, :2], cmu_hip[:, :2], atol=1e-9)
    # Vertically the feet are put on the floor, which the clip's are not quite (its floor
    # drifts by up to 6 cm in 07_01): beyond that the pelvis moves up and down as the clip's.
    low = np.min([pos[:, n.index(c), 2] for c in ("LeftFoot", "LeftToeBase", "RightFoot",
                                                  "RightToeBase")], axis=0)
    assert np.ptp(hip[:, 2] - cmu_hip[:, 2] + low) < 0.04


def test_heights_follow_the_subjects():
    h = {name: mocap_motion(name, 30.0, None, 4).height for name in CLIPS}
    assert h["mocap_143_33"] == h["mocap_143_30"] < 1.55
    assert all(1.6 < h[n] < 1.8 for n in ("mocap_07_01", "mocap_16_18", "mocap_115_06"))


def test_mocap_16_18_keeps_its_whole_turn_and_07_01_its_whole_walk():
    clip = load_subject("16_18.bvh").clip
    mt = _performer("mocap_16_18")
    a, b = mt.ranges["motion"]
    assert (b - a) / mt.fps == pytest.approx((clip.n_frames - 2) / clip.fps, abs=1 / 30)
    left = mt.joints[a:, J["l_hip"]] - mt.joints[a:, J["r_hip"]]
    heading = np.degrees(np.unwrap(np.arctan2(left[:, 1], left[:, 0])))
    assert 80 < np.median(heading[-10:]) - np.median(heading[:10]) < 100
    mt = _performer("mocap_07_01")
    a, b = mt.ranges["motion"]
    hip = mt.joints[a:b, J["l_hip"], :2]
    assert np.linalg.norm(hip[-1] - hip[0]) > 3.3  # the whole 3.6 m walk
    assert not mocap_placement("mocap_07_01").on_floor  # its feet overstep the corners a bit
    assert mocap_placement("mocap_16_18").on_floor


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_the_performer_stays_in_both_images(name):
    mt = _performer(name)
    corners = performer_primitives(mt.joints, mt.height).bounds()
    for cam in studio_cameras(StudioConfig()):
        uv = cam.project(corners.reshape(-1, 3))
        w, h = cam.size
        assert np.all(uv >= 0) and np.all(uv[:, 0] <= w - 1) and np.all(uv[:, 1] <= h - 1)
        assert np.all(cam.depth(corners.reshape(-1, 3)) > 0.5)
