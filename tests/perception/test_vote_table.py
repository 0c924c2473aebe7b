"""The sparse class-vote table against the dense (rows, NUM_CLASSES) float32 array it replaced."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import InputError, TraversabilityAnalyser
from perception._classes import NUM_CLASSES
from perception._store import VoxelStore
from perception._vote_table import VoteTable

N_ROWS = 12


def _dense_add(votes, rows, ids, weights):
    """The dense formula before the table (``_votes.scatter_votes`` of the dense array)."""
    urows, inv = np.unique(rows, return_inverse=True)
    add = np.bincount(inv * NUM_CLASSES + ids, weights=weights, minlength=len(urows) * NUM_CLASSES)
    votes[urows] += add.reshape(len(urows), NUM_CLASSES).astype(np.float32)
    return urows


def _dense_top(votes):
    return np.where(votes.sum(axis=1) > 0, np.argmax(votes, axis=1), -1).astype(np.int16)


_op = st.tuples(
    st.sampled_from(["add", "add", "add", "clear"]),
    st.lists(st.integers(0, N_ROWS - 1), min_size=0, max_size=30),
    st.integers(0, 2**31 - 1),
    st.booleans(),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(_op, min_size=1, max_size=8))
def test_the_table_gives_the_dense_arrays_sums_and_classes_bit_for_bit(ops):
    dense = np.zeros((N_ROWS, NUM_CLASSES), dtype=np.float32)
    table = VoteTable()
    for kind, rows, seed, weighted in ops:
        rng = np.random.default_rng(seed)
        rows = np.asarray(rows, dtype=np.int64)
        if kind == "clear":
            rows = np.unique(rows)
            dense[rows] = 0.0
            table.clear(rows)
        else:
            ids = rng.integers(0, 4, len(rows))  # few classes: ties and repeats are common
            w = rng.choice([0.0, 0.25, 0.5, 1.0, 0.1 + rng.random()], len(rows)) if weighted else None
            np.testing.assert_array_equal(table.add(rows, ids, w), _dense_add(dense, rows, ids, w))
        assert np.all(np.diff(table.codes) > 0)
        every = np.arange(N_ROWS)
        np.testing.assert_array_equal(table.dense(every), dense)
        np.testing.assert_array_equal(table.top(every), _dense_top(dense))
        shuffled = np.random.default_rng(seed).permutation(N_ROWS)
        np.testing.assert_array_equal(table.top(shuffled), _dense_top(dense)[shuffled])


def _universe(block_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows at both ends of blocks far apart (blocks between them stay empty), and rows that never
    get a vote: in a block with entries, in an empty block, past the last block."""
    ids = np.unique([b * block_rows + o for b in (0, 1, 2, 5, 9) for o in (0, 1, block_rows - 1)])
    never = np.r_[2, 3 * block_rows + 1, 4 * block_rows, ids[-1] + 1, 12 * block_rows, 40 * block_rows + 3]
    return ids, np.setdiff1d(never, ids)


_blocked_op = st.tuples(
    st.sampled_from(["add", "add", "add", "clear"]),
    st.lists(st.integers(0, 14), min_size=0, max_size=40),  # positions in _universe's ids
    st.integers(0, 2**31 - 1),
    st.booleans(),
)


