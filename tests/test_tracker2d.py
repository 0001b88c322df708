"""The 2D tracker end to end on studio takes with exact truth (issue 3 items 4-8).

Accuracy floors here are looser than the benchmark's targets (``bench/bench_tracker2d.py``
carries those) and are measured with ``golem_addon.tracking.score2d`` (definitions there).
"""

import dataclasses

import cv2
import numpy as np
import pytest

from golem_addon.errors import LearningError, SourceError
from golem_addon.studio import StudioConfig, render_take, write_take
from golem_addon.tracking import score2d
from golem_addon.tracking.background import BackgroundModel
from golem_addon.tracking.colour import SKIN, learn_performer
from golem_addon.tracking.contour import hot_spots
from golem_addon.tracking.overlay import draw_overlay, figure4
from golem_addon.tracking.segment import SegmentConfig, auto_step
from golem_addon.tracking.sources import open_stereo
from golem_addon.tracking.tracker2d import Tracker2D, TrackerConfig
from golem_addon.tracking.types import N_PARTS, PartState, ViewObservation

VGA = dict(size=(640, 480), background_frames=10, reference_frames=10, transition_frames=10)


def tracker_for(take, side: int = 0, config: TrackerConfig | None = None) -> Tracker2D:
    frames = take.left if side == 0 else take.right
    b0, b1 = take.ranges["background"]
    r0, r1 = take.ranges["reference"]
    bg = BackgroundModel.learn(frames[b0:b1], side=("left", "right")[side])
    return Tracker2D(bg, learn_performer(frames[r0:r1], bg), config)


def run_and_score(take, side: int, config=None):
    tracker = tracker_for(take, side, config)
    frames = take.left if side == 0 else take.right
    r0, r1 = take.ranges["reference"]
    track = score2d.run_tracker(tracker, frames, range(r0, len(frames)))
    return track, score2d.score_view(track, take, side, frames=range(r1, len(frames)))


@pytest.fixture(scope="module")
def cross():
    return render_take("hands_cross", 2.0, StudioConfig(**VGA))


@pytest.fixture(scope="module")
def face():
    return render_take("hand_face", 2.0, StudioConfig(**VGA))


@pytest.fixture(scope="module")
def walk():
    return render_take("mocap_07_01", 2.5, StudioConfig(**VGA))


def as_mjpg(take, folder):
    """The take written by the studio as MJPG videos and read back as the tracker reads
    webcam videos (``open_stereo``)."""
    paths = write_take(take, folder, codec="mjpg")
    with open_stereo(paths["left"], paths["right"]) as src:
        pairs = list(src)
    return dataclasses.replace(take, left=np.stack([p.left for p in pairs]),
                               right=np.stack([p.right for p in pairs]))


@pytest.fixture(scope="module")
def cross_mjpg(cross, tmp_path_factory):
    return as_mjpg(cross, tmp_path_factory.mktemp("cross_mjpg"))


@pytest.fixture(scope="module")
def cross_scores(cross):
    return [run_and_score(cross, side) for side in (0, 1)]


def test_hands_crossing_centroids_labels_and_recovery(cross_scores):
    s = score2d.summarise([sc for _, sc in cross_scores])
    assert s.clear > 400
    assert s.median_error < 1.0 and s.p90_error < 2.0
    assert s.label_rate > 0.97
    rec, scored, _ = s.events["hand-hand"]
    assert scored >= 2 and rec == scored  # the hands cross and come out right
    assert s.coverage.min() > 0.97
    assert s.fraction_max < 0.05  # most pixels are never read


def test_learns_and_tracks_on_mjpg_video(cross, cross_mjpg):
    # Lossy: JPEG's chroma, coded at half resolution in quantised blocks, smears the
    # colours' edges; the background, the performer and the tracking all read these frames.
    err = np.abs(cross_mjpg.left.astype(np.int16) - cross.left).mean()
    assert len(cross_mjpg.left) == len(cross.left) and err > 1.0
    s = score2d.summarise([run_and_score(cross_mjpg, side)[1] for side in (0, 1)])
    assert s.clear > 400
    assert s.median_error < 1.0 and s.p90_error < 1.5  # lossless: < 1.0 and < 2.0
    assert s.label_rate > 0.97
    rec, scored, _ = s.events["hand-hand"]
    assert scored >= 2 and rec == scored
    assert s.coverage.min() > 0.97 and s.fraction_max < 0.05


def test_hand_in_front_of_the_face(face):
    s = score2d.summarise([run_and_score(face, side)[1] for side in (0, 1)])
    assert s.median_error < 1.0 and s.label_rate > 0.97
    rec, scored, _ = s.events["head-hand"]
    assert scored >= 2 and rec == scored


def test_mocap_walk(walk):
    s = score2d.summarise([run_and_score(walk, side)[1] for side in (0, 1)])
    assert s.median_error < 1.5 and s.label_rate > 0.9
    assert s.coverage.min() > 0.9


