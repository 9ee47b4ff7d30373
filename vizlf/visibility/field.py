"""The visibility field's data: one field per parameterization (thesis §3.2.2).

``cells`` : (nu, nv, ns, nt, n_max) int32 global cell ids, -1 = empty; per
sample the cells are sorted by decreasing hit count, ties by increasing cell
id, padding last.  ``counts`` : same shape, uint16 hits per cell (0 = empty).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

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

    @property
    def nmax(self) -> int:
        return int(self.cells.shape[-1])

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
    """Return ``name`` if it is one of :data:`vizlf.vocabulary.FILTERS`."""
    return check_choice("filter", name, FILTERS, error=VisibilityError)
