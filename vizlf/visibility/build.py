"""Building visibility fields: ray cast the lines of every sample (§3.2.2)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vizlf._validation import format_bytes
from vizlf.errors import MemoryLimitError
from vizlf.geometry.twoplane import TwoPlane
from vizlf.visibility.field import (
    BuildEstimate,
    CellSets,
    VisibilityError,
    VisibilityField,
    _check_nmax,
    _check_sub,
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
    _check_parameterizations(parameterizations)
    est = estimate_build(parameterizations, nmax, sub_uv, sub_st, batch_rays)
    _check_limit(est, memory_limit, "visibility build needs about", "nmax")
    return est


def _check_parameterizations(parameterizations) -> None:
    if not parameterizations:
        raise VisibilityError("parameterizations: expected at least one")


def _check_limit(est: BuildEstimate, memory_limit, what: str, knob: str) -> None:
    """Refuse a build whose estimate exceeds ``memory_limit`` (bytes)."""
    if memory_limit is not None and est.total_bytes > memory_limit:
        raise MemoryLimitError(
            f"{what} {format_bytes(est.total_bytes)} ({est.describe()}), above the limit "
            f"of {format_bytes(int(memory_limit))}; lower the resolutions, the "
            f"supersampling or {knob}, or raise the limit")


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


# --------------------------------------------------------------------------
# Complete cell sets with adaptive sampling (variant "complete").

@dataclass(frozen=True)
class Adaptive:
    """Adaptive line sampling after the regular sub-grid.

    The strategies of guided visibility sampling (Wonka et al. 2006, *Guided
    Visibility Sampling*), adaptive global visibility sampling (Bittner et
    al. 2009) and GVS++ (Koch & Wimmer 2021), restricted to one 4D bin:
    **discontinuity subdivision** (two neighbouring lines of the sample that
    hit different cells get the line halfway between them, recursively, up
    to ``max_depth`` halvings), **border lines** (the bin's 16 corners and 8
    face centres, round 1), and ``random_lines`` uniformly random lines per
    round.  A sample stops after ``patience`` rounds in a row that found no
    new cell, at ``max_lines`` lines or after ``max_rounds`` rounds.  Random
    positions come from a counter-based hash of ``(seed, parameterization,
    sample, round, line)``: rebuilds are bit-identical whatever the batching.
    ``enabled = False`` keeps only the regular sub-grid.
    """

    enabled: bool = True
    patience: int = 2
    max_rounds: int = 12
    random_lines: int = 8
    max_lines: int = 1024
    max_depth: int = 8
    seed: int = 0

    def checked(self) -> Adaptive:
        for name in ("patience", "max_rounds", "max_lines", "max_depth"):
            _check_sub(f"adaptive.{name}", getattr(self, name))
        for name in ("random_lines", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise VisibilityError(f"adaptive.{name}: expected an integer >= 0, got {v!r}")
        if self.max_lines > np.iinfo(np.uint16).max:
            raise VisibilityError(f"adaptive.max_lines: at most 65535 (uint16 hit counts), "
                                  f"got {self.max_lines}")
        return self


@dataclass(frozen=True)
class BuildStats:
    """What a complete build did.

    Attributes
    ----------
    rays : lines cast in all.
    samples : samples of all parameterizations.
    new_cells_per_round : ``(sample, cell)`` pairs first found in each round,
        round 0 being the regular sub-grid (the convergence curve).
    lines_histogram_max : the most lines any sample cast.
    """

    rays: int
    samples: int
    new_cells_per_round: tuple[int, ...]
    lines_histogram_max: int

    @property
    def lines_per_sample(self) -> float:
        return self.rays / max(self.samples, 1)


def _regular_offsets(sub_uv: int, sub_st: int) -> np.ndarray:
    """(K, 4) positions of the regular sub-grid inside a bin, C order (the
    order of :meth:`TwoPlane.sample_lines`)."""
    ou = (np.arange(sub_uv) + 0.5) / sub_uv
    os_ = (np.arange(sub_st) + 0.5) / sub_st
    g = np.meshgrid(ou, ou, os_, os_, indexing="ij")
    return np.stack([x.ravel() for x in g], axis=1)


def _grid_pairs(sub_uv: int, sub_st: int) -> np.ndarray:
    """(P, 2) indices of sub-grid lines that are neighbours along one axis."""
    shape = (sub_uv, sub_uv, sub_st, sub_st)
    index = np.arange(int(np.prod(shape))).reshape(shape)
    pairs = []
    for axis in range(4):
        a = np.take(index, np.arange(shape[axis] - 1), axis=axis).ravel()
        b = np.take(index, np.arange(1, shape[axis]), axis=axis).ravel()
        pairs.append(np.stack([a, b], axis=1))
    return np.concatenate(pairs)


def _border_offsets() -> np.ndarray:
    """(24, 4): the bin's 16 corners and the centres of its 8 facets."""
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * 4, indexing="ij")).reshape(4, -1).T
    faces = []
    for axis in range(4):
        for side in (0.0, 1.0):
            f = np.full(4, 0.5)
            f[axis] = side
            faces.append(f)
    return np.concatenate([corners, np.array(faces)])



