"""Set operations on index arrays by sorting: the same arrays as numpy's."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception._sets import union_sorted, unique_sorted

_ints = st.lists(st.integers(-(2**62), 2**62), max_size=60)
_small = st.lists(st.integers(-5, 5), max_size=60)


@settings(max_examples=200, deadline=None)
@given(st.one_of(_ints, _small), st.one_of(_ints, _small), st.one_of(_ints, _small))
def test_same_as_numpy(a, b, c):
    arrays = [np.asarray(x, dtype=np.int64) for x in (a, b, c)]
    got = union_sorted(*arrays)
    want = np.union1d(np.union1d(arrays[0], arrays[1]), arrays[2])
    assert got.dtype == want.dtype and np.array_equal(got, want)
    for x in arrays:
        u = unique_sorted(x)
        assert u.dtype == np.int64 and np.array_equal(u, np.unique(x))


def test_sorted_inputs_and_empties():
    rng = np.random.default_rng(0)
    a = np.sort(rng.choice(10**6, 50_000, replace=False))
    b = np.sort(rng.choice(10**6, 40_000, replace=False))
    assert np.array_equal(union_sorted(a, b), np.union1d(a, b))
    empty = np.zeros(0, dtype=np.int64)
    assert union_sorted(empty, empty).dtype == np.int64 and len(union_sorted(empty, empty)) == 0
    assert np.array_equal(union_sorted(empty, a), a)
    assert np.array_equal(unique_sorted(np.array([3, 3, 1], dtype=np.int32)), [1, 3])