def test_observations_follow_the_contract(cross):
    tracker = tracker_for(cross, 1)
    r0 = cross.ranges["reference"][0]
    for i in range(r0, r0 + 15):
        obs = tracker.track(cross.right[i], index=i, timestamp=i / 30.0)
    assert isinstance(obs, ViewObservation)
    assert obs.index == r0 + 14 and obs.timestamp == pytest.approx((r0 + 14) / 30.0)
    assert obs.size == (640, 480) and obs.found
    assert obs.centroids.shape == (N_PARTS, 2) and obs.bboxes.shape == (N_PARTS, 4)
    assert obs.states.dtype == np.int8 and obs.merged.dtype == np.int8
    assert obs.areas.shape == obs.confidence.shape == (N_PARTS,)
    assert obs.velocities.shape == (N_PARTS, 2) and np.isfinite(obs.velocities).all()
    assert (obs.states == PartState.TRACKED).all()  # standing in the reference pose
    assert ((obs.confidence > 0.4) & (obs.confidence <= 1.0)).all()
    x0, y0, x1, y1 = obs.bboxes.T
    cx, cy = obs.centroids.T
    assert ((x0 <= cx) & (cx <= x1) & (y0 <= cy) & (cy <= y1)).all()
    truth = cross.truth.centroid[r0 + 14, 1]
    assert np.abs(obs.centroids - truth).max() < 1.0
    assert np.abs(obs.areas - cross.truth.visible[r0 + 14, 1]).max() < 25
    assert 0 < obs.fraction_analysed < 0.05 and len(obs.hot_spots) >= 1
    assert obs.debug is None


def test_search_until_found_and_lost_parts(cross):
    tracker = tracker_for(cross, 0)
    b0, b1 = cross.ranges["background"]
    r0 = cross.ranges["reference"][0]
    obs = tracker.track(cross.left[b0])
    assert not obs.found and (obs.states == PartState.LOST).all()
    assert np.isnan(obs.centroids).all()
    # The 7x5 search and its two finer levels read 735 pixels.
    assert obs.fraction_analysed == pytest.approx(735 / (640 * 480))
    obs = tracker.track(cross.left[r0], index=r0)
    assert obs.found and (obs.states == PartState.TRACKED).all()
    # The performer leaves: parts are predicted for a while, then lost.
    states = [tracker.track(cross.left[b0 + k], index=r0 + 1 + k).states for k in range(8)]
    assert (states[0] == PartState.PREDICTED).all()
    tracker.reset()
    assert (tracker.track(cross.left[b0]).states == PartState.LOST).all()


def test_reset_forgets_the_tracks(cross):
    tracker = tracker_for(cross, 0)
    r0 = cross.ranges["reference"][0]
    fresh = tracker.track(cross.left[r0 + 3], index=0)
    for i in range(r0, r0 + 10):
        tracker.track(cross.left[i], index=i)
    tracker.reset()
    again = tracker.track(cross.left[r0 + 3], index=0)
    assert np.array_equal(fresh.centroids, again.centroids)
    assert np.array_equal(fresh.states, again.states)


def test_refuses_wrong_input(cross):
    tracker = tracker_for(cross, 0)
    with pytest.raises(SourceError, match="expects 640x480") as err:
        tracker.track(np.zeros((240, 320, 3), np.uint8))
    assert str(err.value).startswith("left camera:")
    small = BackgroundModel.learn([cv2.resize(f, (320, 240)) for f in cross.left[:10]])
    big = learn_performer(cross.left[10:20], BackgroundModel.learn(cross.left[:10]))
    with pytest.raises(LearningError, match="learn both at the camera's current resolution"):
        Tracker2D(small, big)


def test_debug_layers_and_overlay(cross):
    tracker = tracker_for(cross, 0)
    r0 = cross.ranges["reference"][0]
    for i in range(r0, r0 + 5):
        obs = tracker.track(cross.left[i], index=i, debug=True)
    d = obs.debug
    assert d is not None and d.silhouette is not None and len(d.contours) >= 1
    # The skin pixels of the debug layer are the head's and the hands' real pixels.
    lab = cross.labels[0, r0 + 4]
    skin = d.class_pixels[d.class_codes == SKIN].astype(int)
    assert len(skin) > 200
    assert np.isin(lab[skin[:, 1], skin[:, 0]], [1, 2, 3]).mean() > 0.97
    img = cross.left[r0 + 4]
    out = draw_overlay(img, obs, status=False)
    assert out.shape == img.shape and out is not img
    changed = np.any(out != img, axis=2)
    x0, y0, x1, y1 = (int(v) for v in d.bbox)
    inside = np.zeros_like(changed)
    inside[max(0, y0 - 40):y1 + 40, max(0, x0 - 40):x1 + 120] = True
    assert changed.sum() > 500 and not (changed & ~inside).any()  # draws only near the body
    for x, y in np.rint(obs.centroids).astype(int):
        assert changed[y, x]
    in_place = img.copy()
    assert draw_overlay(in_place, obs, out=in_place) is in_place
    mosaic = figure4(img, obs)
    assert mosaic.shape == (2 * 480, 3 * 640, 3)