def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64 finalizer (Steele et al. 2014), elementwise on uint64."""
    with np.errstate(over="ignore"):
        x = x + np.uint64(0x9E3779B97F4A7C15)
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def _random_offsets(seed: int, param: int, samples: np.ndarray, rnd: int, n: int
                    ) -> np.ndarray:
    """(len(samples) * n, 4) uniform positions in [0, 1)^4, a pure function
    of ``(seed, param, sample, rnd, line, axis)``."""
    h = _mix(np.full(1, seed, dtype=np.uint64) ^ np.uint64(param))
    h = _mix(h ^ samples.astype(np.uint64))
    h = _mix(h ^ np.uint64(rnd))[:, None, None]
    j = (np.arange(n, dtype=np.uint64)[:, None] * np.uint64(4)
         + np.arange(4, dtype=np.uint64)[None, :])
    bits = _mix(h ^ j[None, :, :])
    return ((bits >> np.uint64(11)).astype(np.float64) * 2.0 ** -53).reshape(-1, 4)


def _cast_cells(caster, scene_cells, p: TwoPlane, coords: np.ndarray,
                batch_rays: int) -> np.ndarray:
    """Cell of the first hit of each line ``coords`` (-1 none), in batches."""
    out = np.empty(len(coords), dtype=np.int64)
    for a in range(0, len(coords), batch_rays):
        o, d = p.coords_to_lines(coords[a:a + batch_rays])
        hits = caster.cast(o, d)
        out[a:a + batch_rays] = scene_cells.cell_of_hits(hits.object_id, hits.tri_id,
                                                         hits.point)
    return out


def _first_in_row(rows: np.ndarray, room: np.ndarray) -> np.ndarray:
    """Mask keeping, per row, the first ``room[row]`` entries (rows sorted)."""
    first = np.searchsorted(rows, rows, side="left")
    return (np.arange(len(rows)) - first) < room[rows]


def _complete_batch(caster, scene_cells, p: TwoPlane, param: int, start: int, stop: int,
                    sub_uv: int, sub_st: int, ad: Adaptive, batch_rays: int,
                    curve: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, cells and line counts of samples ``start..stop-1``; adds each
    round's new (sample, cell) pairs to ``curve``."""
    m = stop - start
    flat = np.arange(start, stop)
    idx = np.stack(np.unravel_index(flat, p.shape), axis=1).astype(np.float64)
    grid = _regular_offsets(sub_uv, sub_st)
    k = len(grid)
    cells0 = _cast_cells(caster, scene_cells, p,
                         (idx[:, None, :] + grid[None]).reshape(-1, 4), batch_rays)
    span = np.int64(scene_cells.n_cells + 1)
    rows_all = [np.repeat(np.arange(m), k)]
    cells_all = [cells0]
    key0 = rows_all[0] * span + cells0
    seen = np.unique(key0[cells0 >= 0])
    _add_round(curve, 0, len(seen))
    lines = np.full(m, k, dtype=np.int64)
    if not ad.enabled:
        return np.concatenate(rows_all), np.concatenate(cells_all), lines
    cells0 = cells0.reshape(m, k)
    gp = _grid_pairs(sub_uv, sub_st)
    ca, cb = cells0[:, gp[:, 0]], cells0[:, gp[:, 1]]
    prow, pi = np.nonzero(ca != cb)
    pa, pb = grid[gp[pi, 0]], grid[gp[pi, 1]]
    pca, pcb = ca[prow, pi], cb[prow, pi]
    depth = np.ones(len(prow), dtype=np.int64)
    idle = np.zeros(m, dtype=np.int64)
    active = np.ones(m, dtype=bool)
    border = _border_offsets()
    for rnd in range(1, ad.max_rounds + 1):
        if not active.any():
            break
        live = active[prow] & (depth <= ad.max_depth)
        prow, pa, pb, pca, pcb, depth = (x[live] for x in (prow, pa, pb, pca, pcb, depth))
        act = np.flatnonzero(active)
        parts_rows = [prow]
        parts_offs = [0.5 * (pa + pb)]
        if rnd == 1:
            parts_rows.append(np.repeat(act, len(border)))
            parts_offs.append(np.tile(border, (len(act), 1)))
        if ad.random_lines:
            parts_rows.append(np.repeat(act, ad.random_lines))
            parts_offs.append(_random_offsets(ad.seed, param, flat[act], rnd, ad.random_lines))
        rows = np.concatenate(parts_rows)
        offs = np.concatenate(parts_offs)
        is_mid = np.zeros(len(rows), dtype=bool)
        is_mid[:len(prow)] = True
        pair_of = np.full(len(rows), -1, dtype=np.int64)
        pair_of[:len(prow)] = np.arange(len(prow))
        order = np.argsort(rows, kind="stable")
        rows, offs, is_mid, pair_of = rows[order], offs[order], is_mid[order], pair_of[order]
        keep = _first_in_row(rows, ad.max_lines - lines)
        rows, offs, is_mid, pair_of = rows[keep], offs[keep], is_mid[keep], pair_of[keep]
        got = _cast_cells(caster, scene_cells, p, idx[rows] + offs, batch_rays)
        lines += np.bincount(rows, minlength=m)
        rows_all.append(rows)
        cells_all.append(got)
        ok = got >= 0
        keys = rows[ok] * span + got[ok]
        new = np.unique(keys[~np.isin(keys, seen, assume_unique=False)])
        seen = np.union1d(seen, new)
        _add_round(curve, rnd, len(new))
        found = np.bincount(new // span, minlength=m) > 0
        idle = np.where(found, 0, idle + 1)
        active &= (idle < ad.patience) & (lines < ad.max_lines)
        # Children of the halved pairs whose ends still differ.
        mids = np.flatnonzero(is_mid)
        j, cm = pair_of[mids], got[mids]
        mo = offs[mids]
        left, right = pca[j] != cm, cm != pcb[j]
        prow = np.concatenate([prow[j][left], prow[j][right]])
        pa, pb = (np.concatenate([pa[j][left], mo[right]]),
                  np.concatenate([mo[left], pb[j][right]]))
        pca, pcb = (np.concatenate([pca[j][left], cm[right]]),
                    np.concatenate([cm[left], pcb[j][right]]))
        depth = np.concatenate([depth[j][left], depth[j][right]]) + 1
    return np.concatenate(rows_all), np.concatenate(cells_all), lines


def _add_round(curve: list, rnd: int, n: int) -> None:
    while len(curve) <= rnd:
        curve.append(0)
    curve[rnd] += int(n)


def _rank_sets(rows: np.ndarray, cells: np.ndarray, m: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR of each row's distinct cells by decreasing count, ties by id."""
    ok = cells >= 0
    span = np.int64(max(int(cells.max(initial=0)) + 1, 1))
    keys, n = np.unique(rows[ok] * span + cells[ok], return_counts=True)
    row, cell = keys // span, keys % span
    order = np.lexsort((cell, -n, row))
    row, cell, n = row[order], cell[order], n[order]
    offsets = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(np.bincount(row, minlength=m), out=offsets[1:])
    return offsets, cell.astype(np.int32), n.astype(np.uint16)


def estimate_complete(parameterizations: Sequence[TwoPlane], sub_uv: int = 3,
                      sub_st: int = 3, adaptive: Adaptive | None = None,
                      batch_rays: int = 1 << 20) -> BuildEstimate:
    """Upper bounds of a complete build: every sample at its line cap, each
    line a distinct cell."""
    ad = (adaptive or Adaptive()).checked()
    k = _check_sub("sub_uv", sub_uv) ** 2 * _check_sub("sub_st", sub_st) ** 2
    cap = max(ad.max_lines, k) if ad.enabled else k
    samples = sum(p.n_samples for p in parameterizations)
    per_batch = max(1, int(batch_rays) // cap)
    field = samples * (8 + 2) + samples * cap * _ENTRY_BYTES
    # Per batch: every line's row and cell (int64) kept until the ranking,
    # its pair record (two 4D positions, cells, depth) and the rays in flight.
    work = (min(samples, per_batch) * cap * (16 + 96)
            + min(samples * cap, int(batch_rays)) * _BYTES_PER_RAY + _BYTES_PER_BATCH)
    return BuildEstimate(samples, samples * cap, field, work)


def build_complete(caster, scene_cells, parameterizations: Sequence[TwoPlane], *,
                   sub_uv: int = 3, sub_st: int = 3, adaptive: Adaptive | None = None,
                   memory_limit: float | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   batch_rays: int = 1 << 20) -> tuple[list[CellSets], BuildStats]:
    """Complete cell sets: every cell any line of a sample hit (§3.2.1's
    "several cells per sample (variable size)"), found by the regular
    sub-grid of the thesis build and then by :class:`Adaptive` sampling.

    With ``adaptive.enabled = False`` the lines are those of
    :func:`build_visibility`, so its field is each set's first ``nmax``.

    Returns
    -------
    fields : list of CellSets, in the order of ``parameterizations``.
    stats : BuildStats
    """
    est, ad = check_complete(parameterizations, sub_uv, sub_st, adaptive, memory_limit,
                             batch_rays)
    sub_uv, sub_st = int(sub_uv), int(sub_st)
    per_batch = complete_batch_samples(sub_uv, sub_st, ad, batch_rays)
    curve: list = []
    done = 0
    fields = []
    for pi, p in enumerate(parameterizations):
        parts = []
        for start in range(0, p.n_samples, per_batch):
            stop = min(start + per_batch, p.n_samples)
            parts.append(complete_samples(caster, scene_cells, p, pi, start, stop,
                                          sub_uv=sub_uv, sub_st=sub_st, adaptive=ad,
                                          batch_rays=batch_rays, curve=curve))
            done += stop - start
            if progress is not None:
                progress(done, est.samples)
        fields.append(join_sets(p, parts, sub_uv, sub_st))
    return fields, complete_stats(fields, curve)


def check_complete(parameterizations: Sequence[TwoPlane], sub_uv, sub_st,
                   adaptive: Adaptive | None = None, memory_limit: float | None = None,
                   batch_rays: int = 1 << 20) -> tuple[BuildEstimate, Adaptive]:
    """Validate complete-build settings and bound its memory before any
    work; returns the estimate and the checked :class:`Adaptive`."""
    sub_uv, sub_st = _check_sub("sub_uv", sub_uv), _check_sub("sub_st", sub_st)
    ad = (adaptive or Adaptive()).checked()
    k = sub_uv ** 2 * sub_st ** 2
    if k + (ad.max_lines if ad.enabled else 0) > np.iinfo(np.uint16).max:
        raise VisibilityError(f"sub_uv, sub_st: {k} lines per sample plus the adaptive "
                              f"ones do not fit the uint16 hit counts (at most 65535)")
    _check_parameterizations(parameterizations)
    est = estimate_complete(parameterizations, sub_uv, sub_st, ad, batch_rays)
    _check_limit(est, memory_limit, "complete visibility build needs up to",
                 "adaptive.max_lines")
    return est, ad


def complete_batch_samples(sub_uv: int, sub_st: int, ad: Adaptive,
                           batch_rays: int = 1 << 20) -> int:
    """Samples per batch of a complete build (its lines at their cap fit
    ``batch_rays``)."""
    k = sub_uv ** 2 * sub_st ** 2
    return max(1, int(batch_rays) // max(k, ad.max_lines if ad.enabled else k))


def complete_samples(caster, scene_cells, p: TwoPlane, param: int, start: int, stop: int,
                     *, sub_uv: int, sub_st: int, adaptive: Adaptive,
                     batch_rays: int = 1 << 20, curve: list | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The complete sets of samples ``start..stop-1`` (C order) of
    parameterization number ``param`` alone, in batches of
    :func:`complete_batch_samples`; adds each round's new pairs to ``curve``.

    Every line of a sample, adaptive ones included, depends only on that
    sample (the random ones on ``(seed, param, sample, round)``), so any
    partition into ranges (a batch, a block of a distributed build,
    :mod:`vizlf.distributed`) joined by :func:`join_sets` gives the bits of
    one whole build.

    Returns
    -------
    offsets : (m + 1,) int64 from 0; ids : int32; counts : uint16;
    lines : (m,) uint16, as in :class:`CellSets`.
    """
    curve = [] if curve is None else curve
    per_batch = complete_batch_samples(sub_uv, sub_st, adaptive, batch_rays)
    parts = []
    for a in range(start, stop, per_batch):
        b = min(a + per_batch, stop)
        r, c, n = _complete_batch(caster, scene_cells, p, param, a, b, sub_uv, sub_st,
                                  adaptive, int(batch_rays), curve)
        offsets, ids, counts = _rank_sets(r, c, b - a)
        parts.append((offsets, ids, counts, n.astype(np.uint16)))
    return _join(parts)


def _join(parts) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    offsets = [np.zeros(1, np.int64)]
    base = 0
    for o, _, _, _ in parts:
        offsets.append(o[1:] + base)
        base += int(o[-1])
    return (np.concatenate(offsets),
            np.concatenate([p[1] for p in parts] or [np.zeros(0, np.int32)]),
            np.concatenate([p[2] for p in parts] or [np.zeros(0, np.uint16)]),
            np.concatenate([p[3] for p in parts] or [np.zeros(0, np.uint16)]))


def join_sets(p: TwoPlane, parts, sub_uv: int, sub_st: int) -> CellSets:
    """One parameterization's :class:`CellSets` from the
    :func:`complete_samples` of consecutive ranges covering it, in order."""
    offsets, ids, counts, lines = _join(parts)
    return CellSets(p, offsets, ids, counts, lines, sub_uv, sub_st)


def complete_stats(fields: Sequence[CellSets], curve: Sequence[int]) -> BuildStats:
    """What a complete build did, from its fields and convergence curve."""
    return BuildStats(sum(int(f.lines.sum(dtype=np.int64)) for f in fields),
                      sum(f.parameterization.n_samples for f in fields), tuple(curve),
                      max(int(f.lines.max(initial=0)) for f in fields))
