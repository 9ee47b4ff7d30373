"""Relighting of extended light fields (thesis ch. 4, Table 4.1).

Every method renders one camera view from a :class:`~vizlf.lightfield.LightField`
in four stages, each timed:

1. **resample** — the camera's rays inside the projected overlap of the two
   rectangles, their continuous ``(u, v, s, t)`` and the filter's neighbours
   (``none``, ``uv``, ``st``, ``uvst``: 1, 4, 4 or 16 samples).
2. **intersection** (§4.2.5) — each neighbour's stored hit is re-measured
   along the *query* ray from its uv-plane point (its distance to the uv plane
   divided by ``q . n_uv``), and those distances are interpolated with the
   filter's weights over the accepted neighbours; the point is the query
   ray's uv point plus that distance along the ray.  Empty neighbours are
   never accepted (their weight is dropped and the others renormalized).
   With ``depth_threshold`` set, neighbours whose distance differs from the
   *reference* neighbour's (the non-empty neighbour of largest weight) by
   more than the threshold are rejected too (the silhouette heuristic the
   thesis suggested).  A pixel is object where the interpolated coverage
   (alpha) is at least 1/2; elsewhere it shows the background.
3. **normal** (§4.2.7) — A1.x: the stored normals of the accepted neighbours
   averaged with the same weights; A2.x: approximated from four neighbouring
   intersection points (the 2×2 st neighbours of each uv neighbour, each the
   sample's own stored hit), ``N = normalize((P11 - P00) x (P01 - P10))``
   with ``Pab`` at ``(s_a, t_b)``; a rejected or empty neighbour's point is
   replaced by the query's own estimated point.  With a bilinear uv filter
   the four uv neighbours' normals are averaged with the uv weights.
   Normals always face the viewer.  Fallback when the average or the cross
   product vanishes (coincident or collinear points, ``|N|`` below 1e-9 of the
   product of the diagonals' lengths): the normal of the reference
   neighbour (A1.x), then ``-q`` (the surface faces the viewer).
4. **shading** — eq. 4.1 / 4.2 with :func:`vizlf.shading.shade`, the very
   function the ray-traced reference uses:

   * A0: the resampled radiance, no shading.
   * A1.1 / A2.1: stored radiance plus the new lights on a fixed neutral
     grey (eq. 4.2, no global ambient).
   * A1.2 / A2.2: stored ``kd`` with the object's ``ka, ks, e`` (looked up
     by the stored object id), all lights new, eq. 4.1 with global ambient.
   * A1.3 / A2.3: stored radiance minus the capture lights' contribution
     (object material, estimated point and normal), plus the new lights.

Options (:class:`RelightOptions`): ``depth_threshold`` (world units),
``after_lighting`` (shade every accepted neighbour at its own distance
along the query ray and with its own normal/kd/radiance, then interpolate
the colours; for A2.x each neighbour's normal is approximated from its own
diagonal st neighbours, :func:`sample_normals_approx`), ``highlights_only``
(no diffuse term).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from vizlf.errors import MemoryLimitError, VizlfError
from vizlf._validation import check_positive
from vizlf.vocabulary import CHANNEL_IMAGES, METHODS, check_choice, filter_axes
from vizlf.lightfield import (CHUNK, NEUTRAL, LightField, View, blend,
                              display_image, resample_channel,
                              pixel_neighbours, render_samples, resample, scatter,
                              view_of)
from vizlf.shading import Light, Material, ShadingTerms, shade

_ADDITIVE = ("A1.1", "A2.1")          # keep radiance, add lights (eq. 4.2)
_SPECIFIED = ("A1.2", "A2.2")         # stored kd, all lights new (eq. 4.1)
_REMOVING = ("A1.3", "A2.3")          # subtract capture lights, add new ones
_STORED_NORMAL = ("A1.1", "A1.2", "A1.3")


def check_depth_threshold(value) -> float | None:
    """``value`` as a float, ``None`` (or inf) meaning no rejection.

    The kernels read a negative threshold as "none" and ``abs(d) > nan`` is
    false, so an unchecked negative or NaN threshold would silently disable
    the rejection.

    Raises
    ------
    VizlfError
        Not a number, negative or NaN.
    """
    if value is None:
        return None
    if isinstance(value, numbers.Real) and not isinstance(value, bool) \
            and value == math.inf:
        return math.inf
    return check_positive("depth_threshold", value, allow_zero=True, error=VizlfError)


@dataclass(frozen=True)
class RelightOptions:
    """Variants the thesis proposed but did not build.

    depth_threshold : float or None
        Reject neighbours whose distance along the query ray differs from the
        reference neighbour's by more than this (world units).
    after_lighting : bool
        Interpolate colours after shading each neighbour instead of
        interpolating geometry before shading.
    highlights_only : bool
        Drop the diffuse term of the new lights (add highlights only).
    """

    depth_threshold: float | None = None
    after_lighting: bool = False
    highlights_only: bool = False

    def __post_init__(self):
        object.__setattr__(self, "depth_threshold",
                           check_depth_threshold(self.depth_threshold))

    def label(self) -> str:
        parts = []
        if self.depth_threshold is not None:
            parts.append(f"thr={self.depth_threshold:g}")
        if self.after_lighting:
            parts.append("after")
        if self.highlights_only:
            parts.append("highlights")
        return "+".join(parts) or "-"


@dataclass(frozen=True, eq=False)
class Illumination:
    """What the scene says about surfaces and lights beyond the field.

    materials : per-object materials (index = stored object id).
    ambient : global ambient ``I_a`` (linear RGB).
    capture_lights : the lights the radiance was captured with.
    background : linear RGB.
    neutral : the fixed grey of A1.1 / A2.1.
    """

    materials: tuple[Material, ...]
    ambient: np.ndarray
    capture_lights: tuple[Light, ...]
    background: np.ndarray
    neutral: Material = NEUTRAL

    @classmethod
    def from_scene(cls, scene, neutral: Material | None = None) -> "Illumination":
        from vizlf.lightfield import plan_from_scene
        if neutral is None:
            try:
                neutral = plan_from_scene(scene).neutral
            except VizlfError:
                neutral = NEUTRAL
        return cls(tuple(o.material for o in scene.objects),
                   np.asarray(scene.ambient, float).reshape(3),
                   tuple(lt for lt in scene.lights if lt.role == "capture"),
                   np.asarray(scene.background, float).reshape(3), neutral)


@dataclass(eq=False)
class RelightResult:
    """One rendered view.

    Attributes
    ----------
    image : (rows, cols, 3) float64 linear RGB (not clipped).
    mask : (rows, cols) bool, object pixels (None for A0 without a coverage,
        depth or object channel).
    point, normal : (rows, cols, 3) float64 estimated intersection and unit
        normal (zeros off the object; None when not computed).
    inside : (rows, cols) bool, the projected overlap.
    timings : seconds per stage: ``rays``, ``resample``, ``intersection``,
        ``normal``, ``shading``, ``total``.
    """

    image: np.ndarray
    mask: np.ndarray | None
    _point: object
    _normal: object
    inside: np.ndarray
    timings: dict = field(default_factory=dict)

    # Point and normal images are scattered on first use (metrics, channel
    # images): a render that only shows colour does not pay for them.
    @property
    def point(self) -> np.ndarray | None:
        if callable(self._point):
            self._point = self._point()
        return self._point

    @property
    def normal(self) -> np.ndarray | None:
        if callable(self._normal):
            self._normal = self._normal()
        return self._normal


# --------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------

@numba.njit(cache=True, inline="always")
def _pixel_intersect(qn, idx, w, M, z, empty, alpha, thr, wacc):
    """One ray's stage 2: fills ``wacc[:M]``; returns (reference sample or
    -1, distance along the ray from its uv point, interpolated coverage)."""
    best = -1
    bw = -1.0
    occ = 0.0
    for j in range(M):
        wacc[j] = 0.0
        r = idx[j]
        if not empty[r]:
            occ += w[j] * alpha[r]
            if w[j] > bw:
                bw = w[j]
                best = j
    if best < 0:
        return -1, 0.0, occ
    dref = z[idx[best]] / qn
    s = 0.0
    acc = 0.0
    for j in range(M):
        r = idx[j]
        if empty[r]:
            continue
        dj = z[r] / qn
        if thr >= 0.0 and abs(dj - dref) > thr:
            continue
        wacc[j] = w[j]
        s += w[j]
        acc += w[j] * dj
    if s > 0.0:
        for j in range(M):
            wacc[j] /= s
        return idx[best], acc / s, occ
    # Only zero-weight neighbours are non-empty (a border clamp): the
    # reference alone decides.
    wacc[best] = 1.0
    return idx[best], dref, occ


@numba.njit(parallel=True, cache=True)
def _intersect_kernel(qn, idx, w, z, empty, alpha, thr, wacc, delta, occ, ref):
    n, M = idx.shape
    for i in numba.prange(n):
        r, d, o = _pixel_intersect(qn[i], idx[i], w[i], M, z, empty, alpha, thr, wacc[i])
        ref[i] = r
        delta[i] = d
        occ[i] = o


@numba.njit(cache=True, inline="always")
def _bil(a, n):
    x = a - 0.5
    i0 = math.floor(x)
    f = x - i0
    i1 = i0 + 1
    i0 = min(max(i0, 0), n - 1)
    i1 = min(max(i1, 0), n - 1)
    return i0, i1, f


@numba.njit(cache=True, inline="always")
def _corner(r, points, empty, z, qn, delta, thr, px, py, pz):
    if empty[r] or (thr >= 0.0 and abs(z[r] / qn - delta) > thr):
        return px, py, pz
    return points[r, 0], points[r, 1], points[r, 2]


@numba.njit(cache=True)
def _diag_normal(a0, a1, a2, b0, b1, b2, c0, c1, c2, e0, e1, e2, qx, qy, qz):
    # a = P00, b = P01, c = P10, e = P11.
    d1x = e0 - a0
    d1y = e1 - a1
    d1z = e2 - a2
    d2x = b0 - c0
    d2y = b1 - c1
    d2z = b2 - c2
    # Each diagonal divided by its largest component: the test below is
    # scale-free in exact arithmetic, and this keeps it so in floating point
    # (|d1|^2 |d2|^2 would under- or overflow for quads below ~1e-75 or
    # above ~1e75).
    m1 = max(abs(d1x), abs(d1y), abs(d1z))
    m2 = max(abs(d2x), abs(d2y), abs(d2z))
    if not (0.0 < m1 < math.inf and 0.0 < m2 < math.inf):
        return -qx, -qy, -qz, False
    d1x /= m1
    d1y /= m1
    d1z /= m1
    d2x /= m2
    d2y /= m2
    d2z /= m2
    cx = d1y * d2z - d1z * d2y
    cy = d1z * d2x - d1x * d2z
    cz = d1x * d2y - d1y * d2x
    cn = math.sqrt(cx * cx + cy * cy + cz * cz)
    scale = math.sqrt((d1x * d1x + d1y * d1y + d1z * d1z)
                      * (d2x * d2x + d2y * d2y + d2z * d2z))
    if not (cn > 1e-9 * scale and cn > 0.0):
        return -qx, -qy, -qz, False
    if cx * qx + cy * qy + cz * qz > 0.0:
        cn = -cn
    return cx / cn, cy / cn, cz / cn, True


def diagonal_normals(p00, p01, p10, p11, q) -> tuple[np.ndarray, np.ndarray]:
    """``normalize((P11 - P00) x (P01 - P10))`` turned to face ``-q``.

    Parameters
    ----------
    p00, p01, p10, p11 : (n, 3) float arrays, the four intersection points.
    q : (n, 3) unit query ray directions.

    Returns
    -------
    normals : (n, 3) float64 unit vectors; ``-q`` where the product vanishes.
    ok : (n,) bool, False where the points are coincident or collinear
        (``|cross| <= 1e-9 |d1| |d2|``) and the fallback was used.
    """
    arrs = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 3)
            for a in (p00, p01, p10, p11, q)]
    n = len(arrs[0])
    out = np.empty((n, 3))
    ok = np.empty(n, bool)
    for i in range(n):
        x, y, z, good = _diag_normal(*arrs[0][i], *arrs[1][i], *arrs[2][i], *arrs[3][i],
                                     *arrs[4][i])
        out[i] = (x, y, z)
        ok[i] = good
    return out, ok


@numba.njit(cache=True, inline="always")
def _pixel_approx_normal(c, nu, nv, ns, nt, uv_bil, points, empty, z, qn, delta, thr,
                         px, py, pz, qx, qy, qz):
    """One ray's stage 3 for A2.x (see the module docstring)."""
    if uv_bil:
        u0, u1, fu = _bil(c[0], nu)
        v0, v1, fv = _bil(c[1], nv)
    else:
        u0 = min(max(math.floor(c[0]), 0), nu - 1)
        v0 = min(max(math.floor(c[1]), 0), nv - 1)
        u1, v1, fu, fv = u0, v0, 0.0, 0.0
    s0, s1, _fs = _bil(c[2], ns)
    t0, t1, _ft = _bil(c[3], nt)
    ax = 0.0
    ay = 0.0
    az = 0.0
    for a in range(4 if uv_bil else 1):
        iu = u1 if a >= 2 else u0
        iv = v1 if a % 2 == 1 else v0
        wuv = 1.0
        if uv_bil:
            wuv = (fu if a >= 2 else 1.0 - fu) * (fv if a % 2 == 1 else 1.0 - fv)
            if wuv == 0.0:
                continue
        base = (iu * nv + iv) * ns
        # P00 (s0, t0), P01 (s0, t1), P10 (s1, t0), P11 (s1, t1).
        a0, a1, a2 = _corner((base + s0) * nt + t0, points, empty, z, qn, delta, thr,
                             px, py, pz)
        b0, b1, b2 = _corner((base + s0) * nt + t1, points, empty, z, qn, delta, thr,
                             px, py, pz)
        c0, c1, c2 = _corner((base + s1) * nt + t0, points, empty, z, qn, delta, thr,
                             px, py, pz)
        e0, e1, e2 = _corner((base + s1) * nt + t1, points, empty, z, qn, delta, thr,
                             px, py, pz)
        nx, ny, nz, ok = _diag_normal(a0, a1, a2, b0, b1, b2, c0, c1, c2, e0, e1, e2,
                                      qx, qy, qz)
        if ok:
            ax += wuv * nx
            ay += wuv * ny
            az += wuv * nz
    an = math.sqrt(ax * ax + ay * ay + az * az)
    if an > 1e-12:
        return ax / an, ay / an, az / an
    return -qx, -qy, -qz


