"""Calibration: round trips through known cameras, the board route on the studio's board
views, every refusal of degenerate input, and the calibration file's validation."""

import json

import numpy as np
import pytest

from golem_addon.errors import CalibrationError
from golem_addon.studio import StudioConfig, render_board_views, studio_cameras
from golem_addon.studio.calib import calibration_points
from golem_addon.tracking.calibration import (
    FORMAT,
    VERSION,
    AffineCamera,
    Calibration,
    calibrate_board,
    calibrate_points,
    decompose_P,
    detect_board,
    detect_board_views,
    fit_affine,
    load_calibration,
    load_points,
)
from golem_addon.tracking.camera import Camera

SIZE = (640, 480)


@pytest.fixture(scope="module")
def cams():
    return studio_cameras(StudioConfig())


def _volume(n, seed=0):
    return np.random.default_rng(seed).uniform([-1.3, -1.3, 0.0], [1.3, 1.3, 1.9], (n, 3))


def _rot_deg(A, B):
    """Angle between two rotations, degrees (chordal form: precise near zero)."""
    return np.degrees(2 * np.arcsin(min(1.0, np.linalg.norm(A - B) / (2 * np.sqrt(2)))))


# --- round trips ------------------------------------------------------------------------
def test_projective_points_round_trip_is_exact(cams):
    X = calibration_points()  # the studio's 18 markers
    calib = calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE))
    assert calib.model == "projective" and calib.warnings == []
    assert max(calib.rms) < 1e-6
    for got, want in zip(calib.cameras, cams, strict=True):
        assert np.allclose(got.K, want.K, atol=1e-6)
        assert _rot_deg(got.R, want.R) < 1e-6
        assert np.allclose(got.centre, want.centre, atol=1e-8)
    Y = _volume(200, seed=1)
    Xt, res = calib.triangulate(cams[0].project(Y), cams[1].project(Y))
    assert np.abs(Xt - Y).max() < 1e-6  # sub-micrometre without noise
    assert res.max() < 1e-6


def test_projective_with_pixel_noise_stays_within_a_centimetre(cams):
    rng = np.random.default_rng(3)
    X = _volume(40)
    uv = [c.project(X) + rng.normal(0, 0.3, (40, 2)) for c in cams]
    calib = calibrate_points(X, *uv, (SIZE, SIZE))
    assert 0.15 < calib.rms[0] < 0.45 and calib.warnings == []
    Y = _volume(300, seed=4)
    Xt, res = calib.triangulate(*[c.project(Y) + rng.normal(0, 0.3, (300, 2)) for c in cams])
    err = np.linalg.norm(Xt - Y, axis=1)
    assert np.median(err) < 0.006
    assert 0.1 < np.median(res) < 0.5


def test_refined_triangulation_beats_linear_under_noise(cams):
    rng = np.random.default_rng(5)
    X = calibration_points()
    calib = calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE))
    Y = _volume(500, seed=6)
    uv = [c.project(Y) + rng.normal(0, 1.0, (500, 2)) for c in cams]
    _, r_lin = calib.triangulate(*uv, refine=False)
    _, r_ref = calib.triangulate(*uv)
    assert np.all(r_ref <= r_lin + 1e-9)  # Gauss-Newton never increases the reprojection error
    assert r_ref.mean() < r_lin.mean()


def test_affine_round_trip_is_exact_for_affine_cameras():
    rng = np.random.default_rng(7)
    A = [AffineCamera(np.hstack([rng.normal(0, 200, (2, 3)), [[320.0], [240.0]]]), SIZE)
         for _ in range(2)]
    X = rng.uniform(-0.5, 0.5, (10, 3))
    calib = calibrate_points(X, A[0].project(X), A[1].project(X), (SIZE, SIZE), model="affine")
    assert max(calib.rms) < 1e-9
    Y = rng.uniform(-0.5, 0.5, (100, 3))
    Xt, res = calib.triangulate(A[0].project(Y), A[1].project(Y))
    assert np.abs(Xt - Y).max() < 1e-9 and res.max() < 1e-9


def test_affine_on_perspective_cameras_has_the_papers_systematic_error(cams):
    """Fitted over the whole floor, the affine model errs by about the paper's 10 cm; fitted
    over the performer's working volume it drops to a few centimetres."""
    def median_error(lo, hi):
        X = np.random.default_rng(8).uniform(lo, hi, (200, 3))
        calib = calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE),
                                 model="affine")
        Y = np.random.default_rng(9).uniform(lo, hi, (1000, 3))
        Xt, _ = calib.triangulate(cams[0].project(Y), cams[1].project(Y))
        return np.median(np.linalg.norm(Xt - Y, axis=1)), calib

    wide, calib = median_error([-1.2, -1.2, 0], [1.2, 1.2, 1.8])
    assert 0.07 < wide < 0.25
    assert any("reprojection RMS" in w for w in calib.warnings)  # > 1 px: warned
    local, _ = median_error([-0.5, -0.2, 0], [0.5, 0.2, 1.8])
    assert local < 0.035


def test_affine_on_one_parts_trajectory_reproduces_the_papers_table_2(cams):
    """The paper's protocol (one part along a known trajectory, the affine model calibrated
    where it moves, as ``bench stereo``'s protocol section does): from exact pixels the
    model's own error is small at constant depth and about the paper's 10 cm along 2 m of
    depth; the projective model is exact on both."""
    from bench.bench_stereo import PROTOCOL_PATHS, _local_affine

    X = calibration_points()
    projective = calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE))
    s = np.linspace(0.0, 1.0, 300)

    def errors(name):
        pts = np.stack(PROTOCOL_PATHS[name][2](s), axis=1)
        affine = _local_affine(cams, (pts.min(0) - 0.1, pts.max(0) + 0.1))
        uv = [c.project(pts) for c in cams]
        return [np.median(np.linalg.norm(c.triangulate(*uv)[0] - pts, axis=1))
                for c in (affine, projective)]

    for name in ("head, lateral line 1 m", "hand, lateral line 1 m", "foot, lateral line 1 m"):
        affine, proj = errors(name)
        assert affine < 0.02 and proj < 1e-6, name  # measured 1.4-1.7 cm
    affine, proj = errors("hand, depth line 2 m")
    assert 0.06 < affine < 0.12 and proj < 1e-6  # measured 8.6 cm (paper: 10.4)
    assert errors("hand, lateral line 1.5 m")[0] > 0.03  # wider: the error grows (4.6 cm)


def test_decompose_P_recovers_K_R_t(cams):
    for cam in cams:
        K, R, t = decompose_P(-3.7 * cam.P)  # any scale and sign
        assert np.allclose(K, cam.K) and np.allclose(R, cam.R) and np.allclose(t, cam.t)


def test_distorted_camera_triangulates_through_undistortion(cams):
    dist = np.array([-0.12, 0.03, 0.0005, -0.0004, 0.0])
    L = Camera(cams[0].K, cams[0].R, cams[0].t, SIZE, dist=dist)
    R = Camera(cams[1].K, cams[1].R, cams[1].t, SIZE, dist=-dist)
    calib = Calibration("projective", (L, R), (0.1, 0.1))
    Y = _volume(100, seed=10)
    Xt, res = calib.triangulate(L.project(Y), R.project(Y))
    assert np.median(np.linalg.norm(Xt - Y, axis=1)) < 1e-4
    undistorted = Calibration("projective", (cams[0], cams[1]), (0.1, 0.1))
    Xb, _ = undistorted.triangulate(L.project(Y), R.project(Y))
    assert np.median(np.linalg.norm(Xb - Y, axis=1)) > 0.005  # ignoring distortion is wrong


def test_ray_floats_match_the_array_rays(cams):
    """``ray_floats`` (plain floats, per frame) gives ``ray``'s rays to within their last
    digits, for the projective and the affine model; None for a distorted camera's raw
    pixels."""
    calib = Calibration("projective", (cams[0], cams[1]), (0.1, 0.1))
    uv = np.random.default_rng(11).uniform([0, 0], SIZE, (7, 2))
    A = [fit_affine(X, c.project(X), SIZE)[0] for X in [_volume(20, seed=12)] for c in cams]
    affine = Calibration("affine", tuple(A), (0.1, 0.1))
    for c in (calib, affine):
        for side in (0, 1):
            o, d = c.ray(side, uv)
            origins, dirs = c.ray_floats(side, uv.tolist())
            assert np.abs(np.array(origins) - o).max() < 1e-9
            assert np.abs(np.array(dirs) - d).max() < 1e-12
    L = Camera(cams[0].K, cams[0].R, cams[0].t, SIZE, dist=np.array([-0.1, 0.0, 0.0, 0.0, 0.0]))
    distorted = Calibration("projective", (L, cams[1]), (0.1, 0.1))
    assert distorted.distorted and not calib.distorted
    assert distorted.ray_floats(0, []) is None and distorted.ray_floats(1, []) == ([], [])
    # a distorted camera's pixels undistorted once (``undistort_views``) give the same rays
    # and the same triangulation as its raw pixels
    ideal_l, ideal_r = distorted.undistort_views(uv, uv[::-1])
    assert np.abs(ideal_l - uv).max() > 1.0 and (ideal_r == uv[::-1]).all()
    o, d = distorted.ray(0, uv)
    origins, dirs = distorted.ray_floats(0, ideal_l.tolist(), ideal=True)
    assert np.abs(np.array(origins) - o).max() < 1e-12
    assert np.abs(np.array(dirs) - d).max() < 1e-12
    pairs = np.stack([uv, uv[::-1]], axis=1)
    pairs[2, 0] = np.nan  # a NaN pixel stays NaN
    X, res = distorted.triangulate_pairs(pairs)
    il, ir = distorted.undistort_views(pairs[:, 0], pairs[:, 1])
    Xi, ri = distorted.triangulate_pairs(np.stack([il, ir], axis=1), ideal=True)
    np.testing.assert_array_equal(Xi, X)
    np.testing.assert_array_equal(ri, res)
    assert np.isnan(X[2]).all() and np.isfinite(np.delete(X, 2, axis=0)).all()


# --- the chessboard route on the studio's board views ------------------------------------
@pytest.fixture(scope="module")
def board_views():
    left, right, info = render_board_views(StudioConfig(), (9, 6), 0.12, 14)
    return left, right, info


def test_board_corners_are_found_and_sub_pixel(board_views):
    left, right, info = board_views
    for side, imgs in (("left", left), ("right", right)):
        for k in (0, 3):  # the floor view (grazing angle) and a standing one
            c = detect_board(imgs[k], (9, 6))
            assert c is not None, f"{side} view {k}"
            truth = np.asarray(info["views"][k][side])
            d = np.linalg.norm(c[:, None] - truth[None], axis=-1).min(axis=1)
            assert d.mean() < (0.6 if k == 0 else 0.25)
    blank = np.full_like(left[0], 128)
    assert detect_board(blank, (9, 6)) is None
    assert detect_board(blank, (9, 6), stretch=False) is None


def test_only_the_floor_view_needs_the_stretched_search(board_views):
    # The stretched copies (slow) are searched only for the floor view: every other view
    # of the board is found in the image itself, at the same corners.
    left, right, _ = board_views
    for imgs in (left, right):
        for k in range(1, len(imgs)):
            quick = detect_board(imgs[k], (9, 6), stretch=False)
            assert quick is not None, f"view {k}"
            assert np.abs(quick - detect_board(imgs[k], (9, 6))).max() < 1e-9
        # the floor view, at a grazing angle, is found only in the stretched copies
        assert detect_board(imgs[0], (9, 6), stretch=False) is None
        assert detect_board(imgs[0], (9, 6)) is not None


