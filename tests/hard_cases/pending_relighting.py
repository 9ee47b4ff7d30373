"""PENDING (not collected): bugs found in vizlf/relighting.py.

BUG relighting-1 -- ``diagonal_normals`` (and the A2.x kernel
``_approx_normal_kernel`` through ``_diag_normal``) falls back to ``-q``
with ``ok = False`` for a perfectly planar, non-degenerate quad whose size
is below ~1e-75 or above ~1e75: ``|d1|^2 |d2|^2`` underflows to 0 (or
overflows to inf) and so does ``cx^2 + cy^2 + cz^2``.  Input: the unit
square in z = 0 scaled by 1e-150 (or 1e150), q = (0, 0, -1) -> ok False.
Expected: normal (0, 0, 1), ok True (the test is scale-free in exact
arithmetic); fix: scale the diagonals by their max-abs component first.
Low severity (real scenes are far from these sizes).

BUG relighting-2 -- ``RelightOptions(depth_threshold=...)`` is not
validated: a negative (-5) or NaN threshold silently disables the
silhouette rejection (the kernel tests ``thr >= 0``; ``abs(d) > nan`` is
False), giving exactly the image without a threshold -- the root cause of
cli-3.  Input: A2.2, uvst, the two-step quad field of test_normals_hard,
``depth_threshold=-5.0`` or ``nan`` -> image identical to
``depth_threshold=None``.  Expected: VizlfError "depth_threshold: expected a
finite non-negative number" (inf may stay "no rejection").

Run with ``pytest tests/hard_cases/pending_relighting.py``.
"""

import numpy as np
import pytest

from vizlf.relighting import diagonal_normals


@pytest.mark.parametrize("scale", [1e-150, 1e150])
def test_diagonal_normal_is_scale_free(scale):
    p = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0]], float) * scale
    n, ok = diagonal_normals(p[0:1], p[1:2], p[2:3], p[3:4], np.array([[0, 0, -1.0]]))
    assert ok[0]
    np.testing.assert_allclose(n, [[0, 0, 1.0]])


@pytest.mark.parametrize("thr", [-5.0, float("nan")])
def test_invalid_depth_threshold_is_rejected(thr):
    from vizlf._validation import VizlfError
    from vizlf.relighting import RelightOptions, relight

    from .test_normals_hard import camera, field, light

    lf, illum = field(1.0, "steps")
    with pytest.raises(VizlfError, match="depth_threshold"):
        relight("A2.2", lf, camera(1.0), [light(1.0)], illum, filter="uvst",
                options=RelightOptions(depth_threshold=thr))
