"""Scene files (TOML): objects, 2PPs, lights, camera path, fields to build.

:func:`load_scene` reads a file, applies dotted-key overrides to the raw data,
validates every key and builds a frozen :class:`Scene`.  Every problem is a
:class:`SceneError` of one line, ``file.toml: dotted.key[0].path: expected
..., got ...``.  The format is documented key by key in
``docs/scene-format.md``.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import importlib
import inspect
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from vizlf._io import not_a_file, note_input
from vizlf.geometry import mesh as meshlib
from vizlf._validation import _show, check_int_tuple, check_positive, check_vector, parsing
from vizlf.scenes import scene_file
from vizlf.errors import GeometryError, MeshError, SceneError
from vizlf.geometry.camera import Camera
from vizlf.shading import Light, Material
from vizlf.geometry.twoplane import Rectangle, TwoPlane
from vizlf.vocabulary import (CHANNELS, FILTERS, METHODS, NORMAL_FITS, RECONSTRUCTIONS,
                              ST_KERNELS, VARIANTS)

# fields.visibility.adaptive: (minimum, maximum) of each integer setting of
# vizlf.visibility.build.Adaptive; the maxima bound the build's work.
_ADAPTIVE_KEYS = {"patience": (1, 64), "max_rounds": (1, 256), "random_lines": (0, 4096),
                  "max_lines": (1, 65535 - 6561), "max_depth": (1, 40),
                  "seed": (0, 2**63 - 1)}
KELVIN_RANGE = (1667.0, 25000.0)  # validity of the Kang 2002 CCT -> xy fit
# Every camera of the path is built up front (and linspace'd before that).
MAX_FRAMES = 100_000
# World coordinates beyond this overflow derived quantities (plane widths,
# squared distances, float32 at the Embree boundary) long before float64 does.
MAX_COORDINATE = 1e15


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object: its world-space mesh, material and cell-grid resolution."""

    name: str
    mesh: meshlib.Mesh
    material: Material
    grid: tuple[int, int, int]


@dataclass(frozen=True, eq=False)
class CameraPath:
    """An orbit or a list of keyframes, and the image size of every view.

    Orbit: ``frames`` views at ``radius`` from ``centre``; azimuth and
    elevation (degrees) go linearly from the first to the second value of
    their ranges.  Azimuth 0 looks along ``-z`` (camera on the ``+z`` side),
    positive azimuth turns towards ``+x``; elevation is towards ``up``.
    Keyframes: ``frames`` views interpolated piecewise-linearly between them
    (``frames`` = number of keyframes gives the keyframes themselves).
    """

    kind: str
    size: tuple[int, int]
    view_angle: float
    up: np.ndarray
    frames: int
    centre: np.ndarray | None = None
    radius: float | None = None
    elevation: tuple[float, float] = (0.0, 0.0)
    azimuth: tuple[float, float] = (0.0, 0.0)
    keyframes: tuple[Camera, ...] = ()

    def cameras(self) -> list[Camera]:
        """The views of the path, in order."""
        if self.kind == "orbit":
            return self._orbit()
        return self._interpolated()

    def _orbit(self) -> list[Camera]:
        up = self.up / np.linalg.norm(self.up)
        front = np.array([0.0, 0.0, 1.0]) - up[2] * up
        if np.linalg.norm(front) < 1e-6:
            front = np.array([1.0, 0.0, 0.0]) - up[0] * up
        front /= np.linalg.norm(front)
        right = np.cross(up, front)
        full_turn = abs(self.azimuth[1] - self.azimuth[0]) >= 360.0
        t = np.linspace(0.0, 1.0, self.frames, endpoint=not full_turn) \
            if self.frames > 1 else np.zeros(1)
        cams = []
        for ti in t:
            az = math.radians(self.azimuth[0] + ti * (self.azimuth[1] - self.azimuth[0]))
            el = math.radians(self.elevation[0] + ti * (self.elevation[1] - self.elevation[0]))
            offset = (math.cos(el) * (math.cos(az) * front + math.sin(az) * right)
                      + math.sin(el) * up)
            cams.append(Camera.create(self.centre + self.radius * offset, self.centre,
                                      up, self.view_angle, self.size))
        return cams

    def _interpolated(self) -> list[Camera]:
        keys = self.keyframes
        if self.frames == len(keys):
            return list(keys)
        cams = []
        for n, x in enumerate(np.linspace(0.0, len(keys) - 1, self.frames)):
            i = min(int(x), len(keys) - 2)
            w = x - i
            a, b = keys[i], keys[i + 1]
            cams.append(Camera.create((1 - w) * a.position + w * b.position,
                                      (1 - w) * a.focal_point + w * b.focal_point,
                                      (1 - w) * a.view_up + w * b.view_up,
                                      (1 - w) * a.view_angle + w * b.view_angle, self.size,
                                      name=f"camera_path frame {n} (between "
                                           f"keyframes[{i}] and keyframes[{i + 1}])"))
        return cams


