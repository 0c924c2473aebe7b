"""Vegetation in the simulator: permeable volumes for the sensors, the ground beneath for the truth."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import CameraModel, ConfigError, class_id, load_vehicle
from scenarios import LIDAR_PRESETS, WorldSpec, build_world, compute_truth, render_view, simulate_scan
from scenarios.sim._objects import BoxObject, Bush, Tree, Wall
from scenarios.sim._rig import BODY_FROM_OPTICAL, camera_in_world
from scenarios.sim._scenario import scenario_from_text
from scenarios.sim._terrain import Ramp
from scenarios.sim._trajectory import mount_transform
from scenarios.sim._vegetation import Vegetation

GRASS, BUSH, DIRT = class_id("grass"), class_id("bush"), class_id("dirt")


def _down(w, n, seed=0, lo=(1.0, 1.0), hi=(9.0, 9.0)):
    """n vertical rays from 5 m over random points, with unit exponential depths."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(lo, hi, size=(n, 2))
    hits = w.cast(
        np.c_[xy, np.full(n, 5.0)], np.tile([0.0, 0.0, -1.0], (n, 1)), depth=rng.standard_exponential(n)
    )
    return xy, hits


def test_layer_returns_follow_beer_lambert_and_carry_the_class():
    h, lam = 0.2, 10.0
    w = build_world(
        WorldSpec(
            size_m=(10.0, 10.0), label="dirt", terrain=(Vegetation(h, density_per_m=lam, variation=0.0),)
        ),
        seed=0,
    )
    xy, hits = _down(w, 20000)
    z = 5.0 - hits.t
    ground = w.heightfield.height_at(xy)
    share = hits.in_vegetation.mean()
    assert share == pytest.approx(1 - np.exp(-lam * h), abs=0.01)
    veg = hits.in_vegetation
    assert np.all(hits.labels[veg] == GRASS) and np.all(hits.labels[~veg] == DIRT)
    assert np.all((z[veg] >= ground[veg] - 1e-4) & (z[veg] <= ground[veg] + h + 1e-4))
    np.testing.assert_allclose(z[~veg], ground[~veg], atol=2e-4)
    # depth into the layer is exponential, truncated at h: mean of the truncated law
    depth_in = ground[veg] + h - z[veg]
    expected = 1 / lam - h * np.exp(-lam * h) / (1 - np.exp(-lam * h))
    assert depth_in.mean() == pytest.approx(expected, rel=0.05)


def test_without_depth_or_vegetation_nothing_changes():
    bare = build_world(WorldSpec(size_m=(10.0, 10.0), objects=(BoxObject((5, 5), (1, 1, 1)),)), seed=3)
    rng = np.random.default_rng(1)
    o = np.c_[rng.uniform(1, 9, (500, 2)), np.full(500, 3.0)]
    d = rng.normal(size=(500, 3)) * [1, 1, 0.2] - [0, 0, 1]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a, b = bare.cast(o, d), bare.cast(o, d, depth=rng.standard_exponential(500))
    assert a.t.tobytes() == b.t.tobytes() and a.labels.tobytes() == b.labels.tobytes()
    assert not b.in_vegetation.any()
    green = build_world(WorldSpec(size_m=(10.0, 10.0), terrain=(Vegetation(0.1),)), seed=3)
    top = green.cast(o, d)  # no depth: every hull is opaque (the first surface)
    assert np.all(top.labels[np.isfinite(top.t)] == GRASS) and not top.in_vegetation.any()


def test_bush_is_permeable_and_a_trunk_in_it_is_not():
    w = build_world(
        WorldSpec(
            size_m=(10.0, 10.0),
            label="dirt",
            objects=(Bush((5.0, 5.0), 1.0, 1.2, density_per_m=2.0), Tree((5.0, 5.0), 5.0, 0.1, 0.0, 4.0)),
        ),
        seed=0,
    )
    n = 4000
    rng = np.random.default_rng(2)
    y = rng.uniform(4.7, 5.3, n)
    aim_trunk = np.abs(y - 5.0) < 0.095  # inside the 16-gon the trunk is made of
    o = np.c_[np.full(n, 1.0), y, np.full(n, 0.5)]
    hits = w.cast(o, np.tile([1.0, 0.0, 0.0], (n, 1)), depth=rng.standard_exponential(n))
    x = 1.0 + hits.t
    inside = hits.in_vegetation
    assert np.all(hits.labels[inside] == BUSH) and np.all(hits.parts[inside] == 1)
    assert 0.3 < inside[~aim_trunk].mean() < 0.99  # some rays cross the 2 m bush
    face = 5.0 - np.sqrt(0.1**2 - (y - 5.0) ** 2, where=aim_trunk, out=np.zeros(n))
    assert np.all(x[aim_trunk] <= face[aim_trunk] + 0.01)  # never beyond the trunk's (faceted) face
    assert np.any(hits.labels[aim_trunk] == class_id("tree"))
    # rays that cross the whole bush reach what is behind (here nothing: the world's edge is open)
    through = ~aim_trunk & ~inside & (hits.labels != class_id("tree"))
    assert np.all(~np.isfinite(hits.t[through]) | (x[through] > 5.0))


