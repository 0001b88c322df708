"""Studio motions: the BVH reader on the real clips, mocap mapping, procedural gait, framing."""

import cv2
import numpy as np
import pytest

from golem_addon.body.kinematics import forward_kinematics
from golem_addon.body.skeleton import JOINT_INDEX, skeleton_for_height, trunk_forward
from golem_addon.studio import StudioConfig, studio_cameras
from golem_addon.studio.body import performer_primitives
from golem_addon.studio.bvh import read_bvh
from golem_addon.studio.config import FLOOR_HALF
from golem_addon.studio.mocap import CLIPS, CMU_SCALE, DATA_DIR, Subject, mocap_motion
from golem_addon.studio.motions import PROCEDURAL, procedural_motion

J = JOINT_INDEX
FRAMES = {"07_01": 317, "16_18": 521, "143_33": 362, "143_30": 371, "115_06": 358}


@pytest.mark.parametrize("name", sorted(FRAMES))
def test_bvh_reader_on_real_clips(name):
    clip = read_bvh(DATA_DIR / f"{name}.bvh")
    header = (DATA_DIR / f"{name}.bvh").read_text().split("Frames:")[1].split()[0]
    assert clip.n_frames == int(header) == FRAMES[name]
    assert clip.fps == pytest.approx(120.0, rel=1e-3)
    assert len(clip.names) == 31 and clip.motion.shape[1] == 96
    assert clip.channels[1] == ["Zrotation", "Yrotation", "Xrotation"]
    # Frame 1 is the T-pose: root rotation zero.
    assert np.allclose(clip.motion[0, 3:6], 0, atol=1e-6)
    sub = Subject(clip)
    assert 1.45 < sub.height < 1.95
    # H is the subject's anthropometric height from the legs: the retargeted legs are the
    # subject's length.
    leg = sum(np.linalg.norm(clip.offsets[clip.index(j)]) for j in ("LeftLeg", "LeftFoot"))
    assert sub.skeleton.length("thigh") + sub.skeleton.length("shank") == pytest.approx(
        leg * CMU_SCALE, rel=1e-9)
    pos, _, _ = clip.fk(clip.local_rotations(), clip.root_positions())
    hips = pos[1:, 0, 1] * CMU_SCALE  # BVH Y up
    feet = pos[1:, clip.index("LeftToeBase"), 1] * CMU_SCALE
    assert 0.55 < hips.min() and hips.max() < 1.1  # the README's measured hip heights
    assert -0.1 < feet.min() < 0.15


def test_bvh_fk_matches_readme_paths():
    # 16_18 (README): hips travel from about (-0.45, 1.82) to (1.06, -0.87) m in Blender's
    # Z-up frame, where (x, y, z)_bvh -> (x, -z, y).
    clip = read_bvh(DATA_DIR / "16_18.bvh")
    pos, _, _ = clip.fk(clip.local_rotations(slice(1, None)), clip.root_positions(slice(1, None)))
    hips = pos[:, 0] * CMU_SCALE
    start = np.array([hips[0, 0], -hips[0, 2]])
    end = np.array([hips[-1, 0], -hips[-1, 2]])
    assert np.allclose(start, [-0.45, 1.82], atol=0.1)
    assert np.allclose(end, [1.06, -0.87], atol=0.1)


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_mocap_takes_face_the_cameras_left_on_plus_x(name):
    pm = mocap_motion(name, 30.0, None, 6)
    ref = pm.reference  # the reference pose faces the cameras
    assert ref[J["l_hip"], 0] > ref[J["r_hip"], 0]
    assert ref[J["l_shoulder"], 0] > ref[J["r_shoulder"], 0]
    assert trunk_forward(ref)[1] < -0.99
    # The clip is turned as little as the floor allows from "the first frame faces the
    # cameras" (07_01 walks its 3.6 m along the floor's diagonal).
    f = trunk_forward(pm.motion[0])
    assert f[1] < (-0.7 if name == "mocap_07_01" else -0.9)
    # root path on the floor; an upright standing height
    root = pm.motion[:, J["humanoid_root"], :2]
    assert np.all(np.abs(root) <= FLOOR_HALF)
    head = pm.reference[J["skullbase"], 2]
    assert 0.85 * pm.height < head < 0.97 * pm.height
    assert len(pm.motion) >= 75  # the whole clip (2.5 s at least)


def test_mocap_turn_and_occlusion_content():
    pm = mocap_motion("mocap_16_18", 30.0, None, 6)
    f = trunk_forward(pm.motion)
    heading = np.degrees(np.unwrap(np.arctan2(f[:, 1], f[:, 0])))
    turn = np.median(heading[-10:]) - np.median(heading[:10])
    assert 75 < turn < 105  # the whole 90 degree left turn (counter-clockwise from above)
    pm = mocap_motion("mocap_143_33", 30.0, None, 6)
    from golem_addon.body.skeleton import part_centres

    parts = part_centres(pm.motion, pm.height)
    hand_head = np.linalg.norm(parts[:, 1:3] - parts[:, :1], axis=-1).min(axis=1)
    assert np.mean(hand_head < 0.2) > 0.1  # peek-a-boo: hands at the face


