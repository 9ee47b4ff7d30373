"""One evaluation per technique and frame: render, exact reference, metrics.

``vizlf render``, the viewer's render and stats panels, ``vizlf bench
visibility`` and the sweeps all call these, so that a number means the same
thing wherever it is shown.

The geometry techniques (full, culled, visibility tracing) are rendered by a
z-buffer renderer of the visualization layer; it is passed in (anything with
``frame(camera, marks) -> FrameResult`` and ``n_triangles``, e.g.
:class:`vizlf.viz.culling.CulledRenderer`), so that this core module never
imports VTK.  Their exact reference is the item buffer: one Embree ray per
pixel centre gives the visible triangle and cell of every pixel.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from vizlf.evaluation.metrics import hole_pixels, set_metrics


def visibility_errors(cells, item_buffer, marks: np.ndarray) -> dict:
    """How a set of marked cells compares with the exact visibility of a view.

    Parameters
    ----------
    cells : vizlf.geometry.cellgrid.SceneCells
    item_buffer : vizlf.visibility.ItemBuffer of the view.
    marks : (n_cells,) bool marked cells.

    Returns
    -------
    dict with ``holes`` ((rows, cols) bool: object pixels whose visible cell
    is not marked), ``holes_pct`` (of object pixels), ``pixel_holes_pct``
    (object pixels whose exactly visible triangle is not drawn: the error
    the user sees, :func:`vizlf.visibility.pixel_holes`), ``cells`` (marked),
    ``cells_pct`` (of non-empty cells), ``visible_cells`` (the exact set's
    size), ``missed_cells`` (visible, not marked), ``overdraw_cells``
    (marked, not visible).
    """
    from vizlf.visibility import pixel_holes

    holes, pct = hole_pixels(item_buffer.cell, marks)
    s = set_metrics(item_buffer.visible_cells(cells.n_cells), marks)
    n = int(np.count_nonzero(marks))
    return {"holes": holes, "holes_pct": pct,
            "pixel_holes_pct": pixel_holes(item_buffer, cells, marks)[1], "cells": n,
            "cells_pct": 100.0 * n / max(cells.n_nonempty, 1),
            "visible_cells": s["exact"], "missed_cells": s["missed"],
            "overdraw_cells": s["overdraw"]}


@dataclass
class GeometryFrame:
    """One frame of a geometry technique, measured against the item buffer.

    Attributes
    ----------
    image : (rows, cols, 3) uint8 render.
    marks : (n_cells,) bool cells drawn.
    errors : :func:`visibility_errors` of ``marks``.
    triangles : triangles sent to the z-buffer.
    ms_lookup, ms_list, ms_render : stage times (lookup + mark, triangle list,
        z-buffer render with read-back).
    stats : extra numbers of the technique (filter, ratio, coverage...).
    causes : vizlf.visibility.HoleCauses, the hole pixels split by cause.
    """

    image: np.ndarray
    marks: np.ndarray
    errors: dict
    triangles: int
    ms_lookup: float
    ms_list: float
    ms_render: float
    stats: dict = field(default_factory=dict)
    causes: object = None

    @property
    def holes(self) -> np.ndarray:
        return self.errors["holes"]

    @property
    def ms_total(self) -> float:
        return self.ms_lookup + self.ms_list + self.ms_render

    def summary(self, session) -> dict:
        """JSON-able numbers of the frame (no arrays)."""
        cells = session.cells
        causes = {} if self.causes is None else {
            f"holes_{k}_pct": v for k, v in self.causes.percentages().items()}
        return {**self.stats, **{k: v for k, v in self.errors.items() if k != "holes"},
                **causes,
                "cells_nonempty": cells.n_nonempty, "triangles": self.triangles,
                "triangles_total": int(cells.tri_base[-1]),
                "ms_lookup": self.ms_lookup, "ms_list": self.ms_list,
                "ms_render": self.ms_render, "ms_total": self.ms_total}


def geometry_frame(session, renderer, camera, lookup, *, brute: bool = False,
                   item_buffer=None, warm_up: bool = True) -> GeometryFrame:
    """Render a view by a geometry technique and measure it.

    Parameters
    ----------
    session : vizlf.session.Session
    renderer : z-buffer renderer (see the module docstring).
    camera : vizlf.geometry.camera.Camera
    lookup : ``lookup(camera) -> (marks, stats)``: the technique's cell
        marking (a visibility-field lookup, visibility tracing, ...).
    brute : render every triangle (brute force); the marks are then the
        non-empty cells.
    item_buffer : the view's exact visibility when the caller already has it.
    warm_up : run the lookup and the render once untimed first (compiled
        kernels, shaders, caches), so that the times are steady-state ones.
    """
    from vizlf.visibility import item_buffer as exact

    if warm_up:
        renderer.frame(camera, None if brute else lookup(camera)[0])
    t0 = time.perf_counter()
    marks, stats = lookup(camera)
    ms_lookup = 1e3 * (time.perf_counter() - t0)
    fr = renderer.frame(camera, None if brute else marks)
    ib = exact(session.caster, session.cells, camera) if item_buffer is None else item_buffer
    return GeometryFrame(fr.image, marks, visibility_errors(session.cells, ib, marks),
                         int(fr.triangles), ms_lookup, fr.ms_list, fr.ms_render, dict(stats),
                         hole_causes(session, camera, ib, marks, lookup))


def hole_causes(session, camera, item_buffer, marks, lookup=None):
    """The frame's hole pixels by cause (:func:`vizlf.visibility.explain`)
    for a :class:`FieldLookup`; tracing and brute force have one cause only,
    their 1:ratio rays ("resampling")."""
    from vizlf import visibility as V
    from vizlf.vocabulary import HOLE_CAUSES

    if isinstance(lookup, FieldLookup):
        return V.explain(lookup.fields, item_buffer, camera, session.cells, marks,
                         filter=lookup.filter, nmax=lookup.nmax, caster=session.caster)
    ib = item_buffer
    holes = (ib.cell >= 0) & ~marks[np.maximum(ib.cell, 0)]
    cause = np.where(holes, HOLE_CAUSES.index("resampling"), -1).astype(np.int8)
    return V.HoleCauses(cause, V.pixel_holes(ib, session.cells, marks)[0], ib.object_pixels)


def brute_lookup(session):
    """The brute-force technique's "marks": every non-empty cell."""
    return lambda camera: (session.cells.nonempty_mask.copy(), {})


