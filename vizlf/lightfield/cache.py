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
                             memory_limit: float = DEFAULT_MEMORY_LIMIT_MIB * 2**20,
                             builder=None):
    """Reuse the stored field of this plan or build and store it.

    The plan's parameters are part of the hash, so another prefilter or
    another method set rebuilds.  ``builder`` takes :func:`build_lightfield`'s
    arguments and returns the same field (default :func:`build_lightfield`;
    the distributed build, :func:`vizlf.distributed.lightfield_builder`,
    which writes the field chunk by chunk and may leave it on disk: the
    returned field then has no channels).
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
        # A builder that wrote the field chunk by chunk hands over its writer.
        staged = getattr(builder, "writer", None)
        return (lf.channels if staged is None else staged), lf.params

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
    # Not read back (the builder's choice): the field without its channels.
    lf = LightField(twoplane_from_dict(params["twoplane"]), arrays or {}, params)
    lf.build_seconds = seconds["build"]
    return lf, report, built


def lightfield_key(plan: LightFieldPlan, scene_hash: str) -> str:
    """The inputs of a light field: the scene and the plan's parameters."""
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
                                       scene_hash=lightfield_key(plan, scene.hash))
        return LightField(_stored_twoplane(path, arrays, params), arrays, params)
    except FieldFileError:
        return None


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
