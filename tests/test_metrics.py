"""Image metrics: published answers, float64 references, properties, bad input."""

from __future__ import annotations

import colour
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import ndimage

from vizlf.errors import VizlfError
from vizlf.evaluation.metrics import (PSNR_CAP_DB, RELATIVE_ERROR_CAP, ZERO_VECTOR_ANGLE_DEG,
                           angular_error_deg, coverage_mismatch, delta_e_2000,
                           hole_pixels, psnr, relative_point_error, set_metrics,
                           mean_by_silhouette_distance, silhouette_band,
                           split_by_silhouette_distance,
                           silhouette_distance)

# Sharma, Wu & Dalal (2005), "The CIEDE2000 color-difference formula:
# implementation notes, supplementary test data...", Table 1, pairs 7, 17-20
# and 25 (the ones inside the sRGB gamut, so they survive the clip to [0, 1]).
SHARMA = [
    ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
    ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
    ((50.0, 2.5, 0.0), (61.0, -5.0, 29.0), 22.8977),
    ((50.0, 2.5, 0.0), (56.0, -27.0, -3.0), 31.9030),
    ((50.0, 2.5, 0.0), (58.0, 24.0, 15.0), 19.4535),
    ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644),
]

# Floats that break naive code: zero, one, denormals, float16 limits, huge.
EXTREME = st.sampled_from([0.0, 1.0, -1.0, 5e-324, -5e-324, 2.2e-308, 6e-8, 6.1e-5,
                           65504.0, -65504.0, 1e300, -1e300, 1.7976931348623157e308,
                           np.inf, -np.inf, np.nan])
# Every float16 bit pattern (NaN, inf, subnormals included).  Drawn as bits:
# Hypothesis draws float16 values by rejection, and 18 of them per array made it
# discard most inputs (FailedHealthCheck filter_too_much under some seeds).
FLOAT16_ARRAY = hnp.arrays(np.uint16, (2, 3, 3)).map(lambda bits: bits.view(np.float16))
ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True), EXTREME)


def _image(h=3, w=4, c=3, elements=ANY_FLOAT):
    return hnp.arrays(np.float64, (h, w, c), elements=elements)


def _lab_to_linear_rgb(lab):
    # Exact inverse of the forward matrix (colour's XYZ_to_sRGB uses the
    # standard's rounded inverse, off by ~1e-3 in ΔE).
    m = colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ
    return np.linalg.solve(m, colour.Lab_to_XYZ(np.asarray(lab, dtype=np.float64)))


# --- delta E 2000 --------------------------------------------------------------

def test_delta_e_of_identical_images_is_zero():
    img = np.random.default_rng(1).random((5, 6, 3))
    per, mean, p95 = delta_e_2000(img, img)
    assert per.shape == (5, 6) and np.all(per == 0.0) and mean == 0.0 and p95 == 0.0


@pytest.mark.parametrize("lab_a, lab_b, expected", SHARMA)
def test_delta_e_matches_sharma_2005(lab_a, lab_b, expected):
    a = _lab_to_linear_rgb(lab_a)
    b = _lab_to_linear_rgb(lab_b)
    assert np.all((a >= 0) & (a <= 1) & (b >= 0) & (b <= 1))
    stats = delta_e_2000(a[None, None], b[None, None])
    assert stats.mean == pytest.approx(expected, abs=6e-5)
    assert stats.count == 1


def test_delta_e_mean_and_p95_over_mask():
    # Row k differs by the k-th Sharma pair; the mask keeps rows 0 and 2.
    a = np.stack([_lab_to_linear_rgb(p[0]) for p in SHARMA])[:, None, :]
    b = np.stack([_lab_to_linear_rgb(p[1]) for p in SHARMA])[:, None, :]
    mask = np.zeros((len(SHARMA), 1), bool)
    mask[[0, 2]] = True
    stats = delta_e_2000(a, b, mask)
    assert stats.count == 2
    assert stats.mean == pytest.approx((2.3669 + 22.8977) / 2, abs=1e-3)
    assert stats.p95 == pytest.approx(np.percentile([2.3669, 22.8977], 95), abs=1e-3)
    assert np.all(stats.per_pixel[~mask] == 0.0)


