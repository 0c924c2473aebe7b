"""End to end on the vegetation and clearing scenarios (slow): what leaves is cleared (``box_leaves``),
and vegetation slows the planned speed (``grass_slope``). Their other expectations (path, lethal
recall, false-lethal rate) run in the regression suite."""

from __future__ import annotations

import numpy as np
import pytest

from costmap import CostmapParams, build_costmap
from perception import AnalysisParams, TraversabilityAnalyser
from planner import speed_limits
from scenarios import RunParams, load_scenario, run_scenario, simulate_frames
from scenarios._safety import resample_path
from scenarios._score import predicted_lethal

pytestmark = pytest.mark.slow


def _grids_after_each_pass(name: str, vehicle: str, *, labels: bool = True):
    sc = load_scenario(name)
    veh = sc.vehicle(vehicle)
    analyser = TraversabilityAnalyser(veh, AnalysisParams(voxel_m=sc.eval.voxel_m))
    res = sc.truth.resolution_m
    origin = np.asarray(sc.world.origin_m, dtype=np.float64)
    shape = (round(sc.world.size_m[1] / res), round(sc.world.size_m[0] / res))
    frames = simulate_frames(sc, images=False)
    grids = []
    for p in range(len(sc.passes)):
        for fr in (f for f in frames if f.pass_index == p):
            analyser.update(
                fr.scan.points,
                class_ids=fr.scan.labels if labels else None,
                origin=fr.scan.origin,
                base_pose=fr.world_from_base,
                footprint_m=sc.passes[p].trajectory.footprint_m,
            )
        grids.append(
            build_costmap(
                analyser.cloud, veh, CostmapParams(resolution_m=res), origin_xy_m=origin, shape=shape
            )
        )
    return grids


def _square(grid, center, size, yaw_deg, grow=0.0):
    """(H, W) bool: cells whose centres lie in a square of side ``size + 2 grow`` (m) turned by yaw."""
    h, w = grid.shape
    r = grid.resolution_m
    yy, xx = np.mgrid[0:h, 0:w]
    x = grid.origin_xy_m[0] + (xx + 0.5) * r - center[0]
    y = grid.origin_xy_m[1] + (yy + 0.5) * r - center[1]
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    u, v = c * x + s * y, -s * x + c * y
    half = size / 2 + grow
    return (np.abs(u) <= half) & (np.abs(v) <= half)


_SIDES = (
    "perception: the box's side faces (about parallel to the scans' rays) keep whole stacks of voxels "
    "(z 0-1 m) in 4-5 cells after the six scans of the empty place: in the first pass rays passed "
    "below them, so they are transparent, and transparent points only take misses from rays through "
    "their own voxel at least ray_margin_m (0.05 m) below them, which never comes"
)
_VOTES = (
    f"{_SIDES}; with classes also the face's ground-level voxels (z 0-0.1 m): no ray passes below "
    "them and the ground returns of the second pass land in them without outvoting the box's class "
    "votes of the first (container/generic-object, g = 1, T = 0); 11 cells of the footprint lethal"
)
_PEAK = (
    "perception: without classes the box is not lethal for the tall vehicle while it stands: its top is "
    "unseen (sensor at 1 m), its faces are one-column ridges of the support image, and the tuft "
    "opening (peak_px) takes them for vegetation 0.9-0.95 m tall, below the tall vehicle's 1.0 m "
    "vegetation_max_m (T 0.5); the test's precondition fails"
)


@pytest.mark.parametrize(
    ("vehicle", "labels"),
    [
        pytest.param("rover", True, marks=pytest.mark.xfail(strict=True, reason=_VOTES), id="rover-truth"),
        pytest.param("tall", True, marks=pytest.mark.xfail(strict=True, reason=_VOTES), id="tall-truth"),
        pytest.param("rover", False, marks=pytest.mark.xfail(strict=True, reason=_SIDES), id="rover-none"),
        pytest.param("tall", False, marks=pytest.mark.xfail(strict=True, reason=_PEAK), id="tall-none"),
    ],
)
def test_a_box_that_leaves_is_cleared(vehicle, labels):
    """Issue 12, item 6: a 1 m box scanned from six poses, then gone and scanned from the same six:
    its cells are then as traversable as the ground around them (geometry alone, and with the
    simulator's classes)."""
    before, after = _grids_after_each_pass("box_leaves", vehicle, labels=labels)
    box = dict(center=(12.0, 6.0), size=1.0, yaw_deg=10.0)  # as in box_leaves.toml
    foot = _square(after, **box)
    rim = _square(before, **box, grow=0.15) & ~_square(before, **box, grow=-0.15)
    ring = _square(after, center=(10.8, 6.0), size=0.8, yaw_deg=0.0)  # the ground before the gap
    outline = predicted_lethal(before)[rim]
    assert outline.sum() >= 12, f"while the box stands its outline must be lethal ({outline.sum()} cells)"
    lethal_after = predicted_lethal(after)[foot]
    t_box, t_ring = after.layers["traversability"][foot], after.layers["traversability"][ring]
    assert np.isfinite(t_box).mean() > 0.9, "the empty place must be observed"
    assert not lethal_after.any(), f"{lethal_after.sum()} cells of the box's footprint are still lethal"
    assert np.nanmin(t_box) >= np.nanmin(t_ring) - 0.05
    assert abs(np.nanmedian(t_box) - np.nanmedian(t_ring)) <= 0.05


def _line(a, b, n=40):
    """(n, 3) poses on the straight line a -> b (m), heading along it."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    xy = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return np.c_[xy, np.full(n, np.arctan2(*(b - a)[::-1]))]


def test_vegetation_slows_the_rover():
    """On ``grass_slope`` the speed limit the rover's cost grid gives over the short grass is below the
    limit on the bare dirt track beside it, on the same slope (lower T: the vegetation factor and
    the grass class); its planned path never enters vegetation taller than it pushes through."""
    sc = load_scenario("grass_slope")
    rover = sc.vehicle("rover")
    r = run_scenario(sc, vehicle="rover", params=RunParams(labels="truth"))
    track = _line((2.5, 4.6), (8.5, 3.75))  # the track's centre line
    grass = _line((2.5, 6.6), (8.5, 5.75))  # parallel, 2 m north (the slope rises along x)
    assert np.all(r.truth.sample("vegetation_m", track[:, :2]) == 0)
    assert np.all(r.truth.sample("vegetation_m", grass[:, :2]) > 0.02)
    v_track = speed_limits(r.grid, track, rover).terrain_mps
    v_grass = speed_limits(r.grid, grass, rover).terrain_mps
    assert np.isfinite(v_track).all() and np.isfinite(v_grass).all(), "both lines must be observed"
    assert np.median(v_grass) < 0.92 * np.median(v_track)
    assert r.plan.ok
    samples, _ = resample_path(r.plan.poses, spacing_m=0.1)
    assert np.nanmax(r.truth.sample("vegetation_m", samples[:, :2])) < rover.vegetation_max_m
