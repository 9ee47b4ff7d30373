"""PENDING (not collected): bugs found in vizlf/twoplane.py.

BUG twoplane-1 -- ``TwoPlane.line_coords`` (and ``intersect_plane``) reject
valid lines whose direction has a denormal or a huge (>~1e154) length: the
parallel test compares ``|d.n|`` with ``PARALLEL_EPS * |d|`` where ``|d|``
underflows to 0 or overflows to inf (and ``t`` overflows).  Input: line
through (0.1, 0.1, 5) with direction (0, 0, -1e-310) or (0, 0, -1e300) on a
2PP whose planes are z = 0.6 and z = 10.6 -> valid False, coordinates 0.
Expected: the same valid coordinates as for direction (0, 0, -1) (a line's
coordinates do not depend on the length of its direction vector); fix:
divide the directions by their max-abs component before the test.

Run with ``pytest tests/hard_cases/pending_twoplane.py``.
"""

import numpy as np
import pytest

from .conftest import front_twoplane


@pytest.mark.parametrize("k", [1e-310, 1e-160, 1e160, 1e300])
def test_line_coords_do_not_depend_on_the_direction_length(k):
    tp = front_twoplane()
    o = np.array([[0.1, 0.1, 5.0]])
    ref, ref_valid = tp.line_coords(o, [[0.0, 0.0, -1.0]])
    coords, valid = tp.line_coords(o, [[0.0, 0.0, -k]])
    assert ref_valid[0]
    assert valid[0]
    np.testing.assert_allclose(coords, ref, rtol=1e-12)


# BUG twoplane-2 -- ``TwoPlane.n_samples`` is ``int(np.prod(shape))``,
# which wraps around in int64: uv resolution (2**62, 2**62) and st (4, 4)
# gives 0 samples.  ``visibility.estimate_build`` then reports 0 bytes, the
# memory limit is bypassed, and ``build_visibility(..., memory_limit=1 GiB)``
# fails with numpy's ValueError "array is too big" instead of a
# MemoryLimitError with the estimate.  Expected: the exact Python-int
# product (``math.prod``), so the limit refuses the build.

def test_sample_count_does_not_wrap_and_the_limit_refuses():
    from vizlf import visibility as V
    from vizlf._validation import MemoryLimitError

    tp = front_twoplane(uv_res=(2**62, 2**62), st_res=(4, 4))
    assert tp.n_samples == 2**124 * 16
    with pytest.raises(MemoryLimitError):
        V.build_visibility(None, None, [tp], memory_limit=2**30)
