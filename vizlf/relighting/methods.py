"""Relighting of extended light fields (thesis ch. 4, Table 4.1).

Every method renders one camera view from a :class:`~vizlf.lightfield.LightField`
in four stages, each timed:

1. **resample** — the camera's rays inside the projected overlap of the two
   rectangles, their continuous ``(u, v, s, t)`` and the filter's neighbours
   (``none``, ``uv``, ``st``, ``uvst``: 1, 4, 4 or 16 samples).
2. **intersection** (§4.2.5) — each neighbour's stored hit is re-measured
   along the *query* ray from its uv-plane point (its distance to the uv plane
   divided by ``q . n_uv``), and those distances are interpolated with the
   filter's weights over the accepted neighbours; the point is the query
   ray's uv point plus that distance along the ray.  Empty neighbours are
   never accepted (their weight is dropped and the others renormalized).
   With ``depth_threshold`` set, neighbours whose distance differs from the
   *reference* neighbour's (the non-empty neighbour of largest weight) by
   more than the threshold are rejected too (the silhouette heuristic the
   thesis suggested).  A pixel is object where the interpolated coverage
   (alpha) is at least 1/2; elsewhere it shows the background.
3. **normal** (§4.2.7) — A1.x: the stored normals of the accepted neighbours
   averaged with the same weights; A2.x: approximated from four neighbouring
   intersection points (the 2×2 st neighbours of each uv neighbour, each the
   sample's own stored hit), ``N = normalize((P11 - P00) x (P01 - P10))``
   with ``Pab`` at ``(s_a, t_b)``; a rejected or empty neighbour's point is
   replaced by the query's own estimated point.  With a bilinear uv filter
   the four uv neighbours' normals are averaged with the uv weights.
   Normals always face the viewer.  Fallback when the average or the cross
   product vanishes (coincident or collinear points, ``|N|`` below 1e-9 of the
   product of the diagonals' lengths): the normal of the reference
   neighbour (A1.x), then ``-q`` (the surface faces the viewer).
4. **shading** — eq. 4.1 / 4.2 with :func:`vizlf.shading.shade`, the very
   function the ray-traced reference uses:

   * A0: the resampled radiance, no shading.
   * A1.1 / A2.1: stored radiance plus the new lights on a fixed neutral
     grey (eq. 4.2, no global ambient).
   * A1.2 / A2.2: stored ``kd`` with the object's ``ka, ks, e`` (looked up
     by the stored object id), all lights new, eq. 4.1 with global ambient.
   * A1.3 / A2.3: stored radiance minus the capture lights' contribution
     (object material, estimated point and normal), plus the new lights.

Options (:class:`RelightOptions`): ``depth_threshold`` (world units),
``after_lighting`` (shade every accepted neighbour at its own distance
along the query ray and with its own normal/kd/radiance, then interpolate
the colours; for A2.x each neighbour's normal is approximated from its own
st neighbours by ``normal_fit``, :func:`sample_normals_approx`; the
near-light policy applies to every neighbour's point), ``highlights_only``
(no diffuse term).
"""

from __future__ import annotations

import time
from collections import namedtuple
from dataclasses import dataclass, field

import numba
import numpy as np

from vizlf.errors import VizlfError
from vizlf.lightfield import (CHUNK, NEUTRAL, LightField, View, blend, render_samples, resample,
                              scatter, view_of)
from vizlf.geometry.kernels import borrow, pack_twoplane
from vizlf.lightfield.resampling import (MAX_TAPS, _camera_planes, _pixel_ray,
                                        _ray_neighbours_inlined, covered_pixel, reconstruction)
from vizlf.lightfield.silhouette import coverage_for
from vizlf.lightfield.surface import (PIXEL_FITS, _orient, _pixel_approx_normal,
                                      _pixel_intersect, _pixel_stored_normal,
                                      approximated_normals,
                                      check_depth_threshold, error_bound_at, error_bound_scales,
                                      intersect, point_error_bound,
                                      sample_normals_approx, stored_normals)
from vizlf.shading import Light, Material, ShadingTerms, shade, shade_point
from vizlf.vocabulary import (METHODS, NORMAL_FITS, RECONSTRUCTIONS, ST_KERNELS, check_choice,
                              filter_axes)


_ADDITIVE = ("A1.1", "A2.1")          # keep radiance, add lights (eq. 4.2)


_SPECIFIED = ("A1.2", "A2.2")         # stored kd, all lights new (eq. 4.1)


_REMOVING = ("A1.3", "A2.3")          # subtract capture lights, add new ones


_STORED_NORMAL = ("A1.1", "A1.2", "A1.3")


