"""Meshes: loading through the isolated pymeshlab child, its failures, the
cache, processing, generators and transforms."""

import math
import struct
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.geometry import mesh as M
from vizlf.errors import MeshError


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path / "cache"))


def signed_volume(m: M.Mesh) -> float:
    p = m.vertices[m.faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6)


def area(m: M.Mesh) -> float:
    p = m.vertices[m.faces]
    return float(np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum() / 2)


def assert_closed_oriented(m: M.Mesh):
    """Every directed edge appears once and its reverse once: a closed,
    consistently oriented 2-manifold."""
    f = m.faces.astype(np.int64)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    keys = directed[:, 0] * m.n_vertices + directed[:, 1]
    rev = directed[:, 1] * m.n_vertices + directed[:, 0]
    assert len(np.unique(keys)) == len(keys), "an edge is used twice in the same direction"
    assert np.array_equal(np.sort(keys), np.sort(rev)), "an edge has no opposite"


# ---------------------------------------------------------------- bad files

PLY_HEADER = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
              "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
              "end_header\n")


def write(path, data):
    if isinstance(data, str):
        path.write_text(data)
    else:
        path.write_bytes(data)
    return path


def bad_files(tmp_path):
    nut = M.sample_path("nut").read_bytes()
    garbage = np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes()
    binary_nan = (PLY_HEADER.replace("ascii", "binary_little_endian").encode()
                  + np.array([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]], np.float32).tobytes()
                  + struct.pack("<B3i", 3, 0, 1, 2))
    return {
        "truncated.ply": (nut[: len(nut) // 2], "Unexpected EOF"),
        "header.ply": ("plx\nformat ascii 1.0\nend_header\n", "Header not found"),
        "garbage.ply": (garbage, "cannot read mesh"),
        "garbage.obj": (garbage, "cannot read mesh"),
        "empty.obj": ("", "cannot read mesh"),
        # pymeshlab drops NaN vertices and their faces on load; the file says why.
        "nan.ply": (binary_nan, "the mesh has no triangles: vertex coordinates contain "
                                "NaN or inf$"),
        "inf.ply": (PLY_HEADER + "0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n",
                    "vertex coordinates contain NaN or inf"),
        "nan.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 1 0\nf 1 2 3\nf 2 4 3\n",
                    r"^\S+nan\.obj: vertex coordinates contain NaN or inf \(line 4\)$"),
        "index.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n",
                      r"face index out of range \[1, 3\] at line 5: found 9$"),
        # Not 84 + 50 n bytes: the reader would take it for ASCII and spin.
        "claims.stl": (bytes(80) + struct.pack("<I", 4_000_000_000) + bytes(500),
                       r"cannot read mesh: truncated binary STL: header claims 4,000,000,000 "
                       r"triangles \(200,000,000,084 bytes\), file has 584 bytes$"),
        "trailing.stl": (bytes(80) + struct.pack("<I", 1) + bytes(50 + 7),
                         r"binary STL size mismatch: header claims 1 triangles \(134 bytes\), "
                         r"file has 141 bytes$"),
        "short.stl": (bytes(40), r"truncated binary STL: 40 bytes, shorter than its 84-byte "
                                 r"header$"),
        # The OFF reader keeps bad indices (and then corrupts its heap at exit).
        "range.off": ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
                      r"face index out of range \[0, 3\): found 7"),
        "range.ply": (PLY_HEADER + "0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n", "Bad vertex index"),
        "points.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
    }


@pytest.mark.parametrize("name", [
    "truncated.ply", "header.ply", "garbage.ply", "garbage.obj", "empty.obj", "nan.ply",
    "inf.ply", "nan.obj", "index.obj", "claims.stl", "trailing.stl",
    "short.stl", "range.off", "range.ply", "points.obj"])
def test_bad_file_is_a_one_line_error_naming_the_file(tmp_path, name):
    data, reason = bad_files(tmp_path)[name]
    path = write(tmp_path / name, data)
    with pytest.raises(MeshError, match=reason) as info:
        M.load_mesh(path)
    message = str(info.value)
    assert message.startswith(str(path) + ": ")
    assert "\n" not in message


def test_stl_of_either_kind_still_loads(tmp_path):
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    # A binary header may itself start with "solid": the size decides.
    binary = (b"solid but binary".ljust(80, b"\0") + struct.pack("<I", 1)
              + np.zeros(3, np.float32).tobytes() + tri.tobytes() + bytes(2))
    ascii_ = ("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
              "vertex 0 1 0\nendloop\nendfacet\nendsolid t\n")
    for name, data in (("b.stl", binary), ("a.stl", ascii_)):
        m = M.load_mesh(write(tmp_path / name, data), cache=False)
        assert m.n_triangles == 1
        assert np.allclose(np.sort(m.vertices, axis=0), np.sort(tri, axis=0))


def test_obj_with_valid_relative_indices_loads(tmp_path):
    m = M.load_mesh(write(tmp_path / "r.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"),
                    cache=False)
    assert m.n_triangles == 1


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(MeshError, match=r"nope\.ply: file not found"):
        M.load_mesh(tmp_path / "nope.ply")
    with pytest.raises(MeshError, match="not a regular file"):
        M.load_mesh(tmp_path)


def test_unreadable_file(tmp_path, monkeypatch):
    path = write(tmp_path / "locked.obj", "v 0 0 0\n")

    def denied(p):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(M, "_file_digest", denied)
    with pytest.raises(MeshError, match=r"locked\.obj: cannot read file \(Permission denied\)"):
        M.load_mesh(path)


def test_quads_are_triangulated_and_duplicates_removed(tmp_path):
    path = write(tmp_path / "quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 0\n"
                                        "f 1 2 3 4\nf 1 2 3 4\n")
    m = M.load_mesh(path)
    assert m.n_triangles == 2 and m.n_vertices == 4
    assert np.isclose(area(m), 1.0)


def test_child_crash_becomes_mesh_error(tmp_path, monkeypatch):
    path = write(tmp_path / "ok.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    monkeypatch.setattr(M.subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(
        a[0], -11, "", ""))
    with pytest.raises(MeshError, match=r"ok\.obj: mesh reader crashed \(SIGSEGV\)"):
        M.load_mesh(path, cache=False)
    monkeypatch.setattr(M.subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(
        a[0], 1, "", ""))
    with pytest.raises(MeshError, match="mesh reader failed with exit code 1"):
        M.load_mesh(path, cache=False)

    def timeout(*a, **k):
        raise subprocess.TimeoutExpired(a[0], 1)
    monkeypatch.setattr(M.subprocess, "run", timeout)
    with pytest.raises(MeshError, match="mesh reader timed out"):
        M.load_mesh(path, cache=False)
    monkeypatch.setattr(M.subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(
        a[0], 0, "", ""))
    with pytest.raises(MeshError, match="mesh reader produced no result"):
        M.load_mesh(path, cache=False)


def test_samples():
    bunny = M.load_mesh("sample:bunny")
    assert bunny.name == "bunny" and bunny.n_triangles == 56172
    assert M.load_mesh("sample:nut").n_triangles > 0
    with pytest.raises(MeshError, match="sample:teapot: unknown sample, expected one of"):
        M.load_mesh("sample:teapot")


def test_sample_of_a_missing_package(monkeypatch):
    monkeypatch.setitem(M.SAMPLES, "ghost", ("no_such_package_xyz", "a.ply"))
    with pytest.raises(MeshError, match="package no_such_package_xyz is not installed"):
        M.sample_path("ghost")
    monkeypatch.setitem(M.SAMPLES, "ghost", ("pymeshlab", "no/such/file.ply"))
    with pytest.raises(MeshError, match="is missing from the pymeshlab package"):
        M.sample_path("ghost")


# ---------------------------------------------------------------- processing, cache

def test_decimation_is_exact():
    assert M.load_mesh("sample:bunny", decimate=38510).n_triangles == 38510
    # An open surface reaches odd counts too (a boundary edge is split).
    s = M.sphere(radius=1.0, resolution=32)
    centroid_y = s.vertices[s.faces].mean(axis=1)[:, 1]
    cap = M.Mesh(s.vertices, s.faces[centroid_y > 0], "cap")
    for n in (301, 300):
        d = M.process(cap, decimate=n)
        assert d.n_triangles == n
        assert abs(area(d) / area(cap) - 1) < 0.05


