"""The analyser's API: inputs, class votes, statistics, parameters, and a real monoforce scan."""

from __future__ import annotations

import json

import numpy as np
import pytest
from analysis_synth import column_mask, surface

from perception import (
    CLASS_NAMES,
    FIELDS,
    AnalysisParams,
    ConfigError,
    InputError,
    TraversabilityAnalyser,
    load_vehicle,
)
from perception._assess import assess
from perception.io import read_cloud

GRASS, TREE = CLASS_NAMES.index("grass"), CLASS_NAMES.index("tree")


def _floor():
    return surface(0, 3, 0, 3, 0.0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int32])
def test_points_of_any_numeric_dtype(dtype):
    pts = (_floor() * (100 if dtype == np.int32 else 1)).astype(dtype)
    ana = TraversabilityAnalyser("rover", AnalysisParams(voxel_m=10.0 if dtype == np.int32 else 0.1))
    res = ana.update(pts)
    assert res.stats.voxels == len(ana) > 0


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((5, 2)), r"\(N, 3\)"),
        (np.zeros(6), r"\(N, 3\)"),
        (np.zeros((2, 3, 1)), r"\(N, 3\)"),
        (np.array([["a", "b", "c"]]), "numeric"),
        (np.array([[1e9, 0.0, 0.0]]), "beyond the voxel grid"),
        (np.array([[1e308, 1e308, 0.0]]), "beyond the voxel grid"),  # finite, but its row sum is not
    ],
)
def test_bad_points(bad, match):
    with pytest.raises(InputError, match=match):
        TraversabilityAnalyser("tall").update(bad)


def test_a_failed_update_changes_nothing():
    ana = TraversabilityAnalyser("tall")
    ana.update(_floor())
    before = ana.cloud
    with pytest.raises(InputError):
        ana.update(np.array([[0.0, 0.0, 0.0], [5e5, 0.0, 0.0]]))
    assert len(ana) == len(before) and np.array_equal(ana.cloud.updated, before.updated)
    assert ana.update(np.zeros(0)).stats.scan_index == 1 and ana.update([]).stats.points_in == 0


def test_bad_class_ids():
    ana = TraversabilityAnalyser("tall")
    pts = _floor()
    with pytest.raises(InputError, match="shape"):
        ana.update(pts, class_ids=np.zeros(3, int))
    with pytest.raises(InputError, match="integers"):
        ana.update(pts, class_ids=np.zeros(len(pts)))
    with pytest.raises(InputError, match=r"\[-1, 24\]"):
        ana.update(pts, class_ids=np.full(len(pts), 25))
    ana.update(pts)
    with pytest.raises(InputError, match="database size"):
        ana.add_class_votes(np.array([len(ana)]), np.array([GRASS]))
    with pytest.raises(InputError, match="weights"):
        ana.add_class_votes(np.array([0]), np.array([GRASS]), np.array([-1.0]))


def test_class_ids_with_the_scan_set_g():
    tall = load_vehicle("tall")
    pts = _floor()
    ids = np.where(pts[:, 0] < 1.5, GRASS, -1)
    ana = TraversabilityAnalyser(tall)
    ana.update(pts, class_ids=ids)
    c = ana.cloud
    left, right = c.xyz[:, 0] < 1.5, c.xyz[:, 0] >= 1.5
    assert np.all(c.class_id[left] == GRASS) and np.all(c.class_id[right] == -1)
    np.testing.assert_allclose(c.traversability[left], 1 - tall.ground["grass"], rtol=1e-6)
    np.testing.assert_allclose(c.traversability[right], 1 - tall.ground["unknown"], rtol=1e-6)


