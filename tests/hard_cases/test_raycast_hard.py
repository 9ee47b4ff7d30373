"""Embree ray casting against the float64 numpy reference on hard rays.

Defined results: misses are ``t = -1``, ids -1, zero vectors; every field of
``Hits`` is finite; Embree agrees with ``reference_cast`` on hit/miss and on
``t`` within 1e-6 of the scene size for rays that are not exactly on a
silhouette, at scene scales 1e-4..1e4 and from origins 1e6 scene sizes
away; rays exactly through interior edges and vertices of a surface always
hit in both engines (watertight); an origin on the surface hits at t = 0;
a zero direction misses, any other (denormal to 1e300 long) is a direction.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.geometry import mesh as M
from vizlf.errors import GeometryError
from vizlf.geometry.raycast import RayCaster, reference_cast

from tests._support import analytic_meshes, finite

SCALES = [1e-4, 1.0, 1e4]


@functools.cache
def caster(scale):
    return RayCaster(analytic_meshes(scale), threads=2, chunk=64)


def grid_quad(n=4, scale=1.0):
    """An n x n grid of squares (two triangles each) in z = 0, side 2."""
    a = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(a, a, indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1) * scale
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    p = (i * (n + 1) + j).ravel()
    f = np.concatenate([np.stack([p, p + n + 1, p + n + 2], 1),
                        np.stack([p, p + n + 2, p + 1], 1)])
    return M.Mesh(v, f.astype(np.int32), "grid")


def all_finite(h):
    return finite(h.t, h.point, h.geom_normal, h.shading_normal, h.bary)


def agree(a, b, scale, tol=1e-6):
    assert np.array_equal(a.hit, b.hit)
    np.testing.assert_allclose(a.t[a.hit], b.t[b.hit], atol=tol * scale)
    np.testing.assert_array_equal(a.object_id, b.object_id)


@pytest.mark.parametrize("scale", SCALES)
@settings(deadline=None, max_examples=25)
@given(seed=st.integers(0, 2**31 - 1),
       far=st.sampled_from([0.0, 1e3, 1e6]))
def test_embree_agrees_with_the_float64_reference(scale, seed, far):
    """Random rays aimed into the scene, from nearby or 1e6 sizes away."""
    rng = np.random.default_rng(seed)
    o = rng.uniform(-3, 3, (64, 3)) * scale
    o[:, 2] = 5 * scale
    d = rng.uniform(-1, 1, (64, 3)) * scale - o
    o = o - far * scale * d / np.linalg.norm(d, axis=1, keepdims=True)
    meshes = analytic_meshes(scale)
    a = caster(scale).cast(o, d)
    b = reference_cast(meshes, o, d)
    assert all_finite(a) and all_finite(b)
    # Rays within a hair of a silhouette may legitimately differ: skip those
    # (both engines agree on rays whose hit is well inside a triangle).
    inner = (np.minimum(b.bary.min(1), 1 - b.bary.sum(1)) > 1e-4) | ~b.hit
    inner &= (np.minimum(a.bary.min(1), 1 - a.bary.sum(1)) > 1e-4) | ~a.hit
    agree(type(a)(*[x[inner] for x in (a.hit, a.t, a.object_id, a.tri_id, a.point,
                                        a.geom_normal, a.shading_normal, a.bary)]),
          type(b)(*[x[inner] for x in (b.hit, b.t, b.object_id, b.tri_id, b.point,
                                        b.geom_normal, b.shading_normal, b.bary)]),
          scale)


@pytest.mark.parametrize("scale", SCALES)
def test_rays_through_interior_edges_and_vertices_always_hit(scale):
    mesh = grid_quad(4, scale)
    v, f = mesh.vertices, mesh.faces
    inner = np.all(np.abs(v[:, :2]) < 0.99 * scale, axis=1)
    targets = [v[inner]]
    for a, b in ((0, 1), (1, 2), (2, 0)):
        mid = 0.5 * (v[f[:, a]] + v[f[:, b]])
        targets.append(mid[np.all(np.abs(mid[:, :2]) < 0.99 * scale, axis=1)])
    targets = np.concatenate(targets)
    o = np.broadcast_to(np.array([0.13, -0.21, 3.0]) * scale, targets.shape).copy()
    d = targets - o
    a = RayCaster([mesh], threads=1).cast(o, d)
    b = reference_cast([mesh], o, d)  # bug raycast-2 (fixed): watertight too
    for h in (a, b):
        assert h.hit.all()
        np.testing.assert_allclose(h.t, np.linalg.norm(d, axis=1), rtol=1e-9)
        np.testing.assert_allclose(h.point, targets, atol=1e-9 * scale)


@pytest.mark.parametrize("scale", SCALES)
def test_origins_on_the_surface_hit_at_zero(scale):
    """Origins on vertices and edges of the box, leaving the surface: the
    defined result with ``tnear = 0`` is a hit at t = 0 (no self-miss), and
    with ``tnear`` a hair above 0 the ray goes on."""
    box = analytic_meshes(scale)[0]
    v, f = box.vertices, box.faces
    o = np.concatenate([v, 0.5 * (v[f[:, 0]] + v[f[:, 1]])])
    d = o - np.array([0.01, 0.02, 0.03]) * scale  # outward, from the centre
    for engine in (caster(scale).cast, functools.partial(reference_cast,
                                                         analytic_meshes(scale))):
        h = engine(o, d)
        assert all_finite(h)
        assert h.hit.all() and np.all(np.abs(h.t) <= 1e-9 * scale)
        h2 = engine(o, d, tnear=1e-6 * scale)
        assert all_finite(h2)
        assert not np.any(h2.hit & (h2.object_id == 0))


@pytest.mark.parametrize("scale", SCALES)
def test_grazing_rays_are_finite(scale):
    """Directions within 1e-9 of parallel to the box's top face z = 0.5."""
    eps = np.array([0.0, 1e-9, -1e-9, 1e-12, 1e-15])
    o = np.tile(np.array([-3.0, 0.1, 0.5]) * scale, (len(eps), 1))
    d = np.stack([np.ones_like(eps), np.zeros_like(eps), eps], 1)
    for h in (caster(scale).cast(o, d), reference_cast(analytic_meshes(scale), o, d)):
        assert all_finite(h)
        assert np.all(h.t[~h.hit] == -1.0)


