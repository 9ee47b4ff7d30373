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


def child_env(env=None, extra=None) -> dict:
    """The environment of a child Python: ``env`` (default: this process's)
    with this checkout first on ``PYTHONPATH``, and ``extra`` added."""
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env.update(extra or {})
    return env


def run_cli(args, *, env=None, env_extra=None, timeout=300, cwd=None
            ) -> subprocess.CompletedProcess:
    """``python -m vizlf ARGS`` in a child process (the real entry point), in
    the repository root unless ``cwd`` says otherwise; ``env`` replaces the
    inherited environment, ``env_extra`` adds to it (:func:`child_env`)."""
    return subprocess.run([sys.executable, "-m", "vizlf", *map(str, args)],
                          capture_output=True, text=True, env=child_env(env, env_extra),
                          timeout=timeout, cwd=cwd or ROOT)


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


def icosphere(radius=1.0, centre=(0, 0, 0)):
    """A regular icosahedron on the sphere of ``radius`` at ``centre``:
    ``(vertices, faces)``."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    return v * radius + np.asarray(centre, float), f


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

# The one scene text of the suite: two objects, one parameterization, a
# capture and a new light, every field small.  The scenes the tests use are
# this text with dotted-key overrides (the keys of ``--set`` and
# vizlf.scene.load_scene), written back as TOML.
SCENE = """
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


def scene_text(overrides=None) -> str:
    """:data:`SCENE` with each dotted key (``"objects[0].grid"``) set to its
    value, as TOML text: the layout of :data:`SCENE` is kept (tests edit
    these texts), values are replaced in place and new keys appended to
    their table."""
    import tomlkit

    from vizlf.scene import parse_key

    doc = tomlkit.parse(SCENE)
    for key, value in (overrides or {}).items():
        *path, last = parse_key(key)
        node = doc
        for token in path:
            node = node[token]
        node[last] = value
    return tomlkit.dumps(doc)


# ``tiny_scene`` (tests/conftest.py): fields of every kind in a second.  The
# key light's colour is the default, written out as the scene always had it
# (the scene hash covers what the file says).
TINY = {"lights[0].color": [1.0, 1.0, 1.0]}
# ``small_scene_path`` (tests/hard_cases): coarser still, every relighting
# method, an attenuated new light.
HARD = {"name": "hard",
        "objects[0].params.resolution": 10,
        "objects[0].grid": [3, 3, 3],
        "objects[1].grid": [2, 2, 2],
        "parameterizations[0].uv.resolution": [3, 3],
        "parameterizations[0].st.resolution": [6, 6],
        "lights[1].attenuation": [0.5, 0.1, 0.05],
        "camera_path.size": [24, 20],
        "fields.visibility.supersampling": [1, 1],
        "fields.lightfield.methods": ["A0", "A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3"]}

TINY_SCENE = scene_text(TINY)
SMALL_SCENE = scene_text(HARD)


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


# --------------------------------------------------------------------------
# Sweeps

class Fake:
    """A sweep measure with made-up values that depend on the point (uv, filter);
    it records the points it was called with."""

    def __init__(self):
        self.calls = []

    def __call__(self, p):
        self.calls.append(p)
        n = p["uv"][0] * (2 if p["filter"] == "uvst" else 1)
        return {"ms_total": 1.0 + n, "holes_pct": 100.0 / n, "build_s": 0.1 * n,
                "field_mib": n / 8, "disk_mib": n / 32, "ms_lookup": 0.5, "ms_list": 0.2,
                "ms_render": 0.3 + n, "missed_cells": 10.0 / n, "cells_pct": None,
                "ms_brute": 20.0}


GRID = {"uv": [4, 2, 8], "filter": ["none", "uvst"]}
META = {"scene": "fake", "frames": 2, "size": [8, 8]}
