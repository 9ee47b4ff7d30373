"""The per-scene machinery behind the viewer's render, side and stats views.

A :class:`Workbench` owns what is expensive to make once per scene (the
Embree caster, the cell grids, the off-screen culled renderer) and caches the
fields it builds (visibility fields per ``(n_max, supersampling)``, light
fields per method set), so that switching modes or options back and forth
never rebuilds.  :meth:`Workbench.render` turns an
:class:`~vizlf.appstate.AppState` into a :class:`RenderResult` (image, marked
cells, triangles sent, stats) by calling the visibility and relighting
modules; nothing here reimplements them.

Builds take a ``progress(done, total)`` callback; raising
:class:`BuildCancelled` from it cancels the build (the app's cancel button).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from vizlf.errors import VizlfError
from vizlf.shading import encode_srgb8
from vizlf.viz.channels import (channel_legend, heat_legend, heat_rgb, hole_color,
                                hole_legend, resampled_rgb)
from vizlf.viz.culling import CulledRenderer, side_camera_for


class BuildCancelled(Exception):
    """Raised from a progress callback to abandon a build."""


@dataclass
class RenderResult:
    """One frame of the render view.

    Attributes
    ----------
    image : (rows, cols, 3) uint8, the camera's size.
    marks : (n_cells,) bool marked cells, or None (full geometry, light
        field modes).
    triangles : per object, local ids of the triangles sent; None = all.
    stats : numbers for the stats panel (see :data:`STAT_KEYS`).
    message : why the image is empty (a field not built yet), or "".
    legend : the image's :class:`~vizlf.viz.channels.Legend` (None when it
        shows the scene's own colours).
    """

    image: np.ndarray
    marks: np.ndarray | None = None
    triangles: list | None = None
    stats: dict = field(default_factory=dict)
    message: str = ""
    legend: object = None


#: Stats keys in display order, with labels.
STAT_KEYS = (("mode", "mode"), ("triangles", "triangles sent"),
             ("triangles_total", "triangles in scene"),
             ("cells_marked", "cells marked"), ("cells_nonempty", "cells non-empty"),
             ("cells_pct", "% of non-empty cells"), ("holes_pct", "hole pixels %"),
             ("pixel_holes_pct", "pixels not drawn %"),
             ("missed_cells", "missed visible cells"),
             ("ms_lookup", "ms lookup + mark"), ("ms_list", "ms triangle list"),
             ("ms_render", "ms render"), ("ms_total", "ms total"),
             ("ms_brute", "ms brute force"), ("ms_trace", "ms visibility tracing"),
             ("time_pct", "% of brute force"), ("ms_reference", "ms ray-traced reference"),
             ("deltaE_mean", "ΔE mean"), ("deltaE_p95", "ΔE p95"),
             ("uncovered_pct", "% object pixels outside the 2PP"))


class Workbench:
    """The renderer of one scene's views, on the scene's session.

    Parameters
    ----------
    session : vizlf.session.Session (or a Scene, which gets its own): the
        caster, cells and stored fields, shared with the CLI's commands (a
        field ``vizlf build`` stored is read, not rebuilt).
    """

    def __init__(self, session):
        from vizlf.session import Session

        self.session = session if isinstance(session, Session) else Session(session)
        scene = self.scene = self.session.scene
        self.meshes = list(scene.meshes)
        self.colors = [np.clip(np.asarray(o.material.color, float), 0, 1)
                       for o in scene.objects]
        # The scene's background is linear RGB, like the light fields' (which
        # store it sRGB-encoded): every mode shows it encoded.
        self.background = encode_srgb8(np.clip(np.asarray(scene.background, float), 0, 1))
        #: Hole pixels of the ``holes`` mode: unlike every colour of the scene.
        self.hole_color = hole_color(self.colors, self.background)
        size = scene.camera_path.size
        self.renderer = CulledRenderer.of_scene(scene, self.cells, size)
        self._ring = None
        self._ring_key = None
        self._illum = None

    @property
    def caster(self):
        return self.session.caster

    @property
    def cells(self):
        return self.session.cells

    def close(self) -> None:
        self.renderer.close()

    @property
    def n_triangles(self) -> int:
        return self.renderer.n_triangles

    # -- fields ----------------------------------------------------------
    def visibility_fields(self, n_max: int):
        """The visibility fields held for ``n_max`` (a field held with a
        larger ``n_max`` is truncated, not rebuilt), or None."""
        sf = self.session.cached_visibility(n_max)
        return None if sf is None else sf.fields

    #: Rays per caster call of the visibility build: small enough that the
    #: progress callback (and so cancelling) comes often.
    batch_rays = 81 * 256

    def build_visibility(self, n_max: int, progress=None):
        """The visibility fields of every parameterization, from the store or
        built and stored (:meth:`vizlf.session.Session.visibility`).

        Safe to call from a worker thread; ``progress`` may raise
        :class:`BuildCancelled` (nothing is stored then).
        """
        return self.session.visibility(n_max, progress=progress,
                                       batch_rays=self.batch_rays).fields

    def lightfield(self, param_index: int = 0):
        """The scene's light field of a parameterization held in memory, or
        None."""
        return self.session.cached_lightfield(parameterization=param_index)

    def build_lightfield(self, param_index: int = 0, progress=None):
        """The scene's light field (the channels its methods need) of a
        parameterization, from the store or built and stored."""
        return self.session.lightfield(parameterization=param_index, progress=progress)[0]

    # -- rendering ---------------------------------------------------------
    def render(self, state) -> RenderResult:
        """The render view's image, marks and stats for the state's camera,
        mode and options."""
        cam, mode, opt = state.camera, state.mode, state.options
        base = {"mode": mode, "triangles_total": self.n_triangles,
                "cells_nonempty": self.cells.n_nonempty}
        if mode == "full":
            fr = self.renderer.frame(cam, None)
            return RenderResult(fr.image, None, None, {
                **base, "triangles": fr.triangles, "ms_list": fr.ms_list,
                "ms_render": fr.ms_render, "ms_total": fr.ms_list + fr.ms_render})
        if mode in ("culled", "trace", "holes"):
            return self._render_culled(cam, mode, opt, base)
        if mode == "lightfield":
            return self._render_lightfield(state, base)
        return self._render_relit(state, base)

    def _marks(self, cam, mode, opt):
        from vizlf.visibility import MarkRing, mark_field, trace_marks

        t0 = time.perf_counter()
        if mode == "trace":
            fm = trace_marks(self.caster, self.cells, cam, ratio=opt.ratio)
        else:
            fields = self.visibility_fields(opt.n_max)
            if fields is None:
                return None, 0.0
            fm = mark_field(fields, cam, self.cells.n_cells, ratio=opt.ratio,
                            filter=opt.filter)
        marks = fm.marks
        if mode != "trace" and opt.temporal > 1:
            key = (opt.temporal, opt.filter, opt.ratio, opt.n_max)
            if key != self._ring_key:
                self._ring, self._ring_key = MarkRing(self.cells.n_cells, opt.temporal), key
            marks = self._ring.push(marks)
        return marks, 1e3 * (time.perf_counter() - t0)

    def _render_culled(self, cam, mode, opt, base) -> RenderResult:
        from vizlf.evaluation.frames import visibility_errors
        from vizlf.visibility import item_buffer, trace_marks

        marks, ms_lookup = self._marks(cam, mode, opt)
        if marks is None:
            return self._empty(cam, base, f"visibility field (n_max={opt.n_max}) not "
                                          f"built yet")
        fr = self.renderer.frame(cam, marks)
        image = fr.image
        err = visibility_errors(self.cells, item_buffer(self.caster, self.cells, cam), marks)
        holes = err["holes"]
        brute = self.renderer.frame(cam, None)
        if mode == "holes":
            # As the thesis's future work asks: missed pixels in red over the
            # full (exact) render.
            image = brute.image.copy()
            image[holes] = self.hole_color
        t0 = time.perf_counter()
        tm = trace_marks(self.caster, self.cells, cam, ratio=opt.ratio)
        ms_trace_marks = 1e3 * (time.perf_counter() - t0)
        tr = self.renderer.frame(cam, tm.marks)
        ms_total = ms_lookup + fr.ms_list + fr.ms_render
        ms_brute = brute.ms_list + brute.ms_render
        triangles = self.cells.triangles_of_cells(np.flatnonzero(marks))
        return RenderResult(image, marks, triangles, {
            **base, "triangles": fr.triangles, "cells_marked": err["cells"],
            "cells_pct": err["cells_pct"], "holes_pct": err["holes_pct"],
            "pixel_holes_pct": err["pixel_holes_pct"],
            "missed_cells": err["missed_cells"],
            "ms_lookup": ms_lookup, "ms_list": fr.ms_list, "ms_render": fr.ms_render,
            "ms_total": ms_total, "ms_brute": ms_brute,
            "ms_trace": ms_trace_marks + tr.ms_list + tr.ms_render,
            "time_pct": 100.0 * ms_total / max(ms_brute, 1e-9)},
            legend=hole_legend(self.hole_color) if mode == "holes" else None)

    def _empty(self, cam, base, message) -> RenderResult:
        image = np.broadcast_to(self.background, (cam.height, cam.width, 3)).copy()
        return RenderResult(image, None, None, dict(base), message)

    def _render_lightfield(self, state, base) -> RenderResult:
        from vizlf.lightfield import channel_values, scatter, view_of
        from vizlf.lightfield.plan import scene_recon

        cam, opt = state.camera, state.options
        lf = self.lightfield(state.param_index)
        if lf is None:
            return self._empty(cam, base, "light field not built yet")
        t0 = time.perf_counter()
        try:
            # The values `vizlf render --channel` shows (depth: from the
            # camera to the estimated surface point), from the scene's
            # reconstruction as the relit view's, in the viewer's colours.
            recon = scene_recon(self.scene, lf)
            view = view_of(lf.twoplane, cam, recon)
            values, valid = channel_values(lf, view, opt.channel, opt.filter, recon)
        except VizlfError as exc:  # a channel this field was not built with
            return self._empty(cam, base, str(exc))
        rgb = resampled_rgb(opt.channel, values, valid)
        image = scatter(view, rgb, self.background).astype(np.uint8)
        ms = 1e3 * (time.perf_counter() - t0)
        legend = channel_legend(opt.channel, values[:, 0], valid,
                                depth="distance from the camera")
        return RenderResult(image, None, None, {**base, "ms_lookup": ms, "ms_total": ms},
                            legend=legend)

    def _render_relit(self, state, base) -> RenderResult:
        """``relit``: a relighting method of Table 4.1 with the selected new
        lights; ``deltae``: its CIEDE2000 map against the Embree-traced
        reference of the same view (same lights, materials, equations)."""
        from vizlf.evaluation.frames import relight_frame
        from vizlf.lightfield.plan import (depth_threshold_of, scene_focal_depth,
                                           scene_normal_fit, scene_reconstruction, scene_size,
                                           scene_st_kernel)
        from vizlf.relighting import Illumination, RelightOptions
        cam, opt = state.camera, state.options
        lf = self.lightfield(state.param_index)
        if lf is None:
            return self._empty(cam, base, "light field not built yet")
        if self._illum is None:
            self._illum = Illumination.from_scene(self.scene)
        lights = [self.scene.lights[i] for i in opt.lights
                  if self.scene.lights[i].role == "new"]
        recon = scene_reconstruction(self.scene)
        variants = RelightOptions(depth_threshold=depth_threshold_of(self.scene,
                                                                     opt.depth_threshold),
                                  after_lighting=opt.after_lighting,
                                  highlights_only=opt.highlights_only,
                                  reconstruction=recon,
                                  focal_depth=scene_focal_depth(self.scene, lf, recon),
                                  normal_fit=scene_normal_fit(self.scene),
                                  st_kernel=scene_st_kernel(self.scene))
        try:
            # The numbers the CLI and the benchmarks report, over the whole
            # image; the ΔE map is the one they are computed from.
            fr = relight_frame(lf, cam, opt.method, lights, self._illum, caster=self.caster,
                               scene_size=scene_size(self.scene), filter=opt.filter,
                               options=variants, per_pixel=state.mode == "deltae")
        except VizlfError as exc:  # a method the scene's light field was not built for
            return self._empty(cam, base, str(exc))
        rr, ref, err = fr.result, fr.reference, fr.errors
        legend = None
        if state.mode == "deltae":
            hi = max(10.0, err["deltaE_p95"] or 0.0)
            image = heat_rgb(err["deltaE_map"], err["error_mask"], hi=hi)
            legend = heat_legend(hi)
        else:
            image = encode_srgb8(np.clip(rr.image, 0.0, 1.0))
        ms = 1e3 * rr.timings.get("total", 0.0)
        return RenderResult(image, None, None, {
            **base, "ms_total": ms, "ms_render": ms,
            "ms_reference": 1e3 * ref.timings.get("total", 0.0),
            "deltaE_mean": err["deltaE_mean"], "deltaE_p95": err["deltaE_p95"],
            "uncovered_pct": err["uncovered_pct"]}, legend=legend)

    def side_camera(self, main_camera):
        """The default side camera for ``main_camera`` (culling's choice)."""
        b = self.scene.bounds
        return side_camera_for(main_camera, b[0], b[1], main_camera.size)