def test_decimation_limits():
    with pytest.raises(MeshError, match="cannot decimate to 9999 triangles: the mesh has only "
                                        "5804"):
        M.load_mesh("sample:cow", decimate=9999)
    # The cow is closed (F = 2V - 4): edge collapses keep the count even.
    with pytest.raises(MeshError, match=r"cannot decimate to exactly 1001 triangles"):
        M.load_mesh("sample:cow", decimate=1001)
    with pytest.raises(MeshError, match="decimate: expected a positive integer"):
        M.load_mesh("sample:cow", decimate=0)
    with pytest.raises(MeshError, match="subdivide: expected a non-negative integer"):
        M.load_mesh("sample:cow", subdivide=-1)


def test_subdivision_quadruples_and_keeps_the_surface_closed():
    cow = M.load_mesh("sample:cow")
    fine = M.load_mesh("sample:cow", subdivide=1)
    assert fine.n_triangles == 4 * cow.n_triangles
    assert_closed_oriented(fine)
    # Loop subdivision shrinks a convex-ish surface slightly, never grows it much.
    assert 0.9 < signed_volume(fine) / signed_volume(cow) < 1.0


def test_process_generated_mesh():
    s = M.sphere(radius=1.0, resolution=32)
    d = M.process(s, decimate=500)
    assert d.n_triangles == 500
    assert M.process(s) is s
    assert M.process(s, subdivide=1).n_triangles == 4 * s.n_triangles


def test_cache_hit_skips_the_child_and_survives_corruption(tmp_path, monkeypatch):
    first = M.load_mesh("sample:cow", decimate=1000)
    entries = list((tmp_path / "cache" / "mesh").glob("*.npz"))
    assert len(entries) == 1

    def no_child(*a, **k):
        raise AssertionError("the child ran despite a cache entry")
    with monkeypatch.context() as mp:
        mp.setattr(M, "_run_child", no_child)
        again = M.load_mesh("sample:cow", decimate=1000)
    assert np.array_equal(first.vertices, again.vertices)
    assert np.array_equal(first.faces, again.faces)
    entries[0].write_bytes(b"not a zip file")
    rebuilt = M.load_mesh("sample:cow", decimate=1000)
    assert np.array_equal(first.faces, rebuilt.faces)
    with np.load(entries[0], allow_pickle=False) as data:
        assert np.array_equal(data["faces"], first.faces)
    M.load_mesh("sample:cow", decimate=1200)
    assert len(list((tmp_path / "cache" / "mesh").glob("*.npz"))) == 2


def test_cache_key_follows_the_file_bytes(tmp_path):
    path = write(tmp_path / "t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert M.load_mesh(path).bounds[1, 0] == 1.0
    write(path, "v 0 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\n")
    assert M.load_mesh(path).bounds[1, 0] == 2.0


# ---------------------------------------------------------------- Mesh

def test_mesh_validation():
    v = np.eye(3)
    with pytest.raises(MeshError, match=r"m: expected \(V, 3\) vertices, got shape \(3, 2\)"):
        M.Mesh(np.zeros((3, 2)), [[0, 1, 2]], "m")
    with pytest.raises(MeshError, match="m: the mesh has no triangles"):
        M.Mesh(v, np.zeros((0, 3), int), "m")
    with pytest.raises(MeshError, match=r"expected \(F, 3\) triangle faces, got shape \(1, 4\)"):
        M.Mesh(v, [[0, 1, 2, 0]], "m")
    with pytest.raises(MeshError, match="faces must be integers"):
        M.Mesh(v, [[0.0, 1.0, 2.0]], "m")
    with pytest.raises(MeshError, match="m: vertex coordinates contain NaN or inf"):
        M.Mesh([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]], [[0, 1, 2]], "m")
    with pytest.raises(MeshError, match=r"face index out of range \[0, 3\): found 3"):
        M.Mesh(v, [[0, 1, 3]], "m")
    with pytest.raises(MeshError, match="found -1"):
        M.Mesh(v, [[0, 1, -1]], "m")
    with pytest.raises(MeshError, match="must be numeric arrays"):
        M.Mesh([["a", "b", "c"]], [[0, 1, 2]], "m")


