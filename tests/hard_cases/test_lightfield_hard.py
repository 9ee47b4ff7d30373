"""Extended light field build and resampling at the edges.

Defined results: stored arrays are finite (empty samples hold
``DEPTH_EMPTY``, zero normals, coverage 0); HDR radiance never exceeds
``FLOAT16_MAX``; ``neighbours`` gives indices inside the field and
non-negative weights summing to 1 for any coordinate in the field
(borders clamp); ``view_of`` equals the numpy reference
``TwoPlane.ray_coords`` on ``camera.rays(1)`` for hard cameras (rays, not
lines: a camera looking away sees nothing); every resampled channel is
finite.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.geometry.camera import Camera
from vizlf.lightfield import (DEPTH_EMPTY, build_lightfield, neighbours, plan_lightfield,
                              resample_channel, view_of)
from vizlf.shading import FLOAT16_MAX, Light, Material
from vizlf.vocabulary import CHANNELS

from tests._support import analytic_meshes, finite, front_twoplane

MAT = Material(np.array([0.8, 0.6, 0.4]), ka=0.1, kd=0.7, ks=0.4, e=1000.0)


def capture(scale, intensity=1.0):
    return Light("point", np.full(3, intensity), np.array([1.0, 2.0, 3.0]) * scale,
                 np.zeros(3), np.full(3, 0.1), (0.0, 0.0, 1.0 / scale ** 2),
                 role="capture")


@functools.cache
def lightfield(scale=1.0, uv_distance=10.0, hdr=False, intensity=1.0, prefilter=2):
    meshes = list(analytic_meshes(scale))
    tp = front_twoplane(scale, uv_distance=uv_distance, uv_res=(3, 3), st_res=(5, 5),
                        uv_size=30.0 * max(1.0, uv_distance / 10.0))
    plan = plan_lightfield(tp, [MAT, MAT], [capture(scale, intensity)],
                           methods=("A0", "A1.2", "A2.3"), hdr=hdr, prefilter=prefilter,
                           extra_channels=CHANNELS, scene_size=1.7 * scale)
    return build_lightfield(plan, meshes)


@pytest.mark.parametrize("scale, uv_distance", [(1e-4, 10.0), (1.0, 10.0), (1e4, 10.0),
                                                (1.0, 1e6)])
def test_stored_channels_are_finite_with_defined_empties(scale, uv_distance):
    lf = lightfield(scale, uv_distance)
    ch = lf.channels
    for name, a in ch.items():
        assert finite(a), name
    empty = ch["coverage"] == 0
    assert empty.any() and (~empty).any()
    assert np.all(ch["depth"][empty] == np.float32(DEPTH_EMPTY))
    assert np.all(ch["depth"][~empty] < DEPTH_EMPTY)
    assert np.all(ch["normal"][empty] == 0) and np.all(ch["object"][empty] == -1)
    n = ch["normal"][~empty].astype(float)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 127, rtol=0.02)
    # Depths of hits lie within the scene's reach from the uv plane.
    d = ch["depth"][~empty].astype(float)
    assert np.all(np.abs(d) < (uv_distance + 5.0) * 2 * scale)


def test_hdr_radiance_near_the_float16_limit_is_clipped_not_inf():
    lf = lightfield(hdr=True, intensity=1e9)
    rad = lf.channels["radiance"]
    assert rad.dtype == np.float16
    assert finite(rad)
    assert rad.astype(float).max() == FLOAT16_MAX


@settings(deadline=None, max_examples=120)
@given(c=st.tuples(*[st.one_of(st.floats(0, 1, exclude_max=True),
                               st.sampled_from([0.0, 0.5, 1 - 1e-16, 5e-324]))] * 4),
       shape=st.tuples(*[st.integers(1, 4)] * 4),
       filt=st.sampled_from(["none", "uv", "st", "uvst"]))
def test_neighbours_stay_inside_and_weights_sum_to_one(c, shape, filt):
    coords = np.array([c]) * np.array(shape)
    idx, w = neighbours(coords, shape, filt)
    assert np.all((idx >= 0) & (idx < np.prod(shape)))
    assert np.all(w >= 0) and finite(w)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)


def hard_cameras(tp):
    st_c, uv_c = tp.st.centre, tp.uv.centre
    return [Camera.create(st_c + (0.1, 0, 0), st_c - (0, 0, 1), size=(12, 10)),
            Camera.create(uv_c, st_c, size=(12, 10)),
            Camera.create(uv_c + (0, 0, 5), st_c, size=(12, 10)),
            Camera.create(st_c + (-5, 0, 1e-9), st_c + (0, 0, 1e-9), size=(12, 10)),
            Camera.create(0.5 * (st_c + uv_c), st_c, size=(1, 1)),
            Camera.create((0.2, 0.1, 4.0), (0, 0, 0), size=(12, 10)),
            Camera.create(st_c + (0, 0, 1), st_c + (0, 0, 5), size=(12, 10))]


@pytest.mark.parametrize("k", range(7))
def test_view_equals_ray_coords_and_channels_are_finite(k):

    lf = lightfield()
    cam = hard_cameras(lf.twoplane)[k]
    view = view_of(lf.twoplane, cam)
    o, d, _ = cam.rays(1)
    coords, valid = lf.twoplane.ray_coords(o, d)
    if k == 6:  # looking away from the field (bug lightfield-1, fixed)
        assert not valid.any()
    np.testing.assert_array_equal(view.inside, valid)
    np.testing.assert_allclose(view.coords, coords[valid], atol=1e-9)
    for filt in ("none", "uv", "st", "uvst"):
        for ch in CHANNELS:
            values, ok = resample_channel(lf, view, ch, filt)
            assert finite(values), (ch, filt)
            assert values.shape[0] == ok.shape[0] == len(view.sel)


@pytest.mark.parametrize("scale, uv_distance", [(1e-4, 10.0), (1.0, 10.0), (1e4, 10.0),
                                                (1.0, 1e6)])
def test_depth_agrees_with_the_float64_reference(scale, uv_distance):
    """Point sampling (k = 1): each sample's depth is the distance from its
    uv point to the first hit along its centre line, as the float64 numpy
    intersector finds it (to float32 precision)."""
    from vizlf.geometry.raycast import reference_cast

    lf = lightfield(scale, uv_distance, prefilter=1)
    o, d = lf.centre_lines()
    h = reference_cast(list(analytic_meshes(scale)), o - 20 * scale * d, d)
    hit = ~lf.empty()
    depth = lf.uv_depth()
    assert np.all(np.isfinite(lf.channels["depth"]))
    assert np.mean(hit != h.hit) <= 0.02
    both = hit & h.hit
    assert both.sum() > 10
    np.testing.assert_allclose(depth[both], h.t[both] - 20 * scale,
                               rtol=1e-6, atol=1e-6 * scale)


# Bug lightfield-4 (fixed): far coordinates gave weights summing to 0 and
# non-finite ones NaN weights.
@pytest.mark.parametrize("u", [1e19, 1e300, -1e300])
def test_far_coordinates_are_clamped(u):
    from vizlf.lightfield import neighbours

    _, w = neighbours(np.array([[u, 0.5, 0.5, 0.5]]), (2, 2, 2, 2), "uvst")
    np.testing.assert_allclose(w.sum(axis=1), 1.0)


@pytest.mark.parametrize("u", [np.inf, np.nan])
def test_non_finite_coordinates_are_rejected(u):
    from vizlf.errors import VizlfError
    from vizlf.lightfield import neighbours

    with pytest.raises(VizlfError):
        neighbours(np.array([[u, 0.5, 0.5, 0.5]]), (2, 2, 2, 2), "uvst")


# Bug lightfield-5 (fixed): blend read out of bounds (a segfault).
BLEND = r"""
import numpy as np
from vizlf.errors import VizlfError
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

    from tests._support import ROOT

    proc = subprocess.run([sys.executable, "-c", BLEND], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=120)
    assert proc.returncode == 0 and "refused:" in proc.stdout, proc.returncode
