"""Issue 12's targets on the real scans of ``../shared/data`` (slow): measured by
``bench/real_terrain.py`` (the instrument the docs quote), asserted here with a stated margin.

SemanticKITTI, 0.2 m cells within 25 m, rover and tall: ground-only cells lethal by T or height gap
<= 2 %, unknown <= 5 %; obstacle cells lethal after inflation >= 97 % (each frame alone; the fused
frames are held to 3 %). monoforce in base_footprint for the rover: tradr_2022 and husky plan to the
goal 6 m ahead; the free areas stay well above what they were (0 before the footprint rule).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not (DATA / "semantickitti").is_dir() or not (DATA / "monoforce").is_dir(),
        reason="needs ../shared/data (semantickitti, monoforce)",
    ),
]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("real_terrain_bench", ROOT / "bench" / "real_terrain.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def kitti(bench):
    return {(c.name, v): bench.run_kitti(c, v) for c in bench.kitti_cases() for v in ("rover", "tall")}


@pytest.fixture(scope="module")
def mono(bench, tmp_path_factory):
    out = tmp_path_factory.mktemp("real_terrain")
    return {r: bench.run_monoforce(r, "rover", out) for r in bench.ROBOTS}


def test_semantickitti_ground_is_not_lethal_and_obstacles_are(kitti):
    for (case, vehicle), r in kitti.items():
        lethal_max = 0.03 if case == "seq00_fused" else 0.02
        what = f"{case}/{vehicle}"
        assert r["ground_lethal"] <= lethal_max, f"{what}: {r['ground_lethal']:.1%} of the ground lethal"
        assert r["ground_unknown"] <= 0.05, f"{what}: {r['ground_unknown']:.1%} of the ground unknown"
        assert r["obstacle_lethal"] >= 0.97, (
            f"{what}: only {r['obstacle_lethal']:.1%} of the obstacles lethal"
        )


def test_registration_aligns_the_fused_frames_and_takes_their_ground_to_the_target(bench, kitti):
    """seq00 fused as given: the frames' ground 1-3 cm apart, rover 2.3 % lethal (above the 2 % of
    single frames); each pose refined against the database first (``register_scan``): the ground
    within a millimetre or two, and every target of the single frames met (checked above)."""
    for vehicle in ("rover", "tall"):
        regs = kitti["seq00_registered", vehicle]["registration"]
        assert len(regs) == 2 and all(r["accepted"] for r in regs)
        assert (
            kitti["seq00_registered", vehicle]["ground_lethal"]
            < kitti["seq00_fused", vehicle]["ground_lethal"]
        )
    (case,) = [c for c in bench.kitti_cases() if c.name == "seq00_registered"]
    poses = kitti["seq00_registered", "rover"]["_poses"]
    aligned = bench.KittiCase(
        case.name, tuple((f[0], f[1], p) for f, p in zip(case.frames, poses, strict=True))
    )
    assert all(abs(dz) < 0.005 and share < 0.05 for *_, dz, share in bench.ground_offsets(aligned))
    as_given = next(c for c in bench.kitti_cases() if c.name == "seq00_fused")
    assert max(dz for *_, dz, _ in bench.ground_offsets(as_given)) > 0.02


def test_the_grass_slope_and_the_field_plan_to_a_goal_6_m_ahead(mono):
    for robot in ("tradr_2022", "husky"):
        r = mono[robot]
        assert r["goal"] is not None and r["plan_ok"], (robot, r["goal"], r["plan_message"])
    assert mono["husky"]["free_area_m2"] >= 120  # 180 m^2 measured; the field stays traversable
    assert mono["husky"]["ground_0_3_traversable"] >= 0.85
    assert mono["tradr_2022"]["free_area_m2"] >= 35  # 53 m^2 measured


def test_the_mulch_before_tradr_is_free_up_to_the_bushes(mono):
    """tradr's camera shows mulch ahead up to bushes about 2.5-3 m away and a bush close on the right:
    the free area ahead reaches those bushes (4.4 m^2 was the largest free patch anywhere before)."""
    r = mono["tradr"]
    assert r["free_area_m2"] >= 18  # 26 m^2 measured
    assert r["free_ahead_reach_m"] >= 2.3 and r["free_ahead_m2"] >= 1.8  # 2.7 m, 2.5 m^2 measured


def test_every_start_is_on_known_traversable_ground(mono):
    for robot, r in mono.items():
        assert r["free_area_m2"] > 3.0, robot  # before the footprint rule: 0 (the start unknown)


@pytest.mark.xfail(
    strict=True,
    reason="geometry only: marv's trail runs between plants whose leaves stand 0.5-1 m tall at 2-3 m ahead "
    "(vegetation above the rover's vegetation_max_m 0.5, and dense leaves no ray passes below are solid "
    "steps); the free area ends 2.8 m out (docs/real-data.md). Its camera has no intrinsics in the data. "
    "And the scan sees no ground where the goal would be: one voxel lower than 0.25 m within 1 m of "
    "straight ahead between 4.5 and 8 m (test_marv_sees_no_ground_6_m_ahead).",
)
def test_marv_plans_along_the_forest_trail(mono):
    r = mono["marv"]
    assert r["goal"] is not None and r["plan_ok"], r["plan_message"]


def test_marv_sees_no_ground_6_m_ahead(mono):
    """Why marv's 6 m goal cannot exist in its scan (docs/real-data.md): the trail bends behind plants
    at 4.0-4.4 m, and straight ahead the scan holds almost no ground beyond them (measured: 113 low
    voxels at 3-4.5 m, 1 at 4.5-6 m, 0 at 6-8 m); husky's field, by contrast, is seen to 8 m."""
    marv, husky = mono["marv"], mono["husky"]
    assert marv["low_3_4.5"] > 50
    assert marv["low_4.5_6"] + marv["low_6_8"] <= 5
    assert husky["low_4.5_6"] > 50 and husky["low_6_8"] > 10
