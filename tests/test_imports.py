"""The import rules of pyproject's [tool.importlinter] hold: cli > app > viz >
core, the core never imports pyvista/VTK/Qt, no cycles among siblings.

``.ci/run`` runs ``lint-imports`` too; this test keeps the rule inside the
suite, and checks that the contracts would catch a violation.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LINT = ("import sys; sys.path.insert(0, '.'); "
        "from importlinter.cli import lint_imports_command; lint_imports_command()")


def lint_imports(cwd: Path):
    return subprocess.run([sys.executable, "-c", LINT, "--no-cache"], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_contracts_are_kept():
    proc = lint_imports(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "BROKEN" not in proc.stdout


@pytest.mark.parametrize("module, line", [
    ("vizlf/geometry/camera.py", "import pyvista\n"),
    ("vizlf/viz/convert.py", "from vizlf.app import main\n"),
    ("vizlf/_validation.py", "from vizlf.geometry import twoplane\n"),
])
def test_a_violation_is_reported(tmp_path, module, line):
    """A copy of the package with one bad import breaks a contract."""
    shutil.copytree(ROOT / "vizlf", tmp_path / "vizlf",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / module
    target.write_text(line + target.read_text())
    proc = lint_imports(tmp_path)
    assert proc.returncode != 0
    assert "BROKEN" in proc.stdout


def test_every_core_module_is_under_the_no_gui_contract():
    """A new core module or package cannot escape the forbidden contract."""
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (forbidden,) = [c for c in cfg["contracts"] if c["type"] == "forbidden"]
    listed = set(forbidden["source_modules"])
    pkg = ROOT / "vizlf"
    core = {f"vizlf.{p.stem}" for p in pkg.glob("*.py") if p.stem not in ("__init__", "__main__")}
    core |= {f"vizlf.{p.name}" for p in pkg.iterdir()
             if (p / "__init__.py").exists() and p.name not in ("viz", "app", "cli")}
    assert core <= listed, sorted(core - listed)
