"""Resampling (thesis §2.4.3): a camera's rays to ``(u, v, s, t)``, the
filter's neighbouring samples and their weights, blended channels.

Three reconstructions choose the neighbours of a ray (``thesis``, ``focal``,
``depth``; :data:`vizlf.vocabulary.RECONSTRUCTIONS`):

``thesis``
    the samples around the ray's own ``(u, v, s, t)``: quadrilinear
    interpolation (Levoy & Hanrahan 1996), which blurs and doubles
    everything away from the st plane.
``focal``
    a focal plane at constant depth ``z_f`` (Isaksen, McMillan & Gortler
    2000, *Dynamically Reparameterized Light Fields*), by default Chai et
    al. 2000's optimal depth (:mod:`vizlf.lightfield.sampling`): for each uv
    neighbour, the st samples around the point where the line from that uv
    sample's centre through the ray's point at ``z_f`` meets st.
``depth``
    per-pixel depth correction (Gortler, Grzeszczuk, Szeliski & Cohen 1996,
    *The Lumigraph*, §3.5): the surface point is estimated from the stored
    depths of the nearest st sample of each uv neighbour through the focal
    point (the depth most of their weight agrees with, so that an edge's
    pixel is put on one of its surfaces, not between them; the full
    filter's samples when none of those is on a surface, beside a
    silhouette, and where the correction through it meets an edge, so that
    an occlusion edge is a line, not a staircase of st samples), then each
    uv neighbour reads the st samples where the line
    from it through that point meets st; a neighbour whose stored depth
    differs from the estimate by more than :data:`DEPTH_REJECT` st
    footprints sees another surface (occluded, or the estimate is behind a
    silhouette) and is rejected, the others renormalized.  One estimate and
    one correction: a second round, from the corrected samples, changed the
    knot's errors by less than 0.01 ΔE at about 1.8x the time.  Each uv
    neighbour reads its st samples with Keys's cubic convolution (Keys 1981,
    *Cubic Convolution Interpolation for Digital Image Processing*,
    a = -1/2: Catmull-Rom, 4x4 taps, which reproduces quadratics; the
    surface's shading across a tube a few samples wide is strongly curved,
    which bilinear taps leave as a ripple along the st grid) where the
    bilinear cell's four samples all see the estimated surface; an outer
    row or column that does not (empty, or another surface: the negative
    lobes would pull the background or another strand in) is replaced by
    Keys's boundary condition, the quadratic through the other three; a
    cell that does not keeps the bilinear taps.  It is an option
    (``st_kernel = "cubic"``), not the default: on the knot it lowers A0's
    and A1.2's ΔE by 0.05 and 0.08 at about twice the depth reconstruction's
    time (docs/results-relighting.md).  Colour, depth,
    normal and kd are all read from the corrected samples, and the coverage
    is the silhouette coverage (:func:`vizlf.lightfield.silhouette.silhouette_alpha`),
    which puts an edge where the surface turns away rather than half-way
    between samples.  A uv neighbour whose corrected line meets st outside
    its rectangle has no sample of the point (the border sample, which the
    other filters clamp to, sees another one) and is left out, so a ray
    that crosses st outside the rectangle (outside the projected overlap)
    but within the reach of those lines (``st_reach``, :func:`_st_reach`)
    is drawn from the neighbours whose lines do meet it: object pixels the
    other reconstructions leave as background (on the knot's bench frames,
    a fifth of those outside the overlap).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from vizlf.errors import VizlfError
from collections import namedtuple

from vizlf.geometry.kernels import (bilinear_axis, bilinear_corner, borrow, pack_twoplane,
                                    pixel_direction, plane_crossing,
                                    ray_coords_reach, st_distance)
from vizlf.geometry.twoplane import TwoPlane
from vizlf.lightfield.field import LightField
from vizlf.lightfield.sampling import field_depth_range, optimal_focal_depth
from vizlf.lightfield.silhouette import coverage_for, uv_sample_frame
from vizlf.vocabulary import CHANNELS, RECONSTRUCTIONS, ST_KERNELS, check_choice, filter_axes

#: A depth-corrected neighbour is rejected when its stored depth differs from
#: the estimated point's by more than this many st sample footprints at that
#: depth: a surface's own slope across one footprint stays well inside, the
#: next strand of a knot or an occluder in front (several samples thick)
#: does not.
DEPTH_REJECT = 2.5

#: The most taps :func:`ray_neighbours` writes (4 uv neighbours times Keys's
#: 4x4 st taps): the length of the ``idx``/``w`` buffers its callers allocate.
MAX_TAPS = 64

#: What the compiled neighbour search reads about a reconstruction: ``mode``
#: (0 thesis, 1 focal, 2 depth), the packed planes, the uv sample frame
#: (corner, step along a, step along b), the focal depth and the st step
#: (world), the uv->st distance, and per sample the distance to the uv
#: plane (NaN: empty) and whether a surface is within one st sample
#: (depth only, :func:`_depth_arrays`; one-element dummies otherwise);
#: ``uv_st``: for parallel planes, the st coordinates' change per uv sample
#: step along a (row 0) and b (row 1) of the point where a line from a uv
#: sample through a fixed point meets st, per unit of ``1 - t`` (``t`` that
#: crossing's line parameter); NaN for planes that are not parallel;
#: ``st_reach``: how many st samples outside the st rectangle a ray may
#: cross st and still have a uv neighbour whose line through a point at a
#: stored depth meets st inside it (:func:`_st_reach`; (0, 0) but for the
#: depth reconstruction with parallel planes).
Recon = namedtuple("Recon", "mode planes uv_frame z_focal reject st_step slab z near uv_st "
                   "cubic st_reach")


# The search's helpers are inlined into ray_neighbours: a call per ray that
# passes the Recon tuple by value cost more than the helper's own work.
@numba.njit(cache=True, inline="always")
def _point_at_depth(rc, o, q, qn, z):
    """The point of ray ``o + t q`` at distance ``z`` from the uv plane
    (along its normal, the sign of the stored depths)."""
    pk = rc.planes[0]
    t = ((pk[0] - o[0]) * pk[3] + (pk[1] - o[1]) * pk[4] + (pk[2] - o[2]) * pk[5] + z) / qn
    return o[0] + t * q[0], o[1] + t * q[1], o[2] + t * q[2]


@numba.njit(cache=True, inline="always")
def _corner_crossing(rc, iu, iv, fx, fy, fz):
    """Where the line from uv sample ``(iu, iv)``'s centre through ``F``
    meets st: ``(ok, t, s, t_coord)``; not ok for F on the uv plane or at
    the sample's centre (no line) or a line parallel to st."""
    f = rc.uv_frame
    ux = f[0, 0] + (iu + 0.5) * f[1, 0] + (iv + 0.5) * f[2, 0]
    uy = f[0, 1] + (iu + 0.5) * f[1, 1] + (iv + 0.5) * f[2, 1]
    uz = f[0, 2] + (iu + 0.5) * f[1, 2] + (iv + 0.5) * f[2, 2]
    ex = fx - ux
    ey = fy - uy
    ez = fz - uz
    en = math.sqrt(ex * ex + ey * ey + ez * ez)
    if not en > 0.0:
        return False, 0.0, 0.0, 0.0
    return plane_crossing(rc.planes[1], ux, uy, uz, ex, ey, ez, en)


