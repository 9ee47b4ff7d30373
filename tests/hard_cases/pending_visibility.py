"""PENDING (not collected): bugs found in vizlf/visibility.py.

BUG visibility-1 -- ``estimate_build`` is not an upper bound of the build's
memory, so ``memory_limit`` can be exceeded: with ``batch_rays = 65536``
and 3x3 x 3x3 supersampling on the small scene (8x8 uv x 16x16 st), the
traced peak (tracemalloc) is 23.4 MB against an estimate of 21.2 MB (+11 %;
about 358 bytes per ray in flight against the 320 of ``_BYTES_PER_RAY``, plus
fixed per-batch arrays).  At the default batch size the peak is 0.94 of the
estimate.  Expected: peak <= estimate (raise ``_BYTES_PER_RAY`` or add the
per-batch terms).

BUG visibility-2 -- ``mark_field`` and ``mark_coords`` write out of bounds
when the marking grid is smaller than the field's cell ids: the compiled
kernels (``_mark_sample``) do ``marks[c] = True`` without a check, which
corrupts the heap.  Input: the 35-cell analytic scene of
test_visibility_hard, ``mark_field([field], camera, n_cells=1,
filter="uvst")`` (or ``mark_coords`` with a 2-element ``marks``) -> returns
normally, then the process aborts ("double free or corruption (out)",
SIGABRT).  A field loaded for another cell layout, or a caller passing the
wrong ``n_cells``, crashes the process.  Expected: VisibilityError
"n_cells: the field refers to cell ids up to 34, got a grid of 1" (one
``field.cells.max()`` per field, cached), never a crash.

Run with ``pytest tests/hard_cases/pending_visibility.py``.
"""

import os
import subprocess
import sys
import tracemalloc

from vizlf import visibility as V
from vizlf.raycast import RayCaster
from vizlf.scene import load_scene


def test_estimate_is_an_upper_bound(small_scene_path):
    scene = load_scene(small_scene_path, {"parameterizations[0].uv.resolution": [8, 8],
                                          "parameterizations[0].st.resolution": [16, 16]})
    caster, cells = RayCaster(scene.meshes, threads=2), scene.build_cells()
    kw = dict(nmax=2, sub_uv=3, sub_st=3, batch_rays=1 << 16)
    V.build_visibility(caster, cells, scene.parameterizations, **kw)
    est = V.estimate_build(scene.parameterizations, 2, 3, 3, batch_rays=1 << 16)
    tracemalloc.start()
    try:
        V.build_visibility(caster, cells, scene.parameterizations, **kw)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak <= est.total_bytes


CRASH = r"""
import numpy as np
from tests.hard_cases.test_visibility_hard import setup
from vizlf import visibility as V
from vizlf.camera import Camera
_, cells, tp, _, field = setup(1.0)
cam = Camera.create((0.2, 0.1, 4.0), (0, 0, 0), size=(64, 64))
try:
    V.mark_field([field], cam, 1, filter="uvst")
except V.VisibilityError as exc:
    print("refused:", exc)
"""


def test_too_small_marking_grid_is_refused_not_a_crash():
    from .conftest import ROOT

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", CRASH], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr[-300:]
    assert "refused:" in proc.stdout
