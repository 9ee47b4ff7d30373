"""The stored silhouette channel (each sample's signed distance to its uv
view's silhouette, located at build time with Embree rays) against closed
forms: a straight edge's projection and a sphere's outline cone, and
against the render-time estimate it replaces."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

from vizlf.errors import VizlfError
from vizlf.geometry.mesh import sphere
from vizlf.geometry.raycast import RayCaster
from vizlf.geometry.twoplane import Rectangle, TwoPlane
from vizlf.lightfield import (LightField, build_lightfield, plan_from_scene, plan_lightfield,
                              silhouette_samples)
from vizlf.lightfield.silhouette import SILHOUETTE_RANGE, silhouette_alpha, uv_sample_frame
from vizlf.shading import Light, Material

from tests._support import quad

RED = Material(np.array([0.9, 0.2, 0.1]), ka=0.1, kd=0.8, ks=0.0)
CAPTURE = (Light("point", np.array([0.9, 0.9, 0.9]), np.array([1.0, 2.0, 8.0]), np.zeros(3),
                 np.zeros(3), role="capture"),)


def build(meshes, tp, **kw):
    return build_lightfield(plan_lightfield(tp, [RED] * len(meshes), CAPTURE,
                                            methods=["A2.2"], **kw), meshes)


def render_time(lf) -> np.ndarray:
    """The render-time estimate's distances (Green 2007 from three hit
    points), for the same field without its stored channel."""
    bare = LightField(lf.twoplane, {c: v for c, v in lf.channels.items() if c != "silhouette"},
                      lf.params)
    return (silhouette_alpha(bare).reshape(lf.shape) - 0.5) * 2.0


def st_centres(tp) -> np.ndarray:
    """(ns, nt, 3) world positions of the st sample centres."""
    st = tp.st
    s, t = np.meshgrid(np.arange(st.resolution[0]) + 0.5, np.arange(st.resolution[1]) + 0.5,
                       indexing="ij")
    return (st.corner + s[..., None] * st.axis_a * st.sample_size[0]
            + t[..., None] * st.axis_b * st.sample_size[1])


def uv_centre(tp, iu, iv) -> np.ndarray:
    f = uv_sample_frame(tp)
    return f[0] + (iu + 0.5) * f[1] + (iv + 0.5) * f[2]


def inner(d, border=2):
    """Samples within 1.4 of the outline and ``border`` samples inside the
    st grid (the stored contour ends at the grid's last sample centres)."""
    sel = np.abs(d) < 1.4
    sel[:border] = sel[-border:] = False
    sel[:, :border] = sel[:, -border:] = False
    return sel


def errors_against(lf, exact):
    """|stored - exact| and |estimate - exact| (the estimate's distances
    stop at 1) over every uv view's :func:`inner` samples, where
    ``exact(iu, iv, O, X)`` is the (ns, nt) closed-form signed distance of
    view ``(iu, iv)`` (uv centre ``O``, st centres ``X``)."""
    X = st_centres(lf.twoplane)
    estimate = render_time(lf)
    stored_err, estimate_err = [], []
    for iu in range(lf.shape[0]):
        for iv in range(lf.shape[1]):
            d = exact(iu, iv, uv_centre(lf.twoplane, iu, iv), X)
            sel = inner(d)
            assert np.array_equal(lf.channels["silhouette"][iu, iv][sel] > 0, d[sel] > 0)
            stored_err.append(np.abs(lf.channels["silhouette"][iu, iv] - d)[sel])
            estimate_err.append(np.abs(estimate[iu, iv] - np.clip(d, -1, 1))[sel])
    return np.concatenate(stored_err), np.concatenate(estimate_err)


def test_stored_distances_are_exact_at_a_straight_edge():
    # A plane at z = 0 covering x <= 0.3, the st grid turned 25 degrees so
    # the edge is oblique to its rows.  Seen from a uv centre O, the edge
    # projects onto st (z = 0.5) as the line x = O_x + (0.3 - O_x) 5.5 / 6:
    # every sample's signed distance to it is known in closed form.
    c, s = np.cos(np.radians(25.0)), np.sin(np.radians(25.0))
    uv = Rectangle.create((0, 0, 6.0), (0, 0, 1), (s, c, 0), 8.0, 8.0, (3, 3))
    st = Rectangle.create((0, 0, 0.5), (0, 0, 1), (s, c, 0), 3.0, 3.0, (16, 16))
    tp = TwoPlane(uv, st, "oblique")
    lf = build([quad(-10, 0.3, -10, 10, 0.0)], tp)

    def exact(iu, iv, O, X):
        x_edge = O[0] + (0.3 - O[0]) * (O[2] - 0.5) / O[2]
        return (x_edge - X[..., 0]) / st.sample_size[0]

    stored, estimate = errors_against(lf, exact)
    assert stored.size > 200
    # Bisection to 2^-11, float16 storage: exact to 0.002 of a sample; the
    # circle through three collinear points does not exist, so the
    # estimate falls back half-way (off by up to half a sample).
    assert stored.max() < 0.002, stored.max()
    assert estimate.max() > 0.3, estimate.max()


def test_stored_distances_follow_a_spheres_outline():
    # The unit sphere seen from a uv centre O at distance L: its outline is
    # the circle of tangency points (centre O / L^2, radius sqrt(1 - 1/L^2),
    # perpendicular to O), projected from O onto st.  Distances to a dense
    # polyline of it; sign from whether the sample's centre line meets the
    # sphere (distance of the line to the centre below 1).
    m = [sphere(radius=1.0, resolution=128)]
    tp = TwoPlane.facing(m[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                         uv_resolution=(3, 3), st_resolution=(24, 24))
    lf = build(m, tp)
    st = tp.st

    def exact(iu, iv, O, X):
        L = np.linalg.norm(O)
        w = O / L
        a = np.cross(w, [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(w, a)

        def outline(theta):
            T = w / L + np.sqrt(1 - 1 / L**2) * (np.cos(theta)[..., None] * a
                                                  + np.sin(theta)[..., None] * b)
            k = ((st.centre - O) @ st.normal) / ((T - O) @ st.normal)
            return O + k[..., None] * (T - O)

        # Nearest of 2,000 outline points, then refined to 1/100 of their
        # spacing around it.
        P = X.reshape(-1, 1, 3)
        coarse = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
        near = coarse[np.linalg.norm(P - outline(coarse)[None], axis=-1).argmin(axis=1)]
        fine = near[:, None] + np.linspace(-1, 1, 201)[None] * (2 * np.pi / 2000)
        D = np.linalg.norm(P - outline(fine), axis=-1).min(axis=1)
        D = D.reshape(X.shape[:2]) / st.sample_size[0]
        u = (X - O) / np.linalg.norm(X - O, axis=-1, keepdims=True)
        meets = np.linalg.norm(np.cross(-O, u), axis=-1) < 1.0
        return np.where(meets, D, -D)

    stored, estimate = errors_against(lf, exact)
    rms = {"stored": float(np.sqrt(np.mean(stored**2))),
           "estimate": float(np.sqrt(np.mean(estimate**2)))}
    assert stored.size > 500
    # Measured: stored max 0.027, rms 0.012 (the contour's chords across a
    # curved outline); the render-time estimate's rms 0.115, max 0.42.
    assert stored.max() < 0.04 and rms["stored"] < 0.02, (stored.max(), rms)
    assert rms["estimate"] > 5 * rms["stored"], rms


def knot_a0_masks(scene, caster, fields):
    """A0's masks with the depth reconstruction, uvst, of each field of
    ``fields`` (name -> LightField) in three of the knot's frames at
    128 x 128: ``(name, mask, Embree's hits, the planes' overlap)``."""
    from vizlf.relighting import RelightOptions, relight

    cams = scene.cameras()
    for cam in (cams[0], cams[18], cams[35]):
        cam = cam.with_size((128, 128))
        o, d, _ = cam.rays(1)
        truth = caster.cast(o, d).hit.reshape(128, 128)
        for name, f in fields.items():
            res = relight("A0", f, cam, [], None, filter="uvst",
                          options=RelightOptions(reconstruction="depth"))
            yield name, res.mask, truth, res.inside


def test_stored_silhouette_lowers_the_knots_coverage_mismatch():
    # A0 with the depth reconstruction on the knot's thin tube (12 x 12 uv,
    # 48 x 48 st), three frames at 128 x 128: pixels that are object in one
    # image only (the light field's mask against Embree's hits).
    from vizlf.scene import load_scene

    scene = load_scene("knot", {"parameterizations[0].uv.resolution": [12, 12]})
    plan = plan_from_scene(scene, ["A0"], reconstruction="depth")
    assert "silhouette" in plan.channels
    caster = RayCaster(scene.meshes)
    lf = build_lightfield(plan, scene.meshes, caster=caster)
    bare = LightField(lf.twoplane, {c: v for c, v in lf.channels.items() if c != "silhouette"},
                      lf.params)
    mismatch = {"stored": [], "estimate": []}
    # Inside the planes' overlap (outside it both miss the same).
    for name, mask, truth, inside in knot_a0_masks(scene, caster, {"stored": lf,
                                                                   "estimate": bare}):
        mismatch[name].append(((mask != truth) & inside).sum() / ((mask | truth) & inside).sum())
    caster.close()
    # Measured 3.5 / 3.1 / 2.6 % against 4.0 / 3.7 / 3.8 %.
    assert np.mean(mismatch["stored"]) < 0.9 * np.mean(mismatch["estimate"]), mismatch
    assert all(s < e for s, e in zip(mismatch["stored"], mismatch["estimate"])), mismatch


def test_a_field_without_the_channel_keeps_the_render_time_estimate(tmp_path):
    m = [sphere(radius=1.0, resolution=64)]
    tp = TwoPlane.facing(m[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                         uv_resolution=(2, 2), st_resolution=(12, 12))
    off = build(m, tp, silhouette=False)
    on = build(m, tp)
    assert "silhouette" not in off.channels and "silhouette" in on.channels
    np.testing.assert_array_equal(off.channels["depth"], on.channels["depth"])
    np.testing.assert_allclose(silhouette_alpha(off), render_time(on).reshape(-1) / 2 + 0.5,
                               atol=1e-6)
    # The stored one: every sample keeps its class, values within the range.
    sil = on.channels["silhouette"]
    assert np.array_equal(sil.reshape(-1) > 0, ~on.empty())
    assert np.abs(sil).max() <= SILHOUETTE_RANGE
    np.testing.assert_allclose(silhouette_alpha(on),
                               0.5 + sil.reshape(-1).astype(np.float32) / (2 * SILHOUETTE_RANGE),
                               atol=1e-7)
    on.save(tmp_path / "f.zarr", "h")
    np.testing.assert_array_equal(LightField.load(tmp_path / "f.zarr", "h")
                                  .channels["silhouette"], sil)


def test_the_silhouette_pass_needs_whole_st_images():
    m = [sphere(radius=1.0, resolution=32)]
    tp = TwoPlane.facing(m[0].bounds, (0, 0, 1), uv_distance=8, uv_scale=3.0,
                         uv_resolution=(2, 2), st_resolution=(6, 6))
    plan = plan_lightfield(tp, [RED], CAPTURE, methods=["A2.2"])
    idx = tp.sample_index_grid()
    depth = np.zeros(len(idx), np.float32)
    caster = RayCaster(m)
    try:
        with pytest.raises(VizlfError, match=r"silhouette: expected whole st images \(6x6 "
                                             r"samples each, in C order\), got 35 samples"):
            silhouette_samples(plan, caster, idx[1:36], depth[1:36])
        with pytest.raises(VizlfError, match=r"got 36 samples that are not"):
            silhouette_samples(plan, caster, idx[::-1][:36], depth[:36])
        assert silhouette_samples(plan, caster, idx[36:72], depth[36:72]).shape == (36,)
    finally:
        caster.close()


def test_a0_object_pixels_take_the_colour_of_their_covered_neighbours():
    # A uniformly coloured square (ambient only: every line that meets it
    # has the same radiance) on a dark background.  With the depth
    # reconstruction, a pixel A0 calls object shows that colour even at the
    # outline, where half its neighbours are empty samples holding the
    # background; the mean over all of them (what the other
    # reconstructions draw) is darker there.  Every pixel it does not call
    # object is background.
    from vizlf.geometry.camera import Camera
    from vizlf.relighting import RelightOptions, relight

    flat = Material(np.array([0.8, 0.6, 0.2]), ka=1.0, kd=0.0, ks=0.0)
    tp = TwoPlane(Rectangle.create((0, 0, 6.0), (0, 0, 1), (0, 1, 0), 8.0, 8.0, (4, 4)),
                  Rectangle.create((0, 0, 0.5), (0, 0, 1), (0, 1, 0), 3.0, 3.0, (16, 16)),
                  "slab")
    plan = plan_lightfield(tp, [flat], CAPTURE, methods=["A0"], ambient=(0.5, 0.5, 0.5),
                           background=tuple(BG_A0), extra_channels=["depth"])
    lf = build_lightfield(plan, [quad(-0.7, 0.6, -0.5, 0.8, 0.0)])
    colour = lf.colour_linear("radiance")[~lf.empty()]
    assert np.ptp(colour, axis=0).max() < 1e-6  # one colour on the square
    cam = Camera.create((0.3, -0.2, 5.0), (0, 0, 0), size=(96, 96), view_angle=30)
    res = relight("A0", lf, cam, [], None, filter="uvst",
                  options=RelightOptions(reconstruction="depth"))
    assert res.mask.sum() > 500
    np.testing.assert_allclose(res.image[res.mask], np.broadcast_to(colour[0], (int(res.mask.sum()), 3)),
                               atol=1e-6)
    # Every other pixel is background, as a relit view draws it outside its
    # mask (the exact image has no halo of square blended with background).
    np.testing.assert_allclose(res.image[~res.mask], np.broadcast_to(BG_A0, (int((~res.mask).sum()), 3)),
                               atol=1e-12)
    # The thesis reconstruction's mean over every neighbour: darker at the
    # edge, and a halo outside it.
    thesis = relight("A0", lf, cam, [], None, filter="uvst")
    assert (np.abs(thesis.image[thesis.mask] - colour[0]).max(axis=1) > 0.05).sum() > 20
    assert (np.abs(thesis.image[~thesis.mask] - BG_A0).max(axis=1) > 0.05).sum() > 20


BG_A0 = np.array([0.05, 0.05, 0.1])


def _bilinear_sign(channel_view, a, b):
    """Whether the bilinear interpolation of one view's stored values at
    continuous st coordinates ``(a, b)`` (sample centres at +1/2) is at
    least 0: the coverage test (at least 1/2)."""
    x, y = a - 0.5, b - 0.5
    i, j = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - i, y - j
    v = channel_view.astype(np.float64)
    return ((1 - fx) * (1 - fy) * v[i, j] + fx * (1 - fy) * v[i + 1, j]
            + (1 - fx) * fy * v[i, j + 1] + fx * fy * v[i + 1, j + 1]) >= 0


def test_fitted_values_put_a_concave_corner_where_the_scene_has_it(monkeypatch):
    # Two squares at z = 0 that leave the quadrant x > 0.3, y > 0.3 empty: a
    # concave corner of the object (the notch where one strand of a knot
    # crosses another).  The exact distances to the contour have a kink
    # along the notch's bisector, which bilinear interpolation rounds off:
    # it fills the notch (draws object where the lines miss).  Fitted to
    # the scene's signs, the interpolated edge cuts through the corner
    # instead, as much inside as outside.  Truth in
    # closed form: the line from O through an st point X meets z = 0 at
    # O + (X - O) O_z / (O_z - 0.5).
    from vizlf.lightfield import silhouette

    c, s = np.cos(np.radians(25.0)), np.sin(np.radians(25.0))
    uv = Rectangle.create((0, 0, 6.0), (0, 0, 1), (s, c, 0), 8.0, 8.0, (3, 3))
    st = Rectangle.create((0, 0, 0.5), (0, 0, 1), (s, c, 0), 3.0, 3.0, (16, 16))
    tp = TwoPlane(uv, st, "oblique")
    meshes = [quad(-10, 0.3, -10, 10, 0.0), quad(0.3, 10, -10, 0.3, 0.0)]
    fitted = build(meshes, tp)
    monkeypatch.setattr(silhouette, "SILHOUETTE_FIT_ROUNDS", 0)
    exact = build(meshes, tp)
    assert not np.array_equal(fitted.channels["silhouette"], exact.channels["silhouette"])
    rng = np.random.default_rng(1)
    counts = {"fitted": np.zeros(2, int), "exact": np.zeros(2, int)}
    for iu in range(3):
        for iv in range(3):
            O = uv_centre(tp, iu, iv)
            # The corner (0.3, 0.3, 0) projected from O onto st, in st
            # sample coordinates; points within 2 samples of it.
            k = (O[2] - 0.5) / O[2]
            corner = O + (np.array([0.3, 0.3, 0.0]) - O) * k
            ab = st.to_coords(corner[None])[0]
            pts = ab + rng.uniform(-2, 2, (4000, 2))
            ok = (pts >= 1).all(axis=1) & (pts < 15).all(axis=1)
            pts = pts[ok]
            X = (st.corner + pts[:, :1] * st.axis_a * st.sample_size[0]
                 + pts[:, 1:] * st.axis_b * st.sample_size[1])
            P = O + (X - O) * (O[2] / (O[2] - 0.5))
            truth = (P[:, 0] <= 0.3) | (P[:, 1] <= 0.3)
            for name, f in (("fitted", fitted), ("exact", exact)):
                drawn = _bilinear_sign(f.channels["silhouette"][iu, iv], pts[:, 0], pts[:, 1])
                counts[name] += [(drawn & ~truth).sum(), (~drawn & truth).sum()]
    out_e, in_e = counts["exact"]
    out_f, in_f = counts["fitted"]
    # Measured (points drawn object that miss, background that hit): exact
    # 506 / 0, all outward; fitted 278 / 184.  Four values per cell cannot
    # make a corner inside it: the fit balances the error, it cannot remove it.
    assert out_e > 4 * max(in_e, 1), counts
    assert out_f < 2 * in_f and in_f < 2 * out_f, counts
    assert out_f + in_f < 0.95 * (out_e + in_e), counts


@settings(max_examples=30, deadline=None)
@given(seed=hst.integers(0, 2 ** 31 - 1), discs=hst.integers(1, 6),
       radius=hst.floats(0.3, 4.0), ns=hst.integers(2, 9))
def test_edge_distances_are_bounded_keep_each_samples_side_and_fit_each_view_alone(
        seed, discs, radius, ns):
    # Random scenes in st (discs of st samples, seen the same from every
    # uv sample): any pattern of empty samples, lines that graze a disc,
    # discs smaller than a sample, views with no edge.  The stored values
    # are finite, within the range, on their sample's side, and a view's
    # values do not depend on the other views it is computed with (the
    # build's blocks of views give the same bits).
    from vizlf.lightfield.silhouette import edge_distances

    rng = np.random.default_rng(seed)
    uv = Rectangle.create((0, 0, 6.0), (0, 0, 1), (0, 1, 0), 4.0, 4.0, (2, 2))
    st_ = Rectangle.create((0, 0, 0.5), (0, 0, 1), (0, 1, 0), 3.0, 3.0, (ns, ns + 1))
    tp = TwoPlane(uv, st_, "slab")
    centres = rng.uniform(0, ns + 1, (discs, 2))
    r = rng.uniform(0.05, radius, discs)

    def hit_lines(o, d):
        k = (st_.centre - o) @ st_.normal / (d @ st_.normal)
        ab = st_.to_coords(o + k[:, None] * d)
        return (np.linalg.norm(ab[:, None] - centres[None], axis=-1) < r).any(axis=1)

    views = np.indices((2, 2)).reshape(2, -1).T
    idx = np.column_stack([np.repeat(views, ns * (ns + 1), axis=0),
                           np.tile(np.indices((ns, ns + 1)).reshape(2, -1).T, (4, 1))])
    empty = ~hit_lines(*tp.coords_to_lines(idx + 0.5)).reshape(4, ns, ns + 1)
    d = edge_distances(tp, views, empty, hit_lines).astype(np.float64)
    assert np.isfinite(d).all() and np.abs(d).max() <= SILHOUETTE_RANGE
    assert np.array_equal(d > 0, ~empty)
    for v in range(4):
        alone = edge_distances(tp, views[v:v + 1], empty[v:v + 1], hit_lines)
        np.testing.assert_array_equal(alone[0], d[v].astype(np.float16))
    alpha = 0.5 + d / (2 * SILHOUETTE_RANGE)
    assert ((alpha >= 0) & (alpha <= 1)).all()


def test_fitted_values_lower_the_knots_misclassified_pixels_and_their_outward_lean(
        monkeypatch):
    # A0 with the depth reconstruction on the knot (its 24 x 24 uv, 48 x 48
    # st: at 12 x 12 the uv spacing's own error hides the change, 569 / 92
    # against 536 / 102; its build makes this test take ~10 s), three
    # frames at 128 x 128, against Embree's hits inside the planes'
    # overlap: pixels drawn object where the lines miss (outward) and
    # background where they hit (inward), with the fitted values and with
    # the exact distances (no fit rounds).
    from vizlf.lightfield import silhouette
    from vizlf.scene import load_scene

    scene = load_scene("knot", {})
    plan = plan_from_scene(scene, ["A0"], reconstruction="depth")
    caster = RayCaster(scene.meshes)
    fitted = build_lightfield(plan, scene.meshes, caster=caster)
    monkeypatch.setattr(silhouette, "SILHOUETTE_FIT_ROUNDS", 0)
    sil = silhouette_samples(plan, caster, plan.twoplane.sample_index_grid(),
                             fitted.channels["depth"].reshape(-1))
    exact = LightField(fitted.twoplane, {**fitted.channels,
                                         "silhouette": sil.reshape(fitted.shape)}, fitted.params)
    counts = {"fitted": np.zeros(2, int), "exact": np.zeros(2, int)}
    for name, mask, truth, inside in knot_a0_masks(scene, caster, {"fitted": fitted,
                                                                   "exact": exact}):
        counts[name] += [(mask & ~truth & inside).sum(), (~mask & truth & inside).sum()]
    caster.close()
    (out_e, in_e), (out_f, in_f) = counts["exact"], counts["fitted"]
    # Measured (outward, inward): exact 234 / 34, fitted 177 / 43.  The
    # remaining lean is not the st interpolation's (balanced per view).
    assert out_e + in_e > 1.1 * (out_f + in_f), counts
    assert out_f / in_f < 0.8 * out_e / in_e, counts
