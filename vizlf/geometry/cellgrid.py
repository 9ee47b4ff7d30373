"""Cell grids (thesis §3.2.1): uniform 3D grids whose cells list triangles.

Each object has its own grid over its bounds (the thesis's choice); a single
scene-wide grid is the alternative.  A triangle is listed in **every** cell it
overlaps, decided by the exact separating-axis triangle/box test
(Akenine-Möller 2001).  Cells are numbered globally across objects: grid
``k`` owns ids ``base[k] .. base[k+1]-1`` and the local id of cell
``(ix, iy, iz)`` is ``(ix * ny + iy) * nz + iz``.

Triangles are named by *global triangle ids*: object ``k``'s triangle ``j`` is
``tri_base[k] + j``.  That lets a scene-wide grid list triangles of several
objects with the same machinery.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vizlf.errors import GeometryError, MemoryLimitError
from vizlf._validation import check_int_tuple
from vizlf.geometry.mesh import triangle_base

# Boxes are inflated by this fraction of a cell so that a triangle touching a
# face (in exact arithmetic) is listed in both cells despite rounding.
_INFLATE = 1e-9
# Pairs tested per vectorized batch (bounds temporary memory: about 300 B
# per pair in the overlap test).
_BATCH = 1 << 18
# Bytes per cell: CSR offsets and the per-cell count (int64 each), the
# non-empty and marking masks.
BYTES_PER_CELL = 8 + 8 + 1 + 1
DEFAULT_MEMORY_LIMIT = 2 << 30


def triangle_box_overlap(tri: np.ndarray, centre: np.ndarray, half: np.ndarray
                         ) -> np.ndarray:
    """Separating-axis test of triangles against axis-aligned boxes.

    Parameters
    ----------
    tri : (m, 3, 3) float64, triangle vertices.
    centre, half : (m, 3) or (3,) float64, box centres and half sizes.

    Returns
    -------
    overlap : (m,) bool, closed sets: touching counts as overlapping.
        Degenerate triangles (zero area) reduce to segment/point tests.
    """
    v = tri - np.asarray(centre)[..., None, :]
    h = np.broadcast_to(np.asarray(half, dtype=np.float64), (len(v), 3))
    # 1. the box's face normals: the triangle's bounds against the box.
    ok = np.all(v.min(axis=1) <= h, axis=1) & np.all(v.max(axis=1) >= -h, axis=1)
    e = np.stack([v[:, 1] - v[:, 0], v[:, 2] - v[:, 1], v[:, 0] - v[:, 2]], axis=1)
    # 2. the triangle's normal.
    n = np.cross(e[:, 0], e[:, 1])
    r = np.einsum("ij,ij->i", h, np.abs(n))
    # For a sliver the normal is rounding noise and so is the test: skip it
    # (the edge axes below still separate a segment from the box).
    scale = np.linalg.norm(e[:, 0], axis=1) * np.linalg.norm(e[:, 1], axis=1)
    sliver = np.linalg.norm(n, axis=1) <= 1e-12 * scale
    ok &= sliver | (np.abs(np.einsum("ij,ij->i", n, v[:, 0])) <= r)
    # 3. the nine cross products of box axes and triangle edges.
    eye = np.eye(3)
    for i in range(3):
        for j in range(3):
            a = np.cross(eye[j][None, :], e[:, i])
            p = np.einsum("mkj,mj->mk", v, a)
            rad = np.einsum("ij,ij->i", h, np.abs(a))
            ok &= ~((p.min(axis=1) > rad) | (p.max(axis=1) < -rad))
    return ok


@dataclass(frozen=True, eq=False)
class CellGrid:
    """One uniform grid with its cell → triangles lists (CSR).

    Attributes
    ----------
    origin, cell_size : (3,) float64, the grid's min corner and cell size.
    resolution : (nx, ny, nz)
    offsets : (n_cells + 1,) int64, CSR row pointer.
    triangles : (nnz,) int64 global triangle ids, sorted within each cell.
    """

    origin: np.ndarray
    cell_size: np.ndarray
    resolution: tuple[int, int, int]
    offsets: np.ndarray
    triangles: np.ndarray

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.resolution))

    @property
    def counts(self) -> np.ndarray:
        """Triangles per cell, (n_cells,)."""
        return np.diff(self.offsets)

    def local_index(self, ijk: np.ndarray) -> np.ndarray:
        _, ny, nz = self.resolution
        return (ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2]

    def cell_ijk(self, local: np.ndarray) -> np.ndarray:
        _, ny, nz = self.resolution
        local = np.asarray(local, dtype=np.int64)
        return np.stack([local // (ny * nz), (local // nz) % ny, local % nz], axis=1)

    def cell_bounds(self, local: np.ndarray) -> np.ndarray:
        """Boxes of cells, (n, 2, 3): min and max corners."""
        lo = self.origin + self.cell_ijk(local) * self.cell_size
        return np.stack([lo, lo + self.cell_size], axis=1)


def build_grid(vertices: np.ndarray, faces: np.ndarray, tri_ids: np.ndarray, resolution,
               bounds: np.ndarray | None = None) -> CellGrid:
    """Build a grid over triangles.

    Parameters
    ----------
    vertices : (n, 3) float64; faces : (m, 3) int vertex indices.
    tri_ids : (m,) int64 global triangle ids of those triangles.
    resolution : (nx, ny, nz)
    bounds : (2, 3) optional grid bounds (default: the triangles' bounds).

    The triangles' corners are gathered per batch, never for the whole mesh
    at once: a 3.4M-triangle mesh's (m, 3, 3) float64 copy alone is 250 MB.
    """
    res = np.array(resolution, dtype=np.int64)
    ntri = len(faces)
    chunks = [slice(a, min(a + _BATCH, ntri)) for a in range(0, ntri, _BATCH)]
    if bounds is None:
        used = np.zeros(len(vertices), bool)
        used[faces.ravel()] = True
        corners = vertices[used] if ntri else np.zeros((1, 3))
        lo, hi = corners.min(0), corners.max(0)
        del corners
    else:
        lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
    ext = hi - lo
    # A flat object (a quad) still needs cells of non-zero thickness.
    ext = np.maximum(ext, 1e-6 * max(float(ext.max()), 1e-12))
    pad = 1e-7 * ext
    lo, ext = lo - pad, ext + 2 * pad
    size = ext / res
    half = 0.5 * size * (1 + _INFLATE)
    # Each triangle's range of cells; int32 (a grid axis is far below 2**31).
    tmin = np.empty((ntri, 3), np.int32)
    tmax = np.empty((ntri, 3), np.int32)
    for sl in chunks:
        tri = vertices[faces[sl]]
        tmin[sl] = np.clip(np.floor((tri.min(axis=1) - lo) / size - _INFLATE), 0, res - 1)
        tmax[sl] = np.clip(np.floor((tri.max(axis=1) - lo) / size + _INFLATE), 0, res - 1)
    span = tmax - tmin + 1
    del tmax
    total = np.prod(span, axis=1, dtype=np.int64)
    cells_out, tris_out = [], []
    start = 0
    while start < ntri:
        # Take as many triangles as fit in one batch of candidate pairs.
        csum = np.cumsum(total[start:])
        stop = start + max(1, int(np.searchsorted(csum, _BATCH, side="right")))
        sl = slice(start, stop)
        cnt = total[sl]
        rep = np.repeat(np.arange(start, stop), cnt)
        k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        sp = span[rep].astype(np.int64)
        ijk = tmin[rep] + np.stack([k // (sp[:, 1] * sp[:, 2]), (k // sp[:, 2]) % sp[:, 1],
                                    k % sp[:, 2]], axis=1)
        centre = lo + (ijk + 0.5) * size
        keep = triangle_box_overlap(vertices[faces[rep]], centre, half)
        cells_out.append((ijk[keep, 0] * res[1] + ijk[keep, 1]) * res[2] + ijk[keep, 2])
        tris_out.append(tri_ids[rep[keep]])
        start = stop
    cells = np.concatenate(cells_out) if cells_out else np.zeros(0, np.int64)
    tris = np.concatenate(tris_out) if tris_out else np.zeros(0, np.int64)
    order = np.lexsort((tris, cells))
    cells, tris = cells[order], tris[order]
    n_cells = int(np.prod(res))
    offsets = np.zeros(n_cells + 1, np.int64)
    np.cumsum(np.bincount(cells, minlength=n_cells), out=offsets[1:])
    return CellGrid(lo, size, tuple(int(r) for r in res), offsets, tris.astype(np.int64))


def _check_memory(names, resolutions, limit) -> None:
    """Refuse grids whose cell arrays exceed ``limit`` bytes, naming the
    largest one."""
    cells = [int(np.prod(r, dtype=object)) for r in resolutions]
    need = sum(cells) * BYTES_PER_CELL
    if need > limit:
        k = int(np.argmax(cells))
        raise MemoryLimitError(
            f"{names[k]}: {cells[k]:,} cells; the cell grids need about "
            f"{need / 2**30:,.1f} GiB, above the limit of {limit / 2**30:,.1f} GiB")


class SceneCells:
    """The cell grids of a scene and the global cell numbering.

    Parameters
    ----------
    meshes : sequence of :class:`vizlf.geometry.mesh.Mesh` or ``(vertices, faces)``
    resolutions : one ``(nx, ny, nz)`` per mesh (object mode) or a single one
        (scene mode).
    mode : ``"object"`` (one grid per object, the thesis's choice) or
        ``"scene"`` (one grid over everything).
    names : how to name each resolution in errors (e.g. the scene keys
        ``objects[k].grid``); default ``resolutions[k]``.
    memory_limit : bytes; grids whose cell arrays would need more are refused
        (MemoryLimitError with the estimate) before anything is allocated.
    """

    def __init__(self, meshes, resolutions, mode: str = "object", *, names=None,
                 memory_limit: float = DEFAULT_MEMORY_LIMIT):
        if mode not in ("object", "scene"):
            raise GeometryError(f"mode: expected 'object' or 'scene', got {mode!r}")
        vf = [(np.asarray(m[0] if isinstance(m, tuple) else m.vertices, float),
               np.asarray(m[1] if isinstance(m, tuple) else m.faces, np.int64))
              for m in meshes]
        if not vf:
            raise GeometryError("meshes: expected at least one mesh")
        self.mode = mode
        self.n_objects = len(vf)
        self.tri_base = triangle_base([len(f) for _, f in vf])
        if mode == "object":
            if len(resolutions) != len(vf):
                raise GeometryError(f"resolutions: expected {len(vf)} grids, one per "
                                    f"object, got {len(resolutions)}")
            names = names or [f"resolutions[{k}]" for k in range(len(vf))]
            res = [check_int_tuple(names[k], list(r), 3) for k, r in enumerate(resolutions)]
            _check_memory(names, res, memory_limit)
            self.grids = [build_grid(v, f, self.tri_base[k] + np.arange(len(f)), r)
                          for k, ((v, f), r) in enumerate(zip(vf, res))]
        else:
            r = resolutions[0] if len(resolutions) and not np.isscalar(resolutions[0]) \
                else resolutions
            names = names or ["resolutions"]
            r = check_int_tuple(names[0], list(r), 3)
            _check_memory(names, [r], memory_limit)
            vbase = np.cumsum([0] + [len(v) for v, _ in vf])
            allf = np.concatenate([f + vbase[k] for k, (_, f) in enumerate(vf)])
            self.grids = [build_grid(np.concatenate([v for v, _ in vf]), allf,
                                     np.arange(len(allf)), r)]
        self.base = np.concatenate([[0], np.cumsum([g.n_cells for g in self.grids])])
        # All grids in flat arrays for the compiled hit -> cell lookup.
        self._packed = (
            np.array([g.origin for g in self.grids]),
            np.array([g.cell_size for g in self.grids]),
            np.array([g.resolution for g in self.grids], np.int64),
            self.base.astype(np.int64),
            np.concatenate([g.offsets for g in self.grids]),
            np.concatenate([[0], np.cumsum([g.n_cells + 1 for g in self.grids])]),
            np.concatenate([g.triangles for g in self.grids]),
            np.concatenate([[0], np.cumsum([len(g.triangles) for g in self.grids])]),
        )
        self.nonempty_mask = np.concatenate([g.counts > 0 for g in self.grids])

    @property
    def n_cells(self) -> int:
        return int(self.base[-1])

    @property
    def n_nonempty(self) -> int:
        return int(self.nonempty_mask.sum())

    @property
    def per_object_nonempty(self) -> list[int]:
        return [int((g.counts > 0).sum()) for g in self.grids]

    def grid_of_cells(self, global_ids: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.base, global_ids, side="right") - 1

    def cell_of_hits(self, object_ids, tri_ids, points) -> np.ndarray:
        """Global cell of each ray hit; the cell always lists the hit triangle.

        A hit on (or, after rounding, just past) a cell face may fall in a
        neighbour that does not list its triangle: then the nearest of the 26
        neighbours that does is taken.

        Parameters
        ----------
        object_ids, tri_ids : (n,) int, -1 for misses.
        points : (n, 3) float64 hit points.

        Returns
        -------
        cells : (n,) int64, -1 for misses.
        """
        obj = np.ascontiguousarray(object_ids, np.int64)
        tri = np.ascontiguousarray(tri_ids, np.int64)
        pts = np.ascontiguousarray(points, np.float64)
        out = np.empty(len(obj), np.int64)
        _cell_of_hits_kernel(obj, tri, pts, self.mode == "scene", self.tri_base,
                             *self._packed, out)
        return out

    def triangles_of_cells(self, global_ids) -> list[np.ndarray]:
        """Unique triangles of a set of cells, split per object.

        Parameters
        ----------
        global_ids : (m,) int global cell ids (duplicates and -1 ignored).

        Returns
        -------
        list of ``n_objects`` sorted int64 arrays of *local* triangle ids.
        """
        ids = np.unique(np.asarray(global_ids, np.int64))
        ids = ids[(ids >= 0) & (ids < self.n_cells)]
        gk = self.grid_of_cells(ids)
        parts = []
        for k, g in enumerate(self.grids):
            local = ids[gk == k] - self.base[k]
            a, b = g.offsets[local], g.offsets[local + 1]
            cnt = b - a
            if cnt.sum() == 0:
                continue
            idx = np.repeat(a - np.cumsum(cnt) + cnt, cnt) + np.arange(int(cnt.sum()))
            parts.append(g.triangles[idx])
        allt = np.unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)
        ob = np.searchsorted(self.tri_base, allt, side="right") - 1
        return [allt[ob == k] - self.tri_base[k] for k in range(self.n_objects)]

    def cell_bounds(self, global_ids) -> np.ndarray:
        """World boxes of global cells, (m, 2, 3)."""
        ids = np.asarray(global_ids, np.int64)
        out = np.zeros((len(ids), 2, 3))
        gk = self.grid_of_cells(ids)
        for k, g in enumerate(self.grids):
            sel = gk == k
            out[sel] = g.cell_bounds(ids[sel] - self.base[k])
        return out


@njit(cache=True, nogil=True)
def _listed(tris, lo, hi, t):
    """Binary search of ``t`` in the sorted slice ``tris[lo:hi]``."""
    end = hi
    while lo < hi:
        mid = (lo + hi) // 2
        if tris[mid] < t:
            lo = mid + 1
        else:
            hi = mid
    return lo < end and tris[lo] == t


@njit(cache=True, nogil=True)
def _cell_of_hits_kernel(obj, tri, pts, scene_mode, tri_base, origin, size, res, base,
                         offsets, off_ptr, tris, tri_ptr, out):
    steps = (0, -1, 1)
    for i in range(len(obj)):
        if obj[i] < 0:
            out[i] = -1
            continue
        g = 0 if scene_mode else obj[i]
        gt = tri_base[obj[i]] + tri[i]
        ny, nz = res[g, 1], res[g, 2]
        ijk = np.empty(3, np.int64)
        for k in range(3):
            c = int(np.floor((pts[i, k] - origin[g, k]) / size[g, k]))
            ijk[k] = min(max(c, 0), res[g, k] - 1)
        first = (ijk[0] * ny + ijk[1]) * nz + ijk[2]
        found = -1
        for dist in range(4):
            for a in steps:
                for b in steps:
                    for c in steps:
                        if found >= 0 or abs(a) + abs(b) + abs(c) != dist:
                            continue
                        x = min(max(ijk[0] + a, 0), res[g, 0] - 1)
                        y = min(max(ijk[1] + b, 0), ny - 1)
                        z = min(max(ijk[2] + c, 0), nz - 1)
                        local = (x * ny + y) * nz + z
                        lo = tri_ptr[g] + offsets[off_ptr[g] + local]
                        hi = tri_ptr[g] + offsets[off_ptr[g] + local + 1]
                        if lo < hi and _listed(tris, lo, hi, gt):
                            found = local
        out[i] = base[g] + (found if found >= 0 else first)