def test_camera_votes_relabel_reassess_and_reset_on_change():
    tall = load_vehicle("tall")
    pts = _floor()
    ana = TraversabilityAnalyser(tall, AnalysisParams(change_threshold_m=0.05))
    ana.update(pts)
    ana.update(pts)  # analyses nothing: every updated flag is False
    idx = np.arange(0, len(ana), 2)
    changed = ana.add_class_votes(idx, np.full(len(idx), GRASS))
    np.testing.assert_array_equal(changed, idx)
    c = ana.cloud
    assert np.all(c.class_id[idx] == GRASS) and np.all(c.updated[idx]) and not c.updated[1::2].any()
    np.testing.assert_allclose(c.traversability[idx], 1 - tall.ground["grass"], rtol=1e-6)
    # more, heavier votes for tree on the first point: it changes, grass points without new votes do not
    changed = ana.add_class_votes(
        np.array([0, 0, 2]), np.array([TREE, TREE, GRASS]), np.array([0.7, 0.7, 1.0])
    )
    np.testing.assert_array_equal(changed, [0])
    assert ana.cloud.class_id[0] == TREE and ana.cloud.traversability[0] == 0.0
    assert len(ana.add_class_votes(np.array([4]), np.array([-1]))) == 0  # unknown votes are ignored
    # the terrain under point 0 changes: its votes are reset, its class is unknown again
    moved = pts.copy()
    near0 = np.all(np.floor(moved / 0.1) == np.floor(ana.cloud.xyz[0] / 0.1), axis=1)
    moved[near0, 2] += 0.08
    res = ana.update(moved)
    np.testing.assert_array_equal(res.changed, [0])
    assert ana.cloud.class_id[0] == -1 and ana.cloud.class_id[2] == GRASS


def test_stats_and_result_agree_with_the_cloud(tmp_path):
    ana = TraversabilityAnalyser("tall")
    res = ana.update(np.concatenate([_floor(), [[np.nan, 0, 0]]]))
    d = res.stats.to_dict()
    json.dumps(d)  # JSON-ready
    assert d["points_dropped"] == 1 and d["new"] == d["voxels"] == d["analysed"] == d["database"] == 900
    assert set(d["timings_ms"]) >= {"voxelise", "fuse", "layers", "edges", "slope", "assess"}
    assert d["total_ms"] >= sum(d["timings_ms"].values()) * 0.99
    np.testing.assert_array_equal(res.analysed, np.flatnonzero(ana.cloud.updated))
    np.testing.assert_allclose(res.bbox_xy_m, [0, 0, 3, 3])
    assert len(ana) == 900 and "tall" in repr(ana)


def test_cloud_is_a_snapshot():
    ana = TraversabilityAnalyser("tall")
    ana.update(_floor())
    c = ana.cloud
    c.traversability[:] = -5
    flat = np.float32(1 - ana.vehicle.ground_factor(-1))  # flat, unlabelled ground
    assert np.all(ana.cloud.traversability == flat)
    assert set(c.arrays()) == set(FIELDS) and c.vehicle == "tall" and c.voxel_m == 0.1


@pytest.mark.parametrize(
    "kw, key",
    [
        ({"voxel_m": 0.0}, "voxel_m"),
        ({"voxel_m": float("nan")}, "voxel_m"),
        ({"change_threshold_m": -1.0}, "change_threshold_m"),
        ({"slope_radius_m": 0.0}, "slope_radius_m"),
        ({"min_neighbours": 2}, "min_neighbours"),
        ({"edge_low_m": 0.1, "edge_high_m": 0.05}, "edge_low_m"),
        ({"hole_fill_m": -0.1}, "hole_fill_m"),
        ({"gap_min_m": "1"}, "gap_min_m"),
        ({"support_min_points": -1}, "support_min_points"),
        ({"support_min_points": 2.5}, "support_min_points"),
        ({"support_radius_m": 0.0}, "support_radius_m"),
        ({"support_radius_m": 1.0}, "support_radius_m"),  # above support_radius_max_m
        ({"support_radius_max_m": 3.3}, "support_radius_max_m"),  # > 32 voxels
        ({"support_radius_per_m": -0.01}, "support_radius_per_m"),
        ({"support_near_m": float("inf")}, "support_near_m"),
        ({"slope_radius_growth": 0.5}, "slope_radius_growth"),
        ({"slope_radius_growth": 20.0}, "slope_radius_growth"),  # 5 m > 32 voxels
        ({"plane_ratio_max": 0.0}, "plane_ratio_max"),
        ({"plane_aspect_min": 1.5}, "plane_aspect_min"),
        ({"overhead_radius_m": -0.1}, "overhead_radius_m"),
        ({"overhead_radius_m": 3.3}, "overhead_radius_m"),  # > 32 voxels
    ],
)
def test_params_validate_names_the_field(kw, key):
    with pytest.raises(ConfigError, match=key):
        TraversabilityAnalyser("tall", AnalysisParams(**kw))


