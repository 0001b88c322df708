"""Colour classes from the reference pose (issue 3 item 3) on small studio takes (320x240).

The studio's label maps say which pixel shows which part, so the learned classes are
checked against the real face, hand, shoe, shirt and pants pixels; its colour settings give
the performers that learning must refuse.
"""

import dataclasses

import numpy as np
import pytest

from golem_addon.errors import LearningError
from golem_addon.studio import DEFAULT_COLOURS, LABELS, StudioConfig, render_take, write_take
from golem_addon.tracking.background import BackgroundModel, to_yuv
from golem_addon.tracking.colour import (
    CLASS_CODE,
    CLASS_NAMES,
    PANTS,
    SHIRT,
    SHOES,
    SKIN,
    PerformerModel,
    learn_performer,
)
from golem_addon.tracking.sources import open_stereo

SMALL = dict(size=(320, 240), background_frames=6, reference_frames=6, transition_frames=4)


@pytest.fixture(scope="module")
def take():
    return render_take("hands_cross", 2.0, StudioConfig(**SMALL))


def as_mjpg(take, folder):
    """The take written by the studio as MJPG videos and read back (``open_stereo``)."""
    paths = write_take(take, folder, codec="mjpg")
    with open_stereo(paths["left"], paths["right"]) as src:
        pairs = list(src)
    return dataclasses.replace(take, left=np.stack([p.left for p in pairs]),
                               right=np.stack([p.right for p in pairs]))


@pytest.fixture(scope="module")
def models(take):
    b0, b1 = take.ranges["background"]
    r0, r1 = take.ranges["reference"]
    bg = BackgroundModel.learn(take.left[b0:b1], side="left")
    return bg, learn_performer(take.left[r0:r1], bg)


def pixels_of(take, frame: int, names) -> np.ndarray:
    lab = take.labels[0, frame]
    sel = np.isin(lab, [LABELS.index(n) for n in names])
    return to_yuv(take.left[frame])[sel]


def test_classes_accept_their_parts_and_reject_the_others(take, models):
    _, perf = models
    assert perf.size == (320, 240) and set(perf.classes) == set(CLASS_NAMES)
    frame = take.ranges["motion"][0] + 20  # not a learning frame
    groups = {SKIN: ["head", "l_hand", "r_hand"], SHOES: ["l_foot", "r_foot"],
              SHIRT: ["chest", "l_upper_arm", "r_upper_arm", "l_forearm", "r_forearm"],
              PANTS: ["l_thigh", "r_thigh", "l_shank", "r_shank"]}
    for code, names in groups.items():
        codes = perf.classify(pixels_of(take, frame, names))
        assert (codes == code).mean() > 0.85, (CLASS_NAMES[code - 1], np.bincount(codes))
    skin = perf.classes["skin"]
    for names in (groups[SHIRT], groups[PANTS], groups[SHOES]):
        assert skin.accepts(pixels_of(take, frame, names)).mean() < 0.02
    # Both metrics of eq. (4) must accept.
    y0, u0, v0 = skin.mean_yuv
    u, v = skin.mean_chroma
    y = y0 - 45  # shaded skin: U and V shrink with Y, the normalised chroma stays
    shaded = [y, 128 + u * y, 128 + v * y]
    other = [y, u0, v0]  # as dark, but the skin's absolute U, V: a more saturated orange
    m, mc = skin.metrics(np.array([shaded, other], np.float32))
    assert m[0] < skin.threshold and mc[0] < skin.chroma_threshold
    assert m[1] < skin.threshold  # eq. (3) alone would take it...
    assert mc[1] > skin.chroma_threshold  # ... the normalised metric does not
    assert skin.accepts(np.array([shaded])).all() and not skin.accepts(np.array([other])).any()


def test_learns_from_mjpg_video_at_320x240(take, tmp_path):
    # At 320x240 a hand is ~25 px and a shoe ~20: JPEG's chroma blocks smear them with the
    # sleeves, pants and floor, and fill the gap between the feet. Learning still finds the
    # five parts and separable classes; the classes are wider, so looser floors (the shoe
    # class also takes the smeared hems of the pants).
    mj = as_mjpg(take, tmp_path)
    b0, b1 = take.ranges["background"]
    r0, r1 = take.ranges["reference"]
    frame = take.ranges["motion"][0] + 20
    groups = {SKIN: ["head", "l_hand", "r_hand"], SHOES: ["l_foot", "r_foot"],
              PANTS: ["l_thigh", "r_thigh", "l_shank", "r_shank"]}
    purity = {SKIN: 0.85, SHOES: 0.5, PANTS: 0.7}
    for side, frames in ((0, mj.left), (1, mj.right)):
        bg = BackgroundModel.learn(frames[b0:b1], side=("left", "right")[side])
        perf = learn_performer(frames[r0:r1], bg)
        ref = perf.reference
        assert np.nanmax(np.abs(ref.centroids - take.truth.centroid[r0, side])) < 1.5
        ratio = np.abs(np.log(ref.areas / take.truth.visible[r0, side]))
        assert (ratio[:3] < 0.5).all() and (ratio[3:] < 0.8).all()
        lab = take.labels[side, frame]
        codes = perf.classify(to_yuv(frames[frame]))
        for code, names in groups.items():
            mine = np.isin(lab, [LABELS.index(n) for n in names])
            assert (codes[mine] == code).mean() > 0.75, (side, CLASS_NAMES[code - 1])
            # What a class takes on the body is mostly its parts'.
            assert mine[(codes == code) & (lab > 0)].mean() > purity[code]


