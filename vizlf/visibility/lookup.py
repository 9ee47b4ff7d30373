"""Render time: resample the field along camera rays and mark cells
(Fig. 3.3), and the temporal ring of marking grids (§3.3.3)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from vizlf._validation import check_int
from vizlf.geometry.kernels import bilinear_axis, pack_twoplane
from vizlf.geometry.kernels import ray_coords as _ray_coords
from vizlf.visibility.field import (
    VisibilityError,
    VisibilityField,
    _check_nmax,
    check_filter,
)


@numba.njit(cache=True, nogil=True, inline="always")
def _mark_sample(offsets, ids, shape, u, v, s, t, filter_uv, filter_st, nmax, marks, seen):
    """Mark the first ``nmax`` cells of the samples around continuous
    ``(u, v, s, t)``; a sample's cells are ``ids[offsets[i]:offsets[i+1]]``.
    ``seen`` flags the samples already marked this frame: neighbouring rays
    look up mostly the same samples, and a sample's cells need marking once."""
    nu, nv, ns, nt = shape
    # Filtering takes the union of the samples a bilinear filter would blend.
    u0, u1, _ = bilinear_axis(u, nu, filter_uv)
    v0, v1, _ = bilinear_axis(v, nv, filter_uv)
    s0, s1, _ = bilinear_axis(s, ns, filter_st)
    t0, t1, _ = bilinear_axis(t, nt, filter_st)
    for iu in range(u0, u1 + 1):
        for iv in range(v0, v1 + 1):
            for js in range(s0, s1 + 1):
                for jt in range(t0, t1 + 1):
                    flat = ((iu * nv + iv) * ns + js) * nt + jt
                    if seen[flat]:
                        continue
                    seen[flat] = True
                    a = offsets[flat]
                    b = min(offsets[flat + 1], a + nmax)
                    for e in range(a, b):
                        marks[ids[e]] = True


@numba.njit(cache=True, nogil=True)
def _mark_kernel(coords, valid, offsets, ids, shape, filter_uv, filter_st, nmax, marks, seen):
    for i in range(coords.shape[0]):
        if valid[i]:
            _mark_sample(offsets, ids, shape, coords[i, 0], coords[i, 1], coords[i, 2],
                         coords[i, 3], filter_uv, filter_st, nmax, marks, seen)


@numba.njit(cache=True, nogil=True)
def _mark_camera_kernel(o, forward, right, up, xs, ys, todo, planes, offsets, ids, shape,
                        filter_uv, filter_st, nmax, marks, seen):
    """Fused Fig. 3.3 loop: block ray -> (u, v, s, t) -> mark.  ``planes`` is
    the packed 2PP (:func:`vizlf.geometry.kernels.pack_twoplane`); rays
    looked up are cleared in ``todo``; returns their count."""
    covered = 0
    for i in range(ys.shape[0]):
        for j in range(xs.shape[0]):
            r = i * xs.shape[0] + j
            if not todo[r]:
                continue
            d0 = forward[0] + xs[j] * right[0] + ys[i] * up[0]
            d1 = forward[1] + xs[j] * right[1] + ys[i] * up[1]
            d2 = forward[2] + xs[j] * right[2] + ys[i] * up[2]
            dnorm = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            ok, u, v, s, t = _ray_coords(planes, o[0], o[1], o[2], d0, d1, d2, dnorm)
            if not ok:
                continue
            todo[r] = False
            covered += 1
            _mark_sample(offsets, ids, shape, u, v, s, t, filter_uv, filter_st, nmax, marks,
                         seen)
    return covered


def _check_ratio(ratio) -> int:
    return check_int("ratio", ratio, error=VisibilityError)


def _check_use(field: VisibilityField, nmax) -> int:
    nmax = field.nmax if nmax is None else _check_nmax(nmax)
    # A complete field's nmax is a cap: sets shorter than it are used whole.
    if nmax > field.nmax and field.variant == "thesis":
        raise VisibilityError(f"nmax: the field holds {field.nmax} cells per sample, "
                              f"cannot use {nmax}")
    return nmax


def _check_grid(fields: Sequence[VisibilityField], n_cells: int, name: str) -> None:
    top = max(f.max_cell for f in fields) if fields else -1
    if top >= n_cells:
        raise VisibilityError(f"{name}: the field refers to cell ids up to {top}, "
                              f"got a grid of {n_cells}")


def mark_coords(field: VisibilityField, coords: np.ndarray, valid: np.ndarray,
                marks: np.ndarray, *, filter: str = "none",
                nmax: int | None = None) -> None:
    """Mark, in place, the cells the field gives for continuous coordinates.

    Parameters
    ----------
    field : VisibilityField
    coords : (n, 4) float64 continuous ``(u, v, s, t)``.
    valid : (n,) bool, only these rows are looked up.
    marks : (n_cells,) bool marking grid, updated in place.
    filter : one of :data:`FILTERS`: ``none`` = nearest sample, ``uv`` /
        ``st`` = union of the 4 neighbouring samples on that plane, ``uvst`` =
        union of the 16.
    nmax : use only the first ``nmax`` cells of each sample (default all).
    """
    check_filter(filter)
    nmax = _check_use(field, nmax)
    _check_grid([field], len(marks), "marks")
    _mark_kernel(np.ascontiguousarray(coords, dtype=np.float64),
                 np.ascontiguousarray(valid, dtype=np.bool_), field.offsets, field.ids,
                 field.parameterization.shape, filter in ("uv", "uvst"),
                 filter in ("st", "uvst"), nmax, marks,
                 np.zeros(field.parameterization.n_samples, dtype=np.bool_))


