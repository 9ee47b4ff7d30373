"""Bad mesh files never crash the process and are reported in one line
naming the file and the reason.

The native reader (pymeshlab) runs in a child process
(``vizlf.geometry.mesh._run_child``); a reader crash or failure becomes a
:class:`MeshError`.  Defined results per case are in docs/reliability.md.
"""

from __future__ import annotations

import struct
import sys

import numpy as np
import pytest

from vizlf.geometry import mesh as M
from vizlf.errors import MeshError

from tests._support import SMALL_SCENE, assert_one_line_error, run_cli

PLY_HEAD = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            "end_header\n")

CASES = {
    # name: (file name, bytes, expected reason fragment)
    "truncated-obj-in-vertex": ("t.obj", b"v 0 0 0\nv 1 0 0\nv 0 1", "cannot read mesh"),
    "truncated-obj-in-face": ("t.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2",
                              "the mesh has no triangles"),
    "truncated-ply": ("t.ply", (PLY_HEAD + "0 0 0\n1 0\n").encode(), "cannot read mesh"),
    "wrong-header-ply": ("h.ply", b"plx\nformat ascii 1.0\nend_header\n",
                         "cannot read mesh: Header not found"),
    "wrong-header-off": ("h.off", b"FFO\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
                         "cannot read mesh"),
    "garbage-ply": ("g.ply", None, "cannot read mesh"),
    "garbage-obj": ("g.obj", None, "cannot read mesh"),
    "garbage-stl": ("g.stl", None, "cannot read mesh"),
    "garbage-off": ("g.off", None, "cannot read mesh"),
    "empty-obj": ("e.obj", b"", "cannot read mesh"),
    "zero-faces-obj": ("z.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "the mesh has no triangles"),
    "zero-faces-ply": ("z.ply", (PLY_HEAD.replace("element face 1", "element face 0")
                                 + "0 0 0\n1 0 0\n0 1 0\n").encode(),
                       "the mesh has no triangles"),
    "index-out-of-range-off": ("i.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
                               "face index out of range [0, 3): found 7"),
    # The reader drops such a face or keeps it from one run to the next: the
    # file itself is checked (counts on the OFF line, a comment before them).
    "index-out-of-range-off-inline": ("j.off", b"OFF 3 1 0 # counts\n0 0 0\n1 0 0\n0 1 0\n"
                                      b"3 0 1 5\n", "face index out of range [0, 3): found 5"),
    "negative-index-ply": ("n.ply", (PLY_HEAD + "0 0 0\n1 0 0\n0 1 0\n3 0 1 -5\n").encode(),
                           "cannot read mesh: Bad vertex index in face"),
    # The reader drops faces touching NaN/inf vertices or bad OBJ indices;
    # the message says why (bug mesh-2, fixed).
    "nan-coordinates-ply": ("nan.ply", (PLY_HEAD + "nan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
                                        ).encode(), "vertex coordinates contain NaN or inf"),
    "inf-coordinates-ply": ("inf.ply", (PLY_HEAD + "inf 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
                                        ).encode(), "vertex coordinates contain NaN or inf"),
    "nan-coordinates-obj": ("nan.obj", b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
                            "vertex coordinates contain NaN or inf (line 1)"),
    "index-out-of-range-obj": ("i.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
                               "face index out of range [1, 3] at line 4: found 9"),
    # Bug mesh-1 (fixed): the reader used to spin for up to 30 minutes.
    "stl-claiming-billions": ("x.stl", bytes(80) + (4_000_000_000).to_bytes(4, "little")
                              + bytes(500),
                              "truncated binary STL: header claims 4,000,000,000 triangles"),
    "single-degenerate-triangle": ("d.obj", b"v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n",
                                   "the mesh has no triangles"),
    "single-collinear-triangle": ("c.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
                                  "the mesh has no triangles"),
    "huge-claimed-vertex-count": (
        "big.ply", ("ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\n"
                    "property float x\nproperty float y\nproperty float z\nend_header\n"
                    ).encode() + bytes(100), "MemoryError"),
    "not-a-mesh-extension": ("m.xyz123", b"v 0 0 0\n", "cannot read mesh"),
}


def write(tmp_path, name):
    fname, data, _ = CASES[name]
    path = tmp_path / fname
    path.write_bytes(data if data is not None
                     else np.random.default_rng(len(name)).bytes(4096))
    return path


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_file_gives_one_line_error_naming_file_and_reason(tmp_path, name):
    path = write(tmp_path, name)
    with pytest.raises(MeshError) as info:
        M.load_mesh(path, cache=False)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path) + ": ")
    assert CASES[name][2] in msg, msg


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(MeshError, match=r"nope\.obj: file not found"):
        M.load_mesh(tmp_path / "nope.obj")
    with pytest.raises(MeshError, match="not a regular file"):
        M.load_mesh(tmp_path)


