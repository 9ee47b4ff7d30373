"""Relighting methods against direct Embree ray tracing of the same view."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import VizlfError
from vizlf.geometry.camera import Camera
from vizlf.lightfield import LightField, build_lightfield, plan_lightfield, view_of
from vizlf.geometry.mesh import sphere
from vizlf.evaluation.metrics import (angular_error_deg, delta_e_2000, relative_point_error,
                           silhouette_band)
from vizlf.geometry.raycast import RayCaster
from vizlf.lightfield import point_error_bound
from vizlf.relighting import (Illumination, RelightOptions, diagonal_normals,
                              reference_lights, reference_render, relight, relight_a0,
                              relight_a1_1, relight_a1_2, relight_a1_3, relight_a2_1,
                              relight_a2_2, relight_a2_3)
from vizlf.shading import Light, Material, ShadingTerms, decode_srgb8, shade
from vizlf.geometry.twoplane import Rectangle, TwoPlane

from tests._support import quad

ALL = ["A0", "A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3"]
MAT = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.4, e=20.0)
CAPTURE = (Light("point", np.array([0.9, 0.9, 0.9]), np.array([2.0, 2.0, 5.0]), np.zeros(3),
                 np.array([0.05, 0.05, 0.05]), role="capture"),)
NEW = [Light("point", np.array([1.0, 0.8, 0.6]), np.array([0.5, 0.5, 2.0]), np.zeros(3),
             np.array([0.02, 0.02, 0.02]), attenuation=(0.5, 0.0, 0.2)),
       Light("spot", np.array([0.3, 0.4, 1.0]), np.array([-2.0, 0.0, 3.0]),
             np.array([2.0, 0.0, -3.0]), np.zeros(3), cutoff=40.0, spot_exponent=5.0)]
AMBIENT = np.array([0.01, 0.01, 0.02])
BG = np.array([0.05, 0.05, 0.1])


def parameterization(uv_res=(4, 4), st_res=(16, 16), st_size=3.0, st_z=0.5):
    st_ = Rectangle.create((0, 0, st_z), (0, 0, 1), (0, 1, 0), st_size, st_size, st_res)
    uv = Rectangle.create((0, 0, 6.0), (0, 0, 1), (0, 1, 0), 8.0, 8.0, uv_res)
    return TwoPlane(uv, st_, "test")


def illum(n_objects=1):
    return Illumination((MAT,) * n_objects, AMBIENT, CAPTURE, BG)


def field(meshes, tp, methods=ALL, **kw):
    p = plan_lightfield(tp, [MAT] * len(meshes), CAPTURE, methods=methods, ambient=AMBIENT,
                        background=BG, **kw)
    return build_lightfield(p, meshes)


CAM = Camera.create((0.2, 0.1, 9.0), (0, 0, 0), size=(40, 40), view_angle=12)


@pytest.fixture(scope="module")
def plane():
    meshes = [quad(-4, 4, -4, 4, 0.0)]
    return field(meshes, parameterization()), RayCaster(meshes)


@pytest.fixture(scope="module")
def ball():
    meshes = [sphere(radius=1.0, resolution=48)]
    tp = TwoPlane.facing(meshes[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                         uv_resolution=(8, 8), st_resolution=(24, 24))
    return field(meshes, tp, prefilter=2), RayCaster(meshes)


def compare(lf, caster, method, filt="none", options=RelightOptions(), cam=CAM,
            lights=NEW, n_objects=1):
    il = illum(n_objects)
    res = relight(method, lf, cam, lights, il, filter=filt, options=options)
    L, H = reference_lights(method, il, lights, options)
    ref = reference_render(caster, cam, il, L, highlights=H)
    return res, ref


def assert_finite(res):
    for a in (res.image, res.point, res.normal):
        if a is not None:
            assert np.all(np.isfinite(a))


@pytest.mark.parametrize("method", ["A1.2", "A2.2"])
@pytest.mark.parametrize("filt", ["none", "uv", "st", "uvst"])
def test_a_plane_is_relit_exactly(plane, method, filt):
    lf, caster = plane
    res, ref = compare(lf, caster, method, filt)
    assert res.mask.all() and ref.mask.all()
    pe = relative_point_error(res.point, ref.point, 8.0, res.mask)
    ne = angular_error_deg(res.normal, ref.normal, res.mask)
    de = delta_e_2000(res.image, ref.image, res.mask)
    assert pe.p95 < 1e-6
    assert ne.p95 < 1e-3
    # Only the 8-bit sRGB quantization of the stored kd remains.
    assert de.mean < 0.3 and de.p95 < 0.5


def test_removing_the_capture_lights_matches_the_new_lighting():
    # A matte surface: the captured radiance does not depend on the view, so
    # removing the capture lights is exact up to the 8-bit radiance.
    matte = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.0)
    meshes = [quad(-4, 4, -4, 4, 0.0)]
    p = plan_lightfield(parameterization(), [matte], CAPTURE, methods=["A1.3", "A2.3"],
                        ambient=AMBIENT, background=BG)
    lf = build_lightfield(p, meshes)
    il = Illumination((matte,), AMBIENT, CAPTURE, BG)
    ref = reference_render(RayCaster(meshes), CAM, il, NEW)
    for method in ("A1.3", "A2.3"):
        res = relight(method, lf, CAM, NEW, il, filter="uvst")
        de = delta_e_2000(res.image, ref.image, res.mask)
        assert de.mean < 0.3 and de.p95 < 0.5


def test_a1_1_adds_the_new_lights_to_the_stored_radiance_on_neutral_grey(plane):
    lf, caster = plane
    il = illum()
    res = relight_a1_1(lf, CAM, NEW, il)
    ref = reference_render(caster, CAM, il, NEW)
    m = res.mask
    radiance = relight_a0(lf, CAM).image[m]
    added = shade(ref.point[m], ref.normal[m], -view_of(lf.twoplane, CAM).direction,
                  [il.neutral], np.zeros(m.sum(), int), NEW, (0, 0, 0))
    np.testing.assert_allclose(res.image[m], radiance + added, atol=1e-9)
    hl = relight_a1_1(lf, CAM, NEW, il, options=RelightOptions(highlights_only=True))
    spec = shade(ref.point[m], ref.normal[m], -view_of(lf.twoplane, CAM).direction,
                 [il.neutral], np.zeros(m.sum(), int), NEW, (0, 0, 0),
                 terms=ShadingTerms(diffuse=False))
    np.testing.assert_allclose(hl.image[m], radiance + spec, atol=1e-9)


def test_a0_returns_the_stored_radiance(plane):
    lf, _ = plane
    res = relight_a0(lf, CAM, filter="none")
    o, d, _ = CAM.rays(1)
    coords, valid = lf.twoplane.line_coords(o, d)
    i = np.floor(coords[valid]).astype(int)
    stored = decode_srgb8(lf.channels["radiance"][i[:, 0], i[:, 1], i[:, 2], i[:, 3]])
    np.testing.assert_allclose(res.image.reshape(-1, 3)[valid], stored, atol=1e-6)
    np.testing.assert_array_equal(res.image.reshape(-1, 3)[~valid],
                                  np.broadcast_to(BG, ((~valid).sum(), 3)))


def test_interpolating_after_lighting_agrees_on_a_plane(plane):
    lf, _ = plane
    for method in ("A1.2", "A2.1", "A1.3"):
        before = relight(method, lf, CAM, NEW, illum(), filter="uvst")
        after = relight(method, lf, CAM, NEW, illum(), filter="uvst",
                        options=RelightOptions(after_lighting=True))
        np.testing.assert_allclose(after.image, before.image, atol=2e-6)


def test_sphere_relighting_is_close_to_ray_tracing(ball):
    lf, caster = ball
    cam = Camera.create((0.3, 0.4, 5.0), (0, 0, 0), size=(64, 64), view_angle=30)
    point_err = {}
    for method in ("A1.2", "A2.2"):
        for filt in ("none", "uvst"):
            res, ref = compare(lf, caster, method, filt, cam=cam)
            # The silhouette moves by about one st sample (a ring of ~2 px).
            assert (res.mask ^ ref.mask).sum() < 0.12 * ref.mask.sum()
            _, interior = silhouette_band(ref.mask, 3)
            interior &= res.mask
            ne = angular_error_deg(res.normal, ref.normal, interior)
            pe = relative_point_error(res.point, ref.point, 2 * np.sqrt(3), interior)
            de = delta_e_2000(res.image, ref.image, interior)
            assert ne.mean < 4.0 and pe.mean < 0.008 and de.mean < 2.5, (method, filt)
            point_err[method, filt] = pe.mean
    # Quadrilinear interpolation of the depths beats the nearest sample.
    assert point_err["A1.2", "uvst"] < 0.9 * point_err["A1.2", "none"]


def test_errors_are_counted_over_the_whole_ray_traced_image(plane):
    # The quad (8 wide) reaches far beyond the st rectangle (3 wide): a wide
    # camera sees most of it outside the projected overlap, where the light
    # field has nothing.  Those pixels are errors, so it cannot score better
    # than the narrow camera that sees only covered quad; a blank image
    # scores worse than either.
    from vizlf.evaluation.frames import compare_to_reference
    from vizlf.relighting import RelightResult

    lf, caster = plane
    wide = Camera.create((0.2, 0.1, 9.0), (0, 0, 0), size=(40, 40), view_angle=40)
    scores = {}
    for name, cam in (("narrow", CAM), ("wide", wide)):
        res, ref = compare(lf, caster, "A1.2", "uvst", cam=cam)
        scores[name] = compare_to_reference(res, ref, 8.0)
    blank = RelightResult(np.broadcast_to(BG, res.image.shape).copy(),
                          np.zeros(res.image.shape[:2], bool), None, None,
                          np.zeros(res.image.shape[:2], bool))
    scores["blank"] = compare_to_reference(blank, ref, 8.0)
    n, w, b = scores["narrow"], scores["wide"], scores["blank"]
    assert n["uncovered_pct"] == 0.0 and 50 < w["uncovered_pct"] < 100
    assert b["uncovered_pct"] == 100.0
    assert n["deltaE_mean"] < 0.3 < 5 < w["deltaE_mean"] < b["deltaE_mean"]
    assert n["psnr"] > w["psnr"] > b["psnr"]
    assert n["coverage_mismatch"] == 0 < w["coverage_mismatch"] < b["coverage_mismatch"]
    assert b["coverage_mismatch_frac"] == 1.0  # the quad fills the wide view
    # The same pixels in the distance bands: the uncovered ones are inside
    # the quad (far from its silhouette, which is outside the image).
    assert b["deltaE_by_distance"][">20"] > 5
    small = RelightResult(blank.image[:20], blank.mask[:20], None, None, blank.inside[:20])
    with pytest.raises(VizlfError, match=r"res and ref: image shapes differ, \(20, 40, 3\) "
                                         r"vs \(40, 40, 3\)"):
        compare_to_reference(small, ref, 8.0)
    # The per-pixel map the numbers come from: the blank image's errors are
    # over every quad pixel of the wide view (its object pixels), and their
    # mean is the reported one.
    maps = compare_to_reference(blank, ref, 8.0, per_pixel=True)
    np.testing.assert_array_equal(maps["error_mask"], ref.mask)
    assert maps["deltaE_map"].shape == ref.mask.shape
    assert maps["deltaE_map"][ref.mask].mean() == pytest.approx(b["deltaE_mean"])
    assert "deltaE_map" not in b  # JSON-able without the flag


def test_a_halo_around_the_object_counts_as_error(plane):
    # Pixels both images call background still count where the displayed
    # colours differ: a view of the whole quad drawn right, then with a ring of
    # object colour blended into the background around its mask (what A0's
    # quadrilinear filter leaves), scores worse in every colour error.
    from scipy import ndimage

    from vizlf.evaluation.frames import compare_to_reference
    from vizlf.relighting import RelightResult

    lf, caster = plane
    cam = Camera.create((0.2, 0.1, 9.0), (0, 0, 0), size=(40, 40), view_angle=70)
    res, ref = compare(lf, caster, "A1.2", "uvst", cam=cam)
    assert 0 < ref.mask.sum() < 0.5 * ref.mask.size
    exact = RelightResult(ref.image.copy(), ref.mask.copy(), None, None, res.inside)
    ring = ndimage.binary_dilation(ref.mask, iterations=2) & ~ref.mask
    halo = exact.image.copy()
    halo[ring] = 0.5 * halo[ring] + 0.5 * ref.image[ref.mask].mean(axis=0)
    haloed = RelightResult(halo, ref.mask.copy(), None, None, res.inside)
    e, h = (compare_to_reference(r, ref, 8.0, per_pixel=True) for r in (exact, haloed))
    assert e["deltaE_mean"] == pytest.approx(0.0, abs=1e-9) and e["psnr"] > 90
    np.testing.assert_array_equal(e["error_mask"], ref.mask)
    np.testing.assert_array_equal(h["error_mask"], ref.mask | ring)
    assert h["deltaE_mean"] > 1.0 and h["psnr"] < 40
    assert h["coverage_mismatch"] == e["coverage_mismatch"] == 0  # the masks agree


def test_a_fat_or_thin_mask_counts_as_outward_or_inward(plane):
    # The exact image with its mask grown by two pixels (object colour
    # drawn around it) leans outward by exactly the ring; shrunk by two
    # inside the projected overlap, inward by the ring it lost there;
    # neither counts the other way.
    from scipy import ndimage

    from vizlf.evaluation.frames import compare_to_reference
    from vizlf.relighting import RelightResult

    lf, caster = plane
    cam = Camera.create((0.2, 0.1, 9.0), (0, 0, 0), size=(40, 40), view_angle=70)
    res, ref = compare(lf, caster, "A1.2", "uvst", cam=cam)
    grown = ndimage.binary_dilation(ref.mask, iterations=2)
    shrunk = ndimage.binary_erosion(ref.mask & res.inside, iterations=2)
    colour = ref.image[ref.mask].mean(axis=0)
    for mask, outward, inward in ((grown, (grown & ~ref.mask).sum(), 0),
                                  (shrunk, 0, (ref.mask & ~shrunk & res.inside).sum())):
        image = np.where(mask[..., None], colour, ref.image)
        e = compare_to_reference(RelightResult(image, mask, None, None, res.inside), ref, 8.0)
        assert outward + inward > 20
        assert (e["coverage_outward"], e["coverage_inward"]) == (outward, inward)
        assert e["coverage_mismatch"] >= outward + inward


def test_depth_threshold_keeps_points_on_their_surface():
    near = quad(-4, 0.0, -4, 4, 0.0, "near")
    far = quad(-9, 9, -9, 9, -2.0, "far")
    tp = parameterization(st_res=(12, 12))
    lf = field([near, far], tp, methods=["A2.2"])
    caster = RayCaster([near, far])
    cam = Camera.create((0.0, 0.0, 9.0), (0, 0, 0), size=(80, 80), view_angle=12)
    errs = {}
    for thr in (None, 0.5):
        res, ref = compare(lf, caster, "A2.2", "uvst", RelightOptions(depth_threshold=thr),
                           cam=cam, n_objects=2)
        both = res.mask & ref.mask
        errs[thr] = relative_point_error(res.point, ref.point, 1.0, both)
        assert_finite(res)
    # Without rejection the edge pixels interpolate between the two quads
    # (up to 2 units apart); with it every point stays on a surface.
    assert errs[None].per_pixel.max() > 0.3
    assert errs[0.5].per_pixel.max() < 1e-5


@pytest.mark.parametrize("thr", [-5.0, float("nan"), -np.inf, True, "wide"])
def test_invalid_depth_threshold_is_rejected(plane, thr):
    # relighting-2: the kernels read a negative threshold as "none" and never
    # reject against NaN, so an unchecked value silently disables rejection.
    from vizlf.relighting import intersect, sample_normals_approx

    lf, _ = plane
    with pytest.raises(VizlfError, match="depth_threshold: expected a"):
        RelightOptions(depth_threshold=thr)
    with pytest.raises(VizlfError, match="depth_threshold: expected a"):
        intersect(lf, view_of(lf.twoplane, CAM), "uvst", thr)
    with pytest.raises(VizlfError, match="depth_threshold: expected a"):
        sample_normals_approx(lf, thr)


def test_infinite_depth_threshold_rejects_nothing():
    near = quad(-4, 0.0, -4, 4, 0.0, "near")
    far = quad(-9, 9, -9, 9, -2.0, "far")
    lf = field([near, far], parameterization(st_res=(12, 12)), methods=["A2.2"])
    cam = Camera.create((0.0, 0.0, 9.0), (0, 0, 0), size=(40, 40), view_angle=12)
    images = [relight("A2.2", lf, cam, NEW, illum(2), filter="uvst",
                      options=RelightOptions(depth_threshold=thr)).image
              for thr in (None, np.inf, 0.5)]
    np.testing.assert_array_equal(images[0], images[1])
    assert not np.array_equal(images[0], images[2])


def test_every_method_filter_and_option_is_finite_at_silhouettes(ball):
    lf, caster = ball
    cam = Camera.create((1.0, -0.5, 4.0), (0, 0, 0), size=(32, 32), view_angle=35)
    fns = {"A0": lambda **k: relight_a0(lf, cam, filter=k["filter"]),
           "A1.1": lambda **k: relight_a1_1(lf, cam, NEW, illum(), **k),
           "A1.2": lambda **k: relight_a1_2(lf, cam, NEW, illum(), **k),
           "A1.3": lambda **k: relight_a1_3(lf, cam, NEW, illum(), **k),
           "A2.1": lambda **k: relight_a2_1(lf, cam, NEW, illum(), **k),
           "A2.2": lambda **k: relight_a2_2(lf, cam, NEW, illum(), **k),
           "A2.3": lambda **k: relight_a2_3(lf, cam, NEW, illum(), **k)}
    opts = [RelightOptions(), RelightOptions(0.05, True, True)]
    for name, fn in fns.items():
        for filt in ("none", "uv", "st", "uvst"):
            for o in opts[: 1 if name == "A0" else 2]:
                res = fn(filter=filt) if name == "A0" else fn(filter=filt, options=o)
                assert_finite(res)
                assert res.mask is None or res.mask.any()


def test_lights_at_the_surface_and_inside_the_object_stay_finite(ball):
    lf, _ = ball
    cam = Camera.create((0.0, 0.0, 5.0), (0, 0, 0), size=(24, 24), view_angle=30)
    for method in ("A1.1", "A2.2"):
        # A light exactly at one pixel's estimated intersection (d = 0) and
        # one at the centre of the sphere (behind every outward normal).
        p = relight(method, lf, cam, NEW, illum(), filter="uvst").point[12, 12]
        on_surface = Light("point", np.ones(3), p, np.zeros(3), np.zeros(3),
                           attenuation=(0.0, 0.0, 1.0))
        inside = Light("point", np.ones(3), np.zeros(3), np.zeros(3), np.zeros(3),
                       attenuation=(0.0, 1.0, 0.0))
        res = relight(method, lf, cam, [on_surface, inside], illum(), filter="uvst")
        assert_finite(res)
        # d = 0: the light is kept at the estimate's error bound e, along the
        # normal (L = N): bright, and at most f_att(e) = 1 / e^2 times the
        # material's response (the near-light policy).
        e = point_error_bound(lf, res.point[12, 12])[0]
        assert 10 < res.image[12, 12].max() <= (MAT.kd + MAT.ks) / e**2 + 1
        dark = relight(method, lf, cam, [inside], illum(), filter="uvst")
        base = relight(method, lf, cam, [], illum(), filter="uvst")
        np.testing.assert_allclose(dark.image, base.image)


@pytest.mark.parametrize("after", [False, True], ids=["before", "after_lighting"])
@pytest.mark.parametrize("where", ["estimate", "surface"])
def test_a_light_nearer_than_the_estimates_error_is_bounded(ball, after, where):
    # A light with 1/d^2 attenuation 0.2 e in front of one pixel's estimated
    # point (e: the estimate's error bound there), or 0.001 under the true
    # surface at that pixel (the exact image is then ambient only there,
    # while the estimated points, up to e inside the sphere, face the light:
    # shaded at their own distances they would get up to 1e6).  The policy
    # keeps the light at least e from every point it lights (the
    # interpolated point, or with after_lighting each neighbour's), so no
    # pixel exceeds the exact image by more than (kd + ks) / e^2 (without it
    # the after-lighting image exceeded that 2,000-fold).
    lf, caster = ball
    cam = Camera.create((0.0, 0.0, 5.0), (0, 0, 0), size=(48, 48), view_angle=30)
    il = illum()
    opts = RelightOptions(after_lighting=after)
    exact = reference_render(caster, cam, il, [])
    for method in ("A1.2", "A2.2"):
        probe = relight(method, lf, cam, [], il, filter="uvst", options=opts)
        p, n = probe.point[24, 24], probe.normal[24, 24]
        pos = p + 0.2 * point_error_bound(lf, p)[0] * n if where == "estimate" else \
            exact.point[24, 24] - 0.001 * exact.normal[24, 24]
        near = Light("point", np.ones(3), pos, np.zeros(3), np.zeros(3),
                     attenuation=(0.0, 0.0, 1.0))
        res = relight(method, lf, cam, [near], il, filter="uvst", options=opts)
        ref = reference_render(caster, cam, il, [near])
        assert_finite(res)
        m = res.mask & ref.mask
        e = point_error_bound(lf, res.point[m])
        bound = (MAT.kd * MAT.color.max() + MAT.ks) / e**2
        excess = (res.image[m] - ref.image[m]).max(axis=1)
        assert np.all(excess <= bound), method
        if where == "estimate":  # what the policy holds back
            V = (cam.position - p) / np.linalg.norm(cam.position - p)
            raw = shade(p[None], n[None], V[None], [MAT], np.zeros(1, int), [near], AMBIENT)
            assert raw.max() > 10 * bound.max(), method


def test_after_lighting_fits_plane_normals_per_sample(plane, ball):
    # Per-sample normals of interpolation after lighting: on a plane both
    # fits are exact; on the unit sphere (true normal = the hit point) the
    # least-squares plane of the 3x3 neighbourhood is closer than the
    # thesis's diagonals, and so is the relit image.
    from vizlf.lightfield import sample_normals_approx
    from vizlf.evaluation.frames import compare_to_reference

    flat, _ = plane
    ok = ~flat.empty()
    for fit in ("diagonal", "plane"):
        n = sample_normals_approx(flat, None, fit)[ok]
        np.testing.assert_allclose(np.abs(n), np.broadcast_to([0, 0, 1.0], n.shape), atol=1e-5)
    lf, caster = ball
    P = lf.hit_points()[~lf.empty()]
    err = {}
    for fit in ("diagonal", "plane"):
        n = sample_normals_approx(lf, None, fit)[~lf.empty()].astype(float)
        cos = np.abs(np.einsum("ij,ij->i", n, P / np.linalg.norm(P, axis=1)[:, None]))
        err[fit] = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))).mean()
    assert err["plane"] < 0.9 * err["diagonal"], err
    cam = Camera.create((0.0, 0.0, 5.0), (0, 0, 0), size=(48, 48), view_angle=30)
    de = {}
    for fit in ("diagonal", "plane"):
        opts = RelightOptions(after_lighting=True, normal_fit=fit)
        res, ref = compare(lf, caster, "A2.2", "uvst", opts, cam=cam)
        de[fit] = compare_to_reference(res, ref, 2.0 * np.sqrt(3.0))["deltaE_mean"]
    assert de["plane"] < de["diagonal"], de


def test_coincident_points_fall_back_to_facing_the_viewer():
    tp = parameterization(uv_res=(2, 2), st_res=(8, 8))
    shape = tp.shape
    # Depth 0 everywhere: every hit lies on the uv plane, at the sample's uv
    # centre, so the four st neighbours of a uv sample coincide.
    lf = LightField(tp, {"kd": np.full(shape + (3,), 128, np.uint8),
                         "depth": np.zeros(shape, np.float32),
                         "object": np.zeros(shape, np.int16)},
                    {"background": BG.tolist()})
    for filt in ("none", "uvst"):
        res = relight_a2_2(lf, CAM, NEW, illum(), filter=filt)
        m = res.mask
        assert m.any()
        d = view_of(tp, CAM).direction
        full = np.zeros((m.size, 3))
        full[view_of(tp, CAM).sel] = -d
        np.testing.assert_allclose(res.normal[m], full.reshape(m.shape + (3,))[m])
        assert_finite(res)


vec = st.tuples(*[st.floats(-10, 10)] * 3)


@settings(max_examples=200, deadline=None)
@given(p=st.lists(vec, min_size=4, max_size=4), q=vec.filter(lambda v: np.linalg.norm(v) > 1e-3),
       degenerate=st.sampled_from(["none", "coincident", "collinear"]),
       t=st.lists(st.integers(-3, 3), min_size=4, max_size=4),
       axis=st.integers(0, 2))
def test_diagonal_normals_are_unit_facing_and_defined_when_degenerate(p, q, degenerate, t,
                                                                      axis):
    P = np.array(p, float)
    if degenerate == "coincident":
        P[:] = P[0]
    elif degenerate == "collinear":
        # Points on an axis-parallel line: the cross product is exactly 0.
        P = np.repeat(P[:1], 4, axis=0)
        P[:, axis] += 0.5 * np.array(t)
    q = np.asarray(q, float)[None] / np.linalg.norm(q)
    n, ok = diagonal_normals(P[0:1], P[1:2], P[2:3], P[3:4], q)
    assert np.all(np.isfinite(n))
    np.testing.assert_allclose(np.linalg.norm(n), 1.0)
    if degenerate != "none":
        assert not ok[0]
        np.testing.assert_allclose(n, -q)
    elif ok[0]:
        assert n[0] @ q[0] <= 1e-12
        d1, d2 = P[3] - P[0], P[1] - P[2]
        assert abs(n[0] @ d1) <= 1e-9 * np.linalg.norm(d1) + 1e-12
        assert abs(n[0] @ d2) <= 1e-9 * np.linalg.norm(d2) + 1e-12


@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1e-80, 1.0, 1e80, 1e150, 1e300])
def test_diagonal_normals_are_scale_free(scale):
    # relighting-1: |d1|^2 |d2|^2 underflowed (overflowed) for tiny (huge)
    # quads, so a planar, non-degenerate quad fell back to -q.
    flat = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0]], float)
    tilted = flat + np.array([[0, 0, 0], [0, 0, 0.3], [0.1, 0, 0.5], [0, 0.2, 0.8]])
    q = np.array([[0.1, 0.2, -1.0]]) / np.linalg.norm([0.1, 0.2, -1.0])
    for p in (flat, tilted):
        want, ok1 = diagonal_normals(p[0:1], p[1:2], p[2:3], p[3:4], q)
        n, ok = diagonal_normals(*(p[i:i + 1] * scale for i in range(4)), q)
        assert ok1[0] and ok[0]
        np.testing.assert_allclose(n, want, atol=1e-12)
    np.testing.assert_allclose(want, [[0, 0, 1.0]] if p is flat else want)
    # Coincident points stay degenerate at any scale.
    same = np.full((1, 3), scale)
    n, ok = diagonal_normals(same, same, same, same, q)
    assert not ok[0] and np.allclose(n, -q)


def test_rays_parallel_to_the_planes_show_the_background(plane):
    lf, _ = plane
    grazing = Camera.create((-20.0, 0.0, 3.0), (20.0, 0.0, 3.0), view_up=(0, 0, 1),
                            view_angle=0.01, size=(8, 8))
    for method in ALL:
        res = relight(method, lf, grazing, NEW, illum(), filter="uvst")
        assert not res.inside.any()
        np.testing.assert_array_equal(res.image, np.broadcast_to(BG, res.image.shape))
        assert res.mask is None or not res.mask.any()


def test_hdr_fields_near_the_float16_limit_stay_finite():
    meshes = [quad(-4, 4, -4, 4, 0.0)]
    blaze = (Light("directional", np.full(3, 1e7), np.zeros(3), np.array([0, 0, -1.0]),
                   np.zeros(3), role="capture"),)
    p = plan_lightfield(parameterization(), [MAT], blaze, methods=["A0", "A1.1", "A2.3"],
                        hdr=True, background=BG)
    lf = build_lightfield(p, meshes)
    il = Illumination((MAT,), np.zeros(3), blaze, BG)
    for method in ("A0", "A1.1", "A2.3"):
        res = relight(method, lf, CAM, NEW + list(blaze), il, filter="uvst")
        assert_finite(res)
        assert res.image.max() >= 6.5e4


def test_errors_name_what_is_missing(plane):
    lf, _ = plane
    only = field([quad(-4, 4, -4, 4, 0.0)], parameterization(), methods=["A0"])
    with pytest.raises(VizlfError, match="A1.2: the light field has no kd, depth, normal, "
                                         "object channel"):
        relight_a1_2(only, CAM, NEW, illum())
    with pytest.raises(VizlfError, match="method: expected one of A0, A1.1"):
        relight("A3.1", lf, CAM, NEW, illum())
    with pytest.raises(VizlfError, match="filter: expected one of none, uv, st, uvst"):
        relight("A1.2", lf, CAM, NEW, illum(), filter="cubic")
    with pytest.raises(VizlfError, match="A1.2: needs the scene's materials"):
        relight("A1.2", lf, CAM, NEW, None)
    with pytest.raises(VizlfError, match="object ids exceed the 0 materials"):
        relight("A1.2", lf, CAM, NEW, Illumination((), AMBIENT, CAPTURE, BG))


def test_reference_lights_per_method():
    il = illum()
    assert reference_lights("A0", il, NEW)[0] == list(CAPTURE)
    assert reference_lights("A2.1", il, NEW)[0] == list(CAPTURE) + NEW
    for m in ("A1.2", "A1.3", "A2.2", "A2.3"):
        assert reference_lights(m, il, NEW)[0] == NEW


def test_fused_and_staged_paths_agree(ball):
    lf, _ = ball
    cam = Camera.create((0.6, 0.2, 4.5), (0, 0, 0), size=(48, 48), view_angle=35)
    for method in ALL[1:]:
        for filt in ("none", "uv", "st", "uvst"):
            for thr in (None, 0.05):
                o = RelightOptions(depth_threshold=thr)
                a = relight(method, lf, cam, NEW, illum(), filter=filt, options=o)
                b = relight(method, lf, cam, NEW, illum(), filter=filt, options=o,
                            staged=True)
                np.testing.assert_array_equal(a.mask, b.mask)
                np.testing.assert_allclose(a.point, b.point, atol=1e-9)
                np.testing.assert_allclose(a.normal, b.normal, atol=1e-9)
                np.testing.assert_allclose(a.image, b.image, atol=1e-9)
                # A View's rays through the same compiled pass.
                v = relight(method, lf, view_of(lf.twoplane, cam), NEW, illum(), filter=filt,
                            options=o)
                np.testing.assert_array_equal(v.mask, a.mask)
                np.testing.assert_array_equal(v.image, a.image)
    assert set(b.timings) >= {"resample", "intersection", "normal", "shading"}
    assert "geometry" in a.timings


#: Pixels of the fused and staged paths before the one-pass kernel (main at
#: 9817af2, the sphere of ``ball``, the lights ``NEW`` plus a light 0.01
#: outside the surface, nearer than the error bound to 10 object pixels):
#: (row, col) -> linear RGB, then the image's sum and its brightest pixel.
#: The ``depth`` rows are main's at 8d8d919 (re-pinned: until then they
#: had been inside a comment and checked nothing, and the depth
#: reconstruction had changed since 9817af2: the stored silhouette
#: coverage); the thesis rows still hold from 9817af2.  The depth rows
#: again from a0edge at 9a426e3 (issue 15): the stored silhouette
#: values are fitted to the scene's signs at build time, which moves the
#: interpolated edge (masks 958 -> 947), by design.
PINNED_PIXELS = ((24, 24), (14, 30), (33, 17), (20, 9), (40, 26))
PINNED = {
    ("A1.1", "thesis"): [(1.600162202, 1.362899147, 1.224100733), (0.899568115, 0.711016104, 0.554097435), (0.395796865, 0.346005788, 0.422645437), (0.329625241, 0.310692607, 0.466348905), (0.058015893, 0.053205872, 0.083476207)],  # mask 920, clamped 0
    ("A1.1", "depth"): [(1.600232111, 1.362969917, 1.224173016), (0.899877435, 0.711243242, 0.554084646), (0.395998254, 0.346119978, 0.422754337), (0.330782154, 0.31141723, 0.466958853), (0.052275119, 0.048316375, 0.07710568)],  # mask 947, clamped 0
    ("A1.2", "thesis"): [(1.373970464, 0.978376053, 0.727074749), (0.601628181, 0.373787952, 0.22792546), (0.297507738, 0.228736282, 0.266402271), (0.260539362, 0.224588635, 0.316627451), (0.021960744, 0.021539213, 0.03805084)],  # mask 920, clamped 0
    ("A1.2", "depth"): [(1.374089221, 0.978464858, 0.727132904), (0.601427354, 0.373650801, 0.227810832), (0.297622477, 0.228805302, 0.26644014), (0.260879077, 0.224846148, 0.316932926), (0.022001386, 0.021579771, 0.03811851)],  # mask 947, clamped 0
    ("A1.3", "thesis"): [(1.369248026, 0.974015005, 0.720065474), (0.583699264, 0.35825765, 0.213075667), (0.277157176, 0.21396626, 0.256202622), (0.236157821, 0.207076895, 0.305594659), (0.015635404, 0.019225855, 0.051111933)],  # mask 920, clamped 26
    ("A1.3", "depth"): [(1.36936928, 0.974105939, 0.720126528), (0.583985716, 0.358511407, 0.213137798), (0.277296623, 0.214015324, 0.25626333), (0.237287775, 0.207746113, 0.30616199), (0.007605098, 0.012850269, 0.044940695)],  # mask 947, clamped 48
    ("A2.1", "thesis"): [(1.657118556, 1.426289827, 1.290192367), (0.914022363, 0.723958954, 0.569839673), (0.382693914, 0.334351798, 0.408779067), (0.357140976, 0.334365851, 0.491369208), (0.062878621, 0.059689509, 0.0996853)],  # mask 920, clamped 0
    ("A2.1", "depth"): [(1.657173456, 1.426344349, 1.290248023), (0.908027377, 0.718704207, 0.563797295), (0.382816676, 0.334403738, 0.408844135), (0.358085227, 0.334897117, 0.491732521), (0.058405355, 0.056490023, 0.0975398)],  # mask 947, clamped 0
    ("A2.2", "thesis"): [(1.496286363, 1.06839344, 0.780593888), (0.627272771, 0.391558265, 0.242391995), (0.27592814, 0.213761601, 0.252312394), (0.306334621, 0.256260941, 0.347244006), (0.02971805, 0.029280399, 0.050966906)],  # mask 920, clamped 0
    ("A2.2", "depth"): [(1.496374888, 1.068459962, 0.78063866), (0.61566833, 0.383654422, 0.236449209), (0.275914949, 0.213752251, 0.252303451), (0.306316784, 0.256260362, 0.347277867), (0.031780695, 0.031338758, 0.05440125)],  # mask 947, clamped 0
    ("A2.3", "thesis"): [(1.505326965, 1.07742937, 0.786227296), (0.583281896, 0.351003088, 0.203518603), (0.270082986, 0.20985128, 0.249361394), (0.249751586, 0.214635694, 0.320110485), (0.0, 0.006170793, 0.050188923)],  # mask 920, clamped 24
    ("A2.3", "depth"): [(1.505415499, 1.077495592, 0.786272689), (0.585321249, 0.356173775, 0.209979253), (0.270204471, 0.209904394, 0.249430401), (0.25070787, 0.215184343, 0.320497912), (0.0, 0.003823421, 0.048731174)],  # mask 947, clamped 49
}
PINNED_SUMS = {
    ("A1.1", "thesis"): (2142.2767494116615, (22, 27), (24.724362802, 24.435425549, 24.218145073)),  # near 10
    ("A1.1", "depth"): (2149.7022261977995, (22, 27), (24.660895172, 24.371940681, 24.154597235)),
    ("A1.2", "thesis"): (1622.710994287072, (22, 27), (39.120303826, 29.734075297, 20.566647694)),  # near 10
    ("A1.2", "depth"): (1622.4178255402571, (22, 27), (39.011322933, 29.648182267, 20.503610198)),
    ("A1.3", "thesis"): (1577.633595708644, (22, 27), (39.210800261, 29.853703766, 20.6182967)),  # near 10
    ("A1.3", "depth"): (1573.96265350063, (22, 27), (39.101990408, 29.767912959, 20.555478434)),
    ("A2.1", "thesis"): (2169.3733047656065, (22, 27), (24.949502833, 24.647786193, 24.430270904)),  # near 10
    ("A2.1", "depth"): (2177.1500215593687, (22, 27), (24.88207097, 24.580360164, 24.36279368)),
    ("A2.2", "thesis"): (1650.8973285355937, (22, 27), (39.567445362, 30.189029442, 21.039907964)),  # near 10
    ("A2.2", "depth"): (1651.4220917893917, (22, 27), (39.451701977, 30.096863006, 20.971072209)),
    ("A2.3", "thesis"): (1596.927190470582, (22, 27), (39.693626851, 30.34141722, 21.121547005)),  # near 10
    ("A2.3", "depth"): (1592.502905688369, (22, 27), (39.578045335, 30.249344312, 21.052927211)),
}


def test_one_pass_relighting_keeps_the_previous_results(ball):
    lf, _ = ball
    cam = Camera.create((0.6, 0.2, 4.5), (0, 0, 0), size=(48, 48), view_angle=35)
    near = Light("point", np.array([1.0, 1.0, 1.0]), np.array([0.3, 0.1, 0.96]), np.zeros(3),
                 np.zeros(3), (0.0, 0.0, 1.0))
    for (method, recon), values in PINNED.items():
        o = RelightOptions(reconstruction=recon)
        for camera, staged in ((cam, False), (view_of(lf.twoplane, cam), False), (cam, True)):
            r = relight(method, lf, camera, NEW + [near], illum(), filter="uvst", options=o,
                        staged=staged)
            assert np.isfinite(r.image).all() and np.isfinite(r.point).all()
            for (i, j), rgb in zip(PINNED_PIXELS, values):
                np.testing.assert_allclose(r.image[i, j], rgb, atol=1e-6)
            total, (i, j), rgb = PINNED_SUMS[method, recon]
            assert abs(r.image.sum() - total) < 1e-6
            np.testing.assert_allclose(r.image[i, j], rgb, atol=1e-6)


def test_per_sample_approximated_normals_of_a_plane_and_a_sphere(plane, ball):
    from vizlf.relighting import sample_normals_approx

    lf, _ = plane
    n = sample_normals_approx(lf)
    # float32 depths: the points are exact to ~1e-7 relative.
    np.testing.assert_allclose(np.abs(n), np.tile([0, 0, 1.0], (len(n), 1)), atol=1e-4)
    lf, _ = ball
    assert np.all(np.isfinite(sample_normals_approx(lf, 0.05)))
    n = sample_normals_approx(lf)
    full = ~lf.empty()
    P = lf.hit_points()
    good = full & (np.linalg.norm(n, axis=1) > 0)
    assert good.sum() > 0.9 * full.sum()
    # On the unit sphere the normal is the point itself (up to orientation).
    cos = np.abs(np.einsum("ij,ij->i", n[good], P[good] / np.linalg.norm(P[good], axis=1,
                                                                          keepdims=True)))
    assert np.median(cos) > 0.99
    assert np.all(n[~full] == 0) and np.all(np.isfinite(n))


def test_a0_from_a_camera_equals_a0_from_its_view(ball):
    lf, _ = ball
    cam = Camera.create((0.6, 0.2, 4.5), (0, 0, 0), size=(40, 30), view_angle=35)
    for o in (RelightOptions(), RelightOptions(reconstruction="depth"),
              RelightOptions(reconstruction="depth", st_kernel="cubic")):
        for filt in ("none", "uv", "st", "uvst"):
            fast = relight("A0", lf, cam, filter=filt, options=o)
            staged = relight("A0", lf, view_of(lf.twoplane, cam), filter=filt, options=o)
            # The camera pass sums the columns in the View's order: identical.
            np.testing.assert_array_equal(fast.inside, staged.inside)
            np.testing.assert_array_equal(fast.image, staged.image)
            np.testing.assert_array_equal(fast.mask, staged.mask)


# A0 on the ball from main at 8d8d919 (before the one-pass colour, mask and
# background early-out): (reconstruction, filter): image sum, mask pixels,
# inside pixels, pixels (20, 24) (object) and (9, 14) (silhouette).  The
# depth rows from a0edge at 9a426e3 (issue 15: the silhouette values fitted to
# the scene's signs move the interpolated edge by design; uvst mask 663 ->
# 656; with the filter none a sample's sign alone decides, unchanged).
PINNED_A0 = {
    ("thesis", "none"): (799.62285288721318, 658, 1391,
                         (0.6653872728347778, 0.5520114302635193, 0.44520118832588196),
                         (0.09305896610021591, 0.07818742096424103, 0.09989872574806213)),
    ("thesis", "uvst"): (799.13948038182821, 636, 1391,
                         (0.6477852425053904, 0.5350895183824683, 0.43152094330461743),
                         (0.1221242067708437, 0.09874250657980665, 0.10532827875988769)),
    ("depth", "none"): (792.6099423259498, 718, 1391,
                        (0.6653872728347778, 0.5520114302635193, 0.44520118832588196),
                        (0.09305896610021591, 0.07818742096424103, 0.09989872574806213)),
    ("depth", "uvst"): (795.5001309688382, 656, 1391,
                        (0.6477857852162738, 0.5350905497639512, 0.43152264578848787),
                        (0.12670384131050216, 0.1018187814366084, 0.10498326305015822)),
}


def _a0_as_before(lf, cam, filt, recon):
    """A0 as main drew it at 8d8d919, kept here only: the (n, C) rows
    resampled along the View's rays, then (depth) the mean over the covered
    neighbours inside the mask, background elsewhere, in numpy."""
    from vizlf.lightfield import resample, scatter
    from vizlf.lightfield.silhouette import coverage_for

    view = view_of(lf.twoplane, cam)
    if recon.mode == 2:
        rows = np.empty((len(lf.empty()), 5), np.float32)
        rows[:, :3] = lf.radiance_alpha()[:, :3] * ~lf.empty()[:, None]
        rows[:, 3] = coverage_for(lf, recon)
        rows[:, 4] = ~lf.empty()
    else:
        rows = lf.radiance_alpha()
    out = resample(rows, view.coords, lf.shape, filt, recon, view.origin[0], view.direction)
    mask = out[:, 3] >= 0.5
    rgb = out[:, :3]
    if recon.mode == 2:
        obj = mask & (out[:, 4] > 0)
        rgb = np.where(obj[:, None], rgb / np.where(obj, out[:, 4], 1.0)[:, None], lf.background)
    return (scatter(view, rgb, lf.background), scatter(view, mask, False),
            view.inside.reshape(view.shape))


def test_a0_one_pass_keeps_the_previous_results(ball):
    from vizlf.lightfield import reconstruction
    from vizlf.lightfield.silhouette import coverage_for

    lf, _ = ball
    cam = Camera.create((0.6, 0.2, 4.5), (0, 0, 0), size=(48, 40), view_angle=35)
    rc = reconstruction(lf, "depth")
    # The early-out draws background without reading the samples: exact
    # because a sample with no surface within one st sample has coverage
    # below 1/2 (and no covered weight).
    assert (~rc.near).sum() > 0.2 * len(rc.near)
    assert coverage_for(lf, rc)[~rc.near].max() < 0.5
    for (recon, filt), (total, n_mask, n_inside, obj, edge) in PINNED_A0.items():
        o = RelightOptions(reconstruction=recon)
        image, mask, inside = _a0_as_before(lf, cam, filt, reconstruction(lf, recon))
        for camera in (cam, view_of(lf.twoplane, cam)):
            r = relight("A0", lf, camera, filter=filt, options=o)
            assert r.image.shape == (40, 48, 3) and r.image.dtype == np.float64
            np.testing.assert_allclose(r.image, image, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(r.mask, mask)
            np.testing.assert_array_equal(r.inside, inside)
            assert abs(r.image.sum() - total) < 1e-9
            assert (int(r.mask.sum()), int(r.inside.sum())) == (n_mask, n_inside)
            np.testing.assert_allclose(r.image[20, 24], obj, rtol=0, atol=1e-12)
            np.testing.assert_allclose(r.image[9, 14], edge, rtol=0, atol=1e-12)
        # Background inside the overlap, not only outside it: the early-out
        # and the outside branch are both exercised.
        assert (inside & ~mask).sum() > 500 and (~inside).sum() > 500


def test_highlights_only_is_compared_with_the_same_equations(plane):
    lf, caster = plane
    il = illum()
    assert reference_lights("A1.2", il, NEW, RelightOptions(highlights_only=True)) == ([], NEW)
    assert reference_lights("A1.1", il, NEW, RelightOptions(highlights_only=True)) == \
        (list(CAPTURE), NEW)
    res, ref = compare(lf, caster, "A1.2", "uvst", RelightOptions(highlights_only=True))
    de = delta_e_2000(res.image, ref.image, res.mask)
    assert de.mean < 0.3  # as exact as the full model on a plane
    full = reference_render(caster, CAM, il, NEW)
    assert delta_e_2000(full.image, ref.image, res.mask).mean > 5  # the diffuse term is gone


def test_relight_frame_is_the_render_its_reference_and_their_comparison(ball):
    from vizlf.evaluation.frames import compare_to_reference, relight_frame, relight_reference

    lf, caster = ball
    cam = Camera.create((0.3, 0.2, 5.0), (0, 0, 0), size=(32, 32), view_angle=30)
    opts = RelightOptions(highlights_only=True)
    fr = relight_frame(lf, cam, "A1.1", NEW, illum(), caster=caster, scene_size=3.5,
                       filter="uvst", options=opts, repeats=2, warm_up=True)
    res, ref = compare(lf, caster, "A1.1", "uvst", opts, cam=cam)
    np.testing.assert_array_equal(fr.result.image, res.image)
    np.testing.assert_array_equal(fr.reference.image, ref.image)
    assert fr.errors == compare_to_reference(res, ref, 3.5)
    s = fr.summary()
    assert s["deltaE_mean"] == fr.errors["deltaE_mean"] and "ms_cpu" not in s
    assert s["cpu_ms_total"] > 0 and s["ms_reference"] == 1e3 * fr.reference.timings["total"]
    again = relight_frame(lf, cam, "A1.1", NEW, illum(), caster=caster, scene_size=3.5,
                          filter="uvst", options=opts, reference=fr.reference)
    assert again.reference is fr.reference and again.errors == fr.errors
    with pytest.raises(VizlfError, match=r"repeats: expected a positive integer, got 0"):
        relight_reference(caster, cam, "A1.1", illum(), NEW, repeats=0)
