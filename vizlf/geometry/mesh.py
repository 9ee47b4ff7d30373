"""Triangle meshes: loading (through pymeshlab), procedural generators,
processing (decimation, subdivision) and rigid transforms.

Native mesh readers can crash on malformed files (pymeshlab's OFF reader
accepts out-of-range indices and then corrupts its heap), so every pymeshlab
call runs in a child process (``python -m vizlf.geometry.mesh _load ...``); arrays come
back through a temporary ``.npz`` read with ``allow_pickle=False``, and a
crash of the child becomes a :class:`MeshError`.  The child dies with its
parent (:func:`vizlf._signals.die_with_parent`), and its temporary folder
carries the parent's host and PID so that the next run removes one left by a
killed parent.  Results are cached (:func:`vizlf.store.cache_entry`, kind
``mesh``), keyed by the source bytes, the processing parameters and
:data:`CACHE_VERSION`, so the child's start-up cost (about half a second) is
paid once per distinct mesh.

All geometry is float64, faces are int32, counter-clockwise seen from outside.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import math
import os
import re
import signal
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vizlf import _io
from vizlf._io import atomic_path
from vizlf.errors import MeshError
from vizlf._validation import check_int, check_int_tuple, check_positive, check_vector

# Bump when loading, cleaning or processing changes what a cache entry holds.
CACHE_VERSION = "mesh-2"  # mesh-2: files the reader silently truncated are refused

# Sample meshes shipped inside installed packages: name -> (package, path).
SAMPLES: dict[str, tuple[str, str]] = {
    "bunny": ("pymeshlab", "tests/sample_meshes/bunny.obj"),
    "cow": ("pymeshlab", "tests/sample_meshes/cow.obj"),
    "airplane": ("pymeshlab", "tests/sample_meshes/airplane.obj"),
    "bone": ("pymeshlab", "tests/sample_meshes/bone.ply"),
    "face-scan": ("pymeshlab", "tests/sample_meshes/rangemaps/face000.ply"),
    "nut": ("pyvista", "examples/nut.ply"),
    "ant": ("pyvista", "examples/ant.ply"),
    "pv-sphere": ("pyvista", "examples/sphere.ply"),
    "pv-airplane": ("pyvista", "examples/airplane.ply"),
}

_CHILD_TIMEOUT_S = 1800
# Faces per chunk of the normals computation (bounds its temporaries).
_FACE_CHUNK = 1 << 18


@dataclass(frozen=True, eq=False)
class Mesh:
    """An indexed triangle mesh.

    Parameters
    ----------
    vertices : (V, 3) float64, finite.
    faces : (F, 3) int32, indices into ``vertices``; ``F >= 1``.
    name : label used in messages.

    The arrays are stored read-only (the cached normals depend on them).
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "mesh"

    def __post_init__(self):
        v, f = _checked_arrays(self.vertices, self.faces, self.name)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)

    @property
    def n_triangles(self) -> int:
        return len(self.faces)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @functools.cached_property
    def bounds(self) -> np.ndarray:
        """``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``, shape ``(2, 3)``."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def _face_cross(self) -> np.ndarray:
        # In chunks of faces: the (F, 3, 3) corners of a 3.4M-triangle mesh
        # and their differences would be 500 MB at once.  Not cached: only
        # the normals made from it are (83 MB less on that mesh).
        v, out = self.vertices, np.empty((len(self.faces), 3))
        for a in range(0, len(self.faces), _FACE_CHUNK):
            f = self.faces[a:a + _FACE_CHUNK]
            p0 = v[f[:, 0]]
            out[a:a + _FACE_CHUNK] = np.cross(v[f[:, 1]] - p0, v[f[:, 2]] - p0)
        return out

    @functools.cached_property
    def face_normals(self) -> np.ndarray:
        """Unit face normals, (F, 3); zero for degenerate triangles."""
        return _safe_unit(self._face_cross())

    @functools.cached_property
    def vertex_normals(self) -> np.ndarray:
        """Area-weighted unit vertex normals, (V, 3); zero where the weighted
        sum vanishes (unreferenced vertex, cancelling faces)."""
        c = self._face_cross()  # |c| = 2 * area: area weighting for free
        idx = self.faces.ravel()
        acc = np.stack([np.bincount(idx, weights=np.repeat(c[:, k], 3),
                                    minlength=self.n_vertices) for k in range(3)], axis=1)
        return _safe_unit(acc)


def triangle_base(face_counts) -> np.ndarray:
    """The scene-wide triangle numbering: object ``k``'s triangle ``j`` is
    ``base[k] + j``; ``base`` has one more entry than objects and ends with
    the total.  The caster's hits, the cell grids' triangle lists and the
    culled renderer's draw flags all use this numbering."""
    return np.concatenate([[0], np.cumsum(np.asarray(face_counts, np.int64))]).astype(np.int64)


