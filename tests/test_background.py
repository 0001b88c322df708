"""Background model and the foreground test (issue 3 items 1-2), on synthetic images.

The scenes are made here: a textured background with per-frame sensor noise, a dark band
(where the normalised-chroma test matters), and coloured ellipses as foreground.
"""

import json

import cv2
import numpy as np
import pytest

from golem_addon.errors import LearningError
from golem_addon.tracking.background import (
    BackgroundLearningConfig,
    BackgroundModel,
    ForegroundConfig,
    chroma,
    to_yuv,
)

W, H = 160, 120


def scene(seed: int = 0) -> np.ndarray:
    """A textured background: smooth noise, tiles with sharp edges, a dark band at the bottom."""
    rng = np.random.default_rng(1234)
    base = cv2.resize(rng.integers(60, 200, (12, 16, 3), dtype=np.uint8), (W, H),
                      interpolation=cv2.INTER_CUBIC).astype(np.int16)
    tiles = cv2.resize(rng.integers(-40, 40, (24, 32, 1), dtype=np.int16).astype(np.float32),
                       (W, H), interpolation=cv2.INTER_NEAREST)
    base += tiles.astype(np.int16)[..., None]
    base[H - 20:] = (22, 18, 30)  # a dark region (BGR)
    return np.clip(base, 0, 255).astype(np.uint8)


def noisy(img: np.ndarray, seed: int, sigma: float = 2.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)


def frames(n: int = 8, start: int = 0) -> list[np.ndarray]:
    bg = scene()
    return [noisy(bg, start + i) for i in range(n)]


@pytest.fixture(scope="module")
def model() -> BackgroundModel:
    return BackgroundModel.learn(frames(10))


def test_learns_mean_and_spread_in_yuv_and_normalised_chroma(model):
    truth = to_yuv(scene()).astype(float)
    assert model.size == (W, H)
    assert np.abs(model.mean_yuv.astype(float) - truth).mean() < 1.0
    # Noise of 2 grey levels per BGR channel: Y's spread is about 0.67 x 2.
    assert 0.9 < np.median(model.sigma_yuv[..., 0]) < 1.8
    assert np.abs(model.chroma_mean - chroma(truth)).mean() < 0.02
    # Normalised chroma is noisier where it is dark.
    dark, bright = model.chroma_sigma[H - 15:].mean(), model.chroma_sigma[:40].mean()
    assert dark > 2 * bright


def test_foreground_finds_an_ellipse_and_nothing_else(model):
    img = noisy(scene(), 99)
    cv2.ellipse(img, (60, 50), (14, 22), 20, 0, 360, (40, 170, 60), -1)
    truth = np.zeros((H, W), np.uint8)
    cv2.ellipse(truth, (60, 50), (14, 22), 20, 0, 360, 1, -1)
    fg = model.foreground(img)
    assert (fg & (truth > 0)).sum() >= 0.98 * truth.sum()
    assert (fg & (truth == 0)).sum() <= 3
    assert model.foreground(noisy(scene(), 100)).sum() <= 3  # empty scene: nothing


def test_normalised_chroma_catches_a_dark_object_on_the_dark_region(model):
    img = noisy(scene(), 7)
    # Dark blue on the dark (purplish) band: with a camera-wide threshold of 40 |dY|, 4|dU|
    # and 4|dV| all stay below it, the normalised chroma U/Y, V/Y does not.
    cv2.circle(img, (40, H - 10), 6, (30, 14, 12), -1)
    mask = np.zeros((H, W), np.uint8)
    cv2.circle(mask, (40, H - 10), 6, 1, -1)
    yuv_only = model.foreground(img, ForegroundConfig(threshold=40, dark_level=0))
    both = model.foreground(img, ForegroundConfig(threshold=40))
    assert (yuv_only & (mask > 0)).sum() < 0.5 * mask.sum()
    assert (both & (mask > 0)).sum() > 0.9 * mask.sum()
    assert (both & (mask == 0)).sum() <= 3


def jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    """Through OpenCV's JPEG codec (4:2:0 chroma, as MJPG webcams)."""
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


@pytest.mark.parametrize("quality", [95, 75])
def test_jpeg_chroma_smear_and_specks_are_not_foreground(quality):
    # Learned and tested on JPEG frames: a saturated blue object smears its chroma into the
    # background around it (a halo the plain eq. (2) test takes for foreground); the smear
    # test and the hysteresis drop it and keep the objects.
    model = BackgroundModel.learn([jpeg(noisy(scene(), i), quality) for i in range(8)])
    img = noisy(scene(), 50)
    truth = np.zeros((H, W), np.uint8)
    for m, colour in ((img, (200, 60, 30)), (truth, 1)):
        cv2.ellipse(m, (80, 50), (14, 22), 0, 0, 360, colour, -1)
    for m, colour in ((img, (0, 200, 0)), (truth, 1)):
        cv2.circle(m, (30, 30), 5, colour, -1)
    img = jpeg(img, quality)
    obj = truth > 0
    plain = model.foreground(img, ForegroundConfig(smear_radius=0, strong_factor=0))
    assert (plain & obj).sum() == obj.sum() and (plain & ~obj).sum() > 150  # the halo
    fg = model.foreground(img)
    assert (fg & obj).sum() >= 0.98 * obj.sum()
    assert (fg & ~obj).sum() <= 25  # a rim where the codec blurred the border


