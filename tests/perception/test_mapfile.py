"""A map that persists: ``TraversabilityAnalyser.save`` / ``load`` hold the whole state, bit for bit."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from analysis_synth import box, surface

from perception import MAP_VERSION, InputError, TraversabilityAnalyser, save_analysed
from perception._mapfile import load_map
from perception._store import VoxelStore

RNG = np.random.default_rng(7)
# a ground with a box, a fall into unseen ground (a drop the rays prove) and a bush (points the rays
# pass below)
WORLD = np.concatenate(
    [
        surface(0, 6, 0, 4, 0.0),
        surface(7.5, 10, 0, 4, -1.0),
        box(4.0, 4.5, 1.0, 1.5, 0.0, 0.6),
        surface(2.0, 2.3, 2.6, 2.9, 0.5, spacing=0.1),
    ]
)
CLASSES = (np.arange(len(WORLD)) % 7).astype(np.int16)


def _scan(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scan ``k``: the world within 6 m of a sensor moving along x, noisy, with per-point classes;
    the low ground the rim at x = 6 hides from the sensor is left out (a ray to it would pass
    through the rim)."""
    origin = np.array([0.5 + 1.2 * k, 2.0, 1.0])
    hidden = (WORLD[:, 0] >= 7.5) & (WORLD[:, 0] < 12.0 - origin[0])
    near = np.flatnonzero((np.hypot(*(WORLD[:, :2] - origin[:2]).T) < 6.0) & ~hidden)
    pick = near[RNG.random(len(near)) < 0.6]
    pts = WORLD[pick] + RNG.normal(0.0, 0.005, (len(pick), 3))
    base = np.eye(4)
    base[:3, 3] = [origin[0], origin[1], 0.0]
    return pts, CLASSES[pick], origin, base


SCANS = [_scan(k) for k in range(6)]


def _fuse(ana: TraversabilityAnalyser, scans, *, classes: bool) -> None:
    for pts, ids, origin, base in scans:
        ana.update(
            pts, class_ids=ids if classes else None, origin=origin, base_pose=base, footprint_m=(0.6, 0.5)
        )
    if not classes:  # camera-like votes on existing points: the vote array is made here
        n = len(ana)
        ana.add_class_votes(
            np.arange(0, n, 3), np.full(len(range(0, n, 3)), 3), np.full(len(range(0, n, 3)), 0.5)
        )


def _same_state(a: TraversabilityAnalyser, b: TraversabilityAnalyser) -> None:
    """Every attribute of the two analysers is equal (arrays bit for bit, NaN where NaN)."""
    assert set(vars(a)) == set(vars(b))
    for name, va in vars(a).items():
        vb = getattr(b, name)
        if isinstance(va, VoxelStore):
            ra, rb = va.rows(), vb.rows()
            assert set(ra) == set(rb), name
            for k in ra:
                assert ra[k].dtype == rb[k].dtype and np.array_equal(ra[k], rb[k], equal_nan=True), k
            for xa, xb in zip(va._index.sorted(), vb._index.sorted(), strict=True):
                assert xa.dtype == xb.dtype and np.array_equal(xa, xb)
            for st in (va, vb):  # the drop rule's rows, kept as evidence comes and goes, or rebuilt on load
                assert np.array_equal(st.drop_rows(), np.flatnonzero(np.isfinite(st.view("drop_m"))))
        elif isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and np.array_equal(va, vb, equal_nan=True), name
        else:
            assert va == vb, name


@pytest.mark.parametrize("classes", [True, False], ids=["votes-before-save", "votes-after-load"])
def test_fusing_through_a_saved_map_is_bit_for_bit_one_run(tmp_path, classes):
    one = TraversabilityAnalyser("rover")
    _fuse(one, SCANS[:3], classes=classes)
    _fuse(one, SCANS[3:], classes=classes)

    first = TraversabilityAnalyser("rover")
    _fuse(first, SCANS[:3], classes=classes)
    first.save(tmp_path / "map.npz")
    loaded = TraversabilityAnalyser.load(tmp_path / "map.npz")
    _same_state(first, loaded)  # the whole state came back
    _fuse(loaded, SCANS[3:], classes=classes)

    s = one._store  # the scans exercise the drop rule, the ray evidence, the footprint fill and votes
    assert one.drops()[0].size and s.view("transparent").any() and s.view("synthetic").any()
    assert np.count_nonzero(one.cloud.class_id >= 0) and one._traced_from is not None
    _same_state(one, loaded)
    for name, arr in one.cloud.arrays().items():
        assert np.array_equal(arr, loaded.cloud.arrays()[name], equal_nan=True), name


