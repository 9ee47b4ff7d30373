"""Interrupting a build (SIGINT, SIGTERM) never leaves a half-written file
under the final name, and the next run resumes (reuses a valid file) or
rebuilds.  SIGINT exits 130 and SIGTERM 143 (128 + the signal number).

The real CLI (``python -m vizlf build``) runs in a child process.  The
signal arrives either at a chosen point (the child sends it to itself from
a patched function: inside the ray casting of the build, or after the
first array of the field file was written into the temporary directory),
or from outside after a delay.  Both print "vizlf: interrupted" after
removing the temporary files.  The same holds for ``vizlf sweep``: after
an interruption every file under the sweep directory is complete, and the
next run measures only the missing points (finished ones are untouched).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from vizlf import store
from vizlf import visibility as V

from tests._support import ROOT, child_env, run_cli

DRIVER = r"""
import os, signal, sys
sig, where = getattr(signal, sys.argv[1]), sys.argv[2]
if where == "write":
    import vizlf.store as mod
    name = "_write_array"
elif where == "sweep-point":
    import vizlf.evaluation.sweep as mod
    name = "atomic_write_json"
else:
    import vizlf.visibility.build as mod
    name = "top_cells"
orig = getattr(mod, name)
calls = []
def patched(*a, **k):
    out = orig(*a, **k)
    calls.append(a[0] if a else None)
    # The sweep writes sweep.json first, then one file per point: stop
    # after the second point.
    if where == "sweep-point" and sum("points" in str(c) for c in calls) < 2:
        return out
    os.kill(os.getpid(), sig)
    time.sleep(5)
    return out