def test_delta_e_encodings_agree():
    rng = np.random.default_rng(2)
    lin_a, lin_b = rng.random((4, 4, 3)), rng.random((4, 4, 3))
    enc_a = colour.cctf_encoding(lin_a, function="sRGB")
    enc_b = colour.cctf_encoding(lin_b, function="sRGB")
    ref = delta_e_2000(lin_a, lin_b).per_pixel
    np.testing.assert_allclose(delta_e_2000(enc_a, enc_b, encoding="srgb").per_pixel, ref,
                               rtol=1e-9, atol=1e-9)
    # 8-bit: black against white is L* 0 against L* 100.
    black = np.zeros((1, 1, 3), np.uint8)
    white = np.full((1, 1, 3), 255, np.uint8)
    assert delta_e_2000(black, white, encoding="srgb8").mean == pytest.approx(100.0, abs=1e-3)


def test_delta_e_clips_hdr_and_nan():
    white = np.ones((1, 2, 3))
    hdr = np.array([[[1e30, 50.0, np.inf], [4.0, 4.0, 4.0]]])
    assert delta_e_2000(white, hdr).mean == pytest.approx(0.0, abs=1e-12)
    nan = np.full((1, 1, 3), np.nan)
    assert delta_e_2000(np.zeros((1, 1, 3)), nan).mean == 0.0


def test_delta_e_empty_mask():
    stats = delta_e_2000(np.zeros((2, 2, 3)), np.ones((2, 2, 3)), np.zeros((2, 2), bool))
    assert (stats.mean, stats.p95, stats.count) == (0.0, 0.0, 0)
    assert np.all(stats.per_pixel == 0.0)


@settings(max_examples=40, deadline=None)
@given(_image(), _image(), st.sampled_from(["linear", "srgb", "srgb8"]))
def test_delta_e_is_finite_symmetric_non_negative(a, b, encoding):
    ab = delta_e_2000(a, b, encoding=encoding)
    ba = delta_e_2000(b, a, encoding=encoding)
    assert np.all(np.isfinite(ab.per_pixel)) and np.all(ab.per_pixel >= 0)
    np.testing.assert_allclose(ab.per_pixel, ba.per_pixel, rtol=1e-9, atol=1e-9)
    assert np.isfinite(ab.mean) and np.isfinite(ab.p95)
    assert np.all(delta_e_2000(a, a, encoding=encoding).per_pixel == 0.0)


def test_delta_e_float16_input():
    a = np.full((2, 2, 3), 65504.0, np.float16)
    b = np.full((2, 2, 3), 6e-8, np.float16)
    stats = delta_e_2000(a, b)
    assert stats.mean == pytest.approx(100.0, abs=1e-2)


# --- PSNR ----------------------------------------------------------------------

def test_psnr_of_known_mse():
    a = np.zeros((4, 4, 3))
    assert psnr(a, a + 0.1) == pytest.approx(20.0)          # MSE 0.01
    assert psnr(a, a + 0.1, peak=255.0) == pytest.approx(20 * np.log10(2550))
    b = a.copy()
    b[0, 0, 0] = 1.0                                        # MSE 1/48
    assert psnr(a, b) == pytest.approx(10 * np.log10(48))


def test_psnr_mask_and_caps():
    a = np.zeros((2, 2))
    b = np.array([[0.0, 0.5], [0.0, 0.0]])
    mask = np.array([[True, False], [True, True]])
    assert psnr(a, b, mask) == PSNR_CAP_DB
    assert psnr(a, b, np.zeros((2, 2), bool)) == PSNR_CAP_DB
    assert psnr(a, a) == PSNR_CAP_DB
    assert psnr(a, b + 1e-9 * (b == 0)) < PSNR_CAP_DB


def test_psnr_without_overflow():
    a = np.full((2, 2), 1e308)
    b = np.full((2, 2), -1e308)
    # MSE = (2e308)^2 overflows in float64; the log form does not.
    assert psnr(a, b) == pytest.approx(-20 * (np.log10(2.0) + 308.0))


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.float64, (3, 3), elements=ANY_FLOAT),
       hnp.arrays(np.float64, (3, 3), elements=ANY_FLOAT))
def test_psnr_is_finite_and_symmetric(a, b):
    v = psnr(a, b)
    assert np.isfinite(v) and v <= PSNR_CAP_DB
    assert v == pytest.approx(psnr(b, a), rel=1e-12)


# --- angular error -------------------------------------------------------------