@numba.njit(cache=True, inline="always")
def _crossings(rc, c, fx, fy, fz, zf, nu, nv, uv_bil, stc):
    u0, u1, fu = bilinear_axis(c[0], nu, uv_bil)
    v0, v1, fv = bilinear_axis(c[1], nv, uv_bil)
    if rc.mode != 0 and uv_bil and not math.isnan(rc.uv_st[0, 0]) and zf != 0.0:
        # Parallel planes: the line from uv sample centre U through the
        # ray's point F at distance zf from uv meets st at the ray's own
        # (s, t) moved by (1 - D / zf) times U's offset from the ray's uv
        # point mapped to st (D the st plane's distance from uv, signed as
        # zf): no plane crossing (equal up to rounding).
        k = 1.0 - st_distance(rc.planes) / zf
        g = rc.uv_st
        for a in range(4):
            du = (u1 if a >= 2 else u0) + 0.5 - c[0]
            dv = (v1 if a % 2 == 1 else v0) + 0.5 - c[1]
            stc[a, 0] = c[2] + k * (du * g[0, 0] + dv * g[1, 0])
            stc[a, 1] = c[3] + k * (du * g[0, 1] + dv * g[1, 1])
        return
    for a in range(4 if uv_bil else 1):
        iu, iv, _wuv = bilinear_corner(a, u0, u1, fu, v0, v1, fv, uv_bil)
        s = c[2]
        t = c[3]
        if rc.mode != 0:
            # No line (F on the uv plane or at the sample's centre): the
            # ray's own st coordinates.
            ok, _tt, s1, t1 = _corner_crossing(rc, iu, iv, fx, fy, fz)
            if ok:
                s = s1
                t = t1
        stc[a, 0] = s
        stc[a, 1] = t


@numba.njit(cache=True, inline="always")
def _on_st(stc, a, ns, nt):
    """Whether uv neighbour ``a``'s st coordinates are inside the st
    rectangle: outside it, no stored sample sees the point its line goes
    through (the border sample, clamped to, sees another)."""
    return 0.0 <= stc[a, 0] < ns and 0.0 <= stc[a, 1] < nt


# How _taps treats a uv neighbour whose st coordinates are outside the st
# rectangle (:func:`_on_st`).
_CLAMP = 0   # reads the border samples
_DROP = 1    # weight 0
_GUESS = 2   # weight 0, unless every neighbour's are outside: then the border samples


@numba.njit(cache=True, inline="always")
def _taps(c, stc, nu, nv, ns, nt, uv_bil, st_bil, drop, idx, w):
    """The filter's samples around ``stc[a]`` of each uv neighbour ``a``,
    those outside the st rectangle treated as ``drop`` says (``_CLAMP``,
    ``_DROP``, ``_GUESS``).  Returns (M, whether one of positive weight was
    dropped)."""
    u0, u1, fu = bilinear_axis(c[0], nu, uv_bil)
    v0, v1, fv = bilinear_axis(c[1], nv, uv_bil)
    n_uv = 4 if uv_bil else 1
    if drop == _GUESS:
        drop = _CLAMP
        for a in range(n_uv):
            if bilinear_corner(a, u0, u1, fu, v0, v1, fv, uv_bil)[2] > 0.0 and _on_st(
                    stc, a, ns, nt):
                drop = _DROP
    m_st = 4 if st_bil else 1
    j = 0
    lost = False
    for a in range(n_uv):
        iu, iv, wuv = bilinear_corner(a, u0, u1, fu, v0, v1, fv, uv_bil)
        if drop == _DROP and wuv > 0.0 and not _on_st(stc, a, ns, nt):
            wuv = 0.0
            lost = True
        s0, s1, fs = bilinear_axis(stc[a, 0], ns, st_bil)
        t0, t1, ft = bilinear_axis(stc[a, 1], nt, st_bil)
        for b in range(m_st):
            is_, it, wst = bilinear_corner(b, s0, s1, fs, t0, t1, ft, st_bil)
            idx[j] = ((iu * nv + iv) * ns + is_) * nt + it
            w[j] = wuv * wst
            j += 1
    return j, lost


@numba.njit(cache=True, inline="always")
def _renormalized(w, M, lost):
    """``M`` with the weights renormalized after :func:`_taps` dropped a
    neighbour (0 when it dropped them all: no stored sample sees the ray's
    point)."""
    if not lost:
        return M
    total = 0.0
    for j in range(M):
        total += w[j]
    if not total > 0.0:
        return 0
    for j in range(M):
        w[j] /= total
    return M


# The stages of ray_neighbours' search (a loop over them inlines each helper
# once: every copy is compiled into each per-ray kernel).
_ESTIMATE = 0  # the nearest st sample of each uv neighbour at the focal point
_FULL = 1      # the full filter's samples there
_CORRECT = 2   # the corrected taps through the estimated point
_THROUGH = 3   # the filter's samples around the crossings, all kept


