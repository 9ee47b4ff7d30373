"""Ground truth of the relighting methods: the same view ray traced through
Embree and shaded by the same :func:`~vizlf.shading.shade`, and the
image-space errors against it."""

from __future__ import annotations

import math
import time

import numpy as np

from vizlf.errors import MemoryLimitError, VizlfError
from vizlf.lightfield.surface import _orient
from vizlf.relighting.methods import (_ADDITIVE, Illumination, RelightOptions, RelightResult,
                                      _check_method, _lazy_image)
from vizlf.shading import Light, ShadingTerms, shade


def reference_lights(method: str, illum: Illumination, lights,
                     options: RelightOptions = RelightOptions()) -> tuple[list, list]:
    """Lights of the exact image a method approximates.

    A0 shows the capture; A1.1/A2.1 add the new lights to it; the other
    methods replace the capture lights by the new ones.

    Returns
    -------
    full : lights shaded with every term of eq. 4.1.
    highlights : lights shaded without their diffuse term (the new lights
        when ``options.highlights_only``), so that the reference uses the
        same equations as the render.
    """
    _check_method(method)
    lights = list(lights)
    if method == "A0":
        return list(illum.capture_lights), []
    base = list(illum.capture_lights) if method in _ADDITIVE else []
    if options.highlights_only:
        return base, lights
    return base + lights, []


def reference_render(caster, camera, illum: Illumination, lights, *, ambient=None,
                     highlights=()) -> RelightResult:
    """The view ray-traced directly through Embree, shaded by the same
    :func:`~vizlf.shading.shade` (true shading normals facing the viewer,
    per-object materials).

    Every pixel of ``camera.rays(1)`` is cast, inside the light field's
    projected overlap or not: object pixels the light field cannot show are
    errors of the light field, not pixels to leave out of the comparison.
    """
    t0 = time.perf_counter()
    o, d, shape = camera.rays(1)
    t1 = time.perf_counter()
    t_rays = t1 - t0
    hits = caster.cast(o, d)
    t_cast = time.perf_counter() - t1
    t1 = time.perf_counter()
    h = np.flatnonzero(hits.hit)
    q = d[h]
    N = _orient(hits.shading_normal[h], q)
    amb = illum.ambient if ambient is None else ambient
    col = shade(hits.point[h], N, -q, illum.materials, hits.object_id[h], lights, amb)
    if len(highlights):
        col += shade(hits.point[h], N, -q, illum.materials, hits.object_id[h], highlights,
                     np.zeros(3), terms=ShadingTerms.needed(illum.materials, highlights,
                                                            diffuse=False))
    t_shade = time.perf_counter() - t1
    n = shape[0] * shape[1]
    img = np.empty((n, 3))
    img[:] = illum.background
    mask = np.zeros(n, bool)
    img[h] = col
    mask[h] = True
    r, c = shape
    return RelightResult(img.reshape(r, c, 3), mask.reshape(r, c),
                         _lazy_image(h, hits.point[h], shape), _lazy_image(h, N, shape),
                         np.ones((r, c), bool),
                         {"rays": t_rays, "cast": t_cast, "shading": t_shade,
                          "total": time.perf_counter() - t0})


#: Most lights :func:`extra_lights` makes: every light is shaded at every
#: pixel, and each takes about this many bytes (measured with tracemalloc).
MAX_LIGHTS = 4096
LIGHT_BYTES = 800


