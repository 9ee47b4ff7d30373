"""The compiled primitives of vizlf.geometry.kernels not covered by the
per-ray tests (those are in test_twoplane.py and test_camera.py)."""

import sys

import numba
import numpy as np
import pytest
from numba import types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic

from vizlf.geometry.kernels import borrow


@intrinsic
def _meminfo_is_null(typingctx, a):
    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, value=args[0])
        return builder.icmp_unsigned("==", ary.meminfo, cgutils.get_null_value(ary.meminfo.type))

    return types.boolean(a), codegen


@numba.njit
def _touch(a, i):
    a[i] += 1.0
    return a.shape[0]


@numba.njit
def _through_borrowed(a, n):
    b = borrow(a)
    total = 0
    for i in range(n):
        total += _touch(b, i % b.shape[0])
    return total, _meminfo_is_null(a), _meminfo_is_null(b)


def test_a_borrowed_array_is_the_same_data_without_a_meminfo():
    a = np.zeros(7)
    before = sys.getrefcount(a)
    total, owner_null, borrowed_null = _through_borrowed(a, 700)
    assert total == 7 * 700
    assert not owner_null and borrowed_null
    # Written through the borrowed view, and no reference taken or dropped.
    np.testing.assert_array_equal(a, np.full(7, 100.0))
    assert sys.getrefcount(a) == before


@numba.njit
def _borrowed_tuple(t):
    a, k, (b, x) = borrow(t)
    b[0, 1] = x
    return (a[2] + k, b.strides[0], _meminfo_is_null(a), _meminfo_is_null(b),
            _meminfo_is_null(b[1]))


def test_tuples_are_borrowed_member_by_member_and_keep_strides():
    a = np.arange(4.0)
    b = np.zeros((3, 5), np.float32)[:, ::2]  # a strided view keeps its strides
    v, stride, a_null, b_null, row_null = _borrowed_tuple((a, 3, (b, 2.5)))
    assert v == 5.0 and stride == b.strides[0]
    assert a_null and b_null and row_null  # views of a borrowed array borrow too
    assert b[0, 1] == 2.5


def test_only_arrays_numbers_and_tuples_of_them_can_be_borrowed():
    @numba.njit
    def borrow_a_list(x):
        return len(borrow(x))

    with pytest.raises(TypingError, match="borrow"):
        borrow_a_list([1.0, 2.0])
