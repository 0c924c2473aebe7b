"""Scenario files: the built-ins load, and every bad key is named in the error."""

from __future__ import annotations

import pytest

from perception import ConfigError
from scenarios import load_scenario, scenario_names
from scenarios.sim._scenario import scenario_from_text

GOOD = """
[scenario]
name = "t"
vehicles = ["rover", "tall"]

[world]
size_m = [10.0, 8.0]

[[world.terrain]]
type = "pothole"
id = "hole"
center_m = [5.0, 4.0]
radius_m = 0.5
depth_m = 0.2

[[world.objects]]
type = "box"
center_m = [2.0, 2.0]
size_m = [1.0, 1.0, 1.0]

[[world.objects]]
type = "tree"
center_m = [8.0, 6.0]
branches = [{ height_m = 1.5, length_m = 2.0 }]

[sensors.lidar]
preset = "VLP-16"
range_noise_m = 0.02

[trajectory]
waypoints_m = [[1.0, 4.0], [9.0, 4.0]]

[[passes]]
remove = ["hole"]
trajectory = { waypoints_m = [[1.0, 4.0], [9.0, 4.0]] }

[expect]
path_exists = true

[expect.by_vehicle.tall]
path_exists = false
"""


def test_builtins_load():
    names = scenario_names()
    assert len(names) >= 9 and "small" in names
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name and sc.vehicles and sc.passes


def test_good_text_parses():
    sc = scenario_from_text(GOOD, source="scenario t.toml")
    assert sc.rig.lidar.name == "VLP-16" and sc.rig.lidar.beams == 16 and sc.rig.lidar.range_noise_m == 0.02
    assert sc.world.objects[1].branches[0].height_m == 1.5
    assert (
        sc.expectations_for("tall").path_exists is False and sc.expectations_for("rover").path_exists is True
    )
    assert len(sc.passes) == 2
    assert [k for k, _ in sc.pass_layout(1)[0]] == [] and [k for k, _ in sc.pass_layout(0)[0]] == [0]


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "size_m = [1.0, 1.0, 1.0]",
            "size_m = [1.0, 1.0, -1]",
            "key 'world.objects[0].size_m[2]' must be > 0, got -1",
        ),
        ("radius_m = 0.5", "radius_m = -0.5", "key 'world.terrain[0].radius_m' must be > 0, got -0.5"),
        ('type = "box"', 'type = "boxx"', "key 'world.objects[0].type' must be one of"),
        (
            "center_m = [2.0, 2.0]",
            "center_m = [2.0, 2.0]\ncolour = 1",
            "unknown key 'world.objects[0].colour'",
        ),
        (
            "height_m = 1.5, length_m",
            "height_m = 'x', length_m",
            "key 'world.objects[1].branches[0].height_m' must be a number",
        ),
        ('preset = "VLP-16"', 'preset = "HDL-64"', "key 'sensors.lidar.preset' must be one of"),
        ("range_noise_m = 0.02", "range_noise_m = 2.0", "key 'sensors.lidar.range_noise_m' must be <= 1"),
        ('remove = ["hole"]', 'remove = ["pit"]', "key 'passes[0].remove[0]' names no terrain piece"),
        (
            "waypoints_m = [[1.0, 4.0], [9.0, 4.0]]\n\n[[passes]]",
            "waypoints_m = [[1.0, 4.0], [19.0, 4.0]]\n\n[[passes]]",
            "key 'trajectory.waypoints_m[1]' = [19, 4] lies outside",
        ),
        ('vehicles = ["rover", "tall"]', 'vehicles = ["rover", "hovercraft"]', "key 'scenario.vehicles[1]'"),
        (
            "[expect.by_vehicle.tall]",
            "[expect.by_vehicle.tractor]",
            "key 'expect.by_vehicle.tractor' is not a vehicle",
        ),
        ("path_exists = true", "path_exists = 1", "key 'expect.path_exists' must be true or false"),
        ('[scenario]\nname = "t"', '[scenario]\nnom = "t"', "unknown key 'scenario.nom'"),
        (
            "[world]\nsize_m = [10.0, 8.0]",
            "[world]\nsize_m = [10.0]",
            "key 'world.size_m' must have 2 entries",
        ),
    ],
)
def test_bad_keys_are_named(old, new, message):
    assert old in GOOD
    with pytest.raises(ConfigError) as err:
        scenario_from_text(GOOD.replace(old, new, 1), source="scenario t.toml")
    assert str(err.value).startswith("scenario t.toml: ")
    assert message in str(err.value)


def test_missing_table_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="missing required table '\\[trajectory\\]'"):
        scenario_from_text(GOOD.split("[trajectory]")[0])
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\nname = 1")
    with pytest.raises(ConfigError, match=r"scenario bad\.toml: not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="neither a built-in scenario"):
        load_scenario("no_such_scenario")


def test_file_with_relative_vehicle(tmp_path):
    from perception import load_vehicle

    (tmp_path / "mine.toml").write_text(
        load_vehicle("rover").to_toml().replace('name = "rover"', 'name = "mine"')
    )
    (tmp_path / "s.toml").write_text(
        GOOD.replace('vehicles = ["rover", "tall"]', 'vehicles = ["mine.toml", "tall"]')
    )
    sc = load_scenario(tmp_path / "s.toml")
    assert sc.vehicles[0].name == "mine" and sc.source == "scenario s.toml"


def test_the_first_pass_alone_at_another_spacing():
    from scenarios import load_scenario

    sc = load_scenario("terrain_change")
    assert len(sc.passes) > 1
    dense = sc.first_pass(spacing_m=0.5)
    assert len(dense.passes) == 1 and dense.passes[0].trajectory.spacing_m == 0.5
    assert dense.passes[0].trajectory.waypoints_m == sc.passes[0].trajectory.waypoints_m
    assert sc.first_pass().passes == sc.passes[:1]
    with pytest.raises(ConfigError, match="spacing_m must be > 0"):
        sc.first_pass(spacing_m=0.0)
    with pytest.raises(ConfigError, match="spacing_m"):
        sc.first_pass(spacing_m=1e-4)  # too many scans
