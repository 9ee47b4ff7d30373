"""The viewer's views as pyvista objects, usable in any ``pv.Plotter``.

Each ``*_polydata`` / ``*_image`` function builds plain data (numbers first,
so that tests can check them); each ``*View`` class draws that data into a
plotter as *named* actors (redrawing replaces them) and keeps them in sync
with a :class:`vizlf.appstate.AppState`.  The Qt application embeds the same
classes in ``pyvistaqt.QtInteractor`` widgets.

* :class:`SceneView`: meshes, the uv and st rectangles with their sample
  grids, the current camera's frustum, the lights, optional cell grids, the
  marked cells, the selected line and its sample bundle.
* :class:`SliceView`: a uv-image at fixed ``(s, t)`` or an st-image at fixed
  ``(u, v)`` of a stored 4D field, or a 5x5 mosaic (thesis Figs. 2.3/2.4).
* :class:`ImageView`: an image computed elsewhere (the render view's modes)
  shown behind a live 3D camera.
* :class:`SideView`: the triangles the current camera would render, from a
  second camera, with the current camera's frustum (Figs. 3.9/3.11).
"""

from __future__ import annotations

import numpy as np
import pyvista as pv

from vizlf.errors import VizlfError
from vizlf.geometry.twoplane import intersect_plane
from vizlf.viz.convert import apply_camera
from vizlf.viz.culling import frustum_lines

#: Colours of the fixed elements (RGB 0..1).
UV_COLOR = (0.20, 0.45, 0.85)
ST_COLOR = (0.85, 0.35, 0.15)
FRUSTUM_COLOR = (0.80, 0.10, 0.10)
SELECTION_COLOR = (0.95, 0.10, 0.60)
CELL_COLOR = (0.45, 0.45, 0.45)
MARKED_COLOR = (0.10, 0.70, 0.20)
BACKGROUND = (1.0, 1.0, 1.0)
SLICE_BACKGROUND = (0.92, 0.92, 0.92)


# -- scene elements -------------------------------------------------------
def mesh_polydata(mesh, triangles=None) -> pv.PolyData:
    """A :class:`vizlf.geometry.mesh.Mesh` as a triangle ``pv.PolyData``; with
    ``triangles`` (local ids) only those triangles."""
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if triangles is not None:
        faces = faces[np.asarray(triangles, dtype=np.int64)]
    cells = np.hstack([np.full((len(faces), 1), 3, np.int64), faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices, dtype=np.float64), cells)


def grid_line_indices(n: int, max_lines: int) -> np.ndarray:
    """Sample-boundary indices ``0..n`` to draw, at most ``max_lines`` of
    them: every boundary when they fit, otherwise every k-th plus both edges
    (fine grids are drawn sparsely)."""
    if n + 1 <= max_lines:
        return np.arange(n + 1)
    step = int(np.ceil(n / max(max_lines - 1, 1)))
    idx = np.arange(0, n + 1, step)
    return idx if idx[-1] == n else np.append(idx, n)


def rectangle_grid_polydata(rect, max_lines: int = 33) -> pv.PolyData:
    """The sample grid of a :class:`~vizlf.geometry.twoplane.Rectangle` as lines.

    A rectangle of resolution ``(na, nb)`` gives ``na + 1`` lines of constant
    ``a`` and ``nb + 1`` of constant ``b`` (fewer when thinned, see
    :func:`grid_line_indices`); the outermost lines are its outline.
    """
    na, nb = rect.resolution
    ia, ib = grid_line_indices(na, max_lines), grid_line_indices(nb, max_lines)
    starts = np.concatenate([np.stack([ia, np.zeros_like(ia)], 1),
                             np.stack([np.zeros_like(ib), ib], 1)]).astype(float)
    ends = np.concatenate([np.stack([ia, np.full_like(ia, nb)], 1),
                           np.stack([np.full_like(ib, na), ib], 1)]).astype(float)
    points = rect.to_points(np.vstack([starts, ends]))
    m = len(starts)
    lines = np.column_stack([np.full(m, 2), np.arange(m), np.arange(m) + m]).ravel()
    return pv.PolyData(points, lines=lines)


def camera_frustum_polydata(camera, bounds) -> pv.PolyData:
    """The camera's view pyramid, deep enough to reach the far corner of
    ``bounds`` ((2, 3) min/max); point 0 is the apex (camera position)."""
    lo, hi = np.asarray(bounds, float)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    depth = float(np.max((corners - camera.position) @ camera.forward))
    return frustum_lines(camera, max(depth, 1e-6 * (1 + np.abs(hi - lo).max())))


