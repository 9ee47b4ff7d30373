"""Surface estimates from the stored depths and normals (thesis §4.2.5-4.2.7):
each ray's intersection from its neighbours' depths, normals stored or
approximated from neighbouring intersection points.  Used by relighting
and by the channel images; they depend only on the light field.

Intersection: each neighbour's stored hit is re-measured along the *query*
ray from its uv-plane point (its distance to the uv plane divided by
``q . n_uv``), and those distances are interpolated with the filter's
weights over the accepted neighbours (see :mod:`vizlf.relighting`).
"""

from __future__ import annotations

import math
import numbers

import numba
import numpy as np

from vizlf._validation import check_positive
from vizlf.errors import VizlfError
from vizlf.geometry.kernels import bilinear_axis, bilinear_corner
from vizlf.lightfield.field import LightField
from vizlf.lightfield.pointcloud import cloud_normals
from vizlf.lightfield.resampling import View
from vizlf.lightfield.silhouette import coverage_for
from vizlf.tolerances import COLLINEAR_EPS
from vizlf.vocabulary import NORMAL_FITS, check_choice, filter_axes


#: The A2.x fits made per pixel from one uv view's st neighbourhood (the
#: others are per-sample normals, blended like stored ones).
PIXEL_FITS = tuple(f for f in NORMAL_FITS if f != "cloud")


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
        # Empty samples count too: a silhouette coverage
        # (:func:`~vizlf.lightfield.silhouette.silhouette_alpha`) gives them
        # values up to 1/2.
        occ += w[j] * alpha[r]
        if not empty[r]:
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
    if not (cn > COLLINEAR_EPS * scale and cn > 0.0):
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
def _tangent_normal(A, B, qx, qy, qz):
    """``A x B`` (two tangents, (3,) arrays) normalized and turned to face
    ``-q``; ``ok = False`` (and ``-q``) when they are (nearly) parallel."""
    cx = A[1] * B[2] - A[2] * B[1]
    cy = A[2] * B[0] - A[0] * B[2]
    cz = A[0] * B[1] - A[1] * B[0]
    cn = math.sqrt(cx * cx + cy * cy + cz * cz)
    scale = math.sqrt((A @ A) * (B @ B))
    if not (cn > COLLINEAR_EPS * scale and cn > 0.0):
        return -qx, -qy, -qz, False
    if cx * qx + cy * qy + cz * qz > 0.0:
        cn = -cn
    return cx / cn, cy / cn, cz / cn, True


@numba.njit(cache=True)
def _plane_normal(base, ns, nt, sc, tc, points, empty, z, qn, delta, thr, qx, qy, qz):
    """Least-squares plane through the accepted points of the 3x3 st
    neighbourhood of ``(sc, tc)`` at one uv sample: ``P(i, j) ~ c + i A + j B``
    over the offsets ``i, j`` in {-1, 0, 1}, normal ``A x B`` facing ``-q``.
    Empty and depth-rejected points are left out of the fit (not replaced);
    returns ``ok = False`` when fewer than three non-collinear remain."""
    i0 = min(max(math.floor(sc), 0), ns - 1)
    j0 = min(max(math.floor(tc), 0), nt - 1)
    n = 0.0
    si = 0.0
    sj = 0.0
    sii = 0.0
    sjj = 0.0
    sij = 0.0
    p0 = np.zeros(3)
    pi = np.zeros(3)
    pj = np.zeros(3)
    for di in range(-1, 2):
        ii = i0 + di
        if ii < 0 or ii >= ns:
            continue
        for dj in range(-1, 2):
            jj = j0 + dj
            if jj < 0 or jj >= nt:
                continue
            r = (base + ii) * nt + jj
            if empty[r] or (thr >= 0.0 and abs(z[r] / qn - delta) > thr):
                continue
            n += 1.0
            si += di
            sj += dj
            sii += di * di
            sjj += dj * dj
            sij += di * dj
            for k in range(3):
                p0[k] += points[r, k]
                pi[k] += di * points[r, k]
                pj[k] += dj * points[r, k]
    # Normal equations [[n, si, sj], [si, sii, sij], [sj, sij, sjj]]; only
    # the A and B rows of the inverse are needed (cofactors / det).
    c11 = sii * sjj - sij * sij
    c12 = sj * sij - si * sjj
    c13 = si * sij - sj * sii
    det = n * c11 + si * c12 + sj * c13
    if not det > 0.5:  # integer-valued: 0 when the offsets are collinear
        return -qx, -qy, -qz, False
    c22 = n * sjj - sj * sj
    c23 = si * sj - n * sij
    c33 = n * sii - si * si
    A = (c12 * p0 + c22 * pi + c23 * pj) / det
    B = (c13 * p0 + c23 * pi + c33 * pj) / det
    return _tangent_normal(A, B, qx, qy, qz)


