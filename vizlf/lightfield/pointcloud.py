"""Per-sample normals from the light field's multi-view point cloud (A2.x,
``normal_fit = "cloud"``).

Every non-empty sample of every uv view is a point of the same surfaces, so
the field holds a point cloud far denser than one view's st grid (the knot:
593k points, away from the st plane the 32 nearest within a sixth of an st
sample).  Each sample's
normal is fitted to its nearest points in the cloud of a few uv views spread
over the uv rectangle, as a surface reconstruction from unorganized points
does (Hoppe et al. 1992, *Surface reconstruction from unorganized points*:
the normal of the least-squares plane of the k nearest points), refined by a
moving-least-squares quadric (Alexa et al. 2003, *Computing and rendering
point set surfaces*; Levin's MLS projection: a height function over the
plane, whose gradient at the sample gives the normal, so that a curved
surface's normal is not the chord's).

The fit's radius is at least one view's sample spacing at the point's depth
(st sample size times depth over the slab's depth): near the st plane every
view's point of one st sample coincides, so the nearest points alone would
be one clump.  That spans a few facets of a tessellated mesh, so the fit follows the smooth surface that interpolated vertex
normals describe, which is what the ray-traced reference shades with.  At
depth discontinuities (a strand in front of another, a step) the nearest
points can lie on two surfaces; the fit is then reweighted by each point's
residual from the current fit (iteratively reweighted least squares, as in
Öztireli et al. 2009, *Feature preserving point set surfaces based on
non-linear kernel regression*), so the other surface's points drop out.

Computed once per field (a build-like step: a k-d tree query and one
compiled pass over the samples), then blended per pixel like stored normals.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from vizlf.lightfield.field import LightField
from vizlf.lightfield.sampling import slab_distance
from vizlf.tolerances import COLLINEAR_EPS

#: uv views per axis whose hit points form the cloud the fits read: views
#: spread to the rectangle's corners see every surface the field sees; 16 of
#: them put about 50 points within one sample spacing.  Knot, per sample,
#: mean error against the mesh's interpolated normals: 0.62 deg (3 x 3
#: views: 1.90; a radius of 1.5 spacings with 128 neighbours: 1.00; the
#: per-view quadratic 8.21, the diagonals 11.45, stored normals 0.17).
CLOUD_VIEWS = 4

#: Points per fit: about one sample spacing's worth with ``CLOUD_VIEWS``
#: (the quadric has 6 coefficients).
CLOUD_NEIGHBOURS = 64

#: Residual scale of the reweighting, in units of the neighbourhood radius:
#: a sphere or tube of radius >= 2 radii departs from its tangent plane by
#: at most 1/4 of the radius within the neighbourhood (weight >= 0.8), a
#: surface one radius away gets weight exp(-4).
_RESIDUAL_SCALE = 0.5

#: Neighbours that always lie within the fit's radius (where the cloud is
#: sparser than the field's median, the radius grows to reach them).
_MIN_SUPPORT = 8

#: Reweighting rounds of the plane, then of the quadric.
_ROUNDS = 2

#: Samples per k-d tree query and fit call: Python checks for signals
#: between calls (measured on the knot at load 4-5 on 2 cores: 2.1 s per
#: 65,536 samples, so about 0.5 s per call).
_QUERY_CHUNK = 1 << 14


@numba.njit(cache=True)
def _solve6(A, b, out):
    """Gaussian elimination with partial pivoting of the 6x6 system ``A x =
    b`` (both overwritten); False when a pivot falls below 1e-12 of the
    largest diagonal entry (too few or coplanar-in-xy points)."""
    n = 6
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(A[i, i]))
    if not scale > 0.0:
        return False
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if not abs(A[p, c]) > 1e-12 * scale:
            return False
        if p != c:
            for k in range(n):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for k in range(c, n):
                A[r, k] -= f * A[c, k]
            b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for k in range(c + 1, n):
            acc -= A[c, k] * out[k]
        out[c] = acc / A[c, c]
    return True


@numba.njit(cache=True)
def _fit_normal(p, d, ref, nb, dist, radius, out):
    """One sample's normal (``out``, zero when undefined): ``p`` its hit
    point, ``d`` its line's direction (the normal is turned against it),
    ``nb``/``dist`` its neighbours in ``ref`` (negative / inf: missing).
    Coordinates are offsets from ``p`` divided by the neighbourhood radius
    (the farthest neighbour's distance), so tiny and huge scenes fit alike."""
    k = nb.shape[0]
    m = 0
    for j in range(k):
        if nb[j] >= 0 and dist[j] < math.inf:
            m = j + 1
    out[:] = 0.0
    if m < 3:
        return
    # At least the sampling's spacing (near the st plane every view's
    # points of one st sample coincide: the nearest points are one clump),
    # more where the cloud is sparse.
    h = max(radius, dist[min(m, _MIN_SUPPORT) - 1])
    if not (h > 0.0 and h < math.inf):
        return
    X = np.empty((m, 3))
    ws = np.empty(m)
    w = np.empty(m)
    for j in range(m):
        if nb[j] < 0 or not dist[j] < math.inf:
            ws[j] = 0.0
            X[j, :] = 0.0
            continue
        for a in range(3):
            X[j, a] = (ref[nb[j], a] - p[a]) / h
        r2 = X[j, 0] ** 2 + X[j, 1] ** 2 + X[j, 2] ** 2
        ws[j] = math.exp(-r2)
    for j in range(m):
        w[j] = ws[j]
    n = np.zeros(3)
    V = np.eye(3)
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    # Plane (Hoppe et al.): the weighted covariance's least eigenvector,
    # reweighted by the points' distances from it.
    for rnd in range(_ROUNDS + 1):
        if rnd > 0:
            for j in range(m):
                r = (X[j, 0] - c0) * n[0] + (X[j, 1] - c1) * n[1] + (X[j, 2] - c2) * n[2]
                w[j] = ws[j] * math.exp(-(r / _RESIDUAL_SCALE) ** 2)
        sw = 0.0
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        for j in range(m):
            sw += w[j]
            c0 += w[j] * X[j, 0]
            c1 += w[j] * X[j, 1]
            c2 += w[j] * X[j, 2]
        if not sw > 1e-300:
            return
        c0 /= sw
        c1 /= sw
        c2 /= sw
        C = np.zeros((3, 3))
        for j in range(m):
            e0 = X[j, 0] - c0
            e1 = X[j, 1] - c1
            e2 = X[j, 2] - c2
            C[0, 0] += w[j] * e0 * e0
            C[0, 1] += w[j] * e0 * e1
            C[0, 2] += w[j] * e0 * e2
            C[1, 1] += w[j] * e1 * e1
            C[1, 2] += w[j] * e1 * e2
            C[2, 2] += w[j] * e2 * e2
        C[1, 0] = C[0, 1]
        C[2, 0] = C[0, 2]
        C[2, 1] = C[1, 2]
        ev, V = np.linalg.eigh(C)
        # Collinear (or coincident) points span no plane.
        if not ev[1] > COLLINEAR_EPS * ev[2]:
            return
        n = V[:, 0].copy()
    # Quadric z = a + b x + c y + e x^2 + f x y + g y^2 in the plane's frame
    # (MLS, Alexa et al.), reweighted by its own residuals; the normal is
    # its gradient's at p (x = y = 0).
    t1 = V[:, 2]
    t2 = V[:, 1]
    coef = np.zeros(6)
    quad_ok = False
    f = np.empty(6)
    for rnd in range(_ROUNDS):
        A = np.zeros((6, 6))
        b = np.zeros(6)
        for j in range(m):
            x = X[j, 0] * t1[0] + X[j, 1] * t1[1] + X[j, 2] * t1[2]
            y = X[j, 0] * t2[0] + X[j, 1] * t2[1] + X[j, 2] * t2[2]
            z = X[j, 0] * n[0] + X[j, 1] * n[1] + X[j, 2] * n[2]
            if rnd > 0:
                r = z - (coef[0] + coef[1] * x + coef[2] * y + coef[3] * x * x
                         + coef[4] * x * y + coef[5] * y * y)
                w[j] = ws[j] * math.exp(-(r / _RESIDUAL_SCALE) ** 2)
            f[0] = 1.0
            f[1] = x
            f[2] = y
            f[3] = x * x
            f[4] = x * y
            f[5] = y * y
            for a in range(6):
                b[a] += w[j] * f[a] * z
                for c in range(a, 6):
                    A[a, c] += w[j] * f[a] * f[c]
        for a in range(6):
            for c in range(a):
                A[a, c] = A[c, a]
        quad_ok = _solve6(A, b, coef)
        if not quad_ok:
            break
    g = n.copy()
    # A gradient steeper than 45 degrees from the plane is the quadric
    # extrapolating (points on one side only): keep the plane's normal.
    if quad_ok and abs(coef[1]) <= 1.0 and abs(coef[2]) <= 1.0:
        for a in range(3):
            g[a] = n[a] - coef[1] * t1[a] - coef[2] * t2[a]
    gn = math.sqrt(g[0] ** 2 + g[1] ** 2 + g[2] ** 2)
    if not (gn > 0.0 and gn < math.inf):
        return
    if g[0] * d[0] + g[1] * d[1] + g[2] * d[2] > 0.0:
        gn = -gn
    for a in range(3):
        out[a] = g[a] / gn


@numba.njit(parallel=True, cache=True)
def _cloud_normals_kernel(P, D, ref, nb, dist, spacing, out):
    for i in numba.prange(P.shape[0]):
        _fit_normal(P[i], D[i], ref, nb[i], dist[i], spacing[i], out[i])


def fit_point_normals(points, directions, cloud, spacing=None, k: int | None = None
                      ) -> np.ndarray:
    """Normals at ``points`` (n, 3) fitted to their ``k`` nearest points of
    ``cloud`` (m, 3) within a Gaussian of radius at least ``spacing``
    (scalar or (n,)), turned against ``directions`` (n, 3; the lines the
    points were seen along).  Zero where undefined: fewer than three
    neighbours, coincident or collinear ones.  Returns (n, 3) float64."""
    from scipy.spatial import cKDTree

    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    directions = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    cloud = np.ascontiguousarray(cloud, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(points), 3))
    k = min(CLOUD_NEIGHBOURS if k is None else int(k), len(cloud))
    if not len(points) or k < 3:
        return out
    tree = cKDTree(cloud)
    workers = numba.get_num_threads()
    spacing = np.zeros(len(points)) if spacing is None else \
        np.ascontiguousarray(np.broadcast_to(spacing, len(points)), dtype=np.float64)
    for a in range(0, len(points), _QUERY_CHUNK):
        b = min(a + _QUERY_CHUNK, len(points))
        dist, nb = tree.query(points[a:b], k=k, workers=workers)
        nb = np.where(np.isfinite(dist), nb, -1)
        _cloud_normals_kernel(points[a:b], directions[a:b], cloud, nb, dist, spacing[a:b],
                              out[a:b])
    return out