def test_board_calibration_recovers_the_studio_cameras(board_views, cams):
    """Tolerances: 14 views of a 9x6 board, corners to ~0.1 px (0.4 px on the grazing floor
    view), give focal lengths to ~1%, orientations to a fraction of a degree, centres to a
    few cm, and 3D points to about 1 cm over the capture volume."""
    left, right, _ = board_views
    lv, rv, sizes = detect_board_views(zip(left, right, strict=True), (9, 6))
    calib = calibrate_board(lv, rv, (9, 6), 0.12, sizes=sizes, floor_view=0)
    assert calib.model == "projective" and max(calib.rms) < 0.5 and calib.warnings == []
    assert calib.method["views_found"] == {"left": 14, "right": 14}
    for got, want in zip(calib.cameras, cams, strict=True):
        assert abs(got.K[0, 0] / want.K[0, 0] - 1) < 0.015
        assert np.abs(got.K[:2, 2] - want.K[:2, 2]).max() < 6.0
        assert _rot_deg(got.R, want.R) < 1.0
        assert np.linalg.norm(got.centre - want.centre) < 0.06
    Y = _volume(500, seed=11)
    Xt, _ = calib.triangulate(cams[0].project(Y), cams[1].project(Y))
    assert np.median(np.linalg.norm(Xt - Y, axis=1)) < 0.015


def test_board_refuses_too_few_views_and_a_missing_floor_view(board_views):
    left, right, _ = board_views
    lv, rv, sizes = detect_board_views(zip(left[:6], right[:6], strict=True), (9, 6))
    few = [c if i < 4 else None for i, c in enumerate(lv)]
    with pytest.raises(CalibrationError, match=r"left camera: the 9x6 board was found in 4 of 6 "
                                               r"views; calibration needs at least 5"):
        calibrate_board(few, rv, (9, 6), 0.12, sizes=sizes)
    lv[0] = rv[0] = None
    with pytest.raises(CalibrationError, match="not found in floor view 0"):
        calibrate_board(lv + lv[1:], rv + rv[1:], (9, 6), 0.12, sizes=sizes)
    with pytest.raises(CalibrationError, match="square size"):
        calibrate_board(lv, rv, (9, 6), 0.0, sizes=sizes)
    # enough views in each camera, but seen by both at once only in two of them
    lv, rv, _ = detect_board_views(zip(left, right, strict=True), (9, 6))
    apart_l = [c if i in (0, 1, 2, 3, 4, 5) else None for i, c in enumerate(lv)]
    apart_r = [c if i in (0, 1, 8, 9, 10, 11) else None for i, c in enumerate(rv)]
    with pytest.raises(CalibrationError, match=r"the board was seen by both cameras at once "
                                               r"in 2 views; the stereo pose needs at least "
                                               r"3\. Fix: film the board where both cameras "
                                               r"see all of it"):
        calibrate_board(apart_l, apart_r, (9, 6), 0.12, sizes=sizes)
    wrong = detect_board_views(zip(left[:2], right[:2], strict=True), (10, 7))[0]
    assert wrong == [None, None]  # a --board count larger than the board finds nothing


# --- refusals of degenerate point sets ---------------------------------------------------
def _calib(X, cams, **kw):
    return calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE), **kw)


def test_refuses_too_few_points(cams):
    X = _volume(5)
    with pytest.raises(CalibrationError, match="5 calibration point.*projective model needs "
                                               "at least 6"):
        _calib(X, cams)
    with pytest.raises(CalibrationError, match="3 calibration point.*affine model needs at "
                                               "least 4"):
        _calib(X[:3], cams, model="affine")
    assert _calib(X[:4] + [0, 0, 0], cams, model="affine").model == "affine"
    # repeated points count once: five distinct positions in six (or twenty) rows
    with pytest.raises(CalibrationError, match="6 calibration points given, but only 5 "
                                               "distinct 3D positions.*needs at least 6"):
        _calib(np.vstack([X, X[:1]]), cams)
    with pytest.raises(CalibrationError, match="only 5 distinct"):
        _calib(np.tile(X, (4, 1)), cams)


