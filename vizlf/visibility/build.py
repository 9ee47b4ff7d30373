"""Building visibility fields: ray cast the lines of every sample (§3.2.2)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from vizlf.errors import MemoryLimitError
from vizlf.geometry.twoplane import TwoPlane
from vizlf.visibility.field import (
    BuildEstimate,
    VisibilityError,
    VisibilityField,
    _check_nmax,
    _check_sub,
    _mib,
)

# Working memory per ray in flight during a build: float64 lines and their
# float32 copies, the Hits record (t, ids, point, two normals, bary, flag),
# the cell id and the int64 sort keys and temporaries; plus, per batch, the
# caster's and the ranking's fixed-size arrays.  Measured (tracemalloc, the
# hard-case scene): at most ~360 bytes per ray at 2**16-ray batches and
# ~0.4 MiB fixed; rounded up so that the estimate bounds the peak.
_BYTES_PER_RAY = 400
_BYTES_PER_BATCH = 1 << 20
_ENTRY_BYTES = 4 + 2  # int32 cell + uint16 count


def estimate_build(parameterizations: Sequence[TwoPlane], nmax: int = 1,
                   sub_uv: int = 3, sub_st: int = 3,
                   batch_rays: int = 1 << 20) -> BuildEstimate:
    """Samples, rays and bytes a build of these parameterizations needs.

    Returns
    -------
    BuildEstimate
    """
    nmax = _check_nmax(nmax)
    k = _check_sub("sub_uv", sub_uv) ** 2 * _check_sub("sub_st", sub_st) ** 2
    samples = sum(p.n_samples for p in parameterizations)
    rays = samples * k
    in_flight = min(rays, max(int(batch_rays), k))
    return BuildEstimate(samples, rays, samples * nmax * _ENTRY_BYTES,
                         in_flight * _BYTES_PER_RAY + _BYTES_PER_BATCH)


def build_visibility(caster, scene_cells, parameterizations: Sequence[TwoPlane], *,
                     nmax: int = 1, sub_uv: int = 3, sub_st: int = 3,
                     memory_limit: float | None = None,
                     progress: Callable[[int, int], None] | None = None,
                     batch_rays: int = 1 << 20) -> list[VisibilityField]:
    """Build one visibility field per parameterization (thesis §3.2.2).

    Each sample casts ``sub_uv**2 * sub_st**2`` lines from its uv cell
    through its st cell (as rays from the uv plane towards st), finds the cell
    of each first hit, and keeps the ``nmax`` most-hit cells (ties: lower cell
    id first).  The result depends only on the inputs: two builds are
    bit-identical.

    Parameters
    ----------
    caster : vizlf.geometry.raycast.RayCaster (anything with ``cast(o, d) -> Hits``).
    scene_cells : vizlf.geometry.cellgrid.SceneCells
    parameterizations : sequence of TwoPlane
    nmax : cells kept per sample.
    sub_uv, sub_st : supersampling grid on each plane (1 = the centre line).
    memory_limit : bytes; refuse (MemoryLimitError) if the estimate exceeds it.
    progress : called as ``progress(done_samples, total_samples)``.
    batch_rays : rays cast per call to the caster.

    Returns
    -------
    list of VisibilityField, in the order of ``parameterizations``.
    """
    est = check_build(parameterizations, nmax, sub_uv, sub_st, memory_limit, batch_rays)
    nmax, sub_uv, sub_st = int(nmax), int(sub_uv), int(sub_st)
    k = sub_uv ** 2 * sub_st ** 2
    per_batch = max(1, int(batch_rays) // k)
    done = 0
    fields = []
    for p in parameterizations:
        cells = np.full(p.shape + (nmax,), -1, dtype=np.int32)
        counts = np.zeros(p.shape + (nmax,), dtype=np.uint16)
        flat_cells = cells.reshape(-1, nmax)
        flat_counts = counts.reshape(-1, nmax)
        for start in range(0, p.n_samples, per_batch):
            stop = min(start + per_batch, p.n_samples)
            idx = np.stack(np.unravel_index(np.arange(start, stop), p.shape), axis=1)
            flat_cells[start:stop], flat_counts[start:stop] = visibility_samples(
                caster, scene_cells, p, idx, nmax=nmax, sub_uv=sub_uv, sub_st=sub_st)
            done += stop - start
            if progress is not None:
                progress(done, est.samples)
        fields.append(VisibilityField(p, cells, counts, sub_uv, sub_st))
    return fields


def check_build(parameterizations: Sequence[TwoPlane], nmax, sub_uv, sub_st,
                memory_limit: float | None = None, batch_rays: int = 1 << 20
                ) -> BuildEstimate:
    """Validate build settings and bound the build's memory before any work;
    returns the :class:`BuildEstimate`."""
    nmax = _check_nmax(nmax)
    sub_uv, sub_st = _check_sub("sub_uv", sub_uv), _check_sub("sub_st", sub_st)
    k = sub_uv ** 2 * sub_st ** 2
    if k > np.iinfo(np.uint16).max:
        raise VisibilityError(f"sub_uv, sub_st: {k} lines per sample do not fit the "
                              f"uint16 hit counts (at most 65535)")
    if not parameterizations:
        raise VisibilityError("parameterizations: expected at least one")
    est = estimate_build(parameterizations, nmax, sub_uv, sub_st, batch_rays)
    if memory_limit is not None and est.total_bytes > memory_limit:
        raise MemoryLimitError(
            f"visibility build needs about {_mib(est.total_bytes)} "
            f"({est.describe()}), above the limit of {_mib(int(memory_limit))}; "
            f"lower the resolutions, the supersampling or nmax, or raise the limit")
    return est


def visibility_samples(caster, scene_cells, parameterization: TwoPlane, idx: np.ndarray,
                       *, nmax: int, sub_uv: int, sub_st: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The field entries of the samples ``idx`` ((m, 4) int indices) alone.

    Each sample depends only on its own lines, so any partition of the
    samples into blocks (a batch here, a chunk of a distributed build,
    :mod:`vizlf.distributed`) gives the same bits as one whole build.

    Returns
    -------
    cells : (m, nmax) int32; counts : (m, nmax) uint16 (as :func:`top_cells`).
    """
    k = sub_uv ** 2 * sub_st ** 2
    o, d = parameterization.sample_lines(idx, sub_uv, sub_st)
    hits = caster.cast(o, d)
    hit_cells = scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point)
    return top_cells(np.asarray(hit_cells).reshape(len(idx), k), nmax)