# every length and count of AnalysisParams and its largest value at voxel_m 0.1 (with the defaults
# around it), and how the message states the range
_UPPER = [
    ("change_threshold_m", 0.2, r"\(0, 2 voxels\] \(\(0, 0\.2\] m; from the voxel's diagonal"),
    ("noise_tolerance_m", 0.05, r"\[0, voxel_m / 2\] \(\[0, 0\.05\] m\)"),
    ("slope_radius_m", 3.2, r"\(0, 32 voxels\] \(\(0, 3\.2\] m\)"),
    ("slope_radius_far_m", 3.2, r"\[0, 32 voxels\] \(\[0, 3\.2\] m\)"),
    ("min_neighbours", 11045, r"an integer in \[3, 11045\] \(at most the voxels the widest slope disc"),
    ("min_spread_m", 0.25, r"\[0, slope_radius_m\] \(\[0, 0\.25\] m"),
    ("overhead_radius_m", 3.2, r"\[0, 32 voxels\] \(\[0, 3\.2\] m\)"),
    ("gap_min_m", 20.0, r"\(0, 20\] m \(the tallest vehicle's height_max\)"),
    ("step_sample_m", 3.2, r"\(0, 32 voxels\] \(\(0, 3\.2\] m\)"),
    ("edge_high_m", 3.0, r"\(0, 30 voxels\] \(\(0, 3\] m\)"),
    ("edge_min_step_m", 3.0, r"\[0, 30 voxels\] \(\[0, 3\] m\)"),
    ("hole_fill_m", 3.2, r"\[0, 32 voxels\] \(\[0, 3\.2\] m\)"),
    ("rise_radius_m", 3.2, r"\[0, 32 voxels\] \(\[0, 3\.2\] m\)"),
    ("support_min_points", 1000, r"an integer in \[0, 1000\] \(0: no robustness stage\)"),
    ("support_radius_per_m", 1.0, r"\[0, 1\] m per m"),
    ("support_radius_max_m", 3.2, r"\(0, 32 voxels\] \(\(0, 3\.2\] m\)"),
    ("support_near_m", 102.4, r"\[0, 1024 voxels\] \(\[0, 102\.4\] m\)"),
    ("support_density_max_m", 3.2, r"\[0, 32 voxels\] \(\[0, 3\.2\] m\)"),
    ("support_density_cell_m", 3.2, r"\(0, 32 voxels\] \(\(0, 3\.2\] m\)"),
    ("drop_range_m", 102.4, r"\[0, 1024 voxels\] \(\[0, 102\.4\] m\)"),
    ("drop_min_m", 3.0, r"\[0, 30 voxels\] \(\[0, 3\] m\)"),
    ("drop_permeable_m", 3.0, r"\[0, 30 voxels\] \(\[0, 3\] m\)"),
    ("drop_window_m", 10.0, r"\(0, 100 voxels\] \(\(0, 10\] m\)"),
    ("drop_reach_m", 10.0, r"\(0, 100 voxels\] \(\(0, 10\] m\)"),
    ("ray_reach_m", 10.0, r"\[0, 100 voxels\] \(\[0, 10\] m\)"),
    ("ray_range_m", 102.4, r"\[0, 1024 voxels\] \(\[0, 102\.4\] m\)"),
    ("ray_margin_m", 3.0, r"\[0, 30 voxels\] \(\[0, 3\] m\)"),
    ("clear_misses", 127, r"an integer in \[0, 127\] \(0: never clear"),
    ("ground_fill_m", 1.0, r"\[0, 10 voxels\] \(\[0, 1\] m\)"),
    ("ground_low_m", 1.0, r"\[0, 10 voxels\] \(\[0, 1\] m\)"),
    ("ground_bound_m", 2.0, r"\[0, 20 voxels\] \(\[0, 2\] m\)"),
    ("peak_width_m", 3.2, r"\[0, 32 voxels\] \(\[0, 3\.2\] m\)"),
    ("peak_height_max_m", 20.0, r"\[0, 20\] m \(the largest vegetation_max_m"),
    ("body_margin_m", 1.0, r"\[0, 10 voxels\] \(\[0, 1\] m\)"),
    ("blind_fill_m", 3.2, r"\[0, 32 voxels\] \(\[0, 3\.2\] m\)"),
]
_UNBOUNDED = {"voxel_m", "slope_radius_growth", "plane_aspect_min", "plane_ratio_max", "edge_low_m"}
_UNBOUNDED |= {"support_radius_m", "drop_slope_deg"}  # bounded by another field, or an angle


