"""What the test modules share: the CLI in a child process, one-line error
checks, small analytic meshes and parameterizations, and the scene texts.

Test modules import helpers from here, never from a ``conftest`` (those keep
only fixtures and hooks: pytest imports them by its own rules, and a module
imported twice under two names holds two copies of every constant).
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run_cli(args, *, env=None, env_extra=None, timeout=300, cwd=None
            ) -> subprocess.CompletedProcess:
    """``python -m vizlf ARGS`` in a child process (the real entry point).

    The child sees this checkout first on its ``PYTHONPATH`` and runs in the
    repository root unless ``cwd`` says otherwise; ``env`` replaces the
    inherited environment, ``env_extra`` adds to it.
    """
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-m", "vizlf", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=timeout,
                          cwd=cwd or ROOT)


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    """Exit code 2, exactly one stderr line ``vizlf: error: ...`` holding every
    fragment, and no traceback."""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("vizlf: error: "), lines[0]
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])
    return lines[0]


def finite(*arrays) -> bool:
    """Whether every array is free of NaN and inf."""
    return all(np.all(np.isfinite(np.asarray(a, dtype=np.float64))) for a in arrays)


# --------------------------------------------------------------------------
# Analytic geometry

def quad(x0, x1, y0, y1, z, name="quad", *, scale=1.0):
    """The rectangle [x0, x1] x [y0, y1] in the plane z, facing +z (two
    triangles); every coordinate times ``scale``."""
    from vizlf.geometry.mesh import Mesh

    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float) * scale
    return Mesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32), name)


@functools.cache
def analytic_meshes(scale: float = 1.0):
    """A closed box (centred at the origin, side 1) and a sphere behind it,
    both scaled by ``scale``: small enough for the numpy reference."""
    from vizlf.geometry import mesh as M

    box = M.transform(M.box(size=1.0), scale=scale, name="box")
    ball = M.transform(M.sphere(radius=0.6, resolution=10),
                       translate=(0.4, 0.3, -1.5), name="ball")
    ball = M.transform(ball, scale=scale, name="ball")
    return box, ball


def front_twoplane(scale: float = 1.0, uv_distance: float = 10.0, uv_res=(4, 4),
                   st_res=(8, 8), st_size: float = 3.0, uv_size: float = 30.0):
    """A 2PP facing +z: st just in front of the box of :func:`analytic_meshes`
    (z = 0.6), uv at ``uv_distance`` further along +z; every length times
    ``scale``."""
    from vizlf.geometry.twoplane import Rectangle, TwoPlane

    st = Rectangle.create((0, 0, 0.6 * scale), (0, 0, 1), (0, 1, 0), st_size * scale,
                          st_size * scale, st_res)
    uv = Rectangle.create((0, 0, (0.6 + uv_distance) * scale), (0, 0, 1), (0, 1, 0),
                          uv_size * scale, uv_size * scale, uv_res)
    return TwoPlane(uv, st, "front")


# --------------------------------------------------------------------------
# Scene texts

TINY_SCENE = """
name = "tiny"
ambient = [0.05, 0.05, 0.05]
background = [0.1, 0.1, 0.12]

[[objects]]
name = "ball"
generator = "sphere"
params = { radius = 0.5, resolution = 12 }
translate = [0.3, 0.0, 0.5]
grid = [4, 4, 4]
material = { color = [0.2, 0.5, 0.9], ks = 0.4, e = 30 }

[[objects]]
name = "block"
generator = "box"
params = { size = [0.8, 1.0, 0.6] }
translate = [-0.4, 0.0, -0.4]
grid = [3, 3, 3]
material = { color = [0.8, 0.3, 0.2] }

[[parameterizations]]
name = "front"
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = { resolution = [4, 4], distance = 8.0, scale = 8.0 }
st = { resolution = [8, 8] }

[[lights]]
name = "key"
role = "capture"
kind = "point"
position = [3.0, 4.0, 5.0]
color = [1.0, 1.0, 1.0]

[[lights]]
name = "added"
role = "new"
kind = "point"
position = [-3.0, 1.0, 4.0]
color = [1.0, 0.8, 0.6]

[camera_path]
size = [96, 80]
view_angle = 30.0
frames = 3
orbit = { radius = 5.0, elevation = [5.0, 10.0], azimuth = [-10.0, 10.0] }

[fields.visibility]
nmax = 2
supersampling = [2, 2]

[fields.lightfield]
methods = ["A0", "A1.1"]
"""


SMALL_SCENE = """
name = "hard"
ambient = [0.05, 0.05, 0.05]
background = [0.1, 0.1, 0.12]

[[objects]]
name = "ball"
generator = "sphere"
params = { radius = 0.5, resolution = 10 }
translate = [0.3, 0.0, 0.5]
grid = [3, 3, 3]
material = { color = [0.2, 0.5, 0.9], ks = 0.4, e = 30 }

[[objects]]
name = "block"
generator = "box"
params = { size = [0.8, 1.0, 0.6] }
translate = [-0.4, 0.0, -0.4]
grid = [2, 2, 2]
material = { color = [0.8, 0.3, 0.2] }

[[parameterizations]]
name = "front"
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = { resolution = [3, 3], distance = 8.0, scale = 8.0 }
st = { resolution = [6, 6] }

[[lights]]
name = "key"
role = "capture"
kind = "point"
position = [3.0, 4.0, 5.0]

[[lights]]
name = "added"
role = "new"
kind = "point"
position = [-3.0, 1.0, 4.0]
color = [1.0, 0.8, 0.6]
attenuation = [0.5, 0.1, 0.05]

[camera_path]
size = [24, 20]
view_angle = 30.0
frames = 3
orbit = { radius = 5.0, elevation = [5.0, 10.0], azimuth = [-10.0, 10.0] }

[fields.visibility]
nmax = 2
supersampling = [1, 1]

[fields.lightfield]
methods = ["A0", "A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3"]
"""


# A wall in front of a ball, both facing the parameterization: coarse fields
# miss the ball's cells around the wall's edge, fine ones do not.
OCCLUDER = """
name = "occluder"

[[objects]]
name = "wall"
generator = "box"
params = { size = [1.0, 1.0, 0.1] }
translate = [0.0, 0.0, 0.6]
grid = [4, 4, 1]

[[objects]]
name = "ball"
generator = "sphere"
params = { radius = 0.5, resolution = 16 }
translate = [0.6, 0.0, -0.4]
grid = [4, 4, 4]

[[parameterizations]]
name = "front"
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = { resolution = [4, 4], distance = 8.0, scale = 8.0 }
st = { resolution = [8, 8] }

[camera_path]
size = [48, 48]
view_angle = 30.0
frames = 4
orbit = { radius = 5.0, elevation = [0.0, 8.0], azimuth = [-10.0, 10.0] }

[fields.visibility]
nmax = 1
supersampling = [2, 2]
"""