@dataclass(frozen=True, eq=False)
class Scene:
    """A validated scene.  ``hash`` (sha256 hex) changes with any input value
    or mesh byte; stored fields use it to detect that they are stale.

    ``fields`` maps ``"visibility"`` and/or ``"lightfield"`` (the fields the
    scene builds) to read-only mappings of their validated parameters, with
    the defaults filled in (see ``docs/scene-format.md``).
    """

    path: Path
    name: str
    objects: tuple[SceneObject, ...]
    cell_grid: str
    scene_grid: tuple[int, int, int]
    parameterizations: tuple[TwoPlane, ...]
    lights: tuple[Light, ...]
    ambient: np.ndarray
    background: np.ndarray
    camera_path: CameraPath
    fields: Mapping[str, Mapping]
    hash: str

    def __repr__(self) -> str:
        n = len(self.parameterizations)
        fields = ", ".join(self.fields) or "none"
        return (f"Scene({self.name!r}, {len(self.objects)} objects, "
                f"{self.n_triangles:,} triangles, {n} parameterization{'s' * (n != 1)}, "
                f"fields: {fields})")

    @property
    def meshes(self) -> list[meshlib.Mesh]:
        return [o.mesh for o in self.objects]

    @property
    def n_triangles(self) -> int:
        return sum(o.mesh.n_triangles for o in self.objects)

    @property
    def bounds(self) -> np.ndarray:
        """Bounding box of all objects, ``(2, 3)``."""
        return _union_bounds(self.meshes)

    def build_cells(self):
        """The scene's :class:`vizlf.geometry.cellgrid.SceneCells`: one grid per object
        (``cell_grid = "object"``) or one over all objects (``"scene"``)."""
        from vizlf.geometry.cellgrid import SceneCells

        if self.cell_grid == "scene":
            return SceneCells(self.meshes, [self.scene_grid], mode="scene",
                              names=["scene_grid"])
        return SceneCells(self.meshes, [o.grid for o in self.objects],
                          names=[f"objects[{k}].grid" for k in range(len(self.objects))])

    def capture_lights(self) -> list[Light]:
        return [lt for lt in self.lights if lt.role == "capture"]

    def new_lights(self) -> list[Light]:
        return [lt for lt in self.lights if lt.role == "new"]

    def cameras(self) -> list[Camera]:
        return self.camera_path.cameras()

    def plot(self, camera=None, **options):
        """A pyvista plotter of the scene: meshes, uv/st planes and grids,
        camera frustum, lights, cells (:func:`vizlf.viz.api.plot_scene`;
        ``.show()`` it, inline in Jupyter)."""
        # Imported by name: the core must not depend on the viz layer.
        return importlib.import_module("vizlf.viz.api").plot_scene(self, camera, **options)


def _union_bounds(meshes) -> np.ndarray:
    b = np.stack([m.bounds for m in meshes])
    return np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])


# --------------------------------------------------------------------------
# Overrides

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[\d+\])*)")


def parse_key(key: str) -> list:
    """``"objects[1].material.kd"`` -> ``["objects", 1, "material", "kd"]``."""
    out: list = []
    for part in key.split("."):
        m = _TOKEN.fullmatch(part)
        if not m:
            raise SceneError(f"{key}: not a dotted key (expected e.g. objects[0].decimate)")
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def apply_overrides(data: dict, overrides: Mapping | None, file: str = "scene") -> dict:
    """A deep copy of ``data`` with each dotted key set to its value.

    Missing tables along the path are created; list indices must exist.
    """
    data = copy.deepcopy(data)
    for key, value in (overrides or {}).items():
        tokens = parse_key(key)
        node = data
        for depth, tok in enumerate(tokens):
            last = depth == len(tokens) - 1
            where = _format_key(tokens[:depth + 1])
            if isinstance(tok, int):
                if not isinstance(node, list):
                    raise SceneError(f"{file}: {where}: cannot index a {_kind(node)}")
                if tok >= len(node):
                    raise SceneError(f"{file}: {where}: index out of range "
                                     f"(the list has {len(node)} entries)")
            else:
                if not isinstance(node, dict):
                    raise SceneError(f"{file}: {where}: cannot set a key in a {_kind(node)}")
                if not last and tok not in node:
                    node[tok] = [] if isinstance(tokens[depth + 1], int) else {}
            if last:
                node[tok] = copy.deepcopy(value)
            else:
                node = node[tok]
    return data


def _format_key(tokens) -> str:
    s = ""
    for t in tokens:
        s += f"[{t}]" if isinstance(t, int) else (f".{t}" if s else t)
    return s


def _kind(v) -> str:
    return {dict: "table", list: "list", str: "string", bool: "boolean",
            int: "integer", float: "number"}.get(type(v), type(v).__name__)


# --------------------------------------------------------------------------
# Validation helpers: ``key`` is the dotted path; errors name file and key.