@pytest.mark.parametrize("theta", [1e-8, 1e-12, 1e-4, 0.3, np.pi / 2, 3.0, np.pi - 1e-9])
def test_angular_error_of_known_angles(theta):
    # b is a rotated by theta about the unit axis w, orthogonal to a.
    a = np.array([0.3, -0.5, 0.8])
    w = np.cross(a, [1.0, 0.0, 0.0])
    w /= np.linalg.norm(w)
    b = a * np.cos(theta) + np.cross(w, a) * np.sin(theta)
    stats = angular_error_deg(a[None, None], 7.5 * b[None, None])
    assert stats.mean == pytest.approx(np.degrees(theta), rel=1e-7)


def test_angular_error_small_angle_beats_acos():
    theta = 1e-8
    a = np.array([[[1.0, 0.0, 0.0]]])
    b = np.array([[[np.cos(theta), np.sin(theta), 0.0]]])
    assert np.degrees(np.arccos(np.sum(a * b))) == 0.0  # what acos would say
    assert angular_error_deg(a, b).mean == pytest.approx(np.degrees(theta), rel=1e-12)


def test_angular_error_zero_and_bad_vectors():
    a = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [np.nan, 0, 1], [1, 0, 0]]])
    b = np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [-1, 0, 0]]])
    per, mean, p95 = angular_error_deg(a, b)
    np.testing.assert_array_equal(per, [[ZERO_VECTOR_ANGLE_DEG] * 3 + [180.0]])
    assert mean == 180.0


def test_angular_error_extreme_magnitudes():
    a = np.array([[[5e-324, 0.0, 0.0], [1e308, 1e308, 0.0]]])
    b = np.array([[[0.0, 1e308, 0.0], [1.0, 0.0, 0.0]]])
    np.testing.assert_allclose(angular_error_deg(a, b).per_pixel, [[90.0, 45.0]])


def test_angular_error_mask():
    a = np.array([[[1.0, 0, 0], [1.0, 0, 0]]])
    b = np.array([[[0.0, 1, 0], [0.0, 0, 1]]])
    stats = angular_error_deg(a, b, np.array([[False, True]]))
    assert (stats.mean, stats.count) == (90.0, 1)
    assert stats.per_pixel[0, 0] == 0.0


@settings(max_examples=60, deadline=None)
@given(_image(2, 3), _image(2, 3))
def test_angular_error_is_finite_symmetric_bounded(a, b):
    ab = angular_error_deg(a, b).per_pixel
    ba = angular_error_deg(b, a).per_pixel
    assert np.all(np.isfinite(ab)) and np.all((ab >= 0) & (ab <= 180))
    np.testing.assert_allclose(ab, ba, rtol=1e-12, atol=1e-12)


# Components either 0 or large enough that 2**k scaling stays a normal float.
SCALABLE = st.floats(-1e3, 1e3).filter(lambda x: x == 0.0 or abs(x) > 1e-100)


@settings(max_examples=40, deadline=None)
@given(_image(2, 2, elements=SCALABLE), _image(2, 2, elements=SCALABLE),
       st.integers(-600, 600))
def test_angular_error_ignores_length(a, b, k):
    np.testing.assert_allclose(angular_error_deg(np.ldexp(a, k), b).per_pixel,
                               angular_error_deg(a, b).per_pixel, rtol=1e-12, atol=1e-12)


# --- relative point error ------------------------------------------------------

def test_relative_point_error_known():
    a = np.array([[[3.0, 0.0, 0.0], [1.0, 1.0, 1.0]]])
    b = np.array([[[0.0, 4.0, 0.0], [1.0, 1.0, 1.0]]])
    per, mean, p95 = relative_point_error(a, b, 2.0)
    np.testing.assert_allclose(per, [[2.5, 0.0]])
    assert mean == pytest.approx(1.25)


def test_relative_point_error_extremes():
    a = np.array([[1e308, 0, 0], [5e-324, 0, 0], [np.nan, 0, 0], [1e300, 1, 0]])
    b = np.array([[-1e308, 0, 0], [0, 0, 0], [0, 0, 0], [1e300, 0, 0]])
    per = relative_point_error(a, b, 1e-300).per_pixel
    assert per[0] == RELATIVE_ERROR_CAP
    assert per[1] == pytest.approx(5e-24, rel=0.02)  # the denormal is not lost
    assert per[2] == RELATIVE_ERROR_CAP
    assert per[3] == RELATIVE_ERROR_CAP
    assert relative_point_error(a[3:], b[3:], 1.0).mean == 1.0