def _safe_unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    out = np.zeros_like(v)
    np.divide(v, n, out=out, where=n > 0)
    return out


def _checked_arrays(vertices, faces, label: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        v = np.array(vertices, dtype=np.float64, order="C")
        f_raw = np.asarray(faces)
    except (TypeError, ValueError):
        raise MeshError(f"{label}: vertices and faces must be numeric arrays") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"{label}: expected (V, 3) vertices, got shape {v.shape}")
    if f_raw.size == 0:
        raise MeshError(f"{label}: the mesh has no triangles")
    if f_raw.ndim != 2 or f_raw.shape[1] != 3:
        raise MeshError(f"{label}: expected (F, 3) triangle faces, got shape {f_raw.shape}")
    if not np.issubdtype(f_raw.dtype, np.integer):
        raise MeshError(f"{label}: faces must be integers, got {f_raw.dtype}")
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{label}: vertex coordinates contain NaN or inf")
    lo, hi = int(f_raw.min()), int(f_raw.max())
    if lo < 0 or hi >= len(v):
        raise MeshError(f"{label}: face index out of range [0, {len(v)}): "
                        f"found {lo if lo < 0 else hi}")
    f = np.array(f_raw, dtype=np.int32, order="C")
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


# --------------------------------------------------------------------------
# Sources, cache, child process

def sample_path(name: str) -> Path:
    """Path of a bundled sample mesh (``"bunny"``, ``"cow"``, ... see
    :data:`SAMPLES`) inside its installed package; the package is located
    without being imported (pyvista must not be imported by the core)."""
    if name not in SAMPLES:
        raise MeshError(f"sample:{name}: unknown sample, expected one of "
                        f"{', '.join(sorted(SAMPLES))}")
    package, rel = SAMPLES[name]
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise MeshError(f"sample:{name}: package {package} is not installed")
    path = Path(list(spec.submodule_search_locations)[0]) / rel
    if not path.is_file():
        raise MeshError(f"sample:{name}: {path} is missing from the {package} package")
    return path


def _ops(decimate, subdivide, label) -> list:
    ops = []
    if decimate is not None:
        ops.append(["decimate", check_int(f"{label}: decimate", decimate, error=MeshError)])
    check_int(f"{label}: subdivide", subdivide, minimum=0, error=MeshError)
    if subdivide:
        ops.append(["subdivide", int(subdivide)])
    return ops


