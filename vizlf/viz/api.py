"""The Python API's pictures: ``scene.plot()`` and ``vizlf.render(...)``.

Both work in a script and in Jupyter (a ``pv.Plotter`` shows inline there;
an image is a numpy array to hand to matplotlib or PIL).  They live in the
viz layer because they draw with pyvista/VTK; :class:`vizlf.scene.Scene`
and :mod:`vizlf` reach them lazily.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv

from vizlf.appstate import AppState
from vizlf.viz.views import SceneView


def plot_scene(scene, camera=None, *, parameterization: int = 0, cells: bool = True,
               plotter=None, **plotter_options) -> pv.Plotter:
    """A pyvista plotter showing ``scene``: its meshes in their colours, the
    uv and st rectangles of one parameterization with their sample grids,
    the camera's frustum, the lights and (``cells``) the non-empty cells.

    Parameters
    ----------
    scene : vizlf.scene.Scene
    camera : vizlf.geometry.camera.Camera whose frustum is drawn (default:
        the first of the camera path).
    parameterization : index of the parameterization drawn.
    cells : draw the non-empty cells of the scene's cell grids.
    plotter : draw into this plotter instead of a new ``pv.Plotter``.
    plotter_options : passed to ``pv.Plotter`` (``off_screen``,
        ``window_size``, ``notebook``...).

    Returns
    -------
    The plotter: ``.show()`` it (inline in Jupyter), or
    ``.screenshot(path)``.
    """
    state = AppState(scene, camera)
    state.param_index = parameterization
    state.show_cells = bool(cells)
    plotter = pv.Plotter(**plotter_options) if plotter is None else plotter
    SceneView(plotter, state, scene.build_cells() if cells else None)
    return plotter


def _as_image(image) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(image, dtype=np.uint8))
