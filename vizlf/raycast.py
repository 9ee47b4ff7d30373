"""Ray casting: one Embree scene for a whole vizlf scene, and a numpy reference.

Embree works in float32.  To keep that honest for planes far from the scene
(the thesis puts the uv plane "at infinity"), rays are clipped to the scene's
bounding box before casting, geometry is shifted and scaled to a unit box,
and each hit's distance is refined in float64 against its triangle's plane.
Both engines return the same :class:`Hits` record.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from vizlf._validation import GeometryError, check_points

# Rays shorter than this many scene diagonals count as zero-length.
_TINY = 1e-300


@dataclass(frozen=True, eq=False)
class Hits:
    """Result of casting ``n`` rays.

    Attributes
    ----------
    hit : (n,) bool
    t : (n,) float64, distance along the unit ray direction; -1 for a miss.
    object_id, tri_id : (n,) int32, -1 for a miss.
    point : (n, 3) float64, hit point (zeros for a miss).
    geom_normal : (n, 3) float64, unit triangle normal from the winding order
        (zeros for a miss or a degenerate triangle).
    shading_normal : (n, 3) float64, unit interpolated vertex normal (falls
        back to ``geom_normal``).
    bary : (n, 2) float64, Embree's ``(u, v)``: the point is
        ``(1-u-v) p0 + u p1 + v p2``.
    """

    hit: np.ndarray
    t: np.ndarray
    object_id: np.ndarray
    tri_id: np.ndarray
    point: np.ndarray
    geom_normal: np.ndarray
    shading_normal: np.ndarray
    bary: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def _unit_rows(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=1)
    ok = n > _TINY
    out = np.zeros_like(v)
    out[ok] = v[ok] / n[ok, None]
    return out, ok


def _as_vf(mesh) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(mesh, tuple):
        v, f = mesh
    else:
        v, f = mesh.vertices, mesh.faces
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


class _Geometry:
    """Per-object float64 data for refinement and normals."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, vertex_normals=None):
        self.vertices = vertices
        self.faces = faces
        tri = vertices[faces]
        self.p0 = tri[:, 0]
        self.face_normals, _ = _unit_rows(np.cross(tri[:, 1] - tri[:, 0],
                                                   tri[:, 2] - tri[:, 0]))
        if vertex_normals is None:
            acc = np.zeros_like(vertices)
            area_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            for k in range(3):
                np.add.at(acc, faces[:, k], area_n)
            vertex_normals, _ = _unit_rows(acc)
        self.vertex_normals = np.asarray(vertex_normals, dtype=np.float64)


def _finish(geoms, origins, dirs, hit, t, obj, tri, bary) -> Hits:
    """Shared tail of both engines: points, normals, placeholders."""
    n = len(t)
    point = np.zeros((n, 3))
    gn = np.zeros((n, 3))
    sn = np.zeros((n, 3))
    for k, g in enumerate(geoms):
        sel = np.flatnonzero(hit & (obj == k))
        if len(sel) == 0:
            continue
        f = tri[sel]
        gn[sel] = g.face_normals[f]
        vn = g.vertex_normals[g.faces[f]]
        u, v = bary[sel, 0:1], bary[sel, 1:2]
        s, ok = _unit_rows((1 - u - v) * vn[:, 0] + u * vn[:, 1] + v * vn[:, 2])
        s[~ok] = gn[sel][~ok]
        sn[sel] = s
    point[hit] = origins[hit] + t[hit, None] * dirs[hit]
    t = np.where(hit, t, -1.0)
    obj = np.where(hit, obj, -1).astype(np.int32)
    tri = np.where(hit, tri, -1).astype(np.int32)
    bary = np.where(hit[:, None], bary, 0.0)
    return Hits(hit, t, obj, tri, point, gn, sn, bary)


