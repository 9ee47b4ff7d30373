"""PENDING (not collected): bugs found in vizlf/shading.py.

BUG shading-1 -- ``shade`` returns inf for finite inputs when light colours
are near the float64 limit: three point lights of colour 1e308 (a scene's
``intensity`` accepts any finite positive number) on a lit point sum to
inf, contradicting the docstring ("never NaN/inf for finite inputs") and
the project rule that no inf reaches an image (relit images are returned
unclipped).  Input: P = 0, N = V = +z, three lights at (0, 0, 1), colour
(1e308,)*3, kd = 0.7 -> inf.  Expected: a finite result (e.g. the
accumulation clipped to the float64 maximum, or intensities bounded at
validation with a SceneError naming the key).

Run with ``pytest tests/hard_cases/pending_shading.py``.
"""

import numpy as np

from vizlf.shading import Material, shade

from .test_shading_hard import finite, point_light


def test_huge_intensities_do_not_overflow():
    P = np.zeros((1, 3))
    N = np.array([[0.0, 0.0, 1.0]])
    mat = Material(np.array([1.0, 1.0, 1.0]), ka=0.0, kd=0.7, ks=0.0)
    lights = [point_light((0, 0, 1), (1, 0, 0), (1e308,) * 3)] * 3
    assert finite(shade(P, N, N, [mat], [0], lights))