def test_scans_of_vegetated_worlds_are_deterministic():
    spec = WorldSpec(
        size_m=(12.0, 10.0),
        terrain=(Vegetation(0.1, cover=0.6), Vegetation(0.6, label="bush", center_m=(8, 5), radius_m=2)),
        objects=(Wall(((2, 1), (2, 9)), height_m=1.0, thickness_m=0.5, label="bush"),),
    )
    w = build_world(spec, seed=4)
    pose = np.eye(4)
    pose[:3, 3] = (6.0, 5.0, 0.8)
    s1 = simulate_scan(w, LIDAR_PRESETS["VLP-16"], pose, np.random.default_rng(1))
    s2 = simulate_scan(build_world(spec, seed=4), LIDAR_PRESETS["VLP-16"], pose, np.random.default_rng(1))
    assert s1.points.tobytes() == s2.points.tobytes() and s1.labels.tobytes() == s2.labels.tobytes()
    assert {GRASS, BUSH} <= set(np.unique(s1.labels).tolist())


def test_camera_mask_shows_the_vegetation():
    w = build_world(
        WorldSpec(
            size_m=(12.0, 12.0), label="dirt", terrain=(Vegetation(0.15, center_m=(9, 6), size_m=(6, 12)),)
        ),
        seed=0,
    )
    K = np.array([[120.0, 0, 79.5], [0, 120.0, 59.5], [0, 0, 1]])
    T = mount_transform((2.0, 6.0, 1.0), (0.0, 15.0, 0.0))
    T[:3, :3] = T[:3, :3] @ BODY_FROM_OPTICAL
    cam = camera_in_world(CameraModel(160, 120, K, np.zeros(5), name="c"), T)
    a, mask = render_view(w, cam, rng=np.random.default_rng(0))
    b, _ = render_view(w, cam, rng=np.random.default_rng(0))
    assert a.tobytes() == b.tobytes()
    # the pixel rays land on dirt before x = 6 and in the grass beyond (or on dirt through a gap)
    dirs = cam.pixel_rays()[1].reshape(-1, 3)
    t = (0.0 - cam.position[2]) / dirs[:, 2]
    x = cam.position[0] + t * dirs[:, 0]
    m = mask.ravel()
    near, far = (t > 0) & (x < 5.5), (t > 0) & (x > 6.5) & (x < 11.5)
    assert np.all(m[near] == DIRT)
    assert (m[far] == GRASS).mean() > 0.9


def test_truth_ground_beneath_and_vegetation_rule():
    spec = WorldSpec(
        size_m=(12.0, 8.0),
        label="dirt",
        terrain=(
            Ramp((6.0, 4.0), 12.0, 20.0, 8.0, plateau_m=10.0),
            Vegetation(0.3, variation=0.0, center_m=(3, 4), size_m=(4, 6)),
            Vegetation(0.8, label="bush", variation=0.0, center_m=(9, 4), size_m=(4, 6)),
        ),
    )
    w = build_world(spec, seed=0)
    rover, tall = load_vehicle("rover"), load_vehicle("tall")
    tr, tt = compute_truth(w, rover), compute_truth(w, tall)
    ij_grass, ij_bush, ij_bare = (40, 30), (40, 90), (40, 60)
    for t in (tr, tt):
        L = t.layers
        xy = np.array([[3.05, 4.05]])
        assert L["height"][ij_grass] == pytest.approx(w.heightfield.height_at(xy)[0], abs=0.01)
        assert L["vegetation_m"][ij_grass] == pytest.approx(0.3, abs=1e-6)
        assert L["vegetation_m"][ij_bare] == 0.0
        assert L["slope_deg"][ij_grass] == pytest.approx(8.0, abs=0.3)  # the ground's slope
        assert L["class_id"][ij_grass] == GRASS and L["class_id"][ij_bush] == BUSH
    # 0.8 m undergrowth: lethal for the rover (0.5 m), driven through by the tall vehicle (1.0 m)
    assert tr.layers["lethal"][ij_bush] and tr.layers["cause"][ij_bush] & 16
    assert not tt.layers["lethal"][ij_bush] and not tt.layers["lethal"][ij_grass]
    # vegetation slows: T below the bare ground's T, by the perception's factor and the class
    t_bare, t_grass = tt.layers["traversability"][ij_bare], tt.layers["traversability"][ij_grass]
    g = tall.ground
    slope_part = 1 - tall.w_theta * 8.0 / tall.theta_max_deg
    assert t_bare == pytest.approx((1 - g["dirt"]) * slope_part, abs=0.02)
    assert t_grass == pytest.approx((1 - g["grass"]) * slope_part * (1 - tall.w_vegetation * 0.3), abs=0.02)
    # lethal_dont_care within the margin: 0.55 m vegetation is lethal for the rover, but marginal
    w2 = build_world(WorldSpec(size_m=(6.0, 6.0), terrain=(Vegetation(0.55, variation=0.0),)), seed=0)
    t2 = compute_truth(w2, rover).layers
    assert t2["lethal"][30, 30] and t2["lethal_dont_care"][30, 30]