@dataclass(frozen=True)
class RelightOptions:
    """Variants the thesis proposed but did not build.

    depth_threshold : float or None
        Reject neighbours whose distance along the query ray differs from the
        reference neighbour's by more than this (world units).
    after_lighting : bool
        Interpolate colours after shading each neighbour instead of
        interpolating geometry before shading.
    highlights_only : bool
        Drop the diffuse term of the new lights (add highlights only).
    reconstruction : ``thesis`` | ``focal`` | ``depth``
        Which samples each ray reads (:mod:`vizlf.lightfield.resampling`).
    focal_depth : float or None
        ``focal``/``depth``: the focal plane's distance from uv toward st
        (default Chai et al. 2000's optimal depth of the stored depths).
    normal_fit : ``diagonal`` | ``plane`` | ``quadratic`` | ``cloud``
        A2.x: the thesis's diagonal cross product, a least-squares plane
        through the 3x3 st neighbourhood, the quadratic's derivative at the
        point, or per-sample normals fitted once per field to the
        multi-view point cloud (:mod:`vizlf.lightfield.pointcloud`) and
        blended like stored normals.
    st_kernel : ``bilinear`` | ``cubic``
        ``depth``: each uv neighbour's st taps, bilinear or Keys's cubic
        convolution (:mod:`vizlf.lightfield.resampling`); the other
        reconstructions' are bilinear either way.
    """

    depth_threshold: float | None = None
    after_lighting: bool = False
    highlights_only: bool = False
    reconstruction: str = "thesis"
    focal_depth: float | None = None
    normal_fit: str = "diagonal"
    st_kernel: str = "bilinear"

    def __post_init__(self):
        object.__setattr__(self, "depth_threshold",
                           check_depth_threshold(self.depth_threshold))
        check_choice("reconstruction", self.reconstruction, RECONSTRUCTIONS)
        check_choice("normal_fit", self.normal_fit, NORMAL_FITS)
        check_choice("st_kernel", self.st_kernel, ST_KERNELS)

    def label(self) -> str:
        parts = []
        if self.reconstruction != "thesis":
            parts.append(self.reconstruction)
        if self.normal_fit != "diagonal":
            parts.append(self.normal_fit)
        if self.st_kernel != "bilinear":
            parts.append(self.st_kernel)
        if self.depth_threshold is not None:
            parts.append(f"thr={self.depth_threshold:g}")
        if self.after_lighting:
            parts.append("after")
        if self.highlights_only:
            parts.append("highlights")
        return "+".join(parts) or "-"


@dataclass(frozen=True, eq=False)
class Illumination:
    """What the scene says about surfaces and lights beyond the field.

    materials : per-object materials (index = stored object id).
    ambient : global ambient ``I_a`` (linear RGB).
    capture_lights : the lights the radiance was captured with.
    background : linear RGB.
    neutral : the fixed grey of A1.1 / A2.1.
    """

    materials: tuple[Material, ...]
    ambient: np.ndarray
    capture_lights: tuple[Light, ...]
    background: np.ndarray
    neutral: Material = NEUTRAL

    @classmethod
    def from_scene(cls, scene, neutral: Material | None = None) -> "Illumination":
        from vizlf.lightfield import plan_from_scene
        if neutral is None:
            try:
                neutral = plan_from_scene(scene).neutral
            except VizlfError:
                neutral = NEUTRAL
        return cls(tuple(o.material for o in scene.objects),
                   np.asarray(scene.ambient, float).reshape(3),
                   tuple(lt for lt in scene.lights if lt.role == "capture"),
                   np.asarray(scene.background, float).reshape(3), neutral)


@dataclass(eq=False)
class RelightResult:
    """One rendered view.

    Attributes
    ----------
    image : (rows, cols, 3) float64 linear RGB (not clipped).
    mask : (rows, cols) bool, object pixels (None for A0 without a coverage,
        depth or object channel); with the depth reconstruction some may lie
        outside ``inside`` (:mod:`vizlf.lightfield.resampling`).
    point, normal : (rows, cols, 3) float64 estimated intersection and unit
        normal (zeros off the object; None when not computed).
    inside : (rows, cols) bool, the projected overlap.
    timings : seconds per stage: ``rays``, ``resample``, ``intersection``,
        ``normal``, ``shading``, ``total``.
    clamped : object pixels whose shaded value was negative in some channel
        and was clamped to 0.
    """

    image: np.ndarray
    mask: np.ndarray | None
    _point: object
    _normal: object
    inside: np.ndarray
    timings: dict = field(default_factory=dict)
    clamped: int = 0

    # Point and normal images are scattered on first use (metrics, channel
    # images): a render that only shows colour does not pay for them.
    @property
    def point(self) -> np.ndarray | None:
        if callable(self._point):
            self._point = self._point()
        return self._point

    @property
    def normal(self) -> np.ndarray | None:
        if callable(self._normal):
            self._normal = self._normal()
        return self._normal


