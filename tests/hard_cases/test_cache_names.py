"""A scene's name never becomes a path (issue 13, class 2).

Cache entries are named by a hash of their inputs plus a sanitized,
length-limited slug (:func:`vizlf.store.cache_entry`): traversal, absolute
names, separators, control characters, NUL and very long names all stay
inside the cache folder.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vizlf import store
from vizlf import visibility as V
from vizlf.cli import main
from vizlf.scene import load_scene

HOSTILE = ["../../escaped", "/tmp/absolute", "a/b", ".", "..", "line\nbreak", "nul\u0000x",
           "x" * 300, "", "-", "\u00e9t\u00e9 \u2603", "C:\\win", "~root", ".hidden"]


def inside(path, root) -> bool:
    return os.path.commonpath([os.path.realpath(path), os.path.realpath(root)]) \
        == os.path.realpath(root)


@pytest.mark.parametrize("name", HOSTILE)
def test_entry_names_stay_in_the_cache(tmp_path, monkeypatch, name):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path / "cache"))
    path = store.cache_entry("visibility", "scene-hash|nmax=1", name)
    assert path.parent == tmp_path / "cache" / "visibility"
    assert path.name.endswith(".zarr") and not path.name.startswith(".")
    assert len(path.name) <= store.SLUG_MAX + 1 + 24 + len(".zarr")
    assert all(c.isascii() and (c.isalnum() or c in "-_.") for c in path.name)
    assert store.is_cache_entry(path)


@given(st.text(max_size=400), st.text(min_size=1, max_size=50))
def test_any_slug_and_key_give_a_safe_name(name, key):
    path = store.cache_entry("lightfield", key, name)
    assert path.parent.name == "lightfield" and "/" not in path.name
    assert store.slug(name) == store.slug(store.slug(name))  # stable


def test_entries_differ_exactly_when_keys_do(tmp_path, monkeypatch):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path))
    a = store.cache_entry("mesh", "k1", "same")
    assert a == store.cache_entry("mesh", "k1", "same")
    assert a != store.cache_entry("mesh", "k2", "same")
    assert a.suffix == ".npz"


def test_bad_kind_and_key_are_refused():
    with pytest.raises(ValueError, match="kind: expected one of visibility, lightfield, mesh"):
        store.cache_entry("../x", "k", "s")
    with pytest.raises(ValueError, match="key: expected a non-empty string"):
        store.cache_entry("mesh", "", "s")


def test_default_cache_folder_follows_the_platform(monkeypatch):
    import platformdirs

    monkeypatch.delenv("VIZLF_CACHE", raising=False)
    assert store.cache_root() == platformdirs.user_cache_path("vizlf", appauthor=False)


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/vizlf-abs-name", "nul\u0000x",
                                  "x" * 300])
def test_hostile_scene_names_build_inside_the_cache(small_scene_path, tmp_path, monkeypatch,
                                                    capsys, name):
    cache = tmp_path / "cache"
    monkeypatch.setenv("VIZLF_CACHE", str(cache))
    text = small_scene_path.read_text().replace('name = "hard"\n', "", 1)
    scene_file = tmp_path / "s.toml"
    escaped = name.replace("\u0000", "\\u0000")
    scene_file.write_text(f'name = "{escaped}"\n' + text)
    assert load_scene(scene_file).name == name
    code = main(["build", str(scene_file)])
    err = capsys.readouterr().err
    assert code == 0, err
    written = [p for p in tmp_path.rglob("*") if p.suffix == ".zarr"]
    assert written and all(inside(p, cache) for p in written)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache", "s.toml"]
    assert not os.path.exists("/tmp/vizlf-abs-name-visibility.zarr")
    # The default path is the one `vizlf build` wrote.
    assert V.default_field_path(load_scene(scene_file)).is_dir()


def fill_cache(root, sizes_and_ages):
    """Entries with the given sizes (bytes) and ages (seconds before now)."""
    import time

    now = time.time()
    paths = []
    for i, (size, age) in enumerate(sizes_and_ages):
        path = store.cache_entry("mesh", f"key{i}", f"m{i}")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"x" * size)
        os.utime(path, (now - age, now - age))
        paths.append(path)
    return now, paths


def test_prune_by_age_then_size_removes_only_vizlf_entries(tmp_path, monkeypatch):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path))
    now, (old, mid, new) = fill_cache(tmp_path, [(100, 10 * 86400), (300, 3600), (200, 60)])
    foreign = tmp_path / "mesh" / "notes.txt"
    foreign.write_text("keep")
    (tmp_path / "mine").mkdir()
    assert [e.path for e in store.cache_entries()] == [old, mid, new]
    assert store.prune_cache(older_than=86400, dry_run=True, now=now)[0].path == old
    assert old.exists()  # a dry run removes nothing
    removed = store.prune_cache(older_than=86400, max_bytes=250, now=now)
    assert [e.path for e in removed] == [old, mid]  # then the oldest beyond the size
    assert new.exists() and foreign.read_text() == "keep" and (tmp_path / "mine").is_dir()


def test_prune_cleans_dead_writers_temporaries_and_restores_hidden_fields(tmp_path,
                                                                           monkeypatch):
    import numpy as np

    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path))
    entry = store.cache_entry("visibility", "k", "scene")
    store.save_field(entry, {"a": np.zeros(3, np.int32)}, kind="visibility", params={},
                     scene_hash="h")
    host = store._io.owner_tag().split("@")[0]
    dead = 2**22 + 12345  # above the default pid_max: never alive
    entry.rename(entry.with_name(f".{entry.name}.{host}@{dead}.old"))  # killed mid-swap
    litter = entry.with_name(f".{entry.name}.{host}@{dead}.x1.tmp")
    litter.mkdir()
    assert store.prune_cache(max_bytes=1 << 30) == []
    assert sorted(p.name for p in entry.parent.iterdir()) == [entry.name]
    store.load_field(entry, kind="visibility")


def test_cache_command(capsys, tmp_path, monkeypatch):
    import json

    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path))
    # (Not the tree's compiled kernels: prune would also remove stale ones.)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    fill_cache(tmp_path, [(100, 10 * 86400), (300, 60)])
    assert main(["cache", "list", "--json", str(tmp_path / "l.json")]) == 0
    out = capsys.readouterr().out
    assert "2 entries, 400 B" in out and "m0-" in out
    listed = json.loads((tmp_path / "l.json").read_text())
    assert [e["bytes"] for e in listed["entries"]] == [100, 300]
    assert main(["cache", "prune", "--older-than", "7d"]) == 0
    assert "1 entries, 100 B" in capsys.readouterr().out
    assert [e.bytes for e in store.cache_entries()] == [300]
    assert main(["cache", "prune", "--max-size", "0", "--dry-run"]) == 0
    assert len(store.cache_entries()) == 1


@pytest.mark.parametrize("args, fragment", [
    (["prune"], "give --older-than AGE and/or --max-size SIZE"),
    (["prune", "--older-than", "3x"], "--older-than: expected a number with an optional unit"),
    (["prune", "--max-size=-1G"], "--max-size: expected a number with an optional unit"),
    (["prune", "--max-size", "nan"], "--max-size: expected a number"),
])
def test_cache_command_bad_arguments(capsys, tmp_path, monkeypatch, args, fragment):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path))
    assert main(["cache", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def test_prune_arguments_are_checked():
    with pytest.raises(ValueError, match="max_bytes: expected a non-negative size"):
        store.prune_cache(max_bytes=-1)
    with pytest.raises(ValueError, match="older_than: expected a non-negative age"):
        store.prune_cache(older_than=float("nan"))