@numba.njit(parallel=True, cache=True)
def _approx_normal_kernel(coords, nu, nv, ns, nt, uv_bil, points, empty, z, qn, delta,
                          thr, P, q, out):
    for i in numba.prange(coords.shape[0]):
        x, y, zz = _pixel_approx_normal(coords[i], nu, nv, ns, nt, uv_bil, points, empty, z,
                                        qn[i], delta[i], thr, P[i, 0], P[i, 1], P[i, 2],
                                        q[i, 0], q[i, 1], q[i, 2])
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = zz


@numba.njit(cache=True, inline="always")
def _pixel_stored_normal(idx, wacc, M, ref, normals, qx, qy, qz):
    """One ray's stage 3 for A1.x: the accepted neighbours' weighted mean,
    else the reference's normal, else ``-q``; turned to face the viewer."""
    nx = 0.0
    ny = 0.0
    nz = 0.0
    for j in range(M):
        if wacc[j] != 0.0:
            r = idx[j]
            nx += wacc[j] * normals[r, 0]
            ny += wacc[j] * normals[r, 1]
            nz += wacc[j] * normals[r, 2]
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not nn > 1e-12:
        nx = normals[ref, 0]
        ny = normals[ref, 1]
        nz = normals[ref, 2]
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not nn > 1e-12:
        return -qx, -qy, -qz
    if nx * qx + ny * qy + nz * qz > 0.0:
        nn = -nn
    return nx / nn, ny / nn, nz / nn


