import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import GeometryError
from vizlf.geometry.camera import Camera
from vizlf.geometry.twoplane import Rectangle, TwoPlane, intersect_plane


def make_2pp(st_res=(4, 4), uv_res=(8, 8), uv_z=20.0, uv_size=40.0):
    uv = Rectangle.create([0, 0, uv_z], [0, 0, 1], [0, 1, 0], uv_size, uv_size, uv_res)
    stp = Rectangle.create([0, 0, 1], [0, 0, 1], [0, 1, 0], 2, 2, st_res)
    return TwoPlane(uv, stp)


def test_rectangle_axes_and_coords():
    r = Rectangle.create([1, 2, 3], [0, 0, 1], [0, 1, 0], 4, 2, (8, 4))
    np.testing.assert_allclose(r.axis_a, [1, 0, 0])
    np.testing.assert_allclose(r.axis_b, [0, 1, 0])
    c = r.to_coords(np.array([[1, 2, 3], [-1, 1, 3], [3, 3, 3]]))
    np.testing.assert_allclose(c, [[4, 2], [0, 0], [8, 4]])
    np.testing.assert_allclose(r.to_points(c), [[1, 2, 3], [-1, 1, 3], [3, 3, 3]])
    assert r.contains(c).tolist() == [True, True, False]


@pytest.mark.parametrize("kwargs, match", [
    (dict(width=0), r"rect\.width: expected a finite positive number, got 0"),
    (dict(height=-1), r"rect\.height: expected a finite positive number"),
    (dict(normal=[0, 0, 0]), r"rect\.normal: expected a non-zero vector"),
    (dict(up=[0, 0, 2]), r"rect\.up: must not be parallel to the normal"),
    (dict(resolution=(4, 0)), r"rect\.resolution: expected 2 positive integers, got \[4, 0\]"),
    (dict(centre=[0, np.nan, 0]), r"rect\.centre: expected finite numbers"),
    (dict(centre=[0, 0]), r"rect\.centre: expected 3 numbers"),
])
def test_rectangle_rejects_degenerate(kwargs, match):
    args = dict(centre=[0, 0, 0], normal=[0, 0, 1], up=[0, 1, 0], width=1, height=1,
                resolution=(4, 4))
    args.update(kwargs)
    with pytest.raises(GeometryError, match=match):
        Rectangle.create(**args, name="rect")


def test_coincident_planes_rejected():
    r = Rectangle.create([0, 0, 0], [0, 0, 1], [0, 1, 0], 1, 1, (2, 2))
    with pytest.raises(GeometryError, match="2pp: the uv and st planes coincide"):
        TwoPlane(r, r)


def test_sample_lines_pass_through_their_sample():
    tp = make_2pp()
    idx = np.array([[0, 0, 0, 0], [7, 3, 2, 1], [4, 4, 3, 3]])
    o, d = tp.sample_lines(idx, 3, 3)
    assert o.shape == (3 * 81, 3)
    coords, valid = tp.line_coords(o, d)
    assert valid.all()
    np.testing.assert_array_equal(np.floor(coords).astype(int), np.repeat(idx, 81, axis=0))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    o1, d1 = tp.sample_lines(idx, 1, 1)
    c1, _ = tp.line_coords(o1, d1)
    np.testing.assert_allclose(c1, idx + 0.5, atol=1e-9)


def test_parallel_and_outside_lines_invalid_and_finite():
    tp = make_2pp()
    o = np.array([[0, 0, 5.0], [0, 0, 5.0], [100, 0, 5.0], [0, 0, 5.0]])
    d = np.array([[1, 0, 0.0], [1, 0, 1e-15], [0, 0, -1.0], [0, 0, 0.0]])
    coords, valid = tp.line_coords(o, d)
    assert valid.tolist() == [False, False, False, False]
    assert np.all(coords == 0)


def test_camera_on_a_plane_and_far_uv_plane():
    # Camera exactly on the st plane, uv plane 1e6 units away.
    tp = make_2pp(uv_z=1e6, uv_size=4e6)
    cam = Camera.create([0.1, 0.2, 1.0], [0, 0, 0], size=(16, 16))
    mask, coords = tp.overlap_mask(cam, 2)
    assert mask.shape == (8, 8)
    assert np.all(np.isfinite(coords))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=3, max_size=3),
       st.lists(st.floats(-1, 1, allow_nan=False, allow_subnormal=True), min_size=3, max_size=3),
       st.floats(1e-6, 1e7))
def test_line_coords_always_finite(origin, direction, size):
    uv = Rectangle.create([0, 0, 10 * size], [0, 0, 1], [0, 1, 0], 20 * size, 20 * size, (8, 8))
    stp = Rectangle.create([0, 0, 0], [0, 0, 1], [0, 1, 0], size, size, (8, 8))
    tp = TwoPlane(uv, stp)
    coords, valid = tp.line_coords(np.array([origin]), np.array([direction]))
    assert np.all(np.isfinite(coords))
    if valid[0]:
        assert np.all(coords[0] >= 0) and np.all(coords[0, :2] < 8) and np.all(coords[0, 2:] < 8)


@settings(max_examples=100, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(1e-9, 1e-3))
def test_nearly_parallel_lines_agree_with_float64_geometry(x, y, dz):
    tp = make_2pp()
    o = np.array([[x, y, 1.0]])
    d = np.array([[1.0, 0.0, -dz]])
    t, ok = intersect_plane(o, d, tp.st.centre, tp.st.normal)
    assert ok[0] and t[0] == 0.0  # origin on the st plane
    t2, ok2 = intersect_plane(o, d, tp.uv.centre, tp.uv.normal)
    assert ok2[0] and np.isfinite(t2[0])
    np.testing.assert_allclose(t2[0], -19.0 / dz, rtol=1e-12)


def test_facing_places_planes():
    tp = TwoPlane.facing(([-1, -1, -1], [1, 1, 1]), [0, 0, 1], uv_distance=50,
                         uv_resolution=(16, 16), st_resolution=(8, 8), margin=0.0)
    np.testing.assert_allclose(tp.st.centre, [0, 0, 1])
    np.testing.assert_allclose(tp.uv.centre, [0, 0, 51])
    assert tp.st.width == pytest.approx(2) and tp.uv.width == pytest.approx(20)
    assert tp.shape == (16, 16, 8, 8)
    with pytest.raises(GeometryError, match="2pp.uv_distance: expected a finite positive"):
        TwoPlane.facing(([-1] * 3, [1] * 3), [0, 0, 1], uv_distance=0,
                        uv_resolution=(4, 4), st_resolution=(4, 4))


def test_st_inside_uv():
    tp = make_2pp()
    assert tp.st_inside_uv(Camera.create([0, 0, 8], [0, 0, 0]))
    # From far to the side, the line through an st corner misses the uv plane.
    assert not tp.st_inside_uv(Camera.create([30, 0, 3], [0, 0, 0]))
