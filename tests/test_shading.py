"""Eq. 4.1 against hand-computed values, its terms, its edge cases."""

import colour
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import VizlfError
from vizlf.shading import (ATTENUATION_FLOOR, FLOAT16_MAX, Light, Material, ShadingTerms,
                           decode_srgb8, encode_srgb8, shade, to_float16)

UP = np.array([[0.0, 0.0, 1.0]])
ORIGIN = np.zeros((1, 3))


def light(kind="point", color=(1.0, 1.0, 1.0), position=(0, 0, 2), direction=(0, 0, -1),
          ambient=(0, 0, 0), attenuation=(1.0, 0.0, 0.0), **kw):
    return Light(kind, np.asarray(color, float), np.asarray(position, float),
                 np.asarray(direction, float), np.asarray(ambient, float),
                 attenuation, **kw)


def mat(color=(1.0, 0.5, 0.25), ka=0.1, kd=0.7, ks=0.0, e=20.0):
    return Material(np.asarray(color, float), ka=ka, kd=kd, ks=ks, e=e)


def one(m, lights, P=ORIGIN, N=UP, V=UP, amb=(0, 0, 0), **kw):
    return shade(P, N, V, [m], [0], lights, amb, **kw)[0]


def test_diffuse_ambient_and_attenuation_match_eq_4_1_by_hand():
    m = mat(ks=0.0)
    lt = light(position=(0, 3, 4), ambient=(0.2, 0.1, 0.0), attenuation=(0.5, 0.1, 0.02))
    got = one(m, [lt], amb=(0.01, 0.02, 0.03))
    d = 5.0
    ndl = 4.0 / 5.0
    f = 1.0 / (0.5 + 0.1 * d + 0.02 * d * d)
    c = np.array([1.0, 0.5, 0.25])
    want = np.array([0.01, 0.02, 0.03]) + 0.1 * c * np.array([0.2, 0.1, 0.0]) \
        + f * 0.7 * c * ndl
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_specular_uses_the_half_vector_and_exponent():
    m = mat(kd=0.0, ks=0.5, e=8.0)
    # Light along +x at 45 deg, viewer along -x at 45 deg: H = N.
    lt = light(kind="directional", direction=(-1, 0, -1))
    V = np.array([[-1.0, 0.0, 1.0]]) / np.sqrt(2)
    np.testing.assert_allclose(one(m, [lt], V=V), [0.5, 0.5, 0.5], rtol=1e-12)
    # Viewer along N: N.H = cos(22.5 deg).
    want = 0.5 * np.cos(np.radians(22.5)) ** 8
    np.testing.assert_allclose(one(m, [lt]), [want] * 3, rtol=1e-12)


def test_light_behind_the_surface_adds_only_its_ambient_term():
    m = mat(ks=1.0)
    lt = light(position=(0, 0, -2), ambient=(0.5, 0.5, 0.5))
    np.testing.assert_allclose(one(m, [lt]), 0.1 * np.array([1.0, 0.5, 0.25]) * 0.5)


def test_directional_lights_ignore_attenuation():
    m = mat()
    near = light(kind="directional", attenuation=(0.0, 0.0, 100.0))
    plain = light(kind="directional")
    np.testing.assert_allclose(one(m, [near]), one(m, [plain]))


