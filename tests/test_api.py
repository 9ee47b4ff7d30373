"""The Python API: ``scene.plot()`` and ``vizlf.render``."""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")


def _colour_pixels(image, rgb, tol=40) -> int:
    return int(np.count_nonzero(np.all(np.abs(image[..., :3].astype(int) - rgb) <= tol,
                                       axis=-1)))


def test_scene_plot_draws_meshes_planes_frustum_lights_and_cells(tiny_scene):
    from vizlf.viz.views import FRUSTUM_COLOR

    p = tiny_scene.plot(off_screen=True, window_size=(320, 240))
    try:
        names = set(p.actors)
        for k in range(len(tiny_scene.objects)):
            assert f"scene-mesh{k}" in names
        assert {"scene-uv-grid", "scene-st-grid", "scene-frustum", "scene-cells",
                "scene-light0"} <= names
        image = p.screenshot(return_img=True)
    finally:
        p.close()
    assert image.shape[:2] == (240, 320)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # not blank
    frustum = (255 * np.asarray(FRUSTUM_COLOR)).round()
    assert _colour_pixels(image, frustum) > 20


def test_scene_plot_without_cells_into_a_given_plotter(tiny_scene):
    p = pv.Plotter(off_screen=True, window_size=(200, 150))
    try:
        assert tiny_scene.plot(cells=False, plotter=p) is p
        assert "scene-cells" not in p.actors and "scene-mesh0" in p.actors
    finally:
        p.close()


def test_scene_plot_refuses_a_missing_parameterization(tiny_scene):
    from vizlf.errors import VizlfError

    with pytest.raises(VizlfError, match="param_index"):
        tiny_scene.plot(parameterization=5, off_screen=True)


# --- vizlf.render -----------------------------------------------------------

@pytest.fixture(scope="module")
def exact(tiny_scene):
    """Embree's object id per pixel of frame 0 (-1: background)."""
    from vizlf.geometry.raycast import RayCaster

    cam = tiny_scene.cameras()[0]
    o, d, (rows, cols) = cam.rays(1)
    hits = RayCaster(tiny_scene.meshes).cast(o, d)
    return hits.object_id.reshape(rows, cols)


def _background(scene, image) -> np.ndarray:
    from vizlf.shading import encode_srgb8
    # Every mode shows the scene's linear background sRGB-encoded.
    bg = encode_srgb8(np.asarray(scene.background, float)).astype(int)
    return np.all(np.abs(image.astype(int) - bg) <= 2, axis=-1)


def test_full_render_covers_the_traced_objects_in_their_colours(tiny_scene, exact):
    from vizlf.viz.api import render

    image = render(tiny_scene, "full")
    w, h = tiny_scene.camera_path.size
    assert image.shape == (h, w, 3) and image.dtype == np.uint8
    drawn = ~_background(tiny_scene, image)
    # Pixels disagree with the ray-traced coverage only along silhouettes.
    assert np.mean(drawn != (exact >= 0)) < 0.03
    for k, obj in enumerate(tiny_scene.objects):
        mine = (exact == k) & drawn
        assert mine.sum() > 50
        mean = image[mine].mean(axis=0)
        # The material's strongest channel stays the strongest (shaded, not recoloured).
        assert int(np.argmax(mean)) == int(np.argmax(obj.material.color)), obj.name


def test_culled_and_traced_renders_draw_a_subset_of_the_full_one(tiny_scene):
    from vizlf.viz.api import render

    full = render(tiny_scene, "full")
    for mode in ("culled", "trace"):
        image = render(tiny_scene, mode)
        drawn = ~_background(tiny_scene, image)
        assert drawn.sum() > 0.5 * (~_background(tiny_scene, full)).sum(), mode
        # Where a culled render draws, it draws what the full one does.
        same = np.all(np.abs(image.astype(int) - full.astype(int)) <= 3, axis=-1)
        assert np.mean(same[drawn]) > 0.97, mode


def test_light_field_renders_cover_the_objects(tiny_scene, exact):
    from vizlf.viz.api import render

    for mode in ("lightfield", "relight"):
        image = render(tiny_scene, mode, size=tiny_scene.camera_path.size)
        assert image.shape[:2] == exact.shape and np.isfinite(image).all()
        obj = exact >= 0
        # Inside the objects the image varies (shaded samples, not a flat fill).
        assert image[obj].std() > 5.0, mode
        assert len(np.unique(image[obj], axis=0)) > 10, mode


def test_render_takes_a_camera_and_a_size(tiny_scene):
    from vizlf.viz.api import render

    cam = tiny_scene.cameras()[2]
    a = render(tiny_scene, "full", cam, size=(40, 30))
    b = render(tiny_scene, "full", frame=2, size=(40, 30))
    assert a.shape == (30, 40, 3) and np.array_equal(a, b)


def test_render_refuses_bad_modes_and_frames(tiny_scene):
    from vizlf.errors import VizlfError
    from vizlf.viz.api import render

    with pytest.raises(VizlfError, match=r"mode: expected one of full, culled, trace, "
                                         r"lightfield, relight, got 'holes'"):
        render(tiny_scene, "holes")
    with pytest.raises(VizlfError, match=r"frame: expected 0 \.\. 2, got 3"):
        render(tiny_scene, frame=3)


def test_vizlf_render_is_the_lazy_public_name_and_takes_a_session(tiny_scene):
    import vizlf
    from vizlf.viz.api import render

    assert vizlf.render is render and "render" in vizlf.__all__
    session = vizlf.Session(tiny_scene)
    a = vizlf.render(session, "culled", size=(48, 40))
    assert session.cached_visibility(2) is not None  # kept for the next call
    assert np.array_equal(a, vizlf.render(tiny_scene, "culled", size=(48, 40)))
