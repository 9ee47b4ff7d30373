"""Compiled primitives shared by every per-ray kernel: one plane crossing, one
pixel ray, one clamped bilinear axis.

The visibility lookup (thesis Fig. 3.3), the light-field camera passes and
the relighting kernels all call these, so that a ray gets the same
``(u, v, s, t)`` and the same neighbouring samples whichever technique looks
it up.  :meth:`vizlf.geometry.twoplane.TwoPlane.ray_coords` is their numpy
reference (a test compares them).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from vizlf.tolerances import PARALLEL_EPS

#: Length of a packed rectangle (:func:`pack_rectangle`).
PACKED = 17


def pack_rectangle(rect) -> np.ndarray:
    """A rectangle as the 17 floats the kernels read: centre (3), normal (3),
    corner (3), ``axis_a * na / width`` (3), ``axis_b * nb / height`` (3),
    ``na``, ``nb``; a point's continuous sample coordinates are then two dot
    products."""
    na, nb = rect.resolution
    return np.concatenate([rect.centre, rect.normal, rect.corner,
                           rect.axis_a * (na / rect.width), rect.axis_b * (nb / rect.height),
                           [na, nb]])


def pack_twoplane(twoplane) -> np.ndarray:
    """``(2, 17)``: the uv rectangle, then st (:func:`pack_rectangle`)."""
    return np.stack([pack_rectangle(twoplane.uv), pack_rectangle(twoplane.st)])


@numba.njit(cache=True, nogil=True, inline="always")
def plane_crossing(pk, o0, o1, o2, d0, d1, d2, dnorm):
    """Where the line ``o + t d`` meets the plane of packed rectangle ``pk``.

    Returns ``(ok, t, a, b)``: ``ok`` is False for a line (nearly) parallel
    to the plane (``|d . n| <= PARALLEL_EPS |d|``, which bounds ``t``);
    ``(a, b)`` are continuous sample coordinates, not clipped to the
    rectangle.
    """
    den = d0 * pk[3] + d1 * pk[4] + d2 * pk[5]
    if not abs(den) > PARALLEL_EPS * dnorm:
        return False, 0.0, 0.0, 0.0
    t = ((pk[0] - o0) * pk[3] + (pk[1] - o1) * pk[4] + (pk[2] - o2) * pk[5]) / den
    r0 = o0 + t * d0 - pk[6]
    r1 = o1 + t * d1 - pk[7]
    r2 = o2 + t * d2 - pk[8]
    a = r0 * pk[9] + r1 * pk[10] + r2 * pk[11]
    b = r0 * pk[12] + r1 * pk[13] + r2 * pk[14]
    return True, t, a, b


@numba.njit(cache=True, nogil=True, inline="always")
def st_distance(planes):
    """The st plane's signed distance from the uv plane, along uv's normal
    (packed 2PP ``planes``, :func:`pack_twoplane`; the sign of the depths a
    field stores)."""
    pu = planes[0]
    ps = planes[1]
    return (ps[0] - pu[0]) * pu[3] + (ps[1] - pu[1]) * pu[4] + (ps[2] - pu[2]) * pu[5]


@numba.njit(cache=True, nogil=True, inline="always")
def ray_coords(planes, o0, o1, o2, d0, d1, d2, dnorm):
    """Continuous ``(u, v, s, t)`` of a *ray* in the 2PP ``planes``
    (:func:`pack_twoplane`).

    Returns ``(ok, u, v, s, t)``.  A ray, not a line: it must reach st in
    front of its origin and cross uv before st (the field's lines run from
    uv to st), inside both rectangles; otherwise a camera looking away from
    the field would get the field of the opposite direction.
    """
    _reach, ok, u, v, s, t = ray_coords_reach(planes, o0, o1, o2, d0, d1, d2, dnorm, 0.0, 0.0)
    return ok, u, v, s, t


@numba.njit(cache=True, nogil=True, inline="always")
def ray_coords_reach(planes, o0, o1, o2, d0, d1, d2, dnorm, reach_s, reach_t):
    """:func:`ray_coords` of a ray that may cross st up to ``reach_s``,
    ``reach_t`` samples outside its rectangle (the depth reconstruction's
    reach, :attr:`vizlf.lightfield.resampling.Recon`'s ``reach``).

    Returns ``(reaches, inside, u, v, s, t)``: ``reaches`` a ray crossing uv
    inside its rectangle and st within the reach, ``inside`` one crossing
    both rectangles (:func:`ray_coords`'s ``ok``).
    """
    ok0, t0, u, v = plane_crossing(planes[0], o0, o1, o2, d0, d1, d2, dnorm)
    if not ok0:
        return False, False, 0.0, 0.0, 0.0, 0.0
    ok1, t1, s, t = plane_crossing(planes[1], o0, o1, o2, d0, d1, d2, dnorm)
    ns = planes[1, 15]
    nt = planes[1, 16]
    reaches = (ok1 and t1 > 0.0 and t1 > t0
               and 0.0 <= u < planes[0, 15] and 0.0 <= v < planes[0, 16]
               and -reach_s <= s < ns + reach_s and -reach_t <= t < nt + reach_t)
    inside = reaches and 0.0 <= s < ns and 0.0 <= t < nt
    return reaches, inside, u, v, s, t


@numba.njit(cache=True, nogil=True, inline="always")
def pixel_direction(i, j, W, H, hx, hy, fwd, right, up):
    """Unnormalized direction through the centre of pixel ``(row i, col j)``
    of a ``W x H`` pinhole image with half extents ``hx, hy`` at unit
    distance (the rays of :meth:`vizlf.geometry.camera.Camera.pixel_rays`)."""
    y = (1.0 - 2.0 * (i + 0.5) / H) * hy
    x = (2.0 * (j + 0.5) / W - 1.0) * hx
    return (fwd[0] + x * right[0] + y * up[0], fwd[1] + x * right[1] + y * up[1],
            fwd[2] + x * right[2] + y * up[2])


@numba.njit(cache=True, nogil=True, inline="always")
def bilinear_axis(a, n, bilinear):
    """Samples and weight along one axis of ``n`` samples at continuous ``a``.

    Returns ``(i0, i1, f)``: with ``bilinear`` the two samples whose centres
    bracket ``a`` and the weight ``f`` of ``i1`` (clamped at the border, where
    ``i0 == i1``); otherwise the sample containing ``a`` (``i0 == i1``,
    ``f = 0``).  ``a`` is clamped as a float first: the floor of a coordinate
    far outside the field (1e19, 1e300) would overflow the integer index, and
    NaN has no index at all (it takes the first sample; public entry points
    reject it).  Inside ``[-1, n]`` the clamp changes nothing.
    """
    if not a >= -1.0:
        a = -1.0
    elif a > n + 1.0:
        a = n + 1.0
    if bilinear:
        x = a - 0.5
        i0 = math.floor(x)
        f = x - i0
        i1 = i0 + 1
        i0 = min(max(i0, 0), n - 1)
        i1 = min(max(i1, 0), n - 1)
        return i0, i1, f
    i = min(max(math.floor(a), 0), n - 1)
    return i, i, 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def bilinear_corner(k, i0, i1, f, j0, j1, g, bilinear):
    """Corner ``k`` (0..3: ``(0,0), (0,1), (1,0), (1,1)``) of the bilinear
    cell given by two :func:`bilinear_axis` results: its indices and weight
    (1 without ``bilinear``, where only corner 0 is used)."""
    i = i1 if k >= 2 else i0
    j = j1 if k % 2 == 1 else j0
    if not bilinear:
        return i, j, 1.0
    return i, j, (f if k >= 2 else 1.0 - f) * (g if k % 2 == 1 else 1.0 - g)


def _without_meminfo(context, builder, ty, value):
    if isinstance(ty, types.Array):
        ary = context.make_array(ty)(context, builder, value=value)
        ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
        return ary._getvalue()
    if isinstance(ty, types.BaseTuple):
        for k, member in enumerate(ty):
            value = builder.insert_value(
                value, _without_meminfo(context, builder, member,
                                        builder.extract_value(value, k)), k)
        return value
    return value


def _borrowable(ty) -> bool:
    if isinstance(ty, types.BaseTuple):
        return all(_borrowable(member) for member in ty)
    return isinstance(ty, (types.Array, types.Number, types.Boolean, types.NoneType))


@intrinsic
def borrow(typingctx, x):
    """``x`` (an array, or a tuple of arrays and numbers) with every array's
    reference count detached: the same data, shape and strides, no meminfo.

    A compiled call increfs and decrefs each array it is passed, with an
    atomic instruction on the array's shared counter; per ray, over the
    dozen arrays a neighbour search takes, that was about 30 % of the fused
    relight kernel's time (perf, knot A1.2), and the counters' cache lines
    move between the cores.  numba's NRT_incref returns at once on a null
    meminfo, so borrowed arrays cost nothing to pass.  The caller must keep
    the owner alive while the borrowed view is used (a kernel's own
    argument always is) and must not return or store the view."""
    if not _borrowable(x):
        return None

    def codegen(context, builder, sig, args):
        return _without_meminfo(context, builder, sig.args[0], args[0])

    return x(x), codegen