def test_thresholds_follow_the_spread_and_stay_adjustable(model):
    th = model.thresholds()
    # theta = max(min, sigmas * max(sY, 4 sU, 4 sV)); U and V limits are theta / 4.
    spread = np.maximum(model.sigma_yuv[..., 0], 4 * model.sigma_yuv[..., 1:].max(axis=2))
    theta = np.maximum(16.0, 4.5 * spread).astype(np.float32)
    assert np.array_equal(th.limits[..., 0], np.floor(theta).astype(np.uint8))
    assert np.array_equal(th.limits[..., 1], np.floor(theta / 4).astype(np.uint8))
    fixed = model.thresholds(ForegroundConfig(threshold=60, chroma_threshold=0.5))
    assert (fixed.limits[..., 0] == 60).all() and (fixed.limits[..., 1] == 15).all()
    # A faint object is foreground with a low threshold, background with a high one.
    img = noisy(scene(), 5)
    img[20:40, 20:40] = np.clip(img[20:40, 20:40].astype(int) + 45, 0, 255)
    assert model.foreground(img)[22:38, 22:38].mean() > 0.9
    assert model.foreground(img, ForegroundConfig(threshold=80,
                                                  dark_level=0))[22:38, 22:38].mean() < 0.1


def test_refuses_too_few_frames():
    with pytest.raises(LearningError, match="too few frames") as err:
        BackgroundModel.learn(frames(2), side="left")
    assert str(err.value).startswith("left camera:") and "Fix:" in str(err.value)


def test_refuses_a_scene_that_is_not_empty():
    fs = frames(8)
    for i, f in enumerate(fs):  # something walks through the scene
        cv2.circle(f, (20 + 15 * i, 60), 8, (30, 30, 200), -1)
    with pytest.raises(LearningError, match="not empty") as err:
        BackgroundModel.learn(fs)
    assert "step out of the cameras' view" in str(err.value)


def test_refuses_a_camera_that_moved():
    fs = frames(8)
    fs[4:] = [np.roll(f, 3, axis=1) for f in fs[4:]]  # the camera turned by 3 px
    with pytest.raises(LearningError, match="camera moved") as err:
        BackgroundModel.learn(fs)
    assert "fix the camera firmly" in str(err.value)


def test_refuses_bad_frames():
    fs = frames(5)
    fs[2] = fs[2][:, :100]
    with pytest.raises(LearningError, match="keep the camera resolution fixed"):
        BackgroundModel.learn(fs)
    with pytest.raises(LearningError, match="uint8 BGR"):
        BackgroundModel.learn([f.astype(np.float32) for f in frames(5)])


def test_tolerates_its_own_noise_level():
    # Strong sensor noise is not "something moving".
    bg = scene()
    model = BackgroundModel.learn([noisy(bg, i, sigma=5.0) for i in range(8)],
                                  BackgroundLearningConfig())
    assert model.frames == 8


def test_save_and_load_round_trip(model, tmp_path):
    path = model.save(tmp_path / "left_background")
    assert path.suffix == ".npz" and path.is_file()
    back = BackgroundModel.load(path, expected_size=(W, H))
    assert back.size == model.size and back.frames == model.frames
    assert np.array_equal(back.mean_yuv, model.mean_yuv)
    assert np.allclose(back.sigma_yuv, model.sigma_yuv, rtol=1e-3, atol=1e-3)
    assert np.allclose(back.chroma_mean, model.chroma_mean, atol=1e-3)
    img = noisy(scene(), 42)
    cv2.rectangle(img, (30, 30), (60, 70), (200, 40, 40), -1)
    assert np.array_equal(back.foreground(img), model.foreground(img))
    # No pickle inside: numpy refuses object arrays with allow_pickle=False.
    with np.load(path, allow_pickle=False) as data:
        header = json.loads(bytes(data["header"]).decode())
    assert header["format"] == "golem-background" and header["size"] == [W, H]


def test_load_checks_the_camera_resolution(model, tmp_path):
    path = model.save(tmp_path / "bg.npz")
    with pytest.raises(LearningError, match="learned at 160x120 but the camera delivers "
                                            "640x480") as err:
        BackgroundModel.load(path, expected_size=(640, 480), side="right")
    assert str(err.value).startswith("right camera:")
    assert "learn the background again" in str(err.value)


def test_load_reports_unreadable_files(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a model")
    with pytest.raises(LearningError, match="not a readable Golem model file"):
        BackgroundModel.load(bad)
    with pytest.raises(LearningError, match="no file"):
        BackgroundModel.load(tmp_path / "missing.npz")
    other = tmp_path / "other.npz"
    np.savez(other, header=np.frombuffer(json.dumps({"format": "x", "version": 1}).encode(),
                                         np.uint8),
             mean_yuv=np.zeros((2, 2, 3), np.uint8), sigma_yuv=np.zeros((2, 2, 3)),
             chroma_mean=np.zeros((2, 2, 2)), chroma_sigma=np.zeros((2, 2, 2)))
    with pytest.raises(LearningError, match="not 'golem-background'"):
        BackgroundModel.load(other)


def test_foreground_rejects_images_of_another_size(model):
    with pytest.raises(LearningError, match="learned at 160x120"):
        model.foreground(np.zeros((240, 320, 3), np.uint8))