@numba.njit(parallel=True, cache=True)
def _stored_normal_kernel(idx, wacc, ref, normals, q, out):
    n, M = idx.shape
    for i in numba.prange(n):
        x, y, z = _pixel_stored_normal(idx[i], wacc[i], M, ref[i], normals,
                                       q[i, 0], q[i, 1], q[i, 2])
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = z


@numba.njit(parallel=True, cache=True)
def _relight_kernel(coords, q, pos, nu, nv, ns, nt, uv_bil, st_bil, z, empty, alpha, thr,
                    c_uv, n_uv, normal_mode, normals, points, want_kd, kd, want_rad, rad,
                    objects, want_obj, obj_out, point_out, normal_out, kd_out, rad_out,
                    objid_out):
    # The fused stages 1-3 of one ray per iteration, on per-chunk scratch
    # rows (no (n, 16) arrays); same per-ray functions as the staged path.
    n = coords.shape[0]
    n_chunks = (n + CHUNK - 1) // CHUNK
    sidx = np.empty((n_chunks, 16), np.int64)
    sw = np.empty((n_chunks, 16))
    swacc = np.empty((n_chunks, 16))
    for ch in numba.prange(n_chunks):
        idx = sidx[ch]
        w = sw[ch]
        wacc = swacc[ch]
        for i in range(ch * CHUNK, min(n, (ch + 1) * CHUNK)):
            M = pixel_neighbours(coords[i], nu, nv, ns, nt, uv_bil, st_bil, idx, w)
            qx = q[i, 0]
            qy = q[i, 1]
            qz = q[i, 2]
            qn = qx * n_uv[0] + qy * n_uv[1] + qz * n_uv[2]
            ref, delta, occ = _pixel_intersect(qn, idx, w, M, z, empty, alpha, thr, wacc)
            ok = occ >= 0.5 and ref >= 0
            obj_out[i] = ok
            if not ok:
                continue
            t = ((c_uv[0] - pos[0]) * n_uv[0] + (c_uv[1] - pos[1]) * n_uv[1]
                 + (c_uv[2] - pos[2]) * n_uv[2]) / qn + delta
            px = pos[0] + t * qx
            py = pos[1] + t * qy
            pz = pos[2] + t * qz
            point_out[i, 0] = px
            point_out[i, 1] = py
            point_out[i, 2] = pz
            if normal_mode == 1:
                a, b, c = _pixel_stored_normal(idx, wacc, M, ref, normals, qx, qy, qz)
            elif normal_mode == 2:
                a, b, c = _pixel_approx_normal(coords[i], nu, nv, ns, nt, uv_bil, points,
                                               empty, z, qn, delta, thr, px, py, pz,
                                               qx, qy, qz)
            else:
                a, b, c = -qx, -qy, -qz
            normal_out[i, 0] = a
            normal_out[i, 1] = b
            normal_out[i, 2] = c
            if want_kd:
                for k in range(3):
                    acc = 0.0
                    for j in range(M):
                        if wacc[j] != 0.0:
                            acc += wacc[j] * kd[idx[j], k]
                    kd_out[i, k] = acc
            if want_rad:
                for k in range(3):
                    acc = 0.0
                    for j in range(M):
                        if w[j] != 0.0:
                            acc += w[j] * rad[idx[j], k]
                    rad_out[i, k] = acc
            if want_obj:
                objid_out[i] = objects[ref]