def _cache_key(source_digest: str, ops: list) -> str:
    blob = json.dumps({"source": source_digest, "ops": ops, "version": CACHE_VERSION},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _read_npz(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return data["vertices"], data["faces"]


def _temporary_dir(prefix: str):
    """A temporary folder named ``<prefix><host@pid>.*`` in the system's
    temporary folder, after removing those of dead vizlf processes."""
    _io.clean_stale(Path(tempfile.gettempdir()), prefix, legacy="")
    return tempfile.TemporaryDirectory(prefix=f"{prefix}{_io.owner_tag()}.")


def _cached_run(key: str, source: str, arrays: bool, ops: list, label: str, use_cache: bool):
    from vizlf.store import cache_entry

    entry = cache_entry("mesh", key, Path(label).stem)
    if use_cache and entry.is_file():
        try:
            v, f = _read_npz(entry)
            return _checked_arrays(v, f, label)
        except Exception:  # noqa: BLE001 - any damage means: rebuild the entry
            pass
    with _temporary_dir("vizlf-mesh-") as tmp:
        out = Path(tmp) / "out.npz"
        _run_child(source, out, ops, arrays, label)
        try:
            v, f = _read_npz(out)
        except (OSError, ValueError, KeyError) as exc:
            raise MeshError(f"{label}: mesh reader produced no result ({exc})") from None
        v, f = _checked_arrays(v, f, label)
    if use_cache:
        try:
            with atomic_path(entry) as tmp_entry:
                np.savez(tmp_entry, vertices=v, faces=f)
        except OSError:
            pass  # a read-only cache is not an error, only slower
    return v, f


def _run_child(source: str, out: Path, ops: list, arrays: bool, label: str) -> None:
    cmd = [sys.executable, "-m", "vizlf.geometry.mesh", "_load", source, str(out), json.dumps(ops),
           str(os.getpid())]
    if arrays:
        cmd.append("--arrays")
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env,
                              timeout=_CHILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise MeshError(f"{label}: mesh reader timed out after {_CHILD_TIMEOUT_S} s") from None
    if proc.returncode == 0:
        return
    if proc.returncode < 0:
        try:
            sig = signal.Signals(-proc.returncode).name
        except ValueError:
            sig = f"signal {-proc.returncode}"
        if arrays:  # no file involved: the processing itself crashed
            steps = ", ".join(f"{op} {n}" for op, n in ops)
            raise MeshError(f"{label}: mesh processing ({steps}) crashed ({sig})")
        raise MeshError(f"{label}: mesh reader crashed ({sig}); the file is probably malformed")
    lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
    reason = lines[-1] if lines else f"mesh reader failed with exit code {proc.returncode}"
    raise MeshError(f"{label}: {reason}")


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_mesh(path, *, decimate: int | None = None, subdivide: int = 0,
              name: str | None = None, cache: bool = True) -> Mesh:
    """Read a mesh file (any format pymeshlab reads), clean and check it.

    Cleaning removes duplicate vertices and faces, null faces and
    unreferenced vertices; polygons are triangulated by the reader.  Then the
    optional processing runs: ``decimate`` to exactly that many triangles
    (quadric edge collapse), then ``subdivide`` Loop iterations.

    Parameters
    ----------
    path : str or Path, or ``"sample:NAME"`` (see :data:`SAMPLES`).
    decimate : target triangle count, or None.
    subdivide : number of Loop subdivision iterations.
    name : the mesh's name (default: the file stem or sample name).
    cache : use and fill the cache (:func:`vizlf.store.cache_entry`, kind ``mesh``).

    Raises
    ------
    MeshError
        One line naming the file and the reason: missing, unreadable,
        malformed, no triangles, NaN coordinates, bad indices, reader crash.
    """
    label = str(path)
    if label.startswith("sample:"):
        file = sample_path(label[len("sample:"):])
        default_name = label[len("sample:"):]
    else:
        file = Path(path)
        default_name = file.stem
        if not file.is_file():
            raise MeshError(f"{label}: {_io.not_a_file(file)}")
        _io.note_input(file, "mesh file")
    ops = _ops(decimate, subdivide, label)
    try:
        digest = _file_digest(file)
    except OSError as exc:
        raise MeshError(f"{label}: cannot read file ({exc.strerror})") from None
    _check_header(file, label)
    v, f = _cached_run(_cache_key("file:" + digest, ops), str(file.resolve()), False, ops,
                       label, cache)
    return Mesh(v, f, name or default_name)


def _check_header(file: Path, label: str) -> None:
    """Cheap checks of a file's claims before the native reader sees it.

    A binary STL is exactly ``84 + 50 n`` bytes for the ``n`` triangles of its
    header; given any other size, the reader treats the file as ASCII STL and
    spins on binary data (a tiny file would hold the child until its
    timeout).  So an STL that is not exactly that size must be ASCII text.
    """
    if file.suffix.lower() != ".stl":
        return
    try:
        size = file.stat().st_size
        with open(file, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError as exc:
        raise MeshError(f"{label}: cannot read file ({exc.strerror})") from None
    claimed = struct.unpack_from("<I", head, 80)[0] if size >= 84 else None
    if claimed is not None and size == 84 + 50 * claimed:
        return
    if head.lstrip().lower().startswith(b"solid") and b"\0" not in head:
        return  # ASCII STL
    if claimed is None:
        raise MeshError(f"{label}: cannot read mesh: truncated binary STL: {size} bytes, "
                        f"shorter than its 84-byte header")
    what = "truncated binary STL" if size < 84 + 50 * claimed else "binary STL size mismatch"
    raise MeshError(f"{label}: cannot read mesh: {what}: header claims {claimed:,} triangles "
                    f"({84 + 50 * claimed:,} bytes), file has {size:,} bytes")


def process(mesh: Mesh, *, decimate: int | None = None, subdivide: int = 0,
            cache: bool = True) -> Mesh:
    """Clean, decimate to exactly ``decimate`` triangles, then Loop-subdivide
    ``subdivide`` times, through pymeshlab (in a child process, cached).
    With no processing asked, ``mesh`` is returned unchanged."""
    ops = _ops(decimate, subdivide, mesh.name)
    if not ops:
        return mesh
    if subdivide:
        check_processed_size(f"{mesh.name}: subdivide", subdivide,
                             min(decimate or mesh.n_triangles, mesh.n_triangles))
    digest = hashlib.sha256(mesh.vertices.tobytes() + b"|" + mesh.faces.tobytes()).hexdigest()
    with _temporary_dir("vizlf-mesh-in-") as tmp:
        src = Path(tmp) / "in.npz"
        np.savez(src, vertices=mesh.vertices, faces=mesh.faces)
        v, f = _cached_run(_cache_key("arrays:" + digest, ops), str(src), True, ops,
                           mesh.name, cache)
    return Mesh(v, f, mesh.name)


# --------------------------------------------------------------------------
# Child side (runs in a separate process; the only place importing pymeshlab)

class _ChildError(Exception):
    pass


def _reader_reason(exc: Exception) -> str:
    text = str(exc)
    if "Error details:" in text:
        return "cannot read mesh: " + text.split("Error details:")[-1].strip().splitlines()[0]
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return "cannot read mesh: " + (lines[-1] if lines else type(exc).__name__)


def _clean(ms) -> None:
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    ms.meshing_remove_unreferenced_vertices()
    ms.current_mesh().compact()


def _decimate_exact(ms, target: int) -> None:
    """Quadric edge collapse to exactly ``target`` triangles.

    The filter may stop a triangle or two away from the target: retry from
    the original with nearby targets and re-decimate an overshoot.  Interior
    collapses remove two triangles, and pymeshlab's results keep the parity
    of the input; an odd target one short is completed by splitting a
    boundary edge at its midpoint (one more triangle, same surface).
    """
    import pymeshlab

    base = ms.current_mesh()
    have = base.face_number()
    if target > have:
        raise _ChildError(f"cannot decimate to {target} triangles: the mesh has only {have}")
    if target == have:
        return
    got = {}
    for offset in (0, 1, -1, 2, -2, 3, -3, 4):
        trial = pymeshlab.MeshSet()
        trial.add_mesh(base)
        trial.meshing_decimation_quadric_edge_collapse(targetfacenum=target + offset,
                                                       preservenormal=True)
        if trial.current_mesh().face_number() > target:
            trial.meshing_decimation_quadric_edge_collapse(targetfacenum=target,
                                                           preservenormal=True)
        trial.meshing_remove_unreferenced_vertices()
        m = trial.current_mesh()
        m.compact()
        got.setdefault(m.face_number(), (m.vertex_matrix().copy(), m.face_matrix().copy()))
        if target in got:
            break
    if target not in got and target - 1 in got:
        split = _split_boundary_edge(*got[target - 1])
        if split is not None:
            got[target] = split
    if target not in got:
        raise _ChildError(f"cannot decimate to exactly {target} triangles "
                          f"(quadric edge collapse gave {sorted(got)})")
    v, f = got[target]
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f))


def _split_boundary_edge(v: np.ndarray, f: np.ndarray):
    """Split the longest boundary edge at its midpoint: its triangle
    ``(a, b, c)`` becomes ``(a, m, c), (m, b, c)``.  None on a closed mesh."""
    f = np.asarray(f, dtype=np.int64)
    n = len(v)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    fwd = directed[:, 0] * n + directed[:, 1]
    rev = directed[:, 1] * n + directed[:, 0]
    boundary = np.flatnonzero(~np.isin(fwd, rev))
    if len(boundary) == 0:
        return None
    lengths = np.linalg.norm(v[directed[boundary, 0]] - v[directed[boundary, 1]], axis=1)
    e = boundary[np.argmax(lengths)]
    tri, k = e % len(f), e // len(f)
    a, b, c = f[tri, k], f[tri, (k + 1) % 3], f[tri, (k + 2) % 3]
    m = n
    v = np.concatenate([v, 0.5 * (v[a] + v[b])[None]])
    f = f.copy()
    f[tri] = (a, m, c)
    f = np.concatenate([f, [[m, b, c]]])
    return v, f.astype(np.int32)


def _child_pipeline(source: str, ops: list, arrays: bool):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    if arrays:
        with np.load(source, allow_pickle=False) as data:
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=data["vertices"],
                                       face_matrix=data["faces"]))
    else:
        try:
            ms.load_new_mesh(source)
        except pymeshlab.PyMeshLabException as exc:
            raise _ChildError(_reader_reason(exc)) from None
    m = ms.current_mesh()
    v, f = m.vertex_matrix(), m.face_matrix()
    reason = None if arrays else _dropped_reason(source, len(v), len(f))
    if reason is not None:
        raise _ChildError(reason if f.size else f"the mesh has no triangles: {reason}")
    # Check before any filter touches the mesh: bad indices corrupt memory.
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise _ChildError(f"face index out of range [0, {len(v)}): found "
                          f"{int(f.min()) if f.min() < 0 else int(f.max())}")
    if not np.all(np.isfinite(v)):
        raise _ChildError("vertex coordinates contain NaN or inf")
    if f.size == 0:
        raise _ChildError("the mesh has no triangles")
    _clean(ms)
    for op, value in ops:
        if op == "decimate":
            _decimate_exact(ms, value)
        else:  # "subdivide", the only other step _ops produces
            try:
                check_processed_size("subdivide", value, ms.current_mesh().face_number())
            except MeshError as exc:
                raise _ChildError(str(exc)) from None
            ms.meshing_surface_subdivision_loop(iterations=value,
                                                threshold=pymeshlab.PercentageValue(0))
            ms.meshing_remove_unreferenced_vertices()
    m = ms.current_mesh()
    m.compact()
    return np.ascontiguousarray(m.vertex_matrix(), np.float64), \
        np.ascontiguousarray(m.face_matrix(), np.int32)


