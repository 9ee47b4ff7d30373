"""Light fields kept in the vizlf cache (:mod:`vizlf.store`): reused while the
scene and the plan are unchanged, rebuilt otherwise."""

from __future__ import annotations

from pathlib import Path

from vizlf._validation import check_positive
from vizlf.errors import FieldFileError, SceneError
from vizlf.lightfield.build import build_lightfield
from vizlf.lightfield.field import LightField, _stored_twoplane, twoplane_from_dict
from vizlf.lightfield.plan import DEFAULT_MEMORY_LIMIT_MIB, LightFieldPlan, plan_from_scene


def load_or_build_lightfield(plan: LightFieldPlan, meshes, path, scene_hash: str, *,
                             rebuild: bool = False, progress=None,
                             memory_limit: float = DEFAULT_MEMORY_LIMIT_MIB * 2**20):
    """Reuse the stored field of this plan or build and store it.

    The plan's parameters are part of the hash, so another prefilter or
    another method set rebuilds.  Returns ``(LightField, StoreReport, built)``.
    """
    import json

    from vizlf.store import load_or_build

    key = _cache_key(plan, scene_hash)

    seconds = {"build": 0.0}

    def build():
        lf = build_lightfield(plan, meshes, progress=progress, memory_limit=memory_limit)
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


def _cache_key(plan: LightFieldPlan, scene_hash: str) -> str:
    import hashlib
    import json

    return hashlib.sha256((scene_hash + json.dumps(plan.params(), sort_keys=True)
                           ).encode()).hexdigest()[:32]


def stored_lightfield(scene, plan: LightFieldPlan, path=None) -> LightField | None:
    """The field of ``plan`` if it is already stored and valid, else None
    (nothing is built, nothing is written)."""
    from vizlf.store import load_field

    path = default_lightfield_path(scene, plan) if path is None else path
    if not Path(path).exists():
        return None
    try:
        arrays, params, _ = load_field(path, kind="lightfield",
                                       scene_hash=_cache_key(plan, scene.hash))
        return LightField(_stored_twoplane(path, arrays, params), arrays, params)
    except FieldFileError:
        return None


def default_lightfield_path(scene, plan: LightFieldPlan):
    """``<vizlf cache>/fields/<scene>-lightfield-<methods>.zarr``."""
    from vizlf.geometry.mesh import cache_dir
    tag = "-".join(m.replace(".", "") for m in plan.methods)
    return cache_dir() / "fields" / f"{scene.name}-lightfield-{plan.twoplane.name}-{tag}.zarr"


def scene_lightfield(scene, plan: LightFieldPlan | None = None, *, path=None,
                     rebuild: bool = False, progress=None):
    """The scene's light field of ``plan`` (default: the scene's own plan),
    reused from ``path`` when the scene and plan are unchanged.

    The build is bounded by the scene's ``fields.lightfield.memory_limit_mib``
    (default :data:`DEFAULT_MEMORY_LIMIT_MIB`).

    Returns ``(LightField, StoreReport, built)``.
    """
    plan = plan_from_scene(scene) if plan is None else plan
    path = default_lightfield_path(scene, plan) if path is None else path
    cfg = dict(getattr(scene, "fields", {}).get("lightfield", {}) or {})
    limit = check_positive("fields.lightfield.memory_limit_mib",
                           cfg.get("memory_limit_mib", DEFAULT_MEMORY_LIMIT_MIB),
                           error=SceneError)
    return load_or_build_lightfield(plan, scene.meshes, path, scene.hash, rebuild=rebuild,
                                    progress=progress, memory_limit=limit * 2**20)