class FieldLookup:
    """A visibility-field lookup (thesis Fig. 3.3) as a ``lookup(camera)``.

    A complete field (variant ``complete``) also casts, with Embree, the
    rays of object pixels no slab covers (the conservative fallback).
    """

    def __init__(self, session, fields, *, ratio: int, filter: str,
                 nmax: int | None = None):
        self.session, self.fields = session, fields
        self.ratio, self.filter, self.nmax = ratio, filter, nmax
        self.variant = fields[0].variant

    def __call__(self, camera):
        from vizlf.visibility import mark_field

        s = self.session
        fallback = (s.caster, s.cells) if self.variant == "complete" else None
        fm = mark_field(self.fields, camera, s.cells.n_cells, ratio=self.ratio,
                        filter=self.filter, nmax=self.nmax, fallback=fallback)
        rays = max(fm.rays, 1)
        return fm.marks, {"filter": self.filter, "ratio": self.ratio, "nmax": self.nmax,
                          "variant": self.variant, "coverage": fm.covered / rays,
                          "fallback_pct": 100.0 * fm.fallback / rays}


def field_lookup(session, fields, *, ratio: int, filter: str, nmax: int | None = None):
    """A :class:`FieldLookup`."""
    return FieldLookup(session, fields, ratio=ratio, filter=filter, nmax=nmax)


def trace_lookup(session, *, ratio: int):
    """Visibility tracing: cells hit by Embree rays cast at 1:ratio."""
    from vizlf.visibility import trace_marks

    def lookup(camera):
        return trace_marks(session.caster, session.cells, camera, ratio=ratio).marks, \
            {"ratio": ratio}
    return lookup
