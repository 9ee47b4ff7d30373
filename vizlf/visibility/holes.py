"""Image-space errors of a culled frame and their causes.

Two hole metrics, both over the object pixels of the exact item buffer:

- **cell holes** (``holes_pct``, :func:`vizlf.evaluation.metrics.hole_pixels`):
  the pixel's visible *cell* is not marked (the thesis's definition);
- **pixel holes** (``pixel_holes_pct``, :func:`pixel_holes`): the pixel's
  visible *triangle* is not drawn.  A cell hole whose triangle is drawn
  through another marked cell (triangles overlapping several cells) shows
  nothing wrong; this is the error the user sees, and it equals a pixel diff
  of the full and the culled z-buffer renders (up to rasterization).

Each cell-hole pixel is classified by its own camera ray (:func:`explain`):

``outside``
    the pixel's ray crosses no parameterization (no slab covers it);
``resampling``
    the samples the pixel's own ray would look up (with the frame's filter
    and ``nmax``) do hold its cell: only the 1:ratio resampling lost it;
``truncation``
    those samples' lines hit the cell, but ``nmax`` cut it (thesis fields:
    the sample's build lines are cast again to know);
``never_sampled``
    no line of those samples hit the cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from vizlf.errors import VisibilityError
from vizlf.geometry.kernels import bilinear_axis
from vizlf.visibility.field import check_filter
from vizlf.vocabulary import HOLE_CAUSES


def drawn_triangles(scene_cells, marks: np.ndarray) -> np.ndarray:
    """(total triangles,) bool: the triangles a culled frame of ``marks``
    draws, by scene-wide id ``tri_base[object] + triangle``."""
    drawn = np.zeros(int(scene_cells.tri_base[-1]), dtype=bool)
    for k, tris in enumerate(scene_cells.triangles_of_cells(np.flatnonzero(marks))):
        drawn[scene_cells.tri_base[k] + tris] = True
    return drawn


def pixel_holes(item_buffer, scene_cells, marks: np.ndarray) -> tuple[np.ndarray, float]:
    """Object pixels whose exactly visible triangle is not drawn.

    Returns
    -------
    mask : (rows, cols) bool
    pct : percentage of object pixels (0.0 without object pixels).
    """
    obj = item_buffer.object_id >= 0
    drawn = drawn_triangles(scene_cells, marks)
    holes = np.zeros(obj.shape, dtype=bool)
    tri = scene_cells.tri_base[item_buffer.object_id[obj]] + item_buffer.tri_id[obj]
    holes[obj] = ~drawn[tri]
    n = int(np.count_nonzero(obj))
    return holes, 100.0 * np.count_nonzero(holes) / n if n else 0.0


@numba.njit(cache=True, nogil=True)
def _neighbour_samples(coords, shape, filter_uv, filter_st, out):
    """Flat indices of the samples each coordinate looks up (as the lookup
    kernel does), -1 padded; ``out`` is (n, 16)."""
    nu, nv, ns, nt = shape
    for i in range(coords.shape[0]):
        u0, u1, _ = bilinear_axis(coords[i, 0], nu, filter_uv)
        v0, v1, _ = bilinear_axis(coords[i, 1], nv, filter_uv)
        s0, s1, _ = bilinear_axis(coords[i, 2], ns, filter_st)
        t0, t1, _ = bilinear_axis(coords[i, 3], nt, filter_st)
        k = 0
        for iu in range(u0, u1 + 1):
            for iv in range(v0, v1 + 1):
                for js in range(s0, s1 + 1):
                    for jt in range(t0, t1 + 1):
                        out[i, k] = ((iu * nv + iv) * ns + js) * nt + jt
                        k += 1
        for j in range(k, 16):
            out[i, j] = -1


@dataclass(frozen=True)
class HoleCauses:
    """Hole pixels of one frame, split by cause.

    Attributes
    ----------
    cause : (rows, cols) int8, index into :data:`vizlf.vocabulary.HOLE_CAUSES`
        for every cell-hole pixel, -1 elsewhere.
    pixel_holes : (rows, cols) bool, the pixel holes (a subset of the cell
        holes).
    object_pixels : object pixels of the frame.
    """

    cause: np.ndarray
    pixel_holes: np.ndarray
    object_pixels: int

    def counts(self, pixel: bool = False) -> dict[str, int]:
        """Hole pixels per cause (cell holes, or pixel holes with ``pixel``)."""
        c = self.cause[self.pixel_holes] if pixel else self.cause[self.cause >= 0]
        return {name: int(np.count_nonzero(c == i)) for i, name in enumerate(HOLE_CAUSES)}

    def percentages(self, pixel: bool = False) -> dict[str, float]:
        """Hole pixels per cause, in % of object pixels."""
        n = max(self.object_pixels, 1)
        return {k: 100.0 * v / n for k, v in self.counts(pixel).items()}


def _members(samples: np.ndarray, cells: np.ndarray, offsets: np.ndarray, ids: np.ndarray,
             nmax: int) -> np.ndarray:
    """Whether ``cells[i]`` is among the first ``nmax`` ids of any sample of
    row ``samples[i]`` (-1 padded); shape ``(n,)``."""
    n, k = samples.shape
    out = np.zeros(n, dtype=bool)
    for j in range(k):
        s = samples[:, j]
        ok = s >= 0
        if not ok.any():
            continue
        a = offsets[s[ok]]
        b = np.minimum(offsets[s[ok] + 1], a + nmax)
        cnt = b - a
        # Every (pixel, entry) pair of this neighbour, compared at once.
        rows = np.repeat(np.flatnonzero(ok), cnt)
        idx = np.repeat(a - np.cumsum(cnt) + cnt, cnt) + np.arange(int(cnt.sum()))
        hit = np.zeros(n, dtype=bool)
        hit[rows[ids[idx] == cells[rows]]] = True
        out |= hit
    return out


def _build_sets(caster, scene_cells, field, samples: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Every cell the build lines of the given samples hit, as rows indexed
    by flat sample id (thesis fields keep only ``nmax`` of them)."""
    from vizlf.visibility.build import _rank_sets

    p = field.parameterization
    need = np.unique(samples[samples >= 0])
    idx = np.stack(np.unravel_index(need, p.shape), axis=1)
    k = field.sub_uv ** 2 * field.sub_st ** 2
    o, d = p.sample_lines(idx, field.sub_uv, field.sub_st)
    hits = caster.cast(o, d)
    hit_cells = np.asarray(scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point))
    offsets, ids, _ = _rank_sets(np.repeat(need, k), hit_cells, p.n_samples)
    return offsets, ids


