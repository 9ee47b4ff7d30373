"""Visibility field build and resampling under hard placements and cameras.

Defined results: the field holds only -1 or ids of non-empty cells; Embree
and the float64 reference give the same field (away from silhouette
rounding: at most 2% of entries differ); ``mark_field`` equals the numpy
reference ``mark_coords(ray_coords(camera.rays(r)))`` for any camera --
on the st or uv plane, behind the uv plane, grazing the st plane, looking
away, 1x1 images, 4096x4096 at a large ratio, ratios larger than the image
-- and marks only non-empty cells; rays outside the parameterization mark
nothing.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys

import numpy as np
import pytest

from vizlf import visibility as V
from vizlf.geometry.camera import Camera
from vizlf.geometry.cellgrid import SceneCells
from vizlf.geometry.raycast import RayCaster, reference_cast

from tests._support import analytic_meshes, front_twoplane


class ReferenceCaster:
    """The float64 numpy intersector behind the caster interface."""

    def __init__(self, meshes):
        self.meshes = meshes

    def cast(self, o, d):
        return reference_cast(self.meshes, o, d)


@functools.cache
def setup(scale, uv_distance=10.0):
    meshes = list(analytic_meshes(scale))
    cells = SceneCells(meshes, [(3, 3, 3), (2, 2, 2)])
    tp = front_twoplane(scale, uv_distance=uv_distance, uv_res=(2, 2), st_res=(4, 4),
                        uv_size=30.0 * max(1.0, uv_distance / 10.0))
    caster = RayCaster(meshes, threads=2)
    (field,) = V.build_visibility(caster, cells, [tp], nmax=3, sub_uv=2, sub_st=2)
    return meshes, cells, tp, caster, field


@pytest.mark.parametrize("scale, uv_distance", [(1e-4, 10.0), (1.0, 10.0), (1e4, 10.0),
                                                (1.0, 1e6)])
def test_field_matches_the_reference_build(scale, uv_distance):
    meshes, cells, tp, _, field = setup(scale, uv_distance)
    assert field.cells.dtype == np.int32
    ids = field.cells[field.cells >= 0]
    assert np.all(ids < cells.n_cells) and cells.nonempty_mask[ids].all()
    assert np.all(field.cells[field.counts == 0] == -1)
    (ref,) = V.build_visibility(ReferenceCaster(meshes), cells, [tp], nmax=3, sub_uv=2,
                                sub_st=2)
    assert (field.cells[..., 0] >= 0).any()
    assert np.mean(field.cells != ref.cells) <= 0.02


def cameras(tp, scale):
    """Cameras on each plane, behind uv, grazing st, looking away."""
    s = scale
    st_c, uv_c = tp.st.centre, tp.uv.centre
    return {
        "on-st": Camera.create(st_c + (0.1 * s, 0, 0), st_c - (0, 0, s), size=(16, 12)),
        "on-uv": Camera.create(uv_c, st_c, size=(16, 12)),
        "behind-uv": Camera.create(uv_c + (0, 0, 5 * s), st_c, size=(16, 12)),
        "grazing-st": Camera.create(st_c + (-5 * s, 0, 1e-9 * s),
                                    st_c + (0, 0, 1e-9 * s), size=(16, 12)),
        "looking-away": Camera.create(st_c + (0, 0, s), st_c + (0, 0, 5 * s),
                                      size=(16, 12)),
        "one-pixel": Camera.create(uv_c - (0, 0, 0.5 * (uv_c[2] - st_c[2])), st_c,
                                   size=(1, 1)),
        "normal": Camera.create(st_c + (0.2 * s, 0.1 * s, 4 * s), (0, 0, 0),
                                size=(16, 12)),
    }


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
@pytest.mark.parametrize("where", ["on-st", "on-uv", "behind-uv", "grazing-st",
                                   "looking-away", "one-pixel", "normal"])
@pytest.mark.parametrize("filt", V.FILTERS)
@pytest.mark.parametrize("ratio", [1, 3, 100])
def test_marks_equal_the_numpy_reference(scale, where, filt, ratio):
    _, cells, tp, _, field = setup(scale)
    cam = cameras(tp, scale)[where]
    fm = V.mark_field([field], cam, cells.n_cells, ratio=ratio, filter=filt)
    o, d, _ = cam.rays(ratio)
    coords, valid = tp.ray_coords(o, d)
    ref = np.zeros(cells.n_cells, bool)
    V.mark_coords(field, coords, valid, ref, filter=filt)
    np.testing.assert_array_equal(fm.marks, ref)
    assert fm.covered == int(valid.sum()) and fm.rays == len(o)
    assert not (fm.marks & ~cells.nonempty_mask).any()
    if where == "looking-away":
        assert fm.covered == 0 and not fm.marks.any()


def test_4096_square_at_a_large_ratio():
    _, cells, tp, _, field = setup(1.0)
    cam = Camera.create((0.2, 0.1, 4.0), (0, 0, 0), size=(4096, 4096))
    for ratio in (64, 5000):
        fm = V.mark_field([field], cam, cells.n_cells, ratio=ratio, filter="uvst")
        assert fm.rays == (-(-4096 // ratio)) ** 2
        assert fm.covered > 0 and fm.marks.any()


@pytest.mark.parametrize("where", ["on-st", "behind-uv", "grazing-st", "one-pixel"])
def test_tracing_and_item_buffer_from_hard_cameras(where):
    _, cells, tp, caster, _ = setup(1.0)
    cam = cameras(tp, 1.0)[where]
    fm = V.trace_marks(caster, cells, cam, ratio=2)
    assert not (fm.marks & ~cells.nonempty_mask).any()
    ib = V.item_buffer(caster, cells, cam)
    assert ib.cell.shape == (cam.height, cam.width)
    vis = ib.visible_cells(cells.n_cells)
    assert not (vis & ~cells.nonempty_mask).any()


def test_top_cells_edge_cases():
    cells, counts = V.top_cells(np.full((3, 5), -1), 4)
    assert np.all(cells == -1) and np.all(counts == 0)
    cells, counts = V.top_cells(np.array([[7, 7, 2, 2, 9]]), 8)
    np.testing.assert_array_equal(cells[0], [2, 7, 9, -1, -1, -1, -1, -1])
    np.testing.assert_array_equal(counts[0], [2, 2, 1, 0, 0, 0, 0, 0])
    big = np.iinfo(np.int32).max - 1
    cells, _ = V.top_cells(np.array([[big, big, 0]]), 1)
    assert cells[0, 0] == big


@pytest.mark.parametrize("kwargs, match", [
    (dict(nmax=0), "nmax: expected a positive integer"),
    (dict(sub_uv=0), "sub_uv: expected a positive integer"),
    (dict(sub_uv=16, sub_st=16), "do not fit the uint16 hit counts"),
])
def test_bad_build_settings(kwargs, match):
    meshes, cells, tp, caster, _ = setup(1.0)
    with pytest.raises(V.VisibilityError, match=match):
        V.build_visibility(caster, cells, [tp], **kwargs)


def test_bad_lookup_settings():
    _, cells, _, _, field = setup(1.0)
    cam = Camera.create((0, 0, 4), (0, 0, 0), size=(4, 4))
    with pytest.raises(V.VisibilityError, match="filter: expected one of"):
        V.mark_field([field], cam, cells.n_cells, filter="bilinear")
    with pytest.raises(V.VisibilityError, match="ratio: expected a positive integer"):
        V.mark_field([field], cam, cells.n_cells, ratio=0)
    with pytest.raises(V.VisibilityError, match="cannot use 4"):
        V.mark_field([field], cam, cells.n_cells, nmax=4)


# Bug visibility-2 (fixed): a marking grid smaller than the field's cell ids
# was written out of bounds (heap corruption).  Kept in a child process.
CRASH = r"""
import numpy as np
from tests.hard_cases.test_visibility_hard import setup
from vizlf import visibility as V
from vizlf.geometry.camera import Camera
_, cells, tp, _, field = setup(1.0)
cam = Camera.create((0.2, 0.1, 4.0), (0, 0, 0), size=(64, 64))
try:
    V.mark_field([field], cam, 1, filter="uvst")
except V.VisibilityError as exc:
    print("refused:", exc)
"""


def test_too_small_marking_grid_is_refused_not_a_crash():
    from tests._support import ROOT

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", CRASH], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr[-300:]
    assert "refused:" in proc.stdout
