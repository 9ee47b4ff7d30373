"""The core package and the CLI modules never import pyvista, vtk or Qt.

Run in a fresh interpreter: the test session itself imports pyvista.
"""

import json
import subprocess
import sys
from pathlib import Path

import vizlf

GUI_MODULES = ("pyvista", "vtk", "vtkmodules", "PySide6", "pyvistaqt", "qtpy")
PACKAGE = Path(vizlf.__file__).parent


def core_modules() -> list[str]:
    core = [f"vizlf.{p.stem}" for p in sorted(PACKAGE.glob("*.py"))
            if p.stem not in ("__init__", "__main__")]
    cli = [f"vizlf.cli.{p.stem}" for p in sorted((PACKAGE / "cli").glob("*.py"))
           if p.stem != "__init__"]
    return ["vizlf", "vizlf.cli", *core, *cli]


def test_the_list_covers_the_known_modules():
    names = core_modules()
    for required in ("vizlf.twoplane", "vizlf.camera", "vizlf.mesh", "vizlf.scene",
                     "vizlf.cli.cmd_info", "vizlf.cli._common"):
        assert required in names


def test_core_imports_no_gui_library():
    code = ("import importlib, json, sys\n"
            f"for name in {core_modules()!r}:\n"
            "    importlib.import_module(name)\n"
            f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{GUI_MODULES!r})))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []
