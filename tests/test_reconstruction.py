"""Light-field reconstructions (thesis quadrilinear, focal plane, per-pixel
depth correction) on analytic scenes whose answers are known without the
implementation: planes at known depths, a sphere, a depth discontinuity."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import VizlfError
from vizlf.evaluation.metrics import delta_e_2000, silhouette_band
from vizlf.geometry.camera import Camera
from vizlf.geometry.mesh import Mesh, sphere
from vizlf.geometry.raycast import RayCaster
from vizlf.geometry.twoplane import Rectangle, TwoPlane
from vizlf.lightfield import (LightField, build_lightfield, neighbours, plan_lightfield,
                              reconstruction, view_of)
from vizlf.lightfield.resampling import (MAX_TAPS, _depth_mode, _keys_axis, ray_neighbours,
                                        render_samples)
from vizlf.lightfield.silhouette import silhouette_alpha
from vizlf.lightfield.surface import sample_normals_approx
from vizlf.evaluation.frames import compare_to_reference
from vizlf.relighting.methods import _rgba_for
from vizlf.relighting import (Illumination, RelightOptions,
                              reference_render, relight)
from vizlf.shading import Light, Material
from vizlf.vocabulary import NORMAL_FITS

from tests._support import quad

BG = np.array([0.05, 0.05, 0.1])
AMBIENT = np.array([0.02, 0.02, 0.02])
CAPTURE = (Light("point", np.array([0.9, 0.9, 0.9]), np.array([1.0, 2.0, 8.0]), np.zeros(3),
                 np.zeros(3), role="capture"),)
RED = Material(np.array([0.9, 0.2, 0.1]), ka=0.1, kd=0.8, ks=0.0)
TEAL = Material(np.array([0.1, 0.7, 0.6]), ka=0.1, kd=0.8, ks=0.0)


def slab(uv_res=(4, 4), st_res=(16, 16)):
    # uv 8 wide at z = 6, st 3 wide at z = 0.5 (5.5 apart).
    uv = Rectangle.create((0, 0, 6.0), (0, 0, 1), (0, 1, 0), 8.0, 8.0, uv_res)
    st = Rectangle.create((0, 0, 0.5), (0, 0, 1), (0, 1, 0), 3.0, 3.0, st_res)
    return TwoPlane(uv, st, "slab")


def checkerboard(z, n=6, size=20.0):
    """A plane at height z of n x n alternating red / teal tiles."""
    step = size / n
    meshes, mats = [], []
    for i in range(n):
        for j in range(n):
            x0, y0 = -size / 2 + i * step, -size / 2 + j * step
            meshes.append(quad(x0, x0 + step, y0, y0 + step, z, f"t{i}{j}"))
            mats.append(RED if (i + j) % 2 else TEAL)
    return meshes, mats


def build(meshes, mats, tp, methods=("A0", "A2.2"), hdr=False):
    p = plan_lightfield(tp, mats, CAPTURE, methods=list(methods), ambient=AMBIENT,
                        background=BG, hdr=hdr)
    return build_lightfield(p, meshes)


def group_points(lf, idx, w):
    """Per uv neighbour (the taps of one uv sample: 4 bilinear or 16 cubic
    st taps each), the weighted mean of its st samples' stored hit points:
    (n, 4, 3), and which groups carry weight."""
    P = lf.hit_points()
    per_uv = lf.shape[2] * lf.shape[3]
    uv = idx // per_uv
    n = len(idx)
    pts = np.zeros((n, 4, 3))
    used = np.zeros((n, 4), bool)
    for i in range(n):
        keys = list(dict.fromkeys(uv[i][w[i] != 0]))
        for a, key in enumerate(keys):
            sel = (uv[i] == key) & (w[i] != 0)
            s = w[i, sel].sum()
            used[i, a] = s > 0
            pts[i, a] = w[i, sel] @ P[idx[i, sel]] / (s if s > 0 else 1)
    return pts, used


def same_uv_group(lf, idx, flag):
    """(n, M) bool: the taps of a uv sample that has a flagged tap."""
    uv = idx // (lf.shape[2] * lf.shape[3])
    out = np.zeros(idx.shape, bool)
    for i, j in zip(*np.nonzero(flag)):
        out[i] |= uv[i] == uv[i, j]
    return out


@pytest.mark.parametrize("position", [(0.3, -0.2, 9.0), (1.5, 1.0, 3.0), (-0.7, 0.4, 1.2)])
def test_a_plane_at_constant_depth_is_seen_at_one_point(position):
    # Plane at z = -2: 8 from uv, 2.5 beyond st.  With the focal plane on it
    # (or the depth estimated), every uv neighbour's st samples interpolate
    # exactly the point the pixel ray hits (bilinear interpolation of an
    # affine map is exact); quadrilinear blends points up to about a uv-cell
    # footprint apart (2 * 2.5 / 5.5 = 0.9).  Cameras outside the slab and
    # between its planes.
    meshes, mats = checkerboard(-2.0)
    tp = slab()
    lf = build(meshes, mats, tp)
    cam = Camera.create(position, (0, 0, -2), size=(48, 48), view_angle=25)
    view = view_of(tp, cam)
    assert len(view.sel) > 500
    o, q = cam.position, view.direction
    hit = o + ((-2.0 - o[2]) / q[:, 2])[:, None] * q  # the exact point of each ray
    spread = {}
    for name, focal in (("thesis", None), ("focal", 8.0), ("depth", None)):
        rc = reconstruction(lf, name, focal)
        idx, w, stc = neighbours(view.coords, lf.shape, "uvst", rc, o, q, with_st=True)
        inner = np.all((stc >= 0.5) & (stc <= np.array(tp.st.resolution) - 0.5),
                       axis=(1, 2))  # st bilinear unclamped
        pts, used = group_points(lf, idx, w)
        err = np.linalg.norm(pts - hit[:, None], axis=2)[inner][used[inner]]
        spread[name] = err.max()
    assert spread["focal"] < 1e-5 and spread["depth"] < 1e-5, spread
    assert spread["thesis"] > 0.3, spread



def test_parallel_planes_take_one_crossing_for_all_uv_corners():
    # Parallel planes: the four uv corners' st points come from one plane
    # crossing (Recon.uv_st); the per-corner crossing, forced by NaN steps,
    # gives the same samples and weights to rounding.
    meshes, mats = checkerboard(-2.0)
    tp = slab()
    lf = build(meshes, mats, tp)
    cam = Camera.create((1.0, 0.5, 9.0), (0, 0, -2), size=(40, 40), view_angle=25)
    view = view_of(tp, cam)
    for name, focal in (("focal", 8.0), ("depth", None)):
        rc = reconstruction(lf, name, focal)
        np.testing.assert_allclose(rc.uv_st, 2.0 * np.eye(2) * 16 / 3.0)  # uv step 2, 16/3 per unit
        slow = rc._replace(uv_st=np.full((2, 2), np.nan))
        a = neighbours(view.coords, lf.shape, "uvst", rc, cam.position, view.direction,
                       with_st=True)
        b = neighbours(view.coords, lf.shape, "uvst", slow, cam.position, view.direction,
                       with_st=True)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_allclose(a[1], b[1], atol=1e-12)
        np.testing.assert_allclose(a[2], b[2], atol=1e-12)
    tilted = TwoPlane(tp.uv, Rectangle.create((0, 0, 0.5), (0, 0.2, 1), (0, 1, 0), 3.0, 3.0,
                                              (16, 16)), "tilted")
    assert np.isnan(reconstruction(build(meshes, mats, tilted), "focal", 8.0).uv_st).all()

def test_focal_and_depth_colours_beat_quadrilinear_on_a_textured_plane():
    meshes, mats = checkerboard(-2.0)
    tp = slab()
    lf = build(meshes, mats, tp)
    il = Illumination(tuple(mats), AMBIENT, CAPTURE, BG)
    caster = RayCaster(meshes)
    cam = Camera.create((0.3, -0.2, 9.0), (0, 0, -2), size=(64, 64), view_angle=20)
    ref = reference_render(caster, cam, il, list(CAPTURE))
    err = {}
    for name in ("thesis", "focal", "depth"):
        res = relight("A0", lf, cam, filter="uvst",
                      options=RelightOptions(reconstruction=name, focal_depth=8.0))
        err[name] = compare_to_reference(res, ref, 20.0)["deltaE_mean"]
    assert err["focal"] < 0.5 * err["thesis"] and err["depth"] < 0.5 * err["thesis"], err


def test_occluded_neighbours_are_rejected_at_a_depth_discontinuity():
    # A near half-plane (x < 0 at z = -1) over a far plane (z = -3), seen from
    # the left.  Rays that hit the far plane right of the edge have uv
    # neighbours further left whose lines through the far point cross the
    # near half-plane first (up to 2 * 2 / 9 = 0.44 beside the ray at z = -1,
    # uv samples being 2 apart): the focal
    # reconstruction reads those near samples, the depth one rejects them.
    # Rays passing within one st footprint of the edge (0.25 at z = -1)
    # cannot be told apart by the samples and are left out.
    near = quad(-20, 0, -20, 20, -1.0, "near")
    far = quad(-20, 20, -20, 20, -3.0, "far")
    tp = slab()
    lf = build([near, far], [RED, TEAL], tp)
    cam = Camera.create((-2.5, 0.0, 9.0), (0.6, 0, -3), size=(64, 64), view_angle=14)
    view = view_of(tp, cam)
    o, q = cam.position, view.direction
    hits = RayCaster([near, far]).cast(np.broadcast_to(o, q.shape), q)
    x_edge = o[0] + ((-1.0 - o[2]) / q[:, 2]) * q[:, 0]  # where the ray passes z = -1
    judged = (hits.object_id == 1) & (x_edge > 3 / 16 * 7 / 5.5)
    assert judged.sum() > 200
    z = lf.plane_distance()
    z_near, z_far = -7.0, -9.0  # distances from uv (z = 6) along its normal
    read_near = {}
    for name, kernel in (("focal", "bilinear"), ("depth", "bilinear"), ("depth", "cubic")):
        idx, w = neighbours(view.coords, lf.shape, "uvst",
                            reconstruction(lf, name, 8.5, kernel), o, q)
        assert np.isfinite(w).all()
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-9)
        kept = (w != 0) & ~lf.empty()[idx]  # (Keys's taps have negative lobes)
        read_near[name, kernel] = int(((kept & (np.abs(z[idx] - z_near) < 0.1)).any(axis=1)
                               & judged).sum())
        if name == "depth":  # what is kept is the far plane
            assert np.all(np.abs(z[idx] - z_far)[kept & judged[:, None]] < 0.1)
        if kernel == "cubic":
            # Anywhere in the image, a cubic stencil (a uv sample with a
            # negative weight) reads one plane and no background.
            cubic = same_uv_group(lf, idx, w < 0) & (w != 0)
            assert cubic.any()
            assert not (cubic & lf.empty()[idx]).any()
            on_far = np.abs(z[idx] - z_far) < 0.1
            for i in np.flatnonzero(cubic.any(axis=1)):
                assert on_far[i][cubic[i]].all() or not on_far[i][cubic[i]].any()
    assert read_near["focal", "bilinear"] > 20, read_near
    assert read_near["depth", "bilinear"] == read_near["depth", "cubic"] == 0, read_near


@pytest.mark.parametrize("degrees", [30, 60, 75])
def test_an_occlusion_edge_is_a_line_not_a_staircase_of_st_samples(degrees):
    # A near half-plane at z = -1 whose edge is a line at an angle to the st
    # axes, over a far plane at z = -3, seen from above.  A pixel is drawn
    # on the near plane where most of its kept weight is; against Embree's
    # hits, the misdrawn pixels per pixel of edge length are the edge's mean
    # offset.  An estimate decided by each uv neighbour's nearest st sample
    # puts the edge half-way between st samples, a staircase of st
    # footprints (9.3 px here) whose mean offset is about a quarter of one
    # (measured 2.2-2.7 px); the full filter's weights draw a line (0.75-0.85).
    a = math.radians(degrees)
    turn = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    half = quad(-20, 0, -20, 20, -1.0)
    near = Mesh(half.vertices @ turn.T, half.faces, "near")
    far = quad(-20, 20, -20, 20, -3.0, "far")
    tp = slab()
    lf = build([near, far], [RED, TEAL], tp)
    size = 96
    cam = Camera.create((0.1, 0.05, 9.0), (0.1, 0.05, -3), size=(size, size), view_angle=14)
    view = view_of(tp, cam)
    assert len(view.sel) == size * size  # the whole image sees the field
    o, q = cam.position, view.direction
    truth = RayCaster([near, far]).cast(np.broadcast_to(o, q.shape), q).object_id == 0
    idx, w = neighbours(view.coords, lf.shape, "uvst", reconstruction(lf, "depth"), o, q)
    on_near = (w * (np.abs(lf.plane_distance()[idx] + 7.0) < 0.1)).sum(axis=1) > 0.5
    truth, on_near = truth.reshape(size, size), on_near.reshape(size, size)
    crossed = [sum(0 < r.sum() < size for r in m) for m in (truth, truth.T)]
    length = math.hypot(*crossed)  # the edge is a straight line across the image
    footprint = 3 / 16 * 7 / 5.5 / (2 * 10 * math.tan(math.radians(7)) / size)  # px
    offset = (on_near != truth).sum() / length
    assert length > size and offset < 0.15 * footprint, (offset, footprint)


def sphere_interior_error(res_scale, name):
    m = [sphere(radius=1.0, resolution=64)]
    tp = TwoPlane.facing(m[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                         uv_resolution=(4 * res_scale, 4 * res_scale),
                         st_resolution=(12 * res_scale, 12 * res_scale))
    mat = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.0)
    # float16 radiance: 8-bit storage would put a floor (about 0.1 dE) under
    # both errors and flatten the slopes.
    lf = build(m, [mat], tp, methods=("A0",) if name == "thesis" else ("A0", "A2.2"),
               hdr=True)
    il = Illumination((mat,), AMBIENT, CAPTURE, BG)
    cam = Camera.create((0.6, 0.5, 5.0), (0, 0, 0), size=(72, 72), view_angle=30)
    ref = reference_render(RayCaster(m), cam, il, list(CAPTURE))
    res = relight("A0", lf, cam, filter="uvst", options=RelightOptions(
        reconstruction=name.split(",")[0], st_kernel="cubic" if "cubic" in name else "bilinear"))
    _, interior = silhouette_band(ref.mask, 3)
    return delta_e_2000(res.image, ref.image, interior).mean


def test_depth_correction_converges_at_second_order_and_keys_lowers_it(capsys):
    # The sample spacing h halves twice (uv and st together).  Quadrilinear
    # interpolation's interior error has two O(h^2) terms: the st bilinear
    # interpolation of the surface's radiance and the uv interpolation
    # between views that see different points (disparity).  Depth
    # correction removes the second (this sphere is diffuse: every view of a
    # point has its radiance); with bilinear st taps it keeps the first, so
    # both converge at the order of bilinear interpolation, 2, and depth's
    # error is a constant factor lower.  Keys's cubic st taps
    # (``st_kernel = "cubic"``) remove most of the first: at h and h/2 the error is 4.6x and 5.7x
    # lower than bilinear's, the first halving's order is higher (2.27
    # against 1.97); at h/4 it flattens at about 0.01 dE, a floor of
    # something else (not identified; float16 radiance steps are 5e-4
    # relative).  Measured at 8d8d919 + the cubic taps: thesis 0.552 /
    # 0.112 / 0.0286, depth bilinear 0.368 / 0.094 / 0.0243, depth cubic
    # 0.0798 / 0.0165 / 0.0105; per halving 2.30, 1.97 (thesis), 1.97, 1.95
    # (bilinear), 2.27, 0.65 (cubic).
    names = ("thesis", "depth", "depth, cubic st")
    errs = {name: [sphere_interior_error(k, name) for k in (1, 2, 4)]
            for name in names}
    order = {name: [math.log2(e[i] / e[i + 1]) for i in range(2)] for name, e in errs.items()}
    with capsys.disabled():
        print(f"\ninterior dE by h, h/2, h/4: {errs}; order per halving {order}")
    for name in ("thesis", "depth"):
        assert all(o > 1.8 for o in order[name]), (name, order)
    assert abs(order["depth"][1] - order["thesis"][1]) < 0.1, order
    assert all(d < 0.9 * t for d, t in zip(errs["depth"], errs["thesis"])), errs
    assert order["depth, cubic st"][0] > order["depth"][0] + 0.15, order
    assert all(c < 0.5 * d for c, d in zip(errs["depth, cubic st"], errs["depth"])), errs


def test_silhouette_coverage_puts_a_spheres_edge_where_the_lines_graze_it():
    # Lines from a uv sample's centre through random st points near the
    # sphere's outline: whether one meets the unit sphere is known exactly
    # (its distance to the centre).  Bilinear interpolation of the
    # silhouette coverage at >= 1/2 must say so far more often than that of
    # the 0/1 coverage, which puts every edge half-way between samples.
    m = [sphere(radius=1.0, resolution=128)]
    tp = TwoPlane.facing(m[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                         uv_resolution=(3, 3), st_resolution=(24, 24))
    lf = build(m, [RED], tp, methods=("A0", "A2.2"))
    sil = silhouette_alpha(lf)  # the stored channel's
    # The render-time estimate (a field without the channel).
    bare = LightField(lf.twoplane, {c: v for c, v in lf.channels.items() if c != "silhouette"},
                      lf.params)
    estimate = silhouette_alpha(bare)
    for alpha in (sil, estimate):
        assert np.array_equal(alpha >= 0.5, ~lf.empty())  # every sample keeps its class
    rng = np.random.default_rng(5)
    n = 40000
    c = np.column_stack([rng.integers(0, 3, (n, 2)) + 0.5, rng.uniform(0.5, 23.5, (n, 2))])
    o, d = tp.coords_to_lines(c)
    dist = np.linalg.norm(np.cross(o, d), axis=1) / np.linalg.norm(d, axis=1)
    near = np.abs(dist - 1.0) < 0.1  # within about one st footprint of the outline
    hit = dist[near] < 1.0
    idx, w = neighbours(c[near], lf.shape, "st")
    wrong = {}
    for name, alpha in (("stored", sil), ("estimate", estimate), ("0/1", lf.alpha())):
        wrong[name] = float(np.mean(((w * alpha[idx]).sum(axis=1) >= 0.5) != hit))
    assert near.sum() > 3000
    # Measured: stored 0.8 %, estimate 2.9 %, 0/1 7.7 % misclassified.
    assert wrong["estimate"] < 0.5 * wrong["0/1"], wrong
    assert wrong["stored"] < 0.5 * wrong["estimate"], wrong


def test_quadratic_normals_follow_a_spheres_curvature():
    # A2.2's approximated normals against the unit sphere's exact ones (the
    # hit point itself), away from the silhouette: the chords of the
    # diagonals and the least-squares plane give the normal half-way
    # between samples; the quadratic's derivative at the point follows the
    # surface.  On a plane every fit is exact.
    m = [sphere(radius=1.0, resolution=128)]
    tp = TwoPlane.facing(m[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                         uv_resolution=(4, 4), st_resolution=(12, 12))
    mat = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.0)
    lf = build(m, [mat], tp)
    il = Illumination((mat,), AMBIENT, CAPTURE, BG)
    cam = Camera.create((0.6, 0.5, 5.0), (0, 0, 0), size=(64, 64), view_angle=30)
    ref = reference_render(RayCaster(m), cam, il, list(CAPTURE))
    _, interior = silhouette_band(ref.mask, 4)
    err = {}
    for fit in NORMAL_FITS:
        res = relight("A2.2", lf, cam, list(CAPTURE), il, filter="uvst",
                      options=RelightOptions(reconstruction="depth", normal_fit=fit))
        sel = interior & res.mask
        p = res.point[sel]
        cos = np.einsum("ij,ij->i", res.normal[sel], p / np.linalg.norm(p, axis=1)[:, None])
        err[fit] = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean())
    assert err["quadratic"] < 0.5 * min(err["diagonal"], err["plane"]), err
    # Per sample (interpolation after lighting), at the samples' centres.
    P = lf.hit_points()[~lf.empty()]
    per_sample = {}
    for fit in NORMAL_FITS:
        n = sample_normals_approx(lf, None, fit)[~lf.empty()].astype(float)
        cos = np.abs(np.einsum("ij,ij->i", n, P / np.linalg.norm(P, axis=1)[:, None]))
        per_sample[fit] = float(np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))).mean())
    assert per_sample["quadratic"] < per_sample["plane"] < per_sample["diagonal"], per_sample
    meshes, mats = checkerboard(-2.0)
    flat = build(meshes, mats, slab())
    il = Illumination(tuple(mats), AMBIENT, CAPTURE, BG)
    cam = Camera.create((0.3, -0.2, 9.0), (0, 0, -2), size=(32, 32), view_angle=20)
    res = relight("A2.2", flat, cam, list(CAPTURE), il, filter="uvst",
                  options=RelightOptions(reconstruction="depth", normal_fit="quadratic"))
    np.testing.assert_allclose(res.normal[res.mask], np.broadcast_to([0, 0, 1.0], (
        int(res.mask.sum()), 3)), atol=1e-5)


def test_reconstruction_arguments_are_checked():
    meshes, mats = checkerboard(-2.0, n=2)
    tp = slab((2, 2), (4, 4))
    radiance_only = build(meshes, mats, tp, methods=("A0",))
    with pytest.raises(VizlfError, match=r"reconstruction: expected one of thesis, focal, "
                                         r"depth, got 'sharp'"):
        reconstruction(radiance_only, "sharp")
    with pytest.raises(VizlfError, match=r"reconstruction 'focal': needs a focal depth or a "
                                         r"light field with a depth channel"):
        reconstruction(radiance_only, "focal")
    with pytest.raises(VizlfError, match=r"reconstruction 'depth': the light field has no "
                                         r"depth channel"):
        reconstruction(radiance_only, "depth", 8.0)
    with pytest.raises(VizlfError, match=r"focal_depth: expected a finite number, got nan"):
        reconstruction(radiance_only, "focal", float("nan"))
    rc = reconstruction(radiance_only, "focal", 8.0)
    with pytest.raises(VizlfError, match=r"origin, directions: the focal and depth "
                                         r"reconstructions need the rays"):
        neighbours(np.ones((3, 4)), tp.shape, "uvst", rc)
    with pytest.raises(VizlfError, match=r"normal_fit: expected one of diagonal, plane, "
                                         r"quadratic, cloud, got 'cubic'"):
        RelightOptions(normal_fit="cubic")
    with pytest.raises(VizlfError, match=r"reconstruction: expected one of thesis, focal, "
                                         r"depth, got 'x'"):
        RelightOptions(reconstruction="x")
    with pytest.raises(VizlfError, match=r"st_kernel: expected one of bilinear, cubic, "
                                         r"got 'lanczos'"):
        reconstruction(radiance_only, "focal", 8.0, "lanczos")
    with pytest.raises(VizlfError, match=r"st_kernel: expected one of bilinear, cubic, "
                                         r"got 'lanczos'"):
        RelightOptions(st_kernel="lanczos")
    # Only the depth reconstruction has cubic taps.
    assert not reconstruction(radiance_only, "focal", 8.0, "cubic").cubic


def exact_channel_image(caster, cam, mats, channel, bounds):
    """The uint8 image :func:`channel_image` approximates, from one Embree
    ray per pixel: the exact kd, hit point, normal or camera distance, shown
    with the same encoding."""
    from vizlf.shading import encode_srgb8

    o, d, (rows, cols) = cam.rays(1)
    hits = caster.cast(o, d)
    h = hits.hit
    if channel == "kd":
        tab = np.array([m.kd * np.asarray(m.color, float) for m in mats])
        rgb = np.where(h[:, None], tab[np.maximum(hits.object_id, 0)], BG)
        return encode_srgb8(rgb).reshape(rows, cols, 3)
    if channel == "depth":
        # the bounds' distances from the camera: nearest face, farthest corner
        p = cam.position
        t = np.linalg.norm(hits.point - p, axis=1)
        lo = np.linalg.norm(p - np.clip(p, *bounds))
        hi = np.linalg.norm(np.maximum(np.abs(p - bounds[0]), np.abs(p - bounds[1])))
        g = 0.15 + 0.85 * (hi - t) / (hi - lo)
    elif channel.startswith("normal_"):
        g = 0.5 * (hits.shading_normal[:, "xyz".index(channel[-1])] + 1.0)
    else:
        axis = "xyz".index(channel[-1])
        g = (hits.point[:, axis] - bounds[0][axis]) / (bounds[1][axis] - bounds[0][axis])
    g = np.where(h, np.clip(g, 0.0, 1.0), 0.0)
    return np.repeat(np.round(255 * g).astype(np.uint8).reshape(rows, cols, 1), 3, axis=2)


@pytest.mark.parametrize("channel", ["radiance", "kd", "depth", "point_z", "normal_z"])
def test_channel_images_use_the_reconstruction(channel):
    # The textured plane for the colours (its depth is constant, so the
    # thesis's intersections are exact there), the sphere for depth, points
    # and normals; every image is compared with the one Embree's hits give
    # over the pixels the exact image shows the object at.
    from vizlf.lightfield import channel_image
    from vizlf.shading import encode_srgb8

    if channel in ("radiance", "kd"):
        meshes, mats = checkerboard(-2.0)
        tp = slab()
        cam = Camera.create((0.3, -0.2, 9.0), (0, 0, -2), size=(64, 64), view_angle=20)
    else:
        meshes = [sphere(radius=1.0, resolution=64)]
        mats = [Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.0)]
        tp = TwoPlane.facing(meshes[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                             uv_resolution=(4, 4), st_resolution=(12, 12))
        cam = Camera.create((0.6, 0.5, 5.0), (0, 0, 0), size=(72, 72), view_angle=30)
    lf = build(meshes, mats, tp, methods=("A0", "A1.2"))
    caster = RayCaster(meshes)
    bounds = (np.full(3, -1.0), np.full(3, 1.0))
    if channel == "radiance":
        il = Illumination(tuple(mats), AMBIENT, CAPTURE, BG)
        exact = encode_srgb8(reference_render(caster, cam, il, list(CAPTURE)).image)
    else:
        exact = exact_channel_image(caster, cam, mats, channel, bounds)
    obj = caster.cast(*cam.rays(1)[:2]).hit.reshape(exact.shape[:2])
    view = view_of(tp, cam)
    images = {name: channel_image(lf, view, channel, "uvst", bounds,
                                  reconstruction(lf, name, 8.0 if tp.name == "slab" else None))
              for name in ("thesis", "focal", "depth")}
    if tp.name != "slab":
        # The surface estimates are compared where every image shows the
        # object (black elsewhere): the silhouettes differ by a few pixels.
        obj &= np.all([img[..., 0] > 0 for img in images.values()], axis=0)
    err = {name: float(np.abs(img.astype(float) - exact)[obj].mean())
           for name, img in images.items()}
    assert not np.array_equal(images["focal"], images["thesis"])
    assert not np.array_equal(images["depth"], images["thesis"])
    assert err["depth"] < err["thesis"], err
    if channel in ("radiance", "kd"):  # the focal plane is on the surface
        assert err["focal"] < err["thesis"], err


def test_box_distance_range_by_hand():
    from vizlf.lightfield.display import box_distance_range

    box = (np.full(3, -1.0), np.full(3, 1.0))
    assert box_distance_range((0, 0, 5.0), box) == pytest.approx((4.0, math.sqrt(38.0)))
    assert box_distance_range((0, 0, 0.0), box) == pytest.approx((0.0, math.sqrt(3.0)))
    assert box_distance_range((3.0, 3.0, 0.5), box) == pytest.approx(
        (math.sqrt(8.0), math.sqrt(16 + 16 + 1.5**2)))


def test_keys_kernel_reproduces_a_quadratic_on_a_plane_where_bilinear_is_off_by_h2f2_over_8(
        capsys):
    # A plane at constant depth (z = -2) whose per-sample values are a
    # quadratic of the hit point, f = (x - 0.3)^2 + (y + 0.1)^2 / 2.  Every
    # uv neighbour's st samples see that plane through an affine map, so
    # Keys's cubic convolution (which reproduces quadratics, also with its
    # boundary condition) gives f at the ray's point; bilinear
    # interpolation adds, per uv neighbour at fractions (fs, ft) of its st
    # cell, fs (1 - fs) k^2 + ft (1 - ft) k^2 / 2 with k the st spacing on
    # the plane (3/16 * 8 / 5.5): h^2 f''/8 per axis at a cell's centre.
    meshes, mats = checkerboard(-2.0, size=40.0)
    tp = slab()
    lf = build(meshes, mats, tp)
    assert not lf.empty().any()
    P = lf.hit_points()
    f = lambda p: (p[..., 0] - 0.3) ** 2 + 0.5 * (p[..., 1] + 0.1) ** 2  # noqa: E731
    cam = Camera.create((0.3, -0.2, 9.0), (0, 0, -2), size=(48, 48), view_angle=25)
    view = view_of(tp, cam)
    o, q = cam.position, view.direction
    exact = f(o + ((-2.0 - o[2]) / q[:, 2])[:, None] * q)
    k = 3 / 16 * 8 / 5.5
    err = {}
    for name in ("cubic", "bilinear"):
        r = reconstruction(lf, "depth", st_kernel=name)
        idx, w, stc = neighbours(view.coords, lf.shape, "uvst", r, o, q, with_st=True)
        inner = np.all((stc >= 0.5) & (stc <= 15.5), axis=(1, 2))
        err[name] = (np.einsum("nk,nk->n", w, f(P[idx])) - exact)[inner]
    assert inner.sum() > 1000
    # The bilinear error predicted from the st fractions and uv weights.
    fr = stc - 0.5 - np.floor(stc - 0.5)
    per_uv = fr[..., 0] * (1 - fr[..., 0]) * k ** 2 + fr[..., 1] * (1 - fr[..., 1]) * k ** 2 / 2
    c = view.coords
    fu, fv = [x - 0.5 - np.floor(x - 0.5) for x in (c[:, 0], c[:, 1])]
    wuv = np.stack([(1 - fu) * (1 - fv), (1 - fu) * fv, fu * (1 - fv), fu * fv], axis=1)
    predicted = np.einsum("na,na->n", wuv, per_uv)[inner]
    with capsys.disabled():
        print(f"\nquadratic on a plane: cubic max |err| {np.abs(err['cubic']).max():.2e}, "
              f"bilinear {np.abs(err['bilinear']).max():.4f} (h^2 f''/8 sum "
              f"{3 * k ** 2 / 8:.4f})")
    assert np.abs(err["cubic"]).max() < 1e-5
    np.testing.assert_allclose(err["bilinear"], predicted, atol=1e-5)
    assert np.abs(err["bilinear"]).max() > 0.5 * 3 * k ** 2 / 8


@settings(max_examples=60, deadline=None)
@given(f=st.floats(0.0, 1.0, exclude_max=True), lo=st.booleans(), hi=st.booleans(),
       coef=st.tuples(*[st.floats(-1e3, 1e3)] * 3))
def test_keys_weights_sum_to_one_and_reproduce_quadratics(f, lo, hi, coef):
    w = np.array(_keys_axis(f, lo, hi))
    assert np.isfinite(w).all() and abs(w.sum() - 1.0) < 1e-12
    assert (w[0] == 0 or lo) and (w[3] == 0 or hi)
    a, b, c = coef if (lo or hi) else (coef[0], coef[1], 0.0)  # linear without both
    x = np.arange(-1.0, 3.0)
    assert abs(w @ (a + b * x + c * x * x) - (a + b * f + c * f * f)) \
        <= 1e-9 * (1 + abs(a) + abs(b) + abs(c))


@pytest.fixture(scope="module")
def two_depth_plane():
    meshes, mats = checkerboard(-2.0, size=40.0)
    tp = slab()
    return build(meshes, mats, tp), tp


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), empty=st.floats(0.0, 0.9), far=st.floats(0.0, 0.9),
       pos=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(7.0, 12.0)))
def test_depth_weights_are_finite_sum_to_one_and_cubic_taps_see_one_surface(
        two_depth_plane, seed, empty, far, pos):
    # Arbitrary masks of empty samples and of samples on a second surface
    # (2 units further), arbitrary rays: the weights are finite and sum to 1,
    # and a cubic stencil (a uv sample with a negative weight) reads only
    # samples on the surface its pixel's estimate is on.
    lf, tp = two_depth_plane
    rng = np.random.default_rng(seed)
    rc = reconstruction(lf, "depth", st_kernel="cubic")
    z = rc.z.copy()
    z[rng.random(len(z)) < far] -= 2.0
    z[rng.random(len(z)) < empty] = np.nan
    rc = rc._replace(z=z, near=np.ones(len(z), bool))
    cam = Camera.create(pos, (0, 0, -2), size=(12, 12), view_angle=30)
    view = view_of(tp, cam)
    if not len(view.sel):
        return
    idx, w = neighbours(view.coords, lf.shape, "uvst", rc, cam.position, view.direction)
    assert np.isfinite(w).all()
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-9)
    cubic = same_uv_group(lf, idx, w < 0)
    for i in np.flatnonzero(cubic.any(axis=1)):
        zs = z[idx[i][cubic[i] & (w[i] != 0)]]
        assert np.isfinite(zs).all() and np.ptp(zs) < 1e-3, zs


def test_reach_drops_only_rays_whose_filter_reads_no_surface(two_depth_plane):
    # With ``reach`` the depth search gives a ray with no surface in reach no
    # neighbours (M = 0): its full filter (without ``reach``) must read only
    # empty samples, and every other ray gets exactly the neighbours it gets
    # without it.  Random masks of empty samples (``near`` recomputed from
    # its definition: the sample or one of its 3x3 st neighbours is on a
    # surface) and random cameras.
    lf, tp = two_depth_plane
    ns, nt = lf.shape[2:]
    rng = np.random.default_rng(7)
    dropped = kept = 0
    for empty in (0.5, 0.9, 0.97, 0.99):
        rc = reconstruction(lf, "depth")
        z = rc.z.copy()
        z[rng.random(len(z)) < empty] = np.nan
        full = np.pad(~np.isnan(z).reshape(lf.shape), ((0, 0), (0, 0), (1, 1), (1, 1)))
        near = np.zeros(lf.shape, bool)
        for a in range(3):
            for b in range(3):
                near |= full[:, :, a:a + ns, b:b + nt]
        rc = rc._replace(z=z, near=near.reshape(-1))
        cam = Camera.create((rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(7, 11)),
                            (0, 0, -2), size=(10, 10), view_angle=30)
        view = view_of(tp, cam)
        for c, q in zip(view.coords, view.direction):
            got = []
            for reach in (True, False):
                idx = np.zeros(MAX_TAPS, np.int64)
                w = np.zeros(MAX_TAPS)
                M = ray_neighbours(rc, c, cam.position, q, *lf.shape, True, True, idx, w,
                                   np.zeros((4, 2)), reach)
                got.append((M, idx[:M], w[:M]))
            (m1, i1, w1), (m2, i2, w2) = got
            if m1 == 0:
                dropped += 1
                assert m2 > 0 and np.isnan(z[i2]).all()
            else:
                kept += 1
                assert m1 == m2 and (i1 == i2).all() and (w1 == w2).all()
    assert dropped > 20 and kept > 20, (dropped, kept)


def test_the_per_ray_kernels_are_saved_to_numbas_cache(two_depth_plane):
    # A kernel that reads a dynamic global (numba.get_thread_id or
    # get_num_threads inside it: ctypes pointers) cannot be cached, and every
    # process compiles it again (minutes each for the fused relight kernel).
    # After one use of each path, every per-ray kernel has its index in the
    # cache folder.
    import os

    from vizlf.lightfield import resample_channel
    from vizlf.lightfield.resampling import _image_kernel, _neighbours_kernel, _resample_kernel
    from vizlf.relighting.methods import _relight_image_kernel

    lf, tp = two_depth_plane
    mats = checkerboard(-2.0, size=40.0)[1]
    il = Illumination(tuple(mats), AMBIENT, CAPTURE, BG)
    cam = Camera.create((0.3, -0.2, 9.0), (0, 0, -2), size=(8, 8), view_angle=30)
    opts = RelightOptions(reconstruction="depth")
    relight("A0", lf, cam, filter="uvst", options=opts)
    relight("A2.2", lf, cam, list(CAPTURE), il, filter="uvst", options=opts)
    relight("A2.2", lf, view_of(tp, cam), list(CAPTURE), il, filter="uvst", options=opts)
    relight("A2.2", lf, cam, list(CAPTURE), il, filter="uvst", options=opts, staged=True)
    resample_channel(lf, view_of(tp, cam), "radiance", "uvst", reconstruction(lf, "depth"))
    for kernel in (_image_kernel, _neighbours_kernel, _resample_kernel, _relight_image_kernel):
        assert os.path.exists(kernel._cache._cache_file._index_path), kernel.__name__


def _depth_mode_by_definition(z, w, reject, st_step, slab):
    # _depth_mode's docstring, literally: every non-empty neighbour with a
    # positive weight is a candidate, supported by the weights within the
    # rejection tolerance of it; the best supported, the nearest on a tie.
    best, zbest = -1.0, math.nan
    for zj, wj in zip(z, w):
        if not wj > 0 or math.isnan(zj):
            continue
        tol = reject * st_step * max(abs(zj) / slab, 1.0)
        sup = sum(wk for zk, wk in zip(z, w) if wk > 0 and abs(zk - zj) <= tol)
        acc = sum(wk * zk for zk, wk in zip(z, w) if wk > 0 and abs(zk - zj) <= tol)
        if sup > best * (1 + 1e-12) or (sup >= best * (1 - 1e-12) and abs(acc / sup) < abs(zbest)):
            best, zbest = sup, acc / sup
    return zbest


@settings(max_examples=300, deadline=None)
@given(M=st.integers(1, MAX_TAPS), seed=st.integers(0, 2 ** 31 - 1),
       spread=st.sampled_from([0.0, 0.1, 0.45, 0.55, 1.0, 3.0]),
       gap=st.sampled_from([0.0, 0.5, 2.0, 40.0]), empty=st.floats(0.0, 1.0),
       zero=st.floats(0.0, 0.5))
def test_the_depth_mode_is_its_definition(two_depth_plane, M, seed, spread, gap, empty, zero):
    # One surface (depths spread by a fraction of the tolerance: the one-pass
    # fast path, and past its bound) or two (a gap of some tolerances), with
    # empty and zero-weight neighbours: the mode's value is its definition's.
    lf, _ = two_depth_plane
    rc = reconstruction(lf, "depth")
    tol = rc.reject * rc.st_step
    rng = np.random.default_rng(seed)
    z = (-2.0 + spread * tol * rng.random(M) + gap * tol * (rng.random(M) < 0.4)
         ).astype(np.float32)
    z[rng.random(M) < empty] = np.nan
    w = rng.random(M) * (rng.random(M) >= zero)
    rc = rc._replace(z=z)
    got = _depth_mode(rc, np.arange(M), w, M)
    want = _depth_mode_by_definition(z.astype(float), w, rc.reject, rc.st_step, rc.slab)
    if math.isnan(want):
        assert math.isnan(got)
    else:
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_depth_draws_object_pixels_outside_the_overlap_from_the_lines_that_reach_st():
    # A plane at z = 0 (6 from uv, 0.5 beyond st) much wider than the st
    # rectangle, seen from between the planes with a wide lens: the rays near
    # the picture's edges cross st outside its rectangle.  The line from a
    # uv neighbour one step (10.67 st samples) away through the plane's point
    # meets st (1 - 5.5 / 6) * 10.67 = 0.89 samples from the ray's own
    # crossing (Recon.st_reach), so the depth reconstruction draws rays up to
    # that far outside from the samples those lines read, with the plane's
    # colours; the thesis's, with no sample there, draws none of them.
    meshes, mats = checkerboard(0.0)
    tp = slab()
    lf = build(meshes, mats, tp)
    rc = reconstruction(lf, "depth")
    np.testing.assert_allclose(rc.st_reach, (1 - 5.5 / 6) * 32 / 3, rtol=1e-6)
    assert (reconstruction(lf, "thesis").st_reach == 0).all()
    il = Illumination(tuple(mats), AMBIENT, CAPTURE, BG)
    cam = Camera.create((0.2, 0.1, 3.0), (0, 0, 0), size=(96, 96), view_angle=70)
    ref = reference_render(RayCaster(meshes), cam, il, list(CAPTURE))
    res = {name: relight("A0", lf, cam, filter="uvst",
                         options=RelightOptions(reconstruction=name))
           for name in ("thesis", "depth")}
    outside = ref.mask & ~res["depth"].inside
    assert outside.sum() > 1000
    assert not (res["thesis"].mask & ~res["thesis"].inside).any()
    drawn = res["depth"].mask & outside
    assert drawn.sum() > 300, drawn.sum()
    assert delta_e_2000(res["depth"].image, ref.image, drawn).mean < 2.0
    # Beyond the reach no line meets st inside: a larger reach draws the same.
    values = _rgba_for(lf, rc)
    a = render_samples(tp, cam, values, "uvst", lf.background, rc)
    b = render_samples(tp, cam, values, "uvst", lf.background,
                       rc._replace(st_reach=3 * rc.st_reach))
    np.testing.assert_array_equal(a[0], res["depth"].image)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    # Without the reach those pixels are background: the whole image's error
    # falls with them drawn, and every relit method draws the same pixels,
    # from a camera or from the reconstruction's View.
    none = render_samples(tp, cam, values, "uvst", lf.background,
                          rc._replace(st_reach=np.zeros(2)))
    assert not (none[1] & ~none[2]).any()
    errs = [compare_to_reference(dataclasses.replace(res["depth"], image=img, mask=m), ref,
                                 20.0)["deltaE_mean"] for img, m in ((a[0], a[1]), none[:2])]
    assert errs[0] < errs[1], errs
    opts = RelightOptions(reconstruction="depth")
    fused = relight("A2.2", lf, cam, list(CAPTURE), il, filter="uvst", options=opts)
    viewed = relight("A2.2", lf, view_of(tp, cam, rc), list(CAPTURE), il, filter="uvst",
                     options=opts)
    np.testing.assert_array_equal(fused.mask, res["depth"].mask)
    np.testing.assert_array_equal(fused.mask, viewed.mask)
    np.testing.assert_allclose(fused.image, viewed.image, atol=1e-12)
