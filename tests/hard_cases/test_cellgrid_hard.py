"""Cell grids: lookup of hits on cell faces, edges and corners, flat and
degenerate objects, extreme scales.

Defined results: ``cell_of_hits`` always returns a cell that lists the hit
triangle (also for points exactly on a cell face, edge or corner, on the
grid's outer boundary, or rounded just outside it), -1 for misses; a
triangle is listed in every cell it touches (closed boxes), so the
triangle/box test is conservative against point sampling even for
zero-area triangles; flat (zero-thickness) objects get cells of non-zero
size; invalid resolutions are GeometryErrors.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.geometry import mesh as M
from vizlf.errors import GeometryError
from vizlf.geometry.cellgrid import SceneCells, triangle_box_overlap

from tests._support import analytic_meshes

SCALES = [1e-4, 1.0, 1e4]


def _lists(cells: SceneCells, obj, tri, gid):
    k = cells.grid_of_cells(gid)
    g = cells.grids[0] if cells.mode == "scene" else None
    out = []
    for o, t, c, kk in zip(obj, tri, gid, k):
        grid = g or cells.grids[kk]
        local = c - cells.base[kk]
        gtri = cells.tri_base[o] + t
        out.append(gtri in grid.triangles[grid.offsets[local]:grid.offsets[local + 1]])
    return np.array(out)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("mode", ["object", "scene"])
def test_points_on_cell_faces_edges_and_corners_land_in_a_listing_cell(scale, mode):
    """A triangle spanning the whole grid; query points on every grid plane
    intersection it contains (faces, edges, corners of cells)."""
    meshes = list(analytic_meshes(scale))
    res = [(4, 4, 4), (3, 3, 3)]
    cells = SceneCells(meshes, res if mode == "object" else [(5, 5, 5)], mode=mode)
    box = meshes[0]
    g = cells.grids[0]
    # Front face of the box (z = 0.5 scale): triangles 0.. of that face.
    hits_obj, hits_tri, pts = [], [], []
    for j, face in enumerate(box.faces):
        tv = box.vertices[face]
        if not np.allclose(tv[:, 2], 0.5 * scale):
            continue
        lo, hi = tv.min(0), tv.max(0)
        # Grid planes crossing the face's bounds.
        xs = g.origin[0] + g.cell_size[0] * np.arange(g.resolution[0] + 1)
        ys = g.origin[1] + g.cell_size[1] * np.arange(g.resolution[1] + 1)
        for x in xs[(xs >= lo[0]) & (xs <= hi[0])]:
            for y in ys[(ys >= lo[1]) & (ys <= hi[1])]:
                hits_obj.append(0)
                hits_tri.append(j)
                pts.append((x, y, 0.5 * scale))
    pts = np.array(pts)
    obj, tri = np.array(hits_obj), np.array(hits_tri)
    gid = cells.cell_of_hits(obj, tri, pts)
    assert np.all(gid >= 0)
    # Points outside their own triangle (the other half of the square face)
    # may not be listed by *that* triangle's cells -- keep those inside it.
    tv = box.vertices[box.faces[tri]]
    e1, e2 = tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0]
    rel = pts - tv[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    u = (rel[:, 0] * e2[:, 1] - rel[:, 1] * e2[:, 0]) / det
    w = (e1[:, 0] * rel[:, 1] - e1[:, 1] * rel[:, 0]) / det
    inside = (u >= -1e-12) & (w >= -1e-12) & (u + w <= 1 + 1e-12)
    assert inside.sum() >= 4
    assert _lists(cells, obj[inside], tri[inside], gid[inside]).all()


@pytest.mark.parametrize("scale", SCALES)
def test_hits_rounded_just_outside_the_grid_still_find_their_cell(scale):
    meshes = list(analytic_meshes(scale))
    cells = SceneCells(meshes, [(4, 4, 4), (3, 3, 3)])
    box = meshes[0]
    v = box.vertices
    # Every box vertex, pushed out by 1e-9 of the scene size.
    pts = v + 1e-9 * scale * np.sign(v)
    tri = np.array([np.flatnonzero(np.any(box.faces == i, axis=1))[0]
                    for i in range(len(v))])
    gid = cells.cell_of_hits(np.zeros(len(v), int), tri, pts)
    assert np.all(gid >= 0)
    assert _lists(cells, np.zeros(len(v), int), tri, gid).all()


def test_misses_are_minus_one():
    cells = SceneCells(list(analytic_meshes(1.0)), [(2, 2, 2), (2, 2, 2)])
    gid = cells.cell_of_hits([-1, -1], [-1, -1], np.zeros((2, 3)))
    assert np.all(gid == -1)


@settings(deadline=None, max_examples=80)
@given(seed=st.integers(0, 2**31 - 1),
       kind=st.sampled_from(["general", "collinear", "sliver", "point", "tiny", "huge"]))
def test_overlap_is_conservative_against_point_sampling(seed, kind):
    """If any sampled point of the triangle lies in the (closed) box, the
    separating-axis test must say overlap -- also for zero-area triangles."""
    rng = np.random.default_rng(seed)
    scale = {"tiny": 1e-6, "huge": 1e6}.get(kind, 1.0)
    p0 = rng.uniform(-1, 1, 3)
    if kind == "collinear":
        # Exactly collinear (shared y and z): the normal is exactly zero.
        tri = np.tile(p0, (3, 1))
        tri[:, 0] = rng.uniform(-1, 1, 3)
    elif kind == "sliver":
        # Collinear up to rounding (bug cellgrid-1, fixed).
        tri = np.stack([p0, p0 + rng.uniform(-1, 1, 3), p0])
        tri[2] = tri[0] + 0.37 * (tri[1] - tri[0])
    elif kind == "point":
        tri = np.stack([p0, p0, p0])
    else:
        tri = rng.uniform(-1, 1, (3, 3))
    tri = tri * scale
    centre = rng.uniform(-0.5, 0.5, 3) * scale
    half = rng.uniform(0.05, 0.8, 3) * scale
    w = rng.dirichlet(np.ones(3), 400)
    w = np.concatenate([w, np.eye(3), [[0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]]])
    samples = w @ tri
    inside = np.all(np.abs(samples - centre) <= half, axis=1).any()
    got = triangle_box_overlap(tri[None], centre[None], half[None])[0]
    if inside:
        assert got


@pytest.mark.parametrize("scale", SCALES)
def test_flat_object_has_cells_of_nonzero_size(scale):
    quad = M.Mesh(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float) * scale,
                  np.array([[0, 1, 2], [0, 2, 3]], np.int32), "flat")
    cells = SceneCells([quad], [(4, 4, 4)])
    g = cells.grids[0]
    assert np.all(g.cell_size > 0) and np.all(np.isfinite(g.cell_size))
    assert cells.n_nonempty >= 16
    pts = np.array([[0.5, 0.5, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]) * scale
    gid = cells.cell_of_hits([0, 0, 0], [0, 0, 0], pts)
    assert np.all(gid >= 0)


def test_single_degenerate_triangle_object():
    dot = M.Mesh(np.full((3, 3), 0.25), np.array([[0, 1, 2]], np.int32), "dot")
    cells = SceneCells([dot], [(3, 3, 3)])
    assert cells.n_cells == 27 and cells.n_nonempty >= 1
    assert np.all(np.isfinite(cells.grids[0].cell_size))
    gid = cells.cell_of_hits([0], [0], [[0.25, 0.25, 0.25]])
    assert gid[0] >= 0 and _lists(cells, [0], [0], gid).all()


@pytest.mark.parametrize("res, match", [
    ([(12, 0, 12), (2, 2, 2)], r"resolutions\[0\]: expected 3 positive integers, "
                               r"got \[12, 0, 12\]"),
    ([(2, 2), (2, 2, 2)], r"resolutions\[0\]: expected 3 positive integers"),
    ([(2, 2, 2.5), (2, 2, 2)], r"resolutions\[0\]: expected 3 positive integers"),
    ([(2, 2, 2)], "expected 2 grids, one per object, got 1"),
])
def test_bad_resolutions_are_rejected(res, match):
    with pytest.raises(GeometryError, match=match):
        SceneCells(list(analytic_meshes(1.0)), res)


def test_bad_mode_is_rejected():
    with pytest.raises(GeometryError, match="mode: expected 'object' or 'scene'"):
        SceneCells(list(analytic_meshes(1.0)), [(2, 2, 2)], mode="world")


def test_triangles_of_cells_ignores_out_of_range_ids():
    cells = SceneCells(list(analytic_meshes(1.0)), [(2, 2, 2), (2, 2, 2)])
    tris = cells.triangles_of_cells([-1, -7, cells.n_cells, cells.n_cells + 100])
    assert all(len(t) == 0 for t in tris)


def test_sliver_triangle_inside_the_box_overlaps():
    """Bug cellgrid-1 (fixed): the normal axis of a sliver compared two
    rounding residues and separated a triangle lying inside the box."""
    rng = np.random.default_rng(1180)
    p0 = rng.uniform(-1, 1, 3)
    tri = np.stack([p0, p0 + rng.uniform(-1, 1, 3), p0])
    tri[2] = tri[0] + 0.37 * (tri[1] - tri[0])
    centre, half = rng.uniform(-0.5, 0.5, 3), rng.uniform(0.05, 0.8, 3)
    samples = rng.dirichlet(np.ones(3), 400) @ tri
    assert np.all(np.abs(samples - centre) <= half, axis=1).sum() > 300
    assert triangle_box_overlap(tri[None], centre[None], half[None])[0]
