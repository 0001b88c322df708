"""Shared fixtures: small synthetic studio takes with exact truth (session-scoped).

``small_take``: 160x120, 30 fps, the ``demo`` motion cut to 2 s (walking and waving), with
6 background and 6 reference frames. ``hand_face_take``: 320x240, ``hand_face`` (a hand in
front of the face). Render once per test session; treat them as read-only.
``cams``: the studio's two cameras; ``calib``: their projective calibration from the
studio's markers (exact pixels), for the stereo solver's tests.
"""

import pytest

from golem_addon.studio import StudioConfig, render_take, studio_cameras
from golem_addon.studio.calib import calibration_points
from golem_addon.tracking.calibration import calibrate_points

SMALL = dict(size=(160, 120), background_frames=6, reference_frames=6, transition_frames=4)


@pytest.fixture(scope="session")
def small_config():
    return StudioConfig(**SMALL)


@pytest.fixture(scope="session")
def small_take(small_config):
    return render_take("demo", seconds=2.0, config=small_config)


@pytest.fixture(scope="session")
def medium_config():
    return StudioConfig(size=(320, 240), background_frames=4, reference_frames=4,
                        transition_frames=4)


@pytest.fixture(scope="session")
def hand_face_take(medium_config):
    return render_take("hand_face", config=medium_config)


@pytest.fixture(scope="session")
def cams():
    return studio_cameras(StudioConfig())


@pytest.fixture(scope="session")
def calib(cams):
    X = calibration_points()
    return calibrate_points(X, cams[0].project(X), cams[1].project(X),
                            (cams[0].size, cams[1].size))


@pytest.fixture
def blank_addon(tmp_path):
    """Blender's empty scene with the add-on registered, its user data under ``tmp_path``;
    unregistered (and the scene emptied) afterwards."""
    import bpy

    import golem_addon
    from golem_addon.operators import common

    bpy.ops.wm.read_homefile(use_empty=True)
    common.set_user_dir(tmp_path / "user")
    golem_addon.register()
    try:
        yield bpy.context.scene
    finally:
        golem_addon.unregister()
        common.set_user_dir(None)
        bpy.ops.wm.read_homefile(use_empty=True)
