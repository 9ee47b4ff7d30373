"""Storing visibility fields (through :mod:`vizlf.store`) and a scene's
field, reused from its file or built."""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vizlf import store
from vizlf.errors import FieldFileError
from vizlf.geometry.mesh import cache_dir
from vizlf.geometry.twoplane import TwoPlane
from vizlf.visibility.build import build_visibility, estimate_build
from vizlf.visibility.field import BuildEstimate, VisibilityField, _check_nmax

KIND = "visibility"


def field_params(fields: Sequence[VisibilityField]) -> dict:
    """JSON-able parameters that identify a set of fields."""
    return {"nmax": fields[0].nmax, "sub_uv": fields[0].sub_uv,
            "sub_st": fields[0].sub_st,
            "parameterizations": [{"name": f.parameterization.name,
                                   "shape": list(f.parameterization.shape)}
                                  for f in fields]}


def field_arrays(fields: Sequence[VisibilityField]) -> dict[str, np.ndarray]:
    """The arrays stored for a set of fields: ``cells_<i>``, ``counts_<i>``."""
    arrays = {}
    for i, f in enumerate(fields):
        arrays[f"cells_{i}"] = f.cells
        arrays[f"counts_{i}"] = f.counts
    return arrays


def fields_from_arrays(path, arrays: dict, params: dict,
                       parameterizations: Sequence[TwoPlane]) -> list[VisibilityField]:
    """Rebuild fields from stored arrays, checking they fit the parameterizations."""
    stored = params.get("parameterizations", [])
    if len(stored) != len(parameterizations):
        raise FieldFileError(f"{path}: holds {len(stored)} parameterizations, the scene "
                             f"has {len(parameterizations)}")
    fields = []
    for i, p in enumerate(parameterizations):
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
            "memory_limit_mib": 2048.0}


def scene_settings(scene) -> dict:
    """The scene's ``[fields.visibility]`` values, defaults filled in."""
    return {**DEFAULTS, **dict(scene.fields.get("visibility", {}))}


def default_field_path(scene) -> Path:
    """``<vizlf cache>/fields/<scene name>-visibility.zarr``."""
    return cache_dir() / "fields" / f"{scene.name}-visibility.zarr"


def field_hash(scene_hash: str, nmax: int, sub_uv: int, sub_st: int) -> str:
    """The inputs of a field: the scene and the build settings."""
    text = f"{scene_hash}|visibility|nmax={nmax}|sub={sub_uv}x{sub_st}"
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class SceneField:
    """A scene's fields and how they were obtained.

    Attributes
    ----------
    fields : list of VisibilityField, one per parameterization.
    report : vizlf.store.StoreReport of the read or the write (sizes, ratio).
    built : whether the field was built now (else reused from the file).
    build_seconds : build time (0 when reused).
    estimate : BuildEstimate of a build with these settings.
    path : the field file.
    """

    fields: list
    report: object
    built: bool
    build_seconds: float
    estimate: BuildEstimate
    path: object

    @property
    def rays_per_second(self) -> float:
        return self.estimate.rays / self.build_seconds if self.build_seconds > 0 else 0.0


def scene_visibility(scene, caster, scene_cells, *, nmax: int | None = None,
                     path=None, rebuild: bool = False,
                     progress: Callable[[int, int], None] | None = None,
                     batch_rays: int = 1 << 20) -> SceneField:
    """Load the scene's visibility field from ``path``, or build and save it.

    A file built for other inputs (scene, nmax, supersampling) is stale and
    rebuilt; a truncated or corrupted one too.  The scene's
    ``memory_limit_mib`` bounds the build.
    """
    cfg = scene_settings(scene)
    nmax = cfg["nmax"] if nmax is None else _check_nmax(nmax)
    sub_uv, sub_st = (int(k) for k in cfg["supersampling"])
    params = list(scene.parameterizations)
    path = Path(path) if path is not None else default_field_path(scene)
    est = estimate_build(params, nmax, sub_uv, sub_st)
    timing = {"seconds": 0.0}

    def build():
        t0 = time.perf_counter()
        fields = build_visibility(caster, scene_cells, params, nmax=nmax, sub_uv=sub_uv,
                                  sub_st=sub_st,
                                  memory_limit=float(cfg["memory_limit_mib"]) * 2**20,
                                  progress=progress, batch_rays=batch_rays)
        timing["seconds"] = time.perf_counter() - t0
        return field_arrays(fields), field_params(fields)

    arrays, stored_params, report, built = store.load_or_build(
        path, kind=KIND, scene_hash=field_hash(scene.hash, nmax, sub_uv, sub_st),
        build=build, rebuild=rebuild)
    fields = fields_from_arrays(path, arrays, stored_params, params)
    return SceneField(fields, report, built, timing["seconds"], est, path)