def extra_lights(lights, n: int, centre, radius: float, toward) -> list[Light]:
    """``n`` new lights: the first ``n`` given ones, completed with white
    point lights on a golden-angle spiral over the hemisphere facing
    ``toward`` (the viewers' side), at 3 radii from ``centre``, each of
    intensity ``0.8 / n``.  Deterministic, so benchmarks are repeatable.
    More than :data:`MAX_LIGHTS` is refused before any is made."""
    if n > MAX_LIGHTS:
        raise MemoryLimitError(f"n-lights: {n:,} lights would take about "
                               f"{n * LIGHT_BYTES / 2**30:,.1f} GiB and be shaded at "
                               f"every pixel; at most {MAX_LIGHTS:,}")
    lights = list(lights)[:n]
    w = np.asarray(toward, float)
    w = w / np.linalg.norm(w)
    a = np.cross(w, [0.0, 1.0, 0.0] if abs(w[1]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(w, a)
    golden = math.pi * (3.0 - math.sqrt(5.0))
    k = n - len(lights)
    for i in range(k):
        h = 0.35 + 0.55 * (i + 0.5) / k  # height over the hemisphere, 20..65 deg
        rho = math.sqrt(1.0 - h * h)
        th = golden * i
        d = h * w + rho * (math.cos(th) * a + math.sin(th) * b)
        lights.append(Light("point", np.full(3, 0.8 / n), np.asarray(centre, float)
                            + 3.0 * radius * d, np.zeros(3), np.zeros(3), name=f"extra{i}"))
    return lights


def drawn_mask(res: RelightResult, ref: RelightResult):
    """The object pixels a relit view draws.  Without a mask (A0 of a
    radiance-only field) the method draws the object wherever the reference
    has it, inside the overlap only."""
    return ref.mask & res.inside if res.mask is None else res.mask


def error_mask(res: RelightResult, ref: RelightResult):
    """The pixels a view's colour errors are taken over: the object pixels of
    either image, so an object pixel the light field leaves empty counts
    with the background the method drew there."""
    return drawn_mask(res, ref) | ref.mask


def compare_to_reference(res: RelightResult, ref: RelightResult, scene_size: float, *,
                         band_px: int = 2, per_pixel: bool = False) -> dict:
    """Image-space errors of a rendered view against its ray-traced reference,
    over the whole image.

    Colour errors (CIEDE2000, PSNR on the displayed sRGB values) are taken
    over the object pixels of either image, so an object pixel the light
    field leaves empty (outside the projected overlap of its two rectangles,
    or a hole) counts with the background the method drew there: a blank
    image never scores better than a partial one.  ``uncovered_pct`` is the
    percentage of the reference's object pixels outside the overlap.  Normal
    and point errors are over the pixels that are object in both.
    ``_band``/``_interior`` variants split them by the reference's silhouette
    band (``band_px`` pixels each side); ``deltaE_by_distance`` gives the
    colour error by distance from the silhouette
    (:data:`~vizlf.evaluation.metrics.SILHOUETTE_BANDS`).  Coverage mismatch
    counts pixels that are object in one image only; ``clamped_pixels`` /
    ``clamped_pct`` the rendered object pixels whose negative value was
    clamped to 0 (:attr:`RelightResult.clamped`).

    An error over no pixel is undefined (None), never a perfect 0: with no
    object pixel in either image (an object too small to cover a pixel, or
    out of view) every error is None and ``object_pixels`` is 0.

    With ``per_pixel`` the result also holds the maps the numbers come from
    (arrays, so not JSON): ``deltaE_map`` (rows, cols) CIEDE2000 and
    ``error_mask`` (rows, cols) bool, the pixels it is taken over (the
    viewer's ΔE map shows them without computing CIEDE2000 again).
    """
    from vizlf.evaluation.metrics import (angular_error_deg, coverage_mismatch, delta_e_2000,
                                          mean_by_silhouette_distance, psnr,
                                          relative_point_error, silhouette_band)
    from vizlf.shading import encode_srgb8

    if res.image.shape != ref.image.shape:
        raise VizlfError(f"res and ref: image shapes differ, {res.image.shape} vs "
                         f"{ref.image.shape}")
    mine = drawn_mask(res, ref)
    union = error_mask(res, ref)
    both = mine & ref.mask
    band, interior = silhouette_band(ref.mask, band_px)
    n_obj = int(ref.mask.sum())
    out = {"uncovered_pct": 100.0 * int((ref.mask & ~res.inside).sum()) / max(n_obj, 1)}
    de = delta_e_2000(res.image, ref.image, union)
    out.update(deltaE_mean=de.mean, deltaE_p95=de.p95)
    for name, m in (("band", band & union), ("interior", interior & union)):
        out[f"deltaE_mean_{name}"] = float(de.per_pixel[m].mean()) if m.any() else None
    out["deltaE_by_distance"] = mean_by_silhouette_distance(de.per_pixel, union, ref.mask)
    a = encode_srgb8(res.image) / 255.0
    b = encode_srgb8(ref.image) / 255.0
    out["psnr"] = psnr(a, b, union)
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
        out = {k: None for k in out} | {"deltaE_by_distance": {
            band: None for band in out["deltaE_by_distance"]}}
    if not both.any():
        out.update(normal_err_mean=None, normal_err_p95=None, point_err_mean=None,
                   point_err_p95=None)
    count, frac = coverage_mismatch(mine, ref.mask)
    out.update(coverage_mismatch=count, coverage_mismatch_frac=frac, object_pixels=n_obj,
               clamped_pixels=res.clamped,
               clamped_pct=100.0 * res.clamped / max(int(mine.sum()), 1))
    if per_pixel:
        out.update(deltaE_map=de.per_pixel, error_mask=union)
    return out
