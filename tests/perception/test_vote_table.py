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
