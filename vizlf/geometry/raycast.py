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
from numba import njit

from vizlf.errors import GeometryError
from vizlf._validation import check_points
from vizlf.geometry.mesh import triangle_base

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
    # Divide by the largest component first: norms of huge or denormal
    # vectors would overflow or underflow.
    m = np.abs(v).max(axis=1, keepdims=True)
    v = np.divide(v, m, out=np.zeros_like(v, dtype=np.float64), where=m > 0)
    n = np.linalg.norm(v, axis=1)
    ok = n > _TINY
    out = np.zeros_like(v)
    out[ok] = v[ok] / n[ok, None]
    return out, ok


def _as_vf(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    if isinstance(mesh, tuple):
        return np.asarray(mesh[0], np.float64), _index_array(mesh[1]), None
    return (np.asarray(mesh.vertices, np.float64), _index_array(mesh.faces),
            getattr(mesh, "vertex_normals", None))


def _index_array(faces) -> np.ndarray:
    # A mesh's int32 faces are used as they are (Embree takes int32): an
    # int64 copy of a 3.4M-triangle mesh's is 83 MB more.
    f = np.asarray(faces)
    return f if f.dtype in (np.int32, np.int64) else f.astype(np.int64)


# Triangles per chunk of the geometry's normals (bounds their temporaries).
_GEOMETRY_CHUNK = 1 << 18


class _Geometry:
    """All objects' float64 triangles, concatenated, for refinement and normals."""

    def __init__(self, meshes):
        parts = [_as_vf(m) for m in meshes]
        self.vertices = [v for v, _, _ in parts]
        self.faces = [f for _, f, _ in parts]
        vbase = np.concatenate([[0], np.cumsum([len(v) for v in self.vertices])])
        self.tri_base = triangle_base([len(f) for f in self.faces])
        # One mesh (the big ones) is used as is: no concatenated copies.
        one = len(parts) == 1
        allv = self.vertices[0] if one else np.concatenate(self.vertices)
        allf = self.faces[0] if one else np.concatenate(
            [f + vbase[k] for k, f in enumerate(self.faces)])
        self.all_faces = np.ascontiguousarray(allf)
        self.p0 = allv[self.all_faces[:, 0]]
        self.face_normals = np.empty_like(self.p0)
        # Vertex normals of meshes without their own: the area-weighted sum
        # of their faces' normals.
        need = [k for k, (_, _, vn) in enumerate(parts) if vn is None]
        acc = np.zeros_like(allv) if need else None
        # In chunks: the (m, 3, 3) corners of a 3.4M-triangle mesh and the
        # temporaries around them would be a gigabyte at once.
        for a in range(0, len(allf), _GEOMETRY_CHUNK):
            sl = slice(a, a + _GEOMETRY_CHUNK)
            f, p0 = self.all_faces[sl], self.p0[sl]
            area_n = np.cross(allv[f[:, 1]] - p0, allv[f[:, 2]] - p0)
            self.face_normals[sl] = _unit_rows(area_n)[0]
            if acc is not None:
                for j in range(3):
                    np.add.at(acc, f[:, j], area_n)
        vnorms = [np.asarray(vn, np.float64) if vn is not None
                  else _unit_rows(acc[vbase[k]:vbase[k + 1]])[0]
                  for k, (_, _, vn) in enumerate(parts)]
        self.vertex_normals = np.ascontiguousarray(vnorms[0] if one
                                                   else np.concatenate(vnorms))


@njit(cache=True, nogil=True)
def _clip_kernel(o, d, centre, scale, lo, hi, near, far, u_dir, start, o32, d32, l32):
    """Unit directions; clip to the box; float32 rays in the unit-box frame.

    Dead rays (zero direction, missing the box) get an origin outside the box
    pointing away and zero length, so Embree reports a miss for them.
    """
    for i in range(o.shape[0]):
        m = max(abs(d[i, 0]), abs(d[i, 1]), abs(d[i, 2]))
        alive = m > 0.0
        dn = 0.0
        for k in range(3):
            u_dir[i, k] = d[i, k] / m if alive else 0.0
            dn += u_dir[i, k] ** 2
        dn = np.sqrt(dn)
        t_in, t_out = near, far
        for k in range(3):
            u_dir[i, k] = u_dir[i, k] / dn if alive else 0.0
        for k in range(3):
            ol = (o[i, k] - centre[k]) / scale
            if abs(u_dir[i, k]) > _TINY:
                t1 = (lo[k] - ol) / u_dir[i, k]
                t2 = (hi[k] - ol) / u_dir[i, k]
                if t1 > t2:
                    t1, t2 = t2, t1
                t_in = max(t_in, t1)
                t_out = min(t_out, t2)
            elif ol < lo[k] or ol > hi[k]:
                alive = False
        if not alive or t_in > t_out:
            start[i] = 0.0
            for k in range(3):
                o32[i, k] = 2.0 * hi[k] - lo[k] if k == 0 else 0.0
                d32[i, k] = 1.0 if k == 0 else 0.0
            l32[i] = 0.0
            continue
        # Starting a little before the box entry keeps hits on the box
        # boundary; nothing lies between that start and the box.
        s = t_in - 1e-3 if t_in > near else t_in
        start[i] = s
        for k in range(3):
            o32[i, k] = (o[i, k] - centre[k]) / scale + s * u_dir[i, k]
            d32[i, k] = u_dir[i, k]
        l32[i] = min(t_out - s, 3.0e38)


@njit(cache=True, nogil=True)
def _gather_kernel(o, u_dir, start, geom, prim, tfar, bu, bv, scale, tnear, tlimit,
                   tri_base, faces, p0, fnorm, vnorm,
                   hit, t, obj, tri, point, gn, sn, bary):
    """Hit records: float64 plane-refined distance, points, normals."""
    for i in range(o.shape[0]):
        g = geom[i]
        ok = g >= 0
        if ok:
            gt = tri_base[g] + prim[i]
            te = (start[i] + tfar[i]) * scale
            denom = 0.0
            num = 0.0
            for k in range(3):
                denom += u_dir[i, k] * fnorm[gt, k]
                num += (p0[gt, k] - o[i, k]) * fnorm[gt, k]
            # Grazing hits keep the engine's distance: the plane distance is
            # ill-conditioned there.
            if abs(denom) > 1e-6:
                tr = num / denom
                if abs(tr - te) <= 1e-3 * scale:
                    te = tr
            ok = te >= tnear and te <= tlimit
        hit[i] = ok
        if not ok:
            t[i] = -1.0
            obj[i] = -1
            tri[i] = -1
            for k in range(3):
                point[i, k] = 0.0
                gn[i, k] = 0.0
                sn[i, k] = 0.0
            bary[i, 0] = 0.0
            bary[i, 1] = 0.0
            continue
        t[i] = te
        obj[i] = g
        tri[i] = prim[i]
        bary[i, 0] = bu[i]
        bary[i, 1] = bv[i]
        w0 = 1.0 - bu[i] - bv[i]
        nn = 0.0
        for k in range(3):
            point[i, k] = o[i, k] + te * u_dir[i, k]
            gn[i, k] = fnorm[gt, k]
            s = (w0 * vnorm[faces[gt, 0], k] + bu[i] * vnorm[faces[gt, 1], k]
                 + bv[i] * vnorm[faces[gt, 2], k])
            sn[i, k] = s
            nn += s * s
        nn = np.sqrt(nn)
        for k in range(3):
            sn[i, k] = sn[i, k] / nn if nn > _TINY else gn[i, k]


def _empty_hits(n: int) -> tuple:
    return (np.zeros(n, np.bool_), np.zeros(n), np.zeros(n, np.int32),
            np.zeros(n, np.int32), np.zeros((n, 3)), np.zeros((n, 3)),
            np.zeros((n, 3)), np.zeros((n, 2)))


def _check_rays(origins, directions) -> tuple[np.ndarray, np.ndarray]:
    o = np.ascontiguousarray(check_points("origins", origins))
    d = np.ascontiguousarray(check_points("directions", directions))
    if len(o) != len(d):
        raise GeometryError(f"directions: expected {len(o)} rows to match "
                            f"origins, got {len(d)}")
    return o, d


class RayCaster:
    """Embree ray caster over a list of meshes (one Embree geometry each).

    Parameters
    ----------
    meshes : sequence of :class:`vizlf.geometry.mesh.Mesh` or ``(vertices, faces)``
    threads : worker threads (default: all cores); Embree and the numba
        kernels release the GIL.
    chunk : rays per Embree call.
    """

    def __init__(self, meshes, *, threads: int | None = None, chunk: int = 32768):
        from embreex import mesh_construction, rtcore_scene

        self._pool = None
        if len(meshes) == 0:
            raise GeometryError("meshes: expected at least one mesh")
        self._geom = _Geometry(meshes)
        self.lo = np.min([v.min(axis=0) for v in self._geom.vertices], axis=0)
        self.hi = np.max([v.max(axis=0) for v in self._geom.vertices], axis=0)
        self.centre = 0.5 * (self.lo + self.hi)
        self.scale = float(max(np.linalg.norm(self.hi - self.lo), 1e-30))
        # Clip box: the bounds, padded so that float32 rounding of vertices
        # in the unit box cannot poke out of it.
        pad = 1e-4 * self.scale
        self._box_lo = (self.lo - pad - self.centre) / self.scale
        self._box_hi = (self.hi + pad - self.centre) / self.scale
        self._scene = rtcore_scene.EmbreeScene()
        self._keep = []
        for v, f in zip(self._geom.vertices, self._geom.faces):
            vl = np.ascontiguousarray((v - self.centre) / self.scale, dtype=np.float32)
            fl = np.ascontiguousarray(f, dtype=np.int32)
            self._keep.append((vl, fl, mesh_construction.TriangleMesh(self._scene, vl, fl)))
        self.threads = threads or os.cpu_count() or 1
        self.chunk = int(chunk)
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None

    @property
    def n_triangles(self) -> list[int]:
        return [len(f) for f in self._geom.faces]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def __del__(self):
        self.close()

    def _map(self, fn, n: int) -> None:
        pieces = [(a, min(a + self.chunk, n)) for a in range(0, n, self.chunk)]
        if self._pool is None or len(pieces) <= 1:
            for p in pieces:
                fn(*p)
        else:
            for _ in self._pool.map(lambda p: fn(*p), pieces):
                pass

    def run_raw(self, origins32: np.ndarray, dirs32: np.ndarray) -> dict:
        """The bare embreex call, chunked over the pool (the benchmark's
        baseline): float32 rays in the unit-box frame, embreex's outputs."""
        n = len(origins32)
        out = {"u": np.zeros(n, np.float32), "v": np.zeros(n, np.float32),
               "tfar": np.zeros(n, np.float32), "primID": np.zeros(n, np.int32),
               "geomID": np.zeros(n, np.int32)}

        def one(a, b):
            r = self._scene.run(origins32[a:b], dirs32[a:b], output=1)
            for k in out:
                out[k][a:b] = r[k]

        self._map(one, n)
        return out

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
        o, d = _check_rays(origins, directions)
        n = len(o)
        g = self._geom
        near, far = tnear / self.scale, min(tfar, 1e300) / self.scale
        u_dir = np.empty((n, 3))
        start = np.empty(n)
        out = _empty_hits(n)

        def one(a, b):
            o32 = np.empty((b - a, 3), np.float32)
            d32 = np.empty((b - a, 3), np.float32)
            l32 = np.empty(b - a, np.float32)
            _clip_kernel(o[a:b], d[a:b], self.centre, self.scale, self._box_lo,
                         self._box_hi, near, far, u_dir[a:b], start[a:b], o32, d32, l32)
            r = self._scene.run(o32, d32, dists=l32, output=1)
            _gather_kernel(o[a:b], u_dir[a:b], start[a:b], r["geomID"], r["primID"],
                           r["tfar"], r["u"], r["v"], self.scale, tnear, tfar,
                           g.tri_base, g.all_faces, g.p0, g.face_normals, g.vertex_normals,
                           *[x[a:b] for x in out])

        self._map(one, n)
        return Hits(*out)


def reference_cast(meshes, origins, directions, tnear: float = 0.0,
                   tfar: float = np.inf, *, block: int = 2048) -> Hits:
    """Pure-numpy float64 Möller–Trumbore over every triangle (slow; tests).

    Same contract as :meth:`RayCaster.cast`.  Cost is rays x triangles.
    """
    o, d = _check_rays(origins, directions)
    d, ok = _unit_rows(d)
    g = _Geometry(meshes)
    n = len(o)
    best_t = np.full(n, np.inf)
    geom = np.full(n, -1, np.int32)
    prim = np.full(n, -1, np.int32)
    bu, bv = np.zeros(n), np.zeros(n)
    for k, (v, f) in enumerate(zip(g.vertices, g.faces)):
        tv = v[f]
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
            w = np.einsum("ijk,ik->ij", qv, d[a:b]) * inv
            tt = np.einsum("ijk,jk->ij", qv, e2) * inv
            # A ray through a shared edge or vertex must hit one of the
            # triangles: accept barycentrics a rounding error outside.
            eps = 1e-12
            valid = (good & (u >= -eps) & (w >= -eps) & (u + w <= 1 + eps)
                     & (tt >= tnear) & (tt <= tfar))
            tt = np.where(valid, tt, np.inf)
            j = np.argmin(tt, axis=1)
            rows = np.arange(b - a)
            better = (tt[rows, j] < best_t[a:b]) & ok[a:b]
            r = rows[better]
            best_t[r + a] = tt[r, j[better]]
            geom[r + a] = k
            prim[r + a] = j[better]
            bu[r + a] = u[r, j[better]]
            bv[r + a] = w[r, j[better]]
    out = _empty_hits(n)
    _gather_kernel(o, d, np.where(np.isfinite(best_t), best_t, 0.0), geom, prim,
                   np.zeros(n), bu, bv, 1.0, tnear, tfar, g.tri_base, g.all_faces,
                   g.p0, g.face_normals, g.vertex_normals, *out)
    return Hits(*out)


def benchmark(meshes, origins, directions, *, repeats: int = 5,
              threads: int | None = None) -> list[dict]:
    """Rays/s of :meth:`RayCaster.cast` against bare embreex on the same rays.

    The bare call is what a user of embreex would write after normalizing the
    scene to a unit box: float32 rays from the original origins, one
    ``scene.run`` per chunk.  Each configuration is timed ``repeats`` times;
    the median is reported.

    Returns
    -------
    rows : list of dicts with ``engine``, ``threads``, ``rays``, ``median_s``,
        ``rays_per_s`` and, for the wrapper, ``overhead`` (its time over the
        bare call's with the same threads).
    """
    import statistics
    import time

    o, d = _check_rays(origins, directions)
    rows = []
    for nthreads in sorted({1, threads or os.cpu_count() or 1}):
        caster = RayCaster(meshes, threads=nthreads)
        du, _ = _unit_rows(d)
        o32 = np.ascontiguousarray((o - caster.centre) / caster.scale, dtype=np.float32)
        d32 = np.ascontiguousarray(du, dtype=np.float32)
        caster.cast(o[:8], d[:8])  # compile the kernels outside the timing
        timings = {"embreex": [], "vizlf": []}
        for _ in range(repeats):
            t0 = time.perf_counter()
            caster.run_raw(o32, d32)
            timings["embreex"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            caster.cast(o, d)
            timings["vizlf"].append(time.perf_counter() - t0)
        bare = statistics.median(timings["embreex"])
        for engine, ts in timings.items():
            med = statistics.median(ts)
            row = {"engine": engine, "threads": nthreads, "rays": len(o),
                   "median_s": med, "rays_per_s": len(o) / max(med, 1e-12)}
            if engine == "vizlf":
                row["overhead"] = med / max(bare, 1e-12)
            rows.append(row)
        caster.close()
    return rows