@settings(max_examples=60, deadline=None)
@given(_image(2, 3), _image(2, 3), st.floats(1e-300, 1e300))
def test_relative_point_error_is_finite_symmetric(a, b, scale):
    ab = relative_point_error(a, b, scale).per_pixel
    assert np.all(np.isfinite(ab)) and np.all((ab >= 0) & (ab <= RELATIVE_ERROR_CAP))
    np.testing.assert_allclose(ab, relative_point_error(b, a, scale).per_pixel, rtol=1e-12)


# --- silhouettes, coverage -------------------------------------------------------

def test_silhouette_band_by_hand():
    m = np.zeros((7, 7), bool)
    m[2:5, 2:5] = True
    band, interior = silhouette_band(m, 1)
    expected = np.zeros((7, 7), bool)
    expected[1:6, 1:6] = True
    expected[3, 3] = False
    np.testing.assert_array_equal(band, expected)
    np.testing.assert_array_equal(interior, np.eye(7, dtype=bool) & (np.arange(7) == 3))
    band0, interior0 = silhouette_band(m, 0)
    assert not band0.any() and np.array_equal(interior0, m)


def test_image_border_is_not_a_silhouette():
    band, interior = silhouette_band(np.ones((4, 5), bool), 2)
    assert not band.any() and interior.all()


@settings(max_examples=40, deadline=None)
@given(hnp.arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))),
       st.integers(0, 13))
def test_silhouette_band_matches_scipy(m, width):
    size = 2 * width + 1
    grown = ndimage.maximum_filter(m, size=size, mode="nearest")
    shrunk = ndimage.minimum_filter(m, size=size, mode="nearest")
    band, interior = silhouette_band(m, width)
    np.testing.assert_array_equal(interior, shrunk)
    np.testing.assert_array_equal(band, grown & ~shrunk)


@settings(max_examples=40, deadline=None)
@given(hnp.arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))),
       st.integers(0, 13))
def test_silhouette_distance_agrees_with_the_band(m, width):
    # The distance bands and silhouette_band are one definition: a pixel is
    # in the band of half-width w exactly when its distance is at most w.
    band, _ = silhouette_band(m, width)
    np.testing.assert_array_equal(silhouette_distance(m) <= width, band)


def test_mean_by_silhouette_distance_by_hand():
    # A 30-px square with a 25-px margin: ring k from the edge (either side) at
    # distance k.
    m = np.zeros((80, 80), bool)
    m[25:55, 25:55] = True
    d = silhouette_distance(m)
    assert d[25, 25] == 1 and d[24, 30] == 1 and d[27, 30] == 3 and d[40, 40] == 15
    err = d.astype(float)
    got = mean_by_silhouette_distance(err, m, m)
    assert got["0-2"] == pytest.approx(1.5, abs=0.1)
    assert got["5-10"] is not None and 5 < got["5-10"] <= 10
    assert got[">20"] is None  # no object pixel is 21 px inside a 30-px square
    bg = mean_by_silhouette_distance(err, ~m, m)
    assert bg[">20"] is not None and bg[">20"] > 20


def test_split_by_silhouette_distance_parts_add_up_to_the_mean():
    # The 30-px square of the test above, error 1 in the 2-px band and 0
    # inside: the band holds all of the mean, in proportion to its pixels.
    m = np.zeros((80, 80), bool)
    m[25:55, 25:55] = True
    d = silhouette_distance(m)
    err = (d <= 2).astype(float)
    means, parts = split_by_silhouette_distance(err, m, m)
    assert means == mean_by_silhouette_distance(err, m, m)
    assert parts["0-2"] == pytest.approx((30 * 30 - 26 * 26) / (30 * 30))
    assert parts["2-5"] == parts[">20"] == 0.0  # an empty band adds nothing
    assert sum(parts.values()) == pytest.approx(err[m].mean())
    empty_means, empty_parts = split_by_silhouette_distance(err, np.zeros_like(m), m)
    assert set(empty_parts.values()) == set(empty_means.values()) == {None}


def test_coverage_mismatch():
    a = np.array([[True, True], [False, False]])
    b = np.array([[True, False], [True, False]])
    assert coverage_mismatch(a, b) == (2, 0.5)
    assert coverage_mismatch(np.zeros((0, 3), bool), np.zeros((0, 3), bool)) == (0, 0.0)


# --- cells -----------------------------------------------------------------------

