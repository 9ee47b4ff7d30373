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
