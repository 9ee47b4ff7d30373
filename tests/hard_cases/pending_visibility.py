"""PENDING (not collected): bugs found in vizlf/visibility.py.

BUG visibility-1 -- ``estimate_build`` is not an upper bound of the build's
memory, so ``memory_limit`` can be exceeded: with ``batch_rays = 65536``
and 3x3 x 3x3 supersampling on the small scene (8x8 uv x 16x16 st), the
traced peak (tracemalloc) is 23.4 MB against an estimate of 21.2 MB (+11 %;
about 358 bytes per ray in flight against the 320 of ``_BYTES_PER_RAY``, plus
fixed per-batch arrays).  At the default batch size the peak is 0.94 of the
estimate.  Expected: peak <= estimate (raise ``_BYTES_PER_RAY`` or add the
per-batch terms).

Run with ``pytest tests/hard_cases/pending_visibility.py``.
"""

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
