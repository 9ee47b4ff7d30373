"""Illumination model of the thesis (eq. 4.1 and the relighting form 4.2).

Colours are linear RGB floats; encoding to sRGB happens only at output.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numba
import numpy as np

from vizlf.errors import VizlfError
from vizlf._validation import check_points


@dataclass(frozen=True, eq=False)
class Material:
    """Surface coefficients of eq. 4.1.

    ``color`` is the linear-RGB reflectance colour; the per-channel ambient and
    diffuse coefficients are ``ka * color`` and ``kd * color``, the specular
    one is ``ks`` on every channel (white highlights, as OpenGL's usual use).
    """

    color: np.ndarray
    ka: float = 0.1
    kd: float = 0.7
    ks: float = 0.0
    e: float = 20.0


@dataclass(frozen=True, eq=False)
class Light:
    """A light of eq. 4.1.

    ``kind`` is ``"point"``, ``"directional"`` or ``"spot"``; ``direction`` is
    the unit direction the light travels (directional, spot); ``color`` is
    linear RGB already multiplied by ``intensity``; ``ambient`` is the light's
    own ambient term ``I_a,l`` (linear RGB); ``attenuation`` is
    ``(a0, a1, a2)`` of ``f_att = 1 / (a0 + a1 d + a2 d^2)`` (ignored by
    directional lights); ``cutoff`` (degrees) and ``spot_exponent`` shape a
    spot; ``role`` is ``"capture"`` (used when radiance is captured) or
    ``"new"`` (added by relighting).
    """

    kind: str
    color: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    ambient: np.ndarray
    attenuation: tuple[float, float, float] = (1.0, 0.0, 0.0)
    cutoff: float = 180.0
    spot_exponent: float = 0.0
    role: str = "new"
    name: str = "light"


# --------------------------------------------------------------------------
# Shading (eq. 4.1).  One kernel serves the capture of radiance, every
# relighting method and the ray-traced reference, so that a difference between
# a relit image and its reference comes from the estimated geometry and surface
# only, never from two implementations of the model.
# --------------------------------------------------------------------------

LIGHT_KINDS = {"point": 0, "directional": 1, "spot": 2}

#: Lower bound of the attenuation denominator ``a0 + a1 d + a2 d^2``: a light
#: exactly on the surface (``d = 0``) with ``a0 = 0`` gives ``f_att = 1e6``
#: (large and finite) instead of a division by zero.
ATTENUATION_FLOOR = 1e-6

#: A light closer than this to the shaded point (relative to ``1 + |P|``)
#: counts as *on* the point: its direction is taken to be the normal (the
#: limit from outside the surface) and ``d = 0``.
COINCIDENT_EPS = 1e-12


@dataclass(frozen=True)
class ShadingTerms:
    """Which parts of eq. 4.1 a shading call evaluates.

    A term that is off is skipped in the kernel (not multiplied by zero):
    ``specular`` off skips the half vector and the power, ``attenuation`` off
    skips the distance polynomial (``1 / a0`` is then folded into the light's
    colour), ``spot`` off skips the cone test, ``ambient`` off skips the
    per-light ambient, ``global_ambient`` off skips ``I_a`` and ``diffuse``
    off drops ``k_d (N.L)`` (the thesis's "highlights only" variant).
    """

    ambient: bool = True
    diffuse: bool = True
    specular: bool = True
    attenuation: bool = True
    spot: bool = True
    global_ambient: bool = True

    @classmethod
    def needed(cls, materials, lights, global_ambient=None, *,
               diffuse: bool = True) -> "ShadingTerms":
        """The smallest set of terms that changes the result for these
        materials and lights (a term whose coefficients are all zero is off).
        """
        lights = list(lights)
        positional = [lt for lt in lights if lt.kind != "directional"]
        return cls(
            ambient=any(np.any(np.asarray(lt.ambient) != 0) for lt in lights)
            and any(m.ka != 0 for m in materials),
            diffuse=diffuse and any(m.kd != 0 for m in materials),
            specular=any(m.ks != 0 for m in materials),
            attenuation=any(lt.attenuation[1] != 0 or lt.attenuation[2] != 0
                            for lt in positional),
            spot=any(lt.kind == "spot" for lt in lights),
            global_ambient=global_ambient is not None
            and bool(np.any(np.asarray(global_ambient) != 0)),
        )

    def flags(self) -> int:
        """The terms as the compiled shading reads them: bit 0 ambient, 1
        diffuse, 2 specular, 3 attenuation, 4 spot, 5 global ambient (an
        int: numba's parallel loops take no tuples from outside)."""
        return sum(1 << i for i, on in enumerate((self.ambient, self.diffuse, self.specular,
                                                  self.attenuation, self.spot,
                                                  self.global_ambient)) if on)

    def describe(self) -> str:
        names = ("global_ambient", "ambient", "diffuse", "specular", "attenuation", "spot")
        on = [n for n in names if getattr(self, n)]
        off = [n for n in names if not getattr(self, n)]
        return (", ".join(on) or "nothing") + (f" (skipped: {', '.join(off)})" if off else "")


#: Lights as the compiled shading reads them (one row per light).
PackedLights = namedtuple("PackedLights", "kind colour pos direc amb att cos_cut spot_exp")


def pack_lights(lights, terms: ShadingTerms) -> PackedLights:
    """The lights as the compiled shading reads them (:func:`shade_point`)."""
    lights = list(lights)
    n = len(lights)
    kind = np.zeros(n, np.int64)
    colour = np.zeros((n, 3))
    pos = np.zeros((n, 3))
    direc = np.zeros((n, 3))
    amb = np.zeros((n, 3))
    att = np.zeros((n, 3))
    cos_cut = np.full(n, -2.0)
    spot_exp = np.zeros(n)
    for i, lt in enumerate(lights):
        if lt.kind not in LIGHT_KINDS:
            raise VizlfError(f"light {lt.name!r}: unknown kind {lt.kind!r}, expected "
                             f"one of {sorted(LIGHT_KINDS)}")
        kind[i] = LIGHT_KINDS[lt.kind]
        colour[i] = lt.color
        if lt.kind != "directional" and not terms.attenuation:
            # a1 = a2 = 0: the attenuation is the constant 1 / a0.
            colour[i] = colour[i] / max(float(lt.attenuation[0]), ATTENUATION_FLOOR)
        pos[i] = lt.position
        d = np.asarray(lt.direction, dtype=np.float64)
        nd = np.linalg.norm(d)
        direc[i] = d / nd if nd > 0 else (0.0, 0.0, -1.0)
        amb[i] = lt.ambient
        att[i] = lt.attenuation
        if lt.kind == "spot" and lt.cutoff < 180.0:
            cos_cut[i] = math.cos(math.radians(lt.cutoff))
        spot_exp[i] = lt.spot_exponent
    return PackedLights(kind, colour, pos, direc, amb, att, cos_cut, spot_exp)


@numba.njit(cache=True, inline="always")
def _power(x, e):
    # Integral exponents (the usual case: 20, 40...) by squaring, a few
    # multiplications instead of a libm pow; others (and huge ones) by pow.
    n = int(e)
    if n == e and 0 <= n <= 1024:
        r = 1.0
        b = x
        while n:
            if n & 1:
                r *= b
            b *= b
            n >>= 1
        return r
    return x ** e


#: Largest finite float64: a sum of huge (finite) light intensities is
#: clipped here rather than overflowing to inf.
_FLOAT64_MAX = float(np.finfo(np.float64).max)


@numba.njit(cache=True, inline="always")
def _finite(x):
    if x > _FLOAT64_MAX:
        return _FLOAT64_MAX
    if x < -_FLOAT64_MAX:
        return -_FLOAT64_MAX
    if x != x:  # inf - inf of opposite huge terms: no defined colour
        return 0.0
    return x


@numba.njit(cache=True, inline="always")
def shade_point(px, py, pz, nx, ny, nz, vx, vy, vz, ka0, ka1, ka2, kd0, kd1, kd2, ks, ex,
                lights, gamb, terms, bound):
    """Eq. 4.1 at one point (compiled; :func:`shade` per point, for kernels
    that shade as they go): ``lights`` is :func:`pack_lights`' tuple,
    ``terms`` :meth:`ShadingTerms.flags`.  ``bound`` > 0 is the
    relighting's near-light policy: a positional light nearer than ``bound``
    lights the point as if ``bound`` away in the same direction (a light on
    the point along the normal); 0 leaves every light where it is.
    Returns the finite ``(r, g, b)``."""
    kind, colour, pos, direc, amb, att, cos_cut, spot_exp = lights
    t_amb = terms & 1
    t_diff = terms & 2
    t_spec = terms & 4
    t_att = terms & 8
    t_spot = terms & 16
    t_gamb = terms & 32
    nl = kind.shape[0]
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn > 0.0:
        nx /= nn
        ny /= nn
        nz /= nn
    else:
        # An undefined normal faces the viewer.
        nx = vx
        ny = vy
        nz = vz
    r = 0.0
    g = 0.0
    b = 0.0
    if t_gamb:
        r += gamb[0]
        g += gamb[1]
        b += gamb[2]
    scale = 1.0 + abs(px) + abs(py) + abs(pz)
    for l in range(nl):
        if t_amb:
            r += ka0 * amb[l, 0]
            g += ka1 * amb[l, 1]
            b += ka2 * amb[l, 2]
        if not (t_diff or t_spec):
            continue
        f = 1.0
        if kind[l] == 1:
            lx = -direc[l, 0]
            ly = -direc[l, 1]
            lz = -direc[l, 2]
        else:
            lx = pos[l, 0] - px
            ly = pos[l, 1] - py
            lz = pos[l, 2] - pz
            d = math.sqrt(lx * lx + ly * ly + lz * lz)
            if d < bound:
                if d > 0.0:
                    lx /= d
                    ly /= d
                    lz /= d
                else:
                    lx = nx
                    ly = ny
                    lz = nz
                d = bound
            elif d <= COINCIDENT_EPS * scale:
                lx = nx
                ly = ny
                lz = nz
                d = 0.0
            else:
                lx /= d
                ly /= d
                lz /= d
            if t_att:
                den = att[l, 0] + att[l, 1] * d + att[l, 2] * d * d
                if den < ATTENUATION_FLOOR:
                    den = ATTENUATION_FLOOR
                f = 1.0 / den
            if t_spot and kind[l] == 2:
                ca = -(lx * direc[l, 0] + ly * direc[l, 1] + lz * direc[l, 2])
                if ca < cos_cut[l]:
                    continue
                if spot_exp[l] != 0.0:
                    f *= _power(max(ca, 0.0), spot_exp[l])
        ndl = nx * lx + ny * ly + nz * lz
        if ndl <= 0.0:
            continue
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        if t_diff:
            s0 = kd0 * ndl
            s1 = kd1 * ndl
            s2 = kd2 * ndl
        if t_spec and ks != 0.0:
            if ex == 0.0:
                # (N.H)^0 = 1 whatever H, even undefined (L + V = 0).
                s0 += ks
                s1 += ks
                s2 += ks
            else:
                hx = lx + vx
                hy = ly + vy
                hz = lz + vz
                hn = math.sqrt(hx * hx + hy * hy + hz * hz)
                if hn > 1e-12:
                    ndh = (nx * hx + ny * hy + nz * hz) / hn
                    if ndh > 0.0:
                        sp = ks * _power(ndh, ex)
                        s0 += sp
                        s1 += sp
                        s2 += sp
        if f == 0.0:
            continue
        # colour * s first: f is finite and non-zero here, so a product
        # that overflows gives inf, never 0 * inf = NaN.
        r += f * (colour[l, 0] * s0)
        g += f * (colour[l, 1] * s1)
        b += f * (colour[l, 2] * s2)
    return _finite(r), _finite(g), _finite(b)


@numba.njit(parallel=True, cache=True, fastmath=False)
def _shade_kernel(P, N, V, mat_idx, mtab, kd_pt, has_kd, lights, gamb, terms, bound, out):
    for i in numba.prange(P.shape[0]):
        m = mat_idx[i]
        if has_kd:
            kd0 = kd_pt[i, 0]
            kd1 = kd_pt[i, 1]
            kd2 = kd_pt[i, 2]
        else:
            kd0 = mtab[m, 3]
            kd1 = mtab[m, 4]
            kd2 = mtab[m, 5]
        out[i, 0], out[i, 1], out[i, 2] = shade_point(
            P[i, 0], P[i, 1], P[i, 2], N[i, 0], N[i, 1], N[i, 2], V[i, 0], V[i, 1], V[i, 2],
            mtab[m, 0], mtab[m, 1], mtab[m, 2], kd0, kd1, kd2, mtab[m, 6], mtab[m, 7],
            lights, gamb, terms, bound[i] if bound.shape[0] > 1 else bound[0])


def material_table(materials) -> np.ndarray:
    """``(M, 8)`` rows ``ka*color (3), kd*color (3), ks, e`` of materials."""
    tab = np.zeros((max(len(materials), 1), 8))
    for i, m in enumerate(materials):
        c = np.asarray(m.color, dtype=np.float64)
        tab[i, 0:3] = m.ka * c
        tab[i, 3:6] = m.kd * c
        tab[i, 6] = m.ks
        tab[i, 7] = m.e
    return tab


def shade(points, normals, view, materials, material_index, lights,
          global_ambient=(0.0, 0.0, 0.0), *, kd=None,
          terms: ShadingTerms | None = None, near_bound=None) -> np.ndarray:
    """Evaluate eq. 4.1 at surface points, per RGB channel, in linear RGB.

    ``I = I_a + sum_l ( k_a I_a,l + f_att,l I_l ( k_d (N.L_l) + k_s (N.H_l)^e ) )``
    with ``f_att = 1 / (a0 + a1 d + a2 d^2)`` (point and spot lights; 1 for
    directional ones) and, for spots, a factor ``(-L.D)^spot_exponent`` inside
    the cone of half-angle ``cutoff`` (0 outside).  Eq. 4.2 is this with
    ``global_ambient = 0`` added to a stored radiance.

    Defined results at the edges (never NaN/inf for finite inputs):

    * A sum beyond float64's range (light colours near ``1e308``) is clipped
      to the largest finite float64.

    * ``N.L <= 0`` (light behind the surface): no diffuse and no specular
      term; the light's ambient term stays (it is not directional).
    * Light on the point (``d = 0``): ``L = N``, and the attenuation
      denominator is floored at :data:`ATTENUATION_FLOOR`.  A light inside a
      closed object lights the inner side only through normals that face it:
      there are no shadows in this model.
    * ``N.H <= 0`` or ``L + V = 0``: no specular term, except that ``e = 0``
      gives ``(N.H)^0 = 1`` in both cases (the constant ``k_s`` highlight of
      OpenGL, wherever ``N.L > 0``).
    * A zero normal is replaced by ``V`` (the surface faces the viewer).

    Parameters
    ----------
    points : (n, 3) float array, surface points.
    normals : (n, 3) float array, unit normals facing the viewer.
    view : (n, 3) float array, unit vectors from the points toward the eye.
    materials : sequence of :class:`Material` indexed by ``material_index``.
    material_index : (n,) int array.
    lights : sequence of :class:`Light`.
    global_ambient : (3,) linear RGB ``I_a``.
    kd : (n, 3) float array, optional per-point diffuse coefficient (stored
        ``kd`` of a light field) replacing ``kd * color`` of the material.
    terms : which terms to evaluate; default :meth:`ShadingTerms.needed`.
    near_bound : (n,) or scalar float >= 0, optional: relighting's near-light
        policy, a positional light nearer than this to a point lights it as
        if that far away in the same direction (the estimate's error bound,
        :func:`vizlf.lightfield.surface.point_error_bound`).

    Returns
    -------
    (n, 3) float64 linear RGB, not clipped.
    """
    P = check_points("points", points)
    n = len(P)
    N = np.ascontiguousarray(np.asarray(normals, dtype=np.float64).reshape(n, 3))
    V = np.ascontiguousarray(np.asarray(view, dtype=np.float64).reshape(n, 3))
    idx = np.ascontiguousarray(np.asarray(material_index, dtype=np.int64).reshape(n))
    materials = list(materials)
    if n and (idx.min() < 0 or idx.max() >= max(len(materials), 1)):
        raise VizlfError(f"material_index: expected values in [0, {len(materials)}), "
                         f"got [{idx.min()}, {idx.max()}]")
    lights = list(lights)
    if terms is None:
        terms = ShadingTerms.needed(materials, lights, global_ambient)
    gamb = np.asarray(global_ambient, dtype=np.float64).reshape(3)
    has_kd = kd is not None
    kd_pt = (np.ascontiguousarray(np.asarray(kd, dtype=np.float64).reshape(n, 3))
             if has_kd else np.zeros((1, 3)))
    bound = np.zeros(1) if near_bound is None else \
        np.ascontiguousarray(np.asarray(near_bound, dtype=np.float64).reshape(-1))
    if near_bound is not None and not (len(bound) in (1, n) and np.isfinite(bound).all()
                                       and (bound >= 0).all()):
        raise VizlfError(f"near_bound: expected one or {n} finite non-negative distances")
    out = np.empty((n, 3))
    if n == 0:
        return out
    _shade_kernel(np.ascontiguousarray(P), N, V, idx, material_table(materials), kd_pt,
                  has_kd, pack_lights(lights, terms), gamb, terms.flags(), bound, out)
    return out


# --------------------------------------------------------------------------
# sRGB output (colour-science).  Both directions go through look-up tables
# built once with colour-science, so that encoding a 512x512 frame costs a
# gather instead of a power per channel.
# --------------------------------------------------------------------------

_ENCODE_STEPS = 65535


def _luts():
    global _ENC_LUT, _DEC_LUT
    if _ENC_LUT is None:
        import colour
        x = np.linspace(0.0, 1.0, _ENCODE_STEPS + 1)
        _ENC_LUT = np.round(255.0 * np.asarray(colour.cctf_encoding(x, function="sRGB"))
                            ).astype(np.uint8)
        _DEC_LUT = np.asarray(colour.cctf_decoding(np.arange(256) / 255.0,
                                                   function="sRGB"), dtype=np.float64)
    return _ENC_LUT, _DEC_LUT


_ENC_LUT = None
_DEC_LUT = None


def encode_srgb8(linear) -> np.ndarray:
    """Linear RGB to 8-bit sRGB (values clipped to [0, 1]; NaN counts as 0).

    The transfer function is colour-science's ``cctf_encoding(..., "sRGB")``
    sampled at 65536 linear levels.
    """
    enc, _ = _luts()
    # Clipped before scaling: a radiance near float64's maximum (intensity
    # 1e308) would overflow the multiplication (a RuntimeWarning, then inf).
    x = np.clip(np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0, posinf=1.0,
                              neginf=0.0), 0.0, 1.0)
    i = (x * _ENCODE_STEPS + 0.5).astype(np.int64)
    return enc[i]


def decode_srgb8(encoded) -> np.ndarray:
    """8-bit sRGB to linear RGB float64 (colour-science's ``cctf_decoding``)."""
    _, dec = _luts()
    return dec[np.asarray(encoded, dtype=np.uint8)]


def decode_lut() -> np.ndarray:
    """The 256-entry 8-bit sRGB to linear table (float64)."""
    return _luts()[1]


#: Largest finite float16: HDR radiance is clipped to it when stored.
FLOAT16_MAX = float(np.finfo(np.float16).max)


def to_float16(linear) -> np.ndarray:
    """Linear RGB to float16 for HDR storage: clipped to ``[0, FLOAT16_MAX]``
    so that no value overflows to inf."""
    x = np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0,
                      posinf=FLOAT16_MAX, neginf=0.0)
    return np.clip(x, 0.0, FLOAT16_MAX).astype(np.float16)