@numba.njit(cache=True)
def ray_neighbours(rc, c, o, q, nu, nv, ns, nt, uv_bil, st_bil, idx, w, stc, reach):
    """One ray's neighbours under reconstruction ``rc`` (module docstring):
    fills ``idx``/``w`` (length >= :data:`MAX_TAPS`) and ``stc`` ((4, 2), the st
    coordinates read per uv neighbour); returns M.

    ``reach``: the depth reconstruction gives a ray with no surface within
    the search's reach (no nearest sample of its uv neighbours has one
    within one st sample, ``rc.near``) no neighbours (M = 0) rather than
    its filter's samples, all empty: a caller that draws such a ray as
    background (A0's mask, relighting) need not read them."""
    x = y = z = 0.0  # the point the lines from the uv samples go through
    qn = 0.0
    if rc.mode != 0:
        pk = rc.planes[0]
        qn = q[0] * pk[3] + q[1] * pk[4] + q[2] * pk[5]
        x, y, z = _point_at_depth(rc, o, q, qn, rc.z_focal)
    fx, fy, fz = x, y, z
    zf = rc.z_focal  # the point's distance from the uv plane
    # The estimate reads the nearest st sample of each uv neighbour only (a
    # quarter of the full filter's reads); the correction reads the full
    # filter once.
    stage = _ESTIMATE if rc.mode == 2 else _THROUGH
    cross = True
    near = True
    # The nearest samples decide an edge's pixel half-way between st
    # samples: an occlusion edge would be drawn as a staircase of st
    # footprints.  Where the correction meets one (a tap on another surface),
    # the full filter's samples at the focal point choose the surface, which
    # puts the decision where the two surfaces' weights cross: a line.  (Not
    # beside a silhouette, with empty taps only: the full filter would
    # choose the same surface.)
    redo = st_bil
    zp = math.nan
    tol = 0.0
    while True:
        if cross:
            _crossings(rc, c, x, y, z, zf, nu, nv, uv_bil, stc)
        if stage == _CORRECT:
            M, kept, edge = _corrected_taps(rc, c, stc, zp, tol, nu, nv, ns, nt, uv_bil,
                                            st_bil, idx, w)
            if edge and redo:
                redo = False
                stage = _FULL
                x, y, z = fx, fy, fz
                zf = rc.z_focal
                continue
            if kept > 0.0:
                for j in range(M):
                    w[j] /= kept
                return M
            # Every corrected neighbour disagrees (the estimate was on the
            # wrong surface, behind a silhouette or in front of an edge):
            # keep them all.
            stage = _THROUGH
            cross = False
            continue
        # The estimate leaves out the neighbours whose lines leave st, but
        # when all do it reads the border samples (a guess the correction
        # checks); the taps kept never do.
        M, lost = _taps(c, stc, nu, nv, ns, nt, uv_bil, st_bil and stage != _ESTIMATE,
                        _CLAMP if rc.mode != 2 else (_DROP if stage == _THROUGH else _GUESS),
                        idx, w)
        if stage == _THROUGH or not near:
            # (not near: background, no surface within the filter's reach)
            return _renormalized(w, M, lost)
        zm = _depth_mode(rc, idx, w, M)
        if stage == _ESTIMATE and math.isnan(zm):
            near = False
            for j in range(M):
                near = near or rc.near[idx[j]]
            if reach and not near:
                return 0
            # Beside a silhouette no nearest sample is on the surface: the
            # full filter's samples decide.
            stage = _FULL
            cross = False
            redo = False
            continue
        # A redone pixel that the full filter puts on the same surface keeps
        # its estimate (its taps are computed again: the full filter's
        # overwrote them).
        if math.isnan(zp) or abs(zm - zp) > tol:
            zp = zm
        if math.isnan(zp):
            return _renormalized(w, M, lost)
        tol = _reject_tolerance(rc, zp)
        x, y, z = _point_at_depth(rc, o, q, qn, zp)
        zf = zp
        stage = _CORRECT
        cross = True


@numba.njit(cache=True, inline="always")
def _keys_axis(f, lo, hi):
    """Keys 1981's cubic convolution weights (a = -1/2, Catmull-Rom) of
    samples -1, 0, 1, 2 at fraction ``f`` of the way from 0 to 1.  Without
    sample -1 (``lo`` false) or 2 (``hi``), Keys's boundary condition puts
    the quadratic through the other three in its place
    (``f(-1) = 3 f(0) - 3 f(1) + f(2)``), so the weights still reproduce
    quadratics; without both, linear interpolation.  They sum to 1."""
    if not (lo or hi):
        return 0.0, 1.0 - f, f, 0.0
    f2 = f * f
    f3 = f2 * f
    wm = 0.5 * (-f3 + 2.0 * f2 - f)
    w0 = 0.5 * (3.0 * f3 - 5.0 * f2 + 2.0)
    w1 = 0.5 * (-3.0 * f3 + 4.0 * f2 + f)
    w2 = 0.5 * (f3 - f2)
    if not lo:
        return 0.0, w0 + 3.0 * wm, w1 - 3.0 * wm, w2 + wm
    if not hi:
        return wm + w2, w0 - 3.0 * w2, w1 + 3.0 * w2, 0.0
    return wm, w0, w1, w2


@numba.njit(cache=True, inline="always")
def _sees(rc, base, nt, ns, s, t, zp, tol):
    """Whether st sample ``(s, t)`` of the uv view starting at ``base`` is
    in the field and on the estimated surface (an empty one is not)."""
    if not (0 <= s < ns and 0 <= t < nt):
        return False
    return abs(rc.z[(base + s) * nt + t] - zp) <= tol  # false for NaN (empty)


@numba.njit(cache=True, inline="always")
def _cubic_taps(rc, base, s0, fs, t0, ft, ns, nt, wuv, zp, tol, idx, w, j):
    """One uv neighbour's Keys taps around the bilinear cell ``(s0, t0)``
    (all four of which see the surface), from ``j``: an outer row or column
    of the 4x4 stencil is used only if its samples beside the cell see the
    estimated surface too, else Keys's boundary condition replaces it (a
    tap that is empty or on another strand would pull the background or
    that strand into the colour through the kernel's negative lobes; a
    corner whose row and column are both used must see it as well).
    Returns the next ``j``."""
    lo_s = _sees(rc, base, nt, ns, s0 - 1, t0, zp, tol) and _sees(rc, base, nt, ns, s0 - 1,
                                                                  t0 + 1, zp, tol)
    hi_s = _sees(rc, base, nt, ns, s0 + 2, t0, zp, tol) and _sees(rc, base, nt, ns, s0 + 2,
                                                                  t0 + 1, zp, tol)
    lo_t = _sees(rc, base, nt, ns, s0, t0 - 1, zp, tol) and _sees(rc, base, nt, ns, s0 + 1,
                                                                  t0 - 1, zp, tol)
    hi_t = _sees(rc, base, nt, ns, s0, t0 + 2, zp, tol) and _sees(rc, base, nt, ns, s0 + 1,
                                                                  t0 + 2, zp, tol)
    # A corner that does not see the surface drops its t row.
    if lo_t and lo_s and not _sees(rc, base, nt, ns, s0 - 1, t0 - 1, zp, tol):
        lo_t = False
    if lo_t and hi_s and not _sees(rc, base, nt, ns, s0 + 2, t0 - 1, zp, tol):
        lo_t = False
    if hi_t and lo_s and not _sees(rc, base, nt, ns, s0 - 1, t0 + 2, zp, tol):
        hi_t = False
    if hi_t and hi_s and not _sees(rc, base, nt, ns, s0 + 2, t0 + 2, zp, tol):
        hi_t = False
    ws = _keys_axis(fs, lo_s, hi_s)
    wt = _keys_axis(ft, lo_t, hi_t)
    for p in range(4):
        wp = wuv * ws[p]
        if wp == 0.0:
            continue
        r = (base + s0 - 1 + p) * nt + t0 - 1
        for k in range(4):
            if wt[k] != 0.0:
                idx[j] = r + k
                w[j] = wp * wt[k]
                j += 1
    return j


