"""Resolutions needing more memory than configured are refused before
anything is allocated, with the estimate in the message.

The limit is ``[fields.visibility] memory_limit_mib`` in a scene (default
2048) or ``memory_limit=`` (bytes) of ``build_visibility``; light field
builds and cell grids have theirs (bugs lightfield-2 and cellgrid-2,
fixed), and sample counts beyond int64 are exact (bug twoplane-2, fixed).
"""

from __future__ import annotations

import re
import tracemalloc

import numpy as np
import pytest

from vizlf import visibility as V
from vizlf.errors import MemoryLimitError

from tests._support import analytic_meshes, assert_one_line_error, front_twoplane, run_cli


class NoCaster:
    """Fails the test if the build gets as far as casting a ray."""

    def cast(self, o, d):
        raise AssertionError("the build started casting")


@pytest.mark.parametrize("res", [(64, 64), (1000, 1000), (2**15, 2**15)])
def test_visibility_build_is_refused_before_allocating(res):
    tp = front_twoplane(uv_res=res, st_res=res)
    est = V.estimate_build([tp], 5, 3, 3)
    limit = est.total_bytes // 2
    tracemalloc.start()
    try:
        with pytest.raises(MemoryLimitError) as info:
            V.build_visibility(NoCaster(), None, [tp], nmax=5, memory_limit=limit)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20  # nothing field-sized was allocated
    msg = str(info.value)
    value, unit = re.search(r"needs about ([\d.,]+) (B|KiB|MiB|GiB)", msg).groups()
    scale = 1024 ** ["B", "KiB", "MiB", "GiB"].index(unit)
    assert float(value.replace(",", "")) * scale == pytest.approx(est.total_bytes, rel=1e-3,
                                                                  abs=0.1 * scale)
    assert f"{est.samples:,} samples" in msg and "above the limit of" in msg


def test_estimate_counts_samples_rays_and_bytes():
    tp = front_twoplane(uv_res=(16, 16), st_res=(16, 16))
    est = V.estimate_build([tp, tp], 5, 3, 3)
    assert est.samples == 2 * 16 ** 4 and est.rays == est.samples * 81
    assert est.field_bytes == est.samples * 5 * 6


def test_scene_limit_is_applied(small_scene_path):
    from vizlf.geometry.raycast import RayCaster
    from vizlf.scene import load_scene

    scene = load_scene(small_scene_path, {"fields.visibility.memory_limit_mib": 1e-3,
                                          "parameterizations[0].uv.resolution": [40, 40]})
    # The limit reads as what it is (1.0 KiB), never "0.0 MiB" (issue 13, class 7).
    with pytest.raises(MemoryLimitError, match=r"needs about [\d.]+ MiB .* above the "
                                               r"limit of 1\.0 KiB"):
        V.scene_visibility(scene, RayCaster(scene.meshes), scene.build_cells(),
                           path=small_scene_path.parent / "never.zarr")
    assert not (small_scene_path.parent / "never.zarr").exists()


def test_cli_build_is_refused_in_one_line(small_scene_path, tmp_path):
    out = tmp_path / "big.zarr"
    proc = run_cli(["build", small_scene_path, "--out", out,
                    "--set", "fields.visibility.memory_limit_mib=1",
                    "--set", "parameterizations[0].uv.resolution=[200, 200]",
                    "--set", "parameterizations[0].st.resolution=[200, 200]"])
    assert_one_line_error(proc, "visibility build needs about", "MiB", "above the limit")
    assert not out.exists()


@pytest.mark.parametrize("sub", [1, 3])
def test_estimate_bounds_the_measured_peak(small_scene_path, sub):
    """The limit protects only if the estimate is an upper bound of the
    traced peak of a real build (bug visibility-1, fixed), and a useful one
    (not a tiny fraction)."""
    from vizlf.geometry.raycast import RayCaster
    from vizlf.scene import load_scene

    scene = load_scene(small_scene_path, {"parameterizations[0].uv.resolution": [8, 8],
                                          "parameterizations[0].st.resolution": [16, 16]})
    caster, cells = RayCaster(scene.meshes, threads=2), scene.build_cells()
    batch = 1 << 16
    # Compile the kernels outside the measurement.
    V.build_visibility(caster, cells, scene.parameterizations, nmax=2, sub_uv=sub,
                       sub_st=sub, batch_rays=batch)
    est = V.estimate_build(scene.parameterizations, 2, sub, sub, batch_rays=batch)
    tracemalloc.start()
    try:
        V.build_visibility(caster, cells, scene.parameterizations, nmax=2, sub_uv=sub,
                           sub_st=sub, batch_rays=batch)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert 0.3 * est.total_bytes <= peak <= est.total_bytes, (peak, est)


LIMITED = r"""
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
from vizlf.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_huge_cell_grid_is_refused_before_allocating(small_scene_path):
    """Bug cellgrid-2 (fixed): 2.7e10 cells used to be allocated (the
    process was OOM-killed); the message names the scene key.  Run under
    an address-space limit so that a regression fails fast instead of
    taking the machine's memory."""
    import os
    import subprocess
    import sys

    from tests._support import ROOT

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", LIMITED, "info", str(small_scene_path),
                           "--set", "objects[0].grid=[3000, 3000, 3000]"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert_one_line_error(proc, "objects[0].grid", "27,000,000,000 cells", "GiB",
                          "above the limit")


# Bug twoplane-2 (fixed): the int64 sample count wrapped to 0.
def test_sample_count_does_not_wrap_and_the_limit_refuses():
    tp = front_twoplane(uv_res=(2**62, 2**62), st_res=(4, 4))
    assert tp.n_samples == 2**124 * 16
    with pytest.raises(MemoryLimitError):
        V.build_visibility(None, None, [tp], memory_limit=2**30)


# Bug lightfield-2 (fixed): light field builds had no limit.
def test_lightfield_build_is_refused_before_allocating():
    from vizlf.lightfield import build_lightfield, plan_lightfield
    from vizlf.shading import Material

    tp = front_twoplane(uv_res=(1000, 1000), st_res=(1000, 1000))
    mat = Material(np.ones(3))
    plan = plan_lightfield(tp, [mat, mat], [], methods=["A0"])
    with pytest.raises(MemoryLimitError, match="GiB|MiB"):
        build_lightfield(plan, list(analytic_meshes(1.0)))
