"""Compiled parallel kernels called from several threads at once.

The viewer renders on its GUI thread while a worker thread builds, so two
parallel numba kernels can run concurrently; vizlf pins a thread-safe
threading layer (``vizlf/__init__.py``) because the "workqueue" layer aborts
the whole process on a concurrent launch.  Run in a child process so that the
layer is chosen there from scratch.
"""

import subprocess
import sys

CHILD = r"""
import threading
import numpy as np
import numba
from vizlf.lightfield.resampling import resample

rng = np.random.default_rng(1)
shape = (6, 5, 7, 8)
values = rng.random((int(np.prod(shape)), 3))
coords = rng.random((20000, 4)) * np.array(shape)
want = resample(values, coords, shape, "uvst")
out, errors = [], []

def work():
    try:
        for _ in range(20):
            out.append(resample(values, coords, shape, "uvst"))
    except BaseException as exc:  # reported below
        errors.append(repr(exc))

threads = [threading.Thread(target=work) for _ in range(3)]
for t in threads:
    t.start()
for t in threads:
    t.join()
assert not errors, errors
assert len(out) == 60 and all(np.array_equal(o, want) for o in out)
print(numba.threading_layer())
"""


def test_parallel_kernels_run_concurrently_from_several_threads():
    proc = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split()[-1] in ("tbb", "omp")


def test_the_layer_is_pinned_even_when_numba_was_imported_first():
    code = ("import numba, vizlf; print(numba.config.THREADING_LAYER)")
    env_free = {k: v for k, v in __import__("os").environ.items()
                if k != "NUMBA_THREADING_LAYER"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, env=env_free)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "threadsafe"
