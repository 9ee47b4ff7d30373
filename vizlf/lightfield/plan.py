"""What a light-field build computes (thesis Table 4.1): the channels the
relighting methods need, their bytes and rays, the capture shading terms."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vizlf._validation import check_positive
from vizlf.errors import SceneError, VizlfError
from vizlf.geometry.twoplane import TwoPlane
from vizlf.lightfield.field import twoplane_to_dict
from vizlf.lightfield.silhouette import SILHOUETTE_FIT_POINTS, SILHOUETTE_HALVINGS
from vizlf.shading import Light, Material, ShadingTerms
from vizlf.vocabulary import CHANNELS, METHOD_CHANNELS, METHODS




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
            "normal": 3, "coverage": 1, "object": 2, "silhouette": 2}[channel]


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
    def silhouette_rays_max(self) -> int:
        """Bound of the lines the silhouette pass casts: each st pair of
        neighbours (fewer than 2 per sample) bisected
        :data:`~vizlf.lightfield.silhouette.SILHOUETTE_HALVINGS` times, and
        :data:`~vizlf.lightfield.silhouette.SILHOUETTE_FIT_POINTS` squared
        per st cell (the fit); only pairs of a hit and an empty sample and
        the cells between them are, so a build casts a small part of it."""
        if "silhouette" not in self.channels:
            return 0
        nu, nv, ns, nt = self.shape
        return nu * nv * (((ns - 1) * nt + ns * (nt - 1)) * SILHOUETTE_HALVINGS
                          + (ns - 1) * (nt - 1) * SILHOUETTE_FIT_POINTS ** 2)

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
                # Likewise the silhouette values' (fitted to the scene's
                # signs since issue 15's a0edge): old files are rebuilt.
                **({"silhouette_fit": SILHOUETTE_FIT_POINTS} if "silhouette" in self.channels
                   else {}),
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
            lines.append(f"  {c:<10} {_channel_format(c, self.hdr):<22} {b * mb:10.3f} MB")
        lines.append(f"  total      {'':<22} {self.total_bytes * mb:10.3f} MB (uncompressed)")
        lines.append(f"build memory: about {self.build_bytes * mb:.3f} MB "
                     f"(channels + {self.chunk_rays} lines per chunk)")
        if "silhouette" in self.channels:
            lines.append(f"silhouette: {SILHOUETTE_HALVINGS} more lines per st pair of a hit "
                         f"and an empty sample, {SILHOUETTE_FIT_POINTS ** 2} per st cell "
                         f"between them (at most {self.silhouette_rays_max:,}; "
                         f"edges only, typically a few % of that)")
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
            "object": "int16 (-1 empty)", "silhouette": "float16 (st samples)"}[c]


def plan_lightfield(twoplane: TwoPlane, materials, capture_lights, *, methods,
                    prefilter: int = 1, hdr: bool = False, ambient=(0.0, 0.0, 0.0),
                    background=(0.0, 0.0, 0.0), extra_channels=(), depth_tolerance=None,
                    scene_size: float = 1.0, neutral: Material = NEUTRAL,
                    silhouette: bool = True) -> LightFieldPlan:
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
    silhouette : with depth, also store the ``silhouette`` channel (the
        ``depth`` reconstruction's coverage; without it, it is estimated at
        render time).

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
    if silhouette and "depth" in want:
        want.add("silhouette")
    if "silhouette" in want:  # distances to the edges of the depth channel's surface
        want.add("depth")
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


def plan_from_scene(scene, methods=None, *, parameterization=None, reconstruction=None
                    ) -> LightFieldPlan:
    """The plan of a loaded :class:`vizlf.scene.Scene`.

    Reads ``scene.fields["lightfield"]``: ``methods`` (list), ``prefilter``
    (k), ``hdr`` (bool), ``parameterization`` (index or name),
    ``extra_channels`` (list), ``depth_tolerance`` (relative to the scene's
    diagonal), ``neutral`` (a table with ``color``, ``ka``, ``kd``, ``ks``,
    ``e``), ``reconstruction`` (the ``depth`` reconstruction adds the
    depth channel) and ``silhouette`` (bool, default true: store the
    silhouette channel with depth).  ``methods`` and ``reconstruction`` given here replace
    the scene's.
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
        extra_channels=tuple(cfg.get("extra_channels", ()))
        + (("depth",) if (reconstruction or scene_reconstruction(scene)) == "depth" else ()),
        depth_tolerance=None if rel_tol is None else float(rel_tol) * size,
        scene_size=size, neutral=neutral, silhouette=bool(cfg.get("silhouette", True)))


def scene_reconstruction(scene) -> str:
    """The scene's ``fields.lightfield.reconstruction`` (default ``thesis``)."""
    return (getattr(scene, "fields", {}).get("lightfield", {}) or {}).get("reconstruction",
                                                                           "thesis")


def scene_normal_fit(scene) -> str:
    """The scene's ``fields.lightfield.normal_fit`` (default ``diagonal``)."""
    return (getattr(scene, "fields", {}).get("lightfield", {}) or {}).get("normal_fit",
                                                                           "diagonal")


def scene_st_kernel(scene) -> str:
    """The scene's ``fields.lightfield.st_kernel`` (default ``bilinear``)."""
    return (getattr(scene, "fields", {}).get("lightfield", {}) or {}).get("st_kernel",
                                                                           "bilinear")


def scene_focal_depth(scene, lf, reconstruction: str, focal_depth=None) -> float | None:
    """The focal depth reconstruction ``reconstruction`` of ``lf`` uses:
    ``focal_depth`` when given; else, for ``focal``/``depth`` on a field
    without a depth channel to take it from, Chai et al.'s ``z_opt`` of the
    scene's bounding box (:mod:`vizlf.lightfield.sampling`); else None (the
    reconstruction's own default)."""
    from vizlf.lightfield.sampling import box_depth_range, optimal_focal_depth, slab_distance

    if reconstruction == "thesis" or lf.has("depth") or focal_depth is not None:
        return focal_depth
    z0, z1 = box_depth_range(lf.twoplane, *scene_bounds(scene))
    # A box reaching the uv plane has no optimal depth: focus on st (the
    # thesis's implicit focal plane).
    return optimal_focal_depth(z0, z1) if z0 > 0 else slab_distance(lf.twoplane)


def scene_recon(scene, lf, name: str | None = None, focal_depth=None, st_kernel=None):
    """The :class:`~vizlf.lightfield.resampling.Recon` of reconstruction
    ``name`` and ``st_kernel`` (default the scene's) for ``lf``, with
    :func:`scene_focal_depth`."""
    from vizlf.lightfield.resampling import reconstruction

    name = name or scene_reconstruction(scene)
    return reconstruction(lf, name, scene_focal_depth(scene, lf, name, focal_depth),
                          st_kernel or scene_st_kernel(scene))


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


def depth_threshold_of(scene, fraction) -> float | None:
    """The depth threshold in world units (what
    :class:`vizlf.relighting.RelightOptions` takes) of a threshold given as a
    fraction of the scene's size, as every user-facing control gives it (the
    CLI's ``--depth-threshold``, ``bench relight --options thr=``, sweeps,
    the viewer's spin box).  ``None`` or 0 means no rejection: 0 is the
    viewer's "off"."""
    if fraction is None or fraction == 0:
        return None
    return check_positive("depth_threshold", fraction, error=VizlfError) * scene_size(scene)
