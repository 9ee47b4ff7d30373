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
