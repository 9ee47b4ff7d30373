"""The viz-layer views: numbers first, then cached images (pytest-pyvista).

Refresh the reference images with
``python -m pytest tests/test_views.py --reset_image_cache`` after an
intended change, and look at them.
"""

import numpy as np
import pytest
import pyvista as pv

from vizlf.appstate import AppState
from vizlf.geometry.camera import Camera
from vizlf.geometry.twoplane import Rectangle
from vizlf.viz.channels import false_color_ids, field_channel_rgb, heat_rgb, scalar_to_rgb
from vizlf.viz.views import (ImageView, SceneView, SideView, SliceView, box_edges_polydata,
                             camera_frustum_polydata, grid_line_indices, image_polydata,
                             light_color, mosaic, mosaic_indices, rectangle_grid_polydata,
                             sample_bundle_polydata, st_slice, uv_slice)
from vizlf.viz.workbench import Workbench


@pytest.fixture(scope="module")
def bench(tiny_scene):
    wb = Workbench(tiny_scene)
    wb.build_visibility(2)
    wb.build_lightfield(0)
    yield wb
    wb.close()


def _lines(pd):
    return pd.lines.reshape(-1, 3)[:, 1:]


# -- numbers --------------------------------------------------------------
@pytest.mark.parametrize("res", [(1, 1), (3, 5), (16, 16)])
def test_rectangle_grid_has_one_line_per_sample_boundary(res):
    rect = Rectangle.create((0, 0, 1), (0, 0, 1), (0, 1, 0), 2.0, 3.0, res)
    pd = rectangle_grid_polydata(rect, max_lines=33)
    seg = _lines(pd)
    assert len(seg) == (res[0] + 1) + (res[1] + 1)
    # Every end point lies on the plane, inside the rectangle (edges included).
    coords = rect.to_coords(pd.points)
    np.testing.assert_allclose(pd.points[:, 2], 1.0)
    assert coords.min() > -1e-9
    assert np.all(coords[:, 0] <= res[0] + 1e-9) and np.all(coords[:, 1] <= res[1] + 1e-9)
    # Lines of constant a: both ends share a; there are na + 1 of them.
    a = coords[seg, 0]
    assert np.sum(np.isclose(a[:, 0], a[:, 1])) >= res[0] + 1


def test_fine_grids_are_thinned_but_keep_the_outline():
    idx = grid_line_indices(1000, 33)
    assert len(idx) <= 34 and idx[0] == 0 and idx[-1] == 1000
    assert np.all(np.diff(idx) > 0)
    rect = Rectangle.create((0, 0, 0), (0, 0, 1), (0, 1, 0), 1.0, 1.0, (1000, 7))
    assert len(_lines(rectangle_grid_polydata(rect, 33))) == len(idx) + 8


def test_frustum_apex_is_the_camera_and_corners_project_to_image_corners():
    cam = Camera.create((1, 2, 6), (0, 0, 0), (0, 1, 0), 40.0, (120, 80))
    pd = camera_frustum_polydata(cam, np.array([[-1, -1, -1], [1, 1, 1.0]]))
    np.testing.assert_allclose(pd.points[0], cam.position)
    pix, ok = cam.project(pd.points[1:])
    assert ok.all()
    np.testing.assert_allclose(pix, [[0, 0], [0, 120], [80, 120], [80, 0]], atol=1e-6)
    # Deep enough to reach the far corner of the box.
    depth = (pd.points[1:] - cam.position) @ cam.forward
    far = max((np.array([x, y, z]) - cam.position) @ cam.forward
              for x in (-1, 1) for y in (-1, 1) for z in (-1, 1))
    np.testing.assert_allclose(depth, far)
    assert len(_lines(pd)) == 8


def test_box_edges_are_twelve_unit_segments_per_box():
    boxes = np.array([[[0, 0, 0], [1, 1, 1]], [[2, 0, 0], [3, 1, 1]]], float)
    pd = box_edges_polydata(boxes)
    seg = _lines(pd)
    assert len(seg) == 24
    length = np.linalg.norm(pd.points[seg[:, 0]] - pd.points[seg[:, 1]], axis=1)
    np.testing.assert_allclose(length, 1.0)