@numba.njit(cache=True, inline="always")
def _relight_ray(rc, c, q, o, nu, nv, ns, nt, uv_bil, st_bil, reach, f, thr, c_uv, n_uv,
                 normal_mode, want_kd, want_rad, rad_accepted, want_obj, idx, w, wacc, stc, out):
    """Stages 1-3 of one ray (the staged path's per-ray functions): fills
    ``out`` with point (0-2), normal (3-5), kd (6-8), radiance (9-11) and
    object id (12); returns whether the ray sees the object.  ``f``: the
    field's arrays (_FieldArrays); normal_mode 1 stored, 2 + the fit;
    ``reach``: :func:`~vizlf.lightfield.resampling.ray_neighbours`' (the
    depth search's rays with no surface within its reach are background)."""
    M = _ray_neighbours_inlined(rc, c, o, q, nu, nv, ns, nt, uv_bil, st_bil, idx, w, stc,
                                reach)
    if M == 0:
        return False
    qx = q[0]
    qy = q[1]
    qz = q[2]
    qn = qx * n_uv[0] + qy * n_uv[1] + qz * n_uv[2]
    ref, delta, occ = _pixel_intersect(qn, idx, w, M, f.z, f.empty, f.alpha, thr, wacc)
    if not (occ >= 0.5 and ref >= 0):
        return False
    t = ((c_uv[0] - o[0]) * n_uv[0] + (c_uv[1] - o[1]) * n_uv[1]
         + (c_uv[2] - o[2]) * n_uv[2]) / qn + delta
    px = o[0] + t * qx
    py = o[1] + t * qy
    pz = o[2] + t * qz
    out[0] = px
    out[1] = py
    out[2] = pz
    if normal_mode == 1:
        out[3], out[4], out[5] = _pixel_stored_normal(idx, wacc, M, ref, f.normals, qx, qy, qz)
    else:
        out[3], out[4], out[5] = _pixel_approx_normal(c, stc, normal_mode - 2, nu, nv, ns, nt,
                                                      uv_bil, f.points, f.empty, f.z, qn, delta,
                                                      thr, px, py, pz, qx, qy, qz)
    if want_kd:
        for k in range(3):
            acc = 0.0
            for j in range(M):
                if wacc[j] != 0.0:
                    acc += wacc[j] * f.kd[idx[j], k]
            out[6 + k] = acc
    if want_rad:
        for k in range(3):
            acc = 0.0
            for j in range(M):
                wj = wacc[j] if rad_accepted else w[j]
                if wj != 0.0:
                    acc += wj * f.rad[idx[j], k]
            out[9 + k] = acc
    out[12] = f.objects[ref] if want_obj else 0
    return True


@numba.njit(cache=True, inline="always")
def _shade_ray(sh, new, capture, g, qx, qy, qz):
    """Stage 4 of one ray from its stages 1-3 (``g``, :func:`_relight_ray`):
    the colour :func:`_shade_pixels` gives, with the near-light bound of
    :func:`~vizlf.lightfield.surface.point_error_bound`."""
    px = g[0]
    py = g[1]
    pz = g[2]
    c_uv = sh.c_uv
    n_uv = sh.n_uv
    z = abs((px - c_uv[0]) * n_uv[0] + (py - c_uv[1]) * n_uv[1] + (pz - c_uv[2]) * n_uv[2])
    bound = error_bound_at(z, sh.step, sh.slab)
    m = int(g[12]) if sh.combine != _ADD else 0
    t = sh.mtab
    if sh.combine == _SPEC:
        kd0, kd1, kd2 = g[6], g[7], g[8]
    else:
        kd0, kd1, kd2 = t[m, 3], t[m, 4], t[m, 5]
    r, gg, b = shade_point(px, py, pz, g[3], g[4], g[5], -qx, -qy, -qz, t[m, 0], t[m, 1],
                           t[m, 2], kd0, kd1, kd2, t[m, 6], t[m, 7], new, sh.gamb,
                           sh.new_terms, bound)
    if sh.combine == _SPEC:
        return r, gg, b
    if sh.combine == _ADD:
        return g[9] + r, g[10] + gg, g[11] + b
    cr, cg, cb = shade_point(px, py, pz, g[3], g[4], g[5], -qx, -qy, -qz, t[m, 0], t[m, 1],
                             t[m, 2], kd0, kd1, kd2, t[m, 6], t[m, 7], capture, sh.gamb,
                             sh.capture_terms, bound)
    return g[9] - cr + r, g[10] - cg + gg, g[11] - cb + b