@numba.njit(cache=True)
def _quadratic_normal(base, ns, nt, sc, tc, points, empty, z, qn, delta, thr, qx, qy, qz):
    """Normal of the quadratic through the hit points of the nearest sample
    ``(i, j)`` to ``(sc, tc)`` and its four st neighbours, at ``(sc, tc)``
    itself: ``dP/dx = (P[i+1] - P[i-1]) / 2 + x (P[i+1] - 2 P[i] + P[i-1])``
    with ``x`` the offset from the sample's centre (likewise along t).  A
    chord's normal (the diagonals' cross product) is the normal half-way
    between samples, off by up to half a sample's turn of the surface; the
    derivative at the point follows the curvature.  ``ok = False`` (use
    the chords) when a point is missing, rejected or too far off the
    others (a second difference above the first: another surface)."""
    i = min(max(math.floor(sc), 1), ns - 2)
    j = min(max(math.floor(tc), 1), nt - 2)
    if i < 1 or j < 1:
        return -qx, -qy, -qz, False
    x = min(max(sc - (i + 0.5), -0.5), 0.5)
    y = min(max(tc - (j + 0.5), -0.5), 0.5)
    r0 = (base + i) * nt + j
    rs = (r0 - nt, r0 + nt, r0 - 1, r0 + 1, r0)
    for r in rs:
        if empty[r] or (thr >= 0.0 and abs(z[r] / qn - delta) > thr):
            return -qx, -qy, -qz, False
    ds = np.empty(3)
    dt = np.empty(3)
    s1 = 0.0
    s2 = 0.0
    t1 = 0.0
    t2 = 0.0
    for k in range(3):
        a = points[r0 + nt, k] - points[r0 - nt, k]
        b = points[r0 + nt, k] - 2.0 * points[r0, k] + points[r0 - nt, k]
        c = points[r0 + 1, k] - points[r0 - 1, k]
        e = points[r0 + 1, k] - 2.0 * points[r0, k] + points[r0 - 1, k]
        s1 += a * a
        s2 += b * b
        t1 += c * c
        t2 += e * e
        ds[k] = 0.5 * a + x * b
        dt[k] = 0.5 * c + y * e
    if not (s2 <= s1 and t2 <= t1):
        return -qx, -qy, -qz, False
    return _tangent_normal(ds, dt, qx, qy, qz)


@numba.njit(cache=True, inline="always")
def _pixel_approx_normal(c, stc, fit, nu, nv, ns, nt, uv_bil, points, empty, z, qn, delta,
                         thr, px, py, pz, qx, qy, qz):
    """One ray's stage 3 for A2.x (see the module docstring): per uv
    neighbour, at the st coordinates it was read at (``stc``), the diagonal
    cross product (``fit`` 0), the least-squares plane (``fit`` 1) or the
    quadratic's derivative at the point (``fit`` 2; the plane where it is
    undefined, e.g. beside a silhouette)."""
    u0, u1, fu = bilinear_axis(c[0], nu, uv_bil)
    v0, v1, fv = bilinear_axis(c[1], nv, uv_bil)
    ax = 0.0
    ay = 0.0
    az = 0.0
    for a in range(4 if uv_bil else 1):
        iu, iv, wuv = bilinear_corner(a, u0, u1, fu, v0, v1, fv, uv_bil)
        if wuv == 0.0:
            continue
        base = (iu * nv + iv) * ns
        if fit == 2:
            nx, ny, nz, ok = _quadratic_normal(base, ns, nt, stc[a, 0], stc[a, 1], points,
                                               empty, z, qn, delta, thr, qx, qy, qz)
            if ok:
                ax += wuv * nx
                ay += wuv * ny
                az += wuv * nz
                continue
        if fit >= 1:
            nx, ny, nz, ok = _plane_normal(base, ns, nt, stc[a, 0], stc[a, 1], points, empty,
                                           z, qn, delta, thr, qx, qy, qz)
            if ok:
                ax += wuv * nx
                ay += wuv * ny
                az += wuv * nz
            continue
        s0, s1, _fs = bilinear_axis(stc[a, 0], ns, True)
        t0, t1, _ft = bilinear_axis(stc[a, 1], nt, True)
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
def _approx_normal_kernel(coords, stc, fit, nu, nv, ns, nt, uv_bil, points, empty, z, qn,
                          delta, thr, P, q, out):
    for i in numba.prange(coords.shape[0]):
        x, y, zz = _pixel_approx_normal(coords[i], stc[i], fit, nu, nv, ns, nt, uv_bil,
                                        points, empty, z, qn[i], delta[i], thr, P[i, 0],
                                        P[i, 1], P[i, 2], q[i, 0], q[i, 1], q[i, 2])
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


