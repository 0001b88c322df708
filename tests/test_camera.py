import numpy as np
import pytest

from golem_addon.tracking.camera import Camera


@pytest.fixture
def cam():
    return Camera.look_at((-2.0, -3.46, 1.3), (0.0, 0.0, 0.9), size=(640, 480), hfov_deg=60)


def test_look_at_puts_target_on_principal_point(cam):
    uv = cam.project([0.0, 0.0, 0.9])
    assert np.allclose(uv, cam.K[:2, 2], atol=1e-9)
    assert cam.depth([0.0, 0.0, 0.9]) == pytest.approx(np.linalg.norm([2.0, 3.46, 0.4]))
    assert np.allclose(cam.centre, [-2.0, -3.46, 1.3])
    assert np.allclose(cam.R @ cam.R.T, np.eye(3)) and np.linalg.det(cam.R) == pytest.approx(1)


def test_world_up_is_image_up(cam):
    a, b = cam.project(np.array([[0, 0, 0.0], [0, 0, 1.0]]))
    assert b[1] < a[1]  # higher in the world is higher (smaller v) in the image


def test_P_matches_project(cam):
    X = np.random.default_rng(0).uniform(-1, 1, (50, 3)) + [0, 0, 1]
    h = np.hstack([X, np.ones((50, 1))]) @ cam.P.T
    assert np.allclose(h[:, :2] / h[:, 2:], cam.project(X), atol=1e-9)


def test_rays_point_back_at_projected_points(cam):
    X = np.random.default_rng(1).uniform(-1, 1, (20, 3)) + [0, 0, 1]
    d = cam.rays(cam.project(X))
    v = X - cam.centre
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    assert np.allclose(d, v, atol=1e-9)


def test_distortion_round_trip(cam):
    dcam = Camera(cam.K, cam.R, cam.t, cam.size, dist=[-0.2, 0.05, 0.001, -0.001, 0.0])
    X = np.random.default_rng(2).uniform(-1, 1, (20, 3)) + [0, 0, 1]
    uv = dcam.project(X)
    assert not np.allclose(uv, cam.project(X), atol=0.5)  # distortion moves the points
    assert np.allclose(dcam.undistort(uv), cam.project(X), atol=1e-3)


def test_dict_round_trip(cam):
    back = Camera.from_dict(cam.to_dict())
    assert back.size == cam.size
    for a in ("K", "R", "t", "dist"):
        assert np.array_equal(getattr(back, a), getattr(cam, a))