def cloud_views(n: int) -> np.ndarray:
    """Indices of the ``CLOUD_VIEWS`` uv views (per axis, of ``n``) whose
    points form the cloud: spread from the first to the last."""
    return np.unique(np.round(np.linspace(0, n - 1, min(n, CLOUD_VIEWS))).astype(np.int64))


def cloud_normals(lf: LightField) -> np.ndarray:
    """Every sample's normal fitted to the multi-view point cloud (see the
    module docstring), turned toward its uv view; zero for empty samples
    and where no fit is defined.  Cached per field.

    Returns
    -------
    (N, 3) float32.
    """
    def make():
        lf.require("depth")
        nu, nv, ns, nt = lf.shape
        empty = lf.empty()
        P = lf.hit_points()
        _, D = lf.centre_lines()
        views = np.zeros((nu, nv), bool)
        views[np.ix_(cloud_views(nu), cloud_views(nv))] = True
        in_cloud = np.repeat(views.reshape(-1), ns * nt) & ~empty
        hit = np.flatnonzero(~empty)
        out = np.zeros((len(P), 3), np.float32)
        # One view's sample spacing at each point's depth.
        tp = lf.twoplane
        spacing = max(tp.st.sample_size) * np.abs(lf.plane_distance()[hit]) \
            / max(slab_distance(tp), 1e-300)
        out[hit] = fit_point_normals(P[hit], D[hit], P[in_cloud], spacing)
        return out
    return lf._cached("cloud_normals", make)
