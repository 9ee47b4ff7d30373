"""Camera rays under extreme image sizes, ratios, angles and positions.

Defined results: ``rays(ratio)`` gives ``ceil(h / r) x ceil(w / r)`` unit,
finite directions, a ratio larger than the image gives one ray through the
image centre; ``project`` inverts ``pixel_rays`` (float64 reference: the
pixel the ray was made from); points behind or at the eye are invalid with
pixel (0, 0); degenerate cameras are rejected with a GeometryError.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import GeometryError
from vizlf.geometry.camera import Camera

from tests._support import finite, front_twoplane


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (7, 1), (3, 2)])
@pytest.mark.parametrize("ratio", [1, 2, 10, 5000])
def test_tiny_images_and_ratios_larger_than_the_image(size, ratio):
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=size)
    o, d, shape = cam.rays(ratio)
    w, h = size
    assert shape == (-(-h // ratio), -(-w // ratio))
    assert len(d) == shape[0] * shape[1]
    assert finite(o, d)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    if ratio >= max(size):
        # One block covering the whole image: its ray goes through the centre.
        np.testing.assert_allclose(d, [[0.0, 0.0, -1.0]], atol=1e-12)


@pytest.mark.parametrize("ratio", [3, 64, 4096, 10000])
def test_4096_square_image(ratio):
    """The cheap path at 4096 x 4096: block rays and the overlap mask."""
    cam = Camera.create((0.0, 0.0, 8.0), (0.0, 0.0, 0.0), size=(4096, 4096))
    o, d, shape = cam.rays(ratio)
    assert shape == (-(-4096 // ratio),) * 2
    assert finite(o, d)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    mask, coords = front_twoplane().overlap_mask(cam, ratio)
    assert mask.shape == shape and finite(coords)
    assert mask.any()
    if ratio >= 4096:
        assert mask.shape == (1, 1)


@pytest.mark.parametrize("angle", [1e-6, 0.01, 90.0, 179.0, 179.999])
def test_extreme_view_angles_give_unit_rays_that_project_back(angle):
    cam = Camera.create((1.0, 2.0, 3.0), (0.0, 0.0, 0.0), view_angle=angle, size=(9, 5))
    o, d, shape = cam.rays(1)
    assert finite(o, d)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    pix, valid = cam.project(o + d)
    assert valid.all()
    rows, cols = np.meshgrid(np.arange(shape[0]) + 0.5, np.arange(shape[1]) + 0.5,
                             indexing="ij")
    expected = np.stack([rows.ravel(), cols.ravel()], 1)
    # Tan of a near-90 degree half angle amplifies rounding; the pixel grid
    # is still recovered to a thousandth of a pixel.
    np.testing.assert_allclose(pix, expected, atol=1e-3)


@settings(deadline=None, max_examples=60)
@given(r=st.floats(0.0, 1.0), c=st.floats(0.0, 1.0),
       dist=st.sampled_from([1e-4, 1.0, 1e4, 1e6]),
       depth=st.sampled_from([1e-6, 1.0, 1e6]))
def test_project_inverts_pixel_rays(r, c, dist, depth):
    """Scenes scaled by 1e-4 to 1e6: a point on the ray through pixel
    (row, col) projects back to (row, col)."""
    cam = Camera.create((0.3 * dist, -0.2 * dist, dist), (0.0, 0.0, 0.0),
                        size=(640, 480))
    rows, cols = np.array([r * 480]), np.array([c * 640])
    o, d = cam.pixel_rays(rows, cols)
    pix, valid = cam.project(o + depth * dist * d)
    assert valid.all()
    np.testing.assert_allclose(pix, np.stack([rows, cols], 1), atol=1e-6 * 640)


def test_points_at_or_behind_the_eye_are_invalid():
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    pts = np.array([[0, 0, 5.0], [0, 0, 6.0], [3.0, 0, 5.0], [0, 0, 5.0 - 1e-300]])
    pix, valid = cam.project(pts)
    assert not valid.any()
    assert np.all(pix == 0.0)


@pytest.mark.parametrize("point", [(1e300, -1e300, -1e300), (1e-310, 0, 0),
                                   (-1e-310, 5e-324, 4.0)])
def test_huge_and_denormal_coordinates_project_finitely(point):
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    pix, valid = cam.project(np.array([point]))
    assert finite(pix) and valid.all()


@pytest.mark.parametrize("kwargs, match", [
    (dict(position=(0, 0, 0), focal_point=(0, 0, 0)), "must differ from the position"),
    (dict(view_up=(0, 0, 0)), r"cam\.view_up: expected a non-zero vector"),
    (dict(view_up=(0, 0, 1)), "must not be parallel to the viewing direction"),
    (dict(view_angle=0.0), r"cam\.view_angle: expected a finite positive number"),
    (dict(view_angle=180.0), "expected less than 180 degrees"),
    (dict(view_angle=float("nan")), r"cam\.view_angle: expected a finite positive"),
    (dict(size=(0, 4)), r"cam\.size: expected 2 positive integers"),
    (dict(size=(4.5, 4)), r"cam\.size: expected 2 positive integers"),
    (dict(position=(0, float("inf"), 5)), r"cam\.position: expected finite numbers"),
])
def test_degenerate_cameras_are_rejected(kwargs, match):
    args = dict(position=(0, 0, 5), focal_point=(0, 0, 0), view_up=(0, 1, 0),
                view_angle=30.0, size=(8, 8))
    args.update(kwargs)
    with pytest.raises(GeometryError, match=match):
        Camera.create(**args, name="cam")


@pytest.mark.parametrize("ratio", [0, -3])
def test_bad_ratio_is_rejected(ratio):
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    with pytest.raises(GeometryError, match="ratio: expected a positive integer"):
        cam.rays(ratio)


def test_camera_file_with_unknown_or_missing_keys():
    with pytest.raises(GeometryError, match="unknown key 'fov'"):
        Camera.from_dict({"position": [0, 0, 5], "focal_point": [0, 0, 0], "fov": 3})
    with pytest.raises(GeometryError, match="missing key 'focal_point'"):
        Camera.from_dict({"position": [0, 0, 5]})


def test_validity_of_a_point_does_not_depend_on_the_batch():
    """Bug camera-1 (fixed): the in-front threshold is per point."""
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    pts = np.array([[1e300, -1e300, -1e300], [1e-310, 0, 0]])
    _, alone = cam.project(pts[1:])
    _, together = cam.project(pts)
    assert alone[0] and together[1]


@pytest.mark.parametrize("ratio", [2.7, True, "2"])
def test_non_integer_ratios_are_rejected(ratio):
    """Bug camera-2 (fixed): ``int(ratio)`` used to truncate silently."""
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    with pytest.raises(GeometryError, match="ratio: expected a positive integer"):
        cam.rays(ratio)


@pytest.mark.parametrize("row", [1e200, -1e160])
def test_far_pixel_positions_give_unit_rays(row):
    """Bug camera-3 (fixed): the norm of far positions overflowed to 0."""
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    _, d = cam.pixel_rays(np.array([row]), np.array([3.0]))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)


@pytest.mark.parametrize("row", [float("nan"), float("inf")])
def test_non_finite_pixel_positions_are_rejected(row):
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    with pytest.raises(GeometryError):
        cam.pixel_rays(np.array([row]), np.array([3.0]))
