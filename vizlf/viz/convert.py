"""Conversions between :class:`vizlf.geometry.camera.Camera` and VTK/pyvista cameras.

:func:`apply_camera` makes VTK render exactly the pixels that
:meth:`Camera.rays` traces: same position, focal point, view-up, vertical
view angle and window size.
"""

from __future__ import annotations

import numpy as np

from vizlf.geometry.camera import Camera


def _renderer(target):
    """A vtkRenderer from a pyvista Plotter, a pyvista Renderer or itself."""
    return getattr(target, "renderer", target)


def apply_camera(target, camera: Camera, *, set_size: bool = True) -> None:
    """Set a plotter's (or renderer's) camera, and window size, to ``camera``."""
    ren = _renderer(target)
    cam = ren.GetActiveCamera()
    cam.SetPosition(*camera.position)
    cam.SetFocalPoint(*camera.focal_point)
    cam.SetViewUp(*camera.view_up)
    cam.SetViewAngle(camera.view_angle)
    cam.SetUseHorizontalViewAngle(False)
    cam.OrthogonalizeViewUp()
    if set_size and hasattr(target, "window_size"):
        target.window_size = list(camera.size)
    ren.ResetCameraClippingRange()
    # Otherwise pyvista resets the camera to fit the scene at the first show.
    if hasattr(target, "camera_set"):
        target.camera_set = True


def camera_from_vtk(target, size=None) -> Camera:
    """The vizlf camera of a plotter's (or renderer's) active camera."""
    ren = _renderer(target)
    cam = ren.GetActiveCamera()
    if size is None:
        size = tuple(ren.GetRenderWindow().GetSize()) if ren.GetRenderWindow() else (512, 512)
    return Camera.create(np.array(cam.GetPosition()), np.array(cam.GetFocalPoint()),
                         np.array(cam.GetViewUp()), cam.GetViewAngle(), size)


def world_to_pixel(target, points: np.ndarray) -> np.ndarray:
    """VTK's own projection of world points to ``(row, col)`` pixel positions
    (row 0 at the top), for checking :meth:`Camera.project` against VTK."""
    ren = _renderer(target)
    h = ren.GetRenderWindow().GetSize()[1]
    out = np.zeros((len(points), 2))
    for i, p in enumerate(np.asarray(points, float)):
        ren.SetWorldPoint(*p, 1.0)
        ren.WorldToDisplay()
        x, y, _ = ren.GetDisplayPoint()
        # Display coordinates run continuously from the bottom-left corner.
        out[i] = (h - y, x)
    return out
