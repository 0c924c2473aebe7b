"""Interleaved A/B of the analysis against another revision, in one process.

This machine's speed drifts by up to 1.4x within minutes, so two runs of a benchmark minutes apart
cannot tell a 10 % change from the drift. Here the ``perception`` package of revision ``--against``
(``git archive REV perception``, unpacked into a temporary folder and imported under another name)
and the working tree's run side by side in one process, fed the same input in turn, so drift falls
on both alike. The ratio printed is this tree's time over the other's: below 1 is faster.

Cases (any combination; default ``--scans marv,tradr,tradr_2022``):

- ``--scans NAMES``: one full analysis of each monoforce scan (lidar frame, sensor origin, vehicle
  ``--vehicle``) into an empty database, ``--repeats`` times each, alternating; medians per stage.
- ``--drive SCENARIO``: both analysers are fed the scans of the scenario's first pass, one every
  ``--step`` m (at most ``--limit``; true classes, sensor origin and base pose, as ``trav run`` fuses
  them), in turn; per ``--blocks`` block the medians, then the ratio of the summed update times.

Each case also says whether both analysers' clouds came out bit for bit the same (a check that the
change is exact, not a substitute for ``bench/perception_equal.py``'s 495 arrays).

Usage: ``python bench/perception_ab.py --against REV [--scans marv,tradr,tradr_2022] [--drive
forest_trail --step 0.2 --limit 50 --blocks 5] [--repeats 15] [--vehicle tall]``
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import tarfile
import tempfile
from itertools import islice, pairwise
from pathlib import Path
from types import ModuleType

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

import perception  # noqa: E402
from perception import TravStackError, retain_freed_memory  # noqa: E402
from perception.io import read_cloud  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("TRAV_SHARED_DATA", ROOT.parent / "shared" / "data")) / "monoforce"
_SHOWN = ("total", "fuse", "support", "rays", "classes", "layers", "ground", "slope", "assess")


def import_revision(rev: str, into: Path) -> tuple[ModuleType, str]:
    """The ``perception`` package of git revision ``rev``, imported as ``perception_<sha>``.

    Raises
    ------
    SystemExit
        Naming the revision when git does not know it.
    """
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    if not sha:
        raise SystemExit(f"perception_ab.py: git knows no revision {rev!r} in {ROOT}")
    archive = into / "perception.tar"
    with archive.open("wb") as f:
        subprocess.run(["git", "-C", str(ROOT), "archive", sha, "perception"], stdout=f, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    name = f"perception_{sha[:10]}"
    (into / "perception").rename(into / name)  # the package imports itself relatively only
    sys.path.insert(0, str(into))
    return importlib.import_module(name), sha[:10]


def _same_clouds(a: object, b: object) -> bool:
    """Whether two analysers' clouds hold the same arrays, bit for bit (NaN where NaN)."""
    ca, cb = a.cloud.arrays(), b.cloud.arrays()  # type: ignore[attr-defined]
    return set(ca) == set(cb) and all(
        ca[k].dtype == cb[k].dtype and np.array_equal(ca[k], cb[k], equal_nan=ca[k].dtype.kind == "f")
        for k in ca
    )


def _medians(rows: list[dict[str, float]]) -> dict[str, float]:
    return {k: float(np.median([r.get(k, 0.0) for r in rows])) for k in _SHOWN}


def _ratio_line(label: str, old: dict[str, float], new: dict[str, float]) -> str:
    parts = " ".join(f"{k} {old[k]:.1f}->{new[k]:.1f}" for k in _SHOWN[1:] if max(old[k], new[k]) >= 0.5)
    return f"  {label}: total {old['total']:.1f} -> {new['total']:.1f} ms = {new['total'] / old['total']:.3f}  [{parts}]"