def test_refuses_coplanar_and_collinear_points(cams):
    X = _volume(20)
    floor = X * [1, 1, 0]
    with pytest.raises(CalibrationError, match="coplanar"):
        _calib(floor, cams)
    with pytest.raises(CalibrationError, match="coplanar"):
        _calib(floor, cams, model="affine")
    line = np.outer(np.linspace(0, 1, 10), [1.0, 0.5, 0.8])
    with pytest.raises(CalibrationError, match="collinear"):
        _calib(line, cams)
    with pytest.raises(CalibrationError, match="collinear"):
        _calib(line, cams, model="affine")
    # a plane and one point off it: the projective camera is undetermined (it would
    # reproject exactly and triangulate metres off); two points off it are enough, and
    # the affine model needs only one
    one_off = np.vstack([floor, [[0.2, 0.1, 1.2]]])
    with pytest.raises(CalibrationError, match="20 of the 21 calibration points are coplanar "
                                               "and only point 20 lies off their plane"):
        _calib(one_off, cams)
    two_off = np.vstack([one_off, [[-0.3, 0.2, 0.8]]])
    fit = _calib(two_off, cams)
    Y = _volume(30)
    got, _ = fit.triangulate(cams[0].project(Y), cams[1].project(Y))
    assert np.abs(got - Y).max() < 1e-6
    assert _calib(one_off, cams, model="affine").model == "affine"


def test_a_nearly_flat_point_set_is_refused_a_thick_enough_one_is_not(cams):
    """Floor markers measured a few millimetres apart in height are coplanar for
    calibration (thinner than 1 % of their extent): refused; 10 cm of relief over the
    3 m floor is enough for the projective model."""
    X = _volume(20) * [1, 1, 0]
    z = np.random.default_rng(3).choice([-1.0, 1.0], 20)
    extent = np.linalg.svd(X - X.mean(0), compute_uv=False)[0]
    for h, refused in ((0.003, True), (0.05, False)):
        Y = X + np.outer(z, [0, 0, h])
        ratio = np.linalg.svd(Y - Y.mean(0), compute_uv=False)[2] / extent
        if refused:
            with pytest.raises(CalibrationError, match=rf"20 calibration points are coplanar "
                                                       rf"\(their thickness is "
                                                       rf"{100 * ratio:.2f}% of their extent\)"):
                _calib(Y, cams)
        else:
            assert ratio > 0.01
            fit = _calib(Y, cams)
            assert max(fit.rms) < 1e-6


def test_refuses_points_outside_the_image(cams):
    X = calibration_points()
    ul, ur = cams[0].project(X), cams[1].project(X)
    ur[4] = (700.0, 100.0)
    with pytest.raises(CalibrationError, match=r"right camera: calibration point 4 at pixel "
                                               r"\(700.0, 100.0\) is outside the 640x480 image"):
        calibrate_points(X, ul, ur, (SIZE, SIZE))
    # every edge: left, top, bottom (half a pixel beyond the outer pixels' centres)
    for uv in ((-0.6, 100.0), (100.0, -0.6), (100.0, 479.6)):
        bad = cams[0].project(X)
        bad[7] = uv
        with pytest.raises(CalibrationError, match=rf"left camera: calibration point 7 at "
                                                   rf"pixel \({uv[0]}, {uv[1]}\) is outside"):
            calibrate_points(X, bad, cams[1].project(X), (SIZE, SIZE))
    edge = cams[0].project(X)
    edge[7] = (-0.5, 479.5)  # the outer pixel's edge is inside
    assert calibrate_points(X, edge, cams[1].project(X), (SIZE, SIZE)).model == "projective"


