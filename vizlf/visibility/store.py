"""Storing visibility fields (through :mod:`vizlf.store`) and a scene's
field, reused from its file or built."""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vizlf import store
from vizlf.errors import FieldFileError
from vizlf.geometry.twoplane import TwoPlane
from vizlf.vocabulary import VARIANTS, check_choice
from vizlf.visibility import build as _build
from vizlf.visibility.build import Adaptive, BuildStats, estimate_build, estimate_complete
from vizlf.visibility.field import (BuildEstimate, CellSets, VisibilityError, VisibilityField,
                                    _check_nmax)

KIND = "visibility"


def field_params(fields: Sequence, stats: BuildStats | None = None,
                 adaptive: Adaptive | None = None) -> dict:
    """JSON-able parameters that identify a set of fields (and, for the
    complete variant, the adaptive settings and what the build did)."""
    f0 = fields[0]
    out = {"nmax": f0.nmax, "sub_uv": f0.sub_uv, "sub_st": f0.sub_st,
           "variant": f0.variant,
           "parameterizations": [{"name": f.parameterization.name,
                                  "shape": list(f.parameterization.shape)}
                                 for f in fields]}
    if f0.variant == "complete":
        out["adaptive"] = dataclasses.asdict(adaptive or Adaptive())
        if stats is not None:
            out["stats"] = dataclasses.asdict(stats)
    return out


def field_arrays(fields: Sequence) -> dict[str, np.ndarray]:
    """The arrays stored for a set of fields: ``cells_<i>``, ``counts_<i>``
    (thesis), ``offsets_<i>``, ``ids_<i>``, ``counts_<i>``, ``lines_<i>``
    (complete)."""
    arrays = {}
    for i, f in enumerate(fields):
        if f.variant == "complete":
            arrays.update({f"offsets_{i}": f.offsets, f"ids_{i}": f.ids,
                           f"counts_{i}": f.counts, f"lines_{i}": f.lines})
        else:
            arrays[f"cells_{i}"] = f.cells
            arrays[f"counts_{i}"] = f.counts
    return arrays


def _expect(path, i: int, name: str, a, dtype, shape=None) -> np.ndarray:
    if a is None:
        raise FieldFileError(f"{path}: missing the arrays of parameterization {i}")
    if a.dtype != dtype or a.ndim != 1 or (shape is not None and a.shape != shape):
        want = f"shape {shape} " if shape is not None else ""
        raise FieldFileError(f"{path}: array {name}_{i} has shape {a.shape} {a.dtype}, "
                             f"expected {want}{np.dtype(dtype)}")
    return a


def _cell_sets(path, arrays: dict, i: int, p: TwoPlane, params: dict) -> CellSets:
    n = p.n_samples
    offsets = _expect(path, i, "offsets", arrays.get(f"offsets_{i}"), np.int64, (n + 1,))
    ids = _expect(path, i, "ids", arrays.get(f"ids_{i}"), np.int32)
    counts = _expect(path, i, "counts", arrays.get(f"counts_{i}"), np.uint16, ids.shape)
    lines = _expect(path, i, "lines", arrays.get(f"lines_{i}"), np.uint16, (n,))
    # Checksums catch damage; these catch a consistent but foreign layout,
    # which the compiled lookup would read out of bounds.
    if offsets[0] != 0 or offsets[-1] != len(ids) or np.any(np.diff(offsets) < 0):
        raise FieldFileError(f"{path}: offsets_{i} are not the row starts of ids_{i}")
    if ids.size and int(ids.min()) < 0:
        raise FieldFileError(f"{path}: ids_{i} holds negative cell ids")
    return CellSets(p, offsets, ids, counts, lines, int(params["sub_uv"]),
                    int(params["sub_st"]))


def fields_from_arrays(path, arrays: dict, params: dict,
                       parameterizations: Sequence[TwoPlane]) -> list:
    """Rebuild fields from stored arrays, checking they fit the parameterizations."""
    stored = params.get("parameterizations", [])
    if len(stored) != len(parameterizations):
        raise FieldFileError(f"{path}: holds {len(stored)} parameterizations, the scene "
                             f"has {len(parameterizations)}")
    variant = params.get("variant", "thesis")
    fields = []
    for i, p in enumerate(parameterizations):
        if variant == "complete":
            fields.append(_cell_sets(path, arrays, i, p, params))
            continue
        cells, counts = arrays.get(f"cells_{i}"), arrays.get(f"counts_{i}")
        if cells is None or counts is None:
            raise FieldFileError(f"{path}: missing the arrays of parameterization {i}")
        if (cells.ndim != 5 or cells.shape[:4] != p.shape or cells.shape != counts.shape
                or cells.dtype != np.int32 or counts.dtype != np.uint16):
            raise FieldFileError(f"{path}: arrays of parameterization {i} have shape "
                                 f"{cells.shape} {cells.dtype}, expected {p.shape} + "
                                 f"(nmax,) int32")
        fields.append(VisibilityField(p, cells, counts, int(params["sub_uv"]),
                                      int(params["sub_st"])))
    return fields


