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

__version__ = "0.1.0"

#: Public name -> module that defines it.
_API = {
    "Session": "vizlf.session",
    "load_scene": "vizlf.scene",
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