@dataclass(frozen=True)
class FrameMarks:
    """Marks of one frame.

    Attributes
    ----------
    marks : (n_cells,) bool
    rays : resampling rays generated (the whole image at 1:ratio).
    covered : rays that crossed some parameterization (and were looked up).
    fallback : rays no parameterization covers that meet the objects'
        bounding box, cast with Embree instead (0 without a fallback).
    fallback_seconds : time spent casting them.
    """

    marks: np.ndarray
    rays: int
    covered: int
    fallback: int = 0
    fallback_seconds: float = 0.0


def mark_field(fields: Sequence[VisibilityField], camera, n_cells: int, *,
               ratio: int = 1, filter: str = "none",
               nmax: int | None = None, fallback=None) -> FrameMarks:
    """Resample the field for a camera and mark the cells found (Fig. 3.3).

    One ray per ``ratio x ratio`` pixel block (the rays of
    ``camera.rays(ratio)``), looked up in the first field whose
    parameterization it crosses as a ray (:meth:`TwoPlane.ray_coords`).  Rays
    crossing none mark nothing, unless ``fallback = (caster, scene_cells)``
    is given: then they are cast with Embree and their hit cells marked
    (conservative: no ray of the image is dropped).  The loop is compiled:
    the rays are never materialized.

    Returns
    -------
    FrameMarks
    """
    check_filter(filter)
    ratio = _check_ratio(ratio)
    for field in fields:
        _check_use(field, nmax)
    _check_grid(fields, int(n_cells), "n_cells")
    marks = np.zeros(int(n_cells), dtype=bool)
    rows, cols = camera.block_shape(ratio)
    hx, hy = camera.half_extent()
    xs = (2.0 * camera.block_centres(cols, camera.width, ratio) / camera.width - 1.0) * hx
    ys = (1.0 - 2.0 * camera.block_centres(rows, camera.height, ratio) / camera.height) * hy
    todo = np.ones(rows * cols, dtype=bool)
    covered = 0
    for field in fields:
        covered += _mark_camera_kernel(
            camera.position, camera.forward, camera.right, camera.up, xs, ys, todo,
            pack_twoplane(field.parameterization), field.offsets, field.ids,
            field.parameterization.shape, filter in ("uv", "uvst"),
            filter in ("st", "uvst"), _check_use(field, nmax), marks,
            np.zeros(field.parameterization.n_samples, dtype=np.bool_))
    if fallback is None or not todo.any():
        return FrameMarks(marks, rows * cols, int(covered))
    t0 = time.perf_counter()
    caster, scene_cells = fallback
    # Only rays that meet the objects' bounding box (padded by a millionth of
    # its diagonal) can hit anything: with slabs fitted to the path that
    # leaves almost none to cast.
    pad = 1e-6 * float(np.linalg.norm(caster.hi - caster.lo))
    _drop_missing_box(camera.position, camera.forward, camera.right, camera.up, xs, ys, todo,
                      caster.lo - pad, caster.hi + pad)
    r, c = np.divmod(np.flatnonzero(todo), cols)
    origins, directions = camera.pixel_rays(
        camera.block_centres(rows, camera.height, ratio)[r],
        camera.block_centres(cols, camera.width, ratio)[c])
    hits = caster.cast(origins, directions)
    ids = np.asarray(scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point))
    marks[ids[ids >= 0]] = True
    return FrameMarks(marks, rows * cols, int(covered), len(r), time.perf_counter() - t0)


@numba.njit(cache=True, nogil=True)
def _drop_missing_box(o, forward, right, up, xs, ys, todo, lo, hi):
    """Clear ``todo`` for the block rays that miss the box ``[lo, hi]`` (slab
    test): they cannot hit anything, so the fallback need not cast them."""
    for i in range(ys.shape[0]):
        for j in range(xs.shape[0]):
            r = i * xs.shape[0] + j
            if not todo[r]:
                continue
            t_in, t_out = 0.0, np.inf
            for k in range(3):
                dk = forward[k] + xs[j] * right[k] + ys[i] * up[k]
                if dk == 0.0:
                    if o[k] < lo[k] or o[k] > hi[k]:
                        t_in, t_out = 1.0, 0.0
                    continue
                t1 = (lo[k] - o[k]) / dk
                t2 = (hi[k] - o[k]) / dk
                t_in = max(t_in, min(t1, t2))
                t_out = min(t_out, max(t1, t2))
            if t_in > t_out:
                todo[r] = False


class MarkRing:
    """Temporal coherence (§3.3.3): a ring of ``n`` marking grids.

    Every frame's marks go into all the grids; the oldest grid, which holds
    exactly the last ``n`` frames, is the one rendered, then it is cleared and
    becomes the newest.
    """

    def __init__(self, n_cells: int, n: int = 1):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise VisibilityError(f"temporal: expected a positive number of frames, "
                                  f"got {n!r}")
        self.grids = np.zeros((int(n), int(n_cells)), dtype=bool)
        self.oldest = 0

    @property
    def n(self) -> int:
        return self.grids.shape[0]

    def push(self, marks: np.ndarray) -> np.ndarray:
        """Add one frame's marks; return the cells to render (n_cells,) bool."""
        self.grids |= marks
        out = self.grids[self.oldest].copy()
        self.grids[self.oldest] = False
        self.oldest = (self.oldest + 1) % self.n
        return out