def test_every_length_and_count_has_an_upper_bound():
    from dataclasses import fields

    names = {f.name for f in fields(AnalysisParams)}
    assert {name for name, _, _ in _UPPER} | _UNBOUNDED == names


@pytest.mark.parametrize(("name", "most", "range_text"), _UPPER, ids=[u[0] for u in _UPPER])
def test_params_upper_bounds_name_the_key_and_the_range(name, most, range_text):
    from dataclasses import replace

    # a first slope disc of 32 voxels leaves no room for a grown one
    base = AnalysisParams(slope_radius_growth=1.0) if name == "slope_radius_m" else AnalysisParams()
    assert replace(base, **{name: most}).validate()  # the bound itself is valid
    for bad in (most + 1 if isinstance(most, int) else most * 1.01, 10**20, 1e300):
        if name in ("min_neighbours", "support_min_points", "clear_misses") and isinstance(bad, float):
            continue
        with pytest.raises(ConfigError, match=rf"^analysis parameter '{name}' must be .*{range_text}"):
            replace(base, **{name: bad}).validate()


def test_params_lower_bounds_state_the_range_too():
    with pytest.raises(ConfigError, match=r"'ray_reach_m' must be in \[0, 100 voxels\] .*got -1"):
        AnalysisParams(ray_reach_m=-1.0).validate()
    with pytest.raises(ConfigError, match=r"'step_sample_m' must be in \(0, 32 voxels\] .*got 0"):
        AnalysisParams(step_sample_m=0.0).validate()
    with pytest.raises(ConfigError, match=r"'clear_misses' must be an integer in \[0, 127\]"):
        AnalysisParams(clear_misses=-1).validate()
    # the voxel-relative bounds scale with the voxel: the defaults stay valid from 0.1 m to 10 m
    for voxel in (0.1, 0.2, 1.0, 10.0):
        AnalysisParams(voxel_m=voxel).validate()
    assert AnalysisParams(voxel_m=0.2, hole_fill_m=6.4).validate()
    with pytest.raises(
        ConfigError, match=r"'min_neighbours' must be an integer in \[3, 125\] .* 5\^2 columns x 5 layers"
    ):
        AnalysisParams(slope_radius_growth=1.0, slope_radius_far_m=0.0, min_neighbours=126).validate()


def test_slope_radii_and_their_reach():
    # the grown disc (1 m) is summed over 4 x 4 column blocks within 2.5 blocks: it reads 2 * 4 + 3
    # columns along an axis; the far disc (2 m) over 8 x 8 blocks: 2 * 8 + 7; the first disc reads 2
    p = AnalysisParams()
    assert p.slope_radii_px == (2.5, 10.0, 20.0) and p.slope_level_reach_px == (2, 11, 23)
    assert p.slope_reach_px == 23
    assert AnalysisParams(slope_radius_far_m=0.0).slope_radii_px == (2.5, 10.0)
    assert AnalysisParams(slope_radius_growth=2.0).slope_radii_px == (2.5, 5.0, 20.0)
    one = AnalysisParams(slope_radius_growth=1.0, slope_radius_far_m=0.0)
    assert one.slope_radii_px == (2.5,) and one.slope_reach_px == 2


def test_unknown_slope_is_no_traversable_evidence():
    rover = load_vehicle("rover")  # h_max 0.12 m
    nan = np.nan
    slope = np.array([nan, nan, nan, nan, 10.0])
    step = np.array([0.0, 0.2, 0.0, 0.0, 0.0])
    rough = np.array([nan, nan, 0.03, 0.08, 0.08])
    t = assess(slope, step, 0.0, rover, roughness_m=rough)
    # unknown; lethal step; smooth but no plane: unknown; rough, no plane: lethal; a plane: roughness unused
    assert np.isnan(t[0]) and t[1] == 0 and np.isnan(t[2]) and t[3] == 0 and 0 < t[4] < 1
    np.testing.assert_array_equal(assess(slope, step, 0.0, rover)[[0, 2, 3]], [nan, nan, nan])
    with pytest.raises(InputError, match="roughness_m"):
        assess(slope, step, 0.0, rover, roughness_m=rough[:2])


