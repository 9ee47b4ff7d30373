import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import GeometryError
from vizlf.geometry.camera import Camera


def test_centre_ray_is_forward_and_corners_match_fov():
    cam = Camera.create([0, 0, 5], [0, 0, 0], [0, 1, 0], 90, (2, 2))
    o, d, shape = cam.rays(1)
    assert shape == (2, 2)
    # Pixel centres of a 2x2 image at 90 degrees: directions (+-0.5, +-0.5, -1).
    expected = np.array([[-.5, .5, -1], [.5, .5, -1], [-.5, -.5, -1], [.5, -.5, -1]])
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(d, expected, atol=1e-12)


@pytest.mark.parametrize("ratio", [1, 2, 3, 10])
def test_block_rays_cover_image(ratio):
    cam = Camera.create([0, 0, 5], [0, 0, 0], size=(64, 48))
    o, d, shape = cam.rays(ratio)
    assert shape == (-(-48 // ratio), -(-64 // ratio))
    pix, ok = cam.project(o + d)
    assert ok.all()
    assert pix[:, 0].max() < 48 and pix[:, 1].max() < 64 and pix.min() > 0


@settings(max_examples=100, deadline=None)
@given(st.floats(0, 47.99), st.floats(0, 63.99), st.floats(0.1, 1e4))
def test_project_inverts_pixel_rays(r, c, depth):
    cam = Camera.create([1, 2, 3], [0, 0, 0], [0, 0, 1], 40, (64, 48))
    o, d = cam.pixel_rays(np.array([r]), np.array([c]))
    pix, ok = cam.project(o + depth * d)
    assert ok[0]
    np.testing.assert_allclose(pix[0], [r, c], atol=1e-6)


def test_points_behind_camera_invalid_not_nan():
    cam = Camera.create([0, 0, 5], [0, 0, 0])
    pix, ok = cam.project(np.array([[0, 0, 6.0], [0, 0, 5.0]]))
    assert not ok.any() and np.all(np.isfinite(pix))


@pytest.mark.parametrize("kwargs, match", [
    (dict(focal_point=[0, 0, 5]), "camera.focal_point: must differ from the position"),
    (dict(view_up=[0, 0, 1]), "camera.view_up: must not be parallel"),
    (dict(view_angle=180), "camera.view_angle: expected less than 180 degrees"),
    (dict(view_angle=0), "camera.view_angle: expected a finite positive number"),
    (dict(size=(0, 10)), r"camera.size: expected 2 positive integers"),
])
def test_camera_validation(kwargs, match):
    args = dict(position=[0, 0, 5], focal_point=[0, 0, 0])
    args.update(kwargs)
    with pytest.raises(GeometryError, match=match):
        Camera.create(**args)


def test_ratio_must_be_positive():
    with pytest.raises(GeometryError, match="ratio: expected a positive integer"):
        Camera.create([0, 0, 5], [0, 0, 0]).rays(0)


def test_camera_dict_round_trip_and_errors():
    cam = Camera.create([1, 2, 3], [0, 0, 0], [0, 1, 0], 25, (40, 30))
    back = Camera.from_dict(cam.to_dict())
    np.testing.assert_allclose(back.position, cam.position)
    assert back.size == (40, 30)
    with pytest.raises(GeometryError, match="camera: unknown key 'zoom'"):
        Camera.from_dict({"position": [0, 0, 1], "focal_point": [0, 0, 0], "zoom": 2})
    with pytest.raises(GeometryError, match="camera: missing key 'focal_point'"):
        Camera.from_dict({"position": [0, 0, 1]})


@pytest.mark.parametrize("ratio", [2.7, True, "2", 0, -3])
def test_ratio_must_be_a_positive_integer(ratio):
    with pytest.raises(GeometryError, match="ratio: expected a positive integer, got"):
        Camera.create([0, 0, 5], [0, 0, 0], size=(8, 8)).rays(ratio)


def test_far_and_non_finite_pixel_positions():
    cam = Camera.create([0, 0, 5], [0, 0, 0], size=(8, 8))
    _, d = cam.pixel_rays(np.array([1e200, -1e160, 1e308]), np.array([3.0, 1e300, -1e308]))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    np.testing.assert_allclose(d[0], -cam.up, atol=1e-12)
    with pytest.raises(GeometryError, match="rows, cols: pixel positions must be finite"):
        cam.pixel_rays(np.array([np.nan]), np.array([3.0]))