def test_paper_resolution_160x120():
    take = render_take("hands_cross", 1.5, StudioConfig(size=(160, 120), background_frames=8,
                                                        reference_frames=8,
                                                        transition_frames=6))
    assert auto_step((160, 120)) == 1
    _, score = run_and_score(take, 0)
    s = score2d.summarise([score])
    assert s.label_rate > 0.8 and s.median_error < 1.0
    assert s.fraction_max < 0.3  # the region of interest around the performer, step 1


def test_grid_step_and_class_resolution_are_configurable(cross):
    assert auto_step((640, 480)) == 4 and auto_step((320, 240)) == 2
    cfg = TrackerConfig(segment=SegmentConfig(step=8, refine_steps=(1, 2)))
    track, score = run_and_score(cross, 0, cfg)
    assert score2d.summarise([score]).median_error < 1.5
    default = run_and_score(cross, 0)[0]
    assert np.median(track.fraction) < np.median(default.fraction)
    with pytest.raises(ValueError, match="must divide the grid step"):
        tracker_for(cross, 0, TrackerConfig(segment=SegmentConfig(step=4, refine_steps=(3,))))


def test_hot_spots_are_the_tips_of_a_star():
    img = np.zeros((200, 200), np.uint8)
    angles = np.pi / 2 + np.arange(10) * np.pi / 5
    radius = np.where(np.arange(10) % 2 == 0, 80, 25)
    pts = np.stack([100 + radius * np.cos(angles), 100 - radius * np.sin(angles)], 1)
    cv2.fillPoly(img, [np.rint(pts).astype(np.int32)], 1)
    contour = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0]
    idx, sharp = hot_spots(contour.reshape(-1, 2), 160)
    spots = contour.reshape(-1, 2)[idx]
    tips = pts[::2]
    assert len(spots) == 5  # the five tips, none of the five concave corners
    dist = np.linalg.norm(spots[:, None] - tips[None], axis=2)
    assert (dist.min(axis=1) < 3).all() and len(set(dist.argmin(axis=1))) == 5
    assert ((sharp > 0.5) & (sharp <= 1)).all()


def test_a_thin_strip_of_shoe_colour_does_not_join_the_feet(cross):
    # Lossy video smears the gap between two feet side by side into a strip of shoe colour
    # one or two pixels thick; the feet stay two regions. A real contact (a wide join) stays
    # one region.
    from golem_addon.tracking.colour import SHOES

    r0, r1 = cross.ranges["reference"]
    frame = cross.left[r1 - 1].copy()

    def shoes(img, **cfg):  # the sizeable shoe regions, (centroid x, y, area), left to right
        tracker = tracker_for(cross, 0, TrackerConfig(segment=SegmentConfig(**cfg)))
        regs = tracker.segmenter.segment(img).regions[SHOES]
        return sorted((*regs.centroids[k], regs.areas[k]) for k in range(len(regs))
                      if regs.areas[k] > 20)

    feet = shoes(frame)
    assert len(feet) == 2
    (xa, ya, _), (xb, yb, _) = feet
    y = int(round(0.5 * (ya + yb)))
    bgr = frame[int(round(ya)), int(round(xa))].tolist()
    for thick, joined in ((1, False), (2, False), (7, True)):
        img = frame.copy()
        cv2.rectangle(img, (int(xa), y), (int(xb), y + thick - 1), bgr, -1)
        got = shoes(img)
        if joined:
            assert len(got) == 1
            continue
        assert len(got) == 2
        for (x, yy, a), (x0, y0, a0) in zip(got, feet, strict=True):
            assert np.hypot(x - x0, yy - y0) < 2.0 and abs(a - a0) < 0.25 * a0
        # Without the cut the strip joins them.
        assert len(shoes(img, shoe_open_area=np.inf)) == 1


def test_a_foot_swinging_behind_the_other_on_mjpg(tmp_path):
    # CMU 16_18: a step in which the swinging foot passes behind the planted one; hidden, its
    # prediction goes stale, so when the two lobes show again the planted foot says which
    # is whose. On MJPG the merged shoe region is smeared larger, the lobes are seen apart
    # later and the stale prediction is far from both.
    take = as_mjpg(render_take("mocap_16_18", None, StudioConfig(**VGA)), tmp_path)
    s = score2d.summarise([run_and_score(take, side)[1] for side in (0, 1)])
    rec, scored, _ = s.events["foot-foot"]
    assert scored >= 10 and rec >= 0.8 * scored
    assert s.label_rate > 0.95 and s.coverage.min() > 0.95