def _unit_max(d: np.ndarray) -> np.ndarray:
    """``d`` divided by its largest absolute component (0 where it is 0)."""
    m = np.abs(d).max(axis=-1, keepdims=True)
    return d / np.where(m > 0, m, 1.0)


def sample_normals_approx(lf: LightField, depth_threshold=None) -> np.ndarray:
    """Per-sample approximated normals (A2.x interpolated after lighting).

    Each sample's normal is the diagonal cross product of the hit points of
    its four diagonal st neighbours ``(s -+ 1, t -+ 1)`` at the same uv
    (clamped at the border); a neighbour that is empty, or whose distance to
    the uv plane differs from the sample's by more than ``depth_threshold``,
    is replaced by the sample's own point.  Where the product vanishes (or
    the sample is empty) the normal is 0, which shading treats as facing the
    viewer.  Cached per threshold.

    Returns
    -------
    (N, 3) float32, not oriented (shading turns it to the viewer).
    """
    depth_threshold = check_depth_threshold(depth_threshold)

    def make():
        nu, nv, ns, nt = lf.shape
        P = lf.hit_points().reshape(nu, nv, ns, nt, 3)
        z = lf.plane_distance().reshape(nu, nv, ns, nt)
        empty = lf.empty().reshape(nu, nv, ns, nt)
        si = np.arange(ns)
        ti = np.arange(nt)

        def corner(ds, dt):
            a = np.clip(si + ds, 0, ns - 1)[:, None]
            b = np.clip(ti + dt, 0, nt - 1)[None, :]
            Q = P[:, :, a, b]
            bad = empty[:, :, a, b]
            if depth_threshold is not None:
                bad = bad | (np.abs(z[:, :, a, b] - z) > depth_threshold)
            return np.where(bad[..., None], P, Q)

        # Scaled by their largest components, as in _diag_normal.
        d1 = _unit_max(corner(1, 1) - corner(-1, -1))
        d2 = _unit_max(corner(-1, 1) - corner(1, -1))
        c = np.cross(d1, d2)
        cn = np.linalg.norm(c, axis=-1)
        scale = np.linalg.norm(d1, axis=-1) * np.linalg.norm(d2, axis=-1)
        ok = (cn > 1e-9 * scale) & (cn > 0) & ~empty
        out = np.where(ok[..., None], c / np.where(ok, cn, 1.0)[..., None], 0.0)
        return out.reshape(-1, 3).astype(np.float32)
    return lf._cached(("approx_normals", depth_threshold), make)


def intersect(lf: LightField, view: View, filter: str, depth_threshold=None):
    """Stage 2: estimated intersection of every inside ray.

    Returns
    -------
    wacc : (m, M) accepted, renormalized weights.
    delta : (m,) distance from the ray's uv point along the ray.
    occ : (m,) interpolated coverage.
    ref : (m,) flat index of the reference neighbour (-1: all empty).
    point : (m, 3) estimated intersection.
    """
    lf.require("depth")
    idx, w = view.neighbours(lf.shape, filter)
    n_uv = lf.twoplane.uv.normal
    qn = view.direction @ n_uv
    m, M = idx.shape
    wacc = np.empty((m, M))
    delta = np.empty(m)
    occ = np.empty(m)
    ref = np.empty(m, np.int64)
    depth_threshold = check_depth_threshold(depth_threshold)
    thr = -1.0 if depth_threshold is None else depth_threshold
    if m:
        _intersect_kernel(qn, idx, w, lf.plane_distance(), lf.empty(), lf.alpha(), thr,
                          wacc, delta, occ, ref)
    # Rays crossing both rectangles have |q . n| above twoplane.PARALLEL_EPS,
    # so these divisions are finite.
    # Every ray starts at the camera: one numerator for all.
    pos = np.asarray(view.origin[0]) if m else np.zeros(3)
    t_uv = float((lf.twoplane.uv.centre - pos) @ n_uv) / np.where(qn != 0, qn, 1.0)
    point = pos + (t_uv + delta)[:, None] * view.direction
    return wacc, delta, occ, ref, point, qn, t_uv


