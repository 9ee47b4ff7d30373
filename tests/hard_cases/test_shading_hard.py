"""Eq. 4.1 at the edges: lights at the surface and inside objects, grazing
N.L and N.H, exponents 0 and 1000, denormal and float16-limit values.

Defined results (``vizlf.shading.shade`` docstring): finite, non-negative
output; a light on the point has L = N and ``f_att = 1 / max(den,
ATTENUATION_FLOOR)``; a light behind the surface (e.g. inside a closed
object lit from outside) adds only its ambient term; ``e = 0`` gives the
constant ``ks`` highlight; a zero (or denormal, whose norm underflows)
normal faces the viewer.  Away from those edges the kernel agrees with a
plain float64 evaluation of eq. 4.1 written here.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.shading import (ATTENUATION_FLOOR, FLOAT16_MAX, Light, Material,
                           decode_srgb8, encode_srgb8, shade, to_float16)

from tests._support import finite


def point_light(pos, att=(1.0, 0.0, 0.0), colour=(1.0, 1.0, 1.0), ambient=(0, 0, 0)):
    return Light("point", np.array(colour, float), np.array(pos, float), np.zeros(3),
                 np.array(ambient, float), tuple(att))


def reference(P, N, V, mat, lights, gamb):
    """Eq. 4.1 per channel, float64, point lights off the surface."""
    out = np.array(gamb, float).copy()
    for lt in lights:
        out += mat.ka * mat.color * lt.ambient
        L = lt.position - P
        d = np.linalg.norm(L)
        L = L / d
        ndl = N @ L
        if ndl <= 0:
            continue
        a0, a1, a2 = lt.attenuation
        f = 1.0 / max(a0 + a1 * d + a2 * d * d, ATTENUATION_FLOOR)
        H = (L + V) / np.linalg.norm(L + V)
        ndh = max(N @ H, 0.0)
        spec = mat.ks * ndh ** mat.e if ndh > 0 or mat.e == 0 else 0.0
        out += f * lt.color * (mat.kd * mat.color * ndl + spec)
    return out


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


vec = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: np.linalg.norm(v) > 1e-3)


@settings(deadline=None, max_examples=120)
@given(n=vec, v=vec, lp=vec, dist=st.sampled_from([1e-4, 1.0, 1e4]),
       e=st.sampled_from([0.0, 1.0, 30.0, 1000.0]),
       att=st.sampled_from([(1, 0, 0), (0, 0, 1), (0.2, 0.1, 0.05), (0, 1, 0)]))
def test_kernel_agrees_with_a_float64_reference(n, v, lp, dist, e, att):
    N, V = unit(n), unit(v)
    P = np.array([0.3, -0.2, 0.1]) * dist
    lt = point_light(P + dist * np.asarray(lp), att, (0.9, 0.7, 0.5), (0.1, 0.1, 0.1))
    mat = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.5, e=e)
    got = shade(P[None], N[None], V[None], [mat], [0], [lt], (0.02, 0.02, 0.02))[0]
    want = reference(P, N, V, mat, [lt], (0.02, 0.02, 0.02))
    assert finite(got)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("att, f", [((0, 0, 1), 1 / ATTENUATION_FLOOR),
                                    ((1, 0, 0), 1.0), ((0.5, 3, 7), 2.0)])
def test_light_exactly_at_the_surface_point(att, f):
    """d = 0: L = N (and H = N when the eye is along N): diffuse kd and the
    full highlight ks, times the floored attenuation."""
    P = np.array([[1.0, 2.0, 3.0]])
    N = np.array([[0.0, 0.0, 1.0]])
    mat = Material(np.array([1.0, 1.0, 1.0]), ka=0.0, kd=0.6, ks=0.4, e=1000.0)
    got = shade(P, N, N, [mat], [0], [point_light(P[0], att)])
    assert finite(got)
    np.testing.assert_allclose(got[0], f * (0.6 + 0.4))


@pytest.mark.parametrize("offset", [0.0, 1e-320, 1e-13])
def test_light_within_rounding_of_the_point_is_on_it(offset):
    P = np.array([[1.0, 2.0, 3.0]])
    N = np.array([[0.0, 1.0, 0.0]])
    mat = Material(np.array([1.0, 1.0, 1.0]), ka=0.0, kd=1.0, ks=0.0)
    got = shade(P, N, N, [mat], [0], [point_light(P[0] + offset, (1, 0, 0))])
    np.testing.assert_allclose(got[0], 1.0)


def test_light_inside_a_closed_object_adds_only_its_ambient():
    """Outward normals of a sphere around the light, eye outside: N.L < 0
    everywhere on the visible side."""
    from vizlf.geometry.mesh import sphere

    s = sphere(radius=1.0, resolution=12)
    P, N = s.vertices, s.vertex_normals
    V = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    mat = Material(np.array([0.5, 0.5, 0.5]), ka=0.2, kd=0.7, ks=0.5, e=10.0)
    lt = point_light((0, 0, 0), (0, 0, 1), ambient=(0.3, 0.3, 0.3))
    got = shade(P, N, V, [mat], np.zeros(len(P), int), [lt])
    np.testing.assert_allclose(got, 0.2 * 0.5 * 0.3)


@pytest.mark.parametrize("e", [0.0, 1.0, 1000.0])
@pytest.mark.parametrize("grazing", [0.0, 1e-9, -1e-9, 1e-300])
def test_grazing_light_and_half_vector(e, grazing):
    """N.L within 1e-9 of 0 (and N.H tiny): finite; N.L <= 0 adds nothing."""
    P = np.zeros((1, 3))
    N = np.array([[0.0, 0.0, 1.0]])
    L = unit([1.0, 0.0, grazing])
    V = np.array([[-1.0, 0.0, 0.0]])  # L + V nearly 0: H ill-defined
    mat = Material(np.array([1.0, 1.0, 1.0]), ka=0.0, kd=0.7, ks=0.5, e=e)
    lt = Light("directional", np.ones(3), np.zeros(3), -L, np.zeros(3))
    got = shade(P, N, V, [mat], [0], [lt])
    assert finite(got) and np.all(got >= 0)
    if grazing <= 0:
        assert np.all(got == 0.0)
    else:
        assert np.all(got <= 0.7 * L[2] + 0.5 + 1e-12)


@pytest.mark.parametrize("normal", [(0, 0, 0), (1e-310, 0, 0), (5e-324, 5e-324, 0)])
def test_zero_and_denormal_normals_face_the_viewer(normal):
    P = np.zeros((1, 3))
    V = np.array([[0.0, 0.0, 1.0]])
    mat = Material(np.array([1.0, 1.0, 1.0]), ka=0.0, kd=1.0, ks=0.0)
    got = shade(P, np.array([normal], float), V, [mat], [0],
                [point_light((0, 0, 2), (1, 0, 0))])
    np.testing.assert_allclose(got[0], 1.0)


@settings(deadline=None, max_examples=80)
@given(p=st.tuples(*[st.sampled_from([0.0, 5e-324, 1e-310, -1e-300, 1.0, 1e150, -1e150])] * 3),
       lp=st.tuples(*[st.sampled_from([0.0, 5e-324, 1e-310, 2.0, 1e150, -1e150])] * 3),
       colour=st.sampled_from([0.0, 5e-324, 1.0, FLOAT16_MAX]),
       e=st.sampled_from([0.0, 1000.0]))
def test_extreme_magnitudes_stay_finite(p, lp, colour, e):
    P = np.array([p])
    N = np.array([[0.0, 0.6, 0.8]])
    V = np.array([[0.0, 0.0, 1.0]])
    mat = Material(np.array([1.0, 1.0, 1.0]), ka=0.1, kd=0.7, ks=0.5, e=e)
    lt = point_light(lp, (0.0, 0.0, 1.0), (colour,) * 3, (colour,) * 3)
    got = shade(P, N, V, [mat], [0], [lt], (0.01, 0.01, 0.01))
    assert finite(got) and np.all(got >= 0)


def test_storage_encodings_of_non_finite_and_limit_values():
    x = np.array([np.nan, np.inf, -np.inf, 5e-324, -1.0, 0.5, 7e4, FLOAT16_MAX])
    f16 = to_float16(x)
    assert np.all(np.isfinite(f16.astype(np.float64)))
    np.testing.assert_array_equal(f16.astype(np.float64),
                                  [0, FLOAT16_MAX, 0, 0, 0, 0.5, FLOAT16_MAX, FLOAT16_MAX])
    with np.errstate(over="ignore"):
        s8 = encode_srgb8(x)
    np.testing.assert_array_equal(s8, [0, 255, 0, 0, 0, 188, 255, 255])
    assert finite(decode_srgb8(s8))


# Bug shading-1 (fixed): three lights of colour 1e308 summed to inf.
def test_huge_intensities_do_not_overflow():
    P = np.zeros((1, 3))
    N = np.array([[0.0, 0.0, 1.0]])
    mat = Material(np.array([1.0, 1.0, 1.0]), ka=0.0, kd=0.7, ks=0.0)
    lights = [point_light((0, 0, 1), (1, 0, 0), (1e308,) * 3)] * 3
    assert finite(shade(P, N, N, [mat], [0], lights))
