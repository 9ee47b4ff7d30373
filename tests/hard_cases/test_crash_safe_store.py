"""Crash-safe field replacement and no litter (issue 13, class 3).

A writer killed with SIGKILL at any stage of a save (inside an array write,
after the data is complete, between the two renames of the swap, before the
old copy is removed) leaves a field that a reader finds valid (the old one
or the new one), and the next reader or writer removes every temporary.
Concurrent writers of one path serialize (no ENOTEMPTY/ENOENT) while a
reader always finds a valid field.  The mesh child dies with a parent
killed by SIGKILL and its temporary folder is removed by the next run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from vizlf import _io, store

from tests._support import child_env

DRIVER = r"""
import os, signal, sys
import numpy as np
from vizlf import store
path, stage, value = sys.argv[1], sys.argv[2], int(sys.argv[3])

def die():
    os.kill(os.getpid(), signal.SIGKILL)

renames = []
real_rename = os.rename
def rename(src, dst):
    real_rename(src, dst)
    renames.append(dst)
    if stage == "after-first-rename" and len(renames) == 1:
        die()
    if stage == "after-second-rename" and len(renames) == 2:
        die()
store.os.rename = rename
write = store._write_array
written = []
def write_array(*args, **kwargs):
    if stage == "inside-array":
        die()
    write(*args, **kwargs)
    written.append(1)
store._write_array = write_array
lock = store.directory_lock
def directory_lock(directory, shared):
    # The exclusive lock taken once the data is written is the swap's.
    if not shared and written and stage == "before-swap":
        die()
    return lock(directory, shared=shared)
store.directory_lock = directory_lock
arrays = {"a": np.full((2, 2, 3, 3), value, np.int32), "b": np.full((4,), value, np.float32)}
store.save_field(path, arrays, kind="visibility", params={"v": value}, scene_hash="h")
"""

SAVER = r"""
import sys
import numpy as np
from vizlf import store
path, n, value = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
for i in range(n):
    v = value * 100000 + i
    store.save_field(path, {"a": np.full((2, 2), v, np.int64)}, kind="visibility",
                     params={"v": v}, scene_hash="h")
"""


def python(code, *args, wait=True):
    env = child_env()
    cmd = [sys.executable, "-c", code, *map(str, args)]
    if not wait:
        return subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)


def save(path, value):
    store.save_field(path, {"a": np.full((2, 2, 3, 3), value, np.int32),
                            "b": np.full((4,), value, np.float32)},
                     kind="visibility", params={"v": value}, scene_hash="h")


def value_of(path) -> int:
    arrays, params, _ = store.load_field(path, kind="visibility", scene_hash="h")
    assert np.all(arrays["a"] == params["v"])
    return params["v"]


STAGES = ["inside-array", "before-swap", "after-first-rename", "after-second-rename"]


@pytest.mark.parametrize("stage", STAGES)
def test_kill_9_at_any_stage_leaves_a_valid_field_and_no_litter(tmp_path, stage):
    path = tmp_path / "f.zarr"
    save(path, 1)
    proc = python(DRIVER, path, stage, 2)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left != ["f.zarr"], "the kill came too late to test anything"
    # A reader finds a valid field at once: the old one until the swap, the
    # new one after it; the dead writer's temporaries are then gone.
    expect = 2 if stage == "after-second-rename" else 1
    assert value_of(path) == expect
    save(path, 3)
    assert value_of(path) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.zarr"]


def test_kill_9_of_a_first_save_leaves_nothing_after_the_next_run(tmp_path):
    path = tmp_path / "f.zarr"
    proc = python(DRIVER, path, "inside-array", 2)
    assert proc.returncode == -signal.SIGKILL
    assert not path.exists()
    with pytest.raises(store.FieldFileError, match="does not exist"):
        store.load_field(path, kind="visibility")
    save(path, 5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.zarr"]


def test_a_live_writers_temporaries_are_never_touched(tmp_path):
    path = tmp_path / "f.zarr"
    save(path, 1)
    live = tmp_path / f".f.zarr.{_io.owner_tag()}.abc.tmp"
    live.mkdir()
    other_host = tmp_path / ".f.zarr.elsewhere@1.abc.tmp"
    other_host.mkdir()
    save(path, 2)
    assert live.is_dir() and other_host.is_dir()


def test_concurrent_writers_serialize_and_a_reader_always_finds_a_field(tmp_path):
    path = tmp_path / "f.zarr"
    n = 1500  # 3,000 saves; without the lock about one in six failed
    store.save_field(path, {"a": np.zeros((2, 2), np.int64)}, kind="visibility",
                     params={"v": 0}, scene_hash="h")
    writers = [python(SAVER, path, n, k, wait=False) for k in (1, 2)]
    reads = 0
    while any(w.poll() is None for w in writers):
        arrays, params, _ = store.load_field(path, kind="visibility", scene_hash="h")
        assert np.all(arrays["a"] == params["v"])
        reads += 1
    for w in writers:
        assert w.wait() == 0, w.stderr.read()
    assert reads > 10
    assert value_of(path) in (100000 + n - 1, 200000 + n - 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.zarr"]


MESH_PARENT = r"""
import sys
from vizlf.geometry import mesh as M
M.load_mesh(sys.argv[1], decimate=200, cache=False)
"""


def test_mesh_child_dies_with_a_killed_parent_and_its_temporaries_go(tmp_path):
    """SIGKILL to the parent while the pymeshlab child works: the child is
    killed too (PR_SET_PDEATHSIG); the parent's temporary folder, tagged
    with its PID, is removed by the next mesh load."""
    import pymeshlab  # noqa: F401 - the sample mesh lives in its package

    from vizlf.geometry import mesh as M

    parent = python(MESH_PARENT, "sample:bunny", wait=False)
    child = None
    deadline = time.monotonic() + 60
    while child is None and time.monotonic() < deadline:
        out = subprocess.run(["pgrep", "-P", str(parent.pid)], capture_output=True, text=True)
        child = int(out.stdout.split()[0]) if out.stdout.split() else None
        time.sleep(0.05)
    assert child is not None, "the mesh child never started"
    prefix = f"vizlf-mesh-{_io.owner_tag().split('@')[0]}@{parent.pid}."
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and os.path.exists(f"/proc/{child}") \
            and "Z" not in open(f"/proc/{child}/stat").read().split()[2]:
        time.sleep(0.05)
    assert not os.path.exists(f"/proc/{child}") \
        or open(f"/proc/{child}/stat").read().split()[2] == "Z"
    tmp = tempfile.gettempdir()
    assert [n for n in os.listdir(tmp) if n.startswith(prefix)]  # left by the kill
    M.load_mesh("sample:cow", cache=False)
    assert not [n for n in os.listdir(tmp) if n.startswith(prefix)]