@numba.njit(cache=True, inline="always")
def _corrected_taps(rc, c, stc, zp, tol, nu, nv, ns, nt, uv_bil, st_bil, idx, w):
    """The depth reconstruction's taps at the corrected st coordinates
    ``stc``: per uv neighbour, Keys's cubic taps (:func:`_cubic_taps`) where
    the four bilinear ones all see the estimated surface, else the bilinear
    ones with those on another surface rejected (weight 0; an empty one is
    kept, the coverage needs it); a neighbour whose ``stc`` is outside the st
    rectangle has no tap (:func:`_on_st`).  Returns (M, kept weight)
    unnormalized and whether a tap of positive weight was rejected (an
    occlusion edge)."""
    u0, u1, fu = bilinear_axis(c[0], nu, uv_bil)
    v0, v1, fv = bilinear_axis(c[1], nv, uv_bil)
    j = 0
    kept = 0.0
    edge = False
    for a in range(4 if uv_bil else 1):
        iu, iv, wuv = bilinear_corner(a, u0, u1, fu, v0, v1, fv, uv_bil)
        if not _on_st(stc, a, ns, nt):
            continue
        base = (iu * nv + iv) * ns
        s0, s1, fs = bilinear_axis(stc[a, 0], ns, st_bil)
        t0, t1, ft = bilinear_axis(stc[a, 1], nt, st_bil)
        if (rc.cubic and st_bil and wuv > 0.0 and s1 == s0 + 1 and t1 == t0 + 1
                and _sees(rc, base, nt, ns, s0, t0, zp, tol)
                and _sees(rc, base, nt, ns, s0, t1, zp, tol)
                and _sees(rc, base, nt, ns, s1, t0, zp, tol)
                and _sees(rc, base, nt, ns, s1, t1, zp, tol)):
            j = _cubic_taps(rc, base, s0, fs, t0, ft, ns, nt, wuv, zp, tol, idx, w, j)
            kept += wuv
            continue
        for b in range(4 if st_bil else 1):
            is_, it, wst = bilinear_corner(b, s0, s1, fs, t0, t1, ft, st_bil)
            r = (base + is_) * nt + it
            idx[j] = r
            wj = wuv * wst
            # (An empty sample, NaN, is never rejected: the coverage needs it.)
            if abs(rc.z[r] - zp) > tol:
                edge = edge or wj > 0.0
                wj = 0.0
            w[j] = wj
            kept += wj
            j += 1
    return j, kept, edge


@numba.njit(cache=True, inline="always")
def _reject_tolerance(rc, z):
    return rc.reject * rc.st_step * max(abs(z) / rc.slab, 1.0)


@numba.njit(cache=True, inline="always")
def _depth_mode(rc, idx, w, M):
    """The depth most of the neighbours' weight agrees with: each non-empty
    neighbour's depth is a candidate, supported by the weights of the
    neighbours within the rejection tolerance of it; the best supported
    (the nearest on a tie) gives the weighted mean of its supporters.  A mean
    over all neighbours would put an edge's pixels between the two surfaces,
    where neither is.  NaN when every neighbour is empty."""
    # Most pixels see one surface: when the non-empty depths span well under
    # the smallest tolerance, every candidate is supported by all of them,
    # and the answer is their weighted mean, summed in the same order (same
    # bits) without the M^2 comparisons.  (Half the tolerance: no rounding
    # of a difference near it can decide otherwise.)
    lo = math.inf
    hi = -math.inf
    sup = 0.0
    acc = 0.0
    for k in range(M):
        zk = rc.z[idx[k]]
        if w[k] > 0.0 and not math.isnan(zk):
            lo = min(lo, zk)
            hi = max(hi, zk)
            sup += w[k]
            acc += w[k] * zk
    if sup == 0.0:
        return math.nan
    if hi - lo <= 0.5 * rc.reject * rc.st_step:
        return acc / sup
    best = -1.0
    zbest = math.nan
    for j in range(M):
        zj = rc.z[idx[j]]
        if not (w[j] > 0.0) or math.isnan(zj):
            continue
        tol = _reject_tolerance(rc, zj)
        sup = 0.0
        acc = 0.0
        for k in range(M):
            zk = rc.z[idx[k]]
            if w[k] > 0.0 and abs(zk - zj) <= tol:  # false for NaN (empty)
                sup += w[k]
                acc += w[k] * zk
        if sup > best * (1.0 + 1e-12) or (sup >= best * (1.0 - 1e-12)
                                            and abs(acc / sup) < abs(zbest)):
            best = sup
            zbest = acc / sup
    return zbest


_DUMMY_Z = np.zeros(1, np.float32)
_DUMMY_NEAR = np.zeros(1, np.bool_)

#: The thesis's reconstruction, for resampling without a light field.
THESIS = Recon(0, np.zeros((2, 17)), np.zeros((3, 3)), 0.0, DEPTH_REJECT, 1.0, 1.0, _DUMMY_Z,
               _DUMMY_NEAR, np.full((2, 2), np.nan), False, np.zeros(2))


def reconstruction(lf: LightField, name: str = "thesis", focal_depth: float | None = None,
                   st_kernel: str = "bilinear") -> Recon:
    """The :class:`Recon` of reconstruction ``name`` for ``lf``.

    ``focal_depth`` is the focal plane's distance from uv, positive toward st
    (:mod:`vizlf.lightfield.sampling`'s convention); by default Chai et al.'s
    ``z_opt`` of the depths the field stores.  ``st_kernel``: ``cubic`` reads
    the depth reconstruction's st samples with Keys's cubic taps (module
    docstring); the other reconstructions' taps are bilinear either way.

    Raises
    ------
    VizlfError
        An unknown name or st kernel; ``focal`` without ``focal_depth`` on a field with no
        depth channel; ``depth`` without a depth channel; a non-finite focal
        depth.
    """
    from vizlf.lightfield.sampling import _toward_st, slab_distance

    check_choice("reconstruction", name, RECONSTRUCTIONS)
    check_choice("st_kernel", st_kernel, ST_KERNELS)
    tp = lf.twoplane
    frame = uv_sample_frame(tp)
    mode = RECONSTRUCTIONS.index(name)
    z_f = 0.0
    if mode:
        if name == "depth":
            lf.require("depth", method="reconstruction 'depth'")
        if focal_depth is None:
            if not lf.has("depth"):
                raise VizlfError("reconstruction 'focal': needs a focal depth or a light "
                                 "field with a depth channel")
            focal_depth = optimal_focal_depth(*field_depth_range(lf))
        if not math.isfinite(float(focal_depth)):
            raise VizlfError(f"focal_depth: expected a finite number, got {focal_depth!r}")
        z_f = float(focal_depth) * _toward_st(tp)
    depth = name == "depth"
    planes = pack_twoplane(tp)
    z, near = _depth_arrays(lf) if depth else (_DUMMY_Z, _DUMMY_NEAR)
    uv_st = _uv_steps_at_st(planes, frame)
    return Recon(mode, planes, frame, z_f, DEPTH_REJECT,
                 float(max(tp.st.sample_size)), max(slab_distance(tp), 1e-300), z, near,
                 uv_st, depth and st_kernel == "cubic",
                 lf._cached("depth_st_reach", lambda: _st_reach(planes, uv_st, z)) if depth
                 else np.zeros(2))


