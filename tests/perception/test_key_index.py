"""The store's key index (``perception._key_index.KeyIndex``) against one sorted array."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception._key_index import KeyIndex


class _Reference:
    """The index as one sorted array with ``np.insert``: what the two runs must equal."""

    def __init__(self) -> None:
        self.keys = np.zeros(0, dtype=np.int64)
        self.rows = np.zeros(0, dtype=np.int64)

    def insert(self, keys: np.ndarray, rows: np.ndarray) -> None:
        pos = np.searchsorted(self.keys, keys)
        self.keys = np.insert(self.keys, pos, keys)
        self.rows = np.insert(self.rows, pos, rows)

    def lookup(self, q: np.ndarray) -> np.ndarray:
        pos = np.minimum(np.searchsorted(self.keys, q), max(len(self.keys) - 1, 0))
        if len(self.keys) == 0:
            return np.full(len(q), -1, dtype=np.int64)
        return np.where(self.keys[pos] == q, self.rows[pos], -1)

    def ranges(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        inside = np.zeros(len(self.keys), dtype=bool)
        for a, b in zip(lo, hi, strict=True):
            inside |= (self.keys >= a) & (self.keys <= b)
        return self.rows[inside]


@st.composite
def _batches(draw):
    """Batches of distinct keys in [0, 400) (each key in one batch only), in insertion order."""
    keys = draw(st.permutations(range(400)))
    n = draw(st.integers(0, 400))
    cuts = sorted(draw(st.lists(st.integers(0, n), max_size=12)))
    bounds = [0, *cuts, n]
    return [np.sort(np.asarray(keys[a:b], dtype=np.int64)) for a, b in pairwise(bounds)]


@st.composite
def _ranges(draw):
    """Disjoint, ascending closed ranges over [-5, 405]."""
    ends = sorted(draw(st.lists(st.integers(-5, 405), max_size=10, unique=True)))
    ends = ends[: len(ends) // 2 * 2]
    lo, hi = np.asarray(ends[0::2], dtype=np.int64), np.asarray(ends[1::2], dtype=np.int64)
    return lo, hi


@settings(max_examples=300, deadline=None)
@given(
    batches=_batches(), split_at=st.sampled_from([0, 3, 40, 1 << 18]), queries=st.lists(_ranges(), max_size=3)
)
def test_the_two_runs_answer_as_one_sorted_array(batches, split_at, queries):
    index, ref, n = KeyIndex(split_at=split_at), _Reference(), 0
    probe = np.arange(-3, 404, dtype=np.int64)
    for keys in batches:
        rows = np.arange(n, n + len(keys), dtype=np.int64)
        index.insert(keys, rows)
        ref.insert(keys, rows)
        n += len(keys)
        assert len(index) == n
        np.testing.assert_array_equal(index.lookup(probe), ref.lookup(probe))
        for lo, hi in queries:
            got = index.ranges(lo, hi)
            assert got.dtype == np.int64
            np.testing.assert_array_equal(got, ref.ranges(lo, hi))
    keys, rows = index.sorted()
    np.testing.assert_array_equal(keys, ref.keys)
    np.testing.assert_array_equal(rows, ref.rows)
    assert index.nbytes == 12 * n


def test_an_index_built_from_keys_equals_one_grown_by_inserts():
    rng = np.random.default_rng(3)
    keys = rng.choice(1 << 40, 5_000, replace=False).astype(np.int64)
    grown = KeyIndex(split_at=100)
    for a in range(0, 5_000, 700):  # rows in blocks, each block's keys sorted as the store appends them
        order = np.argsort(keys[a : a + 700])
        grown.insert(keys[a : a + 700][order], np.arange(a, a + len(order))[order])
    built = KeyIndex(keys)
    for x, y in zip(built.sorted(), grown.sorted(), strict=True):
        np.testing.assert_array_equal(x, y)
    assert not built.has_duplicates()
    assert KeyIndex(np.array([5, 2, 5], dtype=np.int64)).has_duplicates()


def test_the_second_run_stays_small_as_the_index_grows():
    index = KeyIndex(split_at=10_000)
    for a in range(0, 100_000, 1_500):
        index.insert(np.arange(a, a + 1_500, dtype=np.int64) * 7, np.arange(a, a + 1_500))
        if len(index._keys) < 10_000:
            assert len(index._new_keys) == 0  # one run below split_at
        assert len(index._new_keys) <= len(index._keys) // 16
    assert len(index) == 100_500
    assert 0 < len(index._new_keys)  # the test saw the second run