@pytest.mark.parametrize("block_rows", [1, 4, 1 << 16])
@settings(max_examples=100, deadline=None)
@given(ops=st.lists(_blocked_op, min_size=1, max_size=8), query=st.lists(st.integers(0, 30), max_size=40))
def test_a_blocked_table_gives_the_dense_arrays_entries_sums_and_classes_bit_for_bit(block_rows, ops, query):
    ids, never = _universe(block_rows)
    dense = np.zeros((len(ids), NUM_CLASSES), dtype=np.float32)
    present = np.zeros(dense.shape, dtype=bool)  # the pairs that got a vote (a zero one too)
    table = VoteTable(block_rows=block_rows)
    every = np.r_[ids, never]
    every_dense = np.zeros((len(every), NUM_CLASSES), dtype=np.float32)
    for kind, at, seed, weighted in ops:
        rng = np.random.default_rng(seed)
        at = np.asarray(at, dtype=np.int64) % len(ids)
        if kind == "clear":
            at = np.unique(at)
            dense[at], present[at] = 0.0, False
            table.clear(ids[at])
        else:
            cls = rng.integers(0, 4, len(at))  # few classes: ties and repeats are common
            w = rng.choice([0.0, 0.25, 0.5, 1.0, 0.1 + rng.random()], len(at)) if weighted else None
            got = table.add(ids[at], cls, w)
            assert got.dtype == np.int64
            np.testing.assert_array_equal(got, ids[_dense_add(dense, at, cls, w)])
            present[at, cls] = True
        r, c = np.nonzero(present)
        np.testing.assert_array_equal(table.codes, ids[r] * NUM_CLASSES + c)
        np.testing.assert_array_equal(table.weights.view(np.uint32), dense[r, c].view(np.uint32))
        assert len(table) == len(r)
        every_dense[: len(ids)] = dense
        order = np.random.default_rng(seed).permutation(len(every))
        picks = [order, np.argsort(every), np.asarray(query, dtype=np.int64) % len(every)]
        picks.append(np.flatnonzero(every < block_rows))
        for pick in picks:  # any order, sorted, repeats, rows without votes, none, one block
            np.testing.assert_array_equal(
                table.dense(every[pick]).view(np.uint32), every_dense[pick].view(np.uint32)
            )
            np.testing.assert_array_equal(table.top(every[pick]), _dense_top(every_dense)[pick])


def test_a_table_made_of_the_global_arrays_splits_them_into_blocks():
    rng = np.random.default_rng(3)
    t = VoteTable()
    t.add(rng.integers(0, 200, 600), rng.integers(0, NUM_CLASSES, 600), rng.random(600))
    for block_rows in (1, 4, 64, 1 << 16):
        b = VoteTable(t.codes, t.weights, block_rows=block_rows)
        np.testing.assert_array_equal(b.codes, t.codes)
        np.testing.assert_array_equal(b.weights, t.weights)
        assert len(b) == len(t) and b.nbytes == t.nbytes
        rows = rng.permutation(260)
        np.testing.assert_array_equal(b.top(rows), t.top(rows))
        np.testing.assert_array_equal(b.dense(rows), t.dense(rows))
    codes = t.codes
    codes[:] = 0  # a new array: the table keeps its own
    assert t.codes[-1] > 0


def test_a_bad_block_size_or_a_negative_row_is_refused():
    with pytest.raises(ValueError, match="power of two"):
        VoteTable(block_rows=6)
    with pytest.raises(InputError, match=">= 0"):
        VoteTable(block_rows=4).add(np.array([3, -1]), np.array([0, 2]))


def test_ties_go_to_the_lower_class_and_zero_weights_make_no_class():
    t = VoteTable()
    t.add(np.array([0, 0, 1, 2]), np.array([7, 3, 5, 9]), np.array([1.0, 1.0, 0.0, 2.0]))
    np.testing.assert_array_equal(t.top(np.array([0, 1, 2, 3])), [3, -1, 9, -1])


def _fused(classes: bool) -> TraversabilityAnalyser:
    xy = np.stack(np.meshgrid(np.arange(0, 2, 0.05), np.arange(0, 2, 0.05)), -1).reshape(-1, 2)
    pts = np.c_[xy, 0.02 * np.sin(3 * xy[:, 0])]
    ids = np.where(xy[:, 0] < 1.0, 3, 4) if classes else None
    ana = TraversabilityAnalyser("rover")
    ana.update(pts, class_ids=ids, origin=np.array([1.0, 1.0, 1.5]))
    n = len(ana)
    ana.add_class_votes(
        np.arange(0, n, 2), np.full(len(range(0, n, 2)), 7), np.full(len(range(0, n, 2)), 0.6)
    )
    return ana


