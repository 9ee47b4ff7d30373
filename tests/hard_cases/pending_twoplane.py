"""PENDING (not collected): bugs found in vizlf/twoplane.py.

(Bug twoplane-1, the direction-length dependence of ``line_coords``, was
fixed; its test is in test_twoplane_hard.py.)

Run with ``pytest tests/hard_cases/pending_twoplane.py``.
"""

import pytest

from .conftest import front_twoplane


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