def top_cells(hit_cells: np.ndarray, nmax: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``nmax`` most frequent cells of each row.

    Parameters
    ----------
    hit_cells : (m, k) int array of cell ids, -1 = no hit (ignored).
    nmax : int

    Returns
    -------
    cells : (m, nmax) int32, by decreasing count, ties by increasing id, -1 pad.
    counts : (m, nmax) uint16, 0 in the padding.
    """
    hit_cells = np.asarray(hit_cells, dtype=np.int64)
    m, k = hit_cells.shape
    cells = np.full((m, nmax), -1, dtype=np.int32)
    counts = np.zeros((m, nmax), dtype=np.uint16)
    rows = np.broadcast_to(np.arange(m)[:, None], (m, k))
    ok = hit_cells >= 0
    if not ok.any():
        return cells, counts
    span = int(hit_cells.max()) + 1
    keys, n = np.unique(rows[ok] * span + hit_cells[ok], return_counts=True)
    row, cell = keys // span, keys % span
    order = np.lexsort((cell, -n, row))
    row, cell, n = row[order], cell[order], n[order]
    first = np.searchsorted(row, row, side="left")
    rank = np.arange(len(row)) - first
    keep = rank < nmax
    cells[row[keep], rank[keep]] = cell[keep]
    counts[row[keep], rank[keep]] = n[keep]
    return cells, counts
