import numpy as np
import pytest

from golem_addon.body import skeleton as sk


@pytest.mark.parametrize("height", [1.55, 1.75, 1.92])
def test_segments_follow_anthropometric_ratios_on_both_sides(height):
    s = sk.skeleton_for_height(height)
    J = sk.JOINT_INDEX
    for side in ("l_", "r_"):
        for a, b, ratio in [("shoulder", "elbow", "upper_arm"), ("elbow", "radiocarpal", "forearm"),
                            ("hip", "knee", "thigh"), ("knee", "talocrural", "shank")]:
            d = np.linalg.norm(s.rest[J[side + b]] - s.rest[J[side + a]])
            assert d == pytest.approx(sk.RATIOS[ratio] * height, rel=1e-9)
    left = s.rest[[J[j] for j in sk.JOINTS if j.startswith("l_")]]
    right = s.rest[[J["r_" + j[2:]] for j in sk.JOINTS if j.startswith("l_")]]
    assert np.allclose(left * [-1, 1, 1], right)


def test_rest_pose_stands_on_the_floor_facing_minus_y():
    s = sk.skeleton_for_height(1.8)
    assert s.sites["skull_vertex"][2] == pytest.approx(1.8)
    for side in ("l_", "r_"):
        assert abs(s.sites[side + "heel"][2]) < 0.02 and abs(s.sites[side + "toe_tip"][2]) < 0.02
        assert s.sites[side + "toe_tip"][1] < s.sites[side + "heel"][1]  # toes point to -Y
    assert s.joint("l_shoulder")[0] > 0  # the figure's left is +X
    hip = s.joint("l_hip")[2] / 1.8
    assert hip == pytest.approx(0.530, abs=0.01)
    assert s.joint("l_radiocarpal")[2] / 1.8 == pytest.approx(0.485, abs=0.015)
    assert np.allclose(sk.trunk_forward(s.rest), [0, -1, 0], atol=0.05)


def test_hierarchy_and_names():
    assert len(sk.JOINTS) == 18
    assert all(sk.PARENTS[i] < i for i in range(1, 18)) and sk.PARENTS[0] == -1
    assert sk.canonical_name("l_wrist") == "l_radiocarpal"
    assert sk.canonical_name("HumanoidRoot") == "humanoid_root"
    with pytest.raises(ValueError, match="not an H-Anim"):
        sk.canonical_name("LeftHand")
    assert np.linalg.det(sk.SPEC_TO_WORLD) == pytest.approx(1.0)
    assert np.allclose(sk.spec_to_world([0, 1, 0]), [0, 0, 1])
    assert np.allclose(sk.world_to_spec(sk.spec_to_world([0.1, 0.2, 0.3])), [0.1, 0.2, 0.3])


def test_part_centres_sit_at_head_hands_and_feet():
    s = sk.skeleton_for_height(1.75)
    c = sk.part_centres(s.rest, s.height)
    assert c.shape == (5, 3)
    assert 1.55 < c[0, 2] < 1.7  # head
    assert c[1, 2] < s.joint("l_radiocarpal")[2] and c[1, 0] > 0  # left hand below the wrist
    assert 0.0 < c[3, 2] < 0.07 and c[3, 0] > 0  # left foot on the floor, left side
    batch = sk.part_centres(np.stack([s.rest, s.rest + [1, 0, 0]]), s.height)
    assert np.allclose(batch[1] - batch[0], [1, 0, 0])
