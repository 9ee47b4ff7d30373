"""Two-plane mapping under adversarial lines and plane placements.

Defined results (docs/reliability.md): a line is valid iff it crosses both
rectangles inside and |d.n| > PARALLEL_EPS |d| for both planes; invalid lines
get zero coordinates; coordinates are finite always; the mapping does not
depend on the scale of the scene (planes 1e-6 or 1e7 across) nor on the
uv plane's distance up to 1e6 (round trip through ``coords_to_lines``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import GeometryError
from vizlf.geometry.twoplane import PARALLEL_EPS, Rectangle, TwoPlane

from tests._support import finite, front_twoplane

coord = st.floats(0.0, 1.0, exclude_max=True)
unit_coords = st.tuples(coord, coord, coord, coord)


def _in_range(tp, coords):
    nu, nv, ns, nt = tp.shape
    return ((coords[:, 0] >= 0) & (coords[:, 0] < nu) & (coords[:, 1] >= 0)
            & (coords[:, 1] < nv) & (coords[:, 2] >= 0) & (coords[:, 2] < ns)
            & (coords[:, 3] >= 0) & (coords[:, 3] < nt))


@pytest.mark.parametrize("scale", [1e-6, 1e-4, 1.0, 1e4, 1e7])
@settings(deadline=None, max_examples=40)
@given(c=unit_coords)
def test_round_trip_at_every_scale(scale, c):
    """coords -> line -> coords recovers the sample coordinates to 1e-6 of a
    sample, whatever the size of the planes."""
    tp = front_twoplane(scale)
    shape = np.array(tp.shape, float)
    coords = np.array([c]) * shape * 0.999 + 0.0005 * shape
    o, d = tp.coords_to_lines(coords)
    back, valid = tp.line_coords(o, d)
    assert valid.all()
    np.testing.assert_allclose(back, coords, atol=1e-6)


@settings(deadline=None, max_examples=40)
@given(c=unit_coords)
def test_uv_plane_a_million_units_away(c):
    """The thesis's uv plane "at infinity": 1e6 units behind st, 1e6 wide."""
    tp = front_twoplane(1.0, uv_distance=1e6, uv_size=1e6)
    shape = np.array(tp.shape, float)
    coords = np.array([c]) * shape * 0.99 + 0.005 * shape
    o, d = tp.coords_to_lines(coords)
    # Start the line near the st plane, as a camera ray would.
    o2 = o + (1e6 + 0.5) * d
    back, valid = tp.line_coords(o2, d)
    assert valid.all()
    np.testing.assert_allclose(back, coords, atol=1e-4)


@settings(deadline=None, max_examples=60)
@given(ox=st.floats(-1e3, 1e3), oy=st.floats(-1e3, 1e3), oz=st.floats(-1e3, 1e3),
       dx=st.floats(-1, 1), dy=st.floats(-1, 1), dz=st.floats(-1, 1),
       k=st.sampled_from([1e-310, 1e-300, 1e-150, 1e-6, 1.0, 1e6, 1e150, 1e300]))
def test_any_line_gives_finite_coordinates_and_scale_free_validity(ox, oy, oz, dx, dy,
                                                                   dz, k):
    """A line does not depend on the length of its direction vector, from
    denormal to 1e300 (bug twoplane-1, fixed)."""
    tp = front_twoplane()
    o = np.array([[ox, oy, oz]])
    d = np.array([[dx, dy, dz]])
    if np.linalg.norm(d) < 1e-3:
        d = np.array([[0.0, 0.0, -1.0]])
    coords, valid = tp.line_coords(o, d * k)
    assert finite(coords)
    assert np.all(coords[~valid] == 0.0)
    assert np.all(_in_range(tp, coords[valid]))
    ref, ref_valid = tp.line_coords(o, d)
    assert valid[0] == ref_valid[0]
    if valid[0]:
        np.testing.assert_allclose(coords, ref, rtol=1e-9, atol=1e-9)


def test_zero_directions_are_invalid_and_denormal_ones_are_lines():
    tp = front_twoplane()
    o = np.array([[0.1, 0.1, 5.0]] * 4)
    d = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -5e-324], [1e-320, 0.0, 0.0],
                  [0.0, 0.0, -1e300]])
    coords, valid = tp.line_coords(o, d)
    assert finite(coords)
    assert not valid[0] and not valid[2]  # zero; parallel to both planes
    assert valid[1] and valid[3]
    np.testing.assert_allclose(coords[1], coords[3])


@pytest.mark.parametrize("tilt", [1e-9, 1e-11])
def test_nearly_parallel_lines_are_valid_only_where_they_land_inside(tilt):
    """|d.n| / |d| = 1e-9 is above PARALLEL_EPS: the line is a line; it
    crosses the uv plane 1e10 away, outside: invalid, coordinates zero."""
    assert tilt > PARALLEL_EPS
    tp = front_twoplane()
    d = np.array([[1.0, 0.0, -tilt]])
    o = np.array([[0.0, 0.0, 0.6]])  # on the st plane, inside
    coords, valid = tp.line_coords(o, d)
    assert not valid[0] and np.all(coords == 0.0)


