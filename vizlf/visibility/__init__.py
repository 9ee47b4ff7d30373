"""The visibility field (thesis chapter 3).

A visibility field stores, for every sample ``(u, v, s, t)`` of a two-plane
parameterization, the ``n_max`` cells most often hit by the lines of that
sample (a 4D item buffer, §3.2.2).  At render time the field is resampled along
the camera rays that cross both rectangles, the cells found are marked in a
marking grid over the scene's global cell ids, and only the triangles of marked
cells are sent to the z-buffer (Fig. 3.3).

This module also holds the two baselines measured against the field:
visibility tracing (§3.3.2, rays cast at render time) and the exact item
buffer (one ray per pixel), and the temporal ring of marking grids (§3.3.3).

Arrays
------
``cells`` : (nu, nv, ns, nt, n_max) int32 global cell ids, -1 = empty; per
sample the cells are sorted by decreasing hit count, ties by increasing cell
id, padding last.  ``counts`` : same shape, uint16 hits per cell (0 = empty).
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numba
import numpy as np

from vizlf import store
from vizlf._validation import FieldFileError, MemoryLimitError, VizlfError
from vizlf.geometry.mesh import cache_dir
from vizlf.geometry.kernels import bilinear_axis, pack_twoplane
from vizlf.geometry.kernels import ray_coords as _ray_coords
from vizlf.geometry.twoplane import TwoPlane

FILTERS = ("none", "uv", "st", "uvst")

# Working memory per ray in flight during a build: float64 lines and their
# float32 copies, the Hits record (t, ids, point, two normals, bary, flag),
# the cell id and the int64 sort keys and temporaries; plus, per batch, the
# caster's and the ranking's fixed-size arrays.  Measured (tracemalloc, the
# hard-case scene): at most ~360 bytes per ray at 2**16-ray batches and
# ~0.4 MiB fixed; rounded up so that the estimate bounds the peak.
_BYTES_PER_RAY = 400
_BYTES_PER_BATCH = 1 << 20
_ENTRY_BYTES = 4 + 2  # int32 cell + uint16 count


class VisibilityError(VizlfError):
    """A visibility setting is invalid (filter name, n_max...)."""


@dataclass(frozen=True, eq=False)
class VisibilityField:
    """The visibility field of one parameterization.

    Attributes
    ----------
    parameterization : TwoPlane
    cells : (nu, nv, ns, nt, n_max) int32, global cell ids, -1 = empty.
    counts : (nu, nv, ns, nt, n_max) uint16, hits of each cell.
    sub_uv, sub_st : supersampling grid used at build time (lines per sample
        = ``sub_uv**2 * sub_st**2``).
    """

    parameterization: TwoPlane
    cells: np.ndarray
    counts: np.ndarray
    sub_uv: int = 3
    sub_st: int = 3

    @property
    def nmax(self) -> int:
        return int(self.cells.shape[-1])

    @cached_property
    def max_cell(self) -> int:
        """The largest cell id the field refers to (-1 if none): a marking
        grid must have more cells, the compiled kernels do not check."""
        return int(self.cells.max(initial=-1))

    def truncated(self, nmax: int) -> "VisibilityField":
        """The field with only the ``nmax`` most-hit cells per sample.

        Identical to building with ``nmax`` directly, because the cells of a
        sample are stored in the build's deterministic order.
        """
        nmax = _check_nmax(nmax)
        if nmax > self.nmax:
            raise VisibilityError(f"nmax: the field holds {self.nmax} cells per sample, "
                                  f"cannot use {nmax}")
        return VisibilityField(self.parameterization,
                               np.ascontiguousarray(self.cells[..., :nmax]),
                               np.ascontiguousarray(self.counts[..., :nmax]),
                               self.sub_uv, self.sub_st)


@dataclass(frozen=True)
class BuildEstimate:
    """What a build will cost, known before anything is allocated."""

    samples: int
    rays: int
    field_bytes: int
    work_bytes: int

    @property
    def total_bytes(self) -> int:
        return self.field_bytes + self.work_bytes

    def describe(self) -> str:
        return (f"{self.samples:,} samples, {self.rays:,} rays, field "
                f"{_mib(self.field_bytes)} + working memory {_mib(self.work_bytes)}")


def _mib(n: int) -> str:
    return f"{n / 2**20:.1f} MiB"


def _check_nmax(nmax) -> int:
    if isinstance(nmax, bool) or not isinstance(nmax, (int, np.integer)) or nmax < 1:
        raise VisibilityError(f"nmax: expected a positive integer, got {nmax!r}")
    return int(nmax)


def _check_sub(name: str, k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise VisibilityError(f"{name}: expected a positive integer, got {k!r}")
    return int(k)


def check_filter(name) -> str:
    """Return ``name`` if it is one of :data:`FILTERS`."""
    if name not in FILTERS:
        raise VisibilityError(f"filter: expected one of {', '.join(FILTERS)}, got {name!r}")
    return name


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
            o, d = p.sample_lines(idx, sub_uv, sub_st)
            hits = caster.cast(o, d)
            hit_cells = scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point)
            top, top_counts = top_cells(np.asarray(hit_cells).reshape(stop - start, k),
                                        nmax)
            flat_cells[start:stop] = top
            flat_counts[start:stop] = top_counts
            done += stop - start
            if progress is not None:
                progress(done, est.samples)
        fields.append(VisibilityField(p, cells, counts, sub_uv, sub_st))
    return fields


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
# Render time: resample the field and mark cells.

@numba.njit(cache=True, nogil=True, inline="always")
def _mark_sample(cells, u, v, s, t, filter_uv, filter_st, nmax, marks):
    """Mark the cells of the samples around continuous ``(u, v, s, t)``."""
    # Filtering takes the union of the samples a bilinear filter would blend.
    u0, u1, _ = bilinear_axis(u, cells.shape[0], filter_uv)
    v0, v1, _ = bilinear_axis(v, cells.shape[1], filter_uv)
    s0, s1, _ = bilinear_axis(s, cells.shape[2], filter_st)
    t0, t1, _ = bilinear_axis(t, cells.shape[3], filter_st)
    for iu in range(u0, u1 + 1):
        for iv in range(v0, v1 + 1):
            for js in range(s0, s1 + 1):
                for jt in range(t0, t1 + 1):
                    for k in range(nmax):
                        c = cells[iu, iv, js, jt, k]
                        if c < 0:
                            break
                        marks[c] = True


@numba.njit(cache=True, nogil=True)
def _mark_kernel(coords, valid, cells, filter_uv, filter_st, nmax, marks):
    for i in range(coords.shape[0]):
        if valid[i]:
            _mark_sample(cells, coords[i, 0], coords[i, 1], coords[i, 2], coords[i, 3],
                         filter_uv, filter_st, nmax, marks)


@numba.njit(cache=True, nogil=True)
def _mark_camera_kernel(o, forward, right, up, xs, ys, todo, planes, cells,
                        filter_uv, filter_st, nmax, marks):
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
            _mark_sample(cells, u, v, s, t, filter_uv, filter_st, nmax, marks)
    return covered


def _check_ratio(ratio) -> int:
    if isinstance(ratio, bool) or not isinstance(ratio, (int, np.integer)) or ratio < 1:
        raise VisibilityError(f"ratio: expected a positive integer, got {ratio!r}")
    return int(ratio)


def _check_use(field: VisibilityField, nmax) -> int:
    nmax = field.nmax if nmax is None else _check_nmax(nmax)
    if nmax > field.nmax:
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
                 np.ascontiguousarray(valid, dtype=np.bool_), field.cells,
                 filter in ("uv", "uvst"), filter in ("st", "uvst"), nmax, marks)


@dataclass(frozen=True)
class FrameMarks:
    """Marks of one frame.

    Attributes
    ----------
    marks : (n_cells,) bool
    rays : resampling rays generated (the whole image at 1:ratio).
    covered : rays that crossed some parameterization (and were looked up).
    """

    marks: np.ndarray
    rays: int
    covered: int


def mark_field(fields: Sequence[VisibilityField], camera, n_cells: int, *,
               ratio: int = 1, filter: str = "none",
               nmax: int | None = None) -> FrameMarks:
    """Resample the field for a camera and mark the cells found (Fig. 3.3).

    One ray per ``ratio x ratio`` pixel block (the rays of
    ``camera.rays(ratio)``), looked up in the first field whose
    parameterization it crosses as a ray (:meth:`TwoPlane.ray_coords`); rays crossing
    none mark nothing.  The loop is compiled: the rays are never materialized.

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
        p = field.parameterization
        covered += _mark_camera_kernel(
            camera.position, camera.forward, camera.right, camera.up, xs, ys, todo,
            pack_twoplane(p), field.cells,
            filter in ("uv", "uvst"), filter in ("st", "uvst"),
            field.nmax if nmax is None else int(nmax), marks)
    return FrameMarks(marks, rows * cols, int(covered))