def test_refuses_a_non_finite_point(cams):
    X = calibration_points()
    ul = cams[0].project(X)
    ul[3, 1] = np.nan
    with pytest.raises(CalibrationError, match="a calibration point has a non-finite "
                                               "coordinate") as err:
        calibrate_points(X, ul, cams[1].project(X), (SIZE, SIZE))
    assert "Fix: fix or remove that point" in str(err.value)
    Y = X.copy()
    Y[5, 2] = np.inf
    with pytest.raises(CalibrationError, match="non-finite coordinate"):
        calibrate_points(Y, cams[0].project(X), cams[1].project(X), (SIZE, SIZE))


def test_refuses_mismatched_counts_and_unknown_model(cams):
    X = calibration_points()
    with pytest.raises(CalibrationError, match="left camera: 17 pixel positions for 18"):
        calibrate_points(X, cams[0].project(X)[:17], cams[1].project(X), (SIZE, SIZE))
    with pytest.raises(CalibrationError, match="unknown camera model 'fisheye'"):
        _calib(X, cams, model="fisheye")


def test_warns_when_the_reprojection_rms_is_above_a_pixel(cams):
    rng = np.random.default_rng(12)
    X = calibration_points()
    calib = calibrate_points(X, cams[0].project(X) + rng.normal(0, 3, (18, 2)),
                             cams[1].project(X), (SIZE, SIZE))
    assert len(calib.warnings) == 1
    assert calib.warnings[0].startswith("left camera: reprojection RMS is")
    assert "px (above 1 px): 3D positions will be less accurate" in calib.warnings[0]
    # the threshold is 1 px: just above warns, just below does not
    for scale, warned in ((1.08, True), (0.92, False)):
        noise = rng.normal(0, 1, (18, 2))
        r = calibrate_points(X, cams[0].project(X), cams[1].project(X) + noise,
                             (SIZE, SIZE)).rms[1]
        c = calibrate_points(X, cams[0].project(X), cams[1].project(X) + noise * scale / r,
                             (SIZE, SIZE))
        assert abs(c.rms[1] - scale) < 0.01
        assert bool(c.warnings) == warned, (c.rms, c.warnings)


# --- point files -------------------------------------------------------------------------
def test_point_file_units_and_errors(tmp_path, cams):
    X = calibration_points()[:6]
    pts = [{"xyz": list(p * 100), "left": list(a), "right": list(b)}
           for p, a, b in zip(X, cams[0].project(X), cams[1].project(X), strict=True)]
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"units": "cm", "image_size": [640, 480], "points": pts}))
    xyz, ul, ur, sizes = load_points(f)
    assert np.allclose(xyz, X) and sizes == (SIZE, SIZE)
    del pts[2]["right"]
    f.write_text(json.dumps({"units": "m", "points": pts}))
    with pytest.raises(CalibrationError, match="point 2 lacks 'xyz', 'left' or 'right'"):
        load_points(f)
    f.write_text(json.dumps({"units": "furlong", "points": []}))
    with pytest.raises(CalibrationError, match="unknown units 'furlong'"):
        load_points(f)
    f.write_text("{not json")
    with pytest.raises(CalibrationError, match="cannot read calibration point file"):
        load_points(f)
    with pytest.raises(CalibrationError, match="does not exist"):
        load_points(tmp_path / "missing.json")


# --- the calibration file ----------------------------------------------------------------
@pytest.fixture
def saved(tmp_path, cams):
    X = calibration_points()
    calib = calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE),
                             source="calib_points.json")
    path = calib.save(tmp_path / "calib.json")
    return calib, path


