"""vizlf: two-plane light fields, visibility fields and relighting.

The public API, loaded lazily (``import vizlf`` costs nothing until a name
is used):

>>> import vizlf
>>> scene = vizlf.load_scene("sphere")
>>> scene.name, len(scene.parameterizations)
('sphere', 1)
>>> session = vizlf.Session(scene)
>>> session.cells.n_nonempty > 0
True

The core package (everything outside :mod:`vizlf.viz` and :mod:`vizlf.app`)
depends on numpy and Embree only; importing it never imports pyvista, vtk or
Qt (an import-linter contract in ``pyproject.toml`` checks it).
"""

from __future__ import annotations

import importlib
import os
import sys

__version__ = "0.1.0"

# The compiled parallel kernels may run from several threads at once (the
# viewer renders on its GUI thread while a worker thread builds a field);
# numba's "workqueue" layer aborts the process on concurrent launches, so only
# a thread-safe layer (tbb or omp) may be picked.  An explicit choice of the
# user's (NUMBA_THREADING_LAYER) stands.
os.environ.setdefault("NUMBA_THREADING_LAYER", "threadsafe")
if "numba" in sys.modules:  # imported before vizlf: its config is already read
    sys.modules["numba"].config.THREADING_LAYER = os.environ["NUMBA_THREADING_LAYER"]

# Compiled kernels inline functions of other modules, which numba's cache does
# not re-check: the cache folder is keyed by all of their sources.
from vizlf._kernel_cache import configure as _configure_kernel_cache  # noqa: E402

_configure_kernel_cache(os.path.dirname(os.path.abspath(__file__)))

#: Public name -> module that defines it.
_API = {
    "Session": "vizlf.session",
    "load_scene": "vizlf.scene",
    # The pictures draw with pyvista: the viz layer, imported on first use.
    "render": "vizlf.viz.api",
    "Scene": "vizlf.scene",
    "bundled_scenes": "vizlf.scenes",
    "VizlfError": "vizlf.errors",
    "SceneError": "vizlf.errors",
    "MemoryLimitError": "vizlf.errors",
    "FieldFileError": "vizlf.errors",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'vizlf' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
