"""Studio files: write_take/load_take round trip, calib_points.json, markers, chessboards."""

import json

import cv2
import numpy as np

from golem_addon.cli import main as golem
from golem_addon.studio import (
    StudioConfig,
    calibration_points,
    load_take,
    render_board_views,
    render_calibration_frame,
    studio_cameras,
    write_take,
)


def test_write_load_round_trip(small_take, tmp_path):
    paths = write_take(small_take, tmp_path, images=True)
    back = load_take(tmp_path)
    # FFV1 is lossless: the decoded frames are the rendered ones, bit for bit.
    assert np.array_equal(back.left, small_take.left)
    assert np.array_equal(back.right, small_take.right)
    png = cv2.imread(str(tmp_path / "right" / "000007.png"))
    assert np.array_equal(png, small_take.right[7])
    for k in small_take.truth.arrays():
        assert np.array_equal(getattr(back.truth, k), getattr(small_take.truth, k),
                              equal_nan=True), k
    assert np.array_equal(back.labels, small_take.labels)
    assert back.ranges == small_take.ranges and back.fps == small_take.fps
    for a, b in zip(back.cameras, small_take.cameras, strict=True):
        assert np.allclose(a.P, b.P) and a.size == b.size
    meta = json.loads(paths["take"].read_text())
    assert meta["frames"] == len(small_take) and meta["codec"]["fourcc"] == "FFV1"
    cams = json.loads(paths["cameras"].read_text())
    P = np.array(cams["left"]["P"])
    X = small_take.truth.parts[small_take.ranges["motion"][0]]
    h = np.c_[X, np.ones(len(X))] @ P.T
    assert np.allclose(h[:, :2] / h[:, 2:], small_take.truth.parts_px[
        small_take.ranges["motion"][0], 0])


def test_calib_points_format(small_take, tmp_path):
    paths = write_take(small_take, tmp_path, video=False)
    data = json.loads(paths["calib_points"].read_text())
    assert set(data) == {"units", "points"} and data["units"] == "m"
    pts = data["points"]
    assert len(pts) >= 12
    for p in pts:
        assert set(p) == {"xyz", "left", "right"}
        assert len(p["xyz"]) == 3 and len(p["left"]) == 2 and len(p["right"]) == 2
    xyz = np.array([p["xyz"] for p in pts])
    # non-coplanar and spread in depth
    assert np.linalg.matrix_rank(xyz - xyz.mean(0), tol=0.1) == 3
    depth = studio_cameras(small_take.config)[0].depth(xyz)
    assert depth.max() - depth.min() > 2.0


def test_rendered_markers_reproject_within_half_a_pixel():
    config = StudioConfig(size=(320, 240))
    cams = studio_cameras(config)
    pts = calibration_points()
    for side, img in enumerate(render_calibration_frame(config)[:2]):
        b, g, r = (img[..., k].astype(int) for k in range(3))
        mask = ((r > 170) & (b > 170) & (g < 110)).astype(np.uint8)
        n, _, stats, cents = cv2.connectedComponentsWithStats(mask)
        cents = cents[1:][stats[1:, cv2.CC_STAT_AREA] >= 5]
        truth = cams[side].project(pts)
        assert len(cents) == len(pts)
        d = np.linalg.norm(cents[:, None] - truth[None], axis=2)
        assert np.all(d.min(axis=1) < 0.5), d.min(axis=1)
        assert len(set(d.argmin(axis=1))) == len(pts)


def test_chessboard_views_are_detected():
    config = StudioConfig(size=(640, 480))
    left, right, info = render_board_views(config, square=0.12, n_views=7)
    assert info["world_view"] == 0
    floor = info["views"][0]
    assert np.allclose(floor["corners"][0], 0) and np.allclose(floor["corners"][:, 2], 0)
    assert np.allclose(floor["corners"][1] - floor["corners"][0], [0.12, 0, 0])
    assert np.allclose(floor["corners"][9] - floor["corners"][0], [0, 0.12, 0])
    found = 0
    for k in range(1, len(left)):
        for side, img in enumerate((left[k], right[k])):
            g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
            ok, c = cv2.findChessboardCorners(g, (9, 6))
            if not ok:
                continue
            c = cv2.cornerSubPix(g, c, (2, 2), (-1, -1), (cv2.TERM_CRITERIA_EPS
                                                          + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3))
            tr = info["views"][k]["left" if side == 0 else "right"]
            d = np.linalg.norm(c.reshape(-1, 1, 2) - tr[None], axis=2).min(axis=1)
            assert np.median(d) < 0.25 and d.max() < 1.0, (k, side, d.max())
            found += 1
    assert found >= 8  # of 12 in-air images


def test_cli_render_and_board(tmp_path):
    assert golem(["studio", "render", "wave", "-o", str(tmp_path / "t"), "--seconds", "0.2",
                  "--size", "64x48"]) == 0
    take = load_take(tmp_path / "t")
    assert take.left.shape[1:] == (48, 64, 3) and take.motion == "wave"
    assert golem(["studio", "board", "-o", str(tmp_path / "b"), "--views", "3",
                  "--size", "64x48"]) == 0
    info = json.loads((tmp_path / "b" / "board.json").read_text())
    assert len(info["views"]) == 3 and info["board"] == [9, 6]
    assert golem(["studio", "render", "nope", "-o", str(tmp_path / "x")]) == 2
    assert golem(["studio", "render", "wave", "-o", str(tmp_path / "x"), "--size", "big"]) == 2


def test_mjpg_codec_is_close(small_take, tmp_path):
    write_take(small_take, tmp_path, codec="mjpg")
    back = load_take(tmp_path)
    assert back.left.shape == small_take.left.shape
    err = np.abs(back.left.astype(int) - small_take.left.astype(int)).mean()
    assert err < 4.0
    assert json.loads((tmp_path / "take.json").read_text())["codec"]["lossless"] is False


def test_streamed_take_equals_the_in_memory_one(small_config, tmp_path):
    from golem_addon.studio import render_and_write_take, render_take

    take, paths = render_and_write_take("hands_cross", tmp_path, 0.5, small_config)
    ref = render_take("hands_cross", 0.5, small_config)
    back = load_take(tmp_path)
    assert np.array_equal(back.left, ref.left) and np.array_equal(back.right, ref.right)
    assert np.array_equal(back.truth.visible, ref.truth.visible)
    assert np.array_equal(back.labels, ref.labels)
    assert len(take) == len(ref) and json.loads(paths["take"].read_text())["frames"] == len(ref)
