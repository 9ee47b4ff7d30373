"""Visibility field: build, resample, mark, baselines, storage.

Scenes are built here from simple meshes whose visibility is known
analytically; the independent reference is direct ray casting (Embree, and
the numpy intersector for the build).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.geometry import mesh as M
from vizlf import visibility as V
from vizlf.visibility import build as VB
from vizlf.errors import FieldFileError, MemoryLimitError
from vizlf.geometry.camera import Camera
from vizlf.geometry.cellgrid import SceneCells
from vizlf.evaluation.metrics import hole_pixels
from vizlf.geometry.raycast import RayCaster, reference_cast
from vizlf.geometry.twoplane import Rectangle, TwoPlane


def quad(size: float, n: int, z: float = 0.0, name="quad") -> M.Mesh:
    """A square of ``size`` in the plane z = ``z``, facing +z, n x n squares."""
    a = np.linspace(-size / 2, size / 2, n + 1)
    x, y = np.meshgrid(a, a, indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    p = (i * (n + 1) + j).ravel()
    faces = np.concatenate([np.stack([p, p + n + 1, p + n + 2], 1),
                            np.stack([p, p + n + 2, p + 1], 1)])
    return M.Mesh(v, faces.astype(np.int32), name)


def front_plane(st_size=4.0, uv_size=8.0, uv_res=(8, 8), st_res=(16, 16),
                st_z=0.01, uv_z=10.0, name="front") -> TwoPlane:
    """A 2PP looking down -z: st near z = 0, uv far in front at +z."""
    st_r = Rectangle.create((0, 0, st_z), (0, 0, 1), (0, 1, 0), st_size, st_size, st_res)
    uv_r = Rectangle.create((0, 0, uv_z), (0, 0, 1), (0, 1, 0), uv_size, uv_size, uv_res)
    return TwoPlane(uv_r, st_r, name)


FRONT_CAMERA = Camera.create((0.3, -0.2, 6.0), (0.0, 0.0, 0.0), (0, 1, 0), 30.0, (64, 64))


@functools.cache
def occluder_scene():
    """A 40 x 40 quad at z = 0 hiding a box centred at z = -1 from every line
    of the 2PP (lines cross z = 0 within |x|, |y| < 2.1)."""
    meshes = [quad(40.0, 8, name="wall"),
              M.transform(M.box(size=1.0), translate=(0.0, 0.0, -1.0))]
    cells = SceneCells(meshes, [(4, 4, 1), (3, 3, 3)])
    caster = RayCaster(meshes)
    fields = V.build_visibility(caster, cells, [front_plane()], nmax=5, sub_uv=2,
                                sub_st=2)
    return meshes, cells, caster, fields


@functools.cache
def spheres_scene():
    """Two spheres, one partly behind the other, seen from the front."""
    s = M.sphere(radius=1.0, resolution=24)
    meshes = [s, M.transform(s, translate=(1.2, 0.4, -1.5))]
    cells = SceneCells(meshes, [(4, 4, 4), (4, 4, 4)])
    caster = RayCaster(meshes)
    p = front_plane(st_size=4.5, uv_size=9.0, uv_res=(6, 6), st_res=(16, 16), st_z=1.05)
    fields = V.build_visibility(caster, cells, [p], nmax=5)
    return meshes, cells, caster, fields


def marked(fields, cells, camera, **kw) -> set:
    return set(np.flatnonzero(V.mark_field(fields, camera, cells.n_cells, **kw).marks))


# --- build -----------------------------------------------------------------

def test_field_shape_dtype_and_sorted_counts():
    _, _, _, (f,) = spheres_scene()
    assert f.cells.shape == (6, 6, 16, 16, 5) and f.cells.dtype == np.int32
    assert f.counts.shape == f.cells.shape and f.counts.dtype == np.uint16
    # Counts decrease along the n_max axis, padding is (-1, 0) and at the end.
    assert np.all(np.diff(f.counts.astype(int), axis=-1) <= 0)
    assert np.array_equal(f.cells < 0, f.counts == 0)
    assert np.all(f.counts.sum(axis=-1) <= 81)
    assert (f.cells >= 0).any()


def test_build_matches_reference_intersector_centre_lines():
    """With 1 x 1 supersampling each sample holds the cell of its centre line,
    found here independently with the numpy intersector."""
    meshes, cells, caster, _ = spheres_scene()
    p = front_plane(st_size=4.5, uv_size=9.0, uv_res=(3, 3), st_res=(6, 6), st_z=1.05)
    (f,) = V.build_visibility(caster, cells, [p], nmax=1, sub_uv=1, sub_st=1)
    o, d = p.sample_lines(p.sample_index_grid(), 1, 1)
    hits = reference_cast(meshes, o, d)
    expect = cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point)
    assert np.array_equal(f.cells.reshape(-1), expect)
    assert np.array_equal(f.counts.reshape(-1), (expect >= 0).astype(np.uint16))


def test_top_cells_tie_break_and_padding():
    rows = np.array([[5, 3, 5, 3, 7, -1],
                     [-1, -1, -1, -1, -1, -1],
                     [9, 9, 2, 2, 2, 9]])
    cells, counts = V.top_cells(rows, 3)
    assert cells.tolist() == [[3, 5, 7], [-1, -1, -1], [2, 9, -1]]
    assert counts.tolist() == [[2, 2, 1], [0, 0, 0], [3, 3, 0]]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.integers(-1, 6), min_size=5, max_size=5), min_size=1,
                max_size=8), st.integers(1, 4))
def test_top_cells_matches_python_reference(rows, nmax):
    cells, counts = V.top_cells(np.array(rows), nmax)
    for r, c, n in zip(rows, cells, counts):
        tally = {}
        for x in r:
            if x >= 0:
                tally[x] = tally.get(x, 0) + 1
        best = sorted(tally.items(), key=lambda kv: (-kv[1], kv[0]))[:nmax]
        best += [(-1, 0)] * (nmax - len(best))
        assert c.tolist() == [b[0] for b in best]
        assert n.tolist() == [b[1] for b in best]


def test_build_is_deterministic():
    meshes, cells, _, (f,) = spheres_scene()
    # A fresh Embree scene and other batch boundaries give the same bits.
    (g,) = V.build_visibility(RayCaster(meshes), cells, [f.parameterization], nmax=5,
                              batch_rays=81 * 7)
    assert np.array_equal(f.cells, g.cells) and np.array_equal(f.counts, g.counts)


def test_nmax_truncation_equals_smaller_build():
    meshes, cells, caster, (f,) = spheres_scene()
    (g,) = V.build_visibility(caster, cells, [f.parameterization], nmax=2)
    t = f.truncated(2)
    assert np.array_equal(t.cells, g.cells) and np.array_equal(t.counts, g.counts)


def test_progress_reports_every_sample():
    _, cells, caster, _ = spheres_scene()
    p = front_plane(uv_res=(2, 2), st_res=(4, 4))
    calls = []
    V.build_visibility(caster, cells, [p, p], nmax=1, sub_uv=1, sub_st=1,
                       batch_rays=20, progress=lambda d, t: calls.append((d, t)))
    assert calls[-1] == (128, 128)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)


def test_memory_estimate_and_refusal():
    _, cells, caster, _ = spheres_scene()
    p = front_plane(uv_res=(32, 32), st_res=(64, 64))
    est = V.estimate_build([p], nmax=4, sub_uv=3, sub_st=3, batch_rays=1000)
    assert est.samples == 32 * 32 * 64 * 64
    assert est.rays == est.samples * 81
    assert est.field_bytes == est.samples * 4 * 6
    # In flight: one batch of 1000 rays, plus the fixed per-batch arrays.
    assert est.work_bytes == 1000 * VB._BYTES_PER_RAY + VB._BYTES_PER_BATCH
    calls = []
    with pytest.raises(MemoryLimitError, match=r"needs about .* MiB .*above the limit of "
                                               r"1\.0 MiB"):
        V.build_visibility(caster, cells, [p], nmax=4, memory_limit=2**20,
                           progress=lambda d, t: calls.append(d))
    assert calls == []  # refused before any work


@pytest.mark.parametrize("kwargs, match", [
    ({"nmax": 0}, "nmax: expected a positive integer"),
    ({"sub_uv": 0}, "sub_uv: expected a positive integer"),
    ({"sub_st": 1.5}, "sub_st: expected a positive integer"),
    ({"sub_uv": 16, "sub_st": 16}, "do not fit the uint16 hit counts"),
])
def test_build_rejects_bad_settings(kwargs, match):
    _, cells, caster, (f,) = spheres_scene()
    with pytest.raises(V.VisibilityError, match=match):
        V.build_visibility(caster, cells, [f.parameterization], **kwargs)


def test_build_needs_a_parameterization():
    _, cells, caster, _ = spheres_scene()
    with pytest.raises(V.VisibilityError, match="expected at least one"):
        V.build_visibility(caster, cells, [])


# --- resampling and marking -----------------------------------------------

def test_occluded_object_is_never_marked_from_the_front():
    _, cells, caster, fields = occluder_scene()
    box_cells = set(range(int(cells.base[1]), int(cells.base[2])))
    assert fields[0].cells.max() < cells.base[1]  # the build never hit the box
    assert fields[0].parameterization.st_inside_uv(FRONT_CAMERA)
    for filt in V.FILTERS:
        got = marked(fields, cells, FRONT_CAMERA, ratio=1, filter=filt)
        assert got and not got & box_cells
    trace = V.trace_marks(caster, cells, FRONT_CAMERA, ratio=1).marks
    assert not trace[cells.base[1]:].any()


def test_single_object_all_front_cells_marked_and_no_holes():
    """A flat object facing the 2PP: its 16 cells are all visible and all marked
    at high field resolution, with every filter; hole pixels are zero."""
    meshes = [quad(3.0, 24, z=0.0)]
    cells = SceneCells(meshes, [(4, 4, 1)])
    caster = RayCaster(meshes)
    fields = V.build_visibility(caster, cells, [front_plane(st_res=(32, 32))], nmax=1)
    cam = Camera.create((0.0, 0.0, 5.0), (0, 0, 0), (0, 1, 0), 40.0, (64, 64))
    exact = V.item_buffer(caster, cells, cam)
    visible = exact.visible_cells(cells.n_cells)
    assert visible.sum() == 16
    for filt in V.FILTERS:
        m = V.mark_field(fields, cam, cells.n_cells, ratio=1, filter=filt).marks
        assert np.array_equal(m, visible)
        assert not (~m[exact.cell[exact.cell >= 0]]).any()


def test_full_resolution_tracing_is_exact():
    _, cells, caster, _ = spheres_scene()
    exact = V.item_buffer(caster, cells, FRONT_CAMERA)
    trace = V.trace_marks(caster, cells, FRONT_CAMERA, ratio=1)
    assert np.array_equal(trace.marks, exact.visible_cells(cells.n_cells))
    holes, pct = hole_pixels(exact.cell, trace.marks)
    assert pct == 0.0 and not holes.any()
    # ... while a coarser tracing leaves holes on this scene.
    assert hole_pixels(exact.cell, V.trace_marks(caster, cells, FRONT_CAMERA,
                                                 ratio=8).marks)[1] > 0
    assert trace.covered == exact.object_pixels > 0
    # Both spheres show, and some of the far sphere's cells are hidden.
    assert exact.visible_cells(cells.n_cells)[cells.base[1]:].any()


def test_item_buffer_cells_list_the_visible_triangle():
    meshes, cells, caster, _ = spheres_scene()
    ib = V.item_buffer(caster, cells, FRONT_CAMERA)
    px = np.flatnonzero(ib.cell.ravel() >= 0)
    tris = cells.triangles_of_cells(ib.cell.ravel()[px[:1]])
    obj = ib.object_id.ravel()[px[0]]
    assert ib.tri_id.ravel()[px[0]] in tris[obj]
    assert np.array_equal(ib.object_id >= 0, ib.cell >= 0)


CAMERAS = st.builds(lambda x, y, z, fx, fy: Camera.create((x, y, z), (fx, fy, 0.0),
                                                          (0, 1, 0), 35.0, (40, 40)),
                    st.floats(-2, 2), st.floats(-2, 2), st.floats(4, 9),
                    st.floats(-1, 1), st.floats(-1, 1))


@settings(max_examples=25, deadline=None)
@given(CAMERAS, st.integers(1, 3))
def test_filters_are_monotone(camera, ratio):
    _, cells, _, fields = spheres_scene()
    got = {f: marked(fields, cells, camera, ratio=ratio, filter=f, nmax=1)
           for f in V.FILTERS}
    assert got["none"] <= got["uv"] <= got["uvst"]
    assert got["none"] <= got["st"] <= got["uvst"]


@settings(max_examples=25, deadline=None)
@given(CAMERAS, st.sampled_from(V.FILTERS))
def test_nmax_is_monotone(camera, filt):
    _, cells, _, fields = spheres_scene()
    sets = [marked(fields, cells, camera, ratio=2, filter=filt, nmax=k)
            for k in range(1, 6)]
    assert all(a <= b for a, b in zip(sets, sets[1:]))


@settings(max_examples=25, deadline=None)
@given(CAMERAS, st.integers(1, 3), st.sampled_from(V.FILTERS), st.integers(1, 5))
def test_compiled_lookup_matches_numpy_reference(camera, ratio, filt, nmax):
    _, cells, _, fields = spheres_scene()
    got = V.mark_field(fields, camera, cells.n_cells, ratio=ratio, filter=filt, nmax=nmax)
    o, d, _ = camera.rays(ratio)
    coords, valid = fields[0].parameterization.ray_coords(o, d)
    expect = np.zeros(cells.n_cells, bool)
    V.mark_coords(fields[0], coords, valid, expect, filter=filt, nmax=nmax)
    assert np.array_equal(got.marks, expect)
    assert got.covered == valid.sum() and got.rays == len(o)


def test_filter_neighbours_by_hand():
    """One field whose every sample holds its own id: the looked-up samples
    can be read off the marks."""
    p = front_plane(uv_res=(4, 4), st_res=(4, 4))
    ids = np.arange(p.n_samples, dtype=np.int32).reshape(p.shape + (1,))
    f = V.VisibilityField(p, ids, np.ones_like(ids, dtype=np.uint16))
    coords = np.array([[0.2, 1.7, 2.5, 3.9]])
    sample = lambda u, v, s, t: int(np.ravel_multi_index((u, v, s, t), p.shape))
    expect = {"none": {sample(0, 1, 2, 3)},
              "uv": {sample(u, v, 2, 3) for u in (0,) for v in (1, 2)},
              "st": {sample(0, 1, s, 3) for s in (2, 3) for t in (3,)},
              "uvst": {sample(u, v, s, 3) for u in (0,) for v in (1, 2) for s in (2, 3)}}
    for filt, want in expect.items():
        marks = np.zeros(p.n_samples, bool)
        V.mark_coords(f, coords, np.array([True]), marks, filter=filt)
        assert set(np.flatnonzero(marks)) == want, filt


def test_rays_outside_the_parameterization_mark_nothing():
    _, cells, _, fields = spheres_scene()
    # Looking away from the objects: the *lines* of these rays cross both
    # rectangles, the rays do not reach st.
    away = Camera.create((0, 0, 6), (0, 0, 12), (0, 1, 0), 30.0, (32, 32))
    assert fields[0].parameterization.ray_coords(*away.rays(1)[:2])[1].sum() == 0
    assert fields[0].parameterization.line_coords(*away.rays(1)[:2])[1].any()
    # Behind the objects, looking at the st plane from the wrong side.
    behind = Camera.create((0, 0, -8), (0, 0, 0), (0, 1, 0), 30.0, (32, 32))
    grazing = Camera.create((30, 0, 1.05), (0, 0, 1.05), (0, 1, 0), 1.0, (16, 16))
    for cam in (away, behind, grazing):
        with np.errstate(all="raise"):
            fm = V.mark_field(fields, cam, cells.n_cells, ratio=1, filter="uvst")
        assert fm.covered == 0 and not fm.marks.any()
    # Garbage coordinates on invalid rows are never read.
    marks = np.zeros(cells.n_cells, bool)
    V.mark_coords(fields[0], np.full((3, 4), 1e9), np.zeros(3, bool), marks)
    assert not marks.any()


def test_first_covering_parameterization_is_used():
    _, cells, caster, (f,) = spheres_scene()
    empty = V.VisibilityField(f.parameterization, np.full_like(f.cells, -1),
                              np.zeros_like(f.counts))
    assert not V.mark_field([empty, f], FRONT_CAMERA, cells.n_cells).marks.any()
    both = V.mark_field([f, empty], FRONT_CAMERA, cells.n_cells).marks
    assert np.array_equal(both, V.mark_field([f], FRONT_CAMERA, cells.n_cells).marks)


def test_bad_filter_and_nmax_rejected():
    _, cells, _, (f,) = spheres_scene()
    with pytest.raises(V.VisibilityError, match="filter: expected one of none, uv, st"):
        V.mark_field([f], FRONT_CAMERA, cells.n_cells, filter="bilinear")
    with pytest.raises(V.VisibilityError, match="holds 5 cells per sample, cannot use 6"):
        V.mark_field([f], FRONT_CAMERA, cells.n_cells, nmax=6)
    with pytest.raises(V.VisibilityError, match="holds 5 cells per sample, cannot use 9"):
        f.truncated(9)
    with pytest.raises(V.VisibilityError, match="ratio: expected a positive integer"):
        V.mark_field([f], FRONT_CAMERA, cells.n_cells, ratio=0)


def test_marking_grid_smaller_than_the_field_is_refused():
    # The compiled kernels write marks[c] unchecked: a grid too small for the
    # field's cell ids would corrupt the heap instead of raising.
    _, cells, _, (f,) = spheres_scene()
    top = int(f.cells.max())
    assert f.max_cell == top and 0 < top < cells.n_cells
    with pytest.raises(V.VisibilityError, match=f"^n_cells: the field refers to cell ids up "
                                                f"to {top}, got a grid of {top}$"):
        V.mark_field([f], FRONT_CAMERA, top)
    assert V.mark_field([f], FRONT_CAMERA, top + 1).marks.shape == (top + 1,)
    with pytest.raises(V.VisibilityError, match=f"^marks: the field refers to cell ids up "
                                                f"to {top}, got a grid of 2$"):
        V.mark_coords(f, np.zeros((1, 4)), np.ones(1, bool), np.zeros(2, bool))
    empty = V.VisibilityField(f.parameterization, np.full_like(f.cells, -1),
                              np.zeros_like(f.counts))
    assert empty.max_cell == -1
    assert not V.mark_field([empty], FRONT_CAMERA, 1).marks.any()


# --- temporal coherence ----------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(st.integers(1, 4), st.lists(st.lists(st.booleans(), min_size=6, max_size=6),
                                   min_size=1, max_size=10))
def test_ring_keeps_exactly_the_last_n_frames(n, frames):
    ring = V.MarkRing(6, n)
    frames = [np.array(f) for f in frames]
    for i, f in enumerate(frames):
        got = ring.push(f)
        expect = np.logical_or.reduce(frames[max(0, i - n + 1):i + 1])
        assert np.array_equal(got, expect)


def test_ring_rejects_bad_length():
    with pytest.raises(V.VisibilityError, match="temporal: expected a positive number"):
        V.MarkRing(4, 0)


# --- storage ---------------------------------------------------------------

def test_store_round_trip_and_rejections(tmp_path):
    _, _, _, (f,) = spheres_scene()
    path = tmp_path / "vis.zarr"
    report = V.save_visibility(path, [f], scene_hash="abc123")
    assert report.ratio > 1.0
    (g,) = V.load_visibility(path, [f.parameterization], scene_hash="abc123")
    assert np.array_equal(g.cells, f.cells) and g.cells.dtype == np.int32
    assert np.array_equal(g.counts, f.counts) and g.counts.dtype == np.uint16
    assert (g.sub_uv, g.sub_st) == (3, 3)
    with pytest.raises(FieldFileError, match="another scene"):
        V.load_visibility(path, [f.parameterization], scene_hash="other")
    with pytest.raises(FieldFileError, match="holds 1 parameterizations, the scene has 2"):
        V.load_visibility(path, [f.parameterization] * 2, scene_hash="abc123")
    small = front_plane(uv_res=(2, 2), st_res=(2, 2))
    with pytest.raises(FieldFileError, match="expected .*int32"):
        V.load_visibility(path, [small], scene_hash="abc123")
    # Flip bytes in the largest chunk file.
    chunk = max((p for p in path.rglob("*") if p.is_file() and p.name != "zarr.json"),
                key=lambda p: p.stat().st_size)
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    with pytest.raises(FieldFileError, match="corrupt|checksum"):
        V.load_visibility(path, [f.parameterization], scene_hash="abc123")


def test_store_missing_arrays_rejected(tmp_path):
    from vizlf import store
    _, _, _, (f,) = spheres_scene()
    path = tmp_path / "bad.zarr"
    store.save_field(path, {"cells_0": f.cells}, kind=V.KIND,
                     params=V.field_params([f]), scene_hash="h")
    with pytest.raises(FieldFileError, match="missing the arrays of parameterization 0"):
        V.load_visibility(path, [f.parameterization], scene_hash="h")
