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


def render(scene, mode: str = "full", camera=None, *, frame: int = 0, size=None,
           filter: str | None = None, ratio: int | None = None, nmax: int | None = None,
           method: str | None = None, channel: str = "radiance") -> np.ndarray:
    """One view of ``scene`` as an ``(height, width, 3)`` uint8 RGB image, in
    the scene's colours (materials, lights, background), row 0 at the top.

    Parameters
    ----------
    scene : vizlf.scene.Scene (``vizlf.load_scene(name, mesh or file)``), or a
        :class:`vizlf.session.Session` of one, which keeps the cells, the ray
        caster and the fields between calls.
    mode : ``full`` (every triangle, z-buffer), ``culled`` (the cells the
        visibility field marks, thesis ch. 3), ``trace`` (the cells rays
        cast at 1:ratio hit), ``lightfield`` (a stored channel, resampled),
        ``relight`` (the light field relit by ``method`` under the scene's
        new lights, thesis ch. 4).
    camera : vizlf.geometry.camera.Camera; default: frame ``frame`` of the
        camera path.
    size : (width, height) replacing the camera's.
    filter, ratio, nmax : the lookup's resampling filter, ray ratio and
        cells per sample (default: the scene's ``fields.visibility``; for the
        light field, ``filter`` defaults to ``none``).
    method : relighting method (default: the scene's last requested one).
    channel : what the ``lightfield`` and ``relight`` modes show
        (``radiance``, ``kd``, ``depth``, ``normal_x``...).

    Fields are built (and stored in the vizlf cache) the first time, read
    back afterwards (kept in memory too when ``scene`` is a session).
    """
    from vizlf.session import Session

    from vizlf.errors import VizlfError
    from vizlf.vocabulary import RENDER_MODES, check_choice

    check_choice("mode", mode, RENDER_MODES)
    session = scene if isinstance(scene, Session) else Session(scene)
    scene = session.scene
    if camera is None:
        cams = scene.cameras()
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) \
                or not 0 <= frame < len(cams):
            raise VizlfError(f"frame: expected 0 .. {len(cams) - 1}, got {frame!r}")
        camera = cams[int(frame)]
    if size is not None:
        camera = camera.with_size(size)
    if mode in ("lightfield", "relight"):
        return _lightfield_image(session, mode, camera, filter or "none", method, channel)
    return _geometry_image(session, mode, camera, filter, ratio, nmax)


def _geometry_image(session, mode, camera, filter, ratio, nmax) -> np.ndarray:
    from vizlf.evaluation.frames import field_lookup, trace_lookup
    from vizlf.viz.culling import CulledRenderer

    scene, cfg = session.scene, session.settings("visibility")
    ratio = int(cfg["ratio"]) if ratio is None else ratio
    lookup = None  # full: every triangle
    if mode == "trace":
        lookup = trace_lookup(session, ratio=ratio)
    elif mode == "culled":
        nmax = int(cfg["nmax"]) if nmax is None else nmax
        sf = session.visibility(max(nmax, int(cfg["nmax"])))
        lookup = field_lookup(session, sf.fields, ratio=ratio,
                              filter=filter or cfg["filters"][0], nmax=nmax)
    renderer = CulledRenderer.of_scene(scene, session.cells, camera.size)
    try:
        return _as_image(renderer.frame(camera, None if lookup is None
                                        else lookup(camera)[0]).image)
    finally:
        renderer.close()


def _lightfield_image(session, mode, camera, filter, method, channel) -> np.ndarray:
    from vizlf.lightfield import display_image, scene_bounds, view_of
    from vizlf.lightfield.plan import (scene_focal_depth, scene_normal_fit, scene_reconstruction,
                                       scene_recon, scene_st_kernel)
    from vizlf.relighting import Illumination, RelightOptions, channel_image, relight

    scene = session.scene
    requested = list((scene.fields.get("lightfield") or {}).get("methods", ["A0"]))
    method = requested[-1] if method is None else method
    methods = sorted({method, *requested}) if mode == "relight" else None
    lf, _, _ = session.lightfield(methods)
    recon = scene_recon(scene, lf)
    view = view_of(lf.twoplane, camera, recon)
    bounds = scene_bounds(scene)
    if mode == "lightfield" or channel not in ("radiance", "normal_x", "normal_y",
                                               "normal_z", "point_x", "point_y", "point_z"):
        return _as_image(channel_image(lf, view, channel, filter, bounds, recon))
    res = relight(method, lf, camera, scene.new_lights(), Illumination.from_scene(scene),
                  filter=filter, options=RelightOptions(
                      reconstruction=scene_reconstruction(scene),
                      focal_depth=scene_focal_depth(scene, lf, scene_reconstruction(scene)),
                      normal_fit=scene_normal_fit(scene), st_kernel=scene_st_kernel(scene)))
    if channel == "radiance":
        values = res.image.reshape(-1, 3)[view.sel]
        return _as_image(display_image("radiance", values, np.ones(len(values), bool), view,
                                       lf.background))
    src = res.normal if channel.startswith("normal_") else res.point
    return _as_image(display_image(channel, src.reshape(-1, 3)[view.sel],
                                   res.mask.reshape(-1)[view.sel], view, lf.background, bounds))


def _as_image(image) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(image, dtype=np.uint8))