@numba.njit(parallel=True, cache=True)
def _relight_image_kernel(cam, rays, rc, nu, nv, ns, nt, uv_bil, st_bil, f, thr, normal_mode,
                          want_kd, want_rad, rad_accepted, want_obj, sh, new, capture, bg, image,
                          mask, inside, points, normals, clamped):
    # A relit image in one pass per pixel: ray (generated from the camera,
    # or read from a View), stages 1-3, shading of every light, the clamp
    # of negative colours, the image; nothing per ray is stored but what
    # the result holds.  A block is an image row (camera) or CHUNK rays.
    W, H, cpos, fwd, right, up, hx, hy, planes = cam
    m = rays.coords.shape[0]
    n_blocks = H if rays.from_camera else (m + CHUNK - 1) // CHUNK
    # Every array the per-ray calls take is borrowed (no atomic reference
    # counting per call); the scratch is made here, outside the blocks, so
    # that its owner outlives the borrowed rows, and each row is a cache
    # line longer than what it holds, so that two threads' blocks never
    # write to one line.
    reach = rc.mode == 2
    s_idx = np.empty((n_blocks, MAX_TAPS + 8), np.int64)
    s_w = np.empty((n_blocks, 2 * MAX_TAPS + 8))
    s_stc = np.empty((n_blocks, 8, 2))
    s_ray = np.empty((n_blocks, 28))
    for bl in numba.prange(n_blocks):
        rcb, fb, o = borrow((rc, f, cpos if rays.from_camera else rays.origin))
        idx = borrow(s_idx[bl])[:MAX_TAPS]
        ws = borrow(s_w[bl])
        w = ws[:MAX_TAPS]
        wacc = ws[MAX_TAPS:2 * MAX_TAPS]
        stc = borrow(s_stc[bl])[:4]
        ray = borrow(s_ray[bl])
        q = ray[:3]
        c = ray[3:7]
        g = ray[7:20]
        n_clamped = 0
        for k in range(W if rays.from_camera else min(CHUNK, m - bl * CHUNK)):
            if rays.from_camera:
                p = bl * W + k
                ok, inside[p], c[0], c[1], c[2], c[3], q[0], q[1], q[2] = _pixel_ray(
                    bl, k, W, H, cpos, fwd, right, up, hx, hy, planes, rcb.st_reach)
            else:
                r = bl * CHUNK + k
                p = rays.pix[r]
                for e in range(4):
                    c[e] = rays.coords[r, e]
                for e in range(3):
                    q[e] = rays.dirs[r, e]
                ok = True
            if ok:
                ok = _relight_ray(rcb, c, q, o, nu, nv, ns, nt, uv_bil, st_bil, reach, fb, thr,
                                  sh.c_uv, sh.n_uv, normal_mode, want_kd, want_rad, rad_accepted,
                                  want_obj, idx, w, wacc, stc, g)
            mask[p] = ok
            if not ok:
                for e in range(3):
                    image[p, e] = bg[e]
                continue
            cr, cg, cb = _shade_ray(sh, new, capture, g, q[0], q[1], q[2])
            # Negative results (A1.3/A2.3: more capture light removed than
            # the radiance holds, e.g. a highlight clipped by 8-bit storage)
            # are clamped to 0, and counted: the metrics report them.
            if cr < 0.0 or cg < 0.0 or cb < 0.0:
                n_clamped += 1
                cr = max(cr, 0.0)
                cg = max(cg, 0.0)
                cb = max(cb, 0.0)
            image[p, 0] = cr
            image[p, 1] = cg
            image[p, 2] = cb
            for e in range(3):
                points[p, e] = g[e]
                normals[p, e] = g[3 + e]
        clamped[bl] = n_clamped


def _check_method(method: str) -> None:
    check_choice("method", method, METHODS)


def _view(lf, camera_or_view, recon):
    if isinstance(camera_or_view, View):
        return camera_or_view
    return view_of(lf.twoplane, camera_or_view, recon)