@pytest.mark.parametrize("tilt", [1e-13, 0.0])
def test_parallel_lines_are_invalid(tilt):
    tp = front_twoplane()
    coords, valid = tp.line_coords([[0.0, 0.0, 0.6]], [[1.0, 0.0, tilt]])
    assert not valid[0] and np.all(coords == 0.0)


def test_origin_on_each_plane_maps_to_its_own_point():
    tp = front_twoplane()
    on_st = np.array([[0.4, -0.3, 0.6]])
    on_uv = np.array([[2.0, 1.0, 10.6]])
    d = on_uv - on_st
    for o in (on_st, on_uv):
        coords, valid = tp.line_coords(o, d)
        assert valid[0]
        np.testing.assert_allclose(coords[0, 2:], tp.st.to_coords(on_st)[0], atol=1e-12)
        np.testing.assert_allclose(coords[0, :2], tp.uv.to_coords(on_uv)[0], atol=1e-12)


def test_far_edges_are_outside_by_the_half_open_rule():
    tp = front_twoplane()
    corner = tp.st.corner + tp.st.width * tp.st.axis_a + tp.st.height * tp.st.axis_b
    coords, valid = tp.line_coords(corner[None], [[0.0, 0.0, 1.0]])
    assert not valid[0]
    coords, valid = tp.line_coords(tp.st.corner[None], [[0.0, 0.0, 1.0]])
    assert valid[0] and np.all(coords[0, 2:] == 0.0)


def test_coincident_uv_and_st_points_fall_back_to_the_st_normal():
    """Crossing planes share a line: a sample pair on it has no direction;
    the documented fallback is -st.normal, a unit vector."""
    st_ = Rectangle.create((0, 0, 0), (0, 0, 1), (0, 1, 0), 2, 2, (2, 2))
    uv = Rectangle.create((0, 0, 0), (1, 0, 0), (0, 1, 0), 2, 2, (2, 2))
    tp = TwoPlane(uv, st_)
    # uv (a, b) = (1, 1) is its centre, (0, 0, 0): also st's centre.
    o, d = tp.coords_to_lines(np.array([[1.0, 1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(o, [[0, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(d, [[0, 0, -1]])


@pytest.mark.parametrize("sub", [1, 2, 5])
def test_sample_lines_are_unit_and_finite(sub):
    tp = front_twoplane(1e-4, uv_distance=1e6)
    idx = tp.sample_index_grid()
    o, d = tp.sample_lines(idx, sub, sub)
    assert len(o) == len(idx) * sub ** 4
    assert finite(o, d)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    (dict(normal=(0, 0, 0)), r"rect\.normal: expected a non-zero vector"),
    (dict(up=(0, 0, 0)), r"rect\.up: expected a non-zero vector"),
    (dict(up=(0, 0, 2)), r"rect\.up: must not be parallel to the normal"),
    (dict(up=(0, 1e-12, 1)), r"rect\.up: must not be parallel to the normal"),
    (dict(width=0.0), r"rect\.width: expected a finite positive number"),
    (dict(height=-1.0), r"rect\.height: expected a finite positive number"),
    (dict(width=float("inf")), r"rect\.width: expected a finite positive number"),
    (dict(centre=(0, float("nan"), 0)), r"rect\.centre: expected finite numbers"),
    (dict(resolution=(0, 4)), r"rect\.resolution: expected 2 positive integers"),
    (dict(resolution=(4.0, 4)), r"rect\.resolution: expected 2 positive integers"),
])
def test_degenerate_rectangles_are_rejected(kwargs, match):
    args = dict(centre=(0, 0, 0), normal=(0, 0, 1), up=(0, 1, 0), width=1.0, height=1.0,
                resolution=(4, 4))
    args.update(kwargs)
    with pytest.raises(GeometryError, match=match):
        Rectangle.create(**args, name="rect")


def test_coincident_planes_are_rejected():
    a = Rectangle.create((0, 0, 0), (0, 0, 1), (0, 1, 0), 1, 1, (2, 2))
    b = Rectangle.create((0.3, 0, 0), (0, 0, -1), (0, 1, 0), 5, 5, (2, 2))
    with pytest.raises(GeometryError, match="the uv and st planes coincide"):
        TwoPlane(a, b, "flat")


@pytest.mark.parametrize("bounds", [((0, 0, 0), (0, 0, 0)), ((0, 0, 0), (1e-300, 0, 0)),
                                    ((-1e7, -1e7, -1e7), (1e7, 1e7, 1e7))])
def test_facing_on_degenerate_and_huge_bounds(bounds):
    """A point-like or flat object still gets non-degenerate rectangles."""
    tp = TwoPlane.facing(bounds, (0, 0, 1), uv_distance=10.0, uv_resolution=(2, 2),
                         st_resolution=(2, 2))
    assert tp.st.width > 0 and tp.st.height > 0
    assert finite(tp.st.corners(), tp.uv.corners())
