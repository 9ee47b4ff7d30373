"""The bundled scenes: TOML files shipped inside the package, found with
:mod:`importlib.resources` so that an installed wheel has them too.

Light on purpose (no numpy): the CLI lists them while building its parser.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from vizlf.errors import SceneError


def bundled_scenes() -> list[str]:
    """Names of the bundled scenes (``default``, ``turtles``, ...)."""
    return sorted(p.name[:-5] for p in importlib.resources.files(__name__).iterdir()
                  if p.name.endswith(".toml"))


def scene_file(source) -> Path:
    """The scene file of a bundled scene name (``"turtles"``) or a path.

    Anything with a suffix or a folder part, or an existing file, is a path;
    otherwise a bundled name.
    """
    p = Path(source)
    if p.suffix or len(p.parts) > 1 or p.is_file():
        return p
    bundled = importlib.resources.files(__name__).joinpath(f"{source}.toml")
    if not bundled.is_file():
        raise SceneError(f"{source}: no such bundled scene (expected one of "
                         f"{', '.join(bundled_scenes())}, a path to a .toml scene or a "
                         f"mesh file, or sample:NAME)")
    return Path(str(bundled))
