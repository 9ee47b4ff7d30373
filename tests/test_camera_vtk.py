"""The vizlf camera traces exactly the pixels VTK renders."""

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from vizlf.geometry.camera import Camera  # noqa: E402
from vizlf.geometry.raycast import RayCaster  # noqa: E402
from vizlf.viz.convert import apply_camera, camera_from_vtk, world_to_pixel  # noqa: E402

CAMERAS = [
    Camera.create([1, 2, 10], [0.2, 0, 0], [0.1, 1, 0], 35, (320, 200)),
    Camera.create([-6, 1, 3], [0, 0, 0], [0, 0, 1], 50, (128, 256)),
    Camera.create([0, 0, 4], [0, 0, 0], [0, 1, 0], 12, (64, 64)),
]


@pytest.fixture
def plotter():
    pl = pv.Plotter(off_screen=True)
    yield pl
    pl.close()


@pytest.mark.parametrize("cam", CAMERAS)
def test_projection_matches_vtk(plotter, cam):
    sphere = pv.Sphere()
    plotter.add_mesh(sphere)
    apply_camera(plotter, cam)
    plotter.render()
    pts = np.asarray(sphere.points, float)
    mine, valid = cam.project(pts)
    assert valid.all()
    assert np.abs(world_to_pixel(plotter, pts) - mine).max() < 0.5


@pytest.mark.parametrize("cam", CAMERAS)
def test_rays_hit_exactly_the_rendered_pixels(plotter, cam):
    sphere = pv.Sphere(radius=0.8)
    plotter.background_color = "black"
    plotter.add_mesh(sphere, color="white", lighting=False)
    apply_camera(plotter, cam)
    img = plotter.screenshot(return_img=True)
    assert img.shape[:2] == (cam.height, cam.width)
    caster = RayCaster([(np.asarray(sphere.points, float), sphere.regular_faces)])
    o, d, shape = cam.rays(1)
    mask = caster.cast(o, d).hit.reshape(shape)
    rendered = img[..., 0] > 128
    assert mask.sum() > 50
    # Rasterization and ray casting may disagree only on silhouette pixels,
    # and without a systematic shift (a half-pixel error moves the centroid).
    edge = np.zeros_like(mask)
    for axis in (0, 1):
        for step in (1, -1):
            edge |= mask != np.roll(mask, step, axis=axis)
    assert not ((mask != rendered) & ~edge).any()
    rows, cols = np.indices(mask.shape)
    for coord in (rows, cols):
        assert abs(coord[mask].mean() - coord[rendered].mean()) < 0.1


def test_round_trip_through_vtk(plotter):
    cam = CAMERAS[1]
    apply_camera(plotter, cam)
    back = camera_from_vtk(plotter, cam.size)
    np.testing.assert_allclose(back.position, cam.position)
    np.testing.assert_allclose(back.focal_point, cam.focal_point)
    assert back.view_angle == pytest.approx(cam.view_angle)
    np.testing.assert_allclose(back.up, cam.up, atol=1e-12)
