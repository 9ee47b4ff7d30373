"""PENDING (not collected): bugs found in vizlf/camera.py.

BUG camera-1 -- ``Camera.project`` decides "in front of the camera" with a
threshold ``1e-12 * (1 + max |rel|)`` taken over the *whole batch*, so one
far point makes every near point of the same call invalid.  Input: camera
at (0, 0, 5) looking at the origin, ``project([[1e300, -1e300, -1e300],
[1e-310, 0, 0]])`` -> valid ``[True, False]``, although (1e-310, 0, 0) is
5 units in front of the eye (alone it is valid).  Expected: the validity of
a point does not depend on the other points; fix: a per-row maximum
(``np.abs(rel).max(axis=1)``).

Run with ``pytest tests/hard_cases/pending_camera.py``.
"""

import numpy as np

from vizlf.camera import Camera


def test_validity_of_a_point_does_not_depend_on_the_batch():
    cam = Camera.create((0, 0, 5), (0, 0, 0), size=(8, 8))
    pts = np.array([[1e300, -1e300, -1e300], [1e-310, 0, 0]])
    _, alone = cam.project(pts[1:])
    _, together = cam.project(pts)
    assert alone[0]
    assert together[1] == alone[0]
