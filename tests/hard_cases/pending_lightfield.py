"""PENDING (not collected): bugs found in vizlf/lightfield.py.

(Bugs lightfield-1, -2, -4 and -5 were fixed; their tests are in the
suite.)

Run with ``pytest tests/hard_cases/pending_lightfield.py``.
"""

import numpy as np
import pytest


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