def save_visibility(path, fields: Sequence[VisibilityField], scene_hash: str):
    """Save fields with :func:`vizlf.store.save_field`; returns its report."""
    return store.save_field(path, field_arrays(fields), kind=KIND,
                            params=field_params(fields), scene_hash=scene_hash)


def load_visibility(path, parameterizations: Sequence[TwoPlane], scene_hash: str
                    ) -> list[VisibilityField]:
    """Load fields saved by :func:`save_visibility` for these parameterizations.

    Raises FieldFileError if the file is missing, corrupted, stale (another
    scene hash) or does not match the parameterizations.
    """
    arrays, params, _ = store.load_field(path, kind=KIND, scene_hash=scene_hash)
    return fields_from_arrays(path, arrays, params, parameterizations)


# --------------------------------------------------------------------------
# A scene's visibility field, reused from its file or built.

DEFAULTS = {"nmax": 1, "supersampling": (3, 3), "filters": ("none",), "ratio": 1,
            "memory_limit_mib": 2048.0, "variant": "thesis", "adaptive": {}}


def scene_settings(scene) -> dict:
    """The scene's ``[fields.visibility]`` values, defaults filled in."""
    return {**DEFAULTS, **dict(scene.fields.get("visibility", {}))}


def default_field_path(scene, variant: str | None = None, nmax: int | None = None) -> Path:
    """The cache entry of the scene's own field (:func:`vizlf.store.cache_entry`,
    kind ``visibility``), keyed by the scene hash and the build settings
    (``variant``, ``nmax``: the scene's unless given), as
    :func:`scene_visibility` builds it."""
    cfg = scene_settings(scene)
    variant = cfg["variant"] if variant is None else variant
    nmax = cfg["nmax"] if nmax is None else _check_nmax(nmax)
    key, _ = _field_key(scene, cfg, variant, nmax, list(scene.parameterizations), True)
    return store.cache_entry(KIND, key, scene.name)


def _field_key(scene, cfg: dict, variant: str, nmax: int, params: list, own: bool):
    """``(key, adaptive)``: the hash of a field's inputs and, for the complete
    variant, its adaptive settings."""
    sub_uv, sub_st = (int(k) for k in cfg["supersampling"])
    if variant == "complete":
        adaptive = Adaptive(**dict(cfg["adaptive"])).checked()
        return field_hash(scene.hash, 0, sub_uv, sub_st,
                          f"|complete|{sorted(dataclasses.asdict(adaptive).items())}"
                          f"|{_slabs_digest(params)}"), adaptive
    return field_hash(scene.hash, nmax, sub_uv, sub_st,
                      "" if own else f"|{_slabs_digest(params)}"), None


def field_hash(scene_hash: str, nmax: int, sub_uv: int, sub_st: int, extra: str = "") -> str:
    """The inputs of a field: the scene and the build settings (``extra``:
    the complete variant's settings and slabs)."""
    text = f"{scene_hash}|visibility|nmax={nmax}|sub={sub_uv}x{sub_st}{extra}"
    return hashlib.sha256(text.encode()).hexdigest()


