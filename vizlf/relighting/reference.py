"""Ground truth of the relighting methods: the same view ray traced through
Embree and shaded by the same :func:`~vizlf.shading.shade` (the errors
against it: :func:`vizlf.evaluation.frames.compare_to_reference`)."""

from __future__ import annotations

import math
import time

import numpy as np

from vizlf.errors import MemoryLimitError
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