def test_non_manifold_mesh_is_accepted_as_is(tmp_path):
    """Three triangles on one edge, and two touching at a vertex only: not
    an error; the triangles are kept."""
    path = tmp_path / "nm.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 2 2 2\nv 3 2 2\n"
                    "f 1 2 3\nf 1 2 4\nf 1 2 5\nf 3 6 7\n")
    m = M.load_mesh(path, cache=False)
    assert m.n_triangles == 4 and m.n_vertices == 7


def test_large_binary_stl_loads(tmp_path):
    """A 10 MB file (200,000 triangles) is read completely."""
    n = 200_000
    rng = np.random.default_rng(3)
    tri = rng.uniform(-1, 1, (n, 3, 3)).astype(np.float32)
    rec = np.zeros(n, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tri
    path = tmp_path / "big.stl"
    with open(path, "wb") as fh:
        fh.write(bytes(80) + struct.pack("<I", n) + rec.tobytes())
    assert path.stat().st_size > 9_000_000
    m = M.load_mesh(path, cache=False)
    assert m.n_triangles == n
    assert np.all(np.isfinite(m.vertices))


def test_reader_crash_becomes_a_mesh_error(tmp_path, monkeypatch):
    """A child that dies from a signal (as pymeshlab does on some corrupt
    files) is reported, and this process goes on."""
    crasher = tmp_path / "crash.sh"
    crasher.write_text("#!/bin/sh\nkill -SEGV $$\n")
    crasher.chmod(0o755)
    path = tmp_path / "ok.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    monkeypatch.setattr(sys, "executable", str(crasher))
    with pytest.raises(MeshError, match=r"ok\.obj: mesh reader crashed \(SIGSEGV\)"):
        M.load_mesh(path, cache=False)
    # This process is intact: with the real interpreter the file loads.
    monkeypatch.undo()
    assert M.load_mesh(path, cache=False).n_triangles == 1


@pytest.mark.parametrize("vertices, faces, match", [
    ([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], "contain NaN or inf"),
    ([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], "contain NaN or inf"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], r"face index out of range \[0, 3\)"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, -1, 2]], "found -1"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.zeros((0, 3), int), "the mesh has no triangles"),
    ([[0, 0, 0], [1, 0, 0]], [[0, 1]], r"expected \(F, 3\) triangle faces"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], r"expected \(V, 3\) vertices"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0.0, 1.0, 2.0]], "faces must be integers"),
])
def test_in_memory_meshes_are_checked(vertices, faces, match):
    with pytest.raises(MeshError, match=f"^arr: .*{match}"):
        M.Mesh(np.array(vertices, float), np.array(faces), "arr")


@pytest.fixture
def bad_mesh_scene(tmp_path):
    (tmp_path / "junk.ply").write_bytes(np.random.default_rng(9).bytes(2048))
    text = SMALL_SCENE.replace('generator = "box"\nparams = { size = [0.8, 1.0, 0.6] }',
                               'mesh = "junk.ply"')
    path = tmp_path / "junkscene.toml"
    path.write_text(text)
    return path


def test_bad_mesh_in_a_scene_names_the_key_and_the_file(bad_mesh_scene):
    from vizlf.errors import SceneError
    from vizlf.scene import load_scene

    with pytest.raises(SceneError, match=r"^junkscene\.toml: objects\[1\]\.mesh: .*junk\.ply: "
                                         r"cannot read mesh"):
        load_scene(bad_mesh_scene)


def test_bad_mesh_through_the_cli(bad_mesh_scene):
    proc = run_cli(["info", bad_mesh_scene])
    assert_one_line_error(proc, "objects[1].mesh", "junk.ply", "cannot read mesh")


@pytest.mark.parametrize("damage", ["truncated", "garbage", "nan-inside"])
def test_damaged_mesh_cache_entry_is_rebuilt_not_used(tmp_path, monkeypatch, damage):
    """A cache entry that is cut short, overwritten, or holds NaN vertices
    is never returned: the mesh is read again and the entry repaired."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("VIZLF_CACHE", str(cache))
    path = tmp_path / "tet.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    good = M.load_mesh(path)
    (entry,) = (cache / "mesh").glob("*.npz")
    if damage == "truncated":
        entry.write_bytes(entry.read_bytes()[:50])
    elif damage == "garbage":
        entry.write_bytes(np.random.default_rng(0).bytes(500))
    else:
        v = good.vertices.copy()
        v[0, 0] = np.nan
        np.savez(entry, vertices=v, faces=good.faces)
    again = M.load_mesh(path)
    np.testing.assert_array_equal(again.vertices, good.vertices)
    np.testing.assert_array_equal(again.faces, good.faces)
    with np.load(entry, allow_pickle=False) as data:
        np.testing.assert_array_equal(data["vertices"], good.vertices)