def test_mocap_seconds_plays_back_and_forth():
    pm = mocap_motion("mocap_143_30", 30.0, 8.0, 4)
    assert len(pm.motion) == 240
    step = np.linalg.norm(np.diff(pm.motion, axis=0), axis=-1).max()
    assert step < 0.2  # continuous: no jump when the clip turns round


def test_procedural_truth_is_forward_kinematics():
    pm = procedural_motion("walk_depth", 30.0, 1.75, None, 5)
    skel = skeleton_for_height(1.75)
    joints = np.concatenate([pm.reference[None], pm.transition, pm.motion])
    fk = forward_kinematics(skel, pm.root_translation, pm.rotations)
    assert np.allclose(fk, joints, atol=1e-9)
    # reference pose: arms about 25 degrees from the body, feet under the hips
    ref = pm.reference
    for s in ("l_", "r_"):
        arm = ref[J[s + "radiocarpal"]] - ref[J[s + "shoulder"]]
        ang = np.degrees(np.arctan2(abs(arm[0]), -arm[2]))
        assert 20 < ang < 30
        assert abs(ref[J[s + "talocrural"], 0] - ref[J[s + "hip"], 0]) < 0.03


def test_walk_feet_do_not_slide_and_knees_bend():
    pm = procedural_motion("walk_depth", 30.0, 1.75, None, 0)
    m = pm.motion
    rest_ankle = pm.reference[J["l_talocrural"], 2]
    y = m[:, J["humanoid_root"], 1]
    assert y.max() > 1.0 and y.min() < -1.0  # depth change across the floor
    for s in ("l_", "r_"):
        a = m[:, J[s + "talocrural"]]
        planted = np.abs(a[:, 2] - rest_ankle) < 1e-3
        v = np.linalg.norm(np.diff(a[:, :2], axis=0), axis=-1)
        both = planted[1:] & planted[:-1]
        assert both.mean() > 0.3
        assert v[both].max() < 2e-3  # a planted foot stays put (m per frame)
        thigh = m[:, J[s + "knee"]] - m[:, J[s + "hip"]]
        shank = m[:, J[s + "talocrural"]] - m[:, J[s + "knee"]]
        cos = np.sum(thigh * shank, -1) / np.linalg.norm(thigh, axis=-1) / np.linalg.norm(
            shank, axis=-1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() > 20


def test_turn_changes_heading_both_ways():
    pm = procedural_motion("turn", 30.0, 1.75, None, 0)
    f = trunk_forward(pm.motion)
    heading = np.degrees(np.arctan2(f[:, 0], -f[:, 1]))  # 0 = facing the cameras
    assert heading.max() > 90 and heading.min() < -90


def _bounds_in_image(joints, height, cams):
    prims = performer_primitives(joints, height)
    corners = prims.bounds().reshape(-1, 3)
    for cam in cams:
        uv = cam.project(corners)
        w, h = cam.size
        if not (np.all(uv >= 0) and np.all(uv[:, 0] <= w - 1) and np.all(uv[:, 1] <= h - 1)):
            return False
    return True


def test_performer_stays_in_frame_on_the_floor_corners():
    cams = studio_cameras(StudioConfig())
    pm = procedural_motion("wave", 30.0, 1.9, None, 0)  # a tall performer, a hand raised
    frames = [pm.reference, pm.motion[len(pm.motion) // 4], pm.motion[3 * len(pm.motion) // 4]]
    for cx in (-FLOOR_HALF, FLOOR_HALF):
        for cy in (-FLOOR_HALF, FLOOR_HALF):
            for joints in frames:
                moved = joints + np.array([cx, cy, 0.0])
                assert _bounds_in_image(moved, 1.9, cams), (cx, cy)


@pytest.mark.parametrize("name", sorted(PROCEDURAL))
def test_every_procedural_motion_stays_in_frame(name):
    cams = studio_cameras(StudioConfig())
    pm = procedural_motion(name, 10.0, 1.75, None, 0)
    for joints in pm.motion[::3]:
        assert _bounds_in_image(joints, 1.75, cams)


def test_reference_pose_hands_clear_of_hips(small_take):
    take = small_take
    for i in range(*take.ranges["reference"]):
        for s in (0, 1):
            skin = np.isin(take.labels[s, i], (1, 2, 3)).astype(np.uint8)
            n, lab = cv2.connectedComponents(skin, connectivity=8)
            assert n - 1 == 3, (i, s)  # head and two hands, separate
            assert not take.truth.occluded[i, s].any()


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_mocap_reference_blends_smoothly_into_the_clip(name):
    pm = mocap_motion(name, 30.0, None, 15)
    seq = np.concatenate([pm.reference[None], pm.transition, pm.motion[:1]])
    step = np.linalg.norm(np.diff(seq, axis=0), axis=-1).max(axis=1)
    assert step.max() < 0.06  # m per frame at 30 fps over the 0.5 s blend
    # reference pose: arms about 25 degrees from the body, legs straight and vertical
    ref = pm.reference
    for s in ("l_", "r_"):
        arm = ref[J[s + "radiocarpal"]] - ref[J[s + "shoulder"]]
        assert 18 < np.degrees(np.arctan2(np.hypot(arm[0], arm[1]), -arm[2])) < 32
        leg = ref[J[s + "talocrural"]] - ref[J[s + "hip"]]
        assert np.degrees(np.arctan2(np.hypot(leg[0], leg[1]), -leg[2])) < 8