def test_sample_bundle_lines_join_the_sample_cells(tiny_scene):
    tp = tiny_scene.parameterizations[0]
    pd = sample_bundle_polydata(tp, (1, 2, 3, 4), sub=3)
    seg = _lines(pd)
    assert len(seg) == 81
    a = tp.uv.to_coords(pd.points[seg[:, 0]])
    assert np.all(np.floor(a) == [1, 2])
    # The far ends continue past st; the line still crosses st cell (3, 4).
    o, d = pd.points[seg[:, 0]], pd.points[seg[:, 1]] - pd.points[seg[:, 0]]
    coords, valid = tp.line_coords(o, d)
    assert valid.all() and np.all(np.floor(coords[:, 2:]) == [3, 4])


def test_slices_and_mosaic_index_the_4d_field():
    rng = np.random.default_rng(0)
    field = rng.integers(0, 255, size=(4, 6, 7, 9, 3), dtype=np.uint8)
    assert uv_slice(field, 2, 5).shape == (4, 6, 3)
    np.testing.assert_array_equal(uv_slice(field, 2, 5), field[:, :, 2, 5])
    np.testing.assert_array_equal(st_slice(field, 3, 1), field[3, 1])
    img, fixed = mosaic(field, "uv")
    assert img.shape == (5 * 4, 5 * 6, 3) and fixed.shape == (5, 5, 2)
    np.testing.assert_array_equal(fixed[:, 0, 0], mosaic_indices(7))
    for i, j in [(0, 0), (2, 3), (4, 4)]:
        s, t = fixed[i, j]
        np.testing.assert_array_equal(img[4 * i:4 * (i + 1), 6 * j:6 * (j + 1)],
                                      field[:, :, s, t])
    img, fixed = mosaic(field, "st")
    assert img.shape == (5 * 7, 5 * 9, 3)
    u, v = fixed[1, 2]
    np.testing.assert_array_equal(img[7:14, 18:27], field[u, v])


def test_mosaic_indices_spread_and_stay_in_range():
    np.testing.assert_array_equal(mosaic_indices(10), [1, 3, 5, 7, 9])
    np.testing.assert_array_equal(mosaic_indices(3), [0, 0, 1, 2, 2])


def test_colour_maps():
    ids = np.array([-1, 0, 1, 2, 1000])
    rgb = false_color_ids(ids)
    assert rgb.dtype == np.uint8 and np.all(rgb[0] == 0)
    assert np.all(rgb[1:].max(axis=1) >= 64)
    assert len({tuple(c) for c in rgb[1:]}) == 4
    g = scalar_to_rgb(np.array([1.0, 2.0, 3.0, np.nan]), invert=True)
    assert list(g[:, 0]) == [255, 148, 40, 0]
    h = heat_rgb(np.array([0.0, 5.0, 10.0, 99.0]), np.array([1, 1, 1, 0], bool), 10.0)
    assert list(h[0]) == [0, 0, 0] and list(h[2]) == [255, 255, 255]
    assert list(h[3]) == [40, 40, 40]


def test_image_polydata_puts_a_right_and_b_up():
    rgb = np.zeros((3, 2, 3), np.uint8)
    rgb[2, 0] = (255, 0, 0)
    grid = image_polydata(rgb)
    assert grid.dimensions == (4, 3, 1)
    # Cell (a=2, b=0) is the one whose centre is at x=2.5, y=0.5.
    centre = grid.cell_centers().points[np.flatnonzero(grid.cell_data["rgb"][:, 0] == 255)]
    np.testing.assert_allclose(centre, [[2.5, 0.5, 0.0]])


def test_light_colour_is_scaled_to_one(tiny_scene):
    c = light_color(tiny_scene.lights[1])
    assert c.max() == pytest.approx(1.0) and np.all(c >= 0)