def test_voxel_size_changes_the_grid():
    ana = TraversabilityAnalyser("tall", AnalysisParams(voxel_m=0.2, slope_radius_m=0.5))
    ana.update(_floor())
    assert len(ana) == 225 and np.all(
        ana.cloud.traversability[column_mask(ana.cloud, 0.5, 2.5, 0.5, 2.5)]
        == np.float32(1 - ana.vehicle.ground_factor(-1))
    )


def test_real_monoforce_scan_is_plausible(shared_data):
    """A grass field with dirt mounds (husky): a person would expect most of the ground drivable."""
    path = next((shared_data / "monoforce" / "husky" / "clouds").glob("*.npz"))
    pts = read_cloud(path)
    ana = TraversabilityAnalyser("tall")
    res = ana.update(pts)
    assert res.stats.points_dropped == np.count_nonzero(~np.isfinite(pts).all(axis=1)) > 0
    c = ana.cloud
    x, y, z = c.xyz.T
    # near-ground points: within 0.15 m of the lowest point of their 0.5 m cell, within 8 m
    cell = np.floor(c.xyz[:, :2] / 0.5).astype(np.int64)
    _, inv = np.unique(cell[:, 0] * 1_000_003 + cell[:, 1], return_inverse=True)
    zmin = np.full(inv.max() + 1, np.inf)
    np.minimum.at(zmin, inv, z)
    near_ground = c.surface & (z - zmin[inv] < 0.15) & (np.hypot(x, y) < 8.0)
    t = c.traversability[near_ground]
    assessed = ~np.isnan(t)
    assert near_ground.sum() > 3000 and assessed.mean() > 0.7
    assert np.mean(t[assessed] > 0) > 0.75
    t_all = c.traversability[c.surface]
    lethal = np.mean(t_all[~np.isnan(t_all)] == 0)
    assert 0.05 < lethal < 0.6
    assert np.all((t_all[~np.isnan(t_all)] >= 0) & (t_all[~np.isnan(t_all)] <= 1))


@pytest.mark.parametrize("source", ["steps at the edge", "tradr_2022"])
def test_points_beyond_the_reach_of_a_scan_do_not_change_its_analysis(source, request):
    """A scan's analysis does not depend on what lies farther away than any stencil reaches
    (``AnalysisParams.zone_px``): with four far patches around it, the analysis window holds a wide
    empty rim round the scan; alone, the window is cut to the scan's rows and a small margin. Steps
    and edges at the scan's border are where a margin too small would show (with none, T differs by
    up to 0.09 on tradr_2022)."""
    if source == "tradr_2022":
        data = request.getfixturevalue("shared_data")
        scan = read_cloud(next((data / "monoforce" / "tradr_2022" / "clouds").glob("*.npz")))
        scan = scan[np.isfinite(scan).all(axis=1) & scan.any(axis=1)]  # no return: NaN or all zeros
    else:  # a plane whose two raised blocks run into its border
        scan = surface(0, 3, 0, 3, lambda x, y: 0.2 * ((x > 2.6) | (y > 2.7)) + 0.1 * (x < 0.3))
    lo, hi = scan.min(axis=0), scan.max(axis=0)
    far = 2.0 * AnalysisParams().zone_px * AnalysisParams().voxel_m + 1.0
    patches = [
        surface(x, x + 0.5, y, y + 0.5, lo[2])
        for x in (lo[0] - far, hi[0] + far)
        for y in (lo[1] - far, hi[1] + far)
    ]
    alone = TraversabilityAnalyser("tall")
    alone.update(scan, origin=np.zeros(3) if source == "tradr_2022" else None)
    framed = TraversabilityAnalyser("tall")
    framed.update(np.concatenate([scan, *patches]), origin=np.zeros(3) if source == "tradr_2022" else None)
    a, b = alone.cloud, framed.cloud
    order_a = np.lexsort(a.xyz.T)
    in_scan = (b.xyz >= lo - 0.2).all(axis=1) & (b.xyz <= hi + 0.2).all(axis=1)
    order_b = np.flatnonzero(in_scan)[np.lexsort(b.xyz[in_scan].T)]
    assert len(order_a) == len(order_b) > 0
    for name in FIELDS:
        # the slope's moments are taken about a point of the candidates, which the far patches move:
        # float fields agree to their rounding, every decision exactly
        x, y = getattr(a, name)[order_a], getattr(b, name)[order_b]
        if np.issubdtype(x.dtype, np.floating):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-6, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)