def _unit_max(d: np.ndarray) -> np.ndarray:
    """``d`` divided by its largest absolute component (0 where it is 0)."""
    m = np.abs(d).max(axis=-1, keepdims=True)
    return d / np.where(m > 0, m, 1.0)


@numba.njit(parallel=True, cache=True)
def _sample_fit_normals_kernel(nu, nv, ns, nt, fit, points, empty, z, thr, out):
    for a in numba.prange(nu * nv):
        base = a * ns
        for i in range(ns):
            for j in range(nt):
                r = (base + i) * nt + j
                out[r, 0] = 0.0
                out[r, 1] = 0.0
                out[r, 2] = 0.0
                if empty[r]:
                    continue
                # qn = 1, delta = the sample's own distance: the depth test
                # compares the neighbours' distances to the uv plane with
                # the sample's; q = 0 leaves the normal unoriented.
                ok = False
                if fit == 2:
                    x, y, w, ok = _quadratic_normal(base, ns, nt, i + 0.5, j + 0.5, points,
                                                    empty, z, 1.0, z[r], thr, 0.0, 0.0, 0.0)
                if not ok:
                    x, y, w, ok = _plane_normal(base, ns, nt, i + 0.5, j + 0.5, points, empty,
                                                z, 1.0, z[r], thr, 0.0, 0.0, 0.0)
                if ok:
                    out[r, 0] = x
                    out[r, 1] = y
                    out[r, 2] = w


def sample_normals_approx(lf: LightField, depth_threshold=None,
                          fit: str = "diagonal") -> np.ndarray:
    """Per-sample approximated normals (A2.x interpolated after lighting).

    ``fit = "diagonal"`` (the thesis, §4.2.7): each sample's normal is the
    diagonal cross product of the hit points of its four diagonal st
    neighbours ``(s -+ 1, t -+ 1)`` at the same uv (clamped at the border); a
    neighbour that is empty, or whose distance to the uv plane differs from
    the sample's by more than ``depth_threshold``, is replaced by the
    sample's own point.  ``fit = "plane"``: the least-squares plane through
    the hit points of the sample's 3x3 st neighbourhood at the same uv
    (:func:`_plane_normal`, the per-pixel fit), empty and rejected points
    left out.  ``fit = "quadratic"``: the central differences of the
    sample's four st neighbours (:func:`_quadratic_normal` at the sample's
    centre), the plane where one is missing.  ``fit = "cloud"``: fitted to
    the nearest points of several uv views
    (:func:`~vizlf.lightfield.pointcloud.cloud_normals`; its residual
    reweighting rejects other surfaces, so ``depth_threshold`` does not
    apply).  Where no normal is defined (a vanishing product, fewer than
    three non-collinear points, an empty sample) the normal is 0, which
    shading treats as facing the viewer.  Cached per threshold and fit.

    Returns
    -------
    (N, 3) float32, not oriented (shading turns it to the viewer).
    """
    depth_threshold = check_depth_threshold(depth_threshold)
    check_choice("normal_fit", fit, NORMAL_FITS)

    def make_fit():
        out = np.empty((int(np.prod(lf.shape)), 3))
        _sample_fit_normals_kernel(*lf.shape, NORMAL_FITS.index(fit), lf.hit_points(),
                                   lf.empty(), lf.plane_distance(),
                                   -1.0 if depth_threshold is None else depth_threshold, out)
        return out.astype(np.float32)

    if fit == "cloud":
        return cloud_normals(lf)
    if fit != "diagonal":
        return lf._cached(("approx_normals", depth_threshold, fit), make_fit)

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


