"""PENDING (not collected): bugs found in vizlf/raycast.py.

BUG raycast-1 -- ``RayCaster.cast`` and ``reference_cast`` miss every ray
whose direction is longer than ~1e154: ``|d|`` overflows to inf (in
``_clip_kernel`` and ``_unit_rows``), the unit direction becomes (0, 0, 0)
and the ray is dead.  Input: origin (0, 0, 5), direction (0, 0, -1e300)
towards the unit box -> miss; with (0, 0, -1) -> hit at t = 4.5.
Expected: the documented contract casts ``origins + t * unit(directions)``
for any finite non-zero direction; fix: divide by the max-abs component
before taking the norm.

BUG raycast-2 -- ``reference_cast`` (the float64 reference that tests
compare Embree with) is not watertight: a ray aimed exactly at a vertex or
edge shared by interior triangles of a 4x4 grid quad of side 2e-4 (scale
1e-4) misses (``hit`` False for 1 of 49 rays) while Embree hits all.
Expected: a ray through an interior edge hits one of the triangles sharing
it; fix: accept ``u, w >= -eps`` and ``u + w <= 1 + eps`` with eps ~1e-12
(relative), keeping the nearest.

Run with ``pytest tests/hard_cases/pending_raycast.py``.
"""

import numpy as np
import pytest

from vizlf.raycast import RayCaster, reference_cast

from .conftest import analytic_meshes
from .test_raycast_hard import grid_quad


@pytest.mark.parametrize("engine", ["embree", "reference"])
def test_huge_direction_hits_like_a_unit_one(engine):
    meshes = analytic_meshes(1.0)
    cast = (RayCaster(meshes, threads=1).cast if engine == "embree"
            else lambda o, d: reference_cast(meshes, o, d))
    o = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 5.0]])
    d = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1e300]])
    h = cast(o, d)
    assert h.hit[0] and h.hit[1]
    np.testing.assert_allclose(h.t[1], h.t[0])


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_reference_is_watertight_on_interior_edges(scale):
    mesh = grid_quad(4, scale)
    v, f = mesh.vertices, mesh.faces
    targets = [v[np.all(np.abs(v[:, :2]) < 0.99 * scale, axis=1)]]
    for a, b in ((0, 1), (1, 2), (2, 0)):
        mid = 0.5 * (v[f[:, a]] + v[f[:, b]])
        targets.append(mid[np.all(np.abs(mid[:, :2]) < 0.99 * scale, axis=1)])
    targets = np.concatenate(targets)
    o = np.broadcast_to(np.array([0.13, -0.21, 3.0]) * scale, targets.shape).copy()
    h = reference_cast([mesh], o, targets - o)
    assert h.hit.all()