def test_spot_cone_and_exponent():
    m = mat()
    spot = light(kind="spot", position=(0, 0, 2), direction=(0, 0, -1), cutoff=30.0,
                 spot_exponent=4.0)
    inside = one(m, [spot])
    np.testing.assert_allclose(inside, 0.7 * np.array([1.0, 0.5, 0.25]))
    # A point 45 degrees off the spot axis is outside the 30 degree cone.
    off = one(m, [spot], P=np.array([[2.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(off, [0.0, 0.0, 0.0])
    # 20 degrees off: inside, scaled by cos(20)^4 (and N.L = cos 20).
    x = 2 * np.tan(np.radians(20))
    got = one(m, [spot], P=np.array([[x, 0.0, 0.0]]))
    c20 = np.cos(np.radians(20))
    np.testing.assert_allclose(got, 0.7 * np.array([1.0, 0.5, 0.25]) * c20 ** 4 * c20,
                               rtol=1e-9)


def test_needed_terms_follow_the_coefficients():
    lights = [light(), light(kind="directional")]
    t = ShadingTerms.needed([mat(ks=0.0)], lights, (0, 0, 0))
    assert not t.specular and not t.attenuation and not t.spot and not t.ambient
    assert not t.global_ambient and t.diffuse
    t = ShadingTerms.needed([mat(ks=0.2)], [light(attenuation=(1, 0, 0.5),
                                                 ambient=(0.1, 0, 0))], (0.1, 0, 0))
    assert t.specular and t.attenuation and t.ambient and t.global_ambient
    assert not ShadingTerms.needed([mat()], lights, diffuse=False).diffuse


def test_switched_off_terms_are_not_evaluated():
    m = mat(ks=0.8, e=1.0)
    lt = light(position=(0, 0, 4), attenuation=(1.0, 0.0, 1.0))
    full = one(m, [lt], terms=ShadingTerms())
    no_spec = one(m, [lt], terms=ShadingTerms(specular=False))
    np.testing.assert_allclose(full - no_spec, [0.8 / 17] * 3, rtol=1e-12)
    # Attenuation off: only 1/a0 remains (a2 is ignored, not multiplied).
    no_att = one(m, [lt], terms=ShadingTerms(specular=False, attenuation=False))
    np.testing.assert_allclose(no_att, 0.7 * np.array([1.0, 0.5, 0.25]))
    no_diff = one(m, [lt], terms=ShadingTerms(diffuse=False))
    np.testing.assert_allclose(no_diff, [0.8 / 17] * 3, rtol=1e-12)


def test_constant_attenuation_is_folded_into_the_colour():
    m = mat()
    lt = light(attenuation=(4.0, 0.0, 0.0))
    auto = one(m, [lt])  # needed() switches attenuation off here
    exact = one(m, [lt], terms=ShadingTerms(attenuation=True))
    np.testing.assert_allclose(auto, exact, rtol=1e-12)


def test_light_on_the_surface_point_is_finite_and_defined():
    m = mat(ks=0.5)
    lt = light(position=(0, 0, 0), attenuation=(0.0, 0.0, 1.0))
    got = one(m, [lt])
    assert np.all(np.isfinite(got))
    # L = N, so diffuse and specular are full, divided by the floor.
    np.testing.assert_allclose(got, (0.7 * np.array([1.0, 0.5, 0.25]) + 0.5)
                               / ATTENUATION_FLOOR, rtol=1e-9)


def test_zero_exponent_gives_the_constant_highlight():
    m = mat(kd=0.0, ks=0.3, e=0.0)
    lt = light(kind="directional", direction=(-1, 0, -0.01))  # grazing light
    np.testing.assert_allclose(one(m, [lt]), [0.3] * 3)


def test_zero_normal_faces_the_viewer():
    m = mat()
    np.testing.assert_allclose(one(m, [light()], N=np.zeros((1, 3))), one(m, [light()]))


def test_a_light_nearer_than_the_near_bound_lights_as_if_that_far():
    # Diffuse only, f_att = 1/d^2, light straight above the point.
    m = mat(ka=0.0, kd=1.0)
    kd = np.array([1.0, 0.5, 0.25])
    for d, bound, expect in ((0.5, 2.0, 1 / 4), (0.5, 0.25, 1 / 0.25), (0.0, 2.0, 1 / 4)):
        lt = light(position=(0, 0, d), attenuation=(0.0, 0.0, 1.0))
        np.testing.assert_allclose(one(m, [lt], near_bound=bound), kd * expect, rtol=1e-12)
    # The bound only moves positional lights; per-point bounds.
    P = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.5]])
    lt = light(position=(0, 0, 2), attenuation=(0.0, 0.0, 1.0))
    out = shade(P, np.tile(UP, (2, 1)), np.tile(UP, (2, 1)), [m], [0, 0], [lt],
                near_bound=[1.0, 1.0])
    np.testing.assert_allclose(out, [kd / 4, kd / 1.0], rtol=1e-12)
    sun = light(kind="directional")
    np.testing.assert_allclose(one(m, [sun], near_bound=5.0), one(m, [sun]))


def test_bad_inputs_are_rejected():
    with pytest.raises(VizlfError, match="unknown kind 'area'"):
        one(mat(), [light(kind="area")])
    with pytest.raises(VizlfError, match=r"material_index: expected values in \[0, 1\)"):
        shade(ORIGIN, UP, UP, [mat()], [3], [light()])
    with pytest.raises(ValueError, match="points: contains NaN or inf"):
        shade(np.full((1, 3), np.nan), UP, UP, [mat()], [0], [light()])
    for bad in (-1.0, np.nan, [1.0, 2.0]):
        with pytest.raises(VizlfError, match="near_bound: expected one or 1 finite "
                                             "non-negative distances"):
            shade(ORIGIN, UP, UP, [mat()], [0], [light()], near_bound=bad)


unit = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3)
coord = st.floats(-5, 5)


