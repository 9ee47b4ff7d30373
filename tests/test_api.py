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