def _slabs_digest(parameterizations: Sequence[TwoPlane]) -> str:
    h = hashlib.sha256()
    for p in parameterizations:
        for r in (p.uv, p.st):
            h.update(np.concatenate([r.centre, r.normal, r.up, [r.width, r.height],
                                     r.resolution]).astype("<f8").tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class SceneField:
    """A scene's fields and how they were obtained.

    Attributes
    ----------
    fields : list of VisibilityField (thesis) or CellSets (complete), one
        per parameterization.
    report : vizlf.store.StoreReport of the read or the write (sizes, ratio).
    built : whether the field was built now (else reused from the file).
    build_seconds : build time (0 when reused).
    estimate : BuildEstimate of a build with these settings (for the
        complete variant, its upper bounds).
    path : the field file.
    stats : BuildStats of the complete variant's build (stored with it), else
        None.
    """

    fields: list
    report: object
    built: bool
    build_seconds: float
    estimate: BuildEstimate
    path: object
    stats: BuildStats | None = None

    @property
    def variant(self) -> str:
        return self.fields[0].variant

    @property
    def rays(self) -> int:
        return self.stats.rays if self.stats is not None else self.estimate.rays

    @property
    def rays_per_second(self) -> float:
        return self.rays / self.build_seconds if self.build_seconds > 0 else 0.0


def scene_visibility(scene, caster, scene_cells, *, nmax: int | None = None,
                     variant: str | None = None, parameterizations=None,
                     path=None, rebuild: bool = False,
                     progress: Callable[[int, int], None] | None = None,
                     builder=None, batch_rays: int = 1 << 20) -> SceneField:
    """Load the scene's visibility field from ``path``, or build and save it.

    ``variant`` (default the scene's ``fields.visibility.variant``):
    ``thesis`` builds :func:`build_visibility` with ``nmax``; ``complete``
    builds :func:`build_complete` with the scene's ``adaptive`` settings
    (``nmax`` is then a lookup-time cap, not a build input).
    ``parameterizations`` replaces the scene's (fitted slabs, for example).
    A file built for other inputs (scene, variant, nmax, supersampling,
    adaptive settings, slabs) is stale and rebuilt; a truncated or corrupted
    one too.  The scene's ``memory_limit_mib`` bounds the build.
    ``builder`` has :func:`build_visibility` and :func:`build_complete` with
    their arguments and results (default :mod:`vizlf.visibility.build`
    itself; the distributed build, :class:`vizlf.distributed.visibility_builder`,
    which writes the field chunk by chunk and may leave it on disk: the
    fields are then its :class:`~vizlf.distributed.StagedField`
    descriptions).
    """
    cfg = scene_settings(scene)
    variant = cfg["variant"] if variant is None else variant
    check_choice("variant", variant, VARIANTS, error=VisibilityError)
    nmax = cfg["nmax"] if nmax is None else _check_nmax(nmax)
    sub_uv, sub_st = (int(k) for k in cfg["supersampling"])
    own = parameterizations is None
    params = list(scene.parameterizations if own else parameterizations)
    limit = float(cfg["memory_limit_mib"]) * 2**20
    timing = {"seconds": 0.0}
    key, adaptive = _field_key(scene, cfg, variant, nmax, params, own)
    path = Path(path) if path is not None else store.cache_entry(KIND, key, scene.name)
    est = (estimate_complete(params, sub_uv, sub_st, adaptive) if variant == "complete"
           else estimate_build(params, nmax, sub_uv, sub_st))

    made = {}

    def build():
        t0 = time.perf_counter()
        b = builder or _build
        if variant == "complete":
            fields, stats = b.build_complete(caster, scene_cells, params, sub_uv=sub_uv,
                                             sub_st=sub_st, adaptive=adaptive,
                                             memory_limit=limit, progress=progress)
        else:
            fields, stats = b.build_visibility(caster, scene_cells, params, nmax=nmax,
                                               sub_uv=sub_uv, sub_st=sub_st,
                                               memory_limit=limit, progress=progress,
                                               batch_rays=batch_rays), None
        timing["seconds"] = time.perf_counter() - t0
        made["fields"] = fields
        out = field_params(fields, stats, adaptive if variant == "complete" else None)
        out["build_seconds"] = timing["seconds"]
        # A builder that wrote the field chunk by chunk hands over its writer.
        staged = getattr(b, "writer", None)
        return (field_arrays(fields) if staged is None else staged), out

    arrays, stored_params, report, built = store.load_or_build(
        path, kind=KIND, scene_hash=key, build=build, rebuild=rebuild)
    # Not read back (the builder's choice): the fields' descriptions.
    fields = made["fields"] if arrays is None else \
        fields_from_arrays(path, arrays, stored_params, params)
    stats = None
    if "stats" in stored_params:
        st = dict(stored_params["stats"])
        stats = BuildStats(int(st["rays"]), int(st["samples"]),
                           tuple(int(x) for x in st["new_cells_per_round"]),
                           int(st["lines_histogram_max"]))
    return SceneField(fields, report, built, timing["seconds"], est, path, stats)
