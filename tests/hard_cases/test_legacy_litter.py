"""Litter of the previous naming scheme (issue 13, class 3).

Before temporaries were tagged with ``host@pid``, a killed writer left
``.NAME.XXXXXXXX.tmp`` (tempfile's 8 random characters, no owner) and, killed
mid-swap, the old field hidden as ``.NAME.old-PID``; the mesh child's folder
was ``vizlf-mesh-XXXXXXXX``; the cache had ``fields/<scene name>-*.zarr`` and
``meshes/<sha256>.npz``.  What is provably stale goes (a dead PID; with no
PID, a day untouched), what may be a live writer's or someone else's stays.
"""

from __future__ import annotations

import json
import os
import subprocess
import time

import numpy as np

from vizlf import _io, store

from tests._support import run_cli

DAY = 24 * 3600


def dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def age(path, seconds) -> None:
    """Set the mtime of ``path`` and everything in it ``seconds`` back."""
    when = time.time() - seconds
    for folder, dirs, files in os.walk(path):
        for name in dirs + files:
            os.utime(os.path.join(folder, name), (when, when))
    os.utime(path, (when, when))


def save(path, value) -> None:
    store.save_field(path, {"a": np.full((2, 2), value, np.int32)}, kind="visibility",
                     params={"v": value}, scene_hash="h")


def value_of(path) -> int:
    arrays, params, _ = store.load_field(path, kind="visibility", scene_hash="h")
    assert np.all(arrays["a"] == params["v"])
    return params["v"]


def test_stale_untagged_temporaries_beside_a_field_go_and_live_ones_stay(tmp_path):
    field = tmp_path / "f.zarr"
    save(field, 1)
    old_tmp = tmp_path / ".f.zarr.k3j_x9q2.tmp"  # a writer killed two days ago
    save(old_tmp, 7)
    age(old_tmp, 2 * DAY)
    fresh_tmp = tmp_path / ".f.zarr.ab12cd34.tmp"  # may be an old vizlf writing now
    save(fresh_tmp, 8)
    dead_old = tmp_path / f".f.zarr.old-{dead_pid()}"
    save(dead_old, 9)
    live_old = tmp_path / f".f.zarr.old-{os.getpid()}"
    save(live_old, 10)
    notes = tmp_path / ".f.zarr.notes"  # not a temporary's name
    notes.write_text("keep")
    save(field, 2)
    assert value_of(field) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["f.zarr", fresh_tmp.name, live_old.name, notes.name])


def test_a_field_hidden_by_the_old_swap_is_restored(tmp_path):
    field = tmp_path / "f.zarr"
    save(tmp_path / f".f.zarr.old-{dead_pid()}", 5)  # killed between the renames
    assert value_of(field) == 5
    assert [p.name for p in tmp_path.iterdir()] == ["f.zarr"]


def test_stale_untagged_temporary_files_and_mesh_folders_go(tmp_path):
    old = tmp_path / ".out.png.k3j_x9q2.tmp.png"
    fresh = tmp_path / ".out.png.ab12cd34.tmp.png"
    for p in (old, fresh):
        p.write_bytes(b"partial")
    age(old, 2 * DAY)
    _io.atomic_write_bytes(tmp_path / "out.png", b"png")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["out.png", fresh.name])
    mesh_dirs = {name: tmp_path / name for name in
                 ("vizlf-mesh-k3j_x9q2", "vizlf-mesh-ab12cd34", "vizlf-mesh-notes")}
    for name, folder in mesh_dirs.items():
        folder.mkdir()
        (folder / "out.npz").write_bytes(b"x" * 100)
        if name != "vizlf-mesh-ab12cd34":
            age(folder, 2 * DAY)
    assert _io.clean_stale(tmp_path, "vizlf-mesh-", legacy="") == ["vizlf-mesh-k3j_x9q2"]
    assert mesh_dirs["vizlf-mesh-ab12cd34"].exists() and mesh_dirs["vizlf-mesh-notes"].exists()


def _legacy_cache(root) -> dict:
    fields, meshes = root / "fields", root / "meshes"
    meshes.mkdir(parents=True)
    save(fields / "tiny-visibility.zarr", 1)
    save(fields / f".tiny-lightfield-front-a.zarr.old-{dead_pid()}", 2)
    stale_tmp = fields / ".tiny-visibility.zarr.k3j_x9q2.tmp"
    save(stale_tmp, 3)
    age(stale_tmp, 2 * DAY)
    mesh = meshes / f"{'a' * 64}.npz"
    np.savez(mesh, vertices=np.zeros((3, 3)), faces=np.array([[0, 1, 2]]))
    foreign = {fields / "notes.txt": None, fields / "other.zarr": None,
               meshes / f"{'b' * 64}.npz": None, meshes / "README": None}
    (fields / "notes.txt").write_text("keep")
    (fields / "other.zarr").mkdir()
    (fields / "other.zarr" / "zarr.json").write_text(json.dumps(
        {"zarr_format": 3, "node_type": "group", "attributes": {"format": "someone"}}))
    np.savez(meshes / f"{'b' * 64}.npz", points=np.zeros(3))
    (meshes / "README").write_text("keep")
    return foreign


def test_cache_prune_removes_the_old_layout_but_nothing_else(tmp_path):
    root = tmp_path / "cache"
    foreign = _legacy_cache(root)
    env = {"VIZLF_CACHE": str(root), "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    r = run_cli(["cache", "list", "--json", tmp_path / "list.json"], env_extra=env)
    assert r.returncode == 0, r.stderr
    listed = json.loads((tmp_path / "list.json").read_text())["entries"]
    assert sorted((e["kind"], os.path.basename(e["path"])) for e in listed) == [
        ("legacy fields", "tiny-visibility.zarr"), ("legacy meshes", f"{'a' * 64}.npz")]
    # Any prune removes them, however fresh: this vizlf never reads them.
    r = run_cli(["cache", "prune", "--older-than", "30d"], env_extra=env)
    assert r.returncode == 0, r.stderr
    assert "tiny-visibility.zarr" in r.stdout
    left = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.parent in
                  (root / "fields", root / "meshes"))
    assert left == sorted(str(p.relative_to(root)) for p in foreign)
    # Once only vizlf's things were in them, the folders go as well.
    for p in foreign:
        _io.remove_tree(p)
    save(root / "fields" / "again-visibility.zarr", 4)
    r = run_cli(["cache", "prune", "--max-size", "1G"], env_extra=env)
    assert r.returncode == 0, r.stderr
    assert not (root / "fields").exists() and not (root / "meshes").exists()