def _dropped_reason(source: str, n_vertices: int, n_faces: int) -> str | None:
    """Why the reader returned fewer vertices or faces than an OBJ or PLY file
    holds, or None.  The reader drops vertices with NaN or inf coordinates,
    the faces using them and (OBJ) faces with out-of-range indices without a
    word; the checks on its result can then only see a smaller mesh."""
    suffix = Path(source).suffix.lower()
    if suffix not in (".obj", ".ply", ".off"):
        return None
    data = Path(source).read_bytes()
    if suffix == ".obj":
        return _obj_reason(data, n_vertices, n_faces)
    if suffix == ".off":
        return _off_reason(data, n_faces)
    return _ply_reason(data, n_vertices)


def _off_reason(data: bytes, n_faces: int) -> str | None:
    """An ASCII OFF's out-of-range face index, when the reader returned fewer
    faces than the file holds: it drops such a face or keeps it, from one run
    to the next (seen in the hard-case suite)."""
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        return None  # binary OFF: the checks on the reader's result serve
    lines = [words for ln in text.splitlines() if (words := ln.split("#")[0].split())]
    if not lines or not lines[0][0].endswith("OFF"):
        return None
    # The counts follow "OFF" on its line or on the next one.
    start = 1 if len(lines[0]) > 1 else 2
    counts = lines[0][1:] if start == 1 else (lines[1] if len(lines) > 1 else [])
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (ValueError, IndexError):
        return None
    if nf <= n_faces:
        return None
    for words in lines[start + nv:start + nv + nf]:
        try:
            bad = [k for k in map(int, words[1:1 + int(words[0])]) if not 0 <= k < nv]
        except ValueError:
            continue
        if bad:
            return f"face index out of range [0, {nv}): found {bad[0]}"
    return None


def _obj_reason(data: bytes, n_vertices: int, n_faces: int) -> str | None:
    lines = data.splitlines()
    v_lines = [i for i, ln in enumerate(lines) if ln[:2] in (b"v ", b"v\t")]
    f_lines = [i for i, ln in enumerate(lines) if ln[:2] in (b"f ", b"f\t")]
    # Each polygon gives at least one triangle.
    if len(v_lines) <= n_vertices and len(f_lines) <= n_faces:
        return None
    for i in v_lines:
        try:
            xyz = [float(t) for t in lines[i].split()[1:4]]
        except ValueError:
            continue
        if not all(math.isfinite(x) for x in xyz):
            return f"vertex coordinates contain NaN or inf (line {i + 1})"
    # OBJ indices count from 1.  The reader keeps out-of-range negative
    # (relative) ones, which the checks on its result then report.
    for i in f_lines:
        for token in lines[i].split()[1:]:
            try:
                k = int(token.split(b"/")[0])
            except ValueError:
                continue
            if k > len(v_lines):
                return (f"face index out of range [1, {len(v_lines)}] at line {i + 1}: "
                        f"found {k}")
    return None


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4",
              "double": "f8", "float64": "f8"}


def _ply_reason(data: bytes, n_vertices: int) -> str | None:
    end = re.search(rb"end_header\r?\n", data[: 1 << 16])
    if end is None:
        return None
    header = data[: end.start()].decode("ascii", "replace").split("\n")
    fmt, elements = None, []
    for line in header:
        words = line.split()
        if words[:1] == ["format"] and len(words) > 1:
            fmt = words[1]
        elif words[:1] == ["element"] and len(words) == 3:
            elements.append((words[1], int(words[2]) if words[2].isdigit() else -1, []))
        elif words[:1] == ["property"] and elements:
            elements[-1][2].append(words[1:])
    # Only a leading vertex element of scalar properties can be located cheaply.
    if not elements or elements[0][0] != "vertex" or elements[0][1] <= n_vertices:
        return None
    _, count, props = elements[0]
    names = [p[-1] for p in props]
    if any(p[0] == "list" or p[0] not in _PLY_TYPES for p in props) \
            or not {"x", "y", "z"} <= set(names):
        return None
    if fmt == "ascii":
        rows = data[end.end():].splitlines()[:count]
        cols = [names.index(c) for c in "xyz"]
        for row in rows:
            words = row.split()
            try:
                xyz = [float(words[c]) for c in cols]
            except (ValueError, IndexError):
                return None
            if not all(math.isfinite(x) for x in xyz):
                return "vertex coordinates contain NaN or inf"
        return None
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    dtype = np.dtype([(n, order + _PLY_TYPES[p[0]]) for n, p in zip(names, props)]) \
        if order else None
    if dtype is None or len(data) - end.end() < count * dtype.itemsize:
        return None
    verts = np.frombuffer(data, dtype, count=count, offset=end.end())
    if not all(np.all(np.isfinite(verts[c])) for c in "xyz"):
        return "vertex coordinates contain NaN or inf"
    return None