def test_lookup_table_matches_the_exact_test(take, models):
    _, perf = models
    lut = perf.lut()
    assert lut.shape == (64, 64, 64) and lut.dtype == np.uint8
    yuv = to_yuv(take.left[take.ranges["motion"][0]]).reshape(-1, 3)
    exact = perf.classify(yuv)
    table = lut[yuv[:, 0] >> 2, yuv[:, 1] >> 2, yuv[:, 2] >> 2]
    # The table quantises to 4 grey levels: it may differ only near a class boundary.
    assert (exact == table).mean() > 0.995
    interest = (exact == SKIN) | (exact == SHOES)
    assert (exact[interest] == table[interest]).mean() > 0.97


def test_reference_geometry_finds_the_five_parts(take, models):
    _, perf = models
    ref = perf.reference
    r0 = take.ranges["reference"][0]
    truth = take.truth.centroid[r0, 0]
    assert np.nanmax(np.abs(ref.centroids - truth)) < 1.5  # facing the cameras: l_ on the right
    assert ref.centroids[1, 0] > ref.centroids[2, 0] and ref.centroids[3, 0] > ref.centroids[4, 0]
    vis = take.truth.visible[r0, 0]
    assert np.all(np.abs(ref.areas - vis) < 0.35 * vis)
    assert ref.areas[0] > 2 * ref.areas[1]  # the head is the largest skin region


def test_save_and_load_round_trip(models, tmp_path):
    _, perf = models
    path = perf.save(tmp_path / "left_performer.json")
    back = PerformerModel.load(path, expected_size=(320, 240))
    assert back.classes == perf.classes
    assert np.allclose(back.reference.centroids, perf.reference.centroids)
    assert np.array_equal(back.lut(), perf.lut())
    with pytest.raises(LearningError, match="learned at 320x240 but the camera delivers "
                                            "640x480"):
        PerformerModel.load(path, expected_size=(640, 480))
    path.write_text(path.read_text().replace('"version": 1', '"version": 99'))
    with pytest.raises(LearningError, match="format version 99"):
        PerformerModel.load(path)


def test_refuses_a_performer_not_in_the_reference_pose(take, models):
    bg, _ = models
    # The frames where the hands cross in front of the body: no hand clear of the hips.
    m0, m1 = take.ranges["motion"]
    gap = np.abs(take.truth.centroid[m0:m1, 0, 1, 0] - take.truth.centroid[m0:m1, 0, 2, 0])
    i = m0 + int(np.nanargmin(gap))
    with pytest.raises(LearningError, match="not clear of the body at hip height") as err:
        learn_performer(take.left[i - 1:i + 2], bg)
    assert "stand upright" in str(err.value) and "25 degrees" in str(err.value)
    assert str(err.value).startswith("left camera:")


def test_refuses_an_empty_view(take, models):
    bg, _ = models
    with pytest.raises(LearningError, match="no performer found"):
        learn_performer(take.left[:4], bg)


@pytest.mark.parametrize("codec", ["lossless", "mjpg"])
@pytest.mark.parametrize("part, colour, message", [
    ("shirt", DEFAULT_COLOURS["skin"], "skin-coloured clothing: the shirt"),
    ("pants", DEFAULT_COLOURS["skin"], "skin-coloured clothing: the pants"),
    ("shoes", DEFAULT_COLOURS["pants"], "the shoes are the colour of the pants"),
])
def test_refuses_clashing_colours(part, colour, message, codec, tmp_path):
    take = render_take("hands_cross", 0.2, StudioConfig(**SMALL, colours={part: colour}))
    if codec == "mjpg":  # the classes widen with the codec's smear: still refused
        take = as_mjpg(take, tmp_path)
    b0, b1 = take.ranges["background"]
    r0, r1 = take.ranges["reference"]
    bg = BackgroundModel.learn(take.right[b0:b1], side="right")
    with pytest.raises(LearningError, match=message) as err:
        learn_performer(take.right[r0:r1], bg)
    text = str(err.value)
    assert text.startswith("right camera:") and "learn the performer again" in text


def test_class_codes_are_stable():
    assert CLASS_CODE == {"skin": 1, "shoes": 2, "shirt": 3, "pants": 4}


def test_near_lookup_table_only_adds_colours_close_to_a_class_of_interest(take, models):
    from golem_addon.tracking.colour import NEAR

    _, perf = models
    lut = perf.lut()
    near = perf.near_lut((3.0, 1.0))
    assert near is perf.near_lut((3.0, 1.0))  # cached
    assert near.shape == lut.shape and near.dtype == np.uint8
    added = near != lut
    # Only colours no class accepts are added, only as skin | NEAR (relax 1: no shoes added).
    assert added.any() and (lut[added] == 0).all() and (near[added] == SKIN | NEAR).all()
    # What it adds is near the skin: between 1 and 3 times its score threshold at the bin
    # centres; the colours of every other part stay far.
    c = np.arange(64, dtype=np.float32) * 4 + 1.5
    idx = np.argwhere(added)
    score = perf.classes["skin"].score(c[idx])
    assert (score >= 1.0).all() and (score < 3.0).all()
    frame = take.ranges["motion"][0] + 20
    for names in (["chest", "l_upper_arm", "r_upper_arm"], ["l_thigh", "r_thigh"]):
        yuv = pixels_of(take, frame, names)
        assert (near[yuv[:, 0] >> 2, yuv[:, 1] >> 2, yuv[:, 2] >> 2] == SKIN | NEAR).mean() < 0.05
    assert (perf.near_lut((1.0, 1.0)) == lut).all()
