"""PENDING (not collected): bugs found in vizlf/camera.py.

BUG camera-2 -- ``Camera.rays(ratio)`` converts with ``int(ratio)``: a
ratio of 2.7 silently becomes 2, ``True`` becomes 1 and the string "2"
becomes 2, while ``visibility.mark_field`` rejects the same values with
"ratio: expected a positive integer".  Input: ``cam.rays(2.7)`` on an 8x8
camera -> a 4x4 grid.  Expected: GeometryError "ratio: expected a positive
integer, got 2.7" (bool and non-integral values rejected; integral numpy
values accepted).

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