def _orient(n: np.ndarray, q: np.ndarray) -> np.ndarray:
    flip = np.einsum("ij,ij->i", n, q) > 0
    return np.where(flip[:, None], -n, n)


def stored_normals(lf: LightField, idx, wacc, ref, q) -> np.ndarray:
    """Stage 3 for A1.x: weighted mean of the accepted stored normals, facing
    the viewer; fallbacks as in the module docstring."""
    out = np.empty((len(idx), 3))
    if len(idx):
        _stored_normal_kernel(idx, wacc, np.maximum(ref, 0), lf.normals(),
                              np.ascontiguousarray(q), out)
    return out


def approximated_normals(lf: LightField, coords, filter, qn, delta, point, q,
                         depth_threshold=None) -> np.ndarray:
    """Stage 3 for A2.x: normals from the diagonals' cross product."""
    uv_bil, st_bil = filter_axes(filter)
    out = np.empty((len(coords), 3))
    depth_threshold = check_depth_threshold(depth_threshold)
    thr = -1.0 if depth_threshold is None else depth_threshold
    if len(coords):
        _approx_normal_kernel(np.ascontiguousarray(coords), *lf.shape, uv_bil,
                              lf.hit_points(), lf.empty(), lf.plane_distance(),
                              np.ascontiguousarray(qn), np.ascontiguousarray(delta), thr,
                              np.ascontiguousarray(point), np.ascontiguousarray(q), out)
    return out


# --------------------------------------------------------------------------
# Methods
# --------------------------------------------------------------------------

def _check_method(method: str) -> None:
    check_choice("method", method, METHODS)


def _view(lf, camera_or_view):
    if isinstance(camera_or_view, View):
        return camera_or_view
    return view_of(lf.twoplane, camera_or_view)


def relight(method: str, lf: LightField, camera, lights=(), illum: Illumination | None = None,
            *, filter: str = "none", options: RelightOptions = RelightOptions(),
            staged: bool = False) -> RelightResult:
    """Render one view with a method of Table 4.1 (dispatch by name).

    Parameters
    ----------
    method : ``A0``, ``A1.1``, ``A1.2``, ``A1.3``, ``A2.1``, ``A2.2``, ``A2.3``.
    lf : LightField with the method's channels.
    camera : Camera (or a precomputed :class:`~vizlf.lightfield.View`).
    lights : the new lights.
    illum : materials, ambient and capture lights (all but A0 and A1.1/A2.1
        need it; those two only read its ``neutral``).
    filter : resampling filter.
    options : RelightOptions.
    staged : run stages 1-3 one after the other over all rays (timed
        separately: ``resample``, ``intersection``, ``normal``) instead of
        fused per ray (timed together as ``geometry``).  Same result; the
        staged path is the profile, the fused one the fast path.
        Interpolating after lighting always runs staged.
    """
    _check_method(method)
    filter_axes(filter)
    t0 = time.perf_counter()
    if method == "A0" and not isinstance(camera, View):
        return _a0_image(lf, camera, filter, t0)
    view = _view(lf, camera)
    timings = {"rays": view.seconds if not isinstance(camera, View) else 0.0}
    bg = lf.background
    rows, cols = view.shape
    inside = view.inside.reshape(rows, cols)

    if method == "A0":
        lf.require("radiance", method=method)
        t1 = time.perf_counter()
        rgba = resample(lf.radiance_alpha(), view.coords, lf.shape, filter)
        timings["resample"] = time.perf_counter() - t1
        mask = (scatter(view, rgba[:, 3] >= 0.5, False)
                if {"depth", "object", "coverage"} & set(lf.channels) else None)
        image = scatter(view, rgba[:, :3], bg)
        timings["total"] = time.perf_counter() - t0
        return RelightResult(image, mask, None, None, inside, timings)

    need = {"A1.1": ("radiance", "depth", "normal"), "A1.2": ("kd", "depth", "normal", "object"),
            "A1.3": ("radiance", "depth", "normal", "object"), "A2.1": ("radiance", "depth"),
            "A2.2": ("kd", "depth", "object"), "A2.3": ("radiance", "depth", "object")}
    lf.require(*need[method], method=method)
    if illum is None:
        if method not in _ADDITIVE:
            raise VizlfError(f"{method}: needs the scene's materials and lights "
                             f"(an Illumination)")
        illum = Illumination((), np.zeros(3), (), bg)
    if method not in _ADDITIVE and int(lf.objects().max(initial=-1)) >= len(illum.materials):
        raise VizlfError(f"{method}: the light field's object ids exceed the "
                         f"{len(illum.materials)} materials given")

    lights = list(lights)
    if staged or options.after_lighting:
        sel, P, N, kd, rad, objid, extra = _staged(method, lf, view, filter, options,
                                                   timings)
    else:
        t1 = time.perf_counter()
        sel, P, N, kd, rad, objid = _fused(method, lf, view, filter, options.depth_threshold)
        timings["geometry"] = time.perf_counter() - t1
    q = view.direction[sel]

    t1 = time.perf_counter()
    if options.after_lighting:
        col = _shade_after(method, lf, illum, lights, options, *extra, q)
    else:
        col = _shade_pixels(method, illum, lights, options, P, N, q, kd, rad, objid)
    timings["shading"] = time.perf_counter() - t1

    n = rows * cols
    pix = view.sel[sel]
    image = np.empty((n, 3))
    image[:] = bg
    image[pix] = col
    mask = np.zeros(n, bool)
    mask[pix] = True
    res = RelightResult(image.reshape(rows, cols, 3), mask.reshape(rows, cols),
                        _lazy_image(pix, P, (rows, cols)), _lazy_image(pix, N, (rows, cols)),
                        inside, timings)
    timings["total"] = time.perf_counter() - t0
    return res


