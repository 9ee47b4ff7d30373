"""PENDING (not collected): bugs found in vizlf/lightfield.py.

BUG lightfield-1 -- ``view_of`` (used by every relighting method and A0)
treats camera rays as *lines*: a camera that looks away from the st plane
still gets "inside" pixels and renders the light field of the opposite
direction.  Input: a light field of a quad at z = 0 (st at z = 0.5, uv at
z = 4), camera at (0, 0, 3) looking at (0, 0, 6) (towards the uv plane,
the object behind it) -> ``view.inside`` all True and the relit image shows
the quad.  Expected: nothing inside, background only -- as
``vizlf.visibility.ray_coords`` does (a ray is valid only if it reaches the
st plane in front of its origin, ``t_st > 0``, after the uv plane).

Run with ``pytest tests/hard_cases/pending_lightfield.py``.
"""

import numpy as np

from vizlf.camera import Camera
from vizlf.lightfield import view_of
from vizlf.relighting import relight

from .test_normals_hard import field, light


def test_camera_looking_away_from_the_field_sees_nothing():
    lf, illum = field(1.0)
    away = Camera.create((0, 0, 3), (0, 0, 6), (0, 1, 0), 30.0, (8, 8))
    assert not view_of(lf.twoplane, away).inside.any()
    res = relight("A2.2", lf, away, [light(1.0)], illum, filter="uvst")
    assert not res.mask.any()
    assert np.all(res.image == 0.0)
