"""Bare meshes with hard shapes (flat, edge-on, 1e-7 and 1e7 across): the
scene vizlf builds around each is valid, its slab covers every object pixel
of its camera path, and the coverage figures are finite."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vizlf.geometry.coverage import object_coverage
from vizlf.geometry.raycast import RayCaster
from vizlf.scene import load_scene

TETRA = "f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
SHAPES = {
    # one triangle facing the cameras: no depth at all
    "flat": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    # one triangle in the xz plane: seen edge-on from the orbit's horizon
    "edge-on": "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\n",
    "tiny": "v 0 0 0\nv 1e-7 0 0\nv 0 1e-7 0\nv 0 0 1e-7\n" + TETRA,
    "huge": "v 0 0 0\nv 1e7 0 0\nv 0 1e7 0\nv 0 0 1e7\n" + TETRA,
}


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_every_hard_mesh_gets_a_covering_scene(shape, tmp_path):
    path = tmp_path / f"{shape}.obj"
    path.write_text(SHAPES[shape])
    scene = load_scene(path)
    cov = object_coverage(RayCaster(scene.meshes), scene.parameterizations, scene.cameras())
    assert cov.object_pixels > 0 and cov.outside == 0
    assert math.isfinite(cov.share_outside) and np.all(np.isfinite(cov.side))
    for tp in scene.parameterizations:
        for rect in (tp.uv, tp.st):
            assert np.all(np.isfinite(rect.corners())) and rect.width > 0 and rect.height > 0
