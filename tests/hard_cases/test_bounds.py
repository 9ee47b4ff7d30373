"""Every input that scales work or memory has a bound (issue 13, class 5).

Each is estimated before the work and refused above its limit with the
estimate in the message, through the path the CLI, the app and the API
share: generated lights (:func:`vizlf.relighting.extra_lights`), Loop
subdivision of generated and loaded meshes
(:func:`vizlf.geometry.mesh.check_processed_size`), image sizes, and the
scene's field memory limits in the viewer's builds (its workbench).
"""

from __future__ import annotations

import resource

import numpy as np
import pytest

from vizlf.cli import main
from vizlf.errors import MemoryLimitError, MeshError
from vizlf.geometry import mesh as M
from vizlf.relighting import MAX_LIGHTS, extra_lights
from vizlf.scene import load_scene


def one_line(capsys, *args):
    code = main([str(a) for a in args])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1 and err[0].startswith("vizlf: error: "), err
    return err[0]


def test_a_billion_lights_are_refused_with_the_estimate(capsys, small_scene_path, tmp_path):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    line = one_line(capsys, "render", small_scene_path, "--mode", "relight", "--n-lights",
                    1_000_000_000, "--size", "8x8", "--out", tmp_path / "x.png")
    assert "1,000,000,000 lights would take about 745.1 GiB" in line
    assert f"at most {MAX_LIGHTS:,}" in line
    # Refused before making them: the process did not grow by gigabytes.
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 1 << 20  # KiB
    assert not (tmp_path / "x.png").exists()


def test_the_light_limit_itself_is_accepted():
    lights = extra_lights([], MAX_LIGHTS, np.zeros(3), 1.0, [0.0, 0.0, 1.0])
    assert len(lights) == MAX_LIGHTS
    with pytest.raises(MemoryLimitError, match="4,097 lights"):
        extra_lights([], MAX_LIGHTS + 1, np.zeros(3), 1.0, [0.0, 0.0, 1.0])


@pytest.mark.parametrize("k, fragment", [
    (9, "subdivide: 9 would generate 2,147,483,648 triangles (about 258 GB)"),
    (1_000_000_000, "would multiply the triangles by 4**1000000000"),
])
def test_subdividing_a_generated_mesh_is_bounded(capsys, tmp_path, k, fragment):
    scene = tmp_path / "s.toml"
    scene.write_text(f"""
[[objects]]
generator = "torus-knot"
subdivide = {k}
""")
    line = one_line(capsys, "info", scene)
    assert fragment in line and "at most 16,777,216" in line


def test_subdividing_a_loaded_mesh_is_bounded_before_the_work():
    with pytest.raises(MeshError, match=r"bunny: subdivide: 8 would generate "
                                        r"[\d,]+ triangles .* at most 16,777,216"):
        M.load_mesh("sample:bunny", subdivide=8, cache=False)


def test_the_subdivision_bound_is_exact():
    M.check_processed_size("s", 12, 1)  # 4**12 = the limit: accepted
    with pytest.raises(MeshError, match="s: 12 would generate 33,554,432 triangles"):
        M.check_processed_size("s", 12, 2)
    with pytest.raises(MeshError, match=r"s: 13 would multiply the triangles by 4\*\*13"):
        M.check_processed_size("s", 13, 1)


def test_the_viewer_honours_the_scene_memory_limits(small_scene_path):
    from vizlf.viz.workbench import Workbench

    scene = load_scene(small_scene_path, {"fields.visibility.memory_limit_mib": 0.001,
                                          "fields.lightfield.memory_limit_mib": 0.001})
    wb = Workbench(scene)
    with pytest.raises(MemoryLimitError, match=r"visibility build needs about .* above the "
                                               r"limit of 1\.0 KiB"):
        wb.build_visibility(2)
    with pytest.raises(MemoryLimitError, match=r"light field build needs about .* above the "
                                               r"limit of 1\.0 KiB"):
        wb.build_lightfield(0)


def test_snapshot_refuses_a_build_beyond_the_scene_limit(small_scene_path, tmp_path):
    """`vizlf snapshot` exits 2 with the estimate, as `vizlf build` (it wrote
    the window with the refusal in the status bar and exited 0)."""
    from tests._support import run_cli

    out = tmp_path / "s.png"
    proc = run_cli(["snapshot", small_scene_path, "--size", "400x300", "--slice-channel",
                    "cells", "--set", "fields.visibility.memory_limit_mib=0.001",
                    "--out", out], timeout=300)
    err = [ln for ln in proc.stderr.splitlines() if ln.startswith("vizlf: error")]
    assert proc.returncode == 2 and len(err) == 1, proc.stderr
    assert "visibility build needs about" in err[0] and "above the limit of 1.0 KiB" in err[0]
    assert "Traceback" not in proc.stderr and not out.exists()