def relight(method: str, lf: LightField, camera, lights=(), illum: Illumination | None = None,
            *, filter: str = "none", options: RelightOptions = RelightOptions(),
            staged: bool = False) -> RelightResult:
    """Render one view with a method of Table 4.1 (dispatch by name).

    Parameters
    ----------
    method : ``A0``, ``A1.1``, ``A1.2``, ``A1.3``, ``A2.1``, ``A2.2``, ``A2.3``.
    lf : LightField with the method's channels.
    camera : Camera (or a precomputed :class:`~vizlf.lightfield.View`).
    lights : the new lights.
    illum : materials, ambient and capture lights (all but A0 and A1.1/A2.1
        need it; those two only read its ``neutral``).
    filter : resampling filter.
    options : RelightOptions.
    staged : run stages 1-3 one after the other over all rays (timed
        separately: ``resample``, ``intersection``, ``normal``) instead of
        fused per ray (timed together as ``geometry``).  Same result; the
        staged path is the profile, the fused one the fast path.
        Interpolating after lighting always runs staged.
    """
    _check_method(method)
    filter_axes(filter)
    t0 = time.perf_counter()
    recon = reconstruction(lf, options.reconstruction, options.focal_depth, options.st_kernel)
    if method == "A0" and not isinstance(camera, View):
        return _a0_image(lf, camera, filter, t0, recon)
    bg = lf.background
    if method == "A0":  # on a View (from a camera: _a0_image above)
        lf.require("radiance", method=method)
        view = camera
        t1 = time.perf_counter()
        rgba = _covered_colour(resample(_rgba_for(lf, recon), view.coords, lf.shape, filter,
                                        recon, view.origin[0] if len(view.sel) else None,
                                        view.direction), lf)
        timings = {"rays": 0.0, "resample": time.perf_counter() - t1}
        mask = (scatter(view, rgba[:, 3] >= 0.5, False)
                if {"depth", "object", "coverage"} & set(lf.channels) else None)
        image = scatter(view, rgba[:, :3], bg)
        timings["total"] = time.perf_counter() - t0
        return RelightResult(image, mask, None, None, view.inside.reshape(view.shape),
                             timings)

    need = {"A1.1": ("radiance", "depth", "normal"), "A1.2": ("kd", "depth", "normal", "object"),
            "A1.3": ("radiance", "depth", "normal", "object"), "A2.1": ("radiance", "depth"),
            "A2.2": ("kd", "depth", "object"), "A2.3": ("radiance", "depth", "object")}
    lf.require(*need[method], method=method)
    if illum is None:
        if method not in _ADDITIVE:
            raise VizlfError(f"{method}: needs the scene's materials and lights "
                             f"(an Illumination)")
        illum = Illumination((), np.zeros(3), (), bg)
    if method not in _ADDITIVE and int(lf.objects().max(initial=-1)) >= len(illum.materials):
        raise VizlfError(f"{method}: the light field's object ids exceed the "
                         f"{len(illum.materials)} materials given")

    lights = list(lights)
    if not (staged or options.after_lighting):
        return _fused(method, lf, camera, lights, illum, filter, options, recon, t0)
    view = _view(lf, camera, recon)
    timings = {"rays": view.seconds if not isinstance(camera, View) else 0.0}
    rows, cols = view.shape
    inside = view.inside.reshape(rows, cols)
    sel, P, N, kd, rad, objid, extra = _staged(method, lf, view, filter, options, recon,
                                               timings)
    q = view.direction[sel]

    t1 = time.perf_counter()
    if options.after_lighting:
        col = _shade_after(method, lf, illum, lights, options, *extra, q)
    else:
        col = _shade_pixels(method, illum, lights, options, P, N, q, kd, rad, objid,
                            point_error_bound(lf, P))
    # Negative results (A1.3/A2.3: more capture light removed than the
    # radiance holds, e.g. a highlight clipped by 8-bit storage) are clamped
    # to 0, and counted: the metrics report them.
    negative = (col < 0.0).any(axis=1)
    clamped = int(negative.sum())
    if clamped:
        col = np.maximum(col, 0.0)
    timings["shading"] = time.perf_counter() - t1

    n = rows * cols
    pix = view.sel[sel]
    image = np.empty((n, 3))
    image[:] = bg
    image[pix] = col
    mask = np.zeros(n, bool)
    mask[pix] = True
    res = RelightResult(image.reshape(rows, cols, 3), mask.reshape(rows, cols),
                        _lazy_image(pix, P, (rows, cols)), _lazy_image(pix, N, (rows, cols)),
                        inside, timings, clamped)
    timings["total"] = time.perf_counter() - t0
    return res


def _a0_image(lf, camera, filter, t0, recon):
    """A0 from a camera: one compiled pass per pixel writes the image and
    its mask (:func:`~vizlf.lightfield.render_samples`; no ray arrays)."""
    lf.require("radiance", method="A0")
    with_mask = bool({"depth", "object", "coverage"} & set(lf.channels))
    values = _rgba_for(lf, recon) if with_mask else lf.colour_linear("radiance")
    img, mask, inside = render_samples(lf.twoplane, camera, values, filter, lf.background,
                                       recon)
    elapsed = time.perf_counter() - t0
    return RelightResult(img, mask, None, None, inside,
                         {"rays": 0.0, "resample": elapsed, "total": elapsed})


def _lazy_image(pix, values, shape):
    def make():
        img = np.zeros((shape[0] * shape[1], 3))
        img[pix] = values
        return img.reshape(shape + (3,))
    return make


_DUMMY3 = {np.float32: np.zeros((1, 3), np.float32), np.float64: np.zeros((1, 3))}

#: The field arrays the fused kernel reads (one-row dummies for the channels
#: a method does not use, so that one compiled kernel serves all methods).
_FieldArrays = namedtuple("_FieldArrays", "z empty alpha normals points kd rad objects")


def _rgba_for(lf, recon):
    """A0's radiance and coverage rows, with the coverage the reconstruction
    interpolates (:func:`~vizlf.lightfield.silhouette.coverage_for`).

    For ``depth`` two more columns: the radiance of the samples on a
    surface alone and their weight (1, 0 for an empty sample), so that an
    object pixel takes the colour of its covered neighbours
    (:func:`_covered_colour`), not one mixed with the background that the
    empty ones hold."""
    if recon.mode != RECONSTRUCTIONS.index("depth"):
        return lf.radiance_alpha()

    def make():
        out = np.empty((len(lf.empty()), 5), np.float32)
        out[:, :4] = lf.radiance_alpha()
        out[:, 3] = coverage_for(lf, recon)
        out[:, 4] = ~lf.empty()
        out[:, :3] *= out[:, 4:]
        return out
    return lf._cached("radiance_silhouette_alpha", make)


