"""Intersection and normal estimation (thesis §4.2.5, §4.2.7) at the edges.

Defined results (``vizlf.relighting`` docstring): ``diagonal_normals`` gives
unit normals facing ``-q``, and ``-q`` with ``ok = False`` for coincident or
collinear points; the estimated intersection of a plane parallel to the uv
plane is exact (float64 reference: the line/plane intersection) for every
filter, at scene scales 1e-4..1e4 and with the uv plane 1e6 away; empty
neighbours are dropped, a pixel with only empty neighbours is background;
neighbours on different surfaces give finite points between them; every
output (point, normal, image) is finite.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf import relighting as R
from vizlf.geometry.camera import Camera
from vizlf.lightfield import build_lightfield, plan_lightfield, view_of
from vizlf.relighting import Illumination, RelightOptions, diagonal_normals, relight
from vizlf.shading import Light, Material
from vizlf.geometry.twoplane import Rectangle, TwoPlane

from tests._support import finite, quad

METHODS = ("A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3")
FILTERS = ("none", "uv", "st", "uvst")
MAT = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.3, e=20.0)


def twoplane(scale, uv_distance=3.5):
    st_ = Rectangle.create((0, 0, 0.5 * scale), (0, 0, 1), (0, 1, 0), 3 * scale,
                           3 * scale, (8, 8))
    uv = Rectangle.create((0, 0, (0.5 + uv_distance) * scale), (0, 0, 1), (0, 1, 0),
                          6 * scale * uv_distance / 3.5, 6 * scale * uv_distance / 3.5,
                          (4, 4))
    return TwoPlane(uv, st_, "test")


def light(scale, role="new"):
    return Light("point", np.array([1.0, 0.9, 0.8]), np.array([1.0, 2.0, 3.0]) * scale,
                 np.zeros(3), np.array([0.05, 0.05, 0.05]), (1.0, 0.0, 0.0), role=role)


@functools.cache
def field(scale, meshes_key="plane", uv_distance=3.5):
    # "plane" is large enough that no sample line misses it (no empty
    # neighbour, whose documented fallback would tilt the A2 normal).
    meshes = {"plane": [quad(-4, 4, -4, 4, 0.0, scale=scale)],
              "steps": [quad(-1, 0.02, -1, 1, 0.0, scale=scale),
                        quad(0.0, 1, -1, 1, -0.5, scale=scale)],
              "small": [quad(-0.3, 0.3, -0.3, 0.3, 0.0, scale=scale)]}[meshes_key]
    mats = [MAT] * len(meshes)
    plan = plan_lightfield(twoplane(scale, uv_distance), mats, [light(scale, "capture")],
                           methods=METHODS, ambient=(0.02, 0.02, 0.02))
    illum = Illumination(tuple(mats), np.array([0.02, 0.02, 0.02]),
                         (light(scale, "capture"),), np.zeros(3))
    return build_lightfield(plan, meshes), illum


def camera(scale, size=(24, 24), pos=(0.1, -0.05, 3.0)):
    return Camera.create(np.array(pos) * scale, (0, 0, 0), (0, 1, 0), 30.0, size)


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
@pytest.mark.parametrize("filt", FILTERS)
def test_plane_intersection_and_normal_are_exact(scale, filt):
    lf, illum = field(scale)
    cam = camera(scale)
    for method in ("A1.2", "A2.2"):
        res = relight(method, lf, cam, [light(scale)], illum, filter=filt)
        m = res.mask
        assert m.sum() > 50
        assert finite(res.image, res.point, res.normal)
        # Float64 reference: each pixel ray meets z = 0.
        o, d, _ = cam.rays(1)
        t = -o[:, 2] / d[:, 2]
        exact = (o + t[:, None] * d).reshape(res.point.shape)
        # Depths are stored as float32: exact to 1e-6 of the scene size.
        np.testing.assert_allclose(res.point[m], exact[m], atol=1e-6 * scale)
        np.testing.assert_allclose(res.normal[m], np.tile([0, 0, 1.0], (m.sum(), 1)),
                                   atol=1e-6)


def test_uv_plane_a_million_away():
    lf, illum = field(1.0, uv_distance=1e6)
    cam = camera(1.0)
    res = relight("A2.2", lf, cam, [light(1.0)], illum, filter="uvst")
    assert finite(res.image, res.point, res.normal)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("filt", FILTERS)
def test_silhouettes_and_depth_steps_are_finite(method, filt):
    """Empty neighbours (a small quad's silhouette) and neighbours on two
    surfaces half a unit apart (a step): every output is finite and points
    lie between the two surfaces' depths."""
    for key in ("small", "steps"):
        lf, illum = field(1.0, key)
        res = relight(method, lf, camera(1.0), [light(1.0)], illum, filter=filt)
        assert finite(res.image, res.point, res.normal)
        z = res.point[res.mask][:, 2]
        assert np.all((z >= -0.5 - 1e-6) & (z <= 1e-6))  # float32 depths
        n = res.normal[res.mask]
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-9)


@pytest.mark.parametrize("thr", [1e-300, 1e-3, 1e300])
@pytest.mark.parametrize("after", [False, True])
def test_depth_threshold_and_after_lighting_extremes(thr, after):
    lf, illum = field(1.0, "steps")
    opts = RelightOptions(depth_threshold=thr, after_lighting=after, highlights_only=True)
    for method in ("A1.3", "A2.2"):
        res = relight(method, lf, camera(1.0), [light(1.0)], illum, filter="uvst",
                      options=opts)
        assert finite(res.image, res.point, res.normal)


