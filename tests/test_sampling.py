"""Plenoptic-sampling prediction (Chai et al. 2000) against its analytic
formula on two-plane scenes at known depths."""

import math

import numpy as np
import pytest

from vizlf.errors import VizlfError
from vizlf.geometry.twoplane import Rectangle, TwoPlane
from vizlf.lightfield import build_lightfield, plan_lightfield
from vizlf.lightfield.sampling import (box_depth_range, field_depth_range,
                                       optimal_focal_depth, plenoptic_sampling)
from vizlf.shading import Material

from tests._support import quad


def slab(uv_res=(6, 6), st_res=(20, 20)):
    # uv at z = 10 facing +z (toward the viewers, away from st), st at z = 2.
    uv = Rectangle.create((0, 0, 10.0), (0, 0, 1), (0, 1, 0), 6.0, 6.0, uv_res)
    st = Rectangle.create((0, 0, 2.0), (0, 0, 1), (0, 1, 0), 4.0, 4.0, st_res)
    return TwoPlane(uv, st, "slab")


def test_two_planes_at_known_depths_match_the_formula():
    # Two quads at z = 1 (9 from uv) and z = -2 (12 from uv), each covering
    # half of st: the depth channel holds exactly these two depths.
    tp = slab()
    meshes = [quad(-9, 0, -9, 9, 1.0, "near"), quad(0, 9, -9, 9, -2.0, "far")]
    mat = Material(np.array([0.5, 0.5, 0.5]))
    lf = build_lightfield(plan_lightfield(tp, [mat, mat], [], methods=["A2.2"]), meshes)
    z0, z1 = field_depth_range(lf)
    assert z0 == pytest.approx(9.0, abs=1e-5) and z1 == pytest.approx(12.0, abs=1e-5)
    pred = plenoptic_sampling(tp, z0, z1, pixel_spacing=0.01, source="depth channel")
    D, dst = 8.0, 4.0 / 20
    assert pred.slab == pytest.approx(D)
    assert pred.z_opt == pytest.approx(2 * 9 * 12 / (9 + 12), rel=1e-6)
    assert pred.uv_spacing_max == pytest.approx(2 * dst / (D * (1 / 9 - 1 / 12)), rel=1e-6)
    # 1.8 allowed (0.4 / (8 / 36)), 1.0 used: above the prediction.
    assert pred.uv_spacing_max == pytest.approx(1.8)
    assert pred.uv_spacing == 1.0 and pred.sufficient
    assert pred.uv_resolution_needed == (4, 4)  # ceil(6 / 1.8)
    # A pixel coarser than the st samples sets the step instead.
    coarse = plenoptic_sampling(tp, 9.0, 12.0, pixel_spacing=0.5)
    assert coarse.uv_spacing_max == pytest.approx(2 * 0.5 / (D * (1 / 9 - 1 / 12)))
    # Too few uv samples for a deeper scene: below the prediction.
    deep = plenoptic_sampling(tp, 3.0, 12.0)
    assert not deep.sufficient and "below the prediction" in deep.describe()
    assert pred.to_dict()["sufficient"] is True
    # st: 0.2-wide samples against a 0.01 pixel footprint, 20 pixels per
    # sample (magnified); a 0.5 footprint is coarser than the samples.
    assert pred.st_magnification == pytest.approx(20.0)
    assert pred.to_dict()["st_magnification"] == pytest.approx(20.0)
    assert "st 20x20: one sample spans 20 pixels, the image is magnified" in pred.describe()
    assert coarse.st_magnification == pytest.approx(0.4)
    assert "st interpolation adds no visible blur" in coarse.describe()
    assert deep.st_magnification is None and "magnification unknown" in deep.describe()


def test_bounding_box_range_and_a_single_depth():
    tp = slab()
    assert box_depth_range(tp, (-1, -1, -2), (1, 1, 1)) == (9.0, 12.0)
    flat = plenoptic_sampling(tp, 9.0, 9.0)
    assert math.isinf(flat.uv_spacing_max) and flat.sufficient and flat.z_opt == 9.0
    assert flat.to_dict()["uv_spacing_max"] is None
    assert optimal_focal_depth(1.0, 3.0) == pytest.approx(1.5)


@pytest.mark.parametrize("args, message", [
    ((0.0, 5.0), r"z_min: expected a finite positive number, got 0"),
    ((-1.0, 5.0), r"z_min: expected a finite positive number"),
    ((5.0, 4.0), r"z_max: expected at least z_min = 5, got 4"),
])
def test_bad_depth_ranges_are_refused(args, message):
    with pytest.raises(VizlfError, match=message):
        plenoptic_sampling(slab(), *args)


def test_pixel_spacing_and_empty_fields_are_checked():
    with pytest.raises(VizlfError, match=r"pixel_spacing: expected a finite non-negative"):
        plenoptic_sampling(slab(), 9.0, 12.0, pixel_spacing=-1.0)
    tp = slab()
    mat = Material(np.array([0.5, 0.5, 0.5]))
    lf = build_lightfield(plan_lightfield(tp, [mat], [], methods=["A2.2"]),
                          [quad(50, 51, 50, 51, 0.0)])
    with pytest.raises(VizlfError, match=r"depth: every sample of the light field is empty"):
        field_depth_range(lf)
