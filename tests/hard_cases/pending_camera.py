"""PENDING (not collected): bugs found in vizlf/camera.py.

BUG camera-2 -- ``Camera.rays(ratio)`` converts with ``int(ratio)``: a
ratio of 2.7 silently becomes 2, ``True`` becomes 1 and the string "2"
becomes 2, while ``visibility.mark_field`` rejects the same values with
"ratio: expected a positive integer".  Input: ``cam.rays(2.7)`` on an 8x8
camera -> a 4x4 grid.  Expected: GeometryError "ratio: expected a positive
integer, got 2.7" (bool and non-integral values rejected; integral numpy
values accepted).

BUG camera-3 -- ``Camera.pixel_rays`` (documented: unit directions)
returns zero vectors for pixel positions beyond ~1e154 (the norm overflows:
row 1e200 or -1e160 -> direction (0, 0, 0)) and NaN directions for inf or
NaN positions (with a RuntimeWarning).  The app's ``select_pixel`` copes
(the line is then invalid), but a caller casting these rays gets NaN.
Expected: unit directions for any finite position (divide by the largest
component first, as ``twoplane.rescale_directions`` does); a GeometryError
for non-finite positions.

Run with ``pytest tests/hard_cases/pending_camera.py``.
"""

import pytest

from vizlf._validation import GeometryError
from vizlf.camera import Camera


@pytest.mark.parametrize("ratio", [2.7, True, "2"])
def test_non_integer_ratios_are_rejected(ratio):
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    with pytest.raises(GeometryError, match="ratio: expected a positive integer"):
        cam.rays(ratio)


@pytest.mark.parametrize("row", [1e200, -1e160])
def test_far_pixel_positions_give_unit_rays(row):
    import numpy as np

    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    _, d = cam.pixel_rays(np.array([row]), np.array([3.0]))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)


@pytest.mark.parametrize("row", [float("nan"), float("inf")])
def test_non_finite_pixel_positions_are_rejected(row):
    import numpy as np

    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    with pytest.raises(GeometryError):
        cam.pixel_rays(np.array([row]), np.array([3.0]))