class _Reader:
    def __init__(self, file: str, base_dir: Path):
        self.file = file
        self.base_dir = base_dir

    def error(self, key: str, message: str) -> SceneError:
        return SceneError(f"{self.file}: {key}: {message}")

    def _name(self, key):
        return f"{self.file}: {key}"

    def table(self, data, key, allowed, required=()) -> dict:
        if not isinstance(data, dict):
            raise self.error(key, f"expected a table, got {_show_value(data)}")
        for k in data:
            if k not in allowed:
                raise self.error(_join(key, k), "unknown key (expected one of: "
                                 + ", ".join(allowed) + ")")
        for k in required:
            if k not in data:
                raise self.error(_join(key, k), "missing required key")
        return data

    def table_list(self, data, key) -> list:
        if not isinstance(data, list) or not all(isinstance(x, dict) for x in data):
            raise self.error(key, f"expected an array of tables ([[{key}]]), "
                             f"got {_show_value(data)}")
        return data

    def number(self, value, key, *, minimum=None, maximum=None, strict_min=False,
               strict_max=False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {_show_value(value)}")
        x = float(value)
        lo_bad = minimum is not None and (x <= minimum if strict_min else x < minimum)
        hi_bad = maximum is not None and (x >= maximum if strict_max else x > maximum)
        if lo_bad or hi_bad:
            rng = (("(" if strict_min else "[") + ("-inf" if minimum is None else f"{minimum:g}")
                   + ", " + ("inf" if maximum is None else f"{maximum:g}")
                   + (")" if strict_max or maximum is None else "]"))
            raise self.error(key, f"expected a number in {rng}, got {_show_value(value)}")
        return x

    def positive(self, value, key, *, allow_zero=False, length=False) -> float:
        """``length``: a world length, at most :data:`MAX_COORDINATE`."""
        if isinstance(value, (bool, str, list, dict)):
            word = "non-negative" if allow_zero else "positive"
            raise self.error(key, f"expected a finite {word} number, got {_show_value(value)}")
        x = check_positive(self._name(key), value, allow_zero=allow_zero, error=SceneError)
        if length:
            self._within_limit(x, key, value)
        return x

    def _within_limit(self, magnitude: float, key, value) -> None:
        if magnitude > MAX_COORDINATE:
            raise self.error(key, f"expected at most {MAX_COORDINATE:g} in magnitude (the "
                                  f"coordinate limit), got {_show_value(value)}")

    def integer(self, value, key, *, minimum=1, maximum=None) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(key, f"expected an integer >= {minimum}, got {_show_value(value)}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"expected at most {maximum:,}, got {_show_value(value)}")
        return value

    def ints(self, value, key, size, *, minimum=1) -> tuple[int, ...]:
        return check_int_tuple(self._name(key), value, size, minimum=minimum, error=SceneError)

    def position(self, value, key) -> np.ndarray:
        """A world point, each coordinate within :data:`MAX_COORDINATE`."""
        v = self.vector(value, key)
        self._within_limit(float(np.abs(v).max()), key, value)
        return v

    def vector(self, value, key, *, nonzero=False) -> np.ndarray:
        if not (isinstance(value, list) and len(value) == 3
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
            raise self.error(key, f"expected 3 numbers, got {_show_value(value)}")
        return check_vector(self._name(key), value, nonzero=nonzero, error=SceneError)

    def rgb(self, value, key) -> np.ndarray:
        v = self.vector(value, key)
        if np.any(v < 0):
            raise self.error(key, f"expected 3 non-negative numbers, got {_show_value(value)}")
        return v

    def range2(self, value, key, *, minimum=None, maximum=None) -> tuple[float, float]:
        if not (isinstance(value, list) and len(value) == 2):
            raise self.error(key, f"expected [min, max], got {_show_value(value)}")
        lo = self.number(value[0], f"{key}[0]", minimum=minimum, maximum=maximum)
        hi = self.number(value[1], f"{key}[1]", minimum=minimum, maximum=maximum)
        if lo > hi:
            raise self.error(key, f"expected min <= max, got {_show_value(value)}")
        return lo, hi

    def boolean(self, value, key) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {_show_value(value)}")
        return value

    def string(self, value, key, choices=None) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(key, f"expected a non-empty string, got {_show_value(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"expected one of {', '.join(choices)}, got {value!r}")
        return value

    def strings(self, value, key, choices=None) -> tuple[str, ...]:
        if not isinstance(value, list) or not value:
            raise self.error(key, f"expected a non-empty list of strings, "
                             f"got {_show_value(value)}")
        out = tuple(self.string(v, f"{key}[{i}]", choices) for i, v in enumerate(value))
        if len(set(out)) != len(out):
            raise self.error(key, f"expected no duplicates, got {_show_value(value)}")
        return out

    def colour(self, data, key) -> np.ndarray | None:
        """``color`` (RGB) or ``kelvin`` of table ``data``; None if neither."""
        if "color" in data and "kelvin" in data:
            raise self.error(_join(key, "kelvin"), "give either color or kelvin, not both")
        if "color" in data:
            return self.rgb(data["color"], _join(key, "color"))
        if "kelvin" in data:
            k = self.number(data["kelvin"], _join(key, "kelvin"), minimum=KELVIN_RANGE[0],
                            maximum=KELVIN_RANGE[1])
            return kelvin_to_rgb(k)
        return None


def _join(key: str, sub: str) -> str:
    return f"{key}.{sub}" if key else sub


def _show_value(v) -> str:
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, bool):
        return "true" if v else "false"
    return _show(v)


def kelvin_to_rgb(kelvin: float) -> np.ndarray:
    """Linear sRGB of a black body at ``kelvin`` (Kang 2002 CCT -> xy, then
    XYZ -> linear sRGB), clipped to >= 0 and scaled so the largest is 1."""
    import colour  # slow to import (~1 s): only when a scene uses kelvin

    xyz = colour.xy_to_XYZ(colour.CCT_to_xy(float(kelvin), method="Kang 2002"))
    rgb = np.clip(np.asarray(colour.XYZ_to_sRGB(xyz, apply_cctf_encoding=False),
                             dtype=np.float64), 0.0, None)
    return rgb / rgb.max()


# --------------------------------------------------------------------------
# Sections

_TOP_KEYS = ("name", "cell_grid", "scene_grid", "ambient", "background", "objects",
             "parameterizations", "lights", "camera_path", "fields")
_OBJECT_KEYS = ("name", "mesh", "generator", "params", "decimate", "subdivide", "centre",
                "scale", "rotate", "translate", "grid", "material")
_MATERIAL_KEYS = ("color", "kelvin", "ka", "kd", "ks", "e")


def _read_objects(r: _Reader, data, memo: dict) -> tuple[SceneObject, ...]:
    items = r.table_list(data["objects"], "objects") if "objects" in data else []
    if not items:
        raise r.error("objects", "expected at least one [[objects]] table")
    out = []
    for i, obj in enumerate(items):
        key = f"objects[{i}]"
        r.table(obj, key, _OBJECT_KEYS)
        if ("mesh" in obj) == ("generator" in obj):
            raise r.error(key, "expected exactly one of mesh or generator")
        # Every cheap check first: a typo must not wait for a decimation.
        decimate = r.integer(obj["decimate"], f"{key}.decimate") if "decimate" in obj else None
        subdivide = r.integer(obj.get("subdivide", 0), f"{key}.subdivide", minimum=0)
        if "mesh" in obj and "params" in obj:
            raise r.error(f"{key}.params", "only a generator takes params")
        name = r.string(obj["name"], f"{key}.name") if "name" in obj else None
        centre = r.boolean(obj.get("centre", False), f"{key}.centre")
        translate = r.vector(obj.get("translate", [0, 0, 0]), f"{key}.translate")
        rotate = r.vector(obj.get("rotate", [0, 0, 0]), f"{key}.rotate")
        scale = r.positive(obj.get("scale", 1.0), f"{key}.scale")
        grid = r.ints(obj.get("grid", [8, 8, 8]), f"{key}.grid", 3)
        material = _read_material(r, obj.get("material", {}), f"{key}.material")
        if "mesh" in obj:
            mesh = _load_source(r, r.string(obj["mesh"], f"{key}.mesh"), f"{key}.mesh",
                                decimate, subdivide, memo)
        else:
            mesh = _generate(r, obj, key, decimate, subdivide, memo)
        name = name or mesh.name
        _check_reach(r, key, mesh, centre=centre, scale=scale, translate=translate,
                     source="mesh" if "mesh" in obj else "params")
        if centre:
            mesh = meshlib.Mesh(mesh.vertices - mesh.bounds.mean(axis=0), mesh.faces, name)
        mesh = meshlib.transform(mesh, translate=translate, rotate=rotate, scale=scale,
                                 name=name)
        out.append(SceneObject(name, mesh, material, grid))
    names = [o.name for o in out]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise r.error(f"objects[{i}].name", f"duplicate object name {n!r}")
    return tuple(out)


def _check_reach(r, key, mesh, *, centre, scale, translate, source) -> None:
    """Refuse an object that would reach beyond :data:`MAX_COORDINATE`,
    naming the key responsible, before transforming it (which would overflow
    with a RuntimeWarning and be reported against a derived plane width)."""
    # Python floats: a product overflows to inf without a warning.
    extent = float(np.abs(mesh.vertices).max(initial=0.0))
    if extent > MAX_COORDINATE:
        raise r.error(f"{key}.{source}", f"the mesh reaches {extent:.3g}, beyond the "
                      f"coordinate limit {MAX_COORDINATE:g}")
    # Centring moves a vertex by at most the extent; rotating keeps its norm.
    reach = scale * math.sqrt(3.0) * extent * (2.0 if centre else 1.0)
    if reach > MAX_COORDINATE:
        raise r.error(f"{key}.scale", f"scaled by {scale:g}, the mesh would reach "
                      f"{reach:.3g}, beyond the coordinate limit {MAX_COORDINATE:g}")
    shift = float(np.abs(translate).max())
    if shift + reach > MAX_COORDINATE:
        raise r.error(f"{key}.translate", f"the mesh would reach {shift + reach:.3g}, "
                      f"beyond the coordinate limit {MAX_COORDINATE:g}")


def _load_source(r, source, key, decimate, subdivide, memo) -> meshlib.Mesh:
    if source.startswith("sample:"):
        target = source
    else:
        target = (r.base_dir / source)
        if not target.is_file():
            raise r.error(key, f"{source}: {not_a_file(target)}")
    memo_key = mesh_memo_key(target, decimate, subdivide)
    if memo_key not in memo:
        try:
            memo[memo_key] = meshlib.load_mesh(target, decimate=decimate, subdivide=subdivide)
        except MeshError as exc:
            raise r.error(key, str(exc)) from None
    return memo[memo_key]


def mesh_memo_key(target, decimate, subdivide) -> tuple:
    """The key of a loaded mesh in :func:`scene_from_data`'s ``memo``:
    ``target`` is the file's absolute path (or ``sample:NAME``)."""
    return ("file", str(target), decimate, subdivide)


def _generate(r, obj, key, decimate, subdivide, memo) -> meshlib.Mesh:
    gen_name = r.string(obj["generator"], f"{key}.generator", tuple(meshlib.GENERATORS))
    fn = meshlib.GENERATORS[gen_name]
    params = obj.get("params", {})
    allowed = tuple(p for p in inspect.signature(fn).parameters if p != "name")
    r.table(params, f"{key}.params", allowed)
    memo_key = ("gen", gen_name, json.dumps(params, sort_keys=True), decimate, subdivide)
    if memo_key not in memo:
        try:
            # Generator messages start with the argument name: prefix the path.
            generated = fn(**params, name=gen_name)
        except MeshError as exc:
            raise SceneError(f"{r.file}: {key}.params.{exc}") from None
        try:
            memo[memo_key] = meshlib.process(generated, decimate=decimate, subdivide=subdivide)
        except MeshError as exc:
            raise r.error(key, str(exc)) from None
    return memo[memo_key]


def _read_material(r: _Reader, data, key) -> Material:
    r.table(data, key, _MATERIAL_KEYS)
    color = r.colour(data, key)
    return Material(color=np.array([0.8, 0.8, 0.8]) if color is None else color,
                    ka=r.positive(data.get("ka", 0.1), f"{key}.ka", allow_zero=True),
                    kd=r.positive(data.get("kd", 0.7), f"{key}.kd", allow_zero=True),
                    ks=r.positive(data.get("ks", 0.0), f"{key}.ks", allow_zero=True),
                    # e = 0 is a constant highlight (shade() handles it).
                    e=r.positive(data.get("e", 20.0), f"{key}.e", allow_zero=True))


_EXPLICIT_PLANE_KEYS = ("centre", "normal", "up", "width", "height", "resolution")


def _read_parameterizations(r: _Reader, data, bounds, camera_path) -> tuple[TwoPlane, ...]:
    if "parameterizations" not in data:
        raise r.error("parameterizations", "expected at least one [[parameterizations]] table")
    raw = data["parameterizations"]
    if isinstance(raw, str):
        if raw != "auto":
            raise r.error("parameterizations", f"expected \"auto\" or [[parameterizations]] "
                          f"tables, got {raw!r}")
        raw = [{"fit": True, "name": "auto"}]
    items = r.table_list(raw, "parameterizations")
    if not items:
        raise r.error("parameterizations", "expected at least one [[parameterizations]] table")
    out = []
    for i, p in enumerate(items):
        key = f"parameterizations[{i}]"
        name = r.string(p.get("name", f"2pp{i}"), f"{key}.name")
        try:
            if "fit" in p:
                out.extend(_read_fit(r, p, key, name, bounds, camera_path))
            elif "facing" in p:
                out.append(_read_facing(r, p, key, name, bounds))
            else:
                out.append(_read_explicit(r, p, key, name))
        except GeometryError as exc:
            raise SceneError(f"{r.file}: {exc}") from None
    names = [tp.name for tp in out]
    for n in names:
        if names.count(n) > 1:
            raise r.error("parameterizations", f"two parameterizations are named {n!r}")
    return tuple(out)


def _read_fit(r, p, key, name, bounds, camera_path) -> list[TwoPlane]:
    """``fit = true``: slabs covering the camera path (vizlf.geometry.fitting)."""
    from vizlf.geometry import fitting

    r.table(p, key, ("name", "fit", "up", "margin", "uv", "st"), required=("fit",))
    if not r.boolean(p["fit"], f"{key}.fit"):
        raise r.error(f"{key}.fit", "expected true (omit the key for a facing or explicit slab)")
    uv = r.table(p.get("uv", {}), f"{key}.uv", ("samples", "spacing", "distance"))
    st = r.table(p.get("st", {}), f"{key}.st", ("samples", "spacing"))
    opts = {"samples": r.integer(st.get("samples", 16), f"{key}.st.samples",
                                 maximum=fitting.MAX_SAMPLES_PER_SIDE),
            "uv_samples": r.integer(uv.get("samples", 16), f"{key}.uv.samples",
                                    maximum=fitting.MAX_SAMPLES_PER_SIDE)}
    if "spacing" in st:
        opts["spacing"] = r.positive(st["spacing"], f"{key}.st.spacing", length=True)
    if "spacing" in uv:
        opts["uv_spacing"] = r.positive(uv["spacing"], f"{key}.uv.spacing", length=True)
    if "distance" in uv:
        opts["uv_distance"] = r.positive(uv["distance"], f"{key}.uv.distance", length=True)
    result = fitting.fit(bounds, camera_path,
                         up=r.vector(p.get("up", [0, 1, 0]), f"{key}.up", nonzero=True),
                         margin=r.positive(p.get("margin", 0.02), f"{key}.margin",
                                           allow_zero=True), name=name, **opts)
    if result.uncovered_cameras:
        raise r.error(f"{key}.fit", f"{result.uncovered_cameras} camera(s) of the camera path "
                      f"lie inside the objects' bounding box or on a face plane; no slab "
                      f"can cover them")
    return result.parameterizations


def _read_explicit(r, p, key, name) -> TwoPlane:
    r.table(p, key, ("name", "uv", "st"), required=("uv", "st"))
    planes = {}
    for plane in ("uv", "st"):
        pk = f"{key}.{plane}"
        d = r.table(p[plane], pk, _EXPLICIT_PLANE_KEYS, required=_EXPLICIT_PLANE_KEYS)
        planes[plane] = Rectangle.create(
            r.position(d["centre"], f"{pk}.centre"), r.vector(d["normal"], f"{pk}.normal",
                                                            nonzero=True),
            r.vector(d["up"], f"{pk}.up", nonzero=True),
            r.positive(d["width"], f"{pk}.width", length=True),
            r.positive(d["height"], f"{pk}.height", length=True),
            r.ints(d["resolution"], f"{pk}.resolution", 2), name=pk)
    return TwoPlane(planes["uv"], planes["st"], name)


def _read_facing(r, p, key, name, bounds) -> TwoPlane:
    r.table(p, key, ("name", "facing", "up", "margin", "uv", "st"), required=("uv", "st"))
    facing = r.vector(p["facing"], f"{key}.facing", nonzero=True)
    up = r.vector(p.get("up", [0, 1, 0]), f"{key}.up", nonzero=True)
    if np.linalg.norm(np.cross(facing / np.linalg.norm(facing), up / np.linalg.norm(up))) < 1e-6:
        raise r.error(f"{key}.up", f"must not be parallel to facing, got {_show(p.get('up'))}")
    uv = r.table(p["uv"], f"{key}.uv", ("resolution", "distance", "scale"),
                 required=("resolution",))
    # Default: the uv plane one bounding-box diagonal in front of st, the
    # default orbit's cameras (two diagonals from the centre) just beyond it.
    # No floor: a 1e-12 scene gets 1e-12 distances, not a camera 1000 times
    # too far (it rendered black with perfect metrics).
    distance = uv["distance"] if "distance" in uv else \
        max(float(np.linalg.norm(bounds[1] - bounds[0])), np.finfo(float).tiny)
    st = r.table(p["st"], f"{key}.st", ("resolution",), required=("resolution",))
    tp = TwoPlane.facing(
        bounds, facing, up=up,
        uv_distance=r.positive(distance, f"{key}.uv.distance", length=True),
        uv_scale=r.positive(uv.get("scale", 10.0), f"{key}.uv.scale"),
        uv_resolution=r.ints(uv["resolution"], f"{key}.uv.resolution", 2),
        st_resolution=r.ints(st["resolution"], f"{key}.st.resolution", 2),
        margin=r.positive(p.get("margin", 0.05), f"{key}.margin", allow_zero=True), name=key)
    extent = max(tp.uv.width, tp.uv.height)
    if extent > MAX_COORDINATE:
        raise r.error(f"{key}.uv.scale", f"the uv plane would be {extent:.3g} wide (st size x "
                      f"uv.scale), beyond the coordinate limit {MAX_COORDINATE:g}")
    return dataclasses.replace(tp, name=name)


_LIGHT_KEYS = ("name", "role", "kind", "position", "direction", "color", "kelvin",
               "intensity", "ambient", "attenuation", "cutoff", "exponent")


def _read_lights(r: _Reader, data) -> tuple[Light, ...]:
    items = r.table_list(data["lights"], "lights") if "lights" in data else []
    out = []
    for i, lt in enumerate(items):
        key = f"lights[{i}]"
        r.table(lt, key, _LIGHT_KEYS, required=("kind",))
        kind = r.string(lt["kind"], f"{key}.kind", ("point", "directional", "spot"))
        needs = {"point": ("position",), "directional": ("direction",),
                 "spot": ("position", "direction")}[kind]
        for k in ("position", "direction"):
            if k in needs and k not in lt:
                raise r.error(f"{key}.{k}", f"missing required key for a {kind} light")
            if k not in needs and k in lt:
                raise r.error(f"{key}.{k}", f"not used by a {kind} light")
        for k in ("cutoff", "exponent"):
            if k in lt and kind != "spot":
                raise r.error(f"{key}.{k}", f"only spot lights have a {k}")
        position = r.position(lt["position"], f"{key}.position") if "position" in lt \
            else np.zeros(3)
        direction = r.vector(lt["direction"], f"{key}.direction", nonzero=True) \
            if "direction" in lt else np.zeros(3)
        if np.any(direction):
            direction = direction / np.linalg.norm(direction)
        color = r.colour(lt, key)
        color = np.ones(3) if color is None else color
        intensity = r.positive(lt.get("intensity", 1.0), f"{key}.intensity", allow_zero=True)
        att_raw = lt.get("attenuation", [1.0, 0.0, 0.0])
        if not (isinstance(att_raw, list) and len(att_raw) == 3):
            raise r.error(f"{key}.attenuation", f"expected [a0, a1, a2], got {_show_value(att_raw)}")
        att = tuple(r.positive(a, f"{key}.attenuation[{j}]", allow_zero=True)
                    for j, a in enumerate(att_raw))
        if sum(att) <= 0:
            raise r.error(f"{key}.attenuation", f"expected a0 + a1 + a2 > 0, got {_show(att_raw)}")
        out.append(Light(
            kind=kind, color=color * intensity, position=position, direction=direction,
            ambient=r.rgb(lt.get("ambient", [0, 0, 0]), f"{key}.ambient"), attenuation=att,
            cutoff=r.number(lt.get("cutoff", 30.0), f"{key}.cutoff", minimum=0, maximum=90,
                            strict_min=True) if kind == "spot" else 180.0,
            spot_exponent=r.positive(lt.get("exponent", 0.0), f"{key}.exponent",
                                     allow_zero=True),
            role=r.string(lt.get("role", "new"), f"{key}.role", ("capture", "new")),
            name=r.string(lt.get("name", f"light{i}"), f"{key}.name")))
        # Lights are chosen by name (the viewer's list, --set): two of one
        # name would make that ambiguous, as for objects.
        if out[-1].name in [lt_.name for lt_ in out[:-1]]:
            raise r.error(f"{key}.name", f"two lights are named {out[-1].name!r}")
    return tuple(out)


def _read_camera_path(r: _Reader, data, bounds) -> CameraPath:
    cp = r.table(data.get("camera_path", {}), "camera_path",
                 ("size", "view_angle", "up", "frames", "orbit", "keyframes"))
    size = r.ints(cp.get("size", [512, 512]), "camera_path.size", 2)
    view_angle = r.number(cp.get("view_angle", 30.0), "camera_path.view_angle", minimum=0,
                          maximum=180, strict_min=True, strict_max=True)
    up = r.vector(cp.get("up", [0, 1, 0]), "camera_path.up", nonzero=True)
    if "orbit" in cp and "keyframes" in cp:
        raise r.error("camera_path.keyframes", "give either orbit or keyframes, not both")
    centre = bounds.mean(axis=0)
    if "keyframes" in cp:
        keys = r.table_list(cp["keyframes"], "camera_path.keyframes")
        if len(keys) < 1:
            raise r.error("camera_path.keyframes", "expected at least one keyframe")
        cams = []
        for i, k in enumerate(keys):
            kk = f"camera_path.keyframes[{i}]"
            r.table(k, kk, ("position", "focal_point", "view_up", "view_angle"),
                    required=("position", "focal_point"))
            try:
                cams.append(Camera.create(
                    r.position(k["position"], f"{kk}.position"),
                    r.position(k["focal_point"], f"{kk}.focal_point"),
                    r.vector(k.get("view_up", up.tolist()), f"{kk}.view_up", nonzero=True),
                    r.number(k.get("view_angle", view_angle), f"{kk}.view_angle", minimum=0,
                             maximum=180, strict_min=True, strict_max=True), size, name=kk))
            except GeometryError as exc:
                raise SceneError(f"{r.file}: {exc}") from None
        frames = r.integer(cp.get("frames", len(cams)), "camera_path.frames",
                           maximum=MAX_FRAMES)
        if len(cams) == 1 and frames != 1:
            raise r.error("camera_path.frames", f"one keyframe gives one frame, got {frames}")
        path = CameraPath("keyframes", size, view_angle, up, frames, keyframes=tuple(cams))
        try:  # an interpolated view can degenerate (opposite view_ups, say): now, named
            path.cameras()
        except GeometryError as exc:
            raise SceneError(f"{r.file}: {exc}") from None
        return path
    orbit = r.table(cp.get("orbit", {}), "camera_path.orbit",
                    ("centre", "radius", "elevation", "azimuth"))
    diag = float(np.linalg.norm(bounds[1] - bounds[0]))
    radius = r.positive(orbit["radius"], "camera_path.orbit.radius", length=True) \
        if "radius" in orbit else 2.0 * max(diag, np.finfo(float).tiny)
    path = CameraPath(
        "orbit", size, view_angle, up,
        r.integer(cp.get("frames", 36), "camera_path.frames", maximum=MAX_FRAMES),
        centre=r.position(orbit["centre"], "camera_path.orbit.centre") if "centre" in orbit
        else centre, radius=radius,
        elevation=r.range2(orbit.get("elevation", [15.0, 15.0]), "camera_path.orbit.elevation",
                           minimum=-89.9, maximum=89.9),
        azimuth=r.range2(orbit.get("azimuth", [0.0, 360.0]), "camera_path.orbit.azimuth"))
    return path


def _read_fields(r: _Reader, data, parameterizations) -> Mapping[str, Mapping]:
    f = r.table(data.get("fields", {}), "fields", ("visibility", "lightfield"))
    out = {}
    if "visibility" in f:
        k = "fields.visibility"
        v = r.table(f["visibility"], k,
                    ("nmax", "supersampling", "filters", "ratio", "memory_limit_mib",
                     "variant", "adaptive"))
        ad = r.table(v.get("adaptive", {}), f"{k}.adaptive", (*_ADAPTIVE_KEYS, "enabled"))
        adaptive = {key: r.integer(ad[key], f"{k}.adaptive.{key}", minimum=lo, maximum=hi)
                    for key, (lo, hi) in _ADAPTIVE_KEYS.items() if key in ad}
        if "enabled" in ad:
            adaptive["enabled"] = r.boolean(ad["enabled"], f"{k}.adaptive.enabled")
        out["visibility"] = MappingProxyType({
            "variant": r.string(v.get("variant", "thesis"), f"{k}.variant",
                                VARIANTS),
            "adaptive": MappingProxyType(adaptive),
            "nmax": r.integer(v.get("nmax", 1), f"{k}.nmax"),
            "supersampling": r.ints(v.get("supersampling", [3, 3]), f"{k}.supersampling", 2),
            "filters": r.strings(v.get("filters", ["none"]), f"{k}.filters",
                                 FILTERS),
            "ratio": r.integer(v.get("ratio", 1), f"{k}.ratio"),
            "memory_limit_mib": r.positive(v.get("memory_limit_mib", 2048),
                                           f"{k}.memory_limit_mib")})
    if "lightfield" in f:
        k = "fields.lightfield"
        v = r.table(f["lightfield"], k, ("methods", "prefilter", "hdr", "parameterization",
                                         "extra_channels", "depth_tolerance", "neutral",
                                         "memory_limit_mib", "reconstruction",
                                         "normal_fit", "silhouette", "st_kernel"))
        lf = {"methods": r.strings(v.get("methods", ["A0"]), f"{k}.methods",
                                   METHODS),
              "prefilter": r.integer(v.get("prefilter", 1), f"{k}.prefilter"),
              "hdr": r.boolean(v.get("hdr", False), f"{k}.hdr"),
              "parameterization": _read_parameterization_ref(
                  r, v.get("parameterization", 0), f"{k}.parameterization", parameterizations)}
        if "extra_channels" in v:
            lf["extra_channels"] = r.strings(v["extra_channels"], f"{k}.extra_channels",
                                             CHANNELS)
        if "memory_limit_mib" in v:
            lf["memory_limit_mib"] = r.positive(v["memory_limit_mib"], f"{k}.memory_limit_mib")
        if "reconstruction" in v:
            lf["reconstruction"] = r.string(v["reconstruction"], f"{k}.reconstruction",
                                            RECONSTRUCTIONS)
        if "silhouette" in v:
            lf["silhouette"] = r.boolean(v["silhouette"], f"{k}.silhouette")
        if "normal_fit" in v:
            lf["normal_fit"] = r.string(v["normal_fit"], f"{k}.normal_fit", NORMAL_FITS)
        if "st_kernel" in v:
            lf["st_kernel"] = r.string(v["st_kernel"], f"{k}.st_kernel", ST_KERNELS)
        if "depth_tolerance" in v:
            lf["depth_tolerance"] = r.positive(v["depth_tolerance"], f"{k}.depth_tolerance")
        if "neutral" in v:
            # Only the keys given: the light field module owns the defaults.
            m = _read_material(r, v["neutral"], f"{k}.neutral")
            given = {"color" if key == "kelvin" else key for key in v["neutral"]}
            lf["neutral"] = MappingProxyType({key: m.color.tolist() if key == "color"
                                              else getattr(m, key) for key in sorted(given)})
        out["lightfield"] = MappingProxyType(lf)
    return MappingProxyType(out)


def _read_parameterization_ref(r: _Reader, value, key, parameterizations):
    names = [tp.name for tp in parameterizations]
    if isinstance(value, str):
        if value not in names:
            raise r.error(key, f"expected one of {', '.join(names)}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < len(names):
        raise r.error(key, f"expected a name or an index in [0, {len(names)}), "
                      f"got {_show_value(value)}")
    return value


# --------------------------------------------------------------------------

#: Mesh formats pymeshlab reads that a file dialog offers (File > Open):
#: :func:`load_scene` takes any other file it reads too.
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".3ds", ".dae", ".gltf", ".glb", ".wrl",
                 ".x3d", ".ptx", ".vmi", ".ctm", ".gts", ".tri", ".xyz")


def is_mesh_source(source) -> bool:
    """Whether ``source`` names a mesh (``sample:NAME`` or a file not ending
    in ``.toml``) rather than a scene file."""
    text = str(source)
    return text.startswith("sample:") or Path(text).suffix.lower() != ".toml"


def load_scene(path, overrides: Mapping | None = None) -> Scene:
    """Read, override, validate and build a scene.

    >>> from vizlf.scene import load_scene
    >>> scene = load_scene("turtles")
    >>> scene
    Scene('turtles', 6 objects, 231,060 triangles, 1 parameterization, fields: visibility)

    Parameters
    ----------
    path : a bundled scene name (:func:`vizlf.scenes.bundled_scenes`), the
        path of a ``.toml`` scene file (mesh paths in it are relative to the
        file's directory), or a mesh: any file pymeshlab reads, or
        ``"sample:NAME"``; a mesh gets the scene of :func:`mesh_scene_data`.
    overrides : mapping of dotted keys (``"objects[1].decimate"``,
        ``"parameterizations[0].uv.resolution"``) to values, applied to the
        raw TOML data before validation.

    Raises
    ------
    SceneError
        One line: ``file.toml: key.path: what was expected, got what``.
    """
    if not str(path).startswith("sample:"):
        path = scene_file(path)
    if is_mesh_source(path):
        return load_mesh_scene(path, overrides)
    file = path.name
    note_input(path, "scene file")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise SceneError(f"{file}: values nested too deeply to read") from None
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot read scene file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{file}: invalid TOML: {exc}") from None
    return scene_from_data(raw, overrides, path=path)


def scene_from_data(raw: Mapping, overrides: Mapping | None = None, *, path,
                    memo: dict | None = None) -> Scene:
    """Build a scene from raw scene data (what a TOML file holds).

    ``path`` names the scene in messages and resolves relative mesh paths
    (its directory); ``memo`` maps already loaded meshes by
    :func:`mesh_memo_key`.  Values nested hundreds deep (in the file or in
    ``--set``), or integers beyond a float, fail inside the readers: one
    SceneError naming the file.
    """
    path = Path(path)
    file = path.name
    with parsing(file, SceneError):
        return _build_scene(raw, overrides, path, file, memo)


def _build_scene(raw: Mapping, overrides, path: Path, file: str, memo) -> Scene:
    data = apply_overrides(dict(raw), overrides, file)
    r = _Reader(file, path.parent)
    r.table(data, "", _TOP_KEYS)
    memo = {} if memo is None else dict(memo)
    objects = _read_objects(r, data, memo)
    bounds = _union_bounds([o.mesh for o in objects])
    scene_name = r.string(data.get("name", path.stem), "name")
    cell_grid = r.string(data.get("cell_grid", "object"), "cell_grid", ("object", "scene"))
    scene_grid = r.ints(data.get("scene_grid", [32, 32, 32]), "scene_grid", 3)
    # The camera path first: fitted parameterizations are placed from it.
    camera_path = _read_camera_path(r, data, bounds)
    parameterizations = _read_parameterizations(r, data, bounds, camera_path)
    lights = _read_lights(r, data)
    ambient = r.rgb(data.get("ambient", [0.0, 0.0, 0.0]), "ambient")
    background = r.rgb(data.get("background", [0.0, 0.0, 0.0]), "background")
    fields = _read_fields(r, data, parameterizations)
    digest = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode())
    for o in objects:
        digest.update(o.mesh.vertices.tobytes())
        digest.update(o.mesh.faces.tobytes())
    return Scene(path, scene_name, objects, cell_grid, scene_grid, parameterizations, lights,
                 ambient, background, camera_path, fields, digest.hexdigest())


# --------------------------------------------------------------------------
# A scene around one mesh

# Cells per object: about this many triangles per cell (the thesis's turtle
# scene: a 38,510-triangle bunny in 12x12x12 cells, ~22 per cell), within
# these resolutions per axis.
_TRIANGLES_PER_CELL = 22
_MESH_GRID_RANGE = (4, 16)
# The default camera path of a mesh scene: a front arc, all of whose cameras
# see the +z face most squarely, so that one fitted slab covers it.
_MESH_ORBIT = {"elevation": [5.0, 15.0], "azimuth": [-30.0, 30.0]}


def mesh_grid(n_triangles: int) -> list[int]:
    """Cell-grid resolution of an object of ``n_triangles`` (per axis, cubic)."""
    n = round((max(n_triangles, 1) / _TRIANGLES_PER_CELL) ** (1.0 / 3.0))
    return [int(np.clip(n, *_MESH_GRID_RANGE))] * 3


def mesh_scene_data(source: str, mesh: meshlib.Mesh) -> dict:
    """The scene (raw data, as a TOML file would hold it) that ``vizlf info
    MESH`` and friends build around one mesh: its cell grid (from the
    triangle count), a front camera arc and the slab fitted to cover it
    (:mod:`vizlf.geometry.fitting`), a capture light and a new light on the
    camera side, and both fields at modest resolutions.

    ``source`` is written as the object's ``mesh`` (a path relative to where
    the scene will live, or ``sample:NAME``); ``mesh`` is the loaded mesh.
    """
    lo, hi = mesh.bounds
    centre = 0.5 * (lo + hi)
    diag = float(np.linalg.norm(hi - lo)) or 1.0

    def around(direction) -> list[float]:
        d = np.asarray(direction, dtype=np.float64)
        return [round(float(x), 6) for x in centre + 2.0 * diag * d / np.linalg.norm(d)]

    return {
        "name": mesh.name,
        "ambient": [0.05, 0.05, 0.05],
        "background": [0.1, 0.1, 0.12],
        "objects": [{"name": mesh.name, "mesh": source, "grid": mesh_grid(mesh.n_triangles),
                     "material": {"color": [0.85, 0.75, 0.6], "ka": 0.1, "kd": 0.7,
                                  "ks": 0.3, "e": 30}}],
        "parameterizations": [{"name": "front", "fit": True, "uv": {"samples": 8},
                               "st": {"samples": 48}}],
        "lights": [{"name": "key", "role": "capture", "kind": "point",
                    "position": around([0.6, 0.8, 1.0]), "kelvin": 5500},
                   {"name": "added", "role": "new", "kind": "point",
                    "position": around([-0.8, 0.3, 1.0]), "color": [1.0, 0.9, 0.8],
                    "intensity": 0.8}],
        "camera_path": {"size": [384, 384], "view_angle": 30.0, "frames": 12,
                        "orbit": dict(_MESH_ORBIT)},
        "fields": {"visibility": {"nmax": 2, "supersampling": [3, 3],
                                  "filters": ["none", "uvst"], "ratio": 2},
                   "lightfield": {"methods": ["A0", "A1.2"]}},
    }


def load_mesh_scene(source, overrides: Mapping | None = None) -> Scene:
    """The scene of :func:`mesh_scene_data` around the mesh ``source`` (a
    file pymeshlab reads, or ``sample:NAME``), with ``overrides`` applied."""
    text = str(source)
    try:
        if text.startswith("sample:"):
            mesh, target, where = meshlib.load_mesh(text), text, Path(text)
        else:
            file = Path(text).resolve()
            if not file.is_file():
                raise SceneError(f"{text}: {'not a regular file' if file.exists() else 'file not found'}"
                                 " (a scene .toml, a bundled scene name, a mesh file or sample:NAME)")
            mesh, target, where = meshlib.load_mesh(file), str(file), file
    except MeshError as exc:
        raise SceneError(str(exc)) from None
    data = mesh_scene_data(target, mesh)
    return scene_from_data(data, overrides, path=where,
                           memo={mesh_memo_key(target, None, 0): mesh})