def trace_marks(caster, scene_cells, camera, *, ratio: int = 1) -> FrameMarks:
    """Visibility tracing (§3.3.2): cast the 1:ratio rays, mark the hit cells."""
    origins, directions, _ = camera.rays(ratio)
    hits = caster.cast(origins, directions)
    ids = np.asarray(scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point))
    marks = np.zeros(int(scene_cells.n_cells), dtype=bool)
    marks[ids[ids >= 0]] = True
    return FrameMarks(marks, len(origins), int(np.count_nonzero(hits.hit)))


@dataclass(frozen=True)
class ItemBuffer:
    """The exact visibility of one image (one Embree ray per pixel centre).

    Attributes
    ----------
    object_id, tri_id, cell : (rows, cols) int32, -1 for background pixels.
    """

    object_id: np.ndarray
    tri_id: np.ndarray
    cell: np.ndarray

    @property
    def object_pixels(self) -> int:
        return int(np.count_nonzero(self.cell >= 0))

    def visible_cells(self, n_cells: int) -> np.ndarray:
        """(n_cells,) bool, the exact set of visible cells."""
        out = np.zeros(int(n_cells), dtype=bool)
        out[self.cell[self.cell >= 0]] = True
        return out


def item_buffer(caster, scene_cells, camera) -> ItemBuffer:
    """Per pixel: the visible triangle and the cell holding its visible point."""
    origins, directions, shape = camera.rays(1)
    hits = caster.cast(origins, directions)
    ids = np.asarray(scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point))
    return ItemBuffer(np.asarray(hits.object_id, dtype=np.int32).reshape(shape),
                      np.asarray(hits.tri_id, dtype=np.int32).reshape(shape),
                      ids.astype(np.int32).reshape(shape))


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


