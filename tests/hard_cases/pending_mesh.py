"""PENDING (not collected): bugs found in vizlf/mesh.py.

BUG mesh-1 -- ``load_mesh`` hangs for up to ``_CHILD_TIMEOUT_S`` (30 min)
on a tiny binary STL whose header claims 4,000,000,000 triangles: the
child's native reader spins (CPU-bound, no memory growth) reading past the
end of a 584-byte file; the parent waits for the timeout.  Input: 80 zero
bytes, ``struct.pack("<I", 4_000_000_000)``, 500 zero bytes, ``x.stl``.
Expected: a prompt MeshError naming the file, e.g. "x.stl: truncated
binary STL: header claims 4000000000 triangles (200000000084 bytes), file
has 584 bytes" -- check the size before reading (binary STL is exactly
84 + 50 n bytes; likewise binary PLY element counts), and/or a child
timeout proportional to the file size.

BUG mesh-2 -- the reason is wrong for NaN/inf coordinates and out-of-range
OBJ indices: pymeshlab silently drops the faces that use them, and the
error says "the mesh has no triangles" (a mesh with other valid faces
loads with those faces missing, no warning).  Input: PLY with vertex
``nan 0 0`` used by its only face; OBJ ``f 1 2 9`` with 3 vertices.
Expected: "...: vertex coordinates contain NaN or inf" / "...: face index
out of range [0, 3): found 9" (the checks exist in ``_child_pipeline`` but
run after the reader has dropped the faces; count faces in the file or
compare the reader's face count with the file's header).

Run with ``pytest tests/hard_cases/pending_mesh.py`` (mesh-1 takes 60 s).
"""

import struct

import pytest

from vizlf import mesh as M
from vizlf._validation import MeshError

from .test_bad_meshes import PLY_HEAD


def test_stl_claiming_billions_of_triangles_fails_fast(tmp_path, monkeypatch):
    path = tmp_path / "x.stl"
    path.write_bytes(bytes(80) + struct.pack("<I", 4_000_000_000) + bytes(500))
    monkeypatch.setattr(M, "_CHILD_TIMEOUT_S", 60)
    with pytest.raises(MeshError) as info:
        M.load_mesh(path, cache=False)
    assert "timed out" not in str(info.value)


@pytest.mark.parametrize("name, data, reason", [
    ("nan.ply", (PLY_HEAD + "nan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").encode(), "NaN"),
    ("i.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "face index out of range"),
])
def test_reason_names_the_bad_value(tmp_path, name, data, reason):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(MeshError, match=reason):
        M.load_mesh(path, cache=False)