def light_color(light) -> np.ndarray:
    """Display colour of a light: its linear RGB scaled to a maximum of 1."""
    c = np.clip(np.asarray(light.color, dtype=np.float64), 0.0, None)
    peak = c.max()
    return c / peak if peak > 0 else np.full(3, 0.5)


def light_positions(lights, bounds) -> np.ndarray:
    """Where to draw each light, (n, 3): its position, or for a directional
    light a point up-light of the scene at twice its radius."""
    lo, hi = np.asarray(bounds, float)
    centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    out = []
    for light in lights:
        if light.kind == "directional":
            d = np.asarray(light.direction, float)
            out.append(centre - 2.0 * radius * d / np.linalg.norm(d))
        else:
            out.append(np.asarray(light.position, float))
    return np.array(out).reshape(-1, 3)


def box_edges_polydata(boxes) -> pv.PolyData:
    """Wireframe of axis-aligned boxes ((m, 2, 3) min/max corners): 12
    segments per box, one PolyData."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 2, 3)
    bits = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    corners = np.where(bits[None, :, :] == 1, boxes[:, 1:2, :], boxes[:, 0:1, :])
    edges = np.array([(a, b) for a in range(8) for b in range(a + 1, 8)
                      if bin(a ^ b).count("1") == 1])
    m = len(boxes)
    idx = (np.arange(m)[:, None, None] * 8 + edges[None]).reshape(-1, 2)
    lines = np.column_stack([np.full(len(idx), 2), idx]).ravel()
    return pv.PolyData(corners.reshape(-1, 3), lines=lines if m else None)


def sample_bundle_polydata(tp, index, sub: int = 3) -> pv.PolyData:
    """The ``sub**2 * sub**2`` lines of one sample (``TwoPlane.sample_lines``)
    drawn from the uv plane to the st plane."""
    o, d = tp.sample_lines(np.asarray(index).reshape(1, 4), sub, sub)
    return _segments_to_st(tp, o, d)


def line_polydata(tp, origin, direction) -> pv.PolyData:
    """One line (e.g. the selected pixel's ray) drawn between its crossings
    of the uv and st planes."""
    return _segments_to_st(tp, np.asarray(origin, float).reshape(1, 3),
                           np.asarray(direction, float).reshape(1, 3))


def _segments_to_st(tp, origins, directions) -> pv.PolyData:
    t_uv, _ = intersect_plane(origins, directions, tp.uv.centre, tp.uv.normal)
    t_st, _ = intersect_plane(origins, directions, tp.st.centre, tp.st.normal)
    a = origins + t_uv[:, None] * directions
    # Continue a little past st so the lines visibly cross it.
    b = origins + (t_st + 0.1 * (t_st - t_uv))[:, None] * directions
    m = len(a)
    lines = np.column_stack([np.full(m, 2), np.arange(m), np.arange(m) + m]).ravel()
    return pv.PolyData(np.vstack([a, b]), lines=lines)


class SceneView:
    """The 3D overview (view 1), kept in sync with an AppState.

    Parameters
    ----------
    plotter : any pyvista plotter (``pv.Plotter`` or ``QtInteractor``).
    state : vizlf.appstate.AppState
    scene_cells : vizlf.geometry.cellgrid.SceneCells, needed to draw cells.
    max_grid_lines : grid lines drawn per rectangle axis.
    """

    def __init__(self, plotter, state, scene_cells=None, max_grid_lines: int = 33):
        self.plotter = plotter
        self.state = state
        self.scene_cells = scene_cells
        self.max_grid_lines = max_grid_lines
        self.plotter.set_background(BACKGROUND)
        self._connections = [
            (state.events.scene, lambda _: self.draw_all()),
            (state.events.param_index, lambda _: self.draw_planes()),
            (state.events.camera, lambda _: self.draw_camera()),
            (state.events.selected, lambda _: self.draw_selection()),
            (state.events.show_cells, lambda _: self.draw_cells()),
            (state.events.marked_cells, lambda _: self.draw_cells()),
        ]
        for signal, cb in self._connections:
            signal.connect(cb)
        if state.scene is not None:
            self.draw_all()

    def disconnect(self) -> None:
        for signal, cb in self._connections:
            signal.disconnect(cb)

    def _add(self, name, data, **kw):
        kw.setdefault("reset_camera", False)
        self.plotter.add_mesh(data, name=name, **kw)

    def _remove(self, name):
        self.plotter.remove_actor(name, reset_camera=False, render=False)

    def draw_all(self) -> None:
        scene = self.state.scene
        for name in [n for n in self.plotter.actors if n.startswith("scene-")]:
            self._remove(name)
        for k, obj in enumerate(scene.objects):
            color = np.clip(np.asarray(obj.material.color, float), 0, 1)
            self._add(f"scene-mesh{k}", mesh_polydata(obj.mesh), color=color,
                      smooth_shading=True)
        bounds = scene.bounds
        size = float(np.linalg.norm(bounds[1] - bounds[0]))
        pos = light_positions(scene.lights, bounds)
        for k, (light, p) in enumerate(zip(scene.lights, pos)):
            self._add(f"scene-light{k}", pv.Cube(center=p, x_length=0.04 * size,
                                                 y_length=0.04 * size,
                                                 z_length=0.04 * size),
                      color=light_color(light), lighting=False, show_edges=True,
                      edge_color="black")
        self.draw_planes()
        self.draw_camera()
        self.draw_cells()
        self.draw_selection()
        self.reset_camera()

    def reset_camera(self) -> None:
        """Fit the meshes, the st rectangle and the current camera (the
        uv rectangle is huge and far away: fitting it would hide the rest)."""
        scene, cam = self.state.scene, self.state.camera
        pts = [scene.bounds]
        tp = self.state.parameterization
        if tp is not None:
            pts.append(tp.st.corners())
        if cam is not None:
            pts.append(cam.position[None])
        pts = np.vstack(pts)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        if cam is not None:
            # A raised three-quarter view from the current camera's right: its
            # frustum and the planes are seen obliquely, not edge-on.
            eye_dir = cam.right + 0.8 * cam.up - 0.25 * cam.forward
            target = 0.5 * (lo + hi)
            dist = float(np.linalg.norm(hi - lo))
            self.plotter.camera_position = [tuple(target + dist * eye_dir), tuple(target),
                                            tuple(cam.up)]
        self.plotter.reset_camera(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
        self.plotter.camera.zoom(0.85)

    def draw_planes(self) -> None:
        tp = self.state.parameterization
        if tp is None:
            return
        for rect, name, color in ((tp.uv, "uv", UV_COLOR), (tp.st, "st", ST_COLOR)):
            self._add(f"scene-{name}-grid",
                      rectangle_grid_polydata(rect, self.max_grid_lines),
                      color=color, line_width=1, lighting=False)
            quad = pv.PolyData(rect.corners(), faces=[4, 0, 1, 2, 3])
            self._add(f"scene-{name}-face", quad, color=color, opacity=0.12,
                      lighting=False)
        self.draw_selection()

    def draw_camera(self) -> None:
        cam = self.state.camera
        if cam is None:
            return
        self._add("scene-frustum", camera_frustum_polydata(cam, self.state.scene.bounds),
                  color=FRUSTUM_COLOR, line_width=2, lighting=False)

    def draw_cells(self) -> None:
        cells = self.scene_cells
        self._remove("scene-cells")
        self._remove("scene-marked")
        if cells is None:
            return
        if self.state.show_cells:
            ids = np.flatnonzero(cells.nonempty_mask)
            self._add("scene-cells", box_edges_polydata(cells.cell_bounds(ids)),
                      color=CELL_COLOR, line_width=1, opacity=0.35, lighting=False)
        marked = self.state.marked_cells
        if marked is not None and len(marked):
            self._add("scene-marked", box_edges_polydata(cells.cell_bounds(marked)),
                      color=MARKED_COLOR, line_width=2, lighting=False)

    def draw_selection(self) -> None:
        self._remove("scene-selected-line")
        self._remove("scene-selected-bundle")
        tp, sel, line = self.state.parameterization, self.state.selected, \
            self.state.selected_line
        if tp is None or sel is None:
            return
        self._add("scene-selected-bundle", sample_bundle_polydata(tp, sel),
                  color=SELECTION_COLOR, line_width=1, opacity=0.6, lighting=False)
        if line is not None:
            self._add("scene-selected-line", line_polydata(tp, *line),
                      color=(0.0, 0.0, 0.0), line_width=3, lighting=False)


# -- slices -----------------------------------------------------------------
def uv_slice(field: np.ndarray, s: int, t: int) -> np.ndarray:
    """The uv-image at fixed ``(s, t)``: ``field[:, :, s, t, ...]``."""
    return np.asarray(field)[:, :, s, t]


def st_slice(field: np.ndarray, u: int, v: int) -> np.ndarray:
    """The st-image at fixed ``(u, v)``: ``field[u, v, ...]``."""
    return np.asarray(field)[u, v]


def mosaic_indices(n: int, tiles: int = 5) -> np.ndarray:
    """``tiles`` fixed indices spread evenly over ``0..n-1`` (sample
    centres of ``tiles`` equal strips; repeats when ``n < tiles``)."""
    return np.minimum(((np.arange(tiles) + 0.5) * n / tiles).astype(int), n - 1)


def mosaic(field: np.ndarray, which: str, tiles: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A ``tiles x tiles`` mosaic of slices (Fig. 2.4: uv-images at 25 fixed
    st; Fig. 2.3: st-images at 25 fixed uv).

    Parameters
    ----------
    field : (nu, nv, ns, nt, ...) array
    which : ``"uv"`` (tile ``(i, j)`` is the uv-image at
        ``(s_i, t_j)``) or ``"st"`` (the st-image at ``(u_i, v_j)``).

    Returns
    -------
    image : (tiles * na, tiles * nb, ...) array; tile ``(i, j)`` occupies
        rows ``i*na..(i+1)*na`` and columns ``j*nb..(j+1)*nb`` (same
        ``[a, b]`` axis order as a single slice).
    fixed : (tiles, tiles, 2) int, the fixed indices of each tile.
    """
    field = np.asarray(field)
    if which == "uv":
        fa, fb = mosaic_indices(field.shape[2], tiles), mosaic_indices(field.shape[3], tiles)
        get = uv_slice
    else:
        fa, fb = mosaic_indices(field.shape[0], tiles), mosaic_indices(field.shape[1], tiles)
        get = st_slice
    rows = [np.concatenate([get(field, a, b) for b in fb], axis=1) for a in fa]
    fixed = np.stack(np.meshgrid(fa, fb, indexing="ij"), axis=-1)
    return np.concatenate(rows, axis=0), fixed


def image_polydata(rgb: np.ndarray) -> pv.ImageData:
    """An ``(na, nb, 3)`` uint8 slice as a flat ImageData: index ``a`` along
    x (right), ``b`` along y (up), one cell per sample, in sample units."""
    rgb = np.asarray(rgb, dtype=np.uint8)
    na, nb = rgb.shape[:2]
    grid = pv.ImageData(dimensions=(na + 1, nb + 1, 1))
    # VTK cells run with x fastest: b-major order of the (na, nb) samples.
    grid.cell_data["rgb"] = np.ascontiguousarray(
        rgb.transpose(1, 0, 2).reshape(-1, 3))
    return grid


def marker_polydata(a: int, b: int, size: tuple[int, int] = (1, 1)) -> pv.PolyData:
    """Outline of the ``size`` block of samples starting at ``(a, b)``,
    slightly above the slice image."""
    x0, y0 = float(a), float(b)
    x1, y1 = x0 + size[0], y0 + size[1]
    pts = np.array([[x0, y0, 0.01], [x1, y0, 0.01], [x1, y1, 0.01], [x0, y1, 0.01]])
    return pv.PolyData(pts, lines=[5, 0, 1, 2, 3, 0])


class SliceView:
    """A uv- or st-slice (view 4) of the field channels, synced with a state.

    Parameters
    ----------
    plotter : any pyvista plotter.
    state : vizlf.appstate.AppState; uses ``slice_indices``,
        ``slice_channel``, ``slice_layout`` and ``selected``.
    which : ``"uv"`` (uv-image at the state's fixed ``(s, t)``) or ``"st"``.
    channels : callable ``channel name -> (nu, nv, ns, nt, 3) uint8`` display
        colours of the active parameterization, or None when that channel is
        not available (see :func:`vizlf.viz.channels.display_channel`).
    """

    def __init__(self, plotter, state, which: str, channels):
        if which not in ("uv", "st"):
            raise VizlfError(f"which: expected 'uv' or 'st', got {which!r}")
        self.plotter, self.state, self.which, self.channels = plotter, state, which, \
            channels
        self.image = None  # what is displayed, (rows, cols, 3) uint8, [a, b] order
        self.plotter.set_background(SLICE_BACKGROUND)
        self._connections = [(getattr(state.events, name), self._on_change)
                             for name in ("scene", "param_index", "slice_indices",
                                          "slice_channel", "slice_layout", "selected")]
        for signal, cb in self._connections:
            signal.connect(cb)
        self._extent = None
        if state.scene is not None:
            self.draw()

    def disconnect(self) -> None:
        for signal, cb in self._connections:
            signal.disconnect(cb)

    def _on_change(self, _value) -> None:
        self.draw()

    def refresh(self) -> None:
        """Redraw after the channel data changed (e.g. a rebuild finished)."""
        self.draw()

    def draw(self) -> None:
        st = self.state
        data = None if st.slice_channel is None else self.channels(st.slice_channel)
        self.plotter.remove_actor(["slice-image", "slice-marker", "slice-text"],
                                  reset_camera=False, render=False)
        if data is None:
            self.image = None
            text = ("the scene builds no field" if st.slice_channel is None
                    else f"{st.slice_channel}: not built")
            self.plotter.add_text(text, position="upper_left", font_size=10,
                                  color="black", name="slice-text")
            return
        iu, iv, is_, it = st.slice_indices
        sel = st.selected
        if st.slice_layout == "single":
            img = uv_slice(data, is_, it) if self.which == "uv" else st_slice(data, iu, iv)
            marker = None
            if sel is not None:
                marker = (sel[0], sel[1]) if self.which == "uv" else (sel[2], sel[3])
            title = (f"uv at s,t = {is_},{it}" if self.which == "uv"
                     else f"st at u,v = {iu},{iv}")
            tile = (1, 1)
        else:
            img, fixed = mosaic(data, self.which)
            na, nb = (data.shape[0], data.shape[1]) if self.which == "uv" else \
                (data.shape[2], data.shape[3])
            # Frame the tile whose fixed index is nearest the current one.
            cur = (is_, it) if self.which == "uv" else (iu, iv)
            i = int(np.argmin(np.abs(fixed[:, 0, 0] - cur[0])))
            j = int(np.argmin(np.abs(fixed[0, :, 1] - cur[1])))
            marker, tile = (i * na, j * nb), (na, nb)
            title = f"{self.which}-images, 5x5 mosaic"
        self.image = img
        self.plotter.add_mesh(image_polydata(img), scalars="rgb", rgb=True,
                              name="slice-image", lighting=False, reset_camera=False,
                              show_scalar_bar=False)
        if marker is not None:
            self.plotter.add_mesh(marker_polydata(*marker, size=tile),
                                  color=SELECTION_COLOR, line_width=3, lighting=False,
                                  name="slice-marker", reset_camera=False)
        self.plotter.add_text(f"{title} [{st.slice_channel}]", position="upper_left",
                              font_size=9, color="black", name="slice-text")
        # Refit when the image or the viewport changes shape (not on every
        # index change, so that a user's zoom survives slider moves).
        key = (img.shape[:2], tuple(self.plotter.window_size))
        if key != self._extent:
            self._extent = key
            self._fit(*img.shape[:2])

    def _fit(self, na, nb) -> None:
        cam = self.plotter.camera
        cam.parallel_projection = True
        self.plotter.camera_position = [(na / 2, nb / 2, 10.0 * max(na, nb)),
                                        (na / 2, nb / 2, 0.0), (0, 1, 0)]
        cam.parallel_scale = 0.55 * max(nb, na * self._aspect_h_over_w())
        self.plotter.reset_camera_clipping_range()

    def _aspect_h_over_w(self) -> float:
        w, h = self.plotter.window_size
        return h / w if w else 1.0

    def select_at(self, x: float, y: float) -> bool:
        """A click at display ``(x, y)`` on a single slice selects that
        sample (with the slice's fixed indices); False off the image or in
        mosaic layout."""
        ab = self.sample_at(x, y) if self.state.slice_layout == "single" else None
        if ab is None:
            return False
        iu, iv, is_, it = self.state.slice_indices
        idx = (ab[0], ab[1], is_, it) if self.which == "uv" else (iu, iv, ab[0], ab[1])
        self.state.update(selected=idx, selected_line=None, slice_indices=idx)
        return True

    def sample_at(self, x: float, y: float) -> tuple[int, int] | None:
        """The ``(a, b)`` sample under display position ``(x, y)`` (pixels
        from the bottom-left), or None outside the image."""
        if self.image is None:
            return None
        ren = self.plotter.renderer
        ren.SetDisplayPoint(x, y, 0.0)
        ren.DisplayToWorld()
        wx, wy, _, w = ren.GetWorldPoint()
        wx, wy = wx / w, wy / w
        na, nb = self.image.shape[:2]
        if not (0 <= wx < na and 0 <= wy < nb):
            return None
        return int(wx), int(wy)


# -- images behind a live camera --------------------------------------------
class ImageView:
    """Shows an (rows, cols, 3) uint8 image in a plotter, as the renderer's
    background, while the renderer's camera stays a live 3D camera (so that
    dragging in the view can move the state's camera).

    The image is letterboxed (padded with ``pad`` colour) to the viewport's
    aspect so that it is never stretched; :meth:`display_to_pixel` maps a
    click back to the image's pixel.
    """

    def __init__(self, plotter, pad=(0, 0, 0)):
        self.plotter = plotter
        self.pad = np.asarray(pad, np.uint8)
        self.image = None
        self._texture = None
        self._offset = (0, 0)

    def show(self, image: np.ndarray) -> None:
        image = np.ascontiguousarray(image[..., :3], dtype=np.uint8)
        self.image = image
        rows, cols = image.shape[:2]
        w, h = self.plotter.window_size
        # Canvas of the viewport's aspect holding the image at its centre.
        if w * rows >= h * cols:
            cw, ch = max(cols, int(round(rows * w / max(h, 1)))), rows
        else:
            cw, ch = cols, max(rows, int(round(cols * h / max(w, 1))))
        canvas = np.empty((ch, cw, 3), np.uint8)
        canvas[:] = self.pad
        r0, c0 = (ch - rows) // 2, (cw - cols) // 2
        canvas[r0:r0 + rows, c0:c0 + cols] = image
        self._offset, self._canvas = (r0, c0), (ch, cw)
        self._texture = pv.Texture(canvas)
        ren = self.plotter.renderer
        ren.SetBackgroundTexture(self._texture)
        ren.TexturedBackgroundOn()

    def display_to_pixel(self, x: float, y: float) -> tuple[float, float] | None:
        """Image ``(row, col)`` under display position ``(x, y)`` (VTK
        display coordinates: pixels from the bottom-left), or None outside
        the image."""
        if self.image is None:
            return None
        w, h = self.plotter.window_size
        ch, cw = self._canvas
        row = (h - y) / h * ch - self._offset[0]
        col = x / w * cw - self._offset[1]
        rows, cols = self.image.shape[:2]
        if not (0 <= row < rows and 0 <= col < cols):
            return None
        return row, col


class SideView:
    """The triangles the current camera would render, seen from a second
    camera, with the current camera's frustum (view 3).

    Parameters
    ----------
    plotter : any pyvista plotter.
    meshes : the scene's meshes (vizlf.geometry.mesh.Mesh).
    colors : one RGB per mesh.
    """

    def __init__(self, plotter, meshes, colors):
        self.plotter = plotter
        self.meshes = list(meshes)
        self.colors = [tuple(np.clip(np.asarray(c, float), 0, 1)) for c in colors]
        self.triangles = None
        self.plotter.set_background(BACKGROUND)
        allv = np.concatenate([np.asarray(m.vertices) for m in self.meshes])
        self.bounds = np.stack([allv.min(axis=0), allv.max(axis=0)])

    def show(self, main_camera, per_object, side_camera=None) -> None:
        """Draw the given triangles (per object, local ids; None = all) and
        the frustum; with ``side_camera`` also place the side camera."""
        self.triangles = per_object
        for k, mesh in enumerate(self.meshes):
            pd = mesh_polydata(mesh, None if per_object is None else per_object[k])
            name = f"side-mesh{k}"
            if pd.n_cells == 0:
                self.plotter.remove_actor(name, reset_camera=False, render=False)
                continue
            self.plotter.add_mesh(pd, color=self.colors[k], name=name,
                                  reset_camera=False, smooth_shading=False)
        self.plotter.add_mesh(camera_frustum_polydata(main_camera, self.bounds),
                              color=FRUSTUM_COLOR, line_width=2, lighting=False,
                              name="side-frustum", reset_camera=False)
        if side_camera is not None:
            # Keep the side camera's direction, zoom onto the scene itself
            # (the frustum's far end would otherwise shrink it to a dot).
            apply_camera(self.plotter, side_camera, set_size=False)
            (x0, y0, z0), (x1, y1, z1) = self.bounds
            self.plotter.reset_camera(bounds=(x0, x1, y0, y1, z0, z1))