# --------------------------------------------------------------------------
# Storage through vizlf.store.

KIND = "visibility"


def field_params(fields: Sequence[VisibilityField]) -> dict:
    """JSON-able parameters that identify a set of fields."""
    return {"nmax": fields[0].nmax, "sub_uv": fields[0].sub_uv,
            "sub_st": fields[0].sub_st,
            "parameterizations": [{"name": f.parameterization.name,
                                   "shape": list(f.parameterization.shape)}
                                  for f in fields]}


def field_arrays(fields: Sequence[VisibilityField]) -> dict[str, np.ndarray]:
    """The arrays stored for a set of fields: ``cells_<i>``, ``counts_<i>``."""
    arrays = {}
    for i, f in enumerate(fields):
        arrays[f"cells_{i}"] = f.cells
        arrays[f"counts_{i}"] = f.counts
    return arrays


def fields_from_arrays(path, arrays: dict, params: dict,
                       parameterizations: Sequence[TwoPlane]) -> list[VisibilityField]:
    """Rebuild fields from stored arrays, checking they fit the parameterizations."""
    stored = params.get("parameterizations", [])
    if len(stored) != len(parameterizations):
        raise FieldFileError(f"{path}: holds {len(stored)} parameterizations, the scene "
                             f"has {len(parameterizations)}")
    fields = []
    for i, p in enumerate(parameterizations):
        cells, counts = arrays.get(f"cells_{i}"), arrays.get(f"counts_{i}")
        if cells is None or counts is None:
            raise FieldFileError(f"{path}: missing the arrays of parameterization {i}")
        if (cells.ndim != 5 or cells.shape[:4] != p.shape or cells.shape != counts.shape
                or cells.dtype != np.int32 or counts.dtype != np.uint16):
            raise FieldFileError(f"{path}: arrays of parameterization {i} have shape "
                                 f"{cells.shape} {cells.dtype}, expected {p.shape} + "
                                 f"(nmax,) int32")
        fields.append(VisibilityField(p, cells, counts, int(params["sub_uv"]),
                                      int(params["sub_st"])))
    return fields