@settings(max_examples=200, deadline=None)
@given(n=unit, v=unit, p=st.tuples(coord, coord, coord), lp=st.tuples(coord, coord, coord),
       e=st.one_of(st.just(0.0), st.just(1000.0), st.floats(0, 1000)),
       kind=st.sampled_from(["point", "directional", "spot"]),
       att=st.tuples(st.floats(0, 2), st.floats(0, 2), st.floats(0, 2)),
       cutoff=st.floats(0.1, 180), coincide=st.booleans())
def test_shading_is_finite_and_non_negative_everywhere(n, v, p, lp, e, kind, att, cutoff,
                                                         coincide):
    m = mat(ks=0.5, e=e)
    pos = p if coincide else lp
    lt = light(kind=kind, position=pos, direction=n, attenuation=att, cutoff=cutoff,
               spot_exponent=e / 10, ambient=(0.1, 0.1, 0.1))
    N = np.asarray(n)[None] / np.linalg.norm(n)
    V = np.asarray(v)[None] / np.linalg.norm(v)
    out = shade(np.asarray(p)[None], N, V, [m], [0], [lt], (0.01, 0.01, 0.01))
    assert np.all(np.isfinite(out)) and np.all(out >= 0)


def test_srgb_encoding_matches_colour_science():
    x = np.linspace(0, 1, 1001)
    want = np.round(255 * colour.cctf_encoding(x, function="sRGB"))
    assert np.max(np.abs(encode_srgb8(x).astype(int) - want)) <= 1
    np.testing.assert_allclose(decode_srgb8(np.arange(256)),
                               colour.cctf_decoding(np.arange(256) / 255, function="sRGB"))
    np.testing.assert_array_equal(encode_srgb8([-1.0, np.nan, 2.0, np.inf]), [0, 0, 255, 255])


def test_float16_storage_never_overflows():
    got = to_float16([1e9, 65504.0, 70000.0, np.inf, np.nan, -3.0, 1.5])
    assert np.all(np.isfinite(got))
    np.testing.assert_array_equal(got, np.array([FLOAT16_MAX, FLOAT16_MAX, FLOAT16_MAX,
                                                 FLOAT16_MAX, 0, 0, 1.5], np.float16))


def test_huge_light_colours_are_clipped_not_inf():
    # shading-1: three finite colours of 1e308 sum beyond float64's range.
    big = np.finfo(np.float64).max
    m = mat(color=(1.0, 1.0, 1.0), ka=0.0, kd=0.7, ks=0.0)
    lt = light(position=(0, 0, 1), color=(1e308,) * 3)
    np.testing.assert_array_equal(one(m, [lt] * 3), big)
    # One such light stays exact (0.7e308 fits), a dim one adds nothing.
    np.testing.assert_allclose(one(m, [lt]), 0.7e308, rtol=1e-12)
    np.testing.assert_array_equal(one(m, [lt, light(color=(1e-300,) * 3)]), one(m, [lt]))
    # Attenuation floor times a huge colour, with highlights and an ambient
    # term near the limit too, at a light on the point.
    m2 = mat(color=(1.0, 1.0, 1.0), ka=1.0, kd=1.0, ks=1.0, e=0.0)
    near = light(position=(0, 0, 0), color=(1e300,) * 3, ambient=(1e308,) * 3,
                 attenuation=(0.0, 0.0, 1.0))
    np.testing.assert_array_equal(one(m2, [near] * 2, amb=(1e308,) * 3), big)


def test_zero_exponent_highlight_also_when_the_half_vector_is_undefined():
    # L + V = 0 (light opposite the eye) with N.L > 0: (N.H)^0 = 1 as for any
    # other H; a positive exponent gives no highlight (H undefined).
    N = np.array([[0.6, 0.0, -0.8]])
    lt = light(kind="directional", direction=(0, 0, 1))  # L = (0, 0, -1) = -V
    for e, want in ((0.0, 0.3 + 0.7 * 0.8), (30.0, 0.7 * 0.8)):
        m = mat(color=(1.0, 1.0, 1.0), ka=0.0, kd=0.7, ks=0.3, e=e)
        np.testing.assert_allclose(one(m, [lt], N=N), [want] * 3, rtol=1e-12)
