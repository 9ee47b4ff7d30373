"""A2.x normals fitted to the light field's multi-view point cloud
(``normal_fit = "cloud"``, :mod:`vizlf.lightfield.pointcloud`), against
analytic surfaces: a sphere, a 24-sided tube (the knot's cross-section),
two planes at different depths, and degenerate point sets."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import VizlfError
from vizlf.geometry.camera import Camera
from vizlf.geometry.mesh import Mesh, sphere
from vizlf.geometry.twoplane import TwoPlane
from vizlf.lightfield import pointcloud
from vizlf.lightfield.pointcloud import cloud_normals, fit_point_normals
from vizlf.lightfield.surface import approximated_normals, sample_normals_approx
from vizlf.relighting import Illumination, RelightOptions, relight

from tests._support import quad
from tests.test_reconstruction import AMBIENT, BG, CAPTURE, RED, build


def tube(radius=1.0, length=24.0, sides=24):
    """An open tube of ``sides`` facets around the x axis; its area-weighted
    vertex normals (what the reference shades with) are radial."""
    a = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    ring = np.stack([np.zeros(sides), radius * np.cos(a), radius * np.sin(a)], axis=1)
    v = np.concatenate([ring + [-length / 2, 0, 0], ring + [length / 2, 0, 0]])
    i = np.arange(sides)
    j = (i + 1) % sides
    f = np.concatenate([np.stack([i, sides + i, sides + j], 1), np.stack([i, sides + j, j], 1)])
    return Mesh(v, f.astype(np.int32), "tube")


def facing(bounds, st_res=(16, 16)):
    return TwoPlane.facing(np.asarray(bounds, float), (0, 0, 1), uv_distance=8, uv_scale=3.0,
                           uv_resolution=(4, 4), st_resolution=st_res)


def per_sample_errors(lf, exact):
    """Degrees between each fit's per-sample normals and ``exact(points)``
    over the samples whose surface faces their line (|cos| > 0.3, away from
    the silhouettes, where no fit is asked to be exact)."""
    hit = ~lf.empty()
    P = lf.hit_points()[hit]
    _, D = lf.centre_lines()
    N = exact(P)
    front = np.abs(np.einsum("ij,ij->i", N, D[hit])) > 0.3
    out = {}
    for fit in ("diagonal", "quadratic", "cloud"):
        n = sample_normals_approx(lf, None, fit)[hit].astype(float)
        cos = np.abs(np.einsum("ij,ij->i", n, N))
        out[fit] = float(np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))[front].mean())
    return out, front.sum()


def test_cloud_normals_match_a_spheres_and_a_tubes_normals():
    lf = build([sphere(radius=1.0, resolution=96)], [RED], facing([[-1, -1, -1], [1, 1, 1]]))
    err, n = per_sample_errors(lf, lambda p: p / np.linalg.norm(p, axis=1)[:, None])
    assert n > 1000
    # Measured 0.34 deg (quadratic 1.1, diagonal 1.8).
    assert err["cloud"] < 0.8 and err["cloud"] < 0.5 * err["quadratic"], err
    # The slab sees the middle of a long tube (never its inside), about six
    # st samples wide, as the knot's.
    lf = build([tube(radius=0.3)], [RED], facing([[-1.2, -1, -1], [1.2, 1, 1]], (24, 24)))

    def radial(p):
        r = p * [0, 1, 1]
        return r / np.linalg.norm(r, axis=1)[:, None]
    err, n = per_sample_errors(lf, radial)
    assert n > 1000
    # Measured 0.42 deg (quadratic 5.2: the curvature turns the tube's
    # normal by 35 deg between neighbouring samples).
    assert err["cloud"] < 1.0 and err["cloud"] < 0.25 * err["quadratic"], err
    _, D = lf.centre_lines()
    c = cloud_normals(lf)
    hit = ~lf.empty()
    assert (np.einsum("ij,ij->i", c[hit], D[hit]) < 0).all()  # toward the uv view
    assert np.isfinite(c).all() and not c[~hit].any()


@pytest.mark.parametrize("gap", [0.45, 1.5])
def test_no_cloud_normal_mixes_two_planes_at_different_depths(gap):
    # A square in front of a larger one, ``gap`` apart (2.4 and 8 sample
    # spacings of 0.19): near the step the neighbourhoods reach both; each
    # sample's normal must stay the planes' (0, 0, 1).  One view's quadratic
    # (no depth threshold) tilts there by over 80 deg.  Steps under about two
    # spacings are not resolved (docs/reliability.md: 0.3 tilts 96 samples).
    meshes = [quad(-3, 3, -3, 3, 0.0, "back"), quad(-1, 1, -1, 1, gap, "front")]
    tp = TwoPlane.facing(np.array([[-3, -3, 0], [3, 3, gap]]), (0, 0, 1), uv_distance=8,
                         uv_scale=3.0, uv_resolution=(4, 4), st_resolution=(32, 32))
    lf = build(meshes, [RED, RED], tp)

    def tilt(fit):
        n = sample_normals_approx(lf, None, fit)[~lf.empty()].astype(float)
        return np.degrees(np.arccos(np.clip(np.abs(n[:, 2]), 0, 1)))
    assert tilt("cloud").max() < 1.0, (gap, tilt("cloud").max())
    assert tilt("quadratic").max() > 45.0


def test_a2_cloud_normals_are_blended_like_stored_ones():
    m = [sphere(radius=1.0, resolution=96)]
    lf = build(m, [RED], facing(m[0].bounds, (12, 12)))
    il = Illumination((RED,), AMBIENT, CAPTURE, BG)
    cam = Camera.create((0.6, 0.5, 5.0), (0, 0, 0), size=(48, 48), view_angle=30)
    err = {}
    for fit in ("quadratic", "cloud"):
        opts = RelightOptions(reconstruction="depth", normal_fit=fit)
        res = relight("A2.2", lf, cam, list(CAPTURE), il, filter="uvst", options=opts)
        staged = relight("A2.2", lf, cam, list(CAPTURE), il, filter="uvst", options=opts,
                         staged=True)
        np.testing.assert_allclose(res.image, staged.image, atol=1e-9)
        p = res.point[res.mask]
        cos = np.einsum("ij,ij->i", res.normal[res.mask],
                        p / np.linalg.norm(p, axis=1)[:, None])
        err[fit] = float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())
    assert err["cloud"] < 0.6 * err["quadratic"], err
    after = relight("A2.2", lf, cam, list(CAPTURE), il, filter="uvst",
                    options=RelightOptions(reconstruction="depth", normal_fit="cloud",
                                           after_lighting=True))
    assert np.isfinite(after.image).all() and after.mask.sum() > 500


def test_cloud_is_not_a_per_pixel_fit():
    lf = build([quad(-1, 1, -1, 1, 0.0)], [RED], facing([[-1, -1, 0], [1, 1, 0]], (4, 4)))
    with pytest.raises(VizlfError, match=r"normal_fit: expected one of diagonal, plane, "
                                         r"quadratic, got 'cloud'"):
        approximated_normals(lf, np.zeros((1, 4)), "none", np.ones(1), np.ones(1),
                             np.zeros((1, 3)), np.array([[0, 0, -1.0]]), fit="cloud")


def _frame(normal):
    n = np.asarray(normal, float)
    n /= np.linalg.norm(n)
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    return n, a, np.cross(n, a)


unit = st.floats(-1, 1, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(normal=st.tuples(unit, unit, unit).filter(lambda v: np.linalg.norm(v) > 0.1),
       scale=st.sampled_from([1e-150, 1e-6, 1.0, 1e6, 1e150]),
       seed=st.integers(0, 2**31 - 1))
def test_fits_are_exact_on_planes_and_spheres_at_any_scale(normal, scale, seed):
    rng = np.random.default_rng(seed)
    n, a, b = _frame(normal)
    uv = rng.uniform(-1, 1, (200, 2))
    plane = scale * (uv[:, :1] * a + uv[:, 1:] * b)
    q = scale * 0.1 * (rng.uniform(-1, 1, (20, 1)) * a + rng.uniform(-1, 1, (20, 1)) * b)
    got = fit_point_normals(q, np.broadcast_to(-n, q.shape), plane)
    np.testing.assert_allclose(got, np.broadcast_to(n, got.shape), atol=1e-6)
    # A sphere of radius 5 (in units of the points' spread): the quadric's
    # gradient at the point, not the chord's plane.
    d = rng.normal(size=(4000, 3))
    d = d[d @ n > 0.9 * np.linalg.norm(d, axis=1)]
    pts = 5 * scale * d / np.linalg.norm(d, axis=1)[:, None]
    q = pts[:10]
    got = fit_point_normals(q, -q, pts)
    exact = q / np.linalg.norm(q, axis=1)[:, None]
    cos = np.einsum("ij,ij->i", got, exact)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.5


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(st.tuples(unit, unit, unit), max_size=6),
       scale=st.sampled_from([1e-300, 1e-150, 1.0, 1e150, 1e300]))
def test_degenerate_point_sets_give_zero_or_unit_normals(pts, scale):
    cloud = np.asarray(pts, float).reshape(-1, 3) * scale
    q = cloud[:3] if len(cloud) else np.zeros((1, 3))
    got = fit_point_normals(q, np.broadcast_to([0, 0, -1.0], q.shape), cloud)
    assert np.isfinite(got).all()
    norms = np.linalg.norm(got, axis=1)
    assert np.all((norms == 0) | (np.abs(norms - 1) < 1e-9))


def test_no_normal_from_too_few_coincident_or_collinear_points():
    d = np.array([[0, 0, -1.0]])
    assert not fit_point_normals(np.zeros((1, 3)), d, np.zeros((0, 3))).any()
    assert not fit_point_normals(np.zeros((1, 3)), d, np.zeros((1, 3))).any()
    assert not fit_point_normals(np.zeros((1, 3)), d, np.zeros((40, 3))).any()
    line = np.outer(np.linspace(-1, 1, 40), [1.0, 2.0, 3.0])
    assert not fit_point_normals(line[:2], np.broadcast_to(d, (2, 3)), line).any()
    # An isolated sample of a field: no neighbours but itself.
    lf = build([quad(-0.01, 0.01, -0.01, 0.01, 0.0)], [RED],
               facing([[-1, -1, 0], [1, 1, 0]], (32, 32)))
    c = cloud_normals(lf)
    assert np.isfinite(c).all()


def test_the_cloud_spans_the_uv_rectangle():
    assert pointcloud.cloud_views(24).tolist() == [0, 8, 15, 23]
    assert pointcloud.cloud_views(2).tolist() == [0, 1]
    assert pointcloud.cloud_views(1).tolist() == [0]