def test_field_channels_have_the_field_shape(bench, tiny_scene):
    shape = tiny_scene.parameterizations[0].shape
    lf, vis = bench.lightfield(0), bench.visibility_fields(2)[0]
    for name in ("radiance", "depth", "normal_x", "normal_y", "normal_z", "coverage",
                 "cells"):
        rgb = field_channel_rgb(name, lightfield=lf, visibility=vis)
        # coverage without a stored channel is "not empty" (one line per sample).
        stored = name in ("cells", "coverage") or name.split("_")[0] in lf.channels
        if not stored:  # the scene's methods (A0, A1.1) store no kd: nothing to show
            assert rgb is None, name
            continue
        assert rgb.shape == shape + (3,) and rgb.dtype == np.uint8, name
    # The workbench builds the scene's own light field (A0, A1.1): no kd.
    assert "kd" not in lf.channels
    assert field_channel_rgb("kd", lightfield=lf, visibility=vis) is None
    cells = field_channel_rgb("cells", visibility=vis)
    np.testing.assert_array_equal(np.all(cells == 0, axis=-1), vis.cells[..., 0] < 0)
    depth = field_channel_rgb("depth", lightfield=lf)
    empty = lf.empty().reshape(shape)
    assert np.all(depth[empty] == 0) and np.all(depth[~empty] >= 40)
    # One line per sample: coverage is "not empty" (the channel is not stored).
    assert "coverage" not in lf.channels
    cov = field_channel_rgb("coverage", lightfield=lf)
    np.testing.assert_array_equal(cov[..., 0] == 255, ~empty)
    assert field_channel_rgb("cells") is None
    assert field_channel_rgb("depth") is None


def test_workbench_modes(bench, tiny_scene):
    state = AppState(tiny_scene)
    state.set_options(n_max=2)
    results = {}
    for mode in ("full", "culled", "trace", "holes", "lightfield", "relight", "deltae"):
        state.mode = mode
        r = bench.render(state)
        assert r.image.shape == (80, 96, 3) and r.image.dtype == np.uint8
        assert r.image.std() > 0 and not r.message, mode
        results[mode] = r
    full, culled, holes = results["full"], results["culled"], results["holes"]
    assert full.stats["triangles"] == tiny_scene.n_triangles == culled.stats["triangles_total"]
    assert 0 < culled.stats["triangles"] <= full.stats["triangles"]
    assert culled.stats["cells_marked"] == np.count_nonzero(culled.marks)
    sent = sum(len(t) for t in culled.triangles)
    assert sent == culled.stats["triangles"]
    # The hole map paints exactly holes_pct of the object pixels.
    red = np.all(holes.image == bench.hole_color, axis=-1)
    assert holes.legend.swatches[0][1] is bench.hole_color
    from vizlf.visibility import item_buffer
    ib = item_buffer(bench.caster, bench.cells, state.camera)
    assert np.count_nonzero(red) == pytest.approx(
        holes.stats["holes_pct"] / 100 * ib.object_pixels, abs=0.5)
    assert np.all(np.isfinite([v for v in results["deltae"].stats.values()
                               if isinstance(v, float)]))
    assert results["relight"].stats["deltaE_mean"] == results["deltae"].stats["deltaE_mean"]