def test_bush_object_is_vegetation_in_the_truth():
    w = build_world(WorldSpec(size_m=(8.0, 8.0), objects=(Bush((4.0, 4.0), 1.5, 0.8),)), seed=0)
    r = compute_truth(w, "rover").layers
    t = compute_truth(w, "tall").layers
    c = (40, 40)
    assert r["height"][c] == pytest.approx(0.0, abs=1e-6)  # the support is the ground under the bush
    assert r["vegetation_m"][c] == pytest.approx(0.8, abs=0.05)
    assert r["lethal"][c] and not t["lethal"][c]
    assert not t["edge"].any()  # a bush is no step


@settings(max_examples=15, deadline=None)
@given(
    h=st.floats(0.02, 1.0),
    lam=st.floats(1.0, 80.0),
    variation=st.floats(0.0, 1.0),
    seed=st.integers(0, 1000),
)
def test_returns_lie_between_the_ground_and_the_layers_top(h, lam, variation, seed):
    w = build_world(
        WorldSpec(size_m=(6.0, 6.0), terrain=(Vegetation(h, variation=variation, density_per_m=lam),)),
        seed=seed,
    )
    xy, hits = _down(w, 500, seed=seed, lo=(0.5, 0.5), hi=(5.5, 5.5))
    z = 5.0 - hits.t
    ground = w.heightfield.height_at(xy)
    top, _, _ = w.heightfield.vegetation_at(xy)
    assert np.all(np.isfinite(hits.t))
    assert np.all(z >= ground - 2e-4) and np.all(z <= ground + top + 2e-4)
    np.testing.assert_allclose(z[~hits.in_vegetation], ground[~hits.in_vegetation], atol=1e-3)  # 1 mm step


def test_vegetation_keys_are_validated():
    base = """
[scenario]
name = "v"
[world]
size_m = [10.0, 10.0]
[[world.terrain]]
type = "vegetation"
{key}
[trajectory]
waypoints_m = [[1.0, 1.0], [9.0, 1.0]]
"""
    ok = scenario_from_text(base.format(key="height_m = 0.2\ncover = 0.5"), source="scenario v.toml")
    assert ok.world.terrain[0].cover == 0.5
    for key, msg in (
        ("height_m = 0.2\nlabel = 'rock'", "label' must be one of grass, bush, got 'rock'"),
        ("height_m = 0.2\ncover = 0.0", "cover' must be > 0, got 0.0"),
        ("height_m = -0.1", "height_m' must be >= 0, got -0.1"),
        ("density_per_m = 5.0", "missing required key 'world.terrain.0..height_m'"),
    ):
        with pytest.raises(ConfigError, match=msg):
            scenario_from_text(base.format(key=key), source="scenario v.toml")


def test_bad_cast_inputs_are_named():
    from perception import InputError

    w = build_world(WorldSpec(size_m=(4.0, 4.0), terrain=(Vegetation(0.1),)), seed=0)
    d = np.tile([0.0, 0.0, -1.0], (3, 1))
    with pytest.raises(InputError, match=r"depth must be \(3,\)"):
        w.cast(np.array([2.0, 2.0, 3.0]), d, depth=np.ones(2))
    with pytest.raises(InputError, match="depth must be"):
        w.cast(np.array([2.0, 2.0, 3.0]), d, depth=np.array([1.0, -1.0, 1.0]))
    with pytest.raises(InputError, match=r"origins must be \(3,\) or \(3, 3\)"):
        w.cast(np.zeros((2, 3)), d)