import time
setattr(mod, name, patched)
from vizlf.cli import main
sys.exit(main(sys.argv[3:]))
"""


def child(args, *, sig=None, where=None, popen=False):
    env = child_env()
    cmd = ([sys.executable, "-c", DRIVER, sig, where] if sig else
           [sys.executable, "-m", "vizlf"]) + [str(a) for a in args]
    if popen:
        return subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True,
                          timeout=180)


def valid_or_absent(path) -> str:
    """'absent' or 'valid'; fails on anything half-written."""
    if not path.exists():
        return "absent"
    store.load_field(path, kind=V.KIND)  # raises FieldFileError if damaged
    return "valid"


EXIT = {"SIGINT": 130, "SIGTERM": 143}


def build_args(scene, out, *extra):
    return ["build", scene, "--out", out, *extra]


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("where", ["cast", "write"])
def test_interrupted_first_build_leaves_nothing_under_the_final_name(
        small_scene_path, tmp_path, sig, where):
    out = tmp_path / "f.zarr"
    proc = child(build_args(small_scene_path, out), sig=sig, where=where)
    assert proc.returncode == EXIT[sig] and "vizlf: interrupted" in proc.stderr
    assert "Traceback" not in proc.stderr
    # Nothing under the final name, and the temporary directory is gone.
    assert list(tmp_path.iterdir()) == []
    assert valid_or_absent(out) == "absent"
    again = run_cli(build_args(small_scene_path, out))
    assert again.returncode == 0, again.stderr
    assert "built in" in again.stdout and valid_or_absent(out) == "valid"


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupted_rebuild_keeps_the_previous_valid_file(small_scene_path, tmp_path, sig):
    out = tmp_path / "f.zarr"
    assert run_cli(build_args(small_scene_path, out)).returncode == 0
    before = store.load_field(out, kind=V.KIND)[0]
    proc = child(build_args(small_scene_path, out, "--rebuild"), sig=sig, where="write")
    assert proc.returncode == EXIT[sig]
    assert [p.name for p in tmp_path.iterdir()] == ["f.zarr"]  # no temporary left
    after = store.load_field(out, kind=V.KIND)[0]
    assert after.keys() == before.keys()
    for k in before:
        assert (after[k] == before[k]).all()
    again = run_cli(build_args(small_scene_path, out))
    assert again.returncode == 0 and "reused" in again.stdout


@pytest.mark.slow
@pytest.mark.parametrize("sig, delay", [(signal.SIGINT, 1.0), (signal.SIGTERM, 2.5)])
def test_signal_at_any_time_leaves_a_valid_file_or_none(small_scene_path, tmp_path, sig,
                                                        delay):
    """An outside signal after ``delay`` seconds (import, scene, build or
    write, whichever is running then)."""
    out = tmp_path / "f.zarr"
    p = child(build_args(small_scene_path, out, "--set",
                         "parameterizations[0].st.resolution=[24, 24]"), popen=True)
    time.sleep(delay)
    p.send_signal(sig)
    try:
        p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()
        pytest.fail("the build did not stop on the signal")
    assert valid_or_absent(out) in ("absent", "valid")
    again = run_cli(build_args(small_scene_path, out, "--set",
                               "parameterizations[0].st.resolution=[24, 24]"))
    assert again.returncode == 0, again.stderr
    assert valid_or_absent(out) == "valid"


SWEEP = ["--technique", "visibility", "--param", "nmax=1,2", "--param", "filter=none,uv",
         "--frames", "1", "--size", "16x12", "--no-plots"]


def sweep_files(out):
    """Every file under the sweep directory, all complete JSON/CSV."""
    import json

    files = {}
    for p in sorted(out.rglob("*")):
        if p.is_file() and not p.name.startswith("."):
            if p.suffix == ".json":
                json.loads(p.read_text())  # a half-written file fails here
            files[p.relative_to(out)] = (p.stat().st_mtime_ns, p.read_bytes())
    return files


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupted_sweep_keeps_finished_points_and_resumes(small_scene_path, tmp_path,
                                                            sig):
    out = tmp_path / "sweep"
    args = ["sweep", small_scene_path, "--out", out, *SWEEP]
    proc = child(args, sig=sig, where="sweep-point")
    assert proc.returncode == EXIT[sig], proc.stderr
    assert "Traceback" not in proc.stderr
    before = sweep_files(out)
    points = [k for k in before if k.parts[0] == "points"]
    assert len(points) == 2
    again = run_cli(args)
    assert again.returncode == 0, again.stderr
    after = sweep_files(out)
    assert len([k for k in after if k.parts[0] == "points"]) == 4
    for k in points:
        assert after[k] == before[k]  # finished points are not recomputed


@pytest.mark.slow
@pytest.mark.parametrize("delay", [1.8])
def test_sweep_signal_at_any_time_leaves_only_complete_files(small_scene_path, tmp_path,
                                                            delay):
    out = tmp_path / "sweep"
    args = ["sweep", small_scene_path, "--out", out, *SWEEP]
    p = child(args, popen=True)
    time.sleep(delay)
    p.send_signal(signal.SIGTERM)
    p.communicate(timeout=120)
    if out.exists():
        sweep_files(out)
    again = run_cli(args)
    assert again.returncode == 0, again.stderr
    assert len([k for k in sweep_files(out) if k.parts[0] == "points"]) == 4


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupted_light_field_build_leaves_nothing_under_the_final_name(
        small_scene_path, tmp_path, sig):
    """The light field is built (and stored) by ``vizlf render``."""
    lf = tmp_path / "lf.zarr"
    args = ["render", small_scene_path, "--mode", "relight", "--size", "8x8",
            "--lf-field", lf, "--out", tmp_path / "o.png"]
    proc = child(args, sig=sig, where="write")
    assert proc.returncode == EXIT[sig], proc.stderr
    assert not lf.exists() and not (tmp_path / "o.png").exists()
    assert list(tmp_path.iterdir()) == []
    # This child may be the suite's first to relight: with a cold kernel
    # cache it compiles the fused relight kernel (the neighbour search
    # inlined: several minutes on a loaded 2-core machine, 300 s was
    # exceeded once), which is not what this test is about.
    again = run_cli(args, timeout=1200)
    assert again.returncode == 0, again.stderr
    store.load_field(lf, kind="lightfield")


@pytest.mark.slow
def test_truncated_sweep_point_is_measured_again(small_scene_path, tmp_path):
    """A point file cut short (a copy interrupted outside vizlf) is not a
    finished point: the next run measures it again; the others are kept."""
    out = tmp_path / "sweep"
    args = ["sweep", small_scene_path, "--out", out, *SWEEP]
    assert run_cli(args).returncode == 0
    before = sweep_files(out)
    points = sorted(k for k in before if k.parts[0] == "points")
    victim = out / points[0]
    victim.write_text(victim.read_text()[:20])
    again = run_cli(args)
    assert again.returncode == 0, again.stderr
    after = sweep_files(out)
    assert sorted(k for k in after if k.parts[0] == "points") == points
    assert len(after[points[0]][1]) > 20  # complete JSON again (sweep_files parsed it)
    for k in points[1:]:
        assert after[k] == before[k]
