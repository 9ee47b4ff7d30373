"""Light field plan, build, storage and resampling on analytic scenes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vizlf.lightfield as lfm
from vizlf.errors import SceneError, VizlfError
from vizlf.geometry.camera import Camera
from vizlf.lightfield import (DEPTH_EMPTY, LightField, blend, build_lightfield,
                              neighbours, plan_from_scene, plan_lightfield,
                              resample_channel, view_of)
from vizlf.shading import FLOAT16_MAX, Light, Material, encode_srgb8
from vizlf.vocabulary import CHANNELS
from vizlf.geometry.twoplane import Rectangle, TwoPlane

from tests._support import quad


def parameterization(uv_res=(4, 4), st_res=(8, 8), st_size=3.0, uv_size=6.0):
    st_ = Rectangle.create((0, 0, 0.5), (0, 0, 1), (0, 1, 0), st_size, st_size, st_res)
    uv = Rectangle.create((0, 0, 4.0), (0, 0, 1), (0, 1, 0), uv_size, uv_size, uv_res)
    return TwoPlane(uv, st_, "test")


MAT = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.0, e=10.0)
SUN = Light("directional", np.array([1.0, 1.0, 1.0]), np.zeros(3),
            np.array([0.0, 0.0, -1.0]), np.zeros(3), role="capture")


def plan(methods, tp=None, materials=(MAT,), lights=(SUN,), **kw):
    return plan_lightfield(tp or parameterization(), materials, lights, methods=methods,
                           **kw)


@pytest.mark.parametrize("methods, channels", [
    (["A0"], ("radiance",)),
    (["A1.1"], ("radiance", "depth", "normal")),
    (["A1.2"], ("kd", "depth", "normal", "object")),
    (["A2.1"], ("radiance", "depth")),
    (["A2.2"], ("kd", "depth", "object")),
    (["A2.3"], ("radiance", "depth", "object")),
    (["A0", "A2.2"], ("radiance", "kd", "depth", "object")),
])
def test_plan_builds_only_the_channels_the_methods_read(methods, channels):
    # Every field with depth also stores its silhouette distances, unless
    # the scene turns them off.
    with_silhouette = channels + (("silhouette",) if "depth" in channels else ())
    assert plan(methods).channels == with_silhouette
    assert plan(methods, silhouette=False).channels == channels


def test_plan_adds_coverage_only_when_the_prefilter_has_several_lines():
    assert "coverage" not in plan(["A2.2"], prefilter=1).channels
    assert "coverage" in plan(["A2.2"], prefilter=2).channels
    assert "coverage" not in plan(["A0"], prefilter=3).channels
    assert "coverage" in plan(["A0"], extra_channels=["coverage"]).channels


def test_plan_shading_terms_follow_materials_and_lights():
    p = plan(["A0"])
    assert not p.capture_terms.specular and not p.capture_terms.attenuation
    shiny = Material(np.ones(3), ks=0.3)
    lamp = Light("point", np.ones(3), np.zeros(3), np.zeros(3), np.zeros(3),
                 attenuation=(1.0, 0.0, 0.5), role="capture")
    p = plan(["A0", "A2.2"], materials=(shiny,), lights=(lamp,))
    assert p.capture_terms.specular and p.capture_terms.attenuation
    assert plan(["A2.2"]).capture_terms is None
    new = [Light("directional", np.ones(3), np.zeros(3), np.array([0, 0, -1.0]), np.zeros(3))]
    assert not plan(["A2.2"]).render_terms("A2.2", new).specular
    # A1.1 shades the neutral grey, whose ks is not 0.
    assert plan(["A1.1"]).render_terms("A1.1", new).specular


def test_plan_memory_of_the_thesis_sphere():
    tp = parameterization(uv_res=(15, 15), st_res=(30, 30))
    p = plan(["A1.1"], tp, silhouette=False)
    assert p.total_bytes == 2_025_000  # the thesis's 2.025 MB: rgb + depth + normal
    # The silhouette channel: 2 bytes (float16) per sample.
    assert plan(["A1.1"], tp).total_bytes == 2_025_000 + 2 * 15 * 15 * 30 * 30
    assert p.n_rays == 15 * 15 * 30 * 30
    assert plan(["A1.1"], tp, prefilter=3).n_rays == 15 * 15 * 30 * 30 * 81
    assert "2.025 MB" in p.describe()


def test_plan_rejects_bad_requests():
    with pytest.raises(SceneError, match="unknown method 'A9'"):
        plan(["A9"])
    with pytest.raises(SceneError, match="expected at least one method"):
        plan([])
    with pytest.raises(SceneError, match="unknown channel 'alpha'"):
        plan(["A0"], extra_channels=["alpha"])
    with pytest.raises(SceneError, match="prefilter: expected a positive integer"):
        plan(["A0"], prefilter=0)


def centre_line_depth(tp, z_surface):
    _, d = tp.coords_to_lines(tp.sample_index_grid() + 0.5)
    return ((4.0 - z_surface) / -d[:, 2]).reshape(tp.shape)


@pytest.mark.parametrize("k", [1, 2])
def test_plane_depth_normal_coverage_radiance_are_exact(k):
    tp = parameterization()
    p = plan(["A0", "A1.2"], tp, prefilter=k, ambient=(0.01, 0.02, 0.03),
             background=(0.2, 0.2, 0.2))
    lf = build_lightfield(p, [quad(-3, 3, -3, 3, 0.0)])
    np.testing.assert_allclose(lf.uv_depth().reshape(tp.shape), centre_line_depth(tp, 0.0),
                               rtol=1e-6)
    np.testing.assert_array_equal(lf.channels["normal"].reshape(-1, 3),
                                  np.tile([0, 0, 127], (tp.n_samples, 1)))
    assert np.all(lf.channels["object"] == 0)
    if k > 1:
        assert np.all(lf.channels["coverage"] == 255)
    colour = 0.7 * MAT.color + np.array([0.01, 0.02, 0.03])
    np.testing.assert_array_equal(lf.channels["radiance"].reshape(-1, 3),
                                  np.tile(encode_srgb8(colour), (tp.n_samples, 1)))
    np.testing.assert_array_equal(lf.channels["kd"].reshape(-1, 3),
                                  np.tile(encode_srgb8(0.7 * MAT.color), (tp.n_samples, 1)))


def test_depth_is_signed_for_surfaces_behind_the_uv_plane():
    tp = parameterization()
    lf = build_lightfield(plan(["A2.2"], tp), [quad(-40, 40, -40, 40, 5.0)])
    depth = lf.uv_depth().reshape(tp.shape)
    np.testing.assert_allclose(depth, centre_line_depth(tp, 5.0), rtol=1e-6)
    assert np.all(depth < 0)


def test_front_surface_is_not_averaged_with_a_farther_one():
    tp = parameterization(st_res=(6, 6))
    near = quad(-3, 0.0, -3, 3, 0.0, "near")  # x < 0 only
    far = quad(-9, 9, -9, 9, -1.0, "far")
    p = plan(["A1.2"], tp, materials=(MAT, MAT), prefilter=3)
    lf = build_lightfield(p, [near, far])
    obj = lf.channels["object"]
    depth = lf.uv_depth().reshape(tp.shape)
    d_near, d_far = centre_line_depth(tp, 0.0), centre_line_depth(tp, -1.0)
    on_near = obj == 0
    assert on_near.any() and (obj == 1).any()
    np.testing.assert_allclose(depth[on_near], d_near[on_near], rtol=1e-6)
    np.testing.assert_allclose(depth[obj == 1], d_far[obj == 1], rtol=1e-6)
    # Some bundles straddle the near quad's edge: part of their lines hit it,
    # the others the far quad; they report the near surface only.
    o, d = tp.sample_lines(tp.sample_index_grid(), 3, 3)
    x0 = o[:, 0] + (0.0 - o[:, 2]) / d[:, 2] * d[:, 0]
    frac = (x0 < 0).reshape(-1, 81).mean(axis=1).reshape(tp.shape)
    straddle = (frac > 0) & (frac < 1)
    assert straddle.sum() > 10
    assert np.all(obj[straddle] == 0)
    np.testing.assert_allclose(depth[straddle], d_near[straddle], rtol=1e-6)
    assert np.all(lf.channels["coverage"] == 255)


def test_empty_samples_hold_the_sentinel_and_nothing_is_nan():
    tp = parameterization()
    p = plan(["A0", "A1.2", "A2.3"], tp, prefilter=2, background=(0.1, 0.2, 0.3))
    lf = build_lightfield(p, [quad(-0.5, 0.5, -0.5, 0.5, 0.0)])
    empty = lf.channels["coverage"] == 0
    assert empty.any() and (~empty).any()
    assert np.all(lf.channels["depth"][empty] == np.float32(DEPTH_EMPTY))
    assert np.all(lf.channels["normal"][empty] == 0)
    assert np.all(lf.channels["object"][empty] == -1)
    np.testing.assert_array_equal(lf.channels["radiance"][empty],
                                  np.broadcast_to(encode_srgb8([0.1, 0.2, 0.3]),
                                                  (empty.sum(), 3)))
    for a in lf.channels.values():
        assert np.all(np.isfinite(a.astype(np.float64)))


def test_unrequested_channels_are_neither_computed_nor_stored(monkeypatch, tmp_path):
    p = plan(["A2.2"])
    called = []

    def forbidden(name):
        def f(*args, **kw):
            called.append(name)
            raise AssertionError(f"{name} computed")
        return f

    for c in set(CHANNELS) - set(p.channels):
        monkeypatch.setitem(lfm.CHANNEL_BUILDERS, c, forbidden(c))
    monkeypatch.setattr(lfm.build, "shade", forbidden("shade"))
    lf = build_lightfield(p, [quad(-3, 3, -3, 3, 0.0)])
    assert not called
    assert set(lf.channels) == {"kd", "depth", "object", "silhouette"}
    lf.save(tmp_path / "f.zarr", "h")
    back = LightField.load(tmp_path / "f.zarr", "h")
    assert set(back.channels) == {"kd", "depth", "object", "silhouette"}
    assert not (tmp_path / "f.zarr" / "normal").exists()
    assert not (tmp_path / "f.zarr" / "radiance").exists()


def test_store_round_trip_keeps_every_channel(tmp_path):
    p = plan(["A0", "A1.2"], prefilter=2)
    lf = build_lightfield(p, [quad(-0.8, 0.8, -0.8, 0.8, 0.0)])
    report = lf.save(tmp_path / "lf.zarr", "abc")
    back = LightField.load(tmp_path / "lf.zarr", "abc")
    assert report.ratio > 1.0
    for c, a in lf.channels.items():
        np.testing.assert_array_equal(back.channels[c], a)
    assert back.twoplane.shape == lf.twoplane.shape
    np.testing.assert_allclose(back.twoplane.uv.corner, lf.twoplane.uv.corner)


def test_hdr_radiance_is_float16_and_clipped_below_its_limit():
    blaze = Light("directional", np.full(3, 1e9), np.zeros(3), np.array([0.0, 0.0, -1.0]),
                  np.zeros(3), role="capture")
    dim = Light("directional", np.full(3, 1e-3), np.zeros(3), np.array([0.0, 0.0, -1.0]),
                np.zeros(3), role="capture")
    for lt, want in ((blaze, FLOAT16_MAX), (dim, 0.7 * 0.8e-3)):
        p = plan(["A0"], lights=(lt,), hdr=True)
        lf = build_lightfield(p, [quad(-3, 3, -3, 3, 0.0)])
        rad = lf.channels["radiance"]
        assert rad.dtype == np.float16 and np.all(np.isfinite(rad))
        np.testing.assert_allclose(rad[..., 0].astype(float), want, rtol=1e-3)


def test_view_equals_ray_coords_on_camera_rays():

    tp = parameterization()
    for cam in (Camera.create((0.3, -0.2, 8.0), (0, 0, 0), size=(64, 48)),
                Camera.create((2.0, 1.0, 6.0), (0, 0, 0.5), view_angle=60, size=(40, 40)),
                # between the planes, looking at st: uv is behind the camera
                Camera.create((0.1, 0.2, 2.0), (0, 0, 0), view_angle=60, size=(24, 24))):
        view = view_of(tp, cam)
        o, d, _ = cam.rays(1)
        coords, valid = tp.ray_coords(o, d)
        np.testing.assert_array_equal(view.inside, valid)
        np.testing.assert_allclose(view.coords, coords[valid], atol=1e-9)
        np.testing.assert_allclose(view.direction, d[valid], atol=1e-12)
        assert valid.any()
    # A camera looking along the planes sees no overlap, and nothing is NaN.
    grazing = Camera.create((-10.0, 0.0, 0.5), (10.0, 0.0, 0.5), view_up=(0, 0, 1),
                            view_angle=1e-3, size=(16, 16))
    view = view_of(tp, grazing)
    assert not view.inside.any() and np.all(np.isfinite(view.coords))


@settings(max_examples=60, deadline=None)
@given(coords=st.lists(st.tuples(st.floats(0.5, 3.5), st.floats(0.5, 3.5),
                                 st.floats(0.5, 7.5), st.floats(0.5, 7.5)),
                       min_size=1, max_size=20),
       filt=st.sampled_from(["none", "uv", "st", "uvst"]),
       slope=st.tuples(*[st.floats(-3, 3)] * 4))
def test_filters_reproduce_linear_functions_between_sample_centres(coords, filt, slope):
    shape = (4, 4, 8, 8)
    c = np.array(coords)
    idx, w = neighbours(c, shape, filt)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert np.all(w >= 0)
    centres = np.stack(np.unravel_index(np.arange(np.prod(shape)), shape), axis=1) + 0.5
    f = centres @ np.array(slope)
    got = blend(f[:, None], idx, w)[:, 0]
    # Bilinear axes reproduce the linear function, nearest axes snap to the
    # sample centre.
    snapped = c.copy()
    if filt in ("none", "st"):
        snapped[:, :2] = np.floor(c[:, :2]) + 0.5
    if filt in ("none", "uv"):
        snapped[:, 2:] = np.floor(c[:, 2:]) + 0.5
    np.testing.assert_allclose(got, snapped @ np.array(slope), atol=1e-9)


def test_resampled_depth_of_a_plane_is_exact_along_sample_lines():
    tp = parameterization()
    lf = build_lightfield(plan(["A1.1"], tp), [quad(-3, 3, -3, 3, 0.0)])
    cam = Camera.create((0.2, 0.1, 9.0), (0, 0, 0), size=(32, 32), view_angle=20)
    view = view_of(tp, cam)
    for filt in ("none", "uvst"):
        depth, ok = resample_channel(lf, view, "depth", filt)
        assert ok.all() and np.all(np.isfinite(depth))
        normal, ok = resample_channel(lf, view, "normal", filt)
        np.testing.assert_allclose(normal, np.tile([0, 0, 1.0], (len(normal), 1)))


def test_plan_from_the_bundled_sphere_scene():
    from vizlf.cli._common import resolve_scene
    from vizlf.scene import load_scene

    scene = load_scene(resolve_scene("sphere"))
    p = plan_from_scene(scene)
    assert p.methods == ("A0", "A1.1", "A1.2", "A2.1", "A2.2")
    assert p.shape == (15, 15, 30, 30)
    assert p.channels == ("radiance", "kd", "depth", "normal", "object", "silhouette")
    assert plan_from_scene(scene, "A2.2").channels == ("kd", "depth", "object", "silhouette")


@pytest.mark.parametrize("eye, target", [((0, 0, 3.0), (0, 0, 6.0)),  # from between, at uv
                                         ((0, 0, 9.0), (0, 0, 12.0)),  # beyond uv, away
                                         ((0, 0, -2.0), (0, 0, -5.0))])  # beyond st, away
def test_camera_looking_away_from_the_field_sees_nothing(eye, target):
    # lightfield-1: every line through the camera crosses both rectangles,
    # but the rays do not reach st in front of the camera after uv.
    from vizlf.relighting import Illumination, relight

    tp = parameterization()
    lf = build_lightfield(plan(["A0", "A2.2"], tp), [quad(-3, 3, -3, 3, 0.0)])
    away = Camera.create(eye, target, (0, 1, 0), 30.0, (8, 8))
    o, d, _ = away.rays(1)
    assert tp.line_coords(o, d)[1].any()
    assert not view_of(tp, away).inside.any()
    il = Illumination((MAT,), np.zeros(3), (SUN,), np.zeros(3))
    for method in ("A0", "A2.2"):
        res = relight(method, lf, away, [SUN], il, filter="uvst")
        assert not res.mask.any() and np.all(res.image == 0.0)


def _edit_root(path, edit):
    import json

    meta = json.loads((path / "zarr.json").read_text())
    edit(meta["attributes"])
    (path / "zarr.json").write_text(json.dumps(meta))


def test_tampered_root_metadata_is_rebuilt_never_used(tmp_path):
    # store-1: the stored twoplane drives every view; a file whose params
    # were edited must not be reused with the wrong geometry.
    from vizlf import store
    from vizlf.errors import FieldFileError
    from vizlf.lightfield import load_or_build_lightfield

    p = plan(["A0"])
    meshes = [quad(-3, 3, -3, 3, 0.0)]
    path = tmp_path / "lf.zarr"
    lf, _, built = load_or_build_lightfield(p, meshes, path, "h")
    assert built

    def wider(a):
        a["params"]["twoplane"]["st"]["width"] = 5.0

    _edit_root(path, wider)
    lf2, report, built = load_or_build_lightfield(p, meshes, path, "h")
    assert built and "root metadata is corrupted" in report.reason
    assert lf2.twoplane.st.width == lf.twoplane.st.width == 3.0

    # Even with a matching checksum, a parameterization that does not fit
    # the arrays is refused at load (the kernels index by its shape), and
    # parameters other than the plan's are rebuilt.
    def finer(a):
        a["params"]["twoplane"]["st"]["resolution"] = [60, 60]
        a.pop(store.ATTRS_DIGEST)
        a[store.ATTRS_DIGEST] = store._attrs_sha256(a)

    _edit_root(path, finer)
    with pytest.raises(FieldFileError, match=r"array 'radiance' of shape \(4, 4, 8, 8, 3\) "
                                             r"does not fit the stored parameterization"):
        LightField.load(path)
    _, report, built = load_or_build_lightfield(p, meshes, path, "h")
    assert built and "does not fit" in report.reason

    def other_background(a):
        a["params"]["background"] = [1.0, 0.0, 0.0]
        a.pop(store.ATTRS_DIGEST)
        a[store.ATTRS_DIGEST] = store._attrs_sha256(a)

    _edit_root(path, other_background)
    lf3, report, built = load_or_build_lightfield(p, meshes, path, "h")
    assert built and "differ from the plan" in report.reason
    np.testing.assert_array_equal(lf3.background, 0.0)
    assert not load_or_build_lightfield(p, meshes, path, "h")[2]


@pytest.mark.parametrize("u", [1e19, 1e300, -1e300, -1e19, 2.5, -0.7])
@pytest.mark.parametrize("filt", ["none", "uv", "uvst"])
def test_far_coordinates_take_the_border_samples(u, filt):
    # lightfield-4: the float floor overflowed the int index before the clamp.
    from vizlf.lightfield import resample

    shape = (2, 2, 2, 2)
    c = np.array([[u, 0.5, 0.5, 1.5]])
    border = np.array([[min(max(u, 0.25), 1.75), 0.5, 0.5, 1.5]])
    idx, w = neighbours(c, shape, filt)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert np.all((idx >= 0) & (idx < 16))
    f = np.arange(16.0)[:, None] * 3.0
    want = blend(f, *neighbours(border, shape, filt))
    np.testing.assert_allclose(blend(f, idx, w), want)
    np.testing.assert_allclose(resample(f, c, shape, filt), want)


@pytest.mark.parametrize("u", [np.inf, -np.inf, np.nan])
def test_non_finite_coordinates_are_rejected(u):
    from vizlf.errors import VizlfError
    from vizlf.lightfield import resample

    c = np.array([[0.5, 0.5, 0.5, 0.5], [u, 0.5, 0.5, 0.5]])
    with pytest.raises(VizlfError, match="coords: contains NaN or inf"):
        neighbours(c, (2, 2, 2, 2), "uvst")
    with pytest.raises(VizlfError, match="coords: contains NaN or inf"):
        resample(np.ones((16, 1)), c, (2, 2, 2, 2), "none")


class _NumpyWithoutZeros:
    """numpy as one module sees it, except that ``zeros`` (the allocation of
    a field's channels) fails the test."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def zeros(*a, **kw):
        raise AssertionError("allocated")


def test_builds_beyond_the_memory_limit_are_refused_before_allocating(monkeypatch):
    # lightfield-2: 1000^4 samples (2,794 GiB of radiance) went to np.zeros,
    # and a prefilter of k = 100 puts 1e8 lines of one sample in a chunk.
    # The channels are allocated in vizlf.lightfield.build: its name ``np``
    # is patched (numpy itself is not), and tracemalloc sees any other
    # allocation, by any module, while the builds are refused.
    import tracemalloc

    from vizlf.errors import MemoryLimitError

    monkeypatch.setattr(lfm.build, "np", _NumpyWithoutZeros())
    meshes = [quad(-3, 3, -3, 3, 0.0)]
    tracemalloc.start()
    try:
        huge = plan(["A0"], parameterization((1000, 1000), (1000, 1000)))
        assert huge.total_bytes == 3 * 10**12
        with pytest.raises(MemoryLimitError, match=r"light field build needs about 2,794\.3 GiB "
                                                   r"\(2,794\.0 GiB of channels for "
                                                   r"1,000,000,000,000 samples"):
            build_lightfield(huge, meshes)
        fine = plan(["A0"], prefilter=100)
        assert fine.chunk_rays == 10**8
        with pytest.raises(MemoryLimitError, match="for 100,000,000 lines per chunk"):
            build_lightfield(fine, meshes)
        small = plan(["A0"])
        with pytest.raises(MemoryLimitError, match="above the limit of 1,000 B;"):
            build_lightfield(small, meshes, memory_limit=1000)
        with pytest.raises(VizlfError, match="memory_limit: expected a finite positive"):
            build_lightfield(small, meshes, memory_limit=-1)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # Imports and plans take about a MiB; the refused builds would take
    # 2,794 GiB and at least 10**8 bytes (one per line of the chunk).
    assert peak < 32 * 2**20, peak
    monkeypatch.undo()
    assert lfm.build.np is np
    assert build_lightfield(small, meshes, memory_limit=small.build_bytes).shape == small.shape


def test_indices_outside_the_values_are_refused_before_the_kernels():
    # lightfield-5: the compiled kernels do not check their reads (10**7 gave
    # a segmentation fault, a mismatched parameterization NaN pixels).
    from vizlf.lightfield import render_samples, resample

    v = np.ones((4, 3))
    with pytest.raises(VizlfError, match=r"idx: sample indices must be in \[0, 4\), "
                                         r"got 10000000"):
        blend(v, np.array([[10**7, 3]]), np.array([[0.5, 0.5]]))
    with pytest.raises(VizlfError, match=r"idx: sample indices must be in \[0, 4\), got -1"):
        blend(v, np.array([[-1, 3]]), np.array([[0.5, 0.5]]))
    with pytest.raises(VizlfError, match="idx, w: expected two"):
        blend(v, np.array([[0, 3]]), np.array([[1.0]]))
    np.testing.assert_allclose(blend(v, np.array([[0, 3]]), np.array([[0.5, 0.5]])), 1.0)
    with pytest.raises(VizlfError, match=r"values: expected 16 rows \(one per sample of "
                                         r"\(2, 2, 2, 2\)\), got shape \(4, 3\)"):
        resample(v, np.full((1, 4), 0.5), (2, 2, 2, 2), "uvst")
    tp = parameterization()
    cam = Camera.create((0.3, -0.2, 8.0), (0, 0, 0), size=(8, 8))
    with pytest.raises(VizlfError, match="values: expected 1024 rows"):
        render_samples(tp, cam, v, "none", (0, 0, 0))
    with pytest.raises(VizlfError, match="values: expected 3, 4 or 5 columns, got 2"):
        render_samples(tp, cam, np.ones((1024, 2)), "none", (0, 0, 0))