def test_file_round_trip(saved, tmp_path, cams):
    calib, path = saved
    d = json.loads(path.read_text())
    assert d["format"] == FORMAT and d["version"] == VERSION and d["model"] == "projective"
    assert d["method"] == {"source": "points", "n_points": 18, "file": "calib_points.json"}
    assert d["cameras"]["left"]["image_size"] == [640, 480] and "rms_px" in d["cameras"]["right"]
    assert d["created"].endswith("+00:00")
    back = load_calibration(path, sizes=(SIZE, SIZE))
    for a, b in zip(back.cameras, calib.cameras, strict=True):
        assert np.allclose(a.P, b.P)
    X = _volume(50, seed=13)
    uv = [c.project(X) for c in cams]
    assert np.allclose(back.triangulate(*uv)[0], calib.triangulate(*uv)[0])
    X = calibration_points()
    aff = calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE),
                           model="affine")
    back = load_calibration(aff.save(tmp_path / "aff.json"))
    assert back.model == "affine" and np.allclose(back.cameras[1].A, aff.cameras[1].A)


def test_lens_distortion_survives_the_file(tmp_path, cams):
    """A rig with lens distortion (as the board route gives) saved and loaded keeps its
    lens model: the distorted pixels of known points triangulate back onto them only
    through it (without it they land centimetres off)."""
    dist = ([-0.21, 0.06, 0.001, -0.0015, 0.0], [0.12, -0.03, -0.002, 0.001, 0.004])
    dcams = tuple(Camera(c.K, c.R, c.t, c.size, dist=d) for c, d in zip(cams, dist,
                                                                         strict=True))
    calib = Calibration("projective", dcams, (0.3, 0.3), method={"source": "board"})
    back = load_calibration(calib.save(tmp_path / "lens.json"), sizes=(SIZE, SIZE))
    for got, want in zip(back.cameras, dist, strict=True):
        assert got.has_distortion and np.array_equal(got.dist, want)
    X = _volume(40, seed=5)
    uv = [c.project(X) for c in dcams]
    assert np.abs(back.triangulate(*uv)[0] - X).max() < 1e-4
    bare = Calibration("projective", cams, (0.3, 0.3))
    assert np.median(np.linalg.norm(bare.triangulate(*uv)[0] - X, axis=1)) > 0.01


def test_warnings_come_from_the_rms_in_the_file(saved, tmp_path):
    """The RMS warnings are not stored: a file whose camera RMS is above 1 px loads with
    the warning, whatever its own list says."""
    _, path = saved
    p = _broken(path, tmp_path, lambda d: (d["cameras"]["right"].update(rms_px=1.7),
                                           d.update(warnings=[])))
    assert load_calibration(p).warnings == [
        "right camera: reprojection RMS is 1.70 px (above 1 px): 3D positions will be less "
        "accurate; check the point measurements or recalibrate"]
    assert load_calibration(path).warnings == []


