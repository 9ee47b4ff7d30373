"""Silhouette coverage: per-sample signed distances to each uv view's
silhouette, so that interpolated coverage puts an edge where the surface
turns away (Green 2007, *Improved Alpha-Tested Magnification for Vector
Textures and Special Effects*), used by the ``depth`` reconstruction."""

from __future__ import annotations

import math

import numba
import numpy as np

from vizlf.geometry.twoplane import TwoPlane
from vizlf.lightfield.field import LightField
from vizlf.vocabulary import RECONSTRUCTIONS


def uv_sample_frame(tp: TwoPlane) -> np.ndarray:
    """(3, 3): the uv rectangle's corner and its steps of one sample along
    ``a`` and ``b`` (sample ``(i, j)``'s centre is ``corner + (i + 1/2) a +
    (j + 1/2) b``)."""
    uv = tp.uv
    return np.stack([uv.corner, uv.axis_a * (uv.width / uv.resolution[0]),
                     uv.axis_b * (uv.height / uv.resolution[1])])


#: Where an edge sample's silhouette cannot be located (no three hit
#: samples of one surface in a row), it is put half-way to the empty
#: neighbour: what bilinear interpolation of a 0/1 coverage does.
EDGE_FALLBACK = 0.5


@numba.njit(cache=True)
def _edge_fraction(H, step, lo_ok, points, dirs, empty, objects, ox, oy, oz, E):
    """How far from sample ``H`` toward its empty st neighbour ``E`` (as a
    fraction of the step) the silhouette lies, seen from the uv sample
    centre ``O``: the circle through the hit points of ``H`` and of the two
    samples behind it (``H - step``, ``H - 2 step``; the lines from ``O``
    through one st row lie in one plane, so the three points and ``E``'s
    line share it) and the tangent to it from ``O`` on ``E``'s side."""
    if not lo_ok:
        return EDGE_FALLBACK
    H1 = H - step
    H2 = H - 2 * step
    if empty[H1] or empty[H2] or objects[H1] != objects[H] or objects[H2] != objects[H]:
        return EDGE_FALLBACK
    # 2-D frame of the plane: x along H's line, y toward E's line.
    xx, xy, xz = dirs[H, 0], dirs[H, 1], dirs[H, 2]
    ex, ey, ez = dirs[E, 0], dirs[E, 1], dirs[E, 2]
    dot = ex * xx + ey * xy + ez * xz
    yx, yy, yz = ex - dot * xx, ey - dot * xy, ez - dot * xz
    yn = math.sqrt(yx * yx + yy * yy + yz * yz)
    if not yn > 0.0:
        return EDGE_FALLBACK
    yx /= yn
    yy /= yn
    yz /= yn
    phi_e = math.atan2(yn, dot)
    # The three points in that frame, relative to H's.
    px, py, pz = points[H, 0], points[H, 1], points[H, 2]
    a1 = (points[H1, 0] - px) * xx + (points[H1, 1] - py) * xy + (points[H1, 2] - pz) * xz
    b1 = (points[H1, 0] - px) * yx + (points[H1, 1] - py) * yy + (points[H1, 2] - pz) * yz
    a2 = (points[H2, 0] - px) * xx + (points[H2, 1] - py) * xy + (points[H2, 2] - pz) * xz
    b2 = (points[H2, 0] - px) * yx + (points[H2, 1] - py) * yy + (points[H2, 2] - pz) * yz
    den = 2.0 * (a1 * b2 - b1 * a2)
    r1 = a1 * a1 + b1 * b1
    r2 = a2 * a2 + b2 * b2
    if not abs(den) > 1e-12 * (r1 + r2):  # collinear: a flat strip, no curvature
        return EDGE_FALLBACK
    ca = (b2 * r1 - b1 * r2) / den
    cb = (a1 * r2 - a2 * r1) / den
    rho = math.sqrt(ca * ca + cb * cb)
    # The centre seen from O (H's point is at distance t_h along x).
    t_h = (px - ox) * xx + (py - oy) * xy + (pz - oz) * xz
    cx = t_h + ca
    cy = cb
    L = math.sqrt(cx * cx + cy * cy)
    if not L > rho:
        return EDGE_FALLBACK
    phi = math.atan2(cy, cx) + math.asin(rho / L)
    f = phi / phi_e
    return f if 0.05 <= f <= 0.95 else EDGE_FALLBACK