def _st_reach(planes, uv_st, z) -> np.ndarray:
    """:class:`Recon`'s ``st_reach`` (st samples along s, t): a ray whose st
    crossing is farther outside the st rectangle has no uv neighbour whose
    line through a point at a stored depth (the points the kept taps are
    read through, :func:`ray_neighbours`) meets st inside it.  With
    parallel planes the line from a uv neighbour at most one sample step
    away (``du``, ``dv``) through a point at distance ``z`` from uv meets
    st at the ray's own ``(s, t)`` moved by ``(1 - D / z) (du uv_st[0] +
    dv uv_st[1])`` (:func:`_crossings`), so the reach is ``max |1 - D / z|``
    over the stored depths times the steps' sizes; capped at the
    rectangle's own size (depths on both sides of the uv plane have no
    bound), and 0 for planes that are not parallel or a field with no
    surface (a ray outside the rectangle is not searched)."""
    stored = z[np.isfinite(z)]
    if np.isnan(uv_st).any() or not stored.size:
        return np.zeros(2)
    depths = np.array([stored.min(), stored.max()], np.float64)
    d = float(st_distance(planes))
    size = planes[1, 15:17]
    if not (np.all(depths > 0.0) or np.all(depths < 0.0)):
        return size.copy()
    k = float(np.max(np.abs(1.0 - d / depths)))
    # (A relative margin: the bound is exact, its rounding is not.)
    reach = k * np.abs(uv_st).sum(axis=0) * (1.0 + 1e-9) + 1e-9
    return np.minimum(reach, size)


def _uv_steps_at_st(planes, frame) -> np.ndarray:
    """:class:`Recon`'s ``uv_st``: the st coordinates of one uv sample step
    (rows: steps along a, b; columns: s, t); NaN unless both steps lie in
    the st plane's direction (parallel planes)."""
    n = planes[1, 3:6]
    steps = frame[1:3]
    if np.any(np.abs(steps @ n) > 1e-12 * np.linalg.norm(steps, axis=1)):
        return np.full((2, 2), np.nan)
    return steps @ np.stack([planes[1, 9:12], planes[1, 12:15]], axis=1)


def _depth_arrays(lf: LightField):
    """What the depth reconstruction reads per sample: the distance to the
    uv plane as float32, NaN for an empty sample (one read, not two), and
    whether the sample or one of its 3x3 st neighbours (same uv) is on a
    surface (a ray whose nearest samples all have no such neighbour has
    only empty samples in its filter: background, nothing to estimate)."""
    def make():
        z = lf.plane_distance().astype(np.float32)
        empty = lf.empty()
        z[empty] = np.nan
        full = ~empty.reshape(lf.shape)
        pad = np.pad(full, ((0, 0), (0, 0), (1, 1), (1, 1)))
        ns, nt = lf.shape[2:]
        near = np.zeros_like(full)
        for a in range(3):
            for b in range(3):
                near |= pad[:, :, a:a + ns, b:b + nt]
        return z, near.reshape(-1)
    return lf._cached("depth_reconstruction", make)


#: Pixels per parallel chunk of the fused kernels (each chunk owns one row
#: of scratch neighbours, so no per-pixel allocation).
CHUNK = 64


@numba.njit(parallel=True, cache=True)
def _neighbours_kernel(rc, coords, origin, dirs, nu, nv, ns, nt, uv_bil, st_bil, idx, w, stc):
    n = coords.shape[0]
    for i in numba.prange(n):
        # Borrowed (kernels.borrow): the per-ray call and the row views cost
        # no atomic reference counting.  (Inside the loop: numba's parfor
        # lowering cannot pass a borrowed named tuple made outside it.)
        rcb, cb, ob, db, ib, wb, sb = borrow((rc, coords, origin, dirs, idx, w, stc))
        M = ray_neighbours(rcb, cb[i], ob, db[i], nu, nv, ns, nt, uv_bil, st_bil, ib[i], wb[i],
                           sb[i], False)
        # Fewer taps than the columns (bilinear uv neighbours of the cubic
        # depth reconstruction): weight 0 on a real sample.
        for j in range(M, idx.shape[1]):
            idx[i, j] = idx[i, 0]
            w[i, j] = 0.0


@numba.njit(parallel=True, cache=True)
def _resample_kernel(rc, coords, origin, dirs, nu, nv, ns, nt, uv_bil, st_bil, values, out):
    n = coords.shape[0]
    C = values.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    sidx = np.empty((n_chunks, MAX_TAPS), np.int64)
    sw = np.empty((n_chunks, MAX_TAPS))
    sst = np.empty((n_chunks, 4, 2))
    for ch in numba.prange(n_chunks):
        # Borrowed as in _neighbours_kernel; the scratch's owners outlive
        # the loop.
        rcb, cb, ob, db = borrow((rc, coords, origin, dirs))
        idx = borrow(sidx[ch])
        w = borrow(sw[ch])
        stc = borrow(sst[ch])
        for i in range(ch * CHUNK, min(n, (ch + 1) * CHUNK)):
            M = ray_neighbours(rcb, cb[i], ob, db[i], nu, nv, ns, nt, uv_bil, st_bil, idx, w,
                               stc, False)
            for c in range(C):
                out[i, c] = 0.0
            for j in range(M):
                if w[j] != 0.0:
                    for c in range(C):
                        out[i, c] += w[j] * values[idx[j], c]


def _check_coords(coords) -> np.ndarray:
    """(n, 4) C-contiguous float64; any finite coordinate is clamped to the
    field by the kernels, a non-finite one has no sample."""
    c = np.ascontiguousarray(coords, dtype=np.float64).reshape(-1, 4)
    if not np.isfinite(c).all():
        raise VizlfError("coords: contains NaN or inf")
    return c