def test_a_store_saved_with_the_dense_votes_loads_as_the_same_table():
    store = _fused(classes=True)._store
    rows = store.rows()
    codes, weights = rows.pop("vote_codes"), rows.pop("vote_weights")
    rows["votes"] = store.votes.dense(np.arange(store.n))  # the layout of stores saved before the table
    old = VoxelStore.from_rows(rows)
    np.testing.assert_array_equal(old.votes.codes, codes)
    np.testing.assert_array_equal(old.votes.weights, weights)
    assert len(codes) < 2 * store.n  # sparse: about one entry per voxel here, not NUM_CLASSES


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r.pop("vote_weights"), "no array 'vote_weights'"),
        (
            lambda r: r.update(votes=np.zeros((len(r["keys"]), NUM_CLASSES), np.float32)),
            "unknown array 'votes'",
        ),
        (lambda r: r.update(vote_codes=r["vote_codes"][::-1].copy()), "strictly increasing"),
        (
            lambda r: r.update(vote_codes=r["vote_codes"] + NUM_CLASSES * len(r["keys"])),
            "strictly increasing",
        ),
        (lambda r: r.update(vote_codes=r["vote_codes"].astype(np.int32)), "'vote_codes' is int32"),
        (lambda r: r.update(vote_weights=-r["vote_weights"]), "finite and >= 0"),
        (lambda r: r.update(vote_weights=r["vote_weights"][:-1]), "'vote_weights' is float32"),
    ],
)
def test_a_bad_vote_table_is_refused_by_name(change, message):
    rows = _fused(classes=False)._store.rows()
    change(rows)
    with pytest.raises(InputError, match=message):
        VoxelStore.from_rows(rows, where="map m.npz")


def test_a_dense_votes_array_of_the_wrong_shape_is_refused():
    rows = _fused(classes=False)._store.rows()
    del rows["vote_codes"], rows["vote_weights"]
    rows["votes"] = np.zeros((3, NUM_CLASSES), np.float32)
    with pytest.raises(InputError, match="array 'votes' is float32"):
        VoxelStore.from_rows(rows)


def test_a_map_saved_with_the_dense_votes_loads_and_fuses_on_like_a_new_one(tmp_path):
    ana = _fused(classes=True)
    ana.save(tmp_path / "new.npz")
    with np.load(tmp_path / "new.npz", allow_pickle=False) as z:
        members = {k: z[k] for k in z.files}
    del members["store/vote_codes"], members["store/vote_weights"]
    members["store/votes"] = ana._store.votes.dense(np.arange(len(ana)))  # the layout before the table
    np.savez(tmp_path / "old.npz", **members)
    old, new = (TraversabilityAnalyser.load(tmp_path / f"{k}.npz") for k in ("old", "new"))
    xy = np.stack(np.meshgrid(np.arange(0.5, 2.5, 0.05), np.arange(0, 2, 0.05)), -1).reshape(-1, 2)
    pts = np.c_[xy, 0.02 * np.sin(3 * xy[:, 0]) + 0.06 * (xy[:, 1] > 1.2)]  # a step: changed voxels
    ids = np.where(xy[:, 0] < 1.5, 4, 9)
    for a in (old, new):
        a.update(pts, class_ids=ids, origin=np.array([1.0, 1.0, 1.5]))
        a.add_class_votes(np.arange(0, len(a), 5), np.full(len(range(0, len(a), 5)), 9))
    for name, arr in new.cloud.arrays().items():
        assert np.array_equal(arr, old.cloud.arrays()[name], equal_nan=True), name
    np.testing.assert_array_equal(
        old._store.votes.dense(np.arange(len(old))), new._store.votes.dense(np.arange(len(new)))
    )
