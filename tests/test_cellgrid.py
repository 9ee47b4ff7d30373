import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import GeometryError
from vizlf.geometry.cellgrid import SceneCells, triangle_box_overlap
from vizlf.geometry.raycast import RayCaster
from tests._support import icosphere


def sampled_overlap(tri, lo, hi, n=60):
    """Brute force: dense barycentric samples of the triangle inside the box."""
    a, b = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    keep = a + b <= 1
    a, b = a[keep], b[keep]
    p = tri[0] + a[:, None] * (tri[1] - tri[0]) + b[:, None] * (tri[2] - tri[0])
    return bool(np.any(np.all((p >= lo) & (p <= hi), axis=1)))


def test_overlap_against_point_sampling():
    rng = np.random.default_rng(7)
    tris = rng.uniform(-1.5, 1.5, (400, 3, 3))
    got = triangle_box_overlap(tris, np.zeros(3), np.full(3, 0.5))
    expected = np.array([sampled_overlap(t, -0.5, 0.5) for t in tris])
    # Sampling can only miss slivers: every sampled overlap must be found,
    # and the few extra ones found must be genuinely close to the box.
    assert np.all(got[expected])
    extra = got & ~expected
    assert extra.sum() <= 0.05 * got.sum()
    for t in tris[extra]:
        assert sampled_overlap(t, -0.52, 0.52, n=200)


def test_overlap_special_cases():
    # Big triangle through the box without any vertex inside: SAT must find it.
    big = np.array([[[-10, -10, 0.1], [10, -10, 0.1], [0, 20, 0.1]]], float)
    assert triangle_box_overlap(big, np.zeros(3), np.full(3, 0.5))[0]
    # Same plane outside the box.
    assert not triangle_box_overlap(big + [0, 0, 1], np.zeros(3), np.full(3, 0.5))[0]
    # Touching a face counts (closed boxes).
    touch = np.array([[[0.5, 0, 0], [1, 0, 0], [1, 1, 0]]], float)
    assert triangle_box_overlap(touch, np.zeros(3), np.full(3, 0.5))[0]
    # Degenerate triangle (a point) inside and outside.
    pt = np.zeros((1, 3, 3))
    assert triangle_box_overlap(pt, np.zeros(3), np.full(3, 0.5))[0]
    assert not triangle_box_overlap(pt + 2, np.zeros(3), np.full(3, 0.5))[0]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=9, max_size=9))
def test_overlap_property(coords):
    tri = np.array(coords, float).reshape(1, 3, 3)
    got = triangle_box_overlap(tri, np.zeros(3), np.full(3, 0.5))[0]
    if sampled_overlap(tri[0], -0.5, 0.5, n=40):
        assert got


def test_every_triangle_listed_where_it_lies():
    v, f = icosphere(1.0)
    cells = SceneCells([(v, f)], [(4, 4, 4)])
    g = cells.grids[0]
    assert cells.n_cells == 64
    # Each triangle's vertices' cells list it.
    for j, face in enumerate(f):
        for p in v[face]:
            ijk = np.clip(np.floor((p - g.origin) / g.cell_size).astype(int), 0, 3)
            local = g.local_index(ijk[None])[0]
            assert j in g.triangles[g.offsets[local]:g.offsets[local + 1]]
    # An icosphere's interior cells are empty.
    assert 0 < cells.n_nonempty < 64
    assert not cells.nonempty_mask[g.local_index(np.array([[1, 1, 1]]))[0]]


def test_global_ids_and_triangles_of_cells():
    a, fa = icosphere(1.0)
    b, fb = icosphere(1.0, (5, 0, 0))
    cells = SceneCells([(a, fa), (b, fb)], [(2, 2, 2), (3, 3, 3)])
    assert cells.n_cells == 8 + 27
    assert cells.base.tolist() == [0, 8, 35]
    tris = cells.triangles_of_cells(np.arange(cells.n_cells))
    assert [len(t) for t in tris] == [20, 20]
    only_b = cells.triangles_of_cells(np.arange(8, 35))
    assert len(only_b[0]) == 0 and len(only_b[1]) == 20
    assert [len(t) for t in cells.triangles_of_cells([-1, 3, 3])][1] == 0


def test_hit_cells_list_the_hit_triangle_even_on_faces():
    v, f = icosphere(1.0)
    cells = SceneCells([(v, f)], [(5, 5, 5)])
    caster = RayCaster([(v, f)])
    # Rays aimed at cell faces (x = grid planes).
    g = cells.grids[0]
    xs = g.origin[0] + g.cell_size[0] * np.arange(1, 5)
    ys = np.linspace(-0.6, 0.6, 25)
    o = np.array([[x, y, 5.0] for x in xs for y in ys])
    h = caster.cast(o, np.tile([0, 0, -1.0], (len(o), 1)))
    c = cells.cell_of_hits(h.object_id, h.tri_id, h.point)
    assert np.all((c >= 0) == h.hit) and h.hit.sum() > 50
    for cid, tri in zip(c[h.hit], h.tri_id[h.hit]):
        assert tri in g.triangles[g.offsets[cid]:g.offsets[cid + 1]]


def test_scene_mode_single_grid():
    a, fa = icosphere(1.0)
    b, fb = icosphere(1.0, (3, 0, 0))
    cells = SceneCells([(a, fa), (b, fb)], [(6, 2, 2)], mode="scene")
    assert cells.n_cells == 24 and len(cells.grids) == 1
    tris = cells.triangles_of_cells(np.arange(24))
    assert [len(t) for t in tris] == [20, 20]


def test_cellgrid_validation():
    v, f = icosphere()
    with pytest.raises(GeometryError, match=r"resolutions\[0\]: expected 3 positive integers"):
        SceneCells([(v, f)], [(12, 0, 12)])
    with pytest.raises(GeometryError, match="resolutions: expected 2 grids, one per object"):
        SceneCells([(v, f), (v, f)], [(2, 2, 2)])
    with pytest.raises(GeometryError, match="mode: expected 'object' or 'scene'"):
        SceneCells([(v, f)], [(2, 2, 2)], mode="octree")


def test_huge_grid_refused_before_allocating():
    from vizlf.errors import MemoryLimitError

    v, f = icosphere()
    with pytest.raises(MemoryLimitError,
                       match=r"objects\[0\].grid: 27,000,000,000 cells; the cell grids need "
                             r"about 452.6 GiB, above the limit of 2.0 GiB"):
        SceneCells([(v, f)], [(3000, 3000, 3000)], names=["objects[0].grid"])
    with pytest.raises(MemoryLimitError, match=r"^resolutions: 1,000,000 cells"):
        SceneCells([(v, f)], [(100, 100, 100)], mode="scene", memory_limit=1e6)
