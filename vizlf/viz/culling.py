"""Z-buffer rendering of only the marked cells' triangles (thesis Fig. 3.3, step 3).

One ``vtkPolyData`` per object holds all its vertices and normals; each frame
the list of visible triangles is swapped in as a new ``vtkCellArray`` built
straight from numpy (no actor per cell, no copy).  A triangle listed in
several marked cells is sent once.  Brute force is the same renderer and
window with a second, static actor per object holding every triangle.

Anti-aliasing is off so that every pixel is shaded from its centre, the
sample the exact item buffer (:func:`vizlf.visibility.item_buffer`) uses.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numba
import numpy as np

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import pyvista as pv  # noqa: E402
from vtkmodules.util import numpy_support  # noqa: E402
from vtkmodules.vtkCommonCore import VTK_INT, vtkPoints  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData  # noqa: E402
from vtkmodules.vtkRenderingCore import vtkActor, vtkPolyDataMapper  # noqa: E402

from vizlf.viz.convert import apply_camera  # noqa: E402

PALETTE = ((0.85, 0.65, 0.40), (0.45, 0.65, 0.85), (0.55, 0.80, 0.45),
           (0.85, 0.50, 0.55), (0.70, 0.60, 0.85), (0.85, 0.80, 0.45))


def _triangle_cells(conn: np.ndarray, offsets: np.ndarray) -> vtkCellArray:
    """A vtkCellArray of triangles sharing the memory of two int32 arrays:
    ``conn`` (3n,) vertex indices and ``offsets`` (n + 1,) = 0, 3, 6...

    32-bit storage, no copy: the caller keeps both arrays alive."""
    arr = vtkCellArray()
    arr.SetData(numpy_support.numpy_to_vtk(offsets, deep=False, array_type=VTK_INT),
                numpy_support.numpy_to_vtk(conn, deep=False, array_type=VTK_INT))
    return arr


@numba.njit(cache=True, nogil=True)
def _flag_triangles(offsets, triangles, local_cells, flags):
    """Flag the triangles listed by the given cells of one grid (CSR)."""
    for c in local_cells:
        for i in range(offsets[c], offsets[c + 1]):
            flags[triangles[i]] = True


@dataclass(frozen=True)
class FrameResult:
    """One rendered frame.

    Attributes
    ----------
    image : (rows, cols, 3) uint8
    triangles : triangles sent to VTK.
    ms_list : building the visible-triangle list and swapping it in.
    ms_render : VTK render plus image read-back.
    """

    image: np.ndarray
    triangles: int
    ms_list: float
    ms_render: float


class CulledRenderer:
    """Off-screen z-buffer renderer of a scene's objects.

    Each object has two actors in the same renderer, sharing its vertex and
    normal arrays: a *brute-force* actor whose polydata always holds every
    triangle (VTK keeps its buffers from frame to frame, the fair baseline),
    and a *culled* actor whose triangle list is swapped every frame.  Only
    one of the two sets is visible at a time.

    Parameters
    ----------
    meshes : sequence of vizlf.geometry.mesh.Mesh (vertices, faces, vertex_normals).
    scene_cells : vizlf.geometry.cellgrid.SceneCells over the same meshes.
    size : (width, height) of the window.
    colors : one RGB (0..1) per object (default: a fixed palette).
    """

    @classmethod
    def of_scene(cls, scene, scene_cells, size) -> CulledRenderer:
        """The renderer of a scene in its own colours: materials' colours
        clipped to [0, 1], and the scene's (linear) background sRGB-encoded,
        as the light fields store it, so that every mode of the CLI, the
        viewer and the API shows the same background."""
        from vizlf.shading import encode_srgb8

        colors = [np.clip(np.asarray(o.material.color, float), 0, 1) for o in scene.objects]
        bg = encode_srgb8(np.clip(np.asarray(scene.background, float), 0, 1)) / 255.0
        return cls(scene.meshes, scene_cells, size, colors=colors,
                   background=tuple(float(c) for c in bg))

    def __init__(self, meshes, scene_cells, size, colors=None,
                 background=(1.0, 1.0, 1.0)):
        self.meshes = list(meshes)
        self.scene_cells = scene_cells
        self.size = (int(size[0]), int(size[1]))
        self.plotter = pv.Plotter(off_screen=True, window_size=list(self.size))
        # A rendering window, not a figure: gallery scrapers skip it
        # (docs/_ext/vizlf_gallery.py), even when its owner is gone.
        self.plotter._vizlf_owned = True
        self.plotter.disable_anti_aliasing()
        self.plotter.set_background(background)
        self.polydata: list[vtkPolyData] = []  # the culled actors' inputs
        self._brute_actors, self._culled_actors = [], []
        # Per object: its faces as one int32 index array, the offsets of its
        # largest cell array, and the arrays VTK currently reads (kept alive).
        self._faces = [np.ascontiguousarray(m.faces, dtype=np.int32) for m in self.meshes]
        self._offsets = [np.arange(0, 3 * len(f) + 1, 3, dtype=np.int32) for f in self._faces]
        self._in_use = [None] * len(self.meshes)
        for k, mesh in enumerate(self.meshes):
            pts = vtkPoints()
            pts.SetData(numpy_support.numpy_to_vtk(
                np.ascontiguousarray(mesh.vertices, dtype=np.float64), deep=True))
            normals = numpy_support.numpy_to_vtk(
                np.ascontiguousarray(mesh.vertex_normals, dtype=np.float64), deep=True)
            normals.SetName("Normals")
            color = colors[k] if colors is not None else PALETTE[k % len(PALETTE)]
            for kind, actors, cells in (
                    ("brute", self._brute_actors,
                     _triangle_cells(self._faces[k].ravel(), self._offsets[k])),
                    ("culled", self._culled_actors, vtkCellArray())):
                pd = vtkPolyData()
                pd.SetPoints(pts)
                pd.GetPointData().SetNormals(normals)
                pd.SetPolys(cells)
                mapper = vtkPolyDataMapper()
                mapper.SetInputData(pd)
                mapper.ScalarVisibilityOff()
                actor = vtkActor()
                actor.SetMapper(mapper)
                actor.GetProperty().SetColor(*[float(c) for c in color])
                actor.GetProperty().SetInterpolationToGouraud()
                self.plotter.add_actor(actor, reset_camera=False, name=f"{kind}{k}")
                actors.append(actor)
            self.polydata.append(pd)
        # pyvista reads images only from a plotter that has been shown once.
        self.plotter.show(auto_close=False)
        self._flags = np.zeros(int(scene_cells.tri_base[-1]), dtype=bool)
        self._show(brute=True)
        self._frustum_name = "main-camera-frustum"

    def close(self) -> None:
        self.plotter.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def n_triangles(self) -> int:
        return int(self._flags.size)

    def _show(self, brute: bool) -> None:
        for a in self._brute_actors:
            a.SetVisibility(brute)
        for a in self._culled_actors:
            a.SetVisibility(not brute)
        self._brute = brute

    def drawn_faces(self) -> list[np.ndarray]:
        """Per object, the (n, 3) vertex indices of the triangles in the
        culled actor's current vtkCellArray, read back from VTK."""
        return [numpy_support.vtk_to_numpy(pd.GetPolys().GetConnectivityArray())
                .reshape(-1, 3).astype(np.int64) for pd in self.polydata]

    def triangles_of(self, marks: np.ndarray) -> list[np.ndarray]:
        """Per object, the sorted unique triangle ids of the marked cells.

        Same answer as ``scene_cells.triangles_of_cells``, computed with one
        flag per triangle instead of a sort: this runs every frame.
        """
        sc = self.scene_cells
        for k, grid in enumerate(sc.grids):
            local = np.flatnonzero(marks[sc.base[k]:sc.base[k + 1]])
            _flag_triangles(grid.offsets, grid.triangles, local, self._flags)
        out = [np.flatnonzero(self._flags[sc.tri_base[k]:sc.tri_base[k + 1]])
               for k in range(len(self.meshes))]
        self._flags[:] = False
        return out

    def set_triangles(self, per_object) -> int:
        """Draw the given triangles (per object ids) with the culled actors,
        or everything with the brute-force actors (None); returns how many
        triangles are drawn."""
        if per_object is None:
            self._show(brute=True)
            return self.n_triangles
        total = 0
        for k, (pd, tris) in enumerate(zip(self.polydata, per_object)):
            conn = self._faces[k][np.asarray(tris, dtype=np.int64)].ravel()
            offsets = self._offsets[k][:len(tris) + 1]
            self._in_use[k] = (conn, offsets)
            pd.SetPolys(_triangle_cells(conn, offsets))
            pd.Modified()
            total += len(tris)
        self._show(brute=False)
        return total

    def render(self, camera) -> np.ndarray:
        """Render the current triangles from ``camera``; (rows, cols, 3) uint8."""
        apply_camera(self.plotter, camera)
        self.plotter.render()
        return np.asarray(self.plotter.image)[..., :3].copy()

    def frame(self, camera, marks: np.ndarray | None = None) -> FrameResult:
        """Render the triangles of the marked cells (None = brute force), timed."""
        t0 = time.perf_counter()
        tris = None if marks is None else self.triangles_of(marks)
        n = self.set_triangles(tris)
        t1 = time.perf_counter()
        image = self.render(camera)
        t2 = time.perf_counter()
        return FrameResult(image, n, 1e3 * (t1 - t0), 1e3 * (t2 - t1))

    def side_view(self, main_camera, side_camera=None) -> np.ndarray:
        """Render the current triangles from a second camera, with the main
        camera's frustum drawn (thesis Figs. 3.9 and 3.11).

        ``side_camera`` defaults to :func:`side_camera_for`.
        """
        lo, hi = self._bounds()
        if side_camera is None:
            side_camera = side_camera_for(main_camera, lo, hi, self.size)
        depth = float(np.max(np.abs((_box_corners(lo, hi) - main_camera.position)
                                    @ main_camera.forward)))
        frustum = frustum_lines(main_camera, depth)
        self.plotter.add_mesh(frustum, color="red", line_width=2, name=self._frustum_name,
                              reset_camera=False, lighting=False)
        try:
            return self.render(side_camera)
        finally:
            self.plotter.remove_actor(self._frustum_name, reset_camera=False)

    def _bounds(self):
        allv = np.concatenate([np.asarray(m.vertices) for m in self.meshes])
        return allv.min(axis=0), allv.max(axis=0)