def _child_main(argv: list[str]) -> None:
    # os._exit everywhere: the native library's destructors may crash after a
    # bad file, and that must not turn a clean answer into a failure.
    try:
        source, out, ops_json, parent, *flags = argv
        # Never outlive the parent: a killed vizlf would otherwise leave this
        # child running (gigabytes) and its output behind.
        from vizlf._signals import die_with_parent
        die_with_parent(int(parent))
        v, f = _child_pipeline(source, json.loads(ops_json), "--arrays" in flags)
        with open(out, "wb") as fh:
            np.savez(fh, vertices=v, faces=f)
    except _ChildError as exc:
        sys.stderr.write(f"{exc}\n")
        sys.stderr.flush()
        os._exit(3)
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
        sys.stderr.write(f"mesh processing failed: {type(exc).__name__}: "
                         f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''}\n")
        sys.stderr.flush()
        os._exit(4)
    sys.stdout.flush()
    os._exit(0)


# --------------------------------------------------------------------------
# Transforms

def rotation_matrix(degrees) -> np.ndarray:
    """Rotation by ``(rx, ry, rz)`` degrees about x, then y, then z: ``Rz Ry Rx``."""
    rx, ry, rz = np.radians(check_vector("rotate", degrees, error=MeshError))
    cx, sx, cy, sy, cz, sz = (math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry),
                              math.cos(rz), math.sin(rz))
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


def transform(mesh: Mesh, *, translate=(0.0, 0.0, 0.0), rotate=(0.0, 0.0, 0.0),
              scale: float = 1.0, name: str | None = None) -> Mesh:
    """Scale uniformly, rotate (:func:`rotation_matrix`), then translate."""
    t = check_vector("translate", translate, error=MeshError)
    s = check_positive("scale", scale, error=MeshError)
    r = rotation_matrix(rotate)
    v = (mesh.vertices * s) @ r.T + t
    return Mesh(v, mesh.faces, name or mesh.name)


def merge(meshes: list[Mesh], name: str = "merged") -> Mesh:
    """One mesh holding all triangles of ``meshes`` (indices offset)."""
    if not meshes:
        raise MeshError(f"{name}: nothing to merge")
    offsets = np.cumsum([0] + [m.n_vertices for m in meshes[:-1]])
    v = np.concatenate([m.vertices for m in meshes])
    f = np.concatenate([m.faces.astype(np.int64) + o for m, o in zip(meshes, offsets)])
    return Mesh(v, f, name)


# --------------------------------------------------------------------------
# Procedural generators (pure numpy).  Argument errors start with the
# argument's name, so a caller can prefix its own key path.

def _check_int(name, value, minimum):
    # "an integer >= N" whatever N: the generators' messages name the bound.
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise MeshError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_range(name, value, *, allow_zero=False):
    ok = isinstance(value, (list, tuple)) and len(value) == 2
    if ok:
        try:
            lo = check_positive(name, value[0], allow_zero=allow_zero, error=MeshError)
            hi = check_positive(name, value[1], allow_zero=allow_zero, error=MeshError)
        except MeshError:
            ok = False
        else:
            ok = lo <= hi
    if not ok:
        word = "non-negative" if allow_zero else "positive"
        raise MeshError(f"{name}: expected [min, max] of {word} numbers with min <= max, "
                        f"got {value!r}")
    return lo, hi


# Generated meshes above this take gigabytes (float64 vertices, int64 faces
# and their temporaries): refused before allocating.
MAX_GENERATED_TRIANGLES = 1 << 24
_GENERATED_BYTES_PER_TRIANGLE = 120