def _a0_image(lf, camera, filter, t0):
    """A0 from a camera: one compiled pass per pixel (no ray arrays)."""
    lf.require("radiance", method="A0")
    with_mask = bool({"depth", "object", "coverage"} & set(lf.channels))
    values = lf.radiance_alpha() if with_mask else lf.colour_linear("radiance")
    bg = np.concatenate([lf.background, [0.0]])
    img, inside = render_samples(lf.twoplane, camera, values, filter, bg)
    mask = img[..., 3] >= 0.5 if with_mask else None
    elapsed = time.perf_counter() - t0
    return RelightResult(img[..., :3], mask, None, None, inside,
                         {"rays": 0.0, "resample": elapsed, "total": elapsed})


def _lazy_image(pix, values, shape):
    def make():
        img = np.zeros((shape[0] * shape[1], 3))
        img[pix] = values
        return img.reshape(shape + (3,))
    return make


_DUMMY3 = {np.float32: np.zeros((1, 3), np.float32), np.float64: np.zeros((1, 3))}


def _fused(method, lf, view, filter, thr):
    """Stages 1-3 in one compiled pass; returns the object rays' data."""
    uv_bil, st_bil = filter_axes(filter)
    m = len(view.sel)
    normal_mode = 1 if method in _STORED_NORMAL else 2
    want_kd = method in _SPECIFIED
    want_rad = not want_kd
    want_obj = method not in _ADDITIVE
    obj = np.empty(m, np.bool_)
    point = np.empty((m, 3))
    normal = np.empty((m, 3))
    kd = np.empty((m if want_kd else 1, 3))
    rad = np.empty((m if want_rad else 1, 3))
    objid = np.empty(m if want_obj else 1, np.int16)
    if m:
        tp = lf.twoplane
        _relight_kernel(
            view.coords, np.ascontiguousarray(view.direction), np.asarray(view.origin[0]),
            *lf.shape, uv_bil, st_bil, lf.plane_distance(), lf.empty(),
            lf.alpha(), -1.0 if thr is None else float(thr), tp.uv.centre, tp.uv.normal,
            normal_mode, lf.normals() if normal_mode == 1 else _DUMMY3[np.float32],
            lf.hit_points() if normal_mode == 2 else _DUMMY3[np.float64],
            want_kd, lf.colour_linear("kd") if want_kd else _DUMMY3[np.float32],
            want_rad, lf.colour_linear("radiance") if want_rad else _DUMMY3[np.float32],
            lf.objects() if want_obj else np.zeros(1, np.int16), want_obj,
            obj, point, normal, kd, rad, objid)
    sel = np.flatnonzero(obj)
    return (sel, point[sel], normal[sel], kd[sel] if want_kd else None,
            rad[sel] if want_rad else None,
            objid[sel].astype(np.int64) if want_obj else np.zeros(len(sel), np.int64))