def test_every_per_row_array_of_the_store_is_saved(tmp_path):
    """Fails when the store gains a per-row array that array_names() does not list (it would not be
    saved), or when a listed one is missing from the file."""
    ana = TraversabilityAnalyser("rover")
    _fuse(ana, SCANS[:2], classes=True)
    store = ana._store
    per_row = {k for k, v in vars(store).items() if isinstance(v, np.ndarray) and len(v) == store._cap}
    assert not any(m.any() for m in store._marks)  # VoxelStore.marked's scratch: all False between uses
    assert per_row == set(VoxelStore.array_names())
    ana.save(tmp_path / "map.npz")
    with np.load(tmp_path / "map.npz", allow_pickle=False) as z:
        saved = {k.removeprefix("store/") for k in z.files if k.startswith("store/")}
        state = {k.removeprefix("state/") for k in z.files if k.startswith("state/")} | set(z["state_none"])
    assert saved == per_row | {"vote_codes", "vote_weights"}  # the sparse class votes (their own table)
    assert state == set(vars(ana)) - {"vehicle", "params", "_store"}


def _members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _rewrite(path: Path, members: dict[str, np.ndarray]) -> Path:
    with open(path, "wb") as fh:
        np.savez(fh, **members)
    return path


@pytest.fixture()
def saved(tmp_path) -> Path:
    ana = TraversabilityAnalyser("tall")
    _fuse(ana, SCANS[:2], classes=True)
    return ana.save(tmp_path / "map.npz")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: m.update(version=np.int64(MAP_VERSION + 1)), "version"),
        (lambda m: m.pop("vehicle"), "'vehicle'"),
        (lambda m: m.update({"store/slope_deg": m["store/slope_deg"].astype(np.float64)}), "'slope_deg'"),
        (lambda m: m.update({"store/layer": m["store/layer"][:-1]}), "'layer'"),
        (lambda m: m.pop("store/confirmed"), "'confirmed'"),
        (lambda m: m.update({"store/extra": m["store/keys"]}), "'extra'"),
        (lambda m: m.update({"store/keys": np.repeat(m["store/keys"][:1], len(m["store/keys"]))}), "twice"),
        (lambda m: m.update({"state/_scan": np.float32(2.5)}), "'_scan'"),
        (lambda m: m.update({"state/_novel": np.int64(1)}), "'_novel'"),
        (lambda m: m.pop("state/_held"), "'_held'"),
        (lambda m: m.update(params=np.str_(json.dumps({"voxel_m": 0.1}))), "analysis parameter"),
        (lambda m: m.update(params=np.str_("{not json")), "JSON"),
        (lambda m: m.update(vehicle=np.str_('name = "x"\n')), "vehicle"),
        (lambda m: m.update(format=np.str_("something/else")), "format"),
    ],
)
def test_a_broken_map_is_refused_with_the_problem_named(saved, change, message):
    members = _members(saved)
    change(members)
    with pytest.raises(InputError, match=message):
        TraversabilityAnalyser.load(_rewrite(saved, members))


def test_not_a_map(tmp_path, saved):
    with pytest.raises(InputError, match="does not exist"):
        TraversabilityAnalyser.load(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a map"):
        TraversabilityAnalyser.load(tmp_path / "junk.npz")
    cloud = TraversabilityAnalyser.load(saved).cloud
    save_analysed(tmp_path / "cloud.npz", cloud)
    with pytest.raises(InputError, match="analysed cloud"):
        TraversabilityAnalyser.load(tmp_path / "cloud.npz")
    np.savez(tmp_path / "grid.npz", cost=np.ones((2, 2)), resolution=0.1, traversability=np.ones((2, 2)))
    with pytest.raises(InputError, match=r"a cost grid \(trav costmap's output\), not a map"):
        TraversabilityAnalyser.load(tmp_path / "grid.npz")
    with pytest.raises(InputError, match=r"\.npz"):
        TraversabilityAnalyser.load(saved).save(tmp_path / "map.ply")
    with zipfile.ZipFile(saved) as zf:  # no pickled member anywhere
        assert all(not zf.read(n)[:10].startswith(b"\x80") for n in zf.namelist())
    assert load_map(saved).frame_id == "world"


def test_a_kill_during_the_save_leaves_the_old_map_whole(tmp_path, saved):
    """The saving process is killed (SIGKILL) while it writes the new map: the old one loads as it was."""
    before = TraversabilityAnalyser.load(saved)
    script = textwrap.dedent(
        f"""
        import sys, time
        import numpy as np
        import perception._mapfile as mapfile
        from perception import TraversabilityAnalyser

        ana = TraversabilityAnalyser.load({str(saved)!r})
        ana.update(np.c_[np.random.default_rng(1).random((5000, 2)) * 3, np.zeros(5000)])
        savez = mapfile.np.savez

        def stalled(fh, **arrays):
            fh.write(b"PK half a map")
            fh.flush()
            print("writing", flush=True)
            time.sleep(60)
            savez(fh, **arrays)

        mapfile.np.savez = stalled
        ana.save({str(saved)!r})
        """
    )
    with subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) as child:
        try:
            assert child.stdout.readline().strip() == "writing"
            temporaries = [p for p in saved.parent.iterdir() if p.name.startswith(".map.")]
            assert temporaries and temporaries[0].stat().st_size > 0  # the new map was being written
            os.kill(child.pid, signal.SIGKILL)
        finally:
            child.kill()
            child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    _same_state(before, TraversabilityAnalyser.load(saved))
