"""The build (thesis §4.2.2): ray cast every sample's k×k × k×k lines and
fill the planned channels (front-surface rule in :mod:`vizlf.lightfield.field`)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from vizlf._validation import check_positive, format_bytes
from vizlf.errors import MemoryLimitError, VizlfError
from vizlf.lightfield.field import DEPTH_EMPTY, LightField, quantize_normals, st_distances
from vizlf.lightfield.plan import (_BUILD_CHUNK_RAYS, BUILD_BYTES_PER_RAY, DEFAULT_MEMORY_LIMIT_MIB,
                                  LightFieldPlan)
from vizlf.lightfield.silhouette import edge_distances
from vizlf.shading import encode_srgb8, shade, to_float16


@dataclass(eq=False)
class _Bundle:
    """Hits of one chunk of samples, shaped ``(m, K)`` per line."""

    hit: np.ndarray
    t: np.ndarray
    obj: np.ndarray
    point: np.ndarray
    normal: np.ndarray  # facing the line's origin side
    direction: np.ndarray
    zdist: np.ndarray  # distance of the hit to the uv plane along its normal
    front: np.ndarray | None = None  # (m, K) bool, lines of the front surface
    front_count: np.ndarray | None = None


def _front_surface(b: _Bundle, tol: float) -> None:
    big = np.where(b.hit, b.t, np.inf)
    first = np.argmin(big, axis=1)
    rows = np.arange(len(first))
    tmin = big[rows, first]
    obj0 = b.obj[rows, first]
    b.front = b.hit & (b.obj == obj0[:, None]) & (big <= tmin[:, None] + tol)
    b.front_count = b.front.sum(axis=1)


def _front_mean(b: _Bundle, values: np.ndarray) -> np.ndarray:
    w = b.front[..., None] if values.ndim == 3 else b.front
    s = np.where(w, values, 0.0).sum(axis=1)
    cnt = np.maximum(b.front_count, 1)
    return s / (cnt[:, None] if values.ndim == 3 else cnt)


def _build_radiance(plan: LightFieldPlan, b: _Bundle, ctx) -> np.ndarray:
    m, K = b.hit.shape
    rgb = np.broadcast_to(plan.background, (m, K, 3)).copy()
    sel = b.hit.ravel()
    if sel.any():
        P = b.point.reshape(-1, 3)[sel]
        N = b.normal.reshape(-1, 3)[sel]
        V = -b.direction.reshape(-1, 3)[sel]
        rgb.reshape(-1, 3)[sel] = shade(P, N, V, plan.materials, b.obj.ravel()[sel],
                                        plan.capture_lights, plan.ambient,
                                        terms=plan.capture_terms)
    return _encode_colour(rgb.mean(axis=1), plan.hdr)


def _build_kd(plan: LightFieldPlan, b: _Bundle, ctx) -> np.ndarray:
    tab = np.array([m.kd * np.asarray(m.color, float) for m in plan.materials])
    kd = tab[np.maximum(b.obj, 0)]
    return _encode_colour(_front_mean(b, kd), plan.hdr)


def _build_depth(plan: LightFieldPlan, b: _Bundle, ctx) -> np.ndarray:
    z = _front_mean(b, b.zdist)
    # z is measured along the uv normal; the centre line meets that plane
    # distance at z / (d_c . n).  Stored relative to the st crossing (see
    # the module docstring).
    depth = z / ctx["centre_dn"] - ctx["centre_st"]
    out = np.where(b.front_count > 0, depth, DEPTH_EMPTY)
    out = np.clip(out, -DEPTH_EMPTY, DEPTH_EMPTY)
    return out.astype(np.float32)


def _build_normal(plan: LightFieldPlan, b: _Bundle, ctx) -> np.ndarray:
    n = _front_mean(b, b.normal)
    length = np.linalg.norm(n, axis=1)
    # Opposite normals cancelling within one surface is the only way the mean
    # vanishes: fall back to the nearest hit's normal.
    rows = np.arange(len(n))
    first = np.argmin(np.where(b.hit, b.t, np.inf), axis=1)
    fallback = b.normal[rows, first]
    ok = length > 1e-6
    n = np.where(ok[:, None], n / np.where(ok, length, 1.0)[:, None], fallback)
    n[b.front_count == 0] = 0.0
    return quantize_normals(n)


def _build_coverage(plan: LightFieldPlan, b: _Bundle, ctx) -> np.ndarray:
    frac = b.hit.mean(axis=1)
    return np.round(frac * 255.0).astype(np.uint8)


def _build_object(plan: LightFieldPlan, b: _Bundle, ctx) -> np.ndarray:
    rows = np.arange(len(b.hit))
    first = np.argmin(np.where(b.hit, b.t, np.inf), axis=1)
    return np.where(b.front_count > 0, b.obj[rows, first], -1).astype(np.int16)


#: One builder per channel; a build calls only the builders of its plan's
#: channels (the test of "nothing unrequested is computed" patches these).
CHANNEL_BUILDERS = {"radiance": _build_radiance, "kd": _build_kd, "depth": _build_depth,
                    "normal": _build_normal, "coverage": _build_coverage,
                    "object": _build_object}


_SURFACE_CHANNELS = {"kd", "depth", "normal", "object"}


def _encode_colour(linear: np.ndarray, hdr: bool) -> np.ndarray:
    return to_float16(linear) if hdr else encode_srgb8(linear)


def check_build_memory(plan: LightFieldPlan, memory_limit: float) -> None:
    """Refuse (before anything is allocated) a build whose
    :attr:`LightFieldPlan.build_bytes` exceed ``memory_limit`` bytes.

    Raises
    ------
    MemoryLimitError
        With the estimate, the limit and what to lower.
    """
    limit = check_positive("memory_limit", memory_limit, error=VizlfError)
    if plan.build_bytes > limit:
        raise MemoryLimitError(
            f"light field build needs about {format_bytes(plan.build_bytes)} "
            f"({format_bytes(plan.total_bytes)} of channels for {plan.n_samples:,} samples, "
            f"{format_bytes(plan.chunk_rays * BUILD_BYTES_PER_RAY)} for "
            f"{plan.chunk_rays:,} lines per chunk), above the limit of {format_bytes(limit)}; "
            f"lower the resolutions or the prefilter, or raise "
            f"fields.lightfield.memory_limit_mib")


def build_lightfield(plan: LightFieldPlan, meshes, *, caster=None, progress=None,
                     memory_limit: float = DEFAULT_MEMORY_LIMIT_MIB * 2**20
                     ) -> "LightField":
    """Ray cast the sample lines of ``plan`` and fill its channels.

    Lines, not rays: each line is cast from outside the scene's bounding box
    on the uv side, so that a surface before, between or behind the planes is
    found and its depth is signed.

    Parameters
    ----------
    plan : LightFieldPlan
    meshes : sequence of Mesh, one per object (same order as the materials).
    caster : RayCaster, optional (built from ``meshes`` otherwise).
    progress : callable ``(done, total)``, optional.
    memory_limit : bytes, bound of :attr:`LightFieldPlan.build_bytes`.

    Returns
    -------
    LightField

    Raises
    ------
    MemoryLimitError
        The build would need more than ``memory_limit`` (checked first).
    """
    from vizlf.geometry.raycast import RayCaster

    if len(meshes) != len(plan.materials):
        raise VizlfError(f"meshes: expected {len(plan.materials)} (one per material), "
                         f"got {len(meshes)}")
    check_build_memory(plan, memory_limit)
    t0 = time.perf_counter()
    tp = plan.twoplane
    K = plan.lines_per_sample
    shape = plan.shape
    arrays = {c: np.zeros((plan.n_samples,) + extra, dtype)
              for c, (extra, dtype) in channel_layout(plan).items()}
    own = caster is None
    if own:
        caster = RayCaster(meshes)
    chunk = max(1, _BUILD_CHUNK_RAYS // K)
    index = tp.sample_index_grid()
    view = shape[2] * shape[3]
    views = max(1, chunk // view)
    total = plan.n_samples + (plan.n_samples if "silhouette" in arrays else 0)
    try:
        for a in range(0, plan.n_samples, chunk):
            b = min(a + chunk, plan.n_samples)
            for c, v in lightfield_samples(plan, caster, index[a:b]).items():
                arrays[c][a:b] = v
            if progress is not None:
                progress(b, total)
        if "silhouette" in arrays:
            # A second pass: it needs whole st images, which chunks of
            # samples need not be.
            for a in range(0, plan.n_samples, views * view):
                b = min(a + views * view, plan.n_samples)
                arrays["silhouette"][a:b] = silhouette_samples(
                    plan, caster, index[a:b], arrays["depth"][a:b]).reshape(-1)
                if progress is not None:
                    progress(plan.n_samples + b, total)
    finally:
        if own:
            caster.close()
    channels = {c: v.reshape(shape + v.shape[1:]) for c, v in arrays.items()}
    lf = LightField(tp, channels, plan.params())
    lf.build_seconds = time.perf_counter() - t0
    return lf


def channel_layout(plan: LightFieldPlan) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{channel: (per-sample shape, stored dtype)}`` of the plan's channels."""
    out = {}
    for c in plan.channels:
        extra = (3,) if c in ("radiance", "kd", "normal") else ()
        dtype = {"radiance": np.float16 if plan.hdr else np.uint8,
                 "kd": np.float16 if plan.hdr else np.uint8, "depth": np.float32,
                 "normal": np.int8, "coverage": np.uint8, "object": np.int16,
                 "silhouette": np.float16}[c]
        out[c] = (extra, np.dtype(dtype))
    return out


