"""The one way from a scene to its machinery: meshes, cell grids, the Embree
caster and the stored fields.

The CLI, the viewer, the benchmarks, the sweeps and the Python API all hold
a :class:`Session`, so that one scene gets one triangle numbering, one cell
grid, one caster and the same field files whoever asks: ``vizlf build cows``
followed by ``vizlf snapshot cows`` builds nothing the second time.

Fields come from the store (content-keyed cache entries: the scene's hash and
the field's parameters), built when missing or stale, within the scene's
memory limits, and are kept in memory for the session's lifetime.  Every
method is safe to call from several threads (the viewer builds on a worker
thread while its GUI thread asks what is ready): each resource is built once,
under its own lock.

>>> import vizlf
>>> session = vizlf.Session.open("sphere")
>>> session.scene.name
'sphere'
>>> session.wants("lightfield"), session.wants("visibility")
(True, False)
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping

import numpy as np

from vizlf.errors import VizlfError
from vizlf.vocabulary import FIELD_KINDS, check_choice

Progress = Callable[[int, int], None]


class Session:
    """A scene and everything derived from it, built lazily and once.

    Parameters
    ----------
    scene : vizlf.scene.Scene
    threads : Embree/numba threads of the caster (default: all cores);
        benchmarks pin it.
    """

    def __init__(self, scene, *, threads: int | None = None):
        self.scene = scene
        self.threads = threads
        self._lock = threading.RLock()
        self._locks: dict[object, threading.Lock] = {}
        self._visibility: dict[int, object] = {}
        self._lightfields: dict[str, tuple] = {}
        self._cells = None
        self._caster = None

    @classmethod
    def open(cls, source, overrides: Mapping | None = None) -> Session:
        """A session on a bundled scene name or a scene file (``.toml``),
        with ``--set``-style ``overrides`` (``{"objects[0].decimate": 2000}``)."""
        from vizlf.scene import load_scene

        return cls(load_scene(source, overrides))

    def __repr__(self) -> str:
        return (f"Session({self.scene.name!r}, {len(self.scene.objects)} objects, "
                f"{self.scene.n_triangles:,} triangles)")

    def _guard(self, key) -> threading.Lock:
        with self._lock:
            return self._locks.setdefault(key, threading.Lock())

    # -- geometry ------------------------------------------------------------
    @property
    def meshes(self) -> list:
        return self.scene.meshes

    @property
    def cells(self):
        """The scene's :class:`vizlf.geometry.cellgrid.SceneCells` (its
        triangle numbering, :func:`vizlf.geometry.mesh.triangle_base`, is the
        one every consumer uses)."""
        with self._guard("cells"):
            if self._cells is None:
                self._cells = self.scene.build_cells()
        return self._cells

    @property
    def caster(self):
        """One :class:`vizlf.geometry.raycast.RayCaster` over every object."""
        from vizlf.geometry.raycast import RayCaster

        with self._guard("caster"):
            if self._caster is None:
                self._caster = RayCaster(self.meshes, threads=self.threads)
        return self._caster

    def share_geometry(self, other: Session) -> bool:
        """Take ``other``'s cell grids and caster (those it has built) when
        both scenes hold the same geometry: the same meshes, cell grids and
        cell-grid mode, and the caster the same threads.  A sweep's points
        differ in slabs and field settings, not in geometry, and a large
        scene's cells take minutes to build.  Returns whether they were
        taken (nothing is taken from a scene with other geometry)."""
        a, b = self.scene, other.scene
        same = (a.cell_grid == b.cell_grid and tuple(a.scene_grid) == tuple(b.scene_grid)
                and len(a.objects) == len(b.objects)
                and all(tuple(x.grid) == tuple(y.grid) and (x.mesh is y.mesh or (
                    np.array_equal(x.mesh.vertices, y.mesh.vertices)
                    and np.array_equal(x.mesh.faces, y.mesh.faces)))
                        for x, y in zip(a.objects, b.objects)))
        if not same:
            return False
        with self._lock:
            if self._cells is None:
                self._cells = other._cells
            if self._caster is None and self.threads == other.threads:
                self._caster = other._caster
        return True

    # -- what the scene asks for --------------------------------------------
    def wants(self, kind: str) -> bool:
        """Whether the scene file asks for the field ``kind`` (its
        ``[fields.visibility]`` / ``[fields.lightfield]`` table)."""
        check_choice("kind", kind, FIELD_KINDS)
        return kind in self.scene.fields

    def settings(self, kind: str) -> dict:
        """The scene's validated settings of field ``kind`` with the
        defaults filled in (n_max, filters, ratio, methods, ...)."""
        check_choice("kind", kind, FIELD_KINDS)
        if kind == "visibility":
            from vizlf.visibility import scene_settings
            return scene_settings(self.scene)
        return dict(self.scene.fields.get("lightfield", {}) or {})

    # -- fields ----------------------------------------------------------------
    def visibility(self, nmax: int | None = None, *, variant: str | None = None,
                   parameterizations=None, path=None, rebuild: bool = False,
                   progress: Progress | None = None, batch_rays: int = 1 << 20,
                   builder=None):
        """The scene's visibility fields (one per parameterization) as a
        :class:`vizlf.visibility.SceneField`: from memory, else from the
        store, else built within ``fields.visibility.memory_limit_mib`` and
        stored.

        ``variant`` and ``nmax`` default to the scene's; a thesis field held
        with a larger ``nmax`` is truncated rather than rebuilt (a complete
        field holds every cell; ``nmax`` caps its lookup, not its build).
        ``parameterizations`` replaces the scene's slabs (fitted ones).
        ``progress(done, total)`` may raise to cancel a build (nothing is
        stored then); a small ``batch_rays`` calls it more often (a quicker
        cancel).  ``builder`` builds elsewhere
        (:func:`vizlf.distributed.visibility_builder`: on a Dask cluster,
        whose workers make their own casters).
        """
        from vizlf import visibility as V

        cfg = self.settings("visibility")
        variant = cfg["variant"] if variant is None else variant
        want = cfg["nmax"] if nmax is None else nmax
        keep = path is None and parameterizations is None
        with self._guard("visibility"):
            if not rebuild and keep:
                held = self.cached_visibility(want, variant)
                if held is not None:
                    return held
            caster = None if builder is not None else self.caster
            sf = V.scene_visibility(self.scene, caster, self.cells, nmax=want,
                                    variant=variant, parameterizations=parameterizations,
                                    path=path, rebuild=rebuild, progress=progress,
                                    batch_rays=batch_rays, builder=builder)
            if keep:
                with self._lock:
                    self._visibility[variant, sf.fields[0].nmax] = sf
            return sf

    def cached_visibility(self, nmax: int, variant: str = "thesis"):
        """The visibility field held in memory for ``nmax`` (a thesis field
        held with a larger one is truncated), or None; never builds or reads
        a file."""
        with self._lock:
            have = sorted(k for v, k in self._visibility if v == variant and k >= nmax)
            if not have:
                return None
            sf = self._visibility[variant, have[0]]
        if have[0] == nmax or variant != "thesis":
            return sf
        from dataclasses import replace
        return replace(sf, fields=[f.truncated(nmax) for f in sf.fields])

    def lightfield_plan(self, methods=None, parameterization=None):
        """The :class:`vizlf.lightfield.LightFieldPlan` of the scene's light
        field (its methods and parameterization unless given)."""
        from vizlf.lightfield import plan_from_scene

        return plan_from_scene(self.scene, methods, parameterization=parameterization)

    def lightfield(self, methods=None, parameterization=None, *, plan=None, path=None,
                   rebuild: bool = False, progress: Progress | None = None, builder=None):
        """The light field of ``plan`` (default: the scene's methods and
        parameterization): from memory, the store, or built within
        ``fields.lightfield.memory_limit_mib`` and stored.

        Returns ``(LightField, StoreReport, built)``; ``built`` is False when
        the field came from memory or from its file.  ``builder`` builds
        elsewhere (:func:`vizlf.distributed.lightfield_builder`).
        """
        import json

        from vizlf.lightfield import scene_lightfield

        plan = self.lightfield_plan(methods, parameterization) if plan is None else plan
        key = json.dumps(plan.params(), sort_keys=True, default=str)
        with self._guard(("lightfield", key)):
            if not rebuild and path is None:
                with self._lock:
                    held = self._lightfields.get(key)
                if held is not None:
                    return held[0], held[1], False
            lf, report, built = scene_lightfield(self.scene, plan, path=path,
                                                 rebuild=rebuild, progress=progress,
                                                 builder=builder)
            with self._lock:
                self._lightfields[key] = (lf, report)
            return lf, report, built

    def cached_lightfield(self, methods=None, parameterization=None):
        """The light field held in memory for that plan, or None."""
        import json

        key = json.dumps(self.lightfield_plan(methods, parameterization).params(),
                         sort_keys=True, default=str)
        with self._lock:
            held = self._lightfields.get(key)
        return None if held is None else held[0]

    def require(self, kind: str) -> None:
        """Refuse, in one line, a technique the scene did not ask for."""
        if not self.wants(kind):
            raise VizlfError(f"{self.scene.path}: the scene has no [fields.{kind}] table, "
                             f"so it builds no {kind} field")