def _check_budget(name: str, value, n_triangles: int) -> None:
    """Refuse parameters ``name = value`` that would generate more than
    :data:`MAX_GENERATED_TRIANGLES` triangles (``n_triangles``, an exact
    Python int: no overflow)."""
    if n_triangles > MAX_GENERATED_TRIANGLES:
        gb = n_triangles * _GENERATED_BYTES_PER_TRIANGLE / 1e9
        raise MeshError(f"{name}: {value!r} would generate {n_triangles:,} triangles "
                        f"(about {gb:,.3g} GB); at most {MAX_GENERATED_TRIANGLES:,}")


def check_processed_size(name: str, subdivide: int, n_triangles: int) -> None:
    """Refuse ``subdivide`` Loop iterations of ``n_triangles`` triangles (each
    makes four of one) beyond :data:`MAX_GENERATED_TRIANGLES`, before any
    work, with the estimate in the message."""
    # 4**k of a huge k would itself take long to compute, and any k above
    # 12 exceeds the limit from a single triangle (4**12 = MAX / 1).
    if subdivide > 12:
        raise MeshError(f"{name}: {subdivide!r} would multiply the triangles by 4**{subdivide} "
                        f"(more than {4 ** 13:,}); at most {MAX_GENERATED_TRIANGLES:,} "
                        f"triangles")
    _check_budget(name, subdivide, int(n_triangles) * 4 ** int(subdivide))


def _grid_faces(na: int, nb: int) -> np.ndarray:
    """Two triangles per cell of an ``na x nb`` vertex grid periodic in both
    directions (vertex ``(i, j)`` is ``i * nb + j``)."""
    i, j = np.meshgrid(np.arange(na), np.arange(nb), indexing="ij")
    a = i * nb + j
    b = ((i + 1) % na) * nb + j
    c = ((i + 1) % na) * nb + (j + 1) % nb
    d = i * nb + (j + 1) % nb
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)])


def sphere(*, radius: float = 1.0, resolution: int = 32, name: str = "sphere") -> Mesh:
    """A closed UV sphere centred at the origin, poles on the y axis.

    ``resolution`` segments around the pole axis and ``max(2, resolution // 2)``
    rings from pole to pole.
    """
    radius = check_positive("radius", radius, error=MeshError)
    n_around = _check_int("resolution", resolution, 3)
    n_rings = max(2, n_around // 2)
    _check_budget("resolution", resolution, 2 * n_around * (n_rings - 1))
    theta = np.pi * np.arange(1, n_rings) / n_rings            # from the +y pole
    phi = 2 * np.pi * np.arange(n_around) / n_around
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(th) * np.sin(ph), np.cos(th), np.sin(th) * np.cos(ph)], -1)
    v = np.concatenate([[[0, 1, 0]], ring.reshape(-1, 3), [[0, -1, 0]]]) * radius
    top, bottom = 0, len(v) - 1
    k = np.arange(n_around)
    nxt = (k + 1) % n_around
    first = 1 + k
    last = 1 + (n_rings - 2) * n_around + k
    faces = [np.stack([np.full(n_around, top), first, 1 + nxt], -1),
             np.stack([np.full(n_around, bottom), last - k + nxt, last], -1)]
    for r in range(n_rings - 2):
        a = 1 + r * n_around + k
        b = 1 + r * n_around + nxt
        c = a + n_around
        d = b + n_around
        faces += [np.stack([a, c, d], -1), np.stack([a, d, b], -1)]
    return Mesh(v, np.concatenate(faces), name)


