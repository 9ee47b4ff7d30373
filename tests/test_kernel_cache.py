"""numba's cache of vizlf's kernels is keyed by the sources of every module a
kernel may inline (vizlf._kernel_cache): a kernel never runs machine code
compiled from other sources than the ones imported."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numba

import vizlf
from vizlf._kernel_cache import PREFIX, cache_dir, kernel_sources_key

PACKAGE = Path(vizlf.__file__).resolve().parent


def _copy(tmp_path) -> Path:
    copy = tmp_path / "vizlf"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def test_the_key_changes_when_only_an_inlined_module_changes(tmp_path):
    key = kernel_sources_key(str(PACKAGE))
    copy = _copy(tmp_path)
    # The sources decide, not where they are.
    assert kernel_sources_key(str(copy)) == key
    # The fused relight kernel (methods.py) inlines resampling.py's
    # functions: changing resampling.py alone, which numba's own check
    # (methods.py's time stamp) does not see, changes the folder.
    f = copy / "lightfield" / "resampling.py"
    f.write_bytes(f.read_bytes().replace(b"DEPTH_REJECT = 2.5", b"DEPTH_REJECT = 2.25"))
    changed = kernel_sources_key(str(copy))
    assert changed != key
    assert cache_dir(str(copy), {}) != cache_dir(str(PACKAGE), {})
    # A module without compiled functions cannot be inlined: no recompile.
    g = copy / "errors.py"
    g.write_text(g.read_text() + "\n# a comment\n")
    assert kernel_sources_key(str(copy)) == changed


def test_numba_caches_the_kernels_in_the_keyed_folder():
    from vizlf.relighting.methods import _relight_image_kernel

    folder = numba.config.CACHE_DIR
    assert os.path.basename(folder) == PREFIX + kernel_sources_key(str(PACKAGE))
    assert os.environ["NUMBA_CACHE_DIR"] == folder  # child processes inherit it
    assert _relight_image_kernel._cache._cache_path.startswith(folder + os.sep)


def test_a_users_numba_cache_dir_is_the_base_and_an_inherited_key_is_replaced(tmp_path):
    key = PREFIX + kernel_sources_key(str(PACKAGE))
    user = str(tmp_path / "numba")
    assert cache_dir(str(PACKAGE), {"NUMBA_CACHE_DIR": user}) == os.path.join(user, key)
    stale = os.path.join(user, PREFIX + "0123456789abcdef")
    assert cache_dir(str(PACKAGE), {"NUMBA_CACHE_DIR": stale}) == os.path.join(user, key)
    assert cache_dir(str(PACKAGE), {}) == str(PACKAGE / "__pycache__" / key)


def test_cache_prune_removes_stale_kernel_folders_and_nothing_else(tmp_path):
    import json

    from tests._support import run_cli

    base = tmp_path / "numba"
    current = Path(cache_dir(str(PACKAGE), {"NUMBA_CACHE_DIR": str(base)}))
    (current / "lightfield_0a").mkdir(parents=True)
    (current / "lightfield_0a" / "resampling.f-1.py311.nbi").write_bytes(b"i")

    def numba_folder(name, extra=None):
        sub = base / name / "lightfield_0b"
        sub.mkdir(parents=True)
        for f in ("resampling.f-1.py311.nbi", "resampling.f-1.py311.1.nbc",
                  "resampling.f-1.py311.nbi.tmp.0123abcd"):  # a killed numba write
            (sub / f).write_bytes(b"x" * 10)
        if extra:
            (base / name / extra).write_text("keep")
        return base / name

    stale = numba_folder(PREFIX + "0123456789abcdef")
    foreign = numba_folder(PREFIX + "fedcba9876543210", extra="README")
    other_name = numba_folder(PREFIX + "old")
    (base / (PREFIX + "00000000000000aa")).symlink_to(stale)
    env = {"VIZLF_CACHE": str(tmp_path / "cache"), "NUMBA_CACHE_DIR": str(base)}
    r = run_cli(["cache", "list", "--json", tmp_path / "list.json"], env_extra=env)
    assert r.returncode == 0, r.stderr
    listed = json.loads((tmp_path / "list.json").read_text())["entries"]
    assert [(e["kind"], e["path"], e["bytes"]) for e in listed] == [
        ("stale kernels", str(stale), 30)]
    r = run_cli(["cache", "prune", "--older-than", "30d", "--dry-run"], env_extra=env)
    assert r.returncode == 0, r.stderr
    # Outside the cache root: shown by its whole path, under a header that
    # does not say it was under the root.
    assert str(stale) in r.stdout and stale.exists()
    assert "would remove" in r.stdout and "would remove from" not in r.stdout
    r = run_cli(["cache", "prune", "--older-than", "30d"], env_extra=env)
    assert r.returncode == 0, r.stderr
    assert str(stale) in r.stdout and "1 entries, 30 B" in r.stdout
    assert sorted(p.name for p in base.iterdir()) == sorted(
        [current.name, foreign.name, other_name.name, PREFIX + "00000000000000aa"])
    assert (current / "lightfield_0a" / "resampling.f-1.py311.nbi").exists()