def test_zero_direction_misses_with_finite_placeholders():
    o = np.array([[0.0, 0.0, 5.0]])
    d = np.zeros((1, 3))
    for h in (caster(1.0).cast(o, d), reference_cast(analytic_meshes(1.0), o, d)):
        assert not h.hit.any()
        assert np.all(h.t == -1.0) and np.all(h.object_id == -1) and np.all(h.tri_id == -1)
        assert np.all(h.point == 0.0) and np.all(h.geom_normal == 0.0)
        assert all_finite(h)


@pytest.mark.parametrize("k", [5e-324, 1e-301, 1e-160, 1e160, 1e300])
def test_direction_length_does_not_matter(k):
    """Bug raycast-1 (fixed): huge and denormal directions hit like unit
    ones, in both engines."""
    o = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 5.0]])
    d = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -k]])
    for h in (caster(1.0).cast(o, d), reference_cast(analytic_meshes(1.0), o, d)):
        assert h.hit.all() and all_finite(h)
        np.testing.assert_allclose(h.t[1], h.t[0], rtol=1e-12)


def test_degenerate_triangle_never_hits_and_stays_finite():
    """A mesh whose only triangle is a point: Embree and the reference both
    miss it; the zero face normal never becomes NaN."""
    mesh = M.Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]], np.int32), "dot")
    o, d = np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 0.0, -1.0]])
    for h in (RayCaster([mesh], threads=1).cast(o, d), reference_cast([mesh], o, d)):
        assert not h.hit.any() and all_finite(h)


@pytest.mark.parametrize("bad, match", [
    (dict(origins=[[0, 0, float("nan")]]), "origins: contains NaN or inf"),
    (dict(directions=[[0, float("inf"), 1]]), "directions: contains NaN or inf"),
    (dict(directions=[[0, 0, 1], [0, 0, 1]]), "directions: expected 1 rows"),
    (dict(origins=[[0, 0]]), r"origins: expected an \(n, 3\) array"),
])
def test_bad_rays_are_rejected(bad, match):
    args = dict(origins=[[0, 0, 5.0]], directions=[[0, 0, -1.0]])
    args.update(bad)
    for engine in (caster(1.0).cast, functools.partial(reference_cast,
                                                       analytic_meshes(1.0))):
        with pytest.raises(GeometryError, match=match):
            engine(**args)


def test_no_meshes_is_rejected():
    with pytest.raises(GeometryError, match="meshes: expected at least one mesh"):
        RayCaster([])
