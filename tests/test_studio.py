"""The synthetic studio: the truth is right, occlusion is physical, takes are reproducible."""

import numpy as np
import pytest

from golem_addon.studio import StudioConfig, list_motions, render_take, studio_cameras
from golem_addon.studio.config import DEFAULT_COLOURS
from golem_addon.tracking.types import PARTS


def _colour_dist(pix, colour):
    """Chromaticity distance: rendered colours are the albedo times a shade factor."""
    p = np.asarray(pix, float) + 1.0
    c = np.asarray(colour, float) + 1.0
    p /= p.sum(-1, keepdims=True)
    c /= c.sum()
    return np.abs(p - c).sum(-1)


def test_cameras_left_at_minus_x(small_config):
    left, right = studio_cameras(small_config)
    assert left.centre[0] < 0 < right.centre[0]
    assert np.linalg.norm(left.centre - right.centre) == pytest.approx(4.0)
    assert left.size == (160, 120)


def test_truth_centres_show_their_colours(small_take):
    take = small_take
    t = take.truth
    a, b = take.ranges["reference"][0], len(take)
    checked = 0
    for i in range(a, b, 3):
        for s, frames in enumerate((take.left, take.right)):
            for p, name in enumerate(PARTS):
                if t.occluded[i, s, p] or t.visible[i, s, p] < 4:
                    continue
                u, v = np.rint(t.parts_px[i, s, p]).astype(int)
                pix = frames[i, v, u]
                assert take.labels[s, i, v, u] == p + 1, (i, s, name)
                d = {k: _colour_dist(pix, c) for k, c in DEFAULT_COLOURS.items()}
                assert min(d, key=d.get) == ("skin" if p < 3 else "shoes"), (i, s, name, pix)
                checked += 1
    assert checked > 100


def test_visible_centroids_lie_in_their_region(small_take):
    take = small_take
    t = take.truth
    for i in range(take.ranges["reference"][0], len(take), 4):
        for s in (0, 1):
            for p in range(5):
                if t.visible[i, s, p] == 0:
                    assert np.all(np.isnan(t.centroid[i, s, p]))
                    continue
                u, v = t.centroid[i, s, p]
                lab = take.labels[s, i]
                near = lab[int(v) - 1:int(v) + 3, int(u) - 1:int(u) + 3]
                assert np.any(near == p + 1)


def test_background_frames_are_empty(small_take):
    a, b = small_take.ranges["background"]
    assert np.all(np.isnan(small_take.truth.parts[a:b]))
    assert np.all(small_take.labels[:, a:b] == 0)
    # noise differs between frames, the scene does not
    d = small_take.left[a].astype(int) - small_take.left[a + 1].astype(int)
    assert 1.0 < d.std() < 5.0 and abs(d.mean()) < 0.2


def test_right_camera_gain(small_take):
    a, b = small_take.ranges["background"]
    ratio = small_take.right[a:b].mean() / small_take.left[a:b].mean()
    assert 1.0 < ratio < 1.1


def test_determinism(small_config):
    a = render_take("wave", seconds=0.3, config=small_config)
    b = render_take("wave", seconds=0.3, config=small_config)
    c = render_take("wave", seconds=0.3, config=small_config.replace(seed=1))
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert not np.array_equal(a.left, c.left)
    assert np.array_equal(a.truth.parts, c.truth.parts, equal_nan=True)


def test_hand_face_occludes_head(hand_face_take):
    t = hand_face_take.truth
    a, b = hand_face_take.ranges["motion"]
    head = 0
    occ = t.occluded[a:b, :, head]
    assert occ.any(axis=0).all(), "the hand covers the face in both views at some time"
    # Where the head is flagged, a hand is nearer to the camera along the ray.
    for s, cam in enumerate(hand_face_take.cameras):
        frames = np.nonzero(occ[:, s])[0] + a
        dh = cam.depth(t.parts[frames, head])
        dhand = np.minimum(cam.depth(t.parts[frames, 1]), cam.depth(t.parts[frames, 2]))
        assert np.all(dhand < dh)
        assert np.all(t.visible[frames, s, head] < 0.8 * t.unoccluded[frames, s, head])
    # The reference pose: nothing occluded.
    r0, r1 = hand_face_take.ranges["reference"]
    assert not t.occluded[r0:r1].any()


def test_unknown_motion_lists_known():
    from golem_addon.studio import MotionError

    with pytest.raises(MotionError) as e:
        render_take("moonwalk", config=StudioConfig(size=(32, 24)))
    assert "walk_depth" in str(e.value)
    assert {"walk_depth", "side_steps", "wave", "hands_cross", "hand_face", "turn",
            "demo"} <= set(list_motions())


def test_truth_pose_reproduces_the_joints(small_take):
    from golem_addon.body.kinematics import forward_kinematics
    from golem_addon.body.skeleton import skeleton_for_height

    t = small_take.truth
    a = small_take.ranges["reference"][0]
    fk = forward_kinematics(skeleton_for_height(t.height), t.root_translation[a:],
                            t.rotations[a:])
    assert np.allclose(fk, t.joints[a:], atol=1e-9)
    assert np.all(np.isnan(t.rotations[:a]))


def test_pairs_and_ranges(small_take):
    r = small_take.ranges
    assert r["background"][0] == 0 and r["motion"][1] == len(small_take)
    assert r["background"][1] == r["reference"][0] and r["reference"][1] == r["transition"][0]
    assert r["transition"][1] == r["motion"][0]
    pairs = list(small_take.pairs())
    assert len(pairs) == len(small_take)
    p = pairs[9]
    assert p.index == 9 and p.t_left == p.t_right == pytest.approx(9 / small_take.fps)
    assert p.left is small_take.left[9] or np.array_equal(p.left, small_take.left[9])


def test_optional_shadow_darkens_only_the_floor(medium_config):
    plain = render_take("wave", seconds=0.2, config=medium_config.replace(noise_sigma=0.0))
    shade = render_take("wave", seconds=0.2, config=medium_config.replace(noise_sigma=0.0,
                                                                          shadow=0.4))
    i = plain.ranges["reference"][0]
    assert np.array_equal(plain.labels[:, i], shade.labels[:, i])
    assert np.array_equal(plain.truth.visible, shade.truth.visible)
    for s in (0, 1):
        a = (plain.left, plain.right)[s][i].astype(int)
        b = (shade.left, shade.right)[s][i].astype(int)
        body = plain.labels[s, i] > 0
        assert np.array_equal(a[body], b[body])
        darker = (b.sum(-1) < a.sum(-1) - 30)
        assert darker.sum() > 50 and not np.any(b > a)
    # the light comes from the front left: the shadow falls behind the performer, to +X
    v, u = np.nonzero(darker)
    feet = plain.truth.parts_px[i, 1, 3:, 0].mean()
    assert np.median(u) > feet