def bench_scans(names: list[str], pair: dict[str, ModuleType], repeats: int, vehicle: str) -> None:
    """Full analyses of monoforce scans, alternating between the two packages."""
    for name in names:
        found = sorted((DATA / name / "clouds").glob("*.npz"))
        if not found:
            raise SystemExit(f"perception_ab.py: no monoforce scan {name!r} under {DATA}")
        pts = read_cloud(found[0])
        rows: dict[str, list[dict[str, float]]] = {k: [] for k in pair}
        last = {}
        for mod in pair.values():  # warm-up: imports, first-call costs
            mod.TraversabilityAnalyser(vehicle).update(pts, origin=np.zeros(3))
        for _ in range(repeats):
            for k, mod in pair.items():
                last[k] = mod.TraversabilityAnalyser(vehicle)
                st = last[k].update(pts, origin=np.zeros(3)).stats
                rows[k].append({"total": st.total_ms, **st.timings_ms})
        same = _same_clouds(last["against"], last["tree"])
        print(
            _ratio_line(
                f"{name} ({len(pts):,} points, same cloud: {same})",
                _medians(rows["against"]),
                _medians(rows["tree"]),
            )
        )


def bench_drive(
    scenario: str, step: float, limit: int, blocks: int, pair: dict[str, ModuleType], vehicle: str
) -> None:
    """A scenario drive fed to both packages in turn."""
    from scenarios import iter_frames, load_scenario

    frames = list(
        islice(iter_frames(load_scenario(scenario).first_pass(spacing_m=step), images=False), limit)
    )
    if len(frames) < blocks:
        raise SystemExit(
            f"perception_ab.py: {scenario} gives {len(frames)} scans, fewer than --blocks {blocks}"
        )
    anas = {k: mod.TraversabilityAnalyser(vehicle) for k, mod in pair.items()}
    rows: dict[str, list[dict[str, float]]] = {k: [] for k in pair}
    for fr in frames:
        for k, ana in anas.items():
            st = ana.update(
                fr.points, class_ids=fr.class_ids, origin=fr.origin, base_pose=fr.T_world_from_base
            ).stats
            rows[k].append({"total": st.total_ms, **st.timings_ms})
    print(f"  {scenario}: {len(frames)} scans {step:g} m apart, map {len(anas['tree']):,} voxels at the end")
    edges = np.linspace(0, len(frames), blocks + 1).astype(int)
    for a, b in pairwise(edges):
        print(
            "  "
            + _ratio_line(f"scans {a}-{b - 1}", _medians(rows["against"][a:b]), _medians(rows["tree"][a:b]))
        )
    old = sum(r["total"] for r in rows["against"])
    new = sum(r["total"] for r in rows["tree"])
    same = _same_clouds(anas["against"], anas["tree"])
    print(
        f"  sum of update times {old / 1e3:.2f} -> {new / 1e3:.2f} s = {new / old:.3f} (same cloud: {same})"
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--against", required=True, help="git revision to compare with (e.g. HEAD, main~2, a sha)"
    )
    ap.add_argument(
        "--scans", default=None, help="monoforce scans, comma-separated (default marv,tradr,tradr_2022)"
    )
    ap.add_argument("--drive", default=None, help="a scenario whose first pass both analysers drive")
    ap.add_argument("--step", type=float, default=0.2, help="distance between the drive's scans, m (0.2)")
    ap.add_argument("--limit", type=int, default=50, help="at most this many drive scans (50)")
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--vehicle", default="tall")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.step <= 0 or args.limit < 1 or args.blocks < 1:
        ap.error("need --repeats >= 1, --step > 0, --limit >= 1 and --blocks >= 1")
    scans = args.scans if args.scans is not None else ("" if args.drive else "marv,tradr,tradr_2022")
    retain_freed_memory()
    with tempfile.TemporaryDirectory(prefix="perception_ab_") as tmp:
        old, sha = import_revision(args.against, Path(tmp))
        pair = {"against": old, "tree": perception}
        print(f"this tree ({ROOT}) against {args.against} ({sha}); load average {os.getloadavg()[0]:.2f}")
        try:
            if scans:
                bench_scans([s for s in scans.split(",") if s], pair, args.repeats, args.vehicle)
            if args.drive:
                bench_drive(args.drive, args.step, args.limit, args.blocks, pair, args.vehicle)
        except TravStackError as e:  # an unknown scenario or vehicle, a broken TOML: the message names it
            ap.error(str(e))
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
