"""Image-space errors of culled frames: pixel holes against a pixel diff of
rendered images, and the split of hole pixels by cause on scenes where the
cause is known."""

from __future__ import annotations

import functools
import os

import numpy as np
import pytest

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from vizlf import visibility as V  # noqa: E402
from vizlf.errors import VisibilityError  # noqa: E402
from vizlf.evaluation.metrics import hole_pixels  # noqa: E402
from vizlf.geometry import mesh as M  # noqa: E402
from vizlf.geometry.camera import Camera  # noqa: E402
from vizlf.geometry.cellgrid import SceneCells  # noqa: E402
from vizlf.geometry.fitting import fit_parameterizations  # noqa: E402
from vizlf.geometry.raycast import RayCaster  # noqa: E402
from vizlf.geometry.twoplane import Rectangle, TwoPlane  # noqa: E402
from vizlf.visibility import holes as H  # noqa: E402
from vizlf.visibility.build import Adaptive, build_complete  # noqa: E402
from vizlf.vocabulary import HOLE_CAUSES  # noqa: E402

CAMERA = Camera.create((0.5, 0.6, 6.0), (0.2, 0.0, -0.6), (0, 1, 0), 35.0, (96, 80))


@functools.cache
def scene():
    # Two overlapping objects with several cells each: triangles span cells,
    # so cell holes and pixel holes differ.
    meshes = [M.sphere(radius=1.0, resolution=20),
              M.transform(M.box(size=1.2), translate=(1.1, 0.2, -1.6), rotate=(10, 35, 0))]
    return meshes, SceneCells(meshes, [(4, 4, 4), (3, 3, 3)]), RayCaster(meshes)


def front_slab(uv_res=(4, 4), st_res=(8, 8)):
    st_r = Rectangle.create((0, 0, 1.05), (0, 0, 1), (0, 1, 0), 5.0, 5.0, st_res)
    uv_r = Rectangle.create((0, 0, 10), (0, 0, 1), (0, 1, 0), 10.0, 10.0, uv_res)
    return TwoPlane(uv_r, st_r, "front")


def test_pixel_holes_are_the_pixels_a_culled_render_gets_wrong():
    from vizlf.viz.culling import CulledRenderer

    meshes, cells, caster = scene()
    ib = V.item_buffer(caster, cells, CAMERA)
    # Distinct flat colours: a pixel changes whenever another triangle (or
    # the background) shows through.
    colors = [(1.0, 0.2, 0.1), (0.1, 0.3, 1.0)]
    rng = np.random.default_rng(4)
    with CulledRenderer(meshes, cells, CAMERA.size, colors=colors, background=(0, 0, 0)) as r:
        full = r.frame(CAMERA, cells.nonempty_mask).image.astype(int)
        for _ in range(3):
            marks = cells.nonempty_mask & (rng.random(cells.n_cells) < 0.6)
            culled = r.frame(CAMERA, marks).image.astype(int)
            differ = np.abs(full - culled).sum(axis=2) > 0
            mask, pct = H.pixel_holes(ib, cells, marks)
            _, cell_pct = hole_pixels(ib.cell, marks)
            assert 0 < pct < cell_pct  # some cell holes are drawn through other cells
            # Equal up to rasterization at edges (a pixel centre the ray sees
            # on one side of an edge while VTK fills it from the other).
            assert np.count_nonzero(mask != differ) <= 0.01 * np.count_nonzero(ib.cell >= 0)


def test_causes_split_the_cell_holes_of_a_thesis_field():
    meshes, cells, caster = scene()
    p = front_slab()
    thesis = V.build_visibility(caster, cells, [p], nmax=3)
    ib = V.item_buffer(caster, cells, CAMERA)
    fm = V.mark_field(thesis, CAMERA, cells.n_cells, ratio=6, nmax=1)
    hc = H.explain(thesis, ib, CAMERA, cells, fm.marks, nmax=1, caster=caster)
    holes, _ = hole_pixels(ib.cell, fm.marks)
    np.testing.assert_array_equal(hc.cause >= 0, holes)
    counts = hc.counts()
    assert sum(counts.values()) == holes.sum()
    assert counts["truncation"] > 0 and counts["resampling"] > 0
    assert hc.pixel_holes.sum() == sum(hc.counts(pixel=True).values()) < holes.sum()
    # What each cause claims, checked pixel by pixel against the field: a
    # truncated cell comes back with nmax 3; at 1:1 no hole is resampling.
    cut = hc.cause == HOLE_CAUSES.index("truncation")
    wider = V.mark_field(thesis, CAMERA, cells.n_cells, ratio=1, nmax=3).marks
    assert np.mean(wider[ib.cell[cut]]) > 0.8
    exact = V.mark_field(thesis, CAMERA, cells.n_cells, ratio=1, nmax=1)
    hc1 = H.explain(thesis, ib, CAMERA, cells, exact.marks, nmax=1, caster=caster)
    assert hc1.counts()["resampling"] == 0
    with pytest.raises(VisibilityError, match="caster: needed to explain the holes"):
        H.explain(thesis, ib, CAMERA, cells, fm.marks, nmax=1)


def test_rays_outside_every_slab_are_outside():
    meshes, cells, caster = scene()
    p = front_slab()
    (field,), _ = build_complete(caster, cells, [p], adaptive=Adaptive(enabled=False))
    side = Camera.create((8.0, 0.5, -0.5), (0, 0, -0.5), (0, 1, 0), 35.0, (48, 40))
    ib = V.item_buffer(caster, cells, side)
    fm = V.mark_field([field], side, cells.n_cells)
    hc = H.explain([field], ib, side, cells, fm.marks)
    assert hc.counts()["outside"] == ib.object_pixels > 0
    # The fallback casts those rays: at 1:1 it leaves no hole at all.
    fb = V.mark_field([field], side, cells.n_cells, fallback=(caster, cells))
    assert H.pixel_holes(ib, cells, fb.marks)[1] == 0.0


def test_complete_field_of_a_convex_object_leaves_no_pixel_hole():
    sphere = [M.sphere(radius=1.0, resolution=24)]
    cells = SceneCells(sphere, [(4, 4, 4)])
    caster = RayCaster(sphere)
    cams = [Camera.create(pos, (0, 0, 0), (0, 1, 0), 35.0, (64, 64))
            for pos in ((0.0, 0.0, 5.0), (1.5, 1.0, 4.5), (-1.2, -0.8, 4.8))]
    slabs = fit_parameterizations([[-1, -1, -1], [1, 1, 1]], cams, samples=8, uv_samples=4)
    fields, _ = build_complete(caster, cells, slabs)
    for cam in cams:
        ib = V.item_buffer(caster, cells, cam)
        fm = V.mark_field(fields, cam, cells.n_cells, filter="uvst")
        assert fm.covered > 0 and H.pixel_holes(ib, cells, fm.marks)[1] == 0.0
        assert H.explain(fields, ib, cam, cells, fm.marks, filter="uvst").counts(
            pixel=True)["outside"] == 0
