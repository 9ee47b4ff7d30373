"""Complete cell sets and adaptive sampling (variant ``complete``).

Scenes with known answers: a gap between two walls that the regular 3x3x3x3
sub-grid cannot see through, the thesis build as the truncation of the
complete one, and damaged CSR files.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from vizlf import store
from vizlf import visibility as V
from vizlf.errors import FieldFileError, MemoryLimitError, SceneError
from vizlf.geometry import mesh as M
from vizlf.geometry.camera import Camera
from vizlf.geometry.cellgrid import SceneCells
from vizlf.geometry.raycast import RayCaster
from vizlf.geometry.twoplane import Rectangle, TwoPlane
from vizlf.scene import load_scene
from vizlf.visibility.build import Adaptive, build_complete


def slab(st_size=4.0, uv_size=8.0, uv_res=(4, 4), st_res=(8, 8), st_z=0.5, uv_z=10.0):
    st_r = Rectangle.create((0, 0, st_z), (0, 0, 1), (0, 1, 0), st_size, st_size, st_res)
    uv_r = Rectangle.create((0, 0, uv_z), (0, 0, 1), (0, 1, 0), uv_size, uv_size, uv_res)
    return TwoPlane(uv_r, st_r, "front")


@functools.cache
def objects_scene():
    meshes = [M.transform(M.sphere(radius=0.8, resolution=24), translate=(-0.6, 0.2, -0.5)),
              M.transform(M.box(size=0.9), translate=(0.7, -0.3, -1.5), rotate=(20, 30, 0))]
    cells = SceneCells(meshes, [(4, 4, 4), (3, 3, 3)])
    return meshes, cells, RayCaster(meshes)


def sets(field, i):
    return field.ids[field.offsets[i]:field.offsets[i + 1]]


def test_complete_without_adaptive_is_the_thesis_build_untruncated():
    meshes, cells, caster = objects_scene()
    p = slab()
    thesis = V.build_visibility(caster, cells, [p], nmax=3)[0]
    (complete,), stats = build_complete(caster, cells, [p], adaptive=Adaptive(enabled=False))
    assert stats.rays == p.n_samples * 81 and stats.new_cells_per_round[0] == len(complete.ids)
    cut = complete.truncated(3)
    np.testing.assert_array_equal(cut.cells, thesis.cells)
    np.testing.assert_array_equal(cut.counts, thesis.counts)
    assert complete.nmax > 3  # some samples do hit more cells than the thesis keeps


def test_adaptive_sets_contain_the_regular_ones_and_frames_mark_more():
    meshes, cells, caster = objects_scene()
    p = slab()
    (regular,), _ = build_complete(caster, cells, [p], adaptive=Adaptive(enabled=False))
    (adaptive,), stats = build_complete(caster, cells, [p])
    for i in range(p.n_samples):
        assert set(sets(regular, i)) <= set(sets(adaptive, i))
    assert stats.lines_per_sample > 81 and stats.new_cells_per_round[1] > 0
    assert stats.new_cells_per_round[-1] == 0 or len(stats.new_cells_per_round) == 13
    thesis = V.build_visibility(caster, cells, [p], nmax=1)
    cam = Camera.create((0.4, 0.3, 6.0), (0, 0, -1), (0, 1, 0), 30.0, (48, 48))
    for filt in ("none", "uvst"):
        a = V.mark_field(thesis, cam, cells.n_cells, ratio=2, filter=filt).marks
        b = V.mark_field([adaptive], cam, cells.n_cells, ratio=2, filter=filt).marks
        assert not np.any(a & ~b) and b.sum() > a.sum()


def test_adaptive_rebuilds_are_bit_identical_whatever_the_batching():
    meshes, cells, caster = objects_scene()
    p = slab(uv_res=(2, 2), st_res=(4, 4))
    (a,), sa = build_complete(caster, cells, [p])
    (b,), sb = build_complete(caster, cells, [p], batch_rays=3000)
    for name in ("offsets", "ids", "counts", "lines"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    assert sa == sb
    (c,), _ = build_complete(caster, cells, [p], adaptive=Adaptive(seed=7))
    assert c.lines.tobytes() != a.lines.tobytes()  # the seed does drive the random lines


def gap_scene():
    """Two walls (separate objects) at z in [-0.1, 0], a gap x in [0.09, 0.11]
    between them, and a bar behind the gap.  The 81 regular lines of the one
    sample cross z = 0 at x = x_s + (x_s - x_u) / 19 for x_s, x_u in
    {-1/3, 0, 1/3}: never inside the gap."""
    walls = [M.transform(M.box(size=[2.09, 4.0, 0.1]), translate=(-0.955, 0, -0.05),
                         name="left"),
             M.transform(M.box(size=[1.89, 4.0, 0.1]), translate=(1.055, 0, -0.05),
                         name="right")]
    bar = M.transform(M.box(size=[0.4, 4.0, 0.1]), translate=(0.1, 0, -0.6), name="bar")
    meshes = walls + [bar]
    cells = SceneCells(meshes, [(1, 1, 1)] * 3)
    one = slab(st_size=1.0, uv_size=1.0, uv_res=(1, 1), st_res=(1, 1))
    return meshes, cells, RayCaster(meshes), one


def test_adaptive_sampling_sees_through_a_gap_the_regular_grid_misses():
    meshes, cells, caster, one = gap_scene()
    bar_cell = int(cells.base[2])
    (regular,), _ = build_complete(caster, cells, [one], adaptive=Adaptive(enabled=False))
    assert sorted(regular.ids.tolist()) == [0, 1]  # both walls, never the bar
    # Without random lines: the discontinuity subdivision alone finds it.
    (found,), stats = build_complete(caster, cells, [one],
                                     adaptive=Adaptive(random_lines=0))
    assert bar_cell in found.ids.tolist()
    assert stats.new_cells_per_round[0] == 2 and sum(stats.new_cells_per_round[1:]) == 1


def test_fallback_marks_what_tracing_marks_for_uncovered_rays():
    meshes, cells, caster = objects_scene()
    p = slab()
    (field,), _ = build_complete(caster, cells, [p], adaptive=Adaptive(enabled=False))
    # Looking from the side: no ray crosses the slab.
    cam = Camera.create((8.0, 0.0, -1.0), (0, 0, -1), (0, 1, 0), 30.0, (40, 40))
    plain = V.mark_field([field], cam, cells.n_cells, ratio=2)
    assert plain.covered == 0 and not plain.marks.any() and plain.fallback == 0
    fm = V.mark_field([field], cam, cells.n_cells, ratio=2, fallback=(caster, cells))
    traced = V.trace_marks(caster, cells, cam, ratio=2)
    # Only the rays that meet the bounding box are cast: all that hit.
    assert traced.covered <= fm.fallback < fm.rays == 400 and fm.fallback_seconds > 0
    np.testing.assert_array_equal(fm.marks, traced.marks)


def test_fallback_box_test_keeps_every_ray_that_hits():
    from vizlf.visibility.lookup import _drop_missing_box

    meshes, cells, caster = objects_scene()
    # A camera looking along -z with rays exactly parallel to two axes (the
    # image centre's column and row) and rays beside the box.
    for pos in ((0.3, 0.2, 6.0), (0.0, 0.0, 6.0), (9.0, 0.0, -0.5)):
        cam = Camera.create(pos, (pos[0], pos[1], -1.0) if pos[0] < 5 else (0, 0, -0.5),
                            (0, 1, 0), 60.0, (41, 41))
        hx, hy = cam.half_extent()
        xs = (2.0 * cam.block_centres(41, 41, 1) / 41 - 1.0) * hx
        ys = (1.0 - 2.0 * cam.block_centres(41, 41, 1) / 41) * hy
        todo = np.ones(41 * 41, dtype=bool)
        _drop_missing_box(cam.position, cam.forward, cam.right, cam.up, xs, ys, todo,
                          caster.lo, caster.hi)
        o, d, _ = cam.rays(1)
        hit = caster.cast(o, d).hit
        assert hit.any() and not np.any(hit & ~todo) and not todo.all()


def test_nmax_caps_complete_sets_at_lookup():
    meshes, cells, caster = objects_scene()
    (field,), _ = build_complete(caster, cells, [slab()], adaptive=Adaptive(enabled=False))
    cam = Camera.create((0.4, 0.3, 6.0), (0, 0, -1), (0, 1, 0), 30.0, (48, 48))
    one = V.mark_field([field], cam, cells.n_cells, nmax=1).marks
    thesis = V.mark_field([field.truncated(1)], cam, cells.n_cells).marks
    np.testing.assert_array_equal(one, thesis)
    # A cap above the largest set is no error: it uses every set whole.
    whole = V.mark_field([field], cam, cells.n_cells, nmax=field.nmax + 10).marks
    np.testing.assert_array_equal(whole, V.mark_field([field], cam, cells.n_cells).marks)


# ---------------------------------------------------------------- bad settings

@pytest.mark.parametrize("kwargs, match", [
    ({"patience": 0}, "adaptive.patience: expected a positive integer"),
    ({"random_lines": -1}, r"adaptive.random_lines: expected an integer >= 0"),
    ({"max_lines": 70000}, "adaptive.max_lines: at most 65535"),
])
def test_bad_adaptive_settings(kwargs, match):
    with pytest.raises(V.VisibilityError, match=match):
        Adaptive(**kwargs).checked()


def test_complete_build_refusals():
    meshes, cells, caster = objects_scene()
    with pytest.raises(V.VisibilityError, match="parameterizations: expected at least one"):
        build_complete(caster, cells, [])
    with pytest.raises(V.VisibilityError, match="do not fit the uint16 hit counts"):
        build_complete(caster, cells, [slab()], sub_uv=16, sub_st=16)
    with pytest.raises(MemoryLimitError, match="complete visibility build needs up to"):
        build_complete(caster, cells, [slab()], memory_limit=1e5)


SCENE = """
[[objects]]
generator = "sphere"
grid = [3, 3, 3]

