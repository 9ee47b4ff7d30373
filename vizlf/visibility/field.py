"""The visibility field's data: one field per parameterization.

Two variants (``fields.visibility.variant``):

``thesis`` (:class:`VisibilityField`, §3.2.2): ``cells`` (nu, nv, ns, nt,
n_max) int32 global cell ids, -1 = empty; per sample the cells are sorted by
decreasing hit count, ties by increasing cell id, padding last.  ``counts`` :
same shape, uint16 hits per cell (0 = empty).

``complete`` (:class:`CellSets`, the "several cells per sample (variable
size)" of §3.2.1): every cell any line of a sample hit, in the same order,
as compressed sparse rows: sample ``i`` (C order of the shape) holds
``ids[offsets[i]:offsets[i + 1]]`` with their hit ``counts``; ``n_max``
becomes a cap applied at lookup time.

Both expose the rows (:attr:`offsets`, :attr:`ids`) the compiled lookup reads.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vizlf._validation import check_int, format_bytes
from vizlf.errors import VisibilityError
from vizlf.vocabulary import FILTERS, check_choice
from vizlf.geometry.twoplane import TwoPlane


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

    variant = "thesis"

    @property
    def nmax(self) -> int:
        return int(self.cells.shape[-1])

    @cached_property
    def _rows(self) -> tuple[np.ndarray, np.ndarray]:
        flat = self.cells.reshape(-1, self.nmax)
        # The padding is last in every row, so a row's length is its count
        # of valid ids and the rows are the valid ids in stored order.
        lengths = np.count_nonzero(flat >= 0, axis=1)
        offsets = np.zeros(len(flat) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        return offsets, np.ascontiguousarray(flat[flat >= 0], dtype=np.int32)

    @property
    def offsets(self) -> np.ndarray:
        """(n_samples + 1,) int64 row starts of :attr:`ids`."""
        return self._rows[0]

    @property
    def ids(self) -> np.ndarray:
        """(entries,) int32 cell ids, the rows of ``cells`` without padding."""
        return self._rows[1]

    @cached_property
    def max_cell(self) -> int:
        """The largest cell id the field refers to (-1 if none): a marking
        grid must have more cells, the compiled kernels do not check."""
        return int(self.cells.max(initial=-1))

    def truncated(self, nmax: int) -> VisibilityField:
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


@dataclass(frozen=True, eq=False)
class CellSets:
    """Complete cell sets of one parameterization (variant ``complete``).

    Attributes
    ----------
    parameterization : TwoPlane
    offsets : (n_samples + 1,) int64, sample ``i``'s entries are
        ``offsets[i]:offsets[i + 1]`` (samples in C order of the shape).
    ids : (entries,) int32 global cell ids, per sample by decreasing hit
        count, ties by increasing id.
    counts : (entries,) uint16 hits of each cell.
    lines : (n_samples,) uint16 lines cast for each sample (the regular
        sub-grid plus the adaptive lines).
    sub_uv, sub_st : the regular sub-grid of the first round.
    """

    parameterization: TwoPlane
    offsets: np.ndarray
    ids: np.ndarray
    counts: np.ndarray
    lines: np.ndarray
    sub_uv: int = 3
    sub_st: int = 3

    variant = "complete"

    @cached_property
    def nmax(self) -> int:
        """The largest set: the width a fixed array would need."""
        return int(np.diff(self.offsets).max(initial=0))

    @cached_property
    def max_cell(self) -> int:
        return int(self.ids.max(initial=-1))

    @property
    def cells(self) -> np.ndarray:
        """The sets as the thesis's fixed array, (nu, nv, ns, nt, nmax) int32,
        -1 padded (what a fixed layout would have to store)."""
        return self.fixed()[0]

    def fixed(self, nmax: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(cells, counts)`` padded to ``nmax`` per sample (default the
        largest set), the first ``nmax`` entries of each set."""
        width = max(self.nmax if nmax is None else _check_nmax(nmax), 1)
        n = self.parameterization.n_samples
        lengths = np.minimum(np.diff(self.offsets), width)
        rows = np.repeat(np.arange(n), lengths)
        rank = np.arange(len(rows)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        src = self.offsets[rows] + rank
        cells = np.full((n, width), -1, dtype=np.int32)
        counts = np.zeros((n, width), dtype=np.uint16)
        cells[rows, rank] = self.ids[src]
        counts[rows, rank] = self.counts[src]
        shape = self.parameterization.shape + (width,)
        return cells.reshape(shape), counts.reshape(shape)

    def truncated(self, nmax: int) -> VisibilityField:
        """The thesis field with the ``nmax`` most-hit cells of each set."""
        cells, counts = self.fixed(nmax)
        return VisibilityField(self.parameterization, cells, counts, self.sub_uv, self.sub_st)

    @property
    def storage_bytes(self) -> int:
        return int(self.offsets.nbytes + self.ids.nbytes + self.counts.nbytes
                   + self.lines.nbytes)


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
                f"{format_bytes(self.field_bytes)} + working memory {format_bytes(self.work_bytes)}")


def _check_nmax(nmax) -> int:
    return check_int("nmax", nmax, error=VisibilityError)


def _check_sub(name: str, k) -> int:
    return check_int(name, k, error=VisibilityError)


def check_filter(name) -> str:
    """Return ``name`` if it is one of :data:`vizlf.vocabulary.FILTERS`."""
    return check_choice("filter", name, FILTERS, error=VisibilityError)