@numba.njit(cache=True, inline="always")
def _step(s, t, k, ns, nt):
    """Step ``k`` (+s, -s, +t, -t) from ``(s, t)``: ``(inside, ds, dt)``."""
    ds = 1 if k == 0 else (-1 if k == 1 else 0)
    dt = 1 if k == 2 else (-1 if k == 3 else 0)
    return 0 <= s + ds < ns and 0 <= t + dt < nt, ds, dt


@numba.njit(parallel=True, cache=True)
def _edge_alpha_kernel(nu, nv, ns, nt, uv_frame, points, dirs, empty, objects, out):
    for p in numba.prange(nu * nv):
        iu = p // nv
        iv = p % nv
        f = uv_frame
        ox = f[0, 0] + (iu + 0.5) * f[1, 0] + (iv + 0.5) * f[2, 0]
        oy = f[0, 1] + (iu + 0.5) * f[1, 1] + (iv + 0.5) * f[2, 1]
        oz = f[0, 2] + (iu + 0.5) * f[1, 2] + (iv + 0.5) * f[2, 2]
        base = p * ns * nt
        # frac[s, t, k]: edge fraction from hit sample (s, t) toward its
        # empty neighbour in direction k (+s, -s, +t, -t); -1 none.
        frac = np.full((ns, nt, 4), -1.0)
        for s in range(ns):
            for t in range(nt):
                H = base + s * nt + t
                if empty[H]:
                    continue
                for k in range(4):
                    ok, ds, dt = _step(s, t, k, ns, nt)
                    if not ok:
                        continue
                    E = H + ds * nt + dt
                    if not empty[E]:
                        continue
                    lo_ok = 0 <= s - 2 * ds < ns and 0 <= t - 2 * dt < nt
                    frac[s, t, k] = _edge_fraction(H, ds * nt + dt, lo_ok, points, dirs, empty,
                                                   objects, ox, oy, oz, E)
        for s in range(ns):
            for t in range(nt):
                H = base + s * nt + t
                ds_ = 2.0
                dt_ = 2.0
                if empty[H]:
                    # Distance to the edge of each hit neighbour facing it.
                    for k in range(4):
                        ok, ds, dt = _step(s, t, k, ns, nt)
                        if not ok:
                            continue
                        g = frac[s + ds, t + dt, k ^ 1]
                        if g >= 0.0:
                            if k < 2:
                                ds_ = min(ds_, 1.0 - g)
                            else:
                                dt_ = min(dt_, 1.0 - g)
                else:
                    for k in range(4):
                        g = frac[s, t, k]
                        if g >= 0.0:
                            if k < 2:
                                ds_ = min(ds_, g)
                            else:
                                dt_ = min(dt_, g)
                if ds_ < 2.0 and dt_ < 2.0:
                    d = ds_ * dt_ / math.sqrt(ds_ * ds_ + dt_ * dt_)
                else:
                    d = min(ds_, dt_, 1.0)
                out[H] = 0.5 + 0.5 * (-d if empty[H] else d)


#: Halvings of the bisection that locates the silhouette between a hit
#: sample and its empty st neighbour at build time: the crossing is known
#: to 2^-11 of a sample (the interval's middle), as fine as the float16
#: rounding of the stored distances between 1 and 1.5 (a tenth of a pixel
#: even where one st sample covers 100).
SILHOUETTE_HALVINGS = 10