[[parameterizations]]
facing = [0, 0, 1]
uv = { resolution = [2, 2], distance = 5.0 }
st = { resolution = [4, 4] }

[fields.visibility]
"""


def scene_file(tmp_path, extra):
    path = tmp_path / "s.toml"
    path.write_text(SCENE + extra)
    return path


@pytest.mark.parametrize("extra, match", [
    ('variant = "best"\n', r"fields.visibility.variant: expected one of thesis, complete"),
    ("adaptive = { max_lines = 100000 }\n", r"fields.visibility.adaptive.max_lines: expected "
                                           r"at most"),
    ("adaptive = { rounds = 3 }\n", r"fields.visibility.adaptive"),
    ('adaptive = { enabled = "yes" }\n', r"fields.visibility.adaptive.enabled: expected true "
                                         r"or false"),
])
def test_scene_variant_settings_errors(tmp_path, extra, match):
    with pytest.raises(SceneError, match=match):
        load_scene(scene_file(tmp_path, extra))


def test_scene_complete_field_is_stored_and_reused(tmp_path):
    scene = load_scene(scene_file(tmp_path, 'variant = "complete"\n'
                                            'adaptive = { max_lines = 200, seed = 3 }\n'))
    cells = scene.build_cells()
    caster = RayCaster(scene.meshes)
    path = tmp_path / "f.zarr"
    built = V.scene_visibility(scene, caster, cells, path=path)
    assert built.built and built.variant == "complete" and built.stats.lines_histogram_max <= 200
    again = V.scene_visibility(scene, caster, cells, path=path)
    assert not again.built and again.stats == built.stats
    np.testing.assert_array_equal(again.fields[0].ids, built.fields[0].ids)
    # The thesis variant of the same scene is another file and another field.
    thesis = V.scene_visibility(scene, caster, cells, variant="thesis", path=tmp_path / "t.zarr")
    assert thesis.variant == "thesis" and thesis.stats is None
    with pytest.raises(V.VisibilityError, match="variant: expected one of thesis, complete"):
        V.scene_visibility(scene, caster, cells, variant="best", path=path)


# ---------------------------------------------------------------- damaged files

def saved_complete(tmp_path):
    meshes, cells, caster = objects_scene()
    p = slab(uv_res=(2, 2), st_res=(4, 4))
    fields, stats = build_complete(caster, cells, [p])
    path = tmp_path / "c.zarr"
    store.save_field(path, V.field_arrays(fields), kind=V.KIND,
                     params=V.field_params(fields, stats), scene_hash="h")
    return path, p, fields


def chunk_files(path, name):
    return sorted(f for f in (path / name).rglob("*") if f.is_file() and f.name != "zarr.json")


def test_complete_field_round_trips(tmp_path):
    path, p, fields = saved_complete(tmp_path)
    (back,) = V.load_visibility(path, [p], "h")
    assert back.variant == "complete"
    for name in ("offsets", "ids", "counts", "lines"):
        np.testing.assert_array_equal(getattr(back, name), getattr(fields[0], name))


@pytest.mark.parametrize("damage", ["flip", "truncate"])
def test_damaged_csr_arrays_are_detected(tmp_path, damage):
    path, p, _ = saved_complete(tmp_path)
    for name in ("ids_0", "offsets_0"):
        f = chunk_files(path, name)[0]
        data = bytearray(f.read_bytes())
        if damage == "flip":
            data[len(data) // 2] ^= 0x10
        else:
            data = data[: len(data) // 2]
        f.write_bytes(bytes(data))
    with pytest.raises(FieldFileError):
        V.load_visibility(path, [p], "h")


def test_consistent_but_foreign_csr_layouts_are_refused(tmp_path):
    path, p, fields = saved_complete(tmp_path)
    f = fields[0]
    arrays = V.field_arrays(fields)
    params = V.field_params(fields)
    bad_offsets = dict(arrays, offsets_0=f.offsets[::-1].copy())
    with pytest.raises(FieldFileError, match="offsets_0 are not the row starts of ids_0"):
        V.fields_from_arrays(path, bad_offsets, params, [p])
    bad_ids = dict(arrays, ids_0=-f.ids)
    with pytest.raises(FieldFileError, match="ids_0 holds negative cell ids"):
        V.fields_from_arrays(path, bad_ids, params, [p])
    wrong_type = dict(arrays, lines_0=f.lines.astype(np.int64))
    with pytest.raises(FieldFileError, match=r"array lines_0 has shape \(\d+,\) int64, "
                                             r"expected shape \(\d+,\) uint16"):
        V.fields_from_arrays(path, wrong_type, params, [p])
    missing = {k: v for k, v in arrays.items() if k != "ids_0"}
    with pytest.raises(FieldFileError, match="missing the arrays of parameterization 0"):
        V.fields_from_arrays(path, missing, params, [p])


def test_info_states_the_complete_variant_and_its_bounds(tmp_path, capsys):
    from vizlf.cli import main

    path = scene_file(tmp_path, 'variant = "complete"\nadaptive = { max_lines = 300 }\n')
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "variant complete: every cell any line hits, adaptive sampling up to 300" in out
    assert "(every sample at its line cap)" in out