@pytest.mark.parametrize("pts", [
    [[0, 0, 0]] * 4,                                       # coincident
    [[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3]],          # collinear
    [[0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 0]],          # diagonals parallel
    [[1e-310, 0, 0], [0, 1e-310, 0], [0, 0, 0], [1e-310, 1e-310, 0]],  # denormal
])
def test_degenerate_quads_fall_back_to_facing_the_viewer(pts):
    p = np.array(pts, float)[:, None, :]
    q = np.array([[0.0, 0.0, -1.0]])
    n, ok = diagonal_normals(p[0], p[1], p[2], p[3], q)
    assert not ok[0]
    np.testing.assert_array_equal(n, [[0.0, 0.0, 1.0]])


@settings(deadline=None, max_examples=80)
@given(scale=st.sampled_from([1e-60, 1e-6, 1.0, 1e6, 1e60]),
       normal=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.2, 1)),
       jitter=st.floats(0.0, 0.4))
def test_points_on_a_plane_give_its_normal(scale, normal, jitter):
    """Four points of a plane (a skewed quad) at any scale: the cross product
    of the diagonals is the plane normal (float64 reference), facing -q.
    (Sizes 1e-150 and 1e150 are bug relighting-1, fixed: see below.)"""
    nrm = np.asarray(normal) / np.linalg.norm(normal)
    a = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(nrm, a)
    c = np.array([0.3, -0.1, 0.2])
    p00, p01 = c, c + b
    p10, p11 = c + a + jitter * b, c + a + b
    q = -nrm[None] if nrm[2] > 0 else nrm[None]
    n, ok = diagonal_normals(*(scale * p[None] for p in (p00, p01, p10, p11)), q)
    assert ok[0]
    np.testing.assert_allclose(n[0], -q[0], atol=1e-9)


def test_intersection_kernel_with_only_empty_neighbours_is_background():
    lf, illum = field(1.0, "small")
    view = view_of(lf.twoplane, camera(1.0))
    wacc, delta, occ, ref, point, qn, t_uv = R.intersect(lf, view, "uvst")
    empty = ref < 0
    assert empty.any()
    assert np.all(delta[empty] == 0.0) and np.all(occ[empty] == 0.0)
    assert finite(wacc, delta, occ, point, qn, t_uv)


@pytest.mark.parametrize("method", ("A0",) + METHODS)
@pytest.mark.parametrize("filt", FILTERS)
def test_one_pixel_images(method, filt):
    lf, illum = field(1.0, "steps")
    res = relight(method, lf, camera(1.0, size=(1, 1)), [light(1.0)], illum, filter=filt)
    assert res.image.shape == (1, 1, 3) and finite(res.image)
    if method != "A0":
        assert res.mask[0, 0] and finite(res.point, res.normal)


@pytest.mark.parametrize("scale", [1e-150, 1e150])
def test_diagonal_normal_is_scale_free(scale):
    """Bug relighting-1 (fixed): squared lengths no longer under/overflow."""
    p = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0]], float) * scale
    n, ok = diagonal_normals(p[0:1], p[1:2], p[2:3], p[3:4], np.array([[0, 0, -1.0]]))
    assert ok[0]
    np.testing.assert_allclose(n, [[0, 0, 1.0]])


@pytest.mark.parametrize("thr", [-5.0, float("nan")])
def test_invalid_depth_threshold_is_rejected(thr):
    """Bug relighting-2 (fixed): a negative or NaN threshold used to disable
    the rejection silently."""
    from vizlf.errors import VizlfError

    lf, illum = field(1.0, "steps")
    with pytest.raises(VizlfError, match="depth_threshold"):
        relight("A2.2", lf, camera(1.0), [light(1.0)], illum, filter="uvst",
                options=RelightOptions(depth_threshold=thr))


def test_camera_looking_away_from_the_field_sees_nothing():
    """Bug lightfield-1 (fixed): from between the planes towards uv, the
    object is behind the camera: nothing inside, background only."""

    lf, illum = field(1.0)
    away = Camera.create((0, 0, 3), (0, 0, 6), (0, 1, 0), 30.0, (8, 8))
    assert not view_of(lf.twoplane, away).inside.any()
    res = relight("A2.2", lf, away, [light(1.0)], illum, filter="uvst")
    assert not res.mask.any()
    assert np.all(res.image == 0.0)


# Bug lightfield-3 (fixed): depth was stored as a float32 distance from the
# uv plane, about 0.06 units of resolution with the uv plane 1e6 away; it is
# now stored from each sample's st crossing and the exact uv->st length is
# added back in float64.
@pytest.mark.parametrize("uv_distance", [1e3, 1e6])
def test_far_uv_plane_keeps_intersections_exact(uv_distance):
    from vizlf.relighting import relight

    lf, illum = field(1.0, "plane", uv_distance=uv_distance)
    cam = camera(1.0)
    res = relight("A2.2", lf, cam, [light(1.0)], illum, filter="uvst")
    m = res.mask
    assert m.any()
    o, d, _ = cam.rays(1)
    t = -o[:, 2] / d[:, 2]
    exact = (o + t[:, None] * d).reshape(res.point.shape)
    assert np.abs(res.point[m] - exact[m]).max() <= 1e-5
    assert np.abs(res.normal[m] - [0.0, 0.0, 1.0]).max() <= 1e-4
