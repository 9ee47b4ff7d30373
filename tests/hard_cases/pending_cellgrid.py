"""PENDING (not collected): bugs found in vizlf/cellgrid.py (and the scene
and CLI commands that build cell grids).

BUG cellgrid-2 (partly fixed: the core now refuses with the estimate, see
test_memory_limits.py; what remains is the key in the message, which says
``resolutions[0]`` because ``Scene.build_cells`` does not pass the object
keys) -- originally cell grids had no memory limit: ``vizlf info SCENE
--set "objects[0].grid=[3000, 3000, 3000]"`` (2.7e10 cells) allocates the
CSR offsets and ``np.bincount(minlength=n_cells)`` for real and the process
is killed by the kernel's OOM killer (exit 137) -- on a shared machine it
takes everyone's memory first.  Expected: refused before allocating, one
line with the estimate (e.g. MemoryLimitError "objects[0].grid: 27,000,000,000
cells need about 201 GiB of cell lists, above the limit ..."), as the
visibility build does.

The reproduction runs the CLI under an address-space limit (RLIMIT_AS =
3 GiB), so that today's failure is a quick MemoryError traceback instead of
an OOM kill.  Run with ``pytest tests/hard_cases/pending_cellgrid.py``.
"""

import os
import subprocess
import sys

from .conftest import ROOT

LIMITED = r"""
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
from vizlf.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_huge_cell_grid_is_refused_before_allocating(small_scene_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", LIMITED, "info", str(small_scene_path),
                           "--set", "objects[0].grid=[3000, 3000, 3000]"],
                          capture_output=True, text=True, env=env, timeout=120)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-500:]
    assert len(lines) == 1 and "objects[0].grid" in lines[0]