class RayCaster:
    """Embree ray caster over a list of meshes (one Embree geometry each).

    Parameters
    ----------
    meshes : sequence of :class:`vizlf.mesh.Mesh` or ``(vertices, faces)``
    threads : worker threads (default: all cores); Embree releases the GIL.
    chunk : rays per Embree call.
    """

    def __init__(self, meshes, *, threads: int | None = None, chunk: int = 32768):
        from embreex import mesh_construction, rtcore_scene

        self._pool = None
        if len(meshes) == 0:
            raise GeometryError("meshes: expected at least one mesh")
        vfs = [_as_vf(m) for m in meshes]
        self._geoms = [_Geometry(v, f, getattr(m, "vertex_normals", None)
                                 if not isinstance(m, tuple) else None)
                       for (v, f), m in zip(vfs, meshes)]
        allv = np.concatenate([v for v, _ in vfs])
        self.lo, self.hi = allv.min(axis=0), allv.max(axis=0)
        self.centre = 0.5 * (self.lo + self.hi)
        self.scale = float(max(np.linalg.norm(self.hi - self.lo), 1e-30))
        # Clip box: the bounds, padded so that float32 rounding of vertices
        # in the unit box cannot poke out of it.
        pad = 1e-4 * self.scale
        self._box_lo = (self.lo - pad - self.centre) / self.scale
        self._box_hi = (self.hi + pad - self.centre) / self.scale
        self._scene = rtcore_scene.EmbreeScene()
        self._keep = []
        for v, f in vfs:
            vl = np.ascontiguousarray((v - self.centre) / self.scale, dtype=np.float32)
            fl = np.ascontiguousarray(f, dtype=np.int32)
            self._keep.append((vl, fl, mesh_construction.TriangleMesh(self._scene, vl, fl)))
        self.threads = threads or os.cpu_count() or 1
        self.chunk = int(chunk)
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None

    @property
    def n_triangles(self) -> list[int]:
        return [len(g.faces) for g in self._geoms]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def __del__(self):
        self.close()

    def run_raw(self, origins32: np.ndarray, dirs32: np.ndarray,
                dists32: np.ndarray | None = None) -> dict:
        """Cast float32 rays in the unit-box frame, chunked over the pool.

        This is the bare embreex call (used by the ray-cast benchmark as the
        baseline); it returns embreex's dictionary of arrays.
        """
        n = len(origins32)
        bounds = list(range(0, n, self.chunk)) + [n]
        pieces = [(a, b) for a, b in zip(bounds[:-1], bounds[1:])]

        def one(ab):
            a, b = ab
            d = None if dists32 is None else dists32[a:b].copy()
            return self._scene.run(origins32[a:b], dirs32[a:b], dists=d, output=1)

        if self._pool is None or len(pieces) <= 1:
            results = [one(p) for p in pieces]
        else:
            results = list(self._pool.map(one, pieces))
        if not results:
            return {"u": np.zeros(0, np.float32), "v": np.zeros(0, np.float32),
                    "tfar": np.zeros(0, np.float32), "primID": np.zeros(0, np.int32),
                    "geomID": np.zeros(0, np.int32)}
        return {k: np.concatenate([r[k] for r in results])
                for k in ("u", "v", "tfar", "primID", "geomID")}

    def cast(self, origins, directions, tnear: float = 0.0, tfar: float = np.inf
             ) -> Hits:
        """Cast rays ``origins + t * unit(directions)``, ``tnear <= t <= tfar``.

        Parameters
        ----------
        origins, directions : (n, 3) float arrays; zero directions miss.
        tnear, tfar : bounds on the world distance of accepted hits.

        Returns
        -------
        Hits
        """
        o = check_points("origins", origins)
        d, ok = _unit_rows(check_points("directions", directions))
        if len(o) != len(d):
            raise GeometryError(f"directions: expected {len(o)} rows to match "
                                f"origins, got {len(d)}")
        n = len(o)
        ol = (o - self.centre) / self.scale
        near = np.full(n, tnear / self.scale)
        far = np.full(n, min(tfar, 1e300) / self.scale)
        # Slab test against the padded box, in float64.
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            inv = np.where(np.abs(d) > _TINY, 1.0 / np.where(d == 0, 1.0, d), np.inf)
            t1 = (self._box_lo - ol) * inv
            t2 = (self._box_hi - ol) * inv
        tmin = np.where(np.isfinite(inv), np.minimum(t1, t2), -np.inf)
        tmax = np.where(np.isfinite(inv), np.maximum(t1, t2), np.inf)
        # An axis-parallel ray outside the slab of that axis misses.
        outside = ~np.isfinite(inv) & ((ol < self._box_lo) | (ol > self._box_hi))
        t_in = np.maximum(tmin.max(axis=1), near)
        t_out = np.minimum(tmax.min(axis=1), far)
        live = ok & ~outside.any(axis=1) & (t_in <= t_out)
        # Starting the Embree ray a little before the box entry keeps a hit
        # on the box boundary; nothing lies between the backed-off start and
        # the box, so no false hit can come from it.
        back = np.where(t_in > near, 1e-3, 0.0)
        start = np.where(live, t_in - back, 0.0)
        length = np.where(live, t_out - start, 0.0)
        sel = np.flatnonzero(live)
        o32 = np.ascontiguousarray(ol[sel] + start[sel, None] * d[sel], dtype=np.float32)
        d32 = np.ascontiguousarray(d[sel], dtype=np.float32)
        l32 = np.ascontiguousarray(np.minimum(length[sel], 3.0e38), dtype=np.float32)
        raw = self.run_raw(o32, d32, l32)

        hit = np.zeros(n, bool)
        obj = np.full(n, -1, np.int64)
        tri = np.full(n, -1, np.int64)
        t = np.zeros(n)
        bary = np.zeros((n, 2))
        hs = raw["geomID"] >= 0
        idx = sel[hs]
        hit[idx] = True
        obj[idx] = raw["geomID"][hs]
        tri[idx] = raw["primID"][hs]
        t[idx] = (start[idx] + raw["tfar"][hs].astype(np.float64)) * self.scale
        bary[idx, 0] = raw["u"][hs]
        bary[idx, 1] = raw["v"][hs]
        self._refine(o, d, hit, obj, tri, t)
        hit &= (t >= tnear) & (t <= tfar)
        return _finish(self._geoms, o, d, hit, t, obj, tri, bary)

    def _refine(self, o, d, hit, obj, tri, t) -> None:
        """Replace Embree's float32 distance by the float64 plane distance."""
        for k, g in enumerate(self._geoms):
            sel = np.flatnonzero(hit & (obj == k))
            if len(sel) == 0:
                continue
            nrm = g.face_normals[tri[sel]]
            denom = np.einsum("ij,ij->i", d[sel], nrm)
            num = np.einsum("ij,ij->i", g.p0[tri[sel]] - o[sel], nrm)
            # Grazing hits keep Embree's value: the plane distance is
            # ill-conditioned there.
            good = np.abs(denom) > 1e-6
            tr = np.where(good, num / np.where(good, denom, 1.0), t[sel])
            close = np.abs(tr - t[sel]) <= 1e-3 * self.scale
            t[sel] = np.where(good & close, tr, t[sel])


def reference_cast(meshes, origins, directions, tnear: float = 0.0,
                   tfar: float = np.inf, *, block: int = 2048) -> Hits:
    """Pure-numpy float64 Möller–Trumbore over every triangle (slow; tests).

    Same contract as :meth:`RayCaster.cast`.  Cost is rays x triangles.
    """
    o = check_points("origins", origins)
    d, ok = _unit_rows(check_points("directions", directions))
    geoms = [_Geometry(*_as_vf(m), getattr(m, "vertex_normals", None)
                       if not isinstance(m, tuple) else None) for m in meshes]
    n = len(o)
    best_t = np.full(n, np.inf)
    obj = np.full(n, -1, np.int64)
    tri = np.full(n, -1, np.int64)
    bary = np.zeros((n, 2))
    for k, g in enumerate(geoms):
        tv = g.vertices[g.faces]
        p0, e1, e2 = tv[:, 0], tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0]
        for a in range(0, n, block):
            b = min(a + block, n)
            dd, oo = d[a:b, None, :], o[a:b, None, :]
            pv = np.cross(dd, e2[None])
            det = np.einsum("ijk,jk->ij", pv, e1)
            good = np.abs(det) > 1e-300
            inv = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)
            tvec = oo - p0[None]
            u = np.einsum("ijk,ijk->ij", tvec, pv) * inv
            qv = np.cross(tvec, e1[None])
            v = np.einsum("ijk,ik->ij", qv, d[a:b]) * inv
            tt = np.einsum("ijk,jk->ij", qv, e2) * inv
            valid = good & (u >= 0) & (v >= 0) & (u + v <= 1) & (tt >= tnear) & (tt <= tfar)
            tt = np.where(valid, tt, np.inf)
            j = np.argmin(tt, axis=1)
            tj = tt[np.arange(b - a), j]
            better = (tj < best_t[a:b]) & ok[a:b]
            rows = np.flatnonzero(better) + a
            best_t[rows] = tj[better]
            obj[rows] = k
            tri[rows] = j[better]
            bary[rows, 0] = u[np.flatnonzero(better), j[better]]
            bary[rows, 1] = v[np.flatnonzero(better), j[better]]
    hit = np.isfinite(best_t)
    t = np.where(hit, best_t, 0.0)
    return _finish(geoms, o, d, hit, t, obj, tri, bary)