@numba.njit(parallel=True, cache=True)
def _covered_colour_kernel(rgba, bg, out):
    for p in numba.prange(rgba.shape[0]):
        out[p, 0], out[p, 1], out[p, 2], _obj = covered_pixel(
            rgba[p, 0], rgba[p, 1], rgba[p, 2], rgba[p, 3], rgba[p, 4], 5, bg)
        out[p, 3] = rgba[p, 3]


def _covered_colour(rgba: np.ndarray, lf) -> np.ndarray:
    """(n, 4) radiance and coverage of :func:`_rgba_for`'s rows resampled
    along a View's rays, drawn as the camera pass draws them
    (:func:`~vizlf.lightfield.resampling.covered_pixel`): with its two extra
    columns, an object pixel's radiance is the weighted mean over its
    covered neighbours; every other pixel is background, as a relit view
    draws it outside its mask (the other reconstructions draw the mean over
    all neighbours everywhere, which leaves a halo of object colour around
    the silhouette)."""
    if rgba.shape[-1] == 4:
        return rgba
    out = np.empty((len(rgba), 4))
    _covered_colour_kernel(rgba, np.asarray(lf.background, np.float64).reshape(3), out)
    return out


def _sample_normals(method, lf, options):
    """The per-sample normals the method blends per pixel: stored (A1.x),
    fitted once per field (A2.x with ``normal_fit = "cloud"``), else None
    (A2.x fits each pixel's from its neighbours' points)."""
    if method in _STORED_NORMAL:
        return lf.normals()
    if options.normal_fit not in PIXEL_FITS:
        return sample_normals_approx(lf, options.depth_threshold, options.normal_fit)
    return None


#: How a relit pixel's colour is made (the fused kernel's ``combine``):
#: eq. 4.1 with the stored kd (A1.2/A2.2), radiance plus the new lights
#: (A1.1/A2.1), radiance minus the capture lights plus the new ones (A1.3/A2.3).
_SPEC, _ADD, _REMOVE = 0, 1, 2

#: The shading the fused kernel applies (:func:`_shade_ray`): material
#: table, global ambient, the terms of the new and the capture lights (the
#: packed lights are arguments of their own: numba's parallel loops take no
#: tuple of arrays inside a tuple), and the near-light bound's st step, uv centre and normal, slab distance.
_Shading = namedtuple("_Shading", "combine mtab gamb new_terms capture_terms step c_uv n_uv slab")

#: The rays of the fused kernel: generated from the camera, or a View's.
_Rays = namedtuple("_Rays", "from_camera coords dirs pix origin")


def _shading_for(method, lf, illum, lights, options):
    """What :func:`_shade_pixels` evaluates, packed for the fused kernel:
    the :class:`_Shading` and the new and capture lights."""
    from vizlf.shading import material_table, pack_lights

    tp = lf.twoplane
    step, slab = error_bound_scales(tp)
    zero = np.zeros(3)
    mats = [illum.neutral] if method in _ADDITIVE else list(illum.materials)
    if method in _SPECIFIED:
        combine, gamb = _SPEC, np.asarray(illum.ambient, dtype=np.float64).reshape(3)
        terms = _terms(mats, lights, illum.ambient, options)
    else:
        combine, gamb = (_ADD if method in _ADDITIVE else _REMOVE), zero
        terms = _terms(mats, lights, None, options)
    capture = illum.capture_lights if method in _REMOVING else ()
    cterms = _terms(mats, capture, None, RelightOptions())
    return (_Shading(combine, material_table(mats), gamb, terms.flags(), cterms.flags(),
                     step, np.asarray(tp.uv.centre, np.float64),
                     np.asarray(tp.uv.normal, np.float64), slab),
            pack_lights(lights, terms), pack_lights(capture, cterms))