def _broken(path, tmp_path, edit):
    d = json.loads(path.read_text())
    edit(d)
    p = tmp_path / "broken.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(format="other"), "not a Golem calibration file"),
    (lambda d: d.update(version=99), "version 99 is not supported"),
    (lambda d: d.update(model="fisheye"), "'model' is 'fisheye'"),
    (lambda d: d["cameras"].pop("right"), "right camera: 'cameras.right' is missing"),
    (lambda d: d.pop("cameras"), "^'cameras' is missing"),
    (lambda d: d.update(cameras=[1, 2]), "^'cameras' is not an object with 'left' and 'right'"),
    (lambda d: d["cameras"]["left"]["K"][1].__setitem__(0, 3.0),
     r"left camera: 'cameras.left.K' is not an upper-triangular intrinsic matrix with "
     r"K\[2\] = \[0, 0, 1\]"),
    (lambda d: d["cameras"]["left"]["K"][2].__setitem__(0, 0.01),
     "left camera: 'cameras.left.K' is not an upper-triangular intrinsic matrix"),
    (lambda d: d["cameras"]["right"].update(R=[[1, 0, 0], [0, 1, 0]]),
     r"right camera: 'cameras.right.R' has shape \[2, 3\], expected \[3, 3\]"),
    (lambda d: d["cameras"]["left"].update(t=[1, 2]),
     r"left camera: 'cameras.left.t' has shape \[2\], expected \[3\]"),
    (lambda d: d["cameras"]["left"].update(K=[[1, 0], [0, 1]]),
     r"left camera: 'cameras.left.K' has shape \[2, 2\], expected \[3, 3\]"),
    (lambda d: d["cameras"]["left"]["t"].__setitem__(1, None),
     "left camera: 'cameras.left.t' contains a non-finite number"),
    (lambda d: d["cameras"]["right"]["K"][0].__setitem__(0, -500.0),
     "right camera: 'cameras.right.K' has a non-positive focal length"),
    (lambda d: d["cameras"]["right"].update(R=(np.diag([1, 1, -1.0])).tolist()),
     "right camera: 'cameras.right.R' is not a proper rotation"),
    (lambda d: d["cameras"]["left"].update(R=(2 * np.eye(3)).tolist()),
     "left camera: 'cameras.left.R' is not a proper rotation"),
    (lambda d: d["cameras"]["left"].update(image_size=[640, 0]),
     "left camera: 'cameras.left.image_size' must be two positive integers"),
    (lambda d: d["cameras"]["left"].update(dist=[0.1, 0.2, 0.3]),
     "left camera: 'cameras.left.dist' must be 4, 5, 8, 12 or 14 finite numbers"),
    (lambda d: d["cameras"]["left"].update(dist=["a", 0, 0, 0, 0]),
     "left camera: 'cameras.left.dist' must be 4, 5, 8, 12 or 14 finite numbers"),
    (lambda d: d["cameras"]["left"].update(dist=[[0.1, 0.2], [0.3]]),
     "left camera: 'cameras.left.dist' must be 4, 5, 8, 12 or 14 finite numbers"),
    (lambda d: d["cameras"]["left"].update(dist=[[0.1, 0.2], [0.3, 0.4]]),
     "left camera: 'cameras.left.dist' must be 4, 5, 8, 12 or 14 finite numbers"),
    (lambda d: d["cameras"]["left"]["t"].__setitem__(0, float("nan")),
     "left camera: 'cameras.left.t' contains a non-finite number"),
    (lambda d: d["cameras"]["right"]["K"][1].__setitem__(1, 0.0),
     "right camera: 'cameras.right.K' has a non-positive focal length"),
    (lambda d: d["cameras"]["left"]["P"][0].__setitem__(3, 12345.0),
     "left camera: 'cameras.left.P' disagrees with K"),
    (lambda d: d["cameras"]["right"].update(rms_px="low"),
     "right camera: 'cameras.right.rms_px' must be a non-negative number"),
])
def test_file_validation_names_field_side_and_fix(saved, tmp_path, edit, message):
    _, path = saved
    with pytest.raises(CalibrationError, match=message) as err:
        load_calibration(_broken(path, tmp_path, edit))
    assert "Fix:" in str(err.value)


def test_affine_file_validation(tmp_path, cams):
    X = calibration_points()
    path = calibrate_points(X, cams[0].project(X), cams[1].project(X), (SIZE, SIZE),
                            model="affine").save(tmp_path / "a.json")
    bad = _broken(path, tmp_path, lambda d: d["cameras"]["left"].update(
        A=[[1, 2, 3, 4], [2, 4, 6, 8]]))
    with pytest.raises(CalibrationError, match=r"left camera: 'cameras.left.A' is degenerate"):
        load_calibration(bad)


def test_size_mismatch_and_unreadable_files(saved, tmp_path):
    _, path = saved
    with pytest.raises(CalibrationError, match=r"right camera: the video is 320x240 but the "
                                               r"calibration was made at 640x480"):
        load_calibration(path, sizes=(SIZE, (320, 240)))
    with pytest.raises(CalibrationError, match="does not exist"):
        load_calibration(tmp_path / "nope.json")
    (tmp_path / "garbage.json").write_text("]]")
    with pytest.raises(CalibrationError, match="cannot read calibration file"):
        load_calibration(tmp_path / "garbage.json")