def _rays(coords, recon, origin, directions):
    """Checked coordinates, the reconstruction, and the rays it needs."""
    coords = _check_coords(coords)
    recon = THESIS if recon is None else recon
    if recon.mode and (origin is None or directions is None):
        raise VizlfError("origin, directions: the focal and depth reconstructions need the "
                         "rays, not only their coordinates")
    o = np.zeros(3) if origin is None else np.ascontiguousarray(origin, float).reshape(3)
    d = (np.zeros((len(coords), 3)) if directions is None else
         np.ascontiguousarray(directions, float).reshape(len(coords), 3))
    return coords, recon, o, d


def resample(values: np.ndarray, coords: np.ndarray, shape, filter: str, recon=None,
             origin=None, directions=None) -> np.ndarray:
    """Resample per-sample rows at continuous coordinates in one pass
    (same result as :func:`blend` of :func:`neighbours`, without the
    ``(n, M)`` index and weight arrays).

    Parameters
    ----------
    values : (N, C) float array, one row per sample (C order of ``shape``).
    coords : (n, 4) continuous coordinates.
    recon : :class:`Recon` (default the thesis's), with the rays' common
        ``origin`` (3,) and unit ``directions`` (n, 3) for the others.

    Returns
    -------
    (n, C) float64.
    """
    uv_bil, st_bil = filter_axes(filter)
    coords, recon, o, d = _rays(coords, recon, origin, directions)
    _check_rows(values, shape)
    out = np.empty((len(coords), values.shape[1]))
    if len(coords):
        _resample_kernel(recon, coords, o, d, *[int(x) for x in shape], uv_bil, st_bil,
                         values, out)
    return out


def neighbours(coords: np.ndarray, shape, filter: str, recon=None, origin=None,
               directions=None, *, with_st: bool = False):
    """Samples and weights of a resampling filter.

    Bilinear axes interpolate between the two sample centres around the
    coordinate (clamped at the border); ``none`` takes the sample containing
    it.  Neighbours are ordered uv-major: ``j = a * M_st + b`` with ``a`` and
    ``b`` in ``(0,0), (0,1), (1,0), (1,1)`` order.

    Parameters
    ----------
    coords : (n, 4) float array of continuous ``(u, v, s, t)``; any finite
        value (outside the field: the border samples).
    shape : ``(nu, nv, ns, nt)``.
    filter : ``none``, ``uv``, ``st`` or ``uvst``.

    recon, origin, directions : as for :func:`resample`.
    with_st : also return the st coordinates read per uv neighbour.

    Returns
    -------
    idx : (n, M) int64 flat sample indices (C order of ``shape``), M = 1, 4, 16.
    w : (n, M) float64 weights summing to 1 (a depth-corrected neighbour
        rejected as occluded has weight 0).
    stc : (n, 4, 2) with ``with_st``: per uv neighbour ``a`` (neighbours
        ``a * M_st .. (a + 1) * M_st - 1``), the st coordinates interpolated.

    Raises
    ------
    VizlfError
        NaN or inf coordinates.
    """
    uv_bil, st_bil = filter_axes(filter)
    c, recon, o, d = _rays(coords, recon, origin, directions)
    M = (4 if uv_bil else 1) * ((16 if recon.cubic else 4) if st_bil else 1)
    idx = np.empty((len(c), M), np.int64)
    w = np.empty((len(c), M), np.float64)
    stc = np.empty((len(c), 4, 2))
    if len(c):
        _neighbours_kernel(recon, c, o, d, *[int(x) for x in shape], uv_bil, st_bil, idx, w,
                           stc)
    return (idx, w, stc) if with_st else (idx, w)


@numba.njit(parallel=True, cache=True)
def _blend_kernel(values, idx, w, out):
    n, M = idx.shape
    C = values.shape[1]
    for i in numba.prange(n):
        for c in range(C):
            out[i, c] = 0.0
        for j in range(M):
            wj = w[i, j]
            if wj != 0.0:
                r = idx[i, j]
                for c in range(C):
                    out[i, c] += wj * values[r, c]


