"""Extended light fields (thesis ch. 4): plan, build, store, resample.

A light field over a two-plane parameterization holds, per sample
``[iu, iv, is, it]``, only the channels its plan asks for:

``radiance``
    (…, 3) RGB shaded at capture by eq. 4.1 with the capture
    lights; 8-bit sRGB (colour-science's encoding), or float16
    linear when the scene asks for high dynamic range.  Misses
    take the background.  Prefiltered: the mean over the sample's
    k×k (uv) × k×k (st) lines.
``kd``
    (…, 3) diffuse coefficient ``kd * color`` of the surface (cast
    without illumination), same encoding as ``radiance``.
``depth``
    (…) signed distance from the uv plane along the sample's centre line
    (positive toward st), read with :meth:`LightField.uv_depth`.  It is
    *stored* as a float32 offset from the centre line's st crossing, so
    that a uv plane "at infinity" (1e6 away) costs no precision; the
    uv→st length is exact geometry, added back in float64.  Empty samples
    hold :data:`DEPTH_EMPTY`; never inf/NaN.
``normal``
    (…, 3) int8, unit normal facing the uv side times 127.
``coverage``
    (…) uint8, 255 × the fraction of the sample's lines that hit.
``object``
    (…) int16, object index, -1 for an empty sample.

Samples whose lines hit different surfaces
------------------------------------------
``radiance`` and ``coverage`` average over *all* lines (a prefilter: a
silhouette sample mixes object and background).  ``depth``, ``normal``,
``kd`` and ``object`` describe one surface, the *front surface* of the
sample: the object of the nearest hit among its lines, and of that object
only the hits within ``depth_tolerance`` of the nearest one.  Depth is the
mean distance of those hits to the uv plane (measured along the uv normal,
then converted to a distance along the centre line), the normal is the
renormalized mean of their shading normals (each turned to face the uv
side), kd the mean of their coefficients.  A farther surface seen by a few
lines of the bundle is thus never averaged into a point between two
surfaces.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from vizlf.errors import FieldFileError, MemoryLimitError, SceneError, VizlfError
from vizlf._validation import check_positive, format_bytes
from vizlf.shading import (Light, Material, ShadingTerms, decode_lut,
                           encode_srgb8, shade, to_float16)
from vizlf.vocabulary import CHANNEL_IMAGES, CHANNELS, METHOD_CHANNELS, METHODS, filter_axes
from vizlf.geometry.kernels import bilinear_axis, pack_twoplane, pixel_direction, ray_coords
from vizlf.geometry.twoplane import Rectangle, TwoPlane, intersect_plane

#: Depth of an empty sample: float32's largest finite value ("infinitely far",
#: as the thesis puts it), so that ``depth == DEPTH_EMPTY`` marks emptiness
#: without any inf/NaN in the stored array.
DEPTH_EMPTY = float(np.finfo(np.float32).max)

#: The thesis's fixed neutral grey (A1.1, A2.1): colour 0.5 grey, with a
#: highlight so that added lights show.  A scene overrides it with
#: ``[fields.lightfield.neutral]``.
NEUTRAL = Material(color=np.array([0.5, 0.5, 0.5]), ka=0.1, kd=0.7, ks=0.5, e=30.0)

# Rays per Embree call of the build (bounds the memory of one chunk).
_BUILD_CHUNK_RAYS = 1 << 20

#: Working memory of one line in a build chunk, an upper estimate: its
#: origin and direction, the caster's hits (point, normals, t, ids) and the
#: bundle's float64 copies and per-channel temporaries (radiance shading).
BUILD_BYTES_PER_RAY = 384

#: Default bound of a build's memory (stored channels plus one chunk), as the
#: visibility field's ``memory_limit_mib``.
DEFAULT_MEMORY_LIMIT_MIB = 2048.0


def _bytes_per_sample(channel: str, hdr: bool) -> int:
    return {"radiance": 6 if hdr else 3, "kd": 6 if hdr else 3, "depth": 4,
            "normal": 3, "coverage": 1, "object": 2}[channel]


@dataclass(frozen=True, eq=False)
class LightFieldPlan:
    """Everything a build computes, derived from the requested methods.

    Attributes
    ----------
    twoplane : the parameterization sampled.
    methods : requested relighting methods (a subset of :data:`METHODS`).
    channels : channels built, in :data:`CHANNELS` order.
    prefilter : k, the sample's lines are k×k on uv times k×k on st.
    hdr : radiance/kd stored as float16 linear instead of 8-bit sRGB.
    materials : per-object materials (index = object id).
    capture_lights : lights of the captured radiance.
    ambient, background : linear RGB.
    capture_terms : shading terms evaluated at capture (None: no radiance).
    depth_tolerance : world distance of the front-surface rule.
    """

    twoplane: TwoPlane
    methods: tuple[str, ...]
    channels: tuple[str, ...]
    prefilter: int
    hdr: bool
    materials: tuple[Material, ...]
    capture_lights: tuple[Light, ...]
    ambient: np.ndarray
    background: np.ndarray
    capture_terms: ShadingTerms | None
    depth_tolerance: float
    neutral: Material = NEUTRAL

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return self.twoplane.shape

    @property
    def n_samples(self) -> int:
        return self.twoplane.n_samples

    @property
    def lines_per_sample(self) -> int:
        return self.prefilter ** 4

    @property
    def n_rays(self) -> int:
        """Rays cast by the build (0 when no channel needs casting)."""
        return self.n_samples * self.lines_per_sample if self.channels else 0

    def channel_bytes(self) -> dict[str, int]:
        return {c: self.n_samples * _bytes_per_sample(c, self.hdr) for c in self.channels}

    @property
    def total_bytes(self) -> int:
        return sum(self.channel_bytes().values())

    @property
    def chunk_rays(self) -> int:
        """Lines cast per chunk of the build: whole samples, at least one (so
        with ``k**4`` above :data:`_BUILD_CHUNK_RAYS`, one sample's lines)."""
        if not self.channels:
            return 0
        K = self.lines_per_sample
        return min(self.n_samples, max(1, _BUILD_CHUNK_RAYS // K)) * K

    @property
    def build_bytes(self) -> int:
        """Memory a build needs: the channels plus one chunk's working set."""
        return self.total_bytes + self.chunk_rays * BUILD_BYTES_PER_RAY

    def render_terms(self, method: str, new_lights, *, highlights_only: bool = False
                     ) -> ShadingTerms:
        """Terms evaluated when ``method`` adds ``new_lights``."""
        mats = [self.neutral] if method in ("A1.1", "A2.1") else list(self.materials)
        amb = None if method in ("A1.1", "A2.1", "A1.3", "A2.3") else self.ambient
        return ShadingTerms.needed(mats, new_lights, amb, diffuse=not highlights_only)

    def params(self) -> dict:
        """JSON-able description (stored with the field)."""
        return {"methods": list(self.methods), "channels": list(self.channels),
                "prefilter": self.prefilter, "hdr": self.hdr,
                "shape": list(self.shape), "twoplane": twoplane_to_dict(self.twoplane),
                "background": self.background.tolist(), "ambient": self.ambient.tolist(),
                "depth_tolerance": self.depth_tolerance,
                # Bumped when the stored depth's meaning changes: old files
                # then differ from the plan and are rebuilt.
                "depth_origin": "st",
                "capture_terms": (self.capture_terms.describe()
                                  if self.capture_terms else None),
                "capture_lights": [lt.name for lt in self.capture_lights]}

    def describe(self, new_lights=()) -> str:
        """Human-readable plan (``vizlf plan``)."""
        mb = 1e-6
        lines = [f"parameterization {self.twoplane.name}: {self.shape[0]}x{self.shape[1]} uv "
                 f"x {self.shape[2]}x{self.shape[3]} st = {self.n_samples} samples",
                 f"methods: {', '.join(self.methods)}",
                 f"prefilter: {self.prefilter}x{self.prefilter} (uv) x "
                 f"{self.prefilter}x{self.prefilter} (st) = {self.lines_per_sample} "
                 f"lines/sample",
                 f"rays to cast: {self.n_rays}",
                 "channels:"]
        for c, b in self.channel_bytes().items():
            lines.append(f"  {c:<9} {_channel_format(c, self.hdr):<22} {b * mb:10.3f} MB")
        lines.append(f"  total     {'':<22} {self.total_bytes * mb:10.3f} MB (uncompressed)")
        lines.append(f"build memory: about {self.build_bytes * mb:.3f} MB "
                     f"(channels + {self.chunk_rays} lines per chunk)")
        if self.capture_terms is not None:
            lines.append(f"capture shading ({len(self.capture_lights)} lights): "
                         f"{self.capture_terms.describe()}")
        else:
            lines.append("capture shading: none (no radiance channel)")
        for m in self.methods:
            if m == "A0":
                lines.append("render A0: resampled radiance only, no shading")
            else:
                lines.append(f"render {m} ({len(new_lights)} new lights): "
                             f"{self.render_terms(m, new_lights).describe()}")
        return "\n".join(lines)


def _channel_format(c: str, hdr: bool) -> str:
    return {"radiance": "RGB float16 linear" if hdr else "RGB uint8 sRGB",
            "kd": "RGB float16 linear" if hdr else "RGB uint8 sRGB",
            "depth": "float32", "normal": "int8 x3", "coverage": "uint8 (/255)",
            "object": "int16 (-1 empty)"}[c]


def plan_lightfield(twoplane: TwoPlane, materials, capture_lights, *, methods,
                    prefilter: int = 1, hdr: bool = False, ambient=(0.0, 0.0, 0.0),
                    background=(0.0, 0.0, 0.0), extra_channels=(), depth_tolerance=None,
                    scene_size: float = 1.0, neutral: Material = NEUTRAL) -> LightFieldPlan:
    """Derive the channels and shading terms a set of methods needs.

    Parameters
    ----------
    twoplane : TwoPlane
    materials : sequence of Material, one per object.
    capture_lights : sequence of Light, the lights of the captured radiance.
    methods : sequence of method names (:data:`METHODS`).
    prefilter : k >= 1.
    hdr : store radiance and kd as float16 linear.
    extra_channels : channels wanted for display even if no method reads them.
    depth_tolerance : world distance for the front-surface rule (default
        1% of ``scene_size``).
    scene_size : the scene's bounding-box diagonal.

    Raises
    ------
    SceneError
        Unknown method or channel, no method, bad prefilter.
    """
    methods = tuple(dict.fromkeys(methods))
    if not methods:
        raise SceneError("lightfield.methods: expected at least one method")
    for m in methods:
        if m not in METHOD_CHANNELS:
            raise SceneError(f"lightfield.methods: unknown method {m!r}, expected one of "
                             f"{', '.join(METHODS)}")
    for c in extra_channels:
        if c not in CHANNELS:
            raise SceneError(f"lightfield.extra_channels: unknown channel {c!r}, expected "
                             f"one of {', '.join(CHANNELS)}")
    if isinstance(prefilter, bool) or not isinstance(prefilter, (int, np.integer)) \
            or prefilter < 1:
        raise SceneError(f"lightfield.prefilter: expected a positive integer, "
                         f"got {prefilter!r}")
    want = set(extra_channels)
    for m in methods:
        want.update(METHOD_CHANNELS[m])
    if prefilter > 1 and "depth" in want:
        want.add("coverage")
    channels = tuple(c for c in CHANNELS if c in want)
    materials = tuple(materials)
    capture_lights = tuple(capture_lights)
    ambient = np.asarray(ambient, dtype=np.float64).reshape(3)
    capture_terms = (ShadingTerms.needed(materials, capture_lights, ambient)
                     if "radiance" in channels else None)
    tol = (0.01 * scene_size if depth_tolerance is None
           else check_positive("lightfield.depth_tolerance", depth_tolerance,
                               error=SceneError))
    return LightFieldPlan(twoplane, methods, channels, int(prefilter), bool(hdr),
                          materials, capture_lights, ambient,
                          np.asarray(background, dtype=np.float64).reshape(3),
                          capture_terms, float(tol), neutral)


def plan_from_scene(scene, methods=None, *, parameterization=None) -> LightFieldPlan:
    """The plan of a loaded :class:`vizlf.scene.Scene`.

    Reads ``scene.fields["lightfield"]``: ``methods`` (list), ``prefilter``
    (k), ``hdr`` (bool), ``parameterization`` (index or name),
    ``extra_channels`` (list), ``depth_tolerance`` (relative to the scene's
    diagonal) and ``neutral`` (a table with ``color``, ``ka``, ``kd``, ``ks``,
    ``e``).  ``methods`` given here replaces the scene's list.
    """
    cfg = dict(getattr(scene, "fields", {}).get("lightfield", {}) or {})
    tp = select_parameterization(scene, parameterization if parameterization is not None
                                 else cfg.get("parameterization", 0))
    if methods is None:
        methods = cfg.get("methods", ["A0"])
    if isinstance(methods, str):
        methods = [m.strip() for m in methods.split(",") if m.strip()]
    size = scene_size(scene)
    rel_tol = cfg.get("depth_tolerance")
    neutral = NEUTRAL
    if "neutral" in cfg:
        nd = dict(cfg["neutral"])
        neutral = Material(color=np.asarray(nd.get("color", NEUTRAL.color), float),
                           ka=float(nd.get("ka", NEUTRAL.ka)),
                           kd=float(nd.get("kd", NEUTRAL.kd)),
                           ks=float(nd.get("ks", NEUTRAL.ks)), e=float(nd.get("e", NEUTRAL.e)))
    return plan_lightfield(
        tp, [o.material for o in scene.objects],
        [lt for lt in scene.lights if lt.role == "capture"], methods=methods,
        prefilter=cfg.get("prefilter", 1), hdr=bool(cfg.get("hdr", False)),
        ambient=scene.ambient, background=scene.background,
        extra_channels=tuple(cfg.get("extra_channels", ())),
        depth_tolerance=None if rel_tol is None else float(rel_tol) * size,
        scene_size=size, neutral=neutral)


def select_parameterization(scene, which) -> TwoPlane:
    tps = list(scene.parameterizations)
    if not tps:
        raise SceneError("parameterizations: the scene defines none")
    if isinstance(which, str):
        for tp in tps:
            if tp.name == which:
                return tp
        raise SceneError(f"lightfield.parameterization: no parameterization named "
                         f"{which!r}, have {[tp.name for tp in tps]}")
    if not (0 <= int(which) < len(tps)):
        raise SceneError(f"lightfield.parameterization: index {which} out of range "
                         f"(the scene has {len(tps)})")
    return tps[int(which)]


def scene_bounds(scene) -> tuple[np.ndarray, np.ndarray]:
    v = np.concatenate([o.mesh.vertices for o in scene.objects])
    return v.min(axis=0), v.max(axis=0)


def scene_size(scene) -> float:
    lo, hi = scene_bounds(scene)
    return float(max(np.linalg.norm(hi - lo), 1e-12))


# --------------------------------------------------------------------------
# Build
# --------------------------------------------------------------------------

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


def quantize_normals(n: np.ndarray) -> np.ndarray:
    """Unit normals to int8 per axis (``round(127 n)``, Fig. 4.2's 8 bits)."""
    return np.clip(np.round(np.asarray(n, dtype=np.float64) * 127.0), -127, 127
                   ).astype(np.int8)


def dequantize_normals(q: np.ndarray) -> np.ndarray:
    """int8 normals to float32 unit vectors (zero stays zero)."""
    n = q.astype(np.float32) / np.float32(127.0)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where(length > 0, n / np.where(length > 0, length, 1), 0).astype(np.float32)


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
    try:
        for a in range(0, plan.n_samples, chunk):
            b = min(a + chunk, plan.n_samples)
            for c, v in lightfield_samples(plan, caster, index[a:b]).items():
                arrays[c][a:b] = v
            if progress is not None:
                progress(b, plan.n_samples)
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
                 "normal": np.int8, "coverage": np.uint8, "object": np.int16}[c]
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
    return {c: CHANNEL_BUILDERS[c](plan, bundle, ctx) for c in plan.channels}


def st_distances(twoplane: TwoPlane, origins, directions) -> np.ndarray:
    """Distance along each unit line from its uv point to the st plane, (n,).

    The offset of the stored depths: exact geometry, never stored.
    """
    t, _ = intersect_plane(np.asarray(origins, float), np.asarray(directions, float),
                           twoplane.st.centre, twoplane.st.normal)
    return t


def _line_back(o, d, caster) -> np.ndarray:
    """How far back along each line its cast starts: to the entry of the
    scene's bounding sphere (0 if the uv point is already before it)."""
    r = 0.5 * caster.scale * 1.001
    along = np.einsum("ij,ij->i", caster.centre - o, d)
    return np.maximum(0.0, r - along)


# --------------------------------------------------------------------------
# The light field object and storage
# --------------------------------------------------------------------------

def twoplane_to_dict(tp: TwoPlane) -> dict:
    def rect(r: Rectangle):
        return {"centre": r.centre.tolist(), "normal": r.normal.tolist(),
                "up": r.up.tolist(), "width": r.width, "height": r.height,
                "resolution": list(r.resolution)}
    return {"name": tp.name, "uv": rect(tp.uv), "st": rect(tp.st)}


def twoplane_from_dict(data: dict) -> TwoPlane:
    def rect(r, name):
        return Rectangle.create(r["centre"], r["normal"], r["up"], r["width"],
                                r["height"], tuple(r["resolution"]), name)
    return TwoPlane(rect(data["uv"], "uv"), rect(data["st"], "st"), data["name"])


class LightField:
    """A built (or loaded) extended light field.

    Parameters
    ----------
    twoplane : TwoPlane
    channels : dict of channel name to array ``(nu, nv, ns, nt[, c])``.
    params : the plan's :meth:`LightFieldPlan.params`.
    """

    def __init__(self, twoplane: TwoPlane, channels: dict, params: dict):
        self.twoplane = twoplane
        self.channels = dict(channels)
        self.params = dict(params)
        self.background = np.asarray(params.get("background", (0, 0, 0)), float)
        self.hdr = bool(params.get("hdr", False))
        self.build_seconds = 0.0
        self._cache = {}

    @property
    def shape(self):
        return self.twoplane.shape

    def has(self, channel: str) -> bool:
        return channel in self.channels

    def require(self, *channels: str, method: str = "") -> None:
        missing = [c for c in channels if c not in self.channels]
        if missing:
            who = f"{method}: " if method else ""
            raise VizlfError(f"{who}the light field has no {', '.join(missing)} channel "
                             f"(built channels: {', '.join(self.channels) or 'none'}); "
                             f"add the method to lightfield.methods and rebuild")

    def _cached(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    # Flat float views used by the resampling kernels (one row per sample).
    def colour_linear(self, channel: str) -> np.ndarray:
        """``radiance`` or ``kd`` as (N, 3) float32 linear RGB."""
        self.require(channel)

        def make():
            a = self.channels[channel].reshape(-1, 3)
            if a.dtype == np.uint8:
                return decode_lut().astype(np.float32)[a]
            return a.astype(np.float32)
        return self._cached(("lin", channel), make)

    def radiance_alpha(self) -> np.ndarray:
        """(N, 4) float32 linear radiance and coverage, resampled together by
        A0 (one pass gives the image and its object mask)."""
        def make():
            out = np.empty((self.colour_linear("radiance").shape[0], 4), np.float32)
            out[:, :3] = self.colour_linear("radiance")
            out[:, 3] = self.alpha() if {"depth", "object", "coverage"} & set(self.channels) \
                else 1.0
            return out
        return self._cached("radiance_alpha", make)

    def empty(self) -> np.ndarray:
        """(N,) bool, samples whose lines all missed (or whose front surface is
        unknown), from the depth, object or coverage channel."""
        def make():
            if "depth" in self.channels:
                return self.channels["depth"].reshape(-1) >= DEPTH_EMPTY
            if "object" in self.channels:
                return self.channels["object"].reshape(-1) < 0
            if "coverage" in self.channels:
                return self.channels["coverage"].reshape(-1) == 0
            raise VizlfError("the light field has no depth, object or coverage channel: "
                             "emptiness is unknown")
        return self._cached("empty", make)

    def alpha(self) -> np.ndarray:
        """(N,) float32 coverage in [0, 1] (1 for every non-empty sample when
        no coverage channel was built)."""
        def make():
            if "coverage" in self.channels:
                return self.channels["coverage"].reshape(-1).astype(np.float32) / 255.0
            return (~self.empty()).astype(np.float32)
        return self._cached("alpha", make)

    def centre_lines(self) -> tuple[np.ndarray, np.ndarray]:
        """uv points and unit directions of every sample's centre line, (N, 3)."""
        def make():
            idx = self.twoplane.sample_index_grid()
            return self.twoplane.coords_to_lines(idx + 0.5)
        return self._cached("lines", make)

    def uv_depth(self) -> np.ndarray:
        """(N,) float64 signed distance of each sample's hit from the uv plane
        along its centre line (0 for empty samples; mask with :meth:`empty`)."""
        def make():
            self.require("depth")
            o, d = self.centre_lines()
            dep = self.channels["depth"].reshape(-1).astype(np.float64)
            # Built fields store depth from the st crossing; channels given
            # directly without that parameter are distances from uv.
            if self.params.get("depth_origin") == "st":
                dep = dep + st_distances(self.twoplane, o, d)
            dep[self.empty()] = 0.0
            return dep
        return self._cached("uv_depth", make)

    def plane_distance(self) -> np.ndarray:
        """(N,) float64 distance of each sample's hit to the uv plane along the
        uv normal (0 for empty samples; mask with :meth:`empty`)."""
        def make():
            _, d = self.centre_lines()
            z = self.uv_depth() * (d @ self.twoplane.uv.normal)
            z[self.empty()] = 0.0
            return z
        return self._cached("z", make)

    def hit_points(self) -> np.ndarray:
        """(N, 3) float64 hit point of every sample along its centre line."""
        def make():
            o, d = self.centre_lines()
            return o + self.uv_depth()[:, None] * d
        return self._cached("points", make)

    def normals(self) -> np.ndarray:
        self.require("normal")
        return self._cached("normals", lambda: dequantize_normals(
            self.channels["normal"].reshape(-1, 3)))

    def objects(self) -> np.ndarray:
        self.require("object")
        return self._cached("objects", lambda: self.channels["object"].reshape(-1))

    def save(self, path, scene_hash: str):
        """Store through :mod:`vizlf.store`; returns its ``StoreReport``."""
        from vizlf.store import save_field
        return save_field(path, self.channels, kind="lightfield", params=self.params,
                          scene_hash=scene_hash)

    @classmethod
    def load(cls, path, scene_hash: str | None = None) -> "LightField":
        """Read a stored field; :class:`FieldFileError` if its parameterization
        does not describe its arrays."""
        from vizlf.store import load_field
        arrays, params, report = load_field(path, kind="lightfield", scene_hash=scene_hash)
        lf = cls(_stored_twoplane(path, arrays, params), arrays, params)
        lf.store_report = report
        return lf


def _stored_twoplane(path, arrays: dict, params: dict) -> TwoPlane:
    """The stored parameterization, checked against the stored arrays (the
    resampling kernels index the arrays by its shape)."""
    try:
        tp = twoplane_from_dict(params["twoplane"])
    except (KeyError, TypeError, ValueError) as exc:
        raise FieldFileError(f"{path}: corrupt light field parameters "
                             f"({type(exc).__name__}: {exc})") from None
    for name, a in arrays.items():
        extra = (3,) if name in ("radiance", "kd", "normal") else ()
        if name not in CHANNELS or a.shape != tp.shape + extra:
            raise FieldFileError(f"{path}: array {name!r} of shape {a.shape} does not "
                                 f"fit the stored parameterization {tp.shape}")
    return tp


def lightfield_key(plan: LightFieldPlan, scene_hash: str) -> str:
    """The inputs of a light field: the scene and the plan's parameters."""
    import hashlib
    import json

    return hashlib.sha256((scene_hash + json.dumps(plan.params(), sort_keys=True)
                           ).encode()).hexdigest()[:32]


def load_or_build_lightfield(plan: LightFieldPlan, meshes, path, scene_hash: str, *,
                             rebuild: bool = False, progress=None,
                             memory_limit: float = DEFAULT_MEMORY_LIMIT_MIB * 2**20,
                             builder=None):
    """Reuse the stored field of this plan or build and store it.

    The plan's parameters are part of the hash, so another prefilter or
    another method set rebuilds.  ``builder`` takes :func:`build_lightfield`'s
    arguments and returns the same field (default :func:`build_lightfield`;
    the distributed build, :func:`vizlf.distributed.lightfield_builder`).
    Returns ``(LightField, StoreReport, built)``.
    """
    import json

    from vizlf.store import load_or_build

    key = lightfield_key(plan, scene_hash)

    seconds = {"build": 0.0}

    def build():
        lf = (builder or build_lightfield)(plan, meshes, progress=progress,
                                           memory_limit=memory_limit)
        seconds["build"] = lf.build_seconds
        return lf.channels, lf.params

    want = json.loads(json.dumps(plan.params()))

    def validate(arrays, params):
        # The key already covers the plan, so a mismatch means a damaged or
        # edited file: rebuilt, never rendered with another geometry.
        _stored_twoplane(path, arrays, params)
        if params != want:
            raise FieldFileError(f"{path}: stored light field parameters differ from "
                                 f"the plan")

    arrays, params, report, built = load_or_build(path, kind="lightfield", scene_hash=key,
                                                  build=build, rebuild=rebuild,
                                                  validate=validate)
    lf = LightField(twoplane_from_dict(params["twoplane"]), arrays, params)
    lf.build_seconds = seconds["build"]
    return lf, report, built


# --------------------------------------------------------------------------
# Resampling (§2.4.3)
# --------------------------------------------------------------------------

@numba.njit(cache=True, inline="always")
def pixel_neighbours(c, nu, nv, ns, nt, uv_bil, st_bil, idx, w):
    """Fill ``idx``/``w`` (length >= 16) with one ray's neighbours; returns M."""
    u0, u1, fu = bilinear_axis(c[0], nu, uv_bil)
    v0, v1, fv = bilinear_axis(c[1], nv, uv_bil)
    s0, s1, fs = bilinear_axis(c[2], ns, st_bil)
    t0, t1, ft = bilinear_axis(c[3], nt, st_bil)
    m_st = 4 if st_bil else 1
    j = 0
    for a in range(4 if uv_bil else 1):
        iu = u1 if a >= 2 else u0
        iv = v1 if a % 2 == 1 else v0
        wuv = 1.0
        if uv_bil:
            wuv = (fu if a >= 2 else 1.0 - fu) * (fv if a % 2 == 1 else 1.0 - fv)
        for b in range(m_st):
            is_ = s1 if b >= 2 else s0
            it = t1 if b % 2 == 1 else t0
            wst = 1.0
            if st_bil:
                wst = (fs if b >= 2 else 1.0 - fs) * (ft if b % 2 == 1 else 1.0 - ft)
            idx[j] = ((iu * nv + iv) * ns + is_) * nt + it
            w[j] = wuv * wst
            j += 1
    return j


#: Pixels per parallel chunk of the fused kernels (each chunk owns one row
#: of scratch neighbours, so no per-pixel allocation).
CHUNK = 64


@numba.njit(parallel=True, cache=True)
def _neighbours_kernel(coords, nu, nv, ns, nt, uv_bil, st_bil, idx, w):
    n = coords.shape[0]
    for i in numba.prange(n):
        pixel_neighbours(coords[i], nu, nv, ns, nt, uv_bil, st_bil, idx[i], w[i])


@numba.njit(parallel=True, cache=True)
def _resample_kernel(coords, nu, nv, ns, nt, uv_bil, st_bil, values, out):
    n = coords.shape[0]
    C = values.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    sidx = np.empty((n_chunks, 16), np.int64)
    sw = np.empty((n_chunks, 16))
    for ch in numba.prange(n_chunks):
        idx = sidx[ch]
        w = sw[ch]
        for i in range(ch * CHUNK, min(n, (ch + 1) * CHUNK)):
            M = pixel_neighbours(coords[i], nu, nv, ns, nt, uv_bil, st_bil, idx, w)
            for c in range(C):
                out[i, c] = 0.0
            for j in range(M):
                if w[j] != 0.0:
                    for c in range(C):
                        out[i, c] += w[j] * values[idx[j], c]


def _check_coords(coords) -> np.ndarray:
    """(n, 4) C-contiguous float64; any finite coordinate is clamped to the
    field by the kernels, a non-finite one has no sample."""
    c = np.ascontiguousarray(coords, dtype=np.float64).reshape(-1, 4)
    if not np.isfinite(c).all():
        raise VizlfError("coords: contains NaN or inf")
    return c


def resample(values: np.ndarray, coords: np.ndarray, shape, filter: str) -> np.ndarray:
    """Resample per-sample rows at continuous coordinates in one pass
    (same result as :func:`blend` of :func:`neighbours`, without the
    ``(n, M)`` index and weight arrays).

    Parameters
    ----------
    values : (N, C) float array, one row per sample (C order of ``shape``).
    coords : (n, 4) continuous coordinates.

    Returns
    -------
    (n, C) float64.
    """
    uv_bil, st_bil = filter_axes(filter)
    coords = _check_coords(coords)
    _check_rows(values, shape)
    out = np.empty((len(coords), values.shape[1]))
    if len(coords):
        _resample_kernel(coords,
                         *[int(x) for x in shape], uv_bil, st_bil,
                         values, out)
    return out


def neighbours(coords: np.ndarray, shape, filter: str) -> tuple[np.ndarray, np.ndarray]:
    """Samples and weights of a resampling filter.

    Bilinear axes interpolate between the two sample centres around the
    coordinate (clamped at the border); ``none`` takes the sample containing
    it.  Neighbours are ordered uv-major: ``j = a * M_st + b`` with ``a`` and
    ``b`` in ``(0,0), (0,1), (1,0), (1,1)`` order.

    Parameters
    ----------
    coords : (n, 4) float array of continuous ``(u, v, s, t)``; any finite
        value (outside the field: the border samples).
    shape : ``(nu, nv, ns, nt)``.
    filter : ``none``, ``uv``, ``st`` or ``uvst``.

    Returns
    -------
    idx : (n, M) int64 flat sample indices (C order of ``shape``), M = 1, 4, 16.
    w : (n, M) float64 weights summing to 1.

    Raises
    ------
    VizlfError
        NaN or inf coordinates.
    """
    uv_bil, st_bil = filter_axes(filter)
    M = (4 if uv_bil else 1) * (4 if st_bil else 1)
    c = _check_coords(coords)
    idx = np.empty((len(c), M), np.int64)
    w = np.empty((len(c), M), np.float64)
    if len(c):
        _neighbours_kernel(c, *[int(x) for x in shape], uv_bil, st_bil, idx, w)
    return idx, w


@numba.njit(parallel=True, cache=True)
def _blend_kernel(values, idx, w, out):
    n, M = idx.shape
    C = values.shape[1]
    for i in numba.prange(n):
        for c in range(C):
            out[i, c] = 0.0
        for j in range(M):
            wj = w[i, j]
            if wj != 0.0:
                r = idx[i, j]
                for c in range(C):
                    out[i, c] += wj * values[r, c]


def blend(values: np.ndarray, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted sum of sample rows: ``out[i] = sum_j w[i, j] values[idx[i, j]]``.

    Parameters
    ----------
    values : (N, C) float array.
    idx, w : (n, M) from :func:`neighbours` (weights may be re-normalized).

    Returns
    -------
    (n, C) float64.

    Raises
    ------
    VizlfError
        ``idx`` and ``w`` of different shapes, or an index outside ``values``
        (the compiled kernel does not check its reads).
    """
    values = np.asarray(values)
    idx = np.asarray(idx)
    w = np.asarray(w)
    if idx.ndim != 2 or w.shape != idx.shape:
        raise VizlfError(f"idx, w: expected two (n, M) arrays of the same shape, got "
                         f"{idx.shape} and {w.shape}")
    out = np.empty((len(idx), values.shape[1]))
    if idx.size:
        lo, hi = int(idx.min()), int(idx.max())
        if lo < 0 or hi >= len(values):
            raise VizlfError(f"idx: sample indices must be in [0, {len(values)}), got "
                             f"{hi if hi >= len(values) else lo}")
        _blend_kernel(values, idx, w, out)
    return out


def _check_rows(values: np.ndarray, shape) -> None:
    """The compiled resampling kernels index ``values`` by ``shape``."""
    n = int(np.prod([int(x) for x in shape], dtype=np.int64))
    if values.ndim != 2 or len(values) != n:
        raise VizlfError(f"values: expected {n} rows (one per sample of {tuple(shape)}), "
                         f"got shape {values.shape}")


@dataclass(eq=False)
class View:
    """The resampling rays of one camera (computed once, shared by channels).

    Attributes
    ----------
    shape : ``(rows, cols)``.
    inside : (rows * cols,) bool, the ray crosses both rectangles.
    sel : flat pixel indices of the inside rays.
    coords : (m, 4) their continuous coordinates.
    origin, direction : (m, 3) camera position and unit directions.
    """

    shape: tuple[int, int]
    inside: np.ndarray
    sel: np.ndarray
    coords: np.ndarray
    origin: np.ndarray
    direction: np.ndarray
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    _nb: dict = field(default_factory=dict)

    def neighbours(self, shape, filter: str):
        if filter not in self._nb:
            self._nb[filter] = neighbours(self.coords, shape, filter)
        return self._nb[filter]


@numba.njit(cache=True, inline="always")
def _pixel_ray(i, j, W, H, pos, fwd, right, up, hx, hy, planes):
    """Camera.pixel_rays + TwoPlane.ray_coords of pixel (i, j), scalar:
    ``(ok, u, v, s, t, unit direction)``."""
    dx, dy, dz = pixel_direction(i, j, W, H, hx, hy, fwd, right, up)
    nd = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx /= nd
    dy /= nd
    dz /= nd
    ok, u, v, s, t = ray_coords(planes, pos[0], pos[1], pos[2], dx, dy, dz, 1.0)
    return ok, u, v, s, t, dx, dy, dz


@numba.njit(parallel=True, cache=True)
def _camera_count_kernel(W, H, pos, fwd, right, up, hx, hy, planes, valid, counts):
    for i in numba.prange(H):
        cnt = 0
        for j in range(W):
            ok = _pixel_ray(i, j, W, H, pos, fwd, right, up, hx, hy, planes)[0]
            valid[i * W + j] = ok
            cnt += ok
        counts[i] = cnt


@numba.njit(parallel=True, cache=True)
def _camera_coords_kernel(W, H, pos, fwd, right, up, hx, hy, planes, valid, start,
                          coords, dirs):
    for i in numba.prange(H):
        k = start[i]
        for j in range(W):
            if not valid[i * W + j]:
                continue
            _ok, a0, b0, a1, b1, dx, dy, dz = _pixel_ray(i, j, W, H, pos, fwd, right, up,
                                                          hx, hy, planes)
            coords[k, 0] = a0
            coords[k, 1] = b0
            coords[k, 2] = a1
            coords[k, 3] = b1
            dirs[k, 0] = dx
            dirs[k, 1] = dy
            dirs[k, 2] = dz
            k += 1


@numba.njit(parallel=True, cache=True)
def _image_kernel(W, H, pos, fwd, right, up, hx, hy, planes, nu, nv, ns, nt, uv_bil,
                  st_bil, values, bg, image, valid):
    # A0 in one pass per pixel: ray, coordinates, neighbours, weighted sum,
    # background outside the overlap; nothing but the image is stored.
    C = values.shape[1]
    for i in numba.prange(H):
        idx = np.empty(16, np.int64)
        w = np.empty(16)
        for j in range(W):
            p = i * W + j
            ok, a0, b0, a1, b1, _x, _y, _z = _pixel_ray(i, j, W, H, pos, fwd, right, up,
                                                        hx, hy, planes)
            valid[p] = ok
            if not ok:
                for c in range(C):
                    image[p, c] = bg[c]
                continue
            M = pixel_neighbours((a0, b0, a1, b1), nu, nv, ns, nt, uv_bil, st_bil, idx, w)
            for c in range(C):
                acc = 0.0
                for k in range(M):
                    if w[k] != 0.0:
                        acc += w[k] * values[idx[k], c]
                image[p, c] = acc


def _camera_planes(twoplane: TwoPlane, camera):
    W, H = camera.size
    hx, hy = camera.half_extent()
    return (W, H, camera.position, camera.forward, camera.right, camera.up, hx, hy,
            pack_twoplane(twoplane))


def render_samples(twoplane: TwoPlane, camera, values: np.ndarray, filter: str, background
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Resample per-sample rows along every pixel ray of ``camera`` in one
    compiled pass (A0's fast path: the same rays as :func:`view_of`, the
    same weights as :func:`resample`).

    Parameters
    ----------
    values : (N, C) float array, one row per sample.
    background : (C,) value outside the projected overlap.

    Returns
    -------
    image : (rows, cols, C) float64.
    inside : (rows, cols) bool, the projected overlap.
    """
    uv_bil, st_bil = filter_axes(filter)
    _check_rows(values, twoplane.shape)
    W, H = camera.size
    C = values.shape[1]
    image = np.empty((W * H, C))
    valid = np.empty(W * H, np.bool_)
    bg = np.zeros(C)
    bg[:] = np.asarray(background, float).reshape(-1)[:C]
    _image_kernel(*_camera_planes(twoplane, camera), *twoplane.shape, uv_bil,
                  st_bil, values, bg, image, valid)
    return image.reshape(H, W, C), valid.reshape(H, W)


def view_of(twoplane: TwoPlane, camera) -> View:
    """Resampling rays of ``camera`` inside the projected overlap of the
    two rectangles.

    The same rays and coordinates as :meth:`TwoPlane.ray_coords` on
    ``Camera.rays(1)`` (a test checks it), computed in one compiled pass:
    the numpy version costs more than a whole A0 frame at 512x512.  Rays,
    not lines: a camera looking away from the field sees nothing.
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    W, H = camera.size
    # Two passes (count, then write compacted) instead of full-image arrays
    # and a gather: only the rays inside the overlap are ever stored.
    cam = _camera_planes(twoplane, camera)
    valid = np.empty(W * H, np.bool_)
    counts = np.empty(H, np.int64)
    _camera_count_kernel(*cam, valid, counts)
    start = np.zeros(H, np.int64)
    np.cumsum(counts[:-1], out=start[1:])
    m = int(counts.sum())
    coords = np.empty((m, 4))
    dirs = np.empty((m, 3))
    _camera_coords_kernel(*cam, valid, start, coords, dirs)
    sel = np.flatnonzero(valid)
    return View((H, W), valid, sel, coords, np.broadcast_to(camera.position, (m, 3)), dirs,
                time.perf_counter() - t0, time.process_time() - c0)


def scatter(view: View, values: np.ndarray, fill) -> np.ndarray:
    """Image ``(rows, cols, C)`` with ``values`` at the inside pixels and
    ``fill`` elsewhere."""
    values = np.asarray(values)
    C = values.shape[1] if values.ndim == 2 else 1
    img = np.empty((view.shape[0] * view.shape[1], C), dtype=values.dtype
                   if values.dtype != np.bool_ else np.bool_)
    img[:] = np.asarray(fill, dtype=img.dtype).reshape(-1)[:C] if np.ndim(fill) else fill
    img[view.sel] = values.reshape(len(view.sel), C)
    return img.reshape(view.shape + ((C,) if values.ndim == 2 else ()))


def resample_channel(lf: LightField, view: View, channel: str, filter: str = "none"
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Resample a stored channel along the view's rays.

    ``radiance``/``kd`` are interpolated in linear RGB; ``depth`` and
    ``normal`` only over non-empty neighbours (weights renormalized) and
    a pixel is valid where the interpolated coverage is at least 1/2;
    ``coverage`` and ``object`` (nearest of the filter's neighbours by
    weight) as is.

    Returns
    -------
    values : (m, C) float64 at the view's inside rays.
    valid : (m,) bool.
    """
    ones = np.ones(len(view.sel), bool)
    if channel in ("radiance", "kd"):
        return resample(lf.colour_linear(channel), view.coords, lf.shape, filter), ones
    if channel == "coverage":
        lf.require("coverage")
        return resample(lf.alpha()[:, None], view.coords, lf.shape, filter), ones
    idx, w = view.neighbours(lf.shape, filter)
    empty = lf.empty()
    occ = blend(lf.alpha()[:, None], idx, w)[:, 0]
    wn = np.where(empty[idx], 0.0, w)
    s = wn.sum(axis=1, keepdims=True)
    valid = (occ >= 0.5) & (s[:, 0] > 0)
    wn = wn / np.where(s > 0, s, 1.0)
    if channel == "depth":
        return blend(lf.uv_depth()[:, None], idx, wn), valid
    if channel == "normal":
        n = blend(lf.normals(), idx, wn)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = length[:, 0] > 1e-9
        return np.where(ok[:, None], n / np.where(ok, length[:, 0], 1)[:, None], 0), \
            valid & ok
    if channel == "object":
        best = np.argmax(w, axis=1)
        obj = lf.objects()[idx[np.arange(len(idx)), best]]
        return obj[:, None].astype(np.float64), obj >= 0
    raise VizlfError(f"channel: expected one of {', '.join(CHANNELS)}, got {channel!r}")


def default_lightfield_path(scene, plan: LightFieldPlan):
    """The cache entry of the plan's light field (:func:`vizlf.store.cache_entry`,
    kind ``lightfield``), keyed by the scene hash and the plan."""
    from vizlf.store import cache_entry

    return cache_entry("lightfield", lightfield_key(plan, scene.hash),
                       f"{scene.name}-{plan.twoplane.name}")


def scene_lightfield(scene, plan: LightFieldPlan | None = None, *, path=None,
                     rebuild: bool = False, progress=None, builder=None):
    """The scene's light field of ``plan`` (default: the scene's own plan),
    reused from ``path`` when the scene and plan are unchanged.

    The build is bounded by the scene's ``fields.lightfield.memory_limit_mib``
    (default :data:`DEFAULT_MEMORY_LIMIT_MIB`).

    Returns ``(LightField, StoreReport, built)``.
    """
    plan = plan_from_scene(scene) if plan is None else plan
    path = default_lightfield_path(scene, plan) if path is None else path
    return load_or_build_lightfield(plan, scene.meshes, path, scene.hash, rebuild=rebuild,
                                    progress=progress, memory_limit=scene_memory_limit(scene),
                                    builder=builder)


def scene_memory_limit(scene) -> float:
    """The scene's ``fields.lightfield.memory_limit_mib`` in bytes (default
    :data:`DEFAULT_MEMORY_LIMIT_MIB`): the bound of every light-field build
    of the scene (CLI, app, API)."""
    cfg = dict(getattr(scene, "fields", {}).get("lightfield", {}) or {})
    return check_positive("fields.lightfield.memory_limit_mib",
                          cfg.get("memory_limit_mib", DEFAULT_MEMORY_LIMIT_MIB),
                          error=SceneError) * 2**20


# --------------------------------------------------------------------------
# Channel images (what the thesis's software could display from any view)
# --------------------------------------------------------------------------

#: Displayable channels: ``color`` and ``kd`` in sRGB, the others grey.


def display_image(channel: str, values: np.ndarray, valid: np.ndarray, view: View,
                  background, bounds=None) -> np.ndarray:
    """An (rows, cols, 3) uint8 image of a resampled channel.

    ``color``/``kd``: sRGB of linear RGB (background outside the object);
    ``depth`` (distance from the camera): bright = near, scaled to the valid
    pixels' range (black where invalid); ``normal_*``: ``(n + 1) / 2``; ``point_*``: scaled to
    ``bounds`` (the scene's box); ``coverage``: as is.
    """
    if channel not in CHANNEL_IMAGES:
        raise VizlfError(f"channel: expected one of {', '.join(CHANNEL_IMAGES)}, "
                         f"got {channel!r}")
    bg = np.asarray(background, float)
    if channel in ("radiance", "kd"):
        rgb = np.where(valid[:, None], values, bg)
        return encode_srgb8(scatter(view, rgb, bg))
    v = np.asarray(values, float).reshape(len(valid), -1)
    if channel == "depth":
        d = v[:, 0]
        if valid.any():
            lo, hi = d[valid].min(), d[valid].max()
            g = 0.15 + 0.85 * (hi - d) / (hi - lo) if hi > lo else np.ones_like(d)
        else:
            g = np.zeros_like(d)
    elif channel == "coverage":
        g = v[:, 0]
    elif channel.startswith("normal_"):
        g = 0.5 * (v[:, "xyz".index(channel[-1])] + 1.0)
    else:
        axis = "xyz".index(channel[-1])
        lo, hi = (np.asarray(bounds[0])[axis], np.asarray(bounds[1])[axis]) \
            if bounds is not None else (v[valid, axis].min(initial=0),
                                        v[valid, axis].max(initial=1))
        g = (v[:, axis] - lo) / max(hi - lo, 1e-12)
    g = np.where(valid, np.clip(g, 0.0, 1.0), 0.0)
    img = scatter(view, g[:, None], 0.0)[..., 0]
    return np.repeat(np.round(255 * img).astype(np.uint8)[..., None], 3, axis=2)