def explain(fields: Sequence, item_buffer, camera, scene_cells, marks: np.ndarray, *,
            filter: str = "none", nmax: int | None = None, caster=None) -> HoleCauses:
    """Classify the cell-hole pixels of a frame by cause (module docstring).

    Parameters
    ----------
    fields : the frame's fields (thesis or complete).
    item_buffer : the frame's exact :class:`~vizlf.visibility.ItemBuffer`.
    camera : the frame's camera (the pixel rays are cast from it).
    marks : the frame's marking grid.
    filter, nmax : the lookup's settings.
    caster : needed for thesis fields (their build lines are cast again to
        tell truncation from never sampled).

    Returns
    -------
    HoleCauses
    """
    check_filter(filter)
    cell_img = item_buffer.cell
    obj = cell_img >= 0
    holes = np.zeros(cell_img.shape, dtype=bool)
    holes[obj] = ~marks[cell_img[obj]]
    cause = np.full(cell_img.shape, -1, dtype=np.int8)
    rr, cc = np.nonzero(holes)
    cells = cell_img[rr, cc].astype(np.int64)
    o, d = camera.pixel_rays(rr + 0.5, cc + 0.5)
    todo = np.ones(len(rr), dtype=bool)
    label = np.full(len(rr), HOLE_CAUSES.index("outside"), dtype=np.int8)
    fu, fs = filter in ("uv", "uvst"), filter in ("st", "uvst")
    for field in fields:
        p = field.parameterization
        coords, ok = p.ray_coords(o, d)
        ok &= todo
        todo &= ~ok
        if not ok.any():
            continue
        samples = np.empty((int(ok.sum()), 16), dtype=np.int64)
        _neighbour_samples(coords[ok], p.shape, fu, fs, samples)
        cap = field.nmax if nmax is None else int(nmax)
        stored = _members(samples, cells[ok], field.offsets, field.ids, cap)
        if field.variant == "complete":
            sampled = _members(samples, cells[ok], field.offsets, field.ids, field.nmax)
        else:
            if caster is None:
                raise VisibilityError("caster: needed to explain the holes of a thesis field")
            sampled = stored.copy()
            if not stored.all():
                offsets, ids = _build_sets(caster, scene_cells, field, samples[~stored])
                sampled[~stored] = _members(samples[~stored], cells[ok][~stored], offsets,
                                            ids, np.iinfo(np.int32).max)
        label[ok] = np.where(stored, HOLE_CAUSES.index("resampling"),
                             np.where(sampled, HOLE_CAUSES.index("truncation"),
                                      HOLE_CAUSES.index("never_sampled")))
    cause[rr, cc] = label
    pix, _ = pixel_holes(item_buffer, scene_cells, marks)
    return HoleCauses(cause, pix, int(np.count_nonzero(obj)))
