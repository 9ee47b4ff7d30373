import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import GeometryError
from vizlf.geometry.raycast import RayCaster, reference_cast

from tests._support import icosphere


def random_rays(rng, n, target, spread=1.0, dist=10.0):
    o = rng.normal(size=(n, 3)) * spread + np.asarray(target) + [0, 0, dist]
    d = (np.asarray(target) + rng.normal(size=(n, 3)) * spread) - o
    return o, d


def test_engines_agree_on_two_objects():
    rng = np.random.default_rng(3)
    meshes = [icosphere(1.0), icosphere(0.5, (0.3, 0.2, -2.0))]
    caster = RayCaster(meshes)
    o, d = random_rays(rng, 3000, (0, 0, 0))
    a, b = caster.cast(o, d), reference_cast(meshes, o, d)
    assert 500 < a.hit.sum() < 2900
    same = a.hit & b.hit
    # Rays through an edge may pick either neighbour: allow a handful.
    assert (a.hit != b.hit).sum() <= 3
    assert (a.tri_id[same] != b.tri_id[same]).sum() <= 3
    np.testing.assert_allclose(a.t[same], b.t[same], atol=1e-9)
    np.testing.assert_allclose(a.point[same], b.point[same], atol=1e-9)
    np.testing.assert_allclose(a.geom_normal[same], b.geom_normal[same], atol=1e-9)
    assert np.all(a.t[~a.hit] == -1) and np.all(a.object_id[~a.hit] == -1)
    for field in ("t", "point", "geom_normal", "shading_normal", "bary"):
        assert np.all(np.isfinite(getattr(a, field)))


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_far_origins_keep_float64_accuracy(scale):
    # The thesis's uv plane is "at infinity": rays start 1e6 scene sizes away.
    v, f = icosphere(scale)
    caster = RayCaster([(v, f)])
    rng = np.random.default_rng(0)
    target = rng.uniform(-0.5, 0.5, (200, 3)) * scale
    o = np.array([0, 0, 1e6 * scale]) + rng.normal(size=(200, 3)) * scale
    a, b = caster.cast(o, target - o), reference_cast([(v, f)], o, target - o)
    same = a.hit & b.hit
    assert same.sum() > 150
    np.testing.assert_allclose(a.point[same], b.point[same], atol=1e-6 * scale)


def test_hit_on_shared_edge_and_vertex():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    caster = RayCaster([(v, f)])
    o = np.array([[0.5, 0.5, 1.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    hits = caster.cast(o, np.tile([0, 0, -1.0], (3, 1)))
    assert hits.hit.all()
    np.testing.assert_allclose(hits.t, 1.0)


def test_tnear_tfar_and_origin_inside():
    v, f = icosphere(1.0)
    caster = RayCaster([(v, f)])
    o = np.zeros((1, 3))
    h = caster.cast(o, np.array([[0, 0, 1.0]]))
    assert h.hit[0] and 0.79 < h.t[0] <= 1.0
    assert not caster.cast(o, np.array([[0, 0, 1.0]]), tfar=0.5).hit[0]
    o2 = np.array([[0, 0, 5.0]])
    near = caster.cast(o2, np.array([[0, 0, -1.0]]))
    far = caster.cast(o2, np.array([[0, 0, -1.0]]), tnear=near.t[0] + 1e-6)
    assert far.hit[0] and far.t[0] > near.t[0] + 1.5


def test_zero_and_grazing_directions():
    v, f = icosphere(1.0)
    caster = RayCaster([(v, f)])
    o = np.array([[0, 0, 5.0], [-5, 2.0, 0], [-5, 0.0, 1e-12]])
    d = np.array([[0, 0, 0.0], [1, 0, 0], [1, 0, 1e-14]])
    h = caster.cast(o, d)
    assert h.hit.tolist() == [False, False, True]
    assert np.all(np.isfinite(h.point))


def test_threads_give_identical_results():
    rng = np.random.default_rng(1)
    meshes = [icosphere(1.0)]
    o, d = random_rays(rng, 20000, (0, 0, 0))
    a = RayCaster(meshes, threads=1).cast(o, d)
    b = RayCaster(meshes, threads=2, chunk=1000).cast(o, d)
    np.testing.assert_array_equal(a.tri_id, b.tri_id)
    np.testing.assert_array_equal(a.t, b.t)


def test_validation():
    with pytest.raises(GeometryError, match="meshes: expected at least one mesh"):
        RayCaster([])
    caster = RayCaster([icosphere()])
    with pytest.raises(GeometryError, match=r"origins: expected an \(n, 3\) array"):
        caster.cast(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(GeometryError, match="directions: contains NaN or inf"):
        caster.cast(np.zeros((1, 3)), np.array([[np.nan, 0, 1]]))
    with pytest.raises(GeometryError, match="directions: expected 2 rows to match"):
        caster.cast(np.zeros((2, 3)), np.zeros((1, 3)))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_engines_agree_property(origin, direction):
    meshes = [icosphere(1.0)]
    o, d = np.array([origin]) + [0, 0, 4], np.array([direction])
    a = RayCaster(meshes, threads=1).cast(o, d)
    b = reference_cast(meshes, o, d)
    assert np.all(np.isfinite(a.point))
    if a.hit[0] and b.hit[0]:
        assert abs(a.t[0] - b.t[0]) < 1e-6


def test_benchmark_rows_compare_both_engines_on_same_rays():
    from vizlf.geometry.raycast import benchmark

    rng = np.random.default_rng(2)
    o, d = random_rays(rng, 5000, (0, 0, 0))
    rows = benchmark([icosphere()], o, d, repeats=2, threads=2)
    assert {(r["engine"], r["threads"]) for r in rows} == {
        ("embreex", 1), ("vizlf", 1), ("embreex", 2), ("vizlf", 2)}
    for r in rows:
        assert r["rays"] == 5000 and r["rays_per_s"] > 0 and np.isfinite(r["median_s"])
    assert all(np.isfinite(r["overhead"]) for r in rows if r["engine"] == "vizlf")