def lightfield_samples(plan: LightFieldPlan, caster, idx: np.ndarray) -> dict:
    """The channels of the samples ``idx`` ((m, 4) int indices) alone:
    ``{channel: (m, ...) array}`` in the stored dtypes.

    Every value of a sample comes from its own lines (the front surface,
    the means, the centre line), so any partition of the samples into
    blocks (a chunk here, a block of a distributed build,
    :mod:`vizlf.distributed`) gives the same bits as one whole build.
    """
    tp = plan.twoplane
    k = plan.prefilter
    K = plan.lines_per_sample
    n_uv = tp.uv.normal
    o, d = tp.sample_lines(idx, k, k)
    back = _line_back(o, d, caster)
    hits = caster.cast(o - back[:, None] * d, d)
    m = len(idx)
    t = np.where(hits.hit, hits.t - back, 0.0)
    nrm = hits.shading_normal
    flip = np.einsum("ij,ij->i", nrm, d) > 0
    nrm = np.where(flip[:, None], -nrm, nrm)
    bundle = _Bundle(hits.hit.reshape(m, K), t.reshape(m, K),
                     hits.object_id.reshape(m, K), hits.point.reshape(m, K, 3),
                     nrm.reshape(m, K, 3), d.reshape(m, K, 3),
                     (t * (d @ n_uv)).reshape(m, K))
    if _SURFACE_CHANNELS & set(plan.channels):
        _front_surface(bundle, plan.depth_tolerance)
    ctx = {}
    if "depth" in plan.channels:
        oc, dc = tp.coords_to_lines(idx + 0.5)
        ctx["centre_dn"] = dc @ n_uv
        ctx["centre_st"] = st_distances(tp, oc, dc)
    return {c: CHANNEL_BUILDERS[c](plan, bundle, ctx) for c in plan.channels
            if c in CHANNEL_BUILDERS}


