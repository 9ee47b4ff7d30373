"""PENDING (not collected): bugs found in the CLI (vizlf/cli/cmd_render.py,
vizlf/cli/_relight.py, vizlf/cli/__init__.py, vizlf/cli/cmd_info.py via
vizlf/scene.py) and vizlf/_io.py.

BUG cli-1 -- ``vizlf render --mode culled --ratio 0`` (and ``--nmax 0``)
succeeds (exit 0): ``args.ratio or cfg["ratio"]`` takes 0 as "not given"
and silently uses the scene's value.  Expected: exit 2, "ratio: expected a
positive integer, got 0" (``is None`` instead of ``or``).

BUG cli-2 -- ``vizlf render --mode relight --n-lights -1`` succeeds and
renders with the scene's lights minus the last one (``lights[:n]`` with
n = -1).  Expected: exit 2, "--n-lights: expected a positive integer".

BUG cli-3 -- ``vizlf render --mode relight --depth-threshold nan``
succeeds: the NaN threshold never rejects a neighbour (``abs(d) > nan`` is
False), i.e. the option is silently ignored.  Expected: exit 2, "expected a
finite positive number".

BUG cli-4 -- ``vizlf render --mode full --size 100000x100000`` aborts the
process: VTK throws std::bad_alloc ("terminate called after throwing an
instance of 'std::bad_alloc'", SIGABRT, core dump) allocating the 30 GB
window.  Expected: refused before allocating, one line with the estimate
(a MemoryLimitError, as for fields).

BUG cli-5 -- ``vizlf build SCENE --out /proc/x.zarr`` (any unwritable
place) ends with a FileNotFoundError traceback from ``_io.atomic_path``
(``tempfile.mkdtemp``); OSErrors of output files are not VizlfErrors and
``main`` does not catch them.  Expected: exit 2, "vizlf: error: cannot
write /proc/x.zarr: No such file or directory".

BUG scene-3 -- ``vizlf info SCENE --set camera_path.frames=1000000000000000000``
ends with a MemoryError traceback (``np.linspace`` of 1e18 frames in
``CameraPath._orbit``); 10**8 frames builds 10**8 Camera objects.
Expected: a SceneError naming ``camera_path.frames`` (an upper bound).

Run with ``pytest tests/hard_cases/pending_cli.py``.
"""

import pytest

from .conftest import assert_one_line_error, run_cli


@pytest.mark.parametrize("extra, fragment", [
    (["--mode", "culled", "--ratio", "0"], "ratio"),
    (["--mode", "culled", "--nmax", "0"], "nmax"),
    (["--mode", "relight", "--n-lights", "-1"], "n-lights"),
    (["--mode", "relight", "--depth-threshold", "nan"], "depth-threshold"),
])
def test_bad_render_options_are_refused(small_scene_path, tmp_path, extra, fragment):
    proc = run_cli(["render", small_scene_path, "--size", "8x8",
                    "--out", tmp_path / "o.png", *extra])
    assert_one_line_error(proc, fragment)


def test_huge_image_is_refused_not_a_crash(small_scene_path, tmp_path):
    proc = run_cli(["render", small_scene_path, "--mode", "full", "--size",
                    "100000x100000", "--out", tmp_path / "o.png"])
    assert_one_line_error(proc, "100000")


def test_unwritable_output_is_one_line(small_scene_path):
    proc = run_cli(["build", small_scene_path, "--out", "/proc/x.zarr"])
    assert_one_line_error(proc, "/proc/x.zarr")


def test_absurd_frame_count_is_a_scene_error(small_scene_path):
    proc = run_cli(["info", small_scene_path, "--set",
                    "camera_path.frames=1000000000000000000"])
    assert_one_line_error(proc, "camera_path.frames")