def test_hole_pixels_by_hand():
    cells = np.array([[-1, 0, 1], [2, 2, -1]])
    marked = np.array([True, False, True, False])
    holes, pct = hole_pixels(cells, marked)
    np.testing.assert_array_equal(holes, [[False, False, True], [False, False, False]])
    assert pct == pytest.approx(100 / 4)
    holes, pct = hole_pixels(np.full((2, 2), -1), marked)
    assert not holes.any() and pct == 0.0


def test_set_metrics_by_hand():
    exact = [3, 5, 5, 7, -1]
    marked = np.zeros(10, bool)
    marked[[5, 7, 8, 9]] = True
    assert set_metrics(exact, marked) == {"missed": 1, "overdraw": 2, "marked": 4, "exact": 3}
    assert set_metrics([], []) == {"missed": 0, "overdraw": 0, "marked": 0, "exact": 0}
    assert set_metrics(np.array([1, 2], np.uint32), [2, 2, -1]) == {
        "missed": 1, "overdraw": 0, "marked": 1, "exact": 2}


# --- bad input -------------------------------------------------------------------

def test_bad_input_messages():
    img = np.zeros((2, 2, 3))
    with pytest.raises(VizlfError, match="encoding: expected one of linear, srgb, srgb8"):
        delta_e_2000(img, img, encoding="rgb")
    with pytest.raises(VizlfError, match="rgb_a: expected a numeric array"):
        delta_e_2000([["x"]], img)
    with pytest.raises(VizlfError, match=r"rgb_b: expected an \(h, w, 3\) image"):
        delta_e_2000(img, np.zeros((2, 2)))
    with pytest.raises(VizlfError, match="rgb_a and rgb_b: shapes differ"):
        delta_e_2000(img, np.zeros((2, 3, 3)))
    with pytest.raises(VizlfError, match=r"mask: expected a bool array of shape \(2, 2\)"):
        delta_e_2000(img, img, np.ones((2, 2), int))
    with pytest.raises(VizlfError, match="peak: expected a finite positive number"):
        psnr(img, img, peak=0)
    with pytest.raises(VizlfError, match=r"a: expected an \(h, w\) or \(h, w, c\) image"):
        psnr(np.zeros(3), np.zeros(3))
    with pytest.raises(VizlfError, match="n_a: expected a numeric array"):
        angular_error_deg("abc", img)
    with pytest.raises(VizlfError, match=r"n_b: expected an \(h, w, 3\) array"):
        angular_error_deg(img, np.zeros((2, 2, 2)))
    with pytest.raises(VizlfError, match="scale: expected a finite positive number"):
        relative_point_error(img, img, float("inf"))
    with pytest.raises(VizlfError, match="object_mask: expected an \\(h, w\\) bool array"):
        silhouette_band(np.zeros((2, 2), int), 1)
    with pytest.raises(VizlfError, match="width_px: expected a non-negative integer"):
        silhouette_band(np.zeros((2, 2), bool), -1)
    with pytest.raises(VizlfError, match="width_px: expected a non-negative integer"):
        silhouette_band(np.zeros((2, 2), bool), 1.5)
    with pytest.raises(VizlfError, match="mask_a and mask_b: shapes differ"):
        coverage_mismatch(np.zeros((2, 2), bool), np.zeros((2, 1), bool))
    with pytest.raises(VizlfError, match="exact_cell_image: expected an \\(h, w\\) integer"):
        hole_pixels(np.zeros((2, 2)), np.zeros(3, bool))
    with pytest.raises(VizlfError, match="marked: expected a 1-D bool array"):
        hole_pixels(np.zeros((2, 2), int), np.zeros(3, int))
    with pytest.raises(VizlfError, match=r"cell ids must be in \[-1, 2\], got \[-2, 3\]"):
        hole_pixels(np.array([[-2, 3]]), np.zeros(3, bool))
    with pytest.raises(VizlfError, match="marked_cells: expected integer cell ids or a bool"):
        set_metrics([1], [1.5])


@settings(max_examples=40, deadline=None)
@given(FLOAT16_ARRAY, FLOAT16_ARRAY)
def test_every_metric_is_finite_on_float16_inputs(a, b):
    for stats in (delta_e_2000(a, b), angular_error_deg(a, b),
                  relative_point_error(a, b, 1.0)):
        assert np.all(np.isfinite(stats.per_pixel))
        assert np.isfinite(stats.mean) and np.isfinite(stats.p95)
    assert np.isfinite(psnr(a, b))