def silhouette_samples(plan: LightFieldPlan, caster, idx: np.ndarray, depth: np.ndarray
                       ) -> np.ndarray:
    """The ``silhouette`` channel ((m,) float16,
    :func:`vizlf.lightfield.silhouette.edge_distances`) of the samples
    ``idx``, whole st images of their uv samples in C order, from their
    stored ``depth`` (m,): unlike the other channels a sample's value
    depends on its st neighbours, so a block of a build must hold whole
    views.  The crossings are cast as the build's lines are, so a line
    counts as a hit exactly as a sample's does.  Each view is computed
    alone: any partition into blocks of views gives the same bits.
    """
    ns, nt = plan.shape[2:]
    view = ns * nt
    uv = idx[::view, :2]
    st = np.indices((ns, nt)).reshape(2, -1).T
    if len(idx) % view or not np.array_equal(
            idx, np.hstack([np.repeat(uv, view, axis=0), np.tile(st, (len(uv), 1))])):
        raise VizlfError(f"silhouette: expected whole st images ({ns}x{nt} samples each, "
                         f"in C order), got {len(idx)} samples that are not")

    def hit_lines(o, d):
        return caster.cast(o - _line_back(o, d, caster)[:, None] * d, d).hit

    return edge_distances(plan.twoplane, uv,
                          np.asarray(depth).reshape(-1, ns, nt) >= DEPTH_EMPTY,
                          hit_lines).reshape(-1)


def _line_back(o, d, caster) -> np.ndarray:
    """How far back along each line its cast starts: to the entry of the
    scene's bounding sphere (0 if the uv point is already before it)."""
    r = 0.5 * caster.scale * 1.001
    along = np.einsum("ij,ij->i", caster.centre - o, d)
    return np.maximum(0.0, r - along)
