"""PENDING (not collected): bugs found in vizlf/lightfield.py.

(Bug lightfield-1, cameras looking away from the field, was fixed; its test
is in test_normals_hard.py.)

Run with ``pytest tests/hard_cases/pending_lightfield.py``.
"""

import numpy as np
import pytest


# BUG lightfield-2 -- ``build_lightfield`` has no memory limit: a plan of
# 1000x1000 uv x 1000x1000 st (A0: 2,794 GiB of radiance, as
# ``plan.total_bytes`` already knows) goes straight to ``np.zeros`` and
# fails with numpy's MemoryError (or, for sizes that fit in virtual memory
# but not in RAM, starts swapping).  The prefilter has the same hole: k = 100
# puts k**4 = 1e8 lines of a single sample in one chunk (several GB of
# float64 lines, not run here).  Expected: as for the visibility field,
# a ``memory_limit`` (scene key, e.g. ``fields.lightfield.memory_limit_mib``)
# checked before allocating, raising MemoryLimitError with the estimate.

def test_lightfield_build_is_refused_before_allocating():
    from vizlf._validation import MemoryLimitError
    from vizlf.lightfield import build_lightfield, plan_lightfield
    from vizlf.shading import Material

    from .conftest import analytic_meshes, front_twoplane

    tp = front_twoplane(uv_res=(1000, 1000), st_res=(1000, 1000))
    mat = Material(np.ones(3))
    plan = plan_lightfield(tp, [mat, mat], [], methods=["A0"])
    with pytest.raises(MemoryLimitError, match="GiB|MiB"):
        build_lightfield(plan, list(analytic_meshes(1.0)))


# BUG lightfield-3 -- depth is stored as float32 *distance from the uv
# plane*: with the uv plane 1e6 away (the thesis's "at infinity" placement,
# one of the hard cases) it has about 0.06 units of resolution, so
# on an exact plane (quad at z = 0, st at z = 0.5, 8 x 8 units) A2.2 with
# uvst puts intersections up to 0.024 units off and approximated normals up
# to 3.8 degrees off; with uv 3.5 away the errors are 1.6e-7 and 3e-5
# degrees.  Expected: accuracy independent of the uv distance -- e.g. store
# the signed distance from the sample's st point (small numbers near the
# object), or float64.

@pytest.mark.parametrize("uv_distance", [1e3, 1e6])
def test_far_uv_plane_keeps_intersections_exact(uv_distance):
    from .test_normals_hard import camera, field, light
    from vizlf.relighting import relight

    lf, illum = field(1.0, "plane", uv_distance=uv_distance)
    cam = camera(1.0)
    res = relight("A2.2", lf, cam, [light(1.0)], illum, filter="uvst")
    m = res.mask
    o, d, _ = cam.rays(1)
    t = -o[:, 2] / d[:, 2]
    exact = (o + t[:, None] * d).reshape(res.point.shape)
    assert np.abs(res.point[m] - exact[m]).max() <= 1e-5
    assert np.abs(res.normal[m] - [0.0, 0.0, 1.0]).max() <= 1e-4


# BUG lightfield-4 -- ``neighbours`` (public: "weights summing to 1",
# borders clamped) breaks for coordinates far outside the field or not
# finite: with shape (2, 2, 2, 2) and filter uvst, u = 1e19 or 1e300 gives
# weights summing to 0 (the float floor overflows the int index before the
# clamp), and u = inf or nan gives NaN weights, which ``blend`` turns into
# NaN values.  Callers inside vizlf pass in-range coordinates today, but the
# function is public.  Expected: any finite coordinate is clamped (weights
# sum to 1); non-finite coordinates are rejected with a VizlfError.

@pytest.mark.parametrize("u", [1e19, 1e300, -1e300])
def test_far_coordinates_are_clamped(u):
    from vizlf.lightfield import neighbours

    _, w = neighbours(np.array([[u, 0.5, 0.5, 0.5]]), (2, 2, 2, 2), "uvst")
    np.testing.assert_allclose(w.sum(axis=1), 1.0)


@pytest.mark.parametrize("u", [np.inf, np.nan])
def test_non_finite_coordinates_are_rejected(u):
    from vizlf._validation import VizlfError
    from vizlf.lightfield import neighbours

    with pytest.raises(VizlfError):
        neighbours(np.array([[u, 0.5, 0.5, 0.5]]), (2, 2, 2, 2), "uvst")


# BUG lightfield-5 -- ``blend(values, idx, w)`` (public) does not check that
# ``idx`` indexes ``values``: the compiled kernel reads out of bounds, giving
# garbage (NaN pixels were seen through a mismatched stored
# parameterization, store-1) or a segmentation fault.  Input: values (4, 3),
# idx [[10**7, 3]], w [[0.5, 0.5]] -> the process dies (SIGSEGV).  Expected:
# a VizlfError "idx: sample indices must be in [0, 4), got 10000000" (one
# min/max per call).  Run in a child process.

BLEND = r"""
import numpy as np
from vizlf._validation import VizlfError
from vizlf.lightfield import blend
try:
    blend(np.ones((4, 3)), np.array([[10**7, 3]]), np.array([[0.5, 0.5]]))
except VizlfError as exc:
    print("refused:", exc)
"""


def test_blend_checks_its_indices():
    import os
    import subprocess
    import sys

    from .conftest import ROOT

    proc = subprocess.run([sys.executable, "-c", BLEND], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=120)
    assert proc.returncode == 0 and "refused:" in proc.stdout, proc.returncode