def _staged(method, lf, view, filter, options, timings):
    """Stages 1-3 one at a time over all rays (timed separately)."""
    t1 = time.perf_counter()
    idx, w = view.neighbours(lf.shape, filter)
    timings["resample"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    thr = options.depth_threshold
    wacc, delta, occ, ref, point, qn, t_uv = intersect(lf, view, filter, thr)
    sel = np.flatnonzero((occ >= 0.5) & (ref >= 0))
    q = view.direction[sel]
    P = point[sel]
    idx_o, wacc_o, ref_o = idx[sel], wacc[sel], ref[sel]
    timings["intersection"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    if method in _STORED_NORMAL:
        N = stored_normals(lf, idx_o, wacc_o, ref_o, q)
    else:
        N = approximated_normals(lf, view.coords[sel], filter, qn[sel], delta[sel], P, q, thr)
    timings["normal"] = time.perf_counter() - t1
    kd = blend(lf.colour_linear("kd"), idx_o, wacc_o) if method in _SPECIFIED else None
    rad = (blend(lf.colour_linear("radiance"), idx_o, w[sel])
           if method not in _SPECIFIED else None)
    objid = (lf.objects()[ref_o].astype(np.int64) if method not in _ADDITIVE
             else np.zeros(len(sel), np.int64))
    extra = (idx_o, wacc_o, np.asarray(view.origin)[sel], t_uv[sel], qn[sel])
    return sel, P, N, kd, rad, objid, extra


def _terms(materials, lights, ambient, options):
    return ShadingTerms.needed(materials, lights, ambient, diffuse=not options.highlights_only)


def _shade_pixels(method, illum, lights, options, P, N, q, kd, rad, objid):
    V = -q
    zero = np.zeros(3)
    if method in _SPECIFIED:
        mats = list(illum.materials)
        return shade(P, N, V, mats, objid, lights, illum.ambient, kd=kd,
                     terms=_terms(mats, lights, illum.ambient, options))
    # A1.1/A2.1 add to the radiance as A0 resamples it (the stored prefilter
    # already blends silhouettes with the background).
    if method in _ADDITIVE:
        mats = [illum.neutral]
        return rad + shade(P, N, V, mats, np.zeros(len(P), np.int64), lights, zero,
                           terms=_terms(mats, lights, None, options))
    mats = list(illum.materials)
    added = shade(P, N, V, mats, objid, lights, zero, terms=_terms(mats, lights, None, options))
    captured = shade(P, N, V, mats, objid, illum.capture_lights, zero,
                     terms=_terms(mats, illum.capture_lights, None, RelightOptions()))
    return rad - captured + added


def _shade_after(method, lf, illum, lights, options, idx, wacc, origin, t_uv, qn, q):
    """Interpolate after lighting: one shading per accepted neighbour."""
    rows, cols = np.nonzero(wacc > 0)
    r = idx[rows, cols]
    ww = wacc[rows, cols]
    dist = lf.plane_distance()[r] / qn[rows]
    P = origin[rows] + (t_uv[rows] + dist)[:, None] * q[rows]
    V = -q[rows]
    normals = lf.normals() if method in _STORED_NORMAL else \
        sample_normals_approx(lf, options.depth_threshold)
    Ni = _orient(normals[r].astype(np.float64), q[rows])
    zero = np.zeros(3)
    if method in _ADDITIVE:
        mats, mi, kd = [illum.neutral], np.zeros(len(r), np.int64), None
    else:
        mats = list(illum.materials)
        mi = lf.objects()[r].astype(np.int64)
        kd = lf.colour_linear("kd")[r].astype(np.float64) if method in _SPECIFIED else None
    if method in _SPECIFIED:
        c = shade(P, Ni, V, mats, mi, lights, illum.ambient, kd=kd,
                  terms=_terms(mats, lights, illum.ambient, options))
    else:
        c = lf.colour_linear("radiance")[r].astype(np.float64) + shade(
            P, Ni, V, mats, mi, lights, zero, terms=_terms(mats, lights, None, options))
        if method in _REMOVING:
            c -= shade(P, Ni, V, mats, mi, illum.capture_lights, zero,
                       terms=_terms(mats, illum.capture_lights, None, RelightOptions()))
    out = np.zeros((len(idx), 3))
    for ch in range(3):
        out[:, ch] = np.bincount(rows, weights=ww * c[:, ch], minlength=len(idx))
    return out


def relight_a0(lf, camera, *, filter="none") -> RelightResult:
    """A0: plain light field rendering (resampled radiance)."""
    return relight("A0", lf, camera, filter=filter)


def relight_a1_1(lf, camera, lights, illum=None, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A1.1: stored radiance + new lights on neutral grey, stored normals."""
    return relight("A1.1", lf, camera, lights, illum, filter=filter, options=options)


def relight_a1_2(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A1.2: stored kd, stored normals, all lights new (eq. 4.1)."""
    return relight("A1.2", lf, camera, lights, illum, filter=filter, options=options)


def relight_a1_3(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A1.3: radiance minus the capture lights, plus new lights; stored normals."""
    return relight("A1.3", lf, camera, lights, illum, filter=filter, options=options)


def relight_a2_1(lf, camera, lights, illum=None, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A2.1: as A1.1 with normals approximated from the depths."""
    return relight("A2.1", lf, camera, lights, illum, filter=filter, options=options)


def relight_a2_2(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A2.2: as A1.2 with normals approximated from the depths."""
    return relight("A2.2", lf, camera, lights, illum, filter=filter, options=options)


def relight_a2_3(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A2.3: as A1.3 with normals approximated from the depths."""
    return relight("A2.3", lf, camera, lights, illum, filter=filter, options=options)


# --------------------------------------------------------------------------
# Ground truth
# --------------------------------------------------------------------------

def reference_lights(method: str, illum: Illumination, lights,
                     options: RelightOptions = RelightOptions()) -> tuple[list, list]:
    """Lights of the exact image a method approximates.

    A0 shows the capture; A1.1/A2.1 add the new lights to it; the other
    methods replace the capture lights by the new ones.

    Returns
    -------
    full : lights shaded with every term of eq. 4.1.
    highlights : lights shaded without their diffuse term (the new lights
        when ``options.highlights_only``), so that the reference uses the
        same equations as the render.
    """
    _check_method(method)
    lights = list(lights)
    if method == "A0":
        return list(illum.capture_lights), []
    base = list(illum.capture_lights) if method in _ADDITIVE else []
    if options.highlights_only:
        return base, lights
    return base + lights, []


def reference_render(caster, camera, illum: Illumination, lights, *,
                     view: View | None = None, ambient=None, highlights=()) -> RelightResult:
    """The view ray-traced directly through Embree, shaded by the same
    :func:`~vizlf.shading.shade` (true shading normals facing the viewer,
    per-object materials).

    With ``view`` (the light field's :class:`~vizlf.lightfield.View` of this
    camera) only its rays are cast, so the reference covers the same
    projected overlap with the same rays (background elsewhere); without it,
    every pixel of ``camera.rays(1)``.
    """
    t0 = time.perf_counter()
    if view is None:
        o, d, shape = camera.rays(1)
        keep = np.ones(len(o), bool)
        sel = np.arange(len(o))
    else:
        shape, keep, sel, o, d = view.shape, view.inside, view.sel, view.origin, \
            view.direction
    t1 = time.perf_counter()
    hits = caster.cast(o, d)
    t_cast = time.perf_counter() - t1
    t1 = time.perf_counter()
    h = np.flatnonzero(hits.hit)
    q = d[h]
    N = _orient(hits.shading_normal[h], q)
    amb = illum.ambient if ambient is None else ambient
    col = shade(hits.point[h], N, -q, illum.materials, hits.object_id[h], lights, amb)
    if len(highlights):
        col += shade(hits.point[h], N, -q, illum.materials, hits.object_id[h], highlights,
                     np.zeros(3), terms=ShadingTerms.needed(illum.materials, highlights,
                                                            diffuse=False))
    t_shade = time.perf_counter() - t1
    n = shape[0] * shape[1]
    img = np.empty((n, 3))
    img[:] = illum.background
    mask = np.zeros(n, bool)
    rows = sel[h]
    img[rows] = col
    mask[rows] = True
    r, c = shape
    return RelightResult(img.reshape(r, c, 3), mask.reshape(r, c),
                         _lazy_image(rows, hits.point[h], shape), _lazy_image(rows, N, shape),
                         keep.reshape(r, c),
                         {"rays": t1 - t0 - t_cast if view is None else 0.0,
                          "cast": t_cast, "shading": t_shade,
                          "total": time.perf_counter() - t0})


#: Most lights :func:`extra_lights` makes: every light is shaded at every
#: pixel, and each takes about this many bytes (measured with tracemalloc).
MAX_LIGHTS = 4096
LIGHT_BYTES = 800


def extra_lights(lights, n: int, centre, radius: float, toward) -> list[Light]:
    """``n`` new lights: the first ``n`` given ones, completed with white
    point lights on a golden-angle spiral over the hemisphere facing
    ``toward`` (the viewers' side), at 3 radii from ``centre``, each of
    intensity ``0.8 / n``.  Deterministic, so benchmarks are repeatable.
    More than :data:`MAX_LIGHTS` is refused before any is made."""
    if n > MAX_LIGHTS:
        raise MemoryLimitError(f"n-lights: {n:,} lights would take about "
                               f"{n * LIGHT_BYTES / 2**30:,.1f} GiB and be shaded at "
                               f"every pixel; at most {MAX_LIGHTS:,}")
    lights = list(lights)[:n]
    w = np.asarray(toward, float)
    w = w / np.linalg.norm(w)
    a = np.cross(w, [0.0, 1.0, 0.0] if abs(w[1]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(w, a)
    golden = math.pi * (3.0 - math.sqrt(5.0))
    k = n - len(lights)
    for i in range(k):
        h = 0.35 + 0.55 * (i + 0.5) / k  # height over the hemisphere, 20..65 deg
        rho = math.sqrt(1.0 - h * h)
        th = golden * i
        d = h * w + rho * (math.cos(th) * a + math.sin(th) * b)
        lights.append(Light("point", np.full(3, 0.8 / n), np.asarray(centre, float)
                            + 3.0 * radius * d, np.zeros(3), np.zeros(3), name=f"extra{i}"))
    return lights


def compare_to_reference(res: RelightResult, ref: RelightResult, scene_size: float, *,
                         band_px: int = 2) -> dict:
    """Image-space errors of a rendered view against its ray-traced reference.

    Colour errors (CIEDE2000, PSNR on the displayed sRGB values) are taken
    over the object pixels of either image; normal and point errors over the
    pixels that are object in both.  ``_band``/``_interior`` variants split
    them by the reference's silhouette band (``band_px`` pixels each side).
    Coverage mismatch counts pixels that are object in one image only.
    """
    from vizlf.evaluation.metrics import (angular_error_deg, coverage_mismatch, delta_e_2000, psnr,
                               relative_point_error, silhouette_band)
    from vizlf.shading import encode_srgb8

    mine = ref.mask if res.mask is None else res.mask
    union = mine | ref.mask
    both = mine & ref.mask
    band, interior = silhouette_band(ref.mask, band_px)
    out = {}
    de = delta_e_2000(res.image, ref.image, union)
    out.update(deltaE_mean=de.mean, deltaE_p95=de.p95)
    for name, m in (("band", band & union), ("interior", interior & union)):
        out[f"deltaE_mean_{name}"] = float(de.per_pixel[m].mean()) if m.any() else 0.0
    a = encode_srgb8(res.image) / 255.0
    b = encode_srgb8(ref.image) / 255.0
    out["psnr"] = psnr(a, b, union)
    if res.normal is not None:
        ne = angular_error_deg(res.normal, ref.normal, both)
        pe = relative_point_error(res.point, ref.point, scene_size, both)
        out.update(normal_err_mean=ne.mean, normal_err_p95=ne.p95,
                   point_err_mean=pe.mean, point_err_p95=pe.p95)
        for name, m in (("band", band & both), ("interior", interior & both)):
            out[f"normal_err_mean_{name}"] = float(ne.per_pixel[m].mean()) if m.any() else 0.0
            out[f"point_err_mean_{name}"] = float(pe.per_pixel[m].mean()) if m.any() else 0.0
    else:
        out.update(normal_err_mean=None, normal_err_p95=None, point_err_mean=None,
                   point_err_p95=None)
    count, frac = coverage_mismatch(mine, ref.mask)
    out.update(coverage_mismatch=count, coverage_mismatch_frac=frac,
               object_pixels=int(ref.mask.sum()))
    return out


# --------------------------------------------------------------------------
# Stored channels shown from any camera
# --------------------------------------------------------------------------

def channel_image(lf: LightField, view: View, channel: str, filter: str = "none",
                  bounds=None) -> np.ndarray:
    """Show a stored channel from any camera (no relighting): ``color`` is
    A0, ``point_*`` the intersection estimated from the depths (§4.2.5)."""
    if channel not in CHANNEL_IMAGES:
        raise VizlfError(f"channel: expected one of {', '.join(CHANNEL_IMAGES)}, "
                         f"got {channel!r}")
    if channel == "radiance":
        values, valid = resample_channel(lf, view, "radiance", filter)
        return display_image(channel, values, valid, view, lf.background, bounds)
    if channel.startswith("point_") or channel == "depth":
        # Depth is shown as the distance from the camera to the intersection
        # estimated from the stored depths (each stored depth is measured
        # along its own sample line, so raw values jump between uv samples).
        _, delta, occ, ref, point, _, t_uv = intersect(lf, view, filter)
        values = point if channel != "depth" else (t_uv + delta)[:, None]
        return display_image(channel, values, (occ >= 0.5) & (ref >= 0), view,
                             lf.background, bounds)
    source = channel.split("_")[0]
    values, valid = resample_channel(lf, view, source, filter)
    if source == "kd":
        obj = ~lf.empty()
        occ = blend(obj.astype(np.float32)[:, None], *view.neighbours(lf.shape, filter))
        valid = occ[:, 0] >= 0.5
    return display_image(channel, values, valid, view, lf.background, bounds)