def _box_corners(lo, hi) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def frustum_lines(camera, depth: float) -> pv.PolyData:
    """The camera's view pyramid up to ``depth`` as line segments."""
    corners = camera.frustum_corners(depth)
    points = np.vstack([camera.position[None], corners])
    lines = []
    for i in range(4):
        lines += [2, 0, i + 1]
        lines += [2, i + 1, (i + 1) % 4 + 1]
    return pv.PolyData(points, lines=np.array(lines))


def side_camera_for(main_camera, lo, hi, size):
    """A camera looking at the scene box from the side of ``main_camera``.

    It looks along the main camera's right vector, tilted down a little, at
    the box centre, from far enough that the whole box fits with a margin;
    the main camera's frustum then enters the view from one side.
    """
    from vizlf.geometry.camera import Camera

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = 0.5 * (lo + hi)
    view = main_camera.right - 0.4 * main_camera.up
    view /= np.linalg.norm(view)
    up = main_camera.up
    right = np.cross(view, up)
    right /= np.linalg.norm(right)
    up = np.cross(right, view)
    angle = 30.0
    tan_half = np.tan(np.radians(angle) / 2) * min(1.0, size[0] / size[1])
    rel = _box_corners(lo, hi) - centre
    lateral = np.maximum(np.abs(rel @ right), np.abs(rel @ up))
    dist = 1.3 * float(np.max(lateral / tan_half - rel @ view))
    dist = max(dist, 1e-6 + float(np.linalg.norm(hi - lo)))
    return Camera.create(centre - dist * view, centre, up, angle, size)