def torus_knot(*, p: int = 2, q: int = 3, R: float = 1.0, r: float = 0.4,
               tube: float = 0.15, resolution=(256, 16), name: str = "torus-knot") -> Mesh:
    """A closed tube of radius ``tube`` around the (p, q) torus knot.

    The centre line winds ``p`` times around the y axis and ``q`` times around
    the torus core circle of radius ``R`` (tube radius ``r < R``):
    ``((R + r cos q t) cos p t, r sin q t, (R + r cos q t) sin p t)``.
    ``resolution = (along, around)`` vertices along the curve and around the tube.
    """
    p = _check_int("p", p, 1)
    q = _check_int("q", q, 1)
    if math.gcd(p, q) != 1:
        raise MeshError(f"q: expected p and q to be coprime (a knot, not a link), "
                        f"got p={p}, q={q}")
    R = check_positive("R", R, error=MeshError)
    r = check_positive("r", r, error=MeshError)
    if r >= R:
        raise MeshError(f"r: expected less than R={R}, got {r}")
    tube = check_positive("tube", tube, error=MeshError)
    n_along, n_around = check_int_tuple("resolution", resolution, 2, minimum=3,
                                        error=MeshError)
    _check_budget("resolution", resolution, 2 * n_along * n_around)
    t = 2 * np.pi * np.arange(n_along) / n_along
    rho = R + r * np.cos(q * t)
    c = np.stack([rho * np.cos(p * t), r * np.sin(q * t), rho * np.sin(p * t)], -1)
    drho = -r * q * np.sin(q * t)
    tangent = np.stack([drho * np.cos(p * t) - p * rho * np.sin(p * t),
                        r * q * np.cos(q * t),
                        drho * np.sin(p * t) + p * rho * np.cos(p * t)], -1)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    # The offset from the core circle lies in the (radial, y) plane, while the
    # tangent always has an azimuthal part >= p (R - r): never parallel.
    w = c - R * np.stack([np.cos(p * t), np.zeros_like(t), np.sin(p * t)], -1)
    n = w - np.sum(w * tangent, axis=1, keepdims=True) * tangent
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    b = np.cross(tangent, n)
    a = 2 * np.pi * np.arange(n_around) / n_around
    v = (c[:, None, :] + tube * (np.cos(a)[None, :, None] * n[:, None, :]
                                 + np.sin(a)[None, :, None] * b[:, None, :]))
    # (n, b, tangent) is right-handed, so this winding faces outwards.
    return Mesh(v.reshape(-1, 3), _grid_faces(n_along, n_around)[:, ::-1], name)


_BOX_FACES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                       [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])


def box(*, size=1.0, name: str = "box") -> Mesh:
    """A closed axis-aligned box centred at the origin; ``size`` is one edge
    length or ``[sx, sy, sz]``."""
    if isinstance(size, (list, tuple, np.ndarray)):
        s = check_vector("size", size, error=MeshError)
        if np.any(s <= 0):
            raise MeshError(f"size: expected 3 positive numbers, got {list(size)!r}")
    else:
        s = np.full(3, check_positive("size", size, error=MeshError))
    corners = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                        [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.float64)
    return Mesh((corners - 0.5) * s, _BOX_FACES, name)


def city(*, seed: int = 0, blocks=(8, 8), height=(0.5, 3.0), footprint=(0.5, 0.9),
         spacing: float = 1.0, ground: bool = True, name: str = "city") -> Mesh:
    """Boxes on a ground plane: one building per block of a ``blocks`` grid
    on the xz plane (``spacing`` apart, centred at the origin), each with a
    random footprint (fraction of ``spacing`` per side, drawn from
    ``footprint``) and height (from ``height``), standing on ``y = 0``.
    Deterministic for a given ``seed``.
    """
    seed = _check_int("seed", seed, 0)
    nx, nz = check_int_tuple("blocks", blocks, 2, error=MeshError)
    _check_budget("blocks", blocks, 12 * nx * nz + 2)
    h_lo, h_hi = _check_range("height", height)
    f_lo, f_hi = _check_range("footprint", footprint)
    if f_hi > 1:
        raise MeshError(f"footprint: expected fractions of the spacing <= 1, got {footprint!r}")
    spacing = check_positive("spacing", spacing, error=MeshError)
    if not isinstance(ground, bool):
        raise MeshError(f"ground: expected true or false, got {ground!r}")
    rng = np.random.default_rng(seed)
    n = nx * nz
    fx = rng.uniform(f_lo, f_hi, n) * spacing
    fz = rng.uniform(f_lo, f_hi, n) * spacing
    h = rng.uniform(h_lo, h_hi, n)
    ix, iz = np.meshgrid(np.arange(nx), np.arange(nz), indexing="ij")
    cx = (ix.ravel() - (nx - 1) / 2) * spacing
    cz = (iz.ravel() - (nz - 1) / 2) * spacing
    unit = box(size=1.0)
    v = (unit.vertices[None] * np.stack([fx, h, fz], -1)[:, None, :]
         + np.stack([cx, h / 2, cz], -1)[:, None, :]).reshape(-1, 3)
    f = (unit.faces[None] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3)
    if ground:
        gx, gz = nx * spacing / 2, nz * spacing / 2
        base = len(v)
        v = np.concatenate([v, [[-gx, 0, -gz], [gx, 0, -gz], [gx, 0, gz], [-gx, 0, gz]]])
        f = np.concatenate([f, [[base, base + 2, base + 1], [base, base + 3, base + 2]]])
    return Mesh(v, f, name)


GENERATORS = {"sphere": sphere, "torus-knot": torus_knot, "box": box, "city": city}


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "_load":
        _child_main(sys.argv[2:])
    sys.stderr.write("usage: python -m vizlf.geometry.mesh _load SOURCE OUT.npz OPS_JSON PARENT_PID [--arrays]\n")
    raise SystemExit(2)
