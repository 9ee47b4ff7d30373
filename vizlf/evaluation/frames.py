"""One evaluation per technique and frame: render, exact reference, metrics.

``vizlf render``, the viewer's render and stats panels, ``vizlf bench
visibility``, ``vizlf bench relight``, the results pages' scripts and the
sweeps (through the benches) all call these, so that a number means the same
thing wherever it is shown.

Relighting (:func:`relight_frame`): the relit view against the same view
ray traced through Embree with the same lights, materials and shading
(:func:`vizlf.relighting.reference_render`), compared over the whole image
(:func:`compare_to_reference`).

The geometry techniques (full, culled, visibility tracing) are rendered by a
z-buffer renderer of the visualization layer; it is passed in (anything with
``frame(camera, marks) -> FrameResult`` and ``n_triangles``, e.g.
:class:`vizlf.viz.culling.CulledRenderer`), so that this core module never
imports VTK.  Their exact reference is the item buffer: one Embree ray per
pixel centre gives the visible triangle and cell of every pixel.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from vizlf.errors import VizlfError
from vizlf.evaluation.metrics import (angular_error_deg, coverage_mismatch, delta_e_2000,
                                      hole_pixels, psnr, split_by_silhouette_distance,
                                      relative_point_error, set_metrics, silhouette_band)
from vizlf.shading import encode_srgb8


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


def drawn_mask(res, ref):
    """The object pixels a relit view draws.  Without a mask (A0 of a
    radiance-only field) the method draws the object wherever the reference
    has it, inside the overlap only."""
    return ref.mask & res.inside if res.mask is None else res.mask


def error_mask(res, ref, shown=None):
    """The pixels a view's colour errors are taken over: the object pixels of
    either image, so an object pixel the light field leaves empty counts
    with the background the method drew there, and the pixels both call
    background whose displayed colours differ (a background blended with the
    object, as A0's quadrilinear filter leaves around a silhouette): a
    visible difference is an error wherever it is.  ``shown``: the two
    images' displayed sRGB values (:func:`~vizlf.shading.encode_srgb8`),
    when the caller has them."""
    a, b = shown if shown is not None else (encode_srgb8(res.image), encode_srgb8(ref.image))
    return drawn_mask(res, ref) | ref.mask | np.any(a != b, axis=-1)


def compare_to_reference(res, ref, scene_size: float, *, band_px: int = 2,
                         per_pixel: bool = False) -> dict:
    """Image-space errors of a rendered view against its ray-traced reference,
    over the whole image.

    Colour errors (CIEDE2000, PSNR on the displayed sRGB values) are taken
    over :func:`error_mask`: the object pixels of either image, so an object
    pixel the light field leaves empty (outside the projected overlap of its
    two rectangles, or a hole) counts with the background the method drew
    there (a blank image never scores better than a partial one), and every
    other pixel whose displayed colour differs from the reference's.
    ``uncovered_pct`` is the percentage of the reference's object pixels
    outside the overlap.  Normal and point errors are over the pixels that
    are object in both.
    ``_band``/``_interior`` variants split them by the reference's silhouette
    band (``band_px`` pixels each side); ``deltaE_by_distance`` gives the
    colour error by distance from the silhouette
    (:data:`~vizlf.evaluation.metrics.SILHOUETTE_BANDS`) and
    ``deltaE_part_by_distance`` each band's part of ``deltaE_mean`` (the
    parts add up to it).  Coverage mismatch
    counts pixels that are object in one image only, ``coverage_outward``
    those drawn object where the reference is background and
    ``coverage_inward`` the reverse inside the projected overlap (outside
    it: ``uncovered_pct``), whose balance shows a coverage that leans
    outward or inward; ``clamped_pixels`` /
    ``clamped_pct`` the rendered object pixels whose negative value was
    clamped to 0 (:attr:`vizlf.relighting.RelightResult.clamped`).

    An error over no pixel is undefined (None), never a perfect 0: with no
    object pixel in either image (an object too small to cover a pixel, or
    out of view) every error is None and ``object_pixels`` is 0.

    With ``per_pixel`` the result also holds the maps the numbers come from
    (arrays, so not JSON): ``deltaE_map`` (rows, cols) CIEDE2000 and
    ``error_mask`` (rows, cols) bool, the pixels it is taken over (the
    viewer's ΔE map shows them without computing CIEDE2000 again).
    """
    if res.image.shape != ref.image.shape:
        raise VizlfError(f"res and ref: image shapes differ, {res.image.shape} vs "
                         f"{ref.image.shape}")
    mine = drawn_mask(res, ref)
    a = encode_srgb8(res.image)
    b = encode_srgb8(ref.image)
    union = error_mask(res, ref, (a, b))
    both = mine & ref.mask
    band, interior = silhouette_band(ref.mask, band_px)
    n_obj = int(ref.mask.sum())
    out = {"uncovered_pct": 100.0 * int((ref.mask & ~res.inside).sum()) / max(n_obj, 1)}
    de = delta_e_2000(res.image, ref.image, union)
    out.update(deltaE_mean=de.mean, deltaE_p95=de.p95)
    for name, m in (("band", band & union), ("interior", interior & union)):
        out[f"deltaE_mean_{name}"] = float(de.per_pixel[m].mean()) if m.any() else None
    out["deltaE_by_distance"], out["deltaE_part_by_distance"] = split_by_silhouette_distance(
        de.per_pixel, union, ref.mask)
    out["psnr"] = psnr(a / 255.0, b / 255.0, union)
    if res.normal is not None:
        ne = angular_error_deg(res.normal, ref.normal, both)
        pe = relative_point_error(res.point, ref.point, scene_size, both)
        out.update(normal_err_mean=ne.mean, normal_err_p95=ne.p95,
                   point_err_mean=pe.mean, point_err_p95=pe.p95)
        for name, m in (("band", band & both), ("interior", interior & both)):
            out[f"normal_err_mean_{name}"] = float(ne.per_pixel[m].mean()) if m.any() else None
            out[f"point_err_mean_{name}"] = float(pe.per_pixel[m].mean()) if m.any() else None
    else:
        out.update(normal_err_mean=None, normal_err_p95=None, point_err_mean=None,
                   point_err_p95=None)
    if not union.any():
        out = {k: None for k in out} | {key: dict.fromkeys(out[key]) for key in (
            "deltaE_by_distance", "deltaE_part_by_distance")}
    if not both.any():
        out.update(normal_err_mean=None, normal_err_p95=None, point_err_mean=None,
                   point_err_p95=None)
    count, frac = coverage_mismatch(mine, ref.mask)
    out.update(coverage_mismatch=count, coverage_mismatch_frac=frac,
               coverage_outward=int((mine & ~ref.mask).sum()),
               coverage_inward=int((~mine & ref.mask & res.inside).sum()), object_pixels=n_obj,
               clamped_pixels=res.clamped,
               clamped_pct=100.0 * res.clamped / max(int(mine.sum()), 1))
    if per_pixel:
        out.update(deltaE_map=de.per_pixel, error_mask=union)
    return out


@dataclass
class RelightFrame:
    """One relit view measured against its ray-traced reference.

    Attributes
    ----------
    result : vizlf.relighting.RelightResult of the method; ``timings`` as
        :func:`vizlf.relighting.relight` gives them, ``total`` the median
        over the timed renders and ``cpu`` their median process CPU time
        (seconds, all threads).
    reference : the Embree reference (:func:`relight_reference`).
    errors : :func:`compare_to_reference` of the two.
    """

    result: object
    reference: object
    errors: dict

    def summary(self) -> dict:
        """JSON-able numbers of the frame: ``ms_<stage>`` of the render,
        ``ms_reference``, ``cpu_ms_total``/``cpu_ms_reference`` and the
        defined errors."""
        t, rt = self.result.timings, self.reference.timings
        out = {f"ms_{k}": 1e3 * v for k, v in t.items() if k != "cpu"}
        out["ms_reference"] = 1e3 * rt["total"]
        out["cpu_ms_total"] = 1e3 * t.get("cpu", 0.0)
        out["cpu_ms_reference"] = 1e3 * rt.get("cpu", 0.0)
        return out | {k: v for k, v in self.errors.items()
                      if v is not None and not isinstance(v, np.ndarray)}


def timed(render, repeats: int):
    """``render()`` ``repeats`` times; the last result, with ``total`` the
    median wall time and ``cpu`` the median process CPU time (seconds)."""
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise VizlfError(f"repeats: expected a positive integer, got {repeats!r}")
    walls, cpus = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        res = render()
        cpus.append(time.process_time() - c0)
        walls.append(res.timings["total"])
    res.timings["total"] = statistics.median(walls)
    res.timings["cpu"] = statistics.median(cpus)
    return res


def relight_reference(caster, camera, method: str, illum, lights, options=None, *,
                      repeats: int = 1):
    """The exact image ``method`` approximates for ``camera``: the lights of
    :func:`vizlf.relighting.reference_lights`, ray traced through Embree
    (:func:`vizlf.relighting.reference_render`), timed like
    :func:`relight_frame`'s render."""
    from vizlf.relighting import RelightOptions, reference_lights, reference_render

    full, highlights = reference_lights(method, illum, lights,
                                        RelightOptions() if options is None else options)
    return timed(lambda: reference_render(caster, camera, illum, full,
                                           highlights=highlights), repeats)


def relight_frame(lf, camera, method: str, lights, illum, *, caster, scene_size: float,
                  filter: str = "none", options=None, repeats: int = 1,
                  warm_up: bool = False, reference=None,
                  per_pixel: bool = False) -> RelightFrame:
    """Render a view by a relighting method and measure it.

    Parameters
    ----------
    lf : vizlf.lightfield.LightField
    camera : vizlf.geometry.camera.Camera of the view.
    method, lights, illum, filter, options : as for
        :func:`vizlf.relighting.relight` (``options`` default
        ``RelightOptions()``).
    caster : the scene's Embree caster (the reference).
    scene_size : the scene's diagonal (point errors are relative to it).
    repeats : timed renders (and reference renders); times are their medians.
    warm_up : render once untimed first (compiled kernels, field caches).
    reference : the view's reference when the caller already has it
        (:func:`relight_reference`, e.g. shared by several methods).
    per_pixel : keep the per-pixel ΔE map in ``errors``
        (:func:`compare_to_reference`).
    """
    from vizlf.relighting import RelightOptions, relight

    options = RelightOptions() if options is None else options

    def render():
        return relight(method, lf, camera, lights, illum, filter=filter, options=options)

    if warm_up:
        render()
    res = timed(render, repeats)
    ref = relight_reference(caster, camera, method, illum, lights, options,
                            repeats=repeats) if reference is None else reference
    return RelightFrame(res, ref, compare_to_reference(res, ref, scene_size,
                                                       per_pixel=per_pixel))