def blend(values: np.ndarray, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted sum of sample rows: ``out[i] = sum_j w[i, j] values[idx[i, j]]``.

    Parameters
    ----------
    values : (N, C) float array.
    idx, w : (n, M) from :func:`neighbours` (weights may be re-normalized).

    Returns
    -------
    (n, C) float64.

    Raises
    ------
    VizlfError
        ``idx`` and ``w`` of different shapes, or an index outside ``values``
        (the compiled kernel does not check its reads).
    """
    values = np.asarray(values)
    idx = np.asarray(idx)
    w = np.asarray(w)
    if idx.ndim != 2 or w.shape != idx.shape:
        raise VizlfError(f"idx, w: expected two (n, M) arrays of the same shape, got "
                         f"{idx.shape} and {w.shape}")
    out = np.empty((len(idx), values.shape[1]))
    if idx.size:
        lo, hi = int(idx.min()), int(idx.max())
        if lo < 0 or hi >= len(values):
            raise VizlfError(f"idx: sample indices must be in [0, {len(values)}), got "
                             f"{hi if hi >= len(values) else lo}")
        _blend_kernel(values, idx, w, out)
    return out


def _check_rows(values: np.ndarray, shape) -> None:
    """The compiled resampling kernels index ``values`` by ``shape``."""
    n = int(np.prod([int(x) for x in shape], dtype=np.int64))
    if values.ndim != 2 or len(values) != n:
        raise VizlfError(f"values: expected {n} rows (one per sample of {tuple(shape)}), "
                         f"got shape {values.shape}")


@dataclass(eq=False)
class View:
    """The resampling rays of one camera (computed once, shared by channels).

    Attributes
    ----------
    shape : ``(rows, cols)``.
    inside : (rows * cols,) bool, the ray crosses both rectangles (the
        projected overlap).
    sel : flat pixel indices of the rays: the inside ones, and for the
        depth reconstruction those that cross st within its reach outside
        the rectangle (:class:`Recon`'s ``st_reach``), whose surface point
        the corrected lines of some uv neighbours may still find.
    coords : (m, 4) their continuous coordinates.
    origin, direction : (m, 3) camera position and unit directions.
    """

    shape: tuple[int, int]
    inside: np.ndarray
    sel: np.ndarray
    coords: np.ndarray
    origin: np.ndarray
    direction: np.ndarray
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    _nb: dict = field(default_factory=dict)

    def neighbours(self, shape, filter: str, recon=None, *, with_st: bool = False):
        recon = THESIS if recon is None else recon
        key = (filter, recon.mode, recon.z_focal, id(recon.z))
        if key not in self._nb:
            self._nb[key] = neighbours(self.coords, shape, filter, recon,
                                       self.origin[0] if len(self.origin) else None,
                                       self.direction, with_st=True)
        idx, w, stc = self._nb[key]
        return (idx, w, stc) if with_st else (idx, w)


@numba.njit(cache=True, inline="always")
def _pixel_ray(i, j, W, H, pos, fwd, right, up, hx, hy, planes, reach):
    """Camera.pixel_rays + TwoPlane.ray_coords of pixel (i, j), scalar:
    ``(reaches, inside, u, v, s, t, unit direction)``
    (:func:`~vizlf.geometry.kernels.ray_coords_reach`, ``reach`` a Recon's
    ``st_reach``)."""
    dx, dy, dz = pixel_direction(i, j, W, H, hx, hy, fwd, right, up)
    nd = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx /= nd
    dy /= nd
    dz /= nd
    ok, inside, u, v, s, t = ray_coords_reach(planes, pos[0], pos[1], pos[2], dx, dy, dz, 1.0,
                                              reach[0], reach[1])
    return ok, inside, u, v, s, t, dx, dy, dz


@numba.njit(parallel=True, cache=True)
def _camera_count_kernel(W, H, pos, fwd, right, up, hx, hy, planes, reach, valid, inside,
                         counts):
    for i in numba.prange(H):
        cnt = 0
        for j in range(W):
            ok, ins = _pixel_ray(i, j, W, H, pos, fwd, right, up, hx, hy, planes, reach)[:2]
            valid[i * W + j] = ok
            inside[i * W + j] = ins
            cnt += ok
        counts[i] = cnt


@numba.njit(parallel=True, cache=True)
def _camera_coords_kernel(W, H, pos, fwd, right, up, hx, hy, planes, reach, valid, start,
                          coords, dirs):
    for i in numba.prange(H):
        k = start[i]
        for j in range(W):
            if not valid[i * W + j]:
                continue
            _ok, _in, a0, b0, a1, b1, dx, dy, dz = _pixel_ray(i, j, W, H, pos, fwd, right, up,
                                                               hx, hy, planes, reach)
            coords[k, 0] = a0
            coords[k, 1] = b0
            coords[k, 2] = a1
            coords[k, 3] = b1
            dirs[k, 0] = dx
            dirs[k, 1] = dy
            dirs[k, 2] = dz
            k += 1


@numba.njit(cache=True, inline="always")
def covered_pixel(r, g, b, alpha, covered, C, bg):
    """A0's pixel from its blended columns (:func:`render_samples`):
    ``(r, g, b, in the mask)``.  With 5 columns an object pixel (coverage at
    least 1/2, some covered weight) is the mean over its covered neighbours
    and any other pixel is background; with 4 the blend as is; with 3 the
    blend and no mask."""
    if C == 5:
        if alpha >= 0.5 and covered > 0.0:
            return r / covered, g / covered, b / covered, True
        return bg[0], bg[1], bg[2], False
    return r, g, b, C == 4 and alpha >= 0.5


#: :func:`ray_neighbours` inlined into A0's serial row loop: a call per
#: pixel, which passes the Recon tuple by value, took a third of the search's
#: time; with its helpers inlined too, half (knot A0, 512x512, one thread:
#: thesis 48 -> 21 ms, depth 82 -> 43 ms).  The fused relight kernel
#: inlines it too (knot A1.2 depth, 4 lights, one thread: 118 -> 87 ms; the
#: thesis's unchanged), since its stages became one loop: before, its
#: copies of the helpers made numba's parfor passes run for over 20
#: minutes there.
_ray_neighbours_inlined = numba.njit(inline="always")(ray_neighbours.py_func)


@numba.njit(cache=True)
def _image_row(i, W, H, pos, fwd, right, up, hx, hy, planes, nu, nv, ns, nt, uv_bil,
               st_bil, rc, values, bg, image, mask, inside, idx, w, stc, q):
    # A0 in one pass per pixel: ray, coordinates, neighbours, weighted sum,
    # the pixel's colour and mask (covered_pixel); nothing else is stored.
    # Columns are summed one by one in the neighbours' order, as resample
    # does, so a View gives the same image.
    # Borrowed (kernels.borrow; the caller owns them): not borrowed, the
    # arrays the search reads through the Recon tuple cost an atomic incref
    # and decref per access (knot A0 depth, 512x512, one thread: 83 -> 58
    # ms; the thesis's 43 -> 30 ms).
    rc, values, bg, image, mask, inside, planes, pos, fwd, right, up = borrow(
        (rc, values, bg, image, mask, inside, planes, pos, fwd, right, up))
    idx, w, stc, q = borrow((idx, w, stc, q))
    C = values.shape[1]
    early = rc.mode == 2 and C == 5
    for j in range(W):
        ok, inside[i, j], a0, b0, a1, b1, q[0], q[1], q[2] = _pixel_ray(
            i, j, W, H, pos, fwd, right, up, hx, hy, planes, rc.st_reach)
        if not ok:
            for e in range(3):
                image[i, j, e] = bg[e]
            mask[i, j] = False
            continue
        # A ray with no surface in reach gets no neighbours: no covered
        # weight, background.
        M = _ray_neighbours_inlined(rc, (a0, b0, a1, b1), pos, q, nu, nv, ns, nt, uv_bil,
                                    st_bil, idx, w, stc, early)
        r = 0.0
        g = 0.0
        b = 0.0
        alpha = 0.0
        covered = 0.0
        for k in range(M):
            wk = w[k]
            if wk != 0.0:
                n = idx[k]
                r += wk * values[n, 0]
                g += wk * values[n, 1]
                b += wk * values[n, 2]
                if C > 3:
                    alpha += wk * values[n, 3]
                if C > 4:
                    covered += wk * values[n, 4]
        image[i, j, 0], image[i, j, 1], image[i, j, 2], mask[i, j] = covered_pixel(
            r, g, b, alpha, covered, C, bg)


@numba.njit(parallel=True, cache=True)
def _image_kernel(W, H, pos, fwd, right, up, hx, hy, planes, nu, nv, ns, nt, uv_bil,
                  st_bil, rc, values, bg, image, mask, inside):
    s_idx = np.empty((H, MAX_TAPS), np.int64)
    s_w = np.empty((H, MAX_TAPS))
    s_stc = np.empty((H, 4, 2))
    s_q = np.empty((H, 3))
    for i in numba.prange(H):
        _image_row(i, W, H, pos, fwd, right, up, hx, hy, planes, nu, nv, ns, nt, uv_bil,
                   st_bil, rc, values, bg, image, mask, inside, s_idx[i], s_w[i], s_stc[i],
                   s_q[i])


def _camera_planes(twoplane: TwoPlane, camera):
    W, H = camera.size
    hx, hy = camera.half_extent()
    return (W, H, camera.position, camera.forward, camera.right, camera.up, hx, hy,
            pack_twoplane(twoplane))


def render_samples(twoplane: TwoPlane, camera, values: np.ndarray, filter: str, background,
                   recon=None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """A0's image of ``camera`` in one compiled pass per pixel (the same
    rays as :func:`view_of`, the same weights and sums as :func:`resample`).

    Parameters
    ----------
    values : (N, C) float array, one row per sample: C = 3 radiance; 4
        radiance and coverage (the mask: coverage at least 1/2); 5 radiance
        times the covered weight, coverage, covered weight (1 for a sample
        on a surface, 0 for an empty one): an object pixel is the mean over
        its covered neighbours, any other pixel background
        (:func:`covered_pixel`).
    background : (3,) colour of the pixels without a ray (outside the
        projected overlap and the reconstruction's reach) and, C = 5,
        outside the mask.
    recon : :class:`Recon` (default the thesis's).

    Returns
    -------
    image : (rows, cols, 3) float64.
    mask : (rows, cols) bool, or None for C = 3.
    inside : (rows, cols) bool, the projected overlap.
    """
    uv_bil, st_bil = filter_axes(filter)
    _check_rows(values, twoplane.shape)
    C = values.shape[1]
    if C not in (3, 4, 5):
        raise VizlfError(f"values: expected 3, 4 or 5 columns, got {C}")
    W, H = camera.size
    image = np.empty((H, W, 3))
    mask = np.empty((H, W), np.bool_)
    inside = np.empty((H, W), np.bool_)
    bg = np.asarray(background, np.float64).reshape(3)
    # Object pixels cost more than background ones: rows are handed out a
    # few at a time, not split in one block per thread.
    with numba.parallel_chunksize(4):
        _image_kernel(*_camera_planes(twoplane, camera), *twoplane.shape, uv_bil, st_bil,
                      THESIS if recon is None else recon, values, bg, image, mask, inside)
    return image, (mask if C > 3 else None), inside


def view_of(twoplane: TwoPlane, camera, recon=None) -> View:
    """Resampling rays of ``camera`` inside the projected overlap of the
    two rectangles, and those within the reach of reconstruction ``recon``
    (a :class:`Recon`, default the thesis's: none) outside st.

    The same rays and coordinates as :meth:`TwoPlane.ray_coords` on
    ``Camera.rays(1)`` (a test checks it), computed in one compiled pass:
    the numpy version costs more than a whole A0 frame at 512x512.  Rays,
    not lines: a camera looking away from the field sees nothing.
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    W, H = camera.size
    # Two passes (count, then write compacted) instead of full-image arrays
    # and a gather: only the rays inside the overlap are ever stored.
    cam = _camera_planes(twoplane, camera)
    reach = (THESIS if recon is None else recon).st_reach
    valid = np.empty(W * H, np.bool_)
    inside = np.empty(W * H, np.bool_)
    counts = np.empty(H, np.int64)
    _camera_count_kernel(*cam, reach, valid, inside, counts)
    start = np.zeros(H, np.int64)
    np.cumsum(counts[:-1], out=start[1:])
    m = int(counts.sum())
    coords = np.empty((m, 4))
    dirs = np.empty((m, 3))
    _camera_coords_kernel(*cam, reach, valid, start, coords, dirs)
    sel = np.flatnonzero(valid)
    return View((H, W), inside, sel, coords, np.broadcast_to(camera.position, (m, 3)), dirs,
                time.perf_counter() - t0, time.process_time() - c0)


def scatter(view: View, values: np.ndarray, fill) -> np.ndarray:
    """Image ``(rows, cols, C)`` with ``values`` at the view's rays' pixels
    (``sel``) and ``fill`` elsewhere."""
    values = np.asarray(values)
    C = values.shape[1] if values.ndim == 2 else 1
    img = np.empty((view.shape[0] * view.shape[1], C), dtype=values.dtype
                   if values.dtype != np.bool_ else np.bool_)
    img[:] = np.asarray(fill, dtype=img.dtype).reshape(-1)[:C] if np.ndim(fill) else fill
    img[view.sel] = values.reshape(len(view.sel), C)
    return img.reshape(view.shape + ((C,) if values.ndim == 2 else ()))


def resample_channel(lf: LightField, view: View, channel: str, filter: str = "none",
                     recon=None) -> tuple[np.ndarray, np.ndarray]:
    """Resample a stored channel along the view's rays, with the neighbours
    of reconstruction ``recon`` (a :class:`Recon`, default the thesis's).

    ``radiance``/``kd`` are interpolated in linear RGB; ``depth`` and
    ``normal`` only over non-empty neighbours (weights renormalized) and
    a pixel is valid where the interpolated coverage is at least 1/2;
    ``coverage``, ``silhouette`` (the stored signed distance, in st samples)
    and ``object`` (nearest of the filter's neighbours by
    weight) as is.

    Returns
    -------
    values : (m, C) float64 at the view's rays.
    valid : (m,) bool.
    """
    ones = np.ones(len(view.sel), bool)
    # An empty view has no origin row; its rays are none, so any will do.
    origin = view.origin[0] if len(view.origin) else np.zeros(3)
    if channel in ("radiance", "kd"):
        return resample(lf.colour_linear(channel), view.coords, lf.shape, filter, recon,
                        origin, view.direction), ones
    if channel in ("coverage", "silhouette"):
        lf.require(channel)
        rows = (lf.alpha() if channel == "coverage"
                else lf.channels["silhouette"].reshape(-1).astype(np.float32))
        return resample(rows[:, None], view.coords, lf.shape, filter, recon, origin,
                        view.direction), ones
    idx, w = view.neighbours(lf.shape, filter, recon)
    empty = lf.empty()
    occ = blend(coverage_for(lf, recon)[:, None], idx, w)[:, 0]
    wn = np.where(empty[idx], 0.0, w)
    s = wn.sum(axis=1, keepdims=True)
    valid = (occ >= 0.5) & (s[:, 0] > 0)
    wn = wn / np.where(s > 0, s, 1.0)
    if channel == "depth":
        return blend(lf.uv_depth()[:, None], idx, wn), valid
    if channel == "normal":
        n = blend(lf.normals(), idx, wn)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = length[:, 0] > 1e-9
        return np.where(ok[:, None], n / np.where(ok, length[:, 0], 1)[:, None], 0), \
            valid & ok
    if channel == "object":
        best = np.argmax(w, axis=1)
        obj = lf.objects()[idx[np.arange(len(idx)), best]]
        return obj[:, None].astype(np.float64), obj >= 0
    raise VizlfError(f"channel: expected one of {', '.join(CHANNELS)}, got {channel!r}")