def save_visibility(path, fields: Sequence[VisibilityField], scene_hash: str):
    """Save fields with :func:`vizlf.store.save_field`; returns its report."""
    return store.save_field(path, field_arrays(fields), kind=KIND,
                            params=field_params(fields), scene_hash=scene_hash)


def load_visibility(path, parameterizations: Sequence[TwoPlane], scene_hash: str
                    ) -> list[VisibilityField]:
    """Load fields saved by :func:`save_visibility` for these parameterizations.

    Raises FieldFileError if the file is missing, corrupted, stale (another
    scene hash) or does not match the parameterizations.
    """
    arrays, params, _ = store.load_field(path, kind=KIND, scene_hash=scene_hash)
    return fields_from_arrays(path, arrays, params, parameterizations)


# --------------------------------------------------------------------------
# A scene's visibility field, reused from its file or built.

DEFAULTS = {"nmax": 1, "supersampling": (3, 3), "filters": ("none",), "ratio": 1,
            "memory_limit_mib": 2048.0}


def scene_settings(scene) -> dict:
    """The scene's ``[fields.visibility]`` values, defaults filled in."""
    return {**DEFAULTS, **dict(scene.fields.get("visibility", {}))}


def default_field_path(scene) -> Path:
    """``<vizlf cache>/fields/<scene name>-visibility.zarr``."""
    return cache_dir() / "fields" / f"{scene.name}-visibility.zarr"


def field_hash(scene_hash: str, nmax: int, sub_uv: int, sub_st: int) -> str:
    """The inputs of a field: the scene and the build settings."""
    text = f"{scene_hash}|visibility|nmax={nmax}|sub={sub_uv}x{sub_st}"
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class SceneField:
    """A scene's fields and how they were obtained.

    Attributes
    ----------
    fields : list of VisibilityField, one per parameterization.
    report : vizlf.store.StoreReport of the read or the write (sizes, ratio).
    built : whether the field was built now (else reused from the file).
    build_seconds : build time (0 when reused).
    estimate : BuildEstimate of a build with these settings.
    path : the field file.
    """

    fields: list
    report: object
    built: bool
    build_seconds: float
    estimate: BuildEstimate
    path: object

    @property
    def rays_per_second(self) -> float:
        return self.estimate.rays / self.build_seconds if self.build_seconds > 0 else 0.0


def scene_visibility(scene, caster, scene_cells, *, nmax: int | None = None,
                     path=None, rebuild: bool = False,
                     progress: Callable[[int, int], None] | None = None) -> SceneField:
    """Load the scene's visibility field from ``path``, or build and save it.

    A file built for other inputs (scene, nmax, supersampling) is stale and
    rebuilt; a truncated or corrupted one too.  The scene's
    ``memory_limit_mib`` bounds the build.
    """
    cfg = scene_settings(scene)
    nmax = cfg["nmax"] if nmax is None else _check_nmax(nmax)
    sub_uv, sub_st = (int(k) for k in cfg["supersampling"])
    params = list(scene.parameterizations)
    path = Path(path) if path is not None else default_field_path(scene)
    est = estimate_build(params, nmax, sub_uv, sub_st)
    timing = {"seconds": 0.0}

    def build():
        t0 = time.perf_counter()
        fields = build_visibility(caster, scene_cells, params, nmax=nmax, sub_uv=sub_uv,
                                  sub_st=sub_st,
                                  memory_limit=float(cfg["memory_limit_mib"]) * 2**20,
                                  progress=progress)
        timing["seconds"] = time.perf_counter() - t0
        return field_arrays(fields), field_params(fields)

    arrays, stored_params, report, built = store.load_or_build(
        path, kind=KIND, scene_hash=field_hash(scene.hash, nmax, sub_uv, sub_st),
        build=build, rebuild=rebuild)
    fields = fields_from_arrays(path, arrays, stored_params, params)
    return SceneField(fields, report, built, timing["seconds"], est, path)
