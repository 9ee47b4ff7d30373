"""Image metrics on hostile images: NaN, inf, denormal, float16 limits,
1x1 and empty masks.

Defined results (``vizlf.evaluation.metrics`` docstring): every statistic is finite;
an empty mask gives 0.0 (errors) or ``PSNR_CAP_DB`` with ``count == 0``;
identical images give 0 error and the PSNR cap; a zero or non-finite normal
gives ``ZERO_VECTOR_ANGLE_DEG``; point errors are capped at
``RELATIVE_ERROR_CAP``.  Float64 references: PSNR from its definition,
angles from ``arccos`` where that is well conditioned.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vizlf.evaluation import metrics as MT

from tests._support import finite

HOSTILE = [np.nan, np.inf, -np.inf, 0.0, 5e-324, -5e-324, 1e-310, 65504.0, 6.1e-5,
           1.0, -1.0, 1e308, -1e308, 0.5]
pixel = st.one_of(st.sampled_from(HOSTILE), st.floats(allow_nan=True,
                                                      allow_infinity=True))


def images(c):
    return hnp.arrays(np.float64, st.tuples(st.integers(1, 3), st.integers(1, 3),
                                            st.just(c)), elements=pixel)


@settings(deadline=None, max_examples=60)
@given(a=images(3), data=st.data())
def test_every_metric_is_finite_on_hostile_values(a, data):
    b = data.draw(hnp.arrays(np.float64, a.shape, elements=pixel))
    mask = data.draw(hnp.arrays(np.bool_, a.shape[:2]))
    for enc in ("linear", "srgb"):
        s = MT.delta_e_2000(a, b, mask, encoding=enc)
        assert finite(s.per_pixel, s.mean, s.p95) and s.count == mask.sum()
    assert np.isfinite(MT.psnr(a, b, mask))
    s = MT.angular_error_deg(a, b, mask)
    assert finite(s.per_pixel) and 0 <= s.mean <= 180 and s.p95 <= 180
    s = MT.relative_point_error(a, b, 1e-300, mask)
    assert finite(s.per_pixel) and s.mean <= MT.RELATIVE_ERROR_CAP


@pytest.mark.parametrize("shape", [(1, 1), (4, 5)])
def test_empty_masks_have_defined_statistics(shape):
    a = np.random.default_rng(0).uniform(0, 1, shape + (3,))
    none = np.zeros(shape, bool)
    for s in (MT.delta_e_2000(a, a * 0.5, none), MT.angular_error_deg(a, a + 1, none),
              MT.relative_point_error(a, a + 1, 1.0, none)):
        assert (s.mean, s.p95, s.count) == (0.0, 0.0, 0)
        assert np.all(s.per_pixel == 0.0)
    assert MT.psnr(a, a * 0.5, none) == MT.PSNR_CAP_DB


def test_identical_images():
    a = np.random.default_rng(1).uniform(0, 1, (3, 4, 3))
    assert MT.psnr(a, a) == MT.PSNR_CAP_DB
    assert MT.delta_e_2000(a, a).mean == 0.0
    assert MT.angular_error_deg(a, a).mean == pytest.approx(0.0, abs=1e-6)


@settings(deadline=None, max_examples=60)
@given(a=hnp.arrays(np.float64, (2, 3, 3), elements=st.floats(0, 1)),
       b=hnp.arrays(np.float64, (2, 3, 3), elements=st.floats(0, 1)))
def test_psnr_agrees_with_its_definition(a, b):
    mse = np.mean((a - b) ** 2)
    want = MT.PSNR_CAP_DB if mse == 0 else min(10 * np.log10(1.0 / mse), MT.PSNR_CAP_DB)
    assert MT.psnr(a, b) == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_psnr_of_float16_limit_images_is_finite_and_right():
    a = np.full((1, 1, 3), 65504.0)
    b = np.zeros((1, 1, 3))
    assert MT.psnr(a, b, peak=65504.0) == pytest.approx(0.0, abs=1e-9)
    assert MT.psnr(np.full((1, 1), 1e308), np.full((1, 1), -1e308)) < -600


@settings(deadline=None, max_examples=60)
@given(theta=st.floats(1e-3, 179.0), scale=st.sampled_from([1e-300, 1e-150, 1.0, 1e150,
                                                            1e300]))
def test_angles_at_every_vector_length(theta, scale):
    t = np.radians(theta)
    a = np.array([[[1.0, 0.0, 0.0]]]) * scale
    b = np.array([[[np.cos(t), np.sin(t), 0.0]]]) * scale * 3
    assert MT.angular_error_deg(a, b).mean == pytest.approx(theta, rel=1e-9)


def test_tiny_angles_are_resolved():
    a = np.array([[[1.0, 0.0, 0.0]]])
    b = np.array([[[1.0, 1e-12, 0.0]]])
    assert MT.angular_error_deg(a, b).mean == pytest.approx(np.degrees(1e-12), rel=1e-6)


@pytest.mark.parametrize("vec", [(0, 0, 0), (np.nan, 0, 1), (np.inf, 0, 0)])
def test_undefined_normals_count_as_the_worst_case(vec):
    a = np.array([[vec]], float)
    b = np.array([[[0.0, 0.0, 1.0]]])
    assert MT.angular_error_deg(a, b).mean == MT.ZERO_VECTOR_ANGLE_DEG


def test_point_errors_are_capped():
    a = np.array([[[1e308, 0, 0]]])
    b = np.array([[[-1e308, 0, 0]]])
    assert MT.relative_point_error(a, b, 1e-300).mean == MT.RELATIVE_ERROR_CAP
    assert MT.relative_point_error(a * np.nan, b, 1.0).mean == MT.RELATIVE_ERROR_CAP
    np.testing.assert_allclose(
        MT.relative_point_error(np.array([[[5e-324, 0, 0]]]), np.zeros((1, 1, 3)),
                                5e-324).mean, 1.0)


@pytest.mark.parametrize("call, match", [
    (lambda: MT.psnr(np.zeros((2, 2)), np.zeros((2, 3))), "same shape|shape"),
    (lambda: MT.psnr(np.zeros((2, 2)), np.zeros((2, 2)), peak=0.0), "peak"),
    (lambda: MT.relative_point_error(np.zeros((1, 1, 3)), np.zeros((1, 1, 3)), -1.0),
     "scale"),
    (lambda: MT.delta_e_2000(np.zeros((1, 1, 3)), np.zeros((1, 1, 3)), encoding="xyz"),
     "encoding"),
    (lambda: MT.silhouette_band(np.zeros((2, 2), bool), -1), "width_px"),
    (lambda: MT.hole_pixels(np.full((1, 1), 5), np.zeros(3, bool)), "exact_cell_image"),
])
def test_bad_arguments_are_vizlf_errors(call, match):
    from vizlf.errors import VizlfError
    with pytest.raises(VizlfError, match=match):
        call()


def test_one_pixel_silhouette_and_holes():
    band, interior = MT.silhouette_band(np.ones((1, 1), bool), 3)
    assert not band.any() and interior.all()
    holes, pct = MT.hole_pixels(np.full((1, 1), -1), np.zeros(1, bool))
    assert not holes.any() and pct == 0.0
    assert MT.coverage_mismatch(np.ones((1, 1), bool), np.zeros((1, 1), bool)) == (1, 1.0)


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.int64])
def test_integer_images_do_not_wrap_around(dtype):
    """Differences of integer images are taken in float (no modular
    arithmetic): black against white is 0 dB and ΔE 100."""
    info = np.iinfo(dtype)
    a = np.full((2, 2, 3), max(info.min, 0), dtype)
    b = np.full((2, 2, 3), min(info.max, 255), dtype)
    peak = float(b.flat[0]) - float(a.flat[0])
    assert MT.psnr(a, b, peak=peak) == pytest.approx(0.0, abs=1e-9)
    assert MT.psnr(b, a, peak=peak) == pytest.approx(0.0, abs=1e-9)
    if dtype == np.uint8:
        assert MT.delta_e_2000(a, b, encoding="srgb8").mean == pytest.approx(100.0, abs=1e-3)
    v = np.array([[[info.min, 0, 0]]], dtype)
    w = np.array([[[info.max, 0, 0]]], dtype)
    assert MT.relative_point_error(v, w, 1.0).mean == min(float(info.max) - float(info.min),
                                                          MT.RELATIVE_ERROR_CAP)