def test_mesh_arrays_are_typed_and_read_only():
    m = M.Mesh(np.eye(3, dtype=np.float32), np.array([[0, 1, 2]], np.int64))
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int32
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 5.0
    assert m.bounds.shape == (2, 3)


def test_normals_are_unit_or_zero_never_nan():
    # Two triangles plus a degenerate one and an unreferenced vertex.
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [5, 5, 5]]
    m = M.Mesh(v, [[0, 1, 2], [0, 1, 3], [0, 0, 1]])
    assert np.allclose(m.face_normals[0], [0, 0, 1])
    assert np.allclose(m.face_normals[1], [0, -1, 0])
    assert np.array_equal(m.face_normals[2], [0, 0, 0])
    vn = m.vertex_normals
    assert np.all(np.isfinite(vn))
    assert np.array_equal(vn[4], [0, 0, 0])
    assert np.allclose(vn[0], np.array([0, -1, 1]) / math.sqrt(2))  # equal areas
    assert np.allclose(vn[2], [0, 0, 1])


def test_vertex_normals_are_area_weighted():
    # A big triangle in z=0 and a small one in x=0 share vertex 0.
    m = M.Mesh([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 0.5], [0, 0.5, 0]],
               [[0, 1, 2], [0, 3, 4]])
    expected = np.array([-0.25, 0, 4.0])  # sum of face cross products (2 x area x normal)
    expected /= np.linalg.norm(expected)
    assert np.allclose(m.vertex_normals[0], expected)


def test_sphere_normals_point_outwards():
    s = M.sphere(radius=2.0, resolution=24)
    radial = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    assert np.all(np.sum(s.vertex_normals * radial, axis=1) > 0.99)


# ---------------------------------------------------------------- generators

def test_sphere_is_closed_with_the_right_area_and_volume():
    s = M.sphere(radius=2.0, resolution=64)
    assert_closed_oriented(s)
    assert abs(area(s) / (4 * math.pi * 4) - 1) < 0.01
    assert abs(signed_volume(s) / (4 / 3 * math.pi * 8) - 1) < 0.02
    assert np.allclose(np.linalg.norm(s.vertices, axis=1), 2.0)


def test_torus_knot_is_a_closed_tube_of_the_right_volume():
    k = M.torus_knot(p=2, q=3, R=1.0, r=0.4, tube=0.1, resolution=(600, 24))
    assert_closed_oriented(k)
    # Volume of a thin tube = pi * tube^2 * centre-line length (Pappus).
    t = np.linspace(0, 2 * np.pi, 200001)
    rho = 1.0 + 0.4 * np.cos(3 * t)
    c = np.stack([rho * np.cos(2 * t), 0.4 * np.sin(3 * t), rho * np.sin(2 * t)], -1)
    length = np.linalg.norm(np.diff(c, axis=0), axis=1).sum()
    assert abs(signed_volume(k) / (math.pi * 0.01 * length) - 1) < 0.02


def test_box_and_city():
    b = M.box(size=[1, 2, 3])
    assert_closed_oriented(b)
    assert np.isclose(signed_volume(b), 6.0)
    assert np.allclose(b.bounds, [[-0.5, -1, -1.5], [0.5, 1, 1.5]])
    c1 = M.city(seed=3, blocks=(4, 5), height=(1.0, 2.0))
    c2 = M.city(seed=3, blocks=(4, 5), height=(1.0, 2.0))
    c3 = M.city(seed=4, blocks=(4, 5), height=(1.0, 2.0))
    assert c1.n_triangles == 20 * 12 + 2
    assert np.array_equal(c1.vertices, c2.vertices)
    assert not np.array_equal(c1.vertices, c3.vertices)
    buildings = c1.vertices[: 20 * 8].reshape(20, 8, 3)
    heights = buildings[:, :, 1].max(axis=1)
    assert np.all((heights >= 1.0) & (heights <= 2.0))
    assert np.allclose(buildings[:, :, 1].min(axis=1), 0.0)
    assert M.city(ground=False, blocks=(2, 2)).n_triangles == 48


