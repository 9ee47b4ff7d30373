"""A wheel built from a clean clone has what an installed vizlf needs: its
bundled scenes (package data) and a working ``vizlf`` command."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_a_wheel_from_a_clean_clone_runs_info_on_a_bundled_scene(tmp_path):
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        pytest.skip("not a git checkout")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True, timeout=120)
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(wheels), str(clone)],
                   check=True, timeout=300, capture_output=True)
    (wheel,) = wheels.glob("vizlf-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "vizlf/scenes/turtles.toml" in names and "vizlf/scenes/__init__.py" in names
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--target", str(target), str(wheel)], check=True, timeout=300,
                   capture_output=True)
    # Only the installed copy is importable as vizlf: no source tree on the path.
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = tmp_path / "elsewhere"
    out.mkdir()
    proc = subprocess.run([sys.executable, "-c",
                           "import vizlf, sys; print(vizlf.__file__); "
                           "from vizlf.cli import main; sys.exit(main(['info', 'turtles']))"],
                          cwd=out, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    first, *rest = proc.stdout.splitlines()
    assert Path(first).is_relative_to(target)
    assert "turtles" in proc.stdout and "231,060" in proc.stdout
