"""The voxel store's scratch masks and its record of the drop rule's evidence rows."""

from __future__ import annotations

import numpy as np
import pytest

from perception._store import VoxelStore


def _store(n: int) -> VoxelStore:
    s = VoxelStore(capacity=8)
    s.append(np.arange(n, dtype=np.int64) * 3, np.zeros((n, 3)))
    return s


def test_marked_masks_nest_and_are_all_false_again_after_use():
    s = _store(20)  # grown from a capacity of 8
    with s.marked(np.array([1, 5])) as a:
        assert a.shape == (20,) and np.flatnonzero(a).tolist() == [1, 5]
        with s.marked(np.array([5, 7, 19])) as b:
            assert np.flatnonzero(b).tolist() == [5, 7, 19]
            assert np.flatnonzero(a).tolist() == [1, 5]  # another mask
    assert not any(m.any() for m in s._marks)
    with pytest.raises(ValueError), s.marked(np.array([2])) as c:
        assert c[2]
        raise ValueError("a failure inside the block")
    assert not any(m.any() for m in s._marks)


def test_a_store_that_grows_while_a_mask_is_lent_says_so():
    s = _store(8)
    with pytest.raises(RuntimeError, match="marked"), s.marked(np.array([0])):
        s.append(np.array([1000], dtype=np.int64), np.zeros((1, 3)))  # past the capacity: the arrays grow


def test_the_drop_rows_follow_the_evidence():
    s = _store(10)
    s.drop_m[[7, 2]] = [0.5, 0.3]
    s.note_drops(np.array([7, 2, 4]))  # row 4 has no evidence: not noted
    assert s.drop_rows().tolist() == [2, 7]
    s.drop_m[5] = 0.2
    s.note_drops(np.array([5, 7]))
    assert s.drop_rows().tolist() == [2, 5, 7]
    s.clear_drops(np.array([5]))
    assert s.drop_rows().tolist() == [2, 7] and np.isnan(s.drop_m[5]) and s.drop_col[5] == -1
    s.clear_rows(np.array([2, 3]))  # gone rows prove nothing
    assert s.drop_rows().tolist() == [7]
    loaded = VoxelStore.from_rows(s.rows())
    assert loaded.drop_rows().tolist() == [7]