@pytest.mark.parametrize("call, message", [
    (lambda: M.sphere(radius=-1), "radius: expected a finite positive number"),
    (lambda: M.sphere(resolution=2), "resolution: expected an integer >= 3"),
    (lambda: M.torus_knot(p=2, q=4), "q: expected p and q to be coprime"),
    (lambda: M.torus_knot(R=1.0, r=1.0), "r: expected less than R=1.0"),
    (lambda: M.torus_knot(tube=0), "tube: expected a finite positive number"),
    (lambda: M.torus_knot(resolution=[2, 8]), "resolution: expected 2 >= 3 integers"),
    (lambda: M.box(size=[1, 0, 1]), "size: expected 3 positive numbers"),
    (lambda: M.box(size="big"), "size: expected a number"),
    (lambda: M.city(height=[3, 1]), r"height: expected \[min, max\] of positive numbers"),
    (lambda: M.city(footprint=[0.5, 1.5]), "footprint: expected fractions of the spacing"),
    (lambda: M.city(seed=-1), "seed: expected an integer >= 0"),
    (lambda: M.city(ground=1), "ground: expected true or false"),
    (lambda: M.city(blocks=[0, 3]), "blocks: expected 2 positive integers"),
    # Above the triangle budget: refused before allocating (2**40 would ask
    # for terabytes, 2**63 - 1 for an array numpy cannot even describe).
    (lambda: M.sphere(resolution=2**40), r"resolution: 1099511627776 would generate "
                                         r"1,208,925,819,612,430,151,450,624 triangles"),
    (lambda: M.sphere(resolution=2**63 - 1), r"resolution: .* \(about .* GB\); "
                                             r"at most 16,777,216"),
    (lambda: M.torus_knot(resolution=[4096, 4096]), r"resolution: \[4096, 4096\] would "
                                                    r"generate 33,554,432 triangles"),
    (lambda: M.city(blocks=[2000, 2000]), r"blocks: \[2000, 2000\] would generate "
                                          r"48,000,002 triangles"),
])
def test_generator_argument_errors_start_with_the_argument(call, message):
    with pytest.raises(MeshError, match="^" + message):
        call()


def test_triangle_budget_is_inclusive():
    # The largest sphere within the budget: 2 n (n // 2 - 1) <= 2**24 at n = 4096.
    assert 2 * 4096 * (4096 // 2 - 1) <= M.MAX_GENERATED_TRIANGLES
    with pytest.raises(MeshError, match="would generate"):
        M.sphere(resolution=4098)
    assert M.city(blocks=(3, 3)).n_triangles == 12 * 9 + 2


# ---------------------------------------------------------------- transforms

def test_rotation_order_is_x_then_y_then_z():
    m = M.Mesh([[0, 1, 0], [1, 1, 0], [0, 1, 1]], [[0, 1, 2]])
    out = M.transform(m, rotate=(90, 90, 0))
    assert np.allclose(out.vertices[0], [1, 0, 0])  # Rx: y -> z, then Ry: z -> x
    moved = M.transform(m, scale=2.0, translate=(1, 2, 3))
    assert np.allclose(moved.vertices[1], [3, 4, 3])
    with pytest.raises(MeshError, match="scale: expected a finite positive number"):
        M.transform(m, scale=0)
    with pytest.raises(MeshError, match="rotate: expected 3 numbers"):
        M.transform(m, rotate=(1, 2))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-720, 720), min_size=3, max_size=3), st.floats(0.1, 10))
def test_transform_is_a_similarity(angles, scale):
    r = M.rotation_matrix(angles)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0)
    b = M.box(size=1.0)
    out = M.transform(b, rotate=angles, scale=scale, translate=(1, -2, 3))
    assert np.isclose(signed_volume(out), scale ** 3)
    assert np.all(np.isfinite(out.vertex_normals))


def test_merge():
    a, b = M.box(), M.transform(M.box(), translate=(3, 0, 0))
    m = M.merge([a, b], "two")
    assert m.n_triangles == 24 and m.faces.max() == 15
    assert np.isclose(signed_volume(m), 2.0)
    with pytest.raises(MeshError, match="nothing to merge"):
        M.merge([], "none")