def edge_crossings(tp: TwoPlane, uv: np.ndarray, empty: np.ndarray, hit_lines
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the silhouette crosses each st row and column of the uv views
    ``uv`` ((n, 2) int indices; ``empty`` (n, ns, nt) bool): for every pair
    of st neighbours, one hit and one empty, the fraction of the step from
    the hit sample's centre to the empty one's at which the line from the
    uv sample's centre leaves the surface, bisected with
    :data:`SILHOUETTE_HALVINGS` casts of ``hit_lines(origins, directions)``
    (-> (m,) bool) per pair.

    Returns ``(hit, step, g)``: (m, 3) int ``(view, s, t)`` of each pair's
    hit sample, (m, 2) int its step ``(ds, dt)`` to the empty one, (m,)
    float64 the fraction.
    """
    pairs = []
    for axis, (ds, dt) in ((1, (1, 0)), (2, (0, 1))):
        lo = empty[:, :-1, :] if axis == 1 else empty[:, :, :-1]
        hi = empty[:, 1:, :] if axis == 1 else empty[:, :, 1:]
        for sign, mask in ((1, ~lo & hi), (-1, lo & ~hi)):
            p = np.argwhere(mask)
            if sign < 0:  # the hit sample is the upper one, stepping down
                p[:, axis] += 1
            pairs.append((p, np.broadcast_to(np.array([sign * ds, sign * dt]), (len(p), 2))))
    hit = np.concatenate([p for p, _ in pairs])
    step = np.concatenate([s for _, s in pairs])
    lo = np.zeros(len(hit))
    hi = np.ones(len(hit))
    if len(hit):
        coords = np.empty((len(hit), 4))
        coords[:, :2] = uv[hit[:, 0]] + 0.5
        for _ in range(SILHOUETTE_HALVINGS):
            mid = 0.5 * (lo + hi)
            coords[:, 2:] = hit[:, 1:] + 0.5 + mid[:, None] * step
            inside = hit_lines(*tp.coords_to_lines(coords))
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
    return hit, step, 0.5 * (lo + hi)


#: Largest stored distance, in st samples: every corner of an st cell that
#: the silhouette crosses is within sqrt(2) of it, so clipping there leaves
#: every crossing of the interpolated distances where it was.
SILHOUETTE_RANGE = 1.5


@numba.njit(cache=True, inline="always")
def _segment_distance(px, py, ax, ay, bx, by):
    ex = bx - ax
    ey = by - ay
    den = ex * ex + ey * ey
    f = 0.0 if den <= 0.0 else min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / den))
    dx = ax + f * ex - px
    dy = ay + f * ey - py
    return math.sqrt(dx * dx + dy * dy)


@numba.njit(parallel=True, cache=True)
def _contour_distance_kernel(xs, xt, empty, dmax, out):
    """Per view ``p``, the marching-squares contour through the crossings
    (``xs[p, s, t]``: the silhouette between samples ``(s, t)`` and
    ``(s + 1, t)`` at ``s + xs``, NaN if none; ``xt`` along t), and every
    sample's distance to it (at most ``dmax``)."""
    n, ns, nt = empty.shape
    for p in numba.prange(n):
        # seg[cs, ct, k]: segment k (x0, y0, x1, y1) of cell (cs, ct).
        seg = np.zeros((max(ns - 1, 1), max(nt - 1, 1), 2, 4))
        count = np.zeros((max(ns - 1, 1), max(nt - 1, 1)), np.int64)
        for cs in range(ns - 1):
            for ct in range(nt - 1):
                # The crossings on the cell's sides, counter-clockwise from
                # the bottom: (x, y) in sample units, NaN x where none.
                pts = np.full((4, 2), np.nan)
                if not math.isnan(xs[p, cs, ct]):
                    pts[0, 0], pts[0, 1] = cs + xs[p, cs, ct], ct
                if not math.isnan(xt[p, cs + 1, ct]):
                    pts[1, 0], pts[1, 1] = cs + 1, ct + xt[p, cs + 1, ct]
                if not math.isnan(xs[p, cs, ct + 1]):
                    pts[2, 0], pts[2, 1] = cs + xs[p, cs, ct + 1], ct + 1
                if not math.isnan(xt[p, cs, ct]):
                    pts[3, 0], pts[3, 1] = cs, ct + xt[p, cs, ct]
                have = 0
                for k in range(4):
                    if not math.isnan(pts[k, 0]):
                        have += 1
                if have == 2:
                    j = 0
                    for k in range(4):
                        if not math.isnan(pts[k, 0]):
                            seg[cs, ct, 0, 2 * j] = pts[k, 0]
                            seg[cs, ct, 0, 2 * j + 1] = pts[k, 1]
                            j += 1
                    count[cs, ct] = 1
                elif have == 4:
                    # A saddle: cut off the empty corners, so that the hit
                    # ones stay joined (a thin strand stays one piece).
                    first = 3 if empty[p, cs, ct] else 1
                    for j in range(2):
                        k0 = 0 if j == 0 else 2
                        k1 = first if j == 0 else (first + 2) % 4
                        seg[cs, ct, j, 0] = pts[k0, 0]
                        seg[cs, ct, j, 1] = pts[k0, 1]
                        seg[cs, ct, j, 2] = pts[k1, 0]
                        seg[cs, ct, j, 3] = pts[k1, 1]
                    count[cs, ct] = 2
        for s in range(ns):
            for t in range(nt):
                d = dmax
                for cs in range(max(0, s - 2), min(ns - 1, s + 2)):
                    for ct in range(max(0, t - 2), min(nt - 1, t + 2)):
                        for j in range(count[cs, ct]):
                            g = seg[cs, ct, j]
                            d = min(d, _segment_distance(s, t, g[0], g[1], g[2], g[3]))
                out[p, s, t] = -d if empty[p, s, t] else d


def edge_distances(tp: TwoPlane, uv: np.ndarray, empty: np.ndarray, hit_lines) -> np.ndarray:
    """(n, ns, nt) float16 signed distance, in st samples and clipped to
    ±:data:`SILHOUETTE_RANGE`, of every sample of the uv views ``uv`` to its
    view's silhouette (positive on the surface): the stored ``silhouette``
    channel, the distance field that Green 2007 computes offline from a
    high-resolution source.  Here the source is the scene itself: the
    crossings of :func:`edge_crossings`, joined in each st cell into the
    marching-squares contour (Lorensen & Cline 1987, *Marching Cubes*, in
    2-D), to which each sample's Euclidean distance is taken.  A straight
    edge's distances are exact, so their bilinear interpolation crosses 0
    exactly on it, diagonal neighbours of an edge included."""
    n, ns, nt = empty.shape
    hit, step, g = edge_crossings(tp, uv, empty, hit_lines)
    xs = np.full((n, max(ns - 1, 0), nt), np.nan)
    xt = np.full((n, ns, max(nt - 1, 0)), np.nan)
    for axis, x in ((0, xs), (1, xt)):
        sel = step[:, axis] != 0
        h, st, f = hit[sel], step[sel, axis], g[sel]
        low = h.copy()
        low[:, 1 + axis] += np.minimum(st, 0)  # the pair's lower sample
        x[low[:, 0], low[:, 1], low[:, 2]] = np.where(st > 0, f, 1.0 - f)
    out = np.empty((n, ns, nt))
    _contour_distance_kernel(xs, xt, empty, SILHOUETTE_RANGE, out)
    fit_to_hits(tp, uv, empty, hit_lines, out)
    return out.astype(np.float16)


#: Points per side of an st cell (K x K, stratified) at which
#: :func:`fit_to_hits` checks the interpolated sign against the scene.
SILHOUETTE_FIT_POINTS = 4

#: Rounds of :func:`fit_to_hits`' corrections, and the step of each
#: (st samples per unit of misclassified bilinear weight, times 4/K^2).
SILHOUETTE_FIT_ROUNDS = 60
SILHOUETTE_FIT_STEP = 0.05

#: A fit point closer to the interpolated edge than the crossings'
#: precision (2^-(SILHOUETTE_HALVINGS + 1) of a sample) is no evidence
#: either way: a straight edge's exact distances stay as they are.
_FIT_SLACK = 2.0 ** -SILHOUETTE_HALVINGS


def _fit_cells(empty: np.ndarray) -> np.ndarray:
    """(m, 3) ``(view, cs, ct)`` of the st cells whose four samples are
    neither all hit nor all empty, in view order."""
    c4 = np.stack([empty[:, :-1, :-1], empty[:, 1:, :-1], empty[:, :-1, 1:], empty[:, 1:, 1:]])
    return np.argwhere(c4.any(0) & ~c4.all(0))


#: Smallest magnitude a fitted value keeps (its sample's side of the edge).
_SIGN_FLOOR = 1e-3


@numba.njit(parallel=True, cache=True)
def _fit_kernel(cells, start, inside, K, empty, rounds, step, slack, vals):
    n, ns, nt = empty.shape
    for p in numba.prange(n):
        if start[p] == start[p + 1]:
            continue
        g = np.zeros((ns, nt))
        for _r in range(rounds):
            g[:] = 0.0
            bad = 0
            for c in range(start[p], start[p + 1]):
                cs = cells[c, 1]
                ct = cells[c, 2]
                for i in range(K):
                    fx = (i + 0.5) / K
                    for j in range(K):
                        fy = (j + 0.5) / K
                        y = 1.0 if inside[c * K * K + i * K + j] else -1.0
                        d = ((1 - fx) * (1 - fy) * vals[p, cs, ct] + fx * (1 - fy) * vals[p, cs + 1, ct]
                             + (1 - fx) * fy * vals[p, cs, ct + 1] + fx * fy * vals[p, cs + 1, ct + 1])
                        if y * d < -slack:
                            bad += 1
                            g[cs, ct] += y * (1 - fx) * (1 - fy)
                            g[cs + 1, ct] += y * fx * (1 - fy)
                            g[cs, ct + 1] += y * (1 - fx) * fy
                            g[cs + 1, ct + 1] += y * fx * fy
            if bad == 0:
                break
            k = step * 4.0 / (K * K)
            for s in range(ns):
                for t in range(nt):
                    if g[s, t] != 0.0:
                        # A sample keeps its side: only the edge between
                        # samples moves.
                        v = vals[p, s, t] + k * g[s, t]
                        vals[p, s, t] = min(v, -_SIGN_FLOOR) if empty[p, s, t] else max(v, _SIGN_FLOOR)


def fit_to_hits(tp: TwoPlane, uv: np.ndarray, empty: np.ndarray, hit_lines,
                dist: np.ndarray) -> None:
    """Adjust the distances ``dist`` ((n, ns, nt), in place) of the samples
    around each view's silhouette so that their bilinear interpolation has
    the sign of the scene: at K x K points of every st cell the silhouette
    crosses (:data:`SILHOUETTE_FIT_POINTS`), a line from the uv sample's
    centre is cast (``hit_lines``) and, where the interpolated sign is
    wrong, the cell's four values are moved toward the right one by their
    bilinear weights (Rosenblatt 1958's perceptron rule, one round over all
    points at a time; :data:`SILHOUETTE_FIT_ROUNDS` rounds at most).

    Why: the exact distance to a curved contour interpolates to a wrong
    edge wherever the contour bends within a cell (Green 2007's distance
    fields assume it is straight across one): at the concave corners where
    one strand of a knot crosses another, the interpolation fills the
    corner.  Of random lines through the knot's edge cells (24x24 uv,
    48x48 st), the exact distances drew 1.31 % as object that miss it and
    0.39 % as background that hit it (an outward lean); fitted, 0.58 % and
    0.61 %.  Samples keep their side (sign); a straight edge's values do
    not move (its interpolation is already exact, to the crossings'
    precision).  Each view is fitted alone, so any partition of a build
    into blocks of views gives the same bits."""
    n, ns, nt = empty.shape
    cells = _fit_cells(empty)
    if not len(cells):
        return
    K = SILHOUETTE_FIT_POINTS
    off = (np.arange(K) + 0.5) / K
    fs, ft = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
    inside = np.empty(len(cells) * K * K, np.bool_)
    # Cast in blocks: the lines' arrays of every cell at once would be the
    # largest allocation of a build.
    per = max(1, (1 << 20) // (K * K))
    for a in range(0, len(cells), per):
        c = cells[a:a + per]
        coords = np.empty((len(c) * K * K, 4))
        coords[:, :2] = np.repeat(uv[c[:, 0]] + 0.5, K * K, axis=0)
        coords[:, 2] = (np.repeat(c[:, 1], K * K) + 0.5 + np.tile(fs, len(c)))
        coords[:, 3] = (np.repeat(c[:, 2], K * K) + 0.5 + np.tile(ft, len(c)))
        inside[a * K * K:(a + len(c)) * K * K] = hit_lines(*tp.coords_to_lines(coords))
    start = np.searchsorted(cells[:, 0], np.arange(n + 1))
    _fit_kernel(cells, start, inside, K, empty, SILHOUETTE_FIT_ROUNDS, SILHOUETTE_FIT_STEP,
                _FIT_SLACK, dist)
    np.clip(dist, -SILHOUETTE_RANGE, SILHOUETTE_RANGE, out=dist)


def silhouette_alpha(lf: LightField) -> np.ndarray:
    """(N,) float32 per-sample coverage whose interpolation puts a
    silhouette where the surface turns away, not half-way between the last
    hit sample and the first empty one.

    The stored coverage of a one-line sample is 0 or 1, so its bilinear
    interpolation crosses 1/2 in the middle of the step: the silhouette is
    off by up to half an st footprint.  Instead each sample carries a signed
    distance to its uv view's silhouette, as in alpha-tested magnification
    of distance fields (Green 2007, *Improved Alpha-Tested Magnification for
    Vector Textures and Special Effects*): interpolated, it crosses 0 at the
    edge.  The edge between a hit sample and an empty st neighbour is
    located from the circle through the hit points of three samples in a
    row (the curvature of the surface across the silhouette) and the
    tangent to it from the uv sample centre; per axis the fractions ``a``,
    ``b`` combine to the distance ``ab / sqrt(a^2 + b^2)`` of a straight
    edge; samples one step or more from any edge are at distance 1.  Stored
    as ``1/2 + d/2`` in [0, 1], so the kernels' coverage test (at least 1/2)
    is unchanged.  Empty samples keep their meaning (no surface point).
    """
    def make():
        if lf.has("silhouette"):
            d = lf.channels["silhouette"].reshape(-1).astype(np.float32)
            return 0.5 + d / np.float32(2.0 * SILHOUETTE_RANGE)
        out = np.empty(int(np.prod(lf.shape)), np.float32)
        _edge_alpha_kernel(*[int(x) for x in lf.shape], uv_sample_frame(lf.twoplane),
                           lf.hit_points(),
                           np.ascontiguousarray(lf.centre_lines()[1]), lf.empty(),
                           lf.objects() if lf.has("object") else np.zeros(len(out), np.int16),
                           out)
        return out
    return lf._cached("silhouette_alpha", make)


def coverage_for(lf: LightField, recon) -> np.ndarray:
    """The per-sample coverage a reconstruction interpolates: the
    silhouette coverage for ``depth``, the stored one otherwise."""
    depth = recon is not None and recon.mode == RECONSTRUCTIONS.index("depth")
    return silhouette_alpha(lf) if depth else lf.alpha()