def test_depth_and_deltae_maps_are_the_clis(bench, tiny_scene, monkeypatch):
    from vizlf.evaluation import frames
    from vizlf.lightfield import channel_values, view_of
    from vizlf.viz.channels import scalar_to_rgb, value_range

    state = AppState(tiny_scene)
    state.update(mode="lightfield")
    state.set_options(channel="depth")
    r = bench.render(state)
    # The render view's depth is `vizlf render --channel depth`'s: the
    # distance from the camera to the estimated point, which lies between
    # the camera's distances to the nearest and farthest scene corner.
    lf, cam = bench.lightfield(0), state.camera
    values, valid = channel_values(lf, view_of(lf.twoplane, cam), "depth")
    lo, hi = value_range(values[:, 0], valid)
    corners = np.array(np.meshgrid(*tiny_scene.bounds.T)).reshape(3, -1).T
    dist = np.linalg.norm(corners - cam.position, axis=1)
    assert dist.min() - 1e-6 < lo < hi < dist.max() + 1e-6
    assert r.legend.title == "distance from the camera"
    assert r.legend.low == f"{lo:.3g} (near)" and r.legend.high == f"{hi:.3g} (far)"
    grey = scalar_to_rgb(values[:, 0], valid, invert=True)
    assert {tuple(c) for c in grey[valid]} <= {tuple(c) for c in r.image.reshape(-1, 3)}
    # The ΔE map is computed once per frame, by compare_to_reference.
    calls = []
    real = frames.delta_e_2000
    monkeypatch.setattr(frames, "delta_e_2000",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    state.update(mode="deltae")
    de = bench.render(state)
    assert len(calls) == 1 and de.stats["deltaE_mean"] > 0
    assert de.legend.title == "ΔE 2000"


def test_unbuilt_channel_gives_a_message(bench, tiny_scene):
    state = AppState(tiny_scene)
    state.update(mode="lightfield")
    state.set_options(channel="coverage")
    r = bench.render(state)
    assert "no coverage channel" in r.message and np.all(r.image == bench.background)


def test_missing_fields_give_a_message(tiny_scene):
    wb = Workbench(tiny_scene)
    try:
        state = AppState(tiny_scene)
        for mode in ("culled", "lightfield", "relight"):
            state.mode = mode
            r = wb.render(state)
            assert "not built" in r.message
            assert np.all(r.image == r.image[0, 0])
    finally:
        wb.close()


def test_visibility_cache_truncates_instead_of_rebuilding(bench):
    two = bench.visibility_fields(2)
    one = bench.visibility_fields(1)
    np.testing.assert_array_equal(one[0].cells[..., 0], two[0].cells[..., 0])
    assert bench.visibility_fields(3) is None


def test_image_view_letterbox_maps_clicks_to_pixels():
    pl = pv.Plotter(off_screen=True, window_size=(200, 100))
    view = ImageView(pl)
    view.show(np.full((50, 50, 3), 200, np.uint8))
    # 50x50 image in a 2:1 viewport: centred, 25 display px per image row.
    assert view.display_to_pixel(100, 50) == pytest.approx((25.0, 25.0))
    assert view.display_to_pixel(10, 50) is None
    assert view.display_to_pixel(51, 99) == pytest.approx((0.5, 0.5))
    pl.close()


# -- images ---------------------------------------------------------------
def test_scene_view_image(verify_image_cache, tiny_scene, bench):
    state = AppState(tiny_scene)
    pl = pv.Plotter(off_screen=True, window_size=(320, 240))
    view = SceneView(pl, state, bench.cells)
    state.update(selected=(1, 2, 3, 4), show_cells=True)
    names = set(pl.actors)
    assert {"scene-mesh0", "scene-mesh1", "scene-uv-grid", "scene-st-grid",
            "scene-frustum", "scene-light0", "scene-light1", "scene-cells",
            "scene-selected-bundle"} <= names
    cells = pl.actors["scene-cells"].mapper.dataset
    assert cells.n_lines == 12 * bench.cells.n_nonempty
    grid = pl.actors["scene-st-grid"].mapper.dataset
    ns, nt = tiny_scene.parameterizations[0].st.resolution
    assert grid.n_lines == (ns + 1) + (nt + 1)
    np.testing.assert_allclose(pl.actors["scene-frustum"].mapper.dataset.points[0],
                               state.camera.position)
    state.show_cells = False
    assert "scene-cells" not in pl.actors
    view.disconnect()
    pl.show()


def test_slice_view_single_and_mosaic_images(verify_image_cache, tiny_scene, bench):
    state = AppState(tiny_scene)
    vis = bench.visibility_fields(2)

    def channels(name):
        return field_channel_rgb(name, lightfield=bench.lightfield(0), visibility=vis[0])

    state.update(slice_channel="cells", selected=(1, 2, 3, 4), slice_indices=(1, 2, 3, 4))
    pl = pv.Plotter(off_screen=True, window_size=(200, 200))
    view = SliceView(pl, state, "st", channels)
    np.testing.assert_array_equal(view.image, channels("cells")[1, 2])
    assert "slice-marker" in pl.actors
    view.disconnect()
    pl.show()
    state.update(slice_layout="mosaic", slice_channel="depth")
    pl = pv.Plotter(off_screen=True, window_size=(200, 200))
    view = SliceView(pl, state, "uv", channels)
    assert view.image.shape == (5 * 4, 5 * 4, 3)
    view.disconnect()
    pl.show()


def test_side_view_image(verify_image_cache, tiny_scene, bench):
    state = AppState(tiny_scene)
    state.update(mode="culled")
    r = bench.render(state)
    pl = pv.Plotter(off_screen=True, window_size=(240, 200))
    side = SideView(pl, bench.meshes, bench.colors)
    side.show(state.camera, r.triangles, bench.side_camera(state.camera))
    drawn = sum(pl.actors[f"side-mesh{k}"].mapper.dataset.n_cells
                for k in range(len(bench.meshes)) if f"side-mesh{k}" in pl.actors)
    assert drawn == r.stats["triangles"] < tiny_scene.n_triangles
    np.testing.assert_allclose(pl.actors["side-frustum"].mapper.dataset.points[0],
                               state.camera.position)
    pl.show()


def test_render_view_image(verify_image_cache, tiny_scene, bench):
    state = AppState(tiny_scene)
    state.mode = "holes"
    r = bench.render(state)
    pl = pv.Plotter(off_screen=True, window_size=(192, 160))
    view = ImageView(pl)
    view.show(r.image)
    assert view.image.shape == (80, 96, 3)
    pl.show()


def test_bad_view_arguments_are_rejected(tiny_scene, bench):
    from vizlf.errors import VizlfError
    from vizlf.viz.channels import resampled_rgb

    state = AppState(tiny_scene)
    with pytest.raises(VizlfError, match="which: expected 'uv' or 'st', got 'xy'"):
        SliceView(pv.Plotter(off_screen=True), state, "xy", lambda name: None)
    with pytest.raises(VizlfError, match="channel: unknown display channel 'alpha'"):
        field_channel_rgb("alpha", lightfield=bench.lightfield(0))
    with pytest.raises(VizlfError, match="channel: unknown display channel 'object'"):
        resampled_rgb("object", np.zeros((2, 1)), np.ones(2, bool))


def test_slice_click_selects_the_sample_under_it(tiny_scene, bench):
    state = AppState(tiny_scene)
    vis = bench.visibility_fields(2)
    pl = pv.Plotter(off_screen=True, window_size=(200, 200))
    view = SliceView(pl, state, "st", lambda name: field_channel_rgb(name, visibility=vis[0]))
    pl.render()
    # The display position of the centre of st sample (5, 2).
    ren = pl.renderer
    ren.SetWorldPoint(5.5, 2.5, 0.0, 1.0)
    ren.WorldToDisplay()
    x, y, _ = ren.GetDisplayPoint()
    iu, iv, _, _ = state.slice_indices
    assert view.select_at(x, y)
    assert state.selected == (iu, iv, 5, 2) == state.slice_indices
    assert not view.select_at(1, 1)  # the margin outside the image
    state.slice_layout = "mosaic"
    assert not view.select_at(x, y)
    view.disconnect()
    pl.close()


def test_trace_at_full_resolution_has_no_holes(bench, tiny_scene):
    state = AppState(tiny_scene)
    state.update(mode="trace")
    state.set_options(ratio=1)
    r = bench.render(state)
    assert r.stats["holes_pct"] == 0.0 and r.stats["missed_cells"] == 0


def test_temporal_option_keeps_the_previous_frames_marks(tiny_scene):
    wb = Workbench(tiny_scene)
    try:
        wb.build_visibility(1)
        state = AppState(tiny_scene)
        frames = tiny_scene.cameras()
        state.update(mode="culled")
        state.set_options(n_max=1)  # the field built above (the scene says 2)
        alone = []
        for cam in frames[:2]:
            state.camera = cam
            alone.append(wb.render(state).marks)
        assert np.any(alone[0] & ~alone[1])  # the frames mark different cells
        state.set_options(temporal=2)
        state.camera = frames[0]
        wb.render(state)
        state.camera = frames[1]
        both = wb.render(state)
        np.testing.assert_array_equal(both.marks, alone[0] | alone[1])
        assert both.stats["cells_marked"] == np.count_nonzero(alone[0] | alone[1])
    finally:
        wb.close()


def test_relighting_variants_reach_the_relit_image(bench, tiny_scene):
    state = AppState(tiny_scene)
    state.update(mode="relight")
    state.set_options(method="A1.1", filter="uvst")
    plain = bench.render(state)
    images = {}
    for change in ({"highlights_only": True}, {"after_lighting": True},
                   {"depth_threshold": 1e-4}):
        state.set_options(**{"highlights_only": False, "after_lighting": False,
                             "depth_threshold": 0.0, **change})
        r = bench.render(state)
        key = next(iter(change))
        images[key] = r.image
        assert np.any(r.image != plain.image), key
        assert np.isfinite(r.stats["deltaE_mean"])