def intersect(lf: LightField, view: View, filter: str, depth_threshold=None, recon=None):
    """Stage 2: estimated intersection of every inside ray, from the
    neighbours of reconstruction ``recon`` (default the thesis's).

    Returns
    -------
    wacc : (m, M) accepted, renormalized weights.
    delta : (m,) distance from the ray's uv point along the ray.
    occ : (m,) interpolated coverage.
    ref : (m,) flat index of the reference neighbour (-1: all empty).
    point : (m, 3) estimated intersection.
    """
    lf.require("depth")
    idx, w = view.neighbours(lf.shape, filter, recon)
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
        _intersect_kernel(qn, idx, w, lf.plane_distance(), lf.empty(), coverage_for(lf, recon),
                          thr, wacc, delta, occ, ref)
    # Rays crossing both rectangles have |q . n| above twoplane.PARALLEL_EPS,
    # so these divisions are finite.
    # Every ray starts at the camera: one numerator for all.
    pos = np.asarray(view.origin[0]) if m else np.zeros(3)
    t_uv = float((lf.twoplane.uv.centre - pos) @ n_uv) / np.where(qn != 0, qn, 1.0)
    point = pos + (t_uv + delta)[:, None] * view.direction
    return wacc, delta, occ, ref, point, qn, t_uv


def point_error_bound(lf: LightField, points) -> np.ndarray:
    """Per estimated point, the bound of its distance to the true surface used
    by relighting's near-light policy: one st sample footprint at the
    point's depth, ``st sample size * max(|z| / D, 1)`` (``z`` the point's
    distance from uv, ``D`` the uv->st distance): the estimate interpolates
    the depths of lines that far apart, so it can be off by that much
    where the surface bends between them (the sphere's estimated points lie
    up to about that inside it)."""
    tp = lf.twoplane
    z = np.abs((np.asarray(points, float).reshape(-1, 3) - tp.uv.centre) @ tp.uv.normal)
    return error_bound_at(z, *error_bound_scales(tp))


def error_bound_scales(tp) -> tuple[float, float]:
    """The two lengths of :func:`point_error_bound`: the st sample size and
    the uv->st distance ``D`` (floored so that ``z / D`` stays finite)."""
    from vizlf.lightfield.sampling import slab_distance

    return float(max(tp.st.sample_size)), max(slab_distance(tp), 1e-300)


@numba.njit(cache=True, inline="always")
def error_bound_at(z, step, slab):
    """:func:`point_error_bound` at distance ``z`` from uv (scalar or
    array; the fused relight kernel calls it per pixel)."""
    return step * np.maximum(z / slab, 1.0)


def _orient(n: np.ndarray, q: np.ndarray) -> np.ndarray:
    flip = np.einsum("ij,ij->i", n, q) > 0
    return np.where(flip[:, None], -n, n)


def stored_normals(lf: LightField, idx, wacc, ref, q, normals=None) -> np.ndarray:
    """Stage 3 for A1.x: weighted mean of the accepted stored normals, facing
    the viewer; fallbacks as in the module docstring.  ``normals`` (N, 3)
    replaces the stored ones (A2.x with per-sample normals fitted once per
    field, ``normal_fit = "cloud"``)."""
    out = np.empty((len(idx), 3))
    if len(idx):
        _stored_normal_kernel(idx, wacc, np.maximum(ref, 0),
                              lf.normals() if normals is None else normals,
                              np.ascontiguousarray(q), out)
    return out


def approximated_normals(lf: LightField, coords, filter, qn, delta, point, q,
                         depth_threshold=None, stc=None, fit: str = "diagonal") -> np.ndarray:
    """Stage 3 for A2.x: normals from the diagonals' cross product (``fit =
    "diagonal"``, the thesis), a least-squares plane (``"plane"``) or the
    quadratic (``"quadratic"``), at the st coordinates each uv neighbour was
    read at (``stc`` (n, 4, 2) from
    :func:`~vizlf.lightfield.resampling.neighbours`; default the rays' own).
    ``"cloud"`` normals are per sample: blend them with
    :func:`stored_normals`."""
    uv_bil, _st_bil = filter_axes(filter)
    check_choice("normal_fit", fit, PIXEL_FITS)
    out = np.empty((len(coords), 3))
    depth_threshold = check_depth_threshold(depth_threshold)
    thr = -1.0 if depth_threshold is None else depth_threshold
    coords = np.ascontiguousarray(coords, dtype=np.float64).reshape(-1, 4)
    if stc is None:
        stc = np.repeat(coords[:, None, 2:], 4, axis=1)
    if len(coords):
        _approx_normal_kernel(coords, np.ascontiguousarray(stc, dtype=np.float64),
                              NORMAL_FITS.index(fit), *lf.shape, uv_bil,
                              lf.hit_points(), lf.empty(), lf.plane_distance(),
                              np.ascontiguousarray(qn), np.ascontiguousarray(delta), thr,
                              np.ascontiguousarray(point), np.ascontiguousarray(q), out)
    return out