def _fused(method, lf, camera, lights, illum, filter, options, recon, t0):
    """Stages 1-4 and the image in one compiled pass per pixel
    (:func:`_relight_image_kernel`), from a camera (its rays generated in the
    pass) or a :class:`~vizlf.lightfield.View`."""
    uv_bil, st_bil = filter_axes(filter)
    thr = options.depth_threshold
    sample_normals = _sample_normals(method, lf, options)
    normal_mode = 1 if sample_normals is not None else 2 + NORMAL_FITS.index(options.normal_fit)
    want_kd = method in _SPECIFIED
    want_rad = not want_kd
    want_obj = method not in _ADDITIVE
    tp = lf.twoplane
    if isinstance(camera, View):
        # The rays are the View's: the camera's planes are not read.
        H, W = camera.shape
        z3 = np.zeros(3)
        cam = (int(W), int(H), z3, z3, z3, z3, 0.0, 0.0, pack_twoplane(tp))
    else:
        cam = _camera_planes(tp, camera)
        W, H = cam[0], cam[1]
    n = W * H
    bg = np.asarray(lf.background, dtype=np.float64).reshape(3)
    image = np.empty((n, 3))
    mask = np.empty(n, np.bool_)
    if isinstance(camera, View):
        rays = _Rays(False, camera.coords, np.ascontiguousarray(camera.direction),
                     camera.sel.astype(np.int64),
                     np.ascontiguousarray(camera.origin[0] if len(camera.sel) else np.zeros(3),
                                          dtype=np.float64))
        inside = camera.inside.copy()
        image[:] = bg
        mask[:] = False
    else:
        rays = _Rays(True, np.empty((0, 4)), np.empty((0, 3)), np.empty(0, np.int64),
                     np.zeros(3))
        inside = np.empty(n, np.bool_)
    arrays = _FieldArrays(
        lf.plane_distance(), lf.empty(), coverage_for(lf, recon),
        sample_normals if normal_mode == 1 else _DUMMY3[np.float32],
        lf.hit_points() if normal_mode >= 2 else _DUMMY3[np.float64],
        lf.colour_linear("kd") if want_kd else _DUMMY3[np.float32],
        lf.colour_linear("radiance") if want_rad else _DUMMY3[np.float32],
        lf.objects() if want_obj else np.zeros(1, np.int16))
    sh, new, capture = _shading_for(method, lf, illum, lights, options)
    points = np.empty((n, 3))
    normals = np.empty((n, 3))
    n_blocks = H if rays.from_camera else -(-len(rays.coords) // CHUNK)
    clamped = np.zeros(max(n_blocks, 1), np.int64)
    t1 = time.perf_counter()
    # Object pixels are unevenly spread over the rows: blocks are handed out
    # a few at a time, not split in one contiguous range per thread.
    with numba.parallel_chunksize(4):
        _relight_image_kernel(
            cam, rays, recon, *lf.shape, uv_bil, st_bil, arrays, -1.0 if thr is None
            else float(thr), normal_mode, want_kd, want_rad, method in _REMOVING, want_obj,
            sh, new, capture, bg, image, mask, inside, points, normals, clamped)
    elapsed = time.perf_counter() - t1
    shape = (H, W)
    mask2 = mask.reshape(shape)
    timings = {"rays": 0.0, "geometry": elapsed, "total": time.perf_counter() - t0}
    return RelightResult(image.reshape(H, W, 3), mask2, _masked(points, mask2),
                         _masked(normals, mask2), inside.reshape(shape), timings,
                         int(clamped.sum()))


def _masked(values, mask):
    """Lazy (rows, cols, 3) image of ``values`` at ``mask``, zeros elsewhere
    (the fused kernel leaves the other rows unwritten)."""
    def make():
        return np.where(mask[..., None], values.reshape(mask.shape + (3,)), 0.0)
    return make


def _staged(method, lf, view, filter, options, recon, timings):
    """Stages 1-3 one at a time over all rays (timed separately)."""
    t1 = time.perf_counter()
    idx, w, stc = view.neighbours(lf.shape, filter, recon, with_st=True)
    timings["resample"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    thr = options.depth_threshold
    wacc, delta, occ, ref, point, qn, t_uv = intersect(lf, view, filter, thr, recon)
    sel = np.flatnonzero((occ >= 0.5) & (ref >= 0))
    q = view.direction[sel]
    P = point[sel]
    idx_o, wacc_o, ref_o = idx[sel], wacc[sel], ref[sel]
    timings["intersection"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    normals = _sample_normals(method, lf, options)
    if normals is not None:
        N = stored_normals(lf, idx_o, wacc_o, ref_o, q, normals)
    else:
        N = approximated_normals(lf, view.coords[sel], filter, qn[sel], delta[sel], P, q, thr,
                                 stc[sel], options.normal_fit)
    timings["normal"] = time.perf_counter() - t1
    kd = blend(lf.colour_linear("kd"), idx_o, wacc_o) if method in _SPECIFIED else None
    # A1.3/A2.3 remove the capture term of the accepted neighbours' surface,
    # so their radiance is blended over those same neighbours (the
    # background's share of empty ones would be subtracted at full strength).
    rad = (blend(lf.colour_linear("radiance"), idx_o,
                 wacc_o if method in _REMOVING else w[sel])
           if method not in _SPECIFIED else None)
    objid = (lf.objects()[ref_o].astype(np.int64) if method not in _ADDITIVE
             else np.zeros(len(sel), np.int64))
    extra = (idx_o, wacc_o, np.asarray(view.origin)[sel], t_uv[sel], qn[sel])
    return sel, P, N, kd, rad, objid, extra


def _terms(materials, lights, ambient, options):
    return ShadingTerms.needed(materials, lights, ambient, diffuse=not options.highlights_only)


def _shade_bounded(P, N, V, mats, objid, lights, ambient, terms, bound, kd=None):
    """:func:`~vizlf.shading.shade` with every positional light kept at least
    ``bound`` (per point, the estimate's error bound) from the point it
    lights: closer points are shaded as if moved away from the light to that
    distance (same light direction, so only the attenuation changes; a
    light on the point lights it along its normal).  An estimated point in
    front of a light that the true surface hides cannot then be brighter
    than ``f_att(bound)`` allows (docs/reliability.md)."""
    return shade(P, N, V, mats, objid, lights, ambient, kd=kd, terms=terms, near_bound=bound)


def _shade_pixels(method, illum, lights, options, P, N, q, kd, rad, objid, bound):
    V = -q
    zero = np.zeros(3)
    if method in _SPECIFIED:
        mats = list(illum.materials)
        return _shade_bounded(P, N, V, mats, objid, lights, illum.ambient,
                              _terms(mats, lights, illum.ambient, options), bound, kd=kd)
    # A1.1/A2.1 add to the radiance as A0 resamples it (the stored prefilter
    # already blends silhouettes with the background).
    if method in _ADDITIVE:
        mats = [illum.neutral]
        return rad + _shade_bounded(P, N, V, mats, np.zeros(len(P), np.int64), lights, zero,
                                    _terms(mats, lights, None, options), bound)
    mats = list(illum.materials)
    added = _shade_bounded(P, N, V, mats, objid, lights, zero,
                           _terms(mats, lights, None, options), bound)
    captured = _shade_bounded(P, N, V, mats, objid, illum.capture_lights, zero,
                              _terms(mats, illum.capture_lights, None, RelightOptions()), bound)
    return rad - captured + added


def _shade_after(method, lf, illum, lights, options, idx, wacc, origin, t_uv, qn, q):
    """Interpolate after lighting: one shading per accepted neighbour."""
    rows, cols = np.nonzero(wacc > 0)
    r = idx[rows, cols]
    ww = wacc[rows, cols]
    dist = lf.plane_distance()[r] / qn[rows]
    P = origin[rows] + (t_uv[rows] + dist)[:, None] * q[rows]
    V = -q[rows]
    normals = lf.normals() if method in _STORED_NORMAL else \
        sample_normals_approx(lf, options.depth_threshold, options.normal_fit)
    Ni = _orient(normals[r].astype(np.float64), q[rows])
    # Each neighbour's point is an estimate too: the same near-light policy
    # as for the interpolated point.
    bound = point_error_bound(lf, P)
    zero = np.zeros(3)
    if method in _ADDITIVE:
        mats, mi, kd = [illum.neutral], np.zeros(len(r), np.int64), None
    else:
        mats = list(illum.materials)
        mi = lf.objects()[r].astype(np.int64)
        kd = lf.colour_linear("kd")[r].astype(np.float64) if method in _SPECIFIED else None
    if method in _SPECIFIED:
        c = _shade_bounded(P, Ni, V, mats, mi, lights, illum.ambient,
                           _terms(mats, lights, illum.ambient, options), bound, kd=kd)
    else:
        c = lf.colour_linear("radiance")[r].astype(np.float64) + _shade_bounded(
            P, Ni, V, mats, mi, lights, zero, _terms(mats, lights, None, options), bound)
        if method in _REMOVING:
            c -= _shade_bounded(P, Ni, V, mats, mi, illum.capture_lights, zero,
                                _terms(mats, illum.capture_lights, None, RelightOptions()),
                                bound)
    out = np.zeros((len(idx), 3))
    for ch in range(3):
        out[:, ch] = np.bincount(rows, weights=ww * c[:, ch], minlength=len(idx))
    return out


def relight_a0(lf, camera, *, filter="none") -> RelightResult:
    """A0: plain light field rendering (resampled radiance)."""
    return relight("A0", lf, camera, filter=filter)


def relight_a1_1(lf, camera, lights, illum=None, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A1.1: stored radiance + new lights on neutral grey, stored normals."""
    return relight("A1.1", lf, camera, lights, illum, filter=filter, options=options)


def relight_a1_2(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A1.2: stored kd, stored normals, all lights new (eq. 4.1)."""
    return relight("A1.2", lf, camera, lights, illum, filter=filter, options=options)


def relight_a1_3(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A1.3: radiance minus the capture lights, plus new lights; stored normals."""
    return relight("A1.3", lf, camera, lights, illum, filter=filter, options=options)


def relight_a2_1(lf, camera, lights, illum=None, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A2.1: as A1.1 with normals approximated from the depths."""
    return relight("A2.1", lf, camera, lights, illum, filter=filter, options=options)


def relight_a2_2(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A2.2: as A1.2 with normals approximated from the depths."""
    return relight("A2.2", lf, camera, lights, illum, filter=filter, options=options)


def relight_a2_3(lf, camera, lights, illum, *, filter="none",
                 options=RelightOptions()) -> RelightResult:
    """A2.3: as A1.3 with normals approximated from the depths."""
    return relight("A2.3", lf, camera, lights, illum, filter=filter, options=options)
