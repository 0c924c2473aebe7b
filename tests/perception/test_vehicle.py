from __future__ import annotations

import numpy as np
import pytest

from perception import ConfigError, class_id, load_vehicle, preset_names, vehicle_from_mapping

BASE = {
    "name": "tall",
    "height_min": 2.0,
    "height_max": 2.0,
    "theta_max_deg": 30.0,
    "h_max": 0.25,
    "w_theta": 0.5,
    "w_h": 0.5,
    "ground": {"unknown": 0.0},
}


def test_presets_load_and_contrast():
    names = preset_names()
    assert {"rover", "tractor", "forklift", "tall"} <= set(names)
    vs = {n: load_vehicle(n) for n in names}
    assert vs["forklift"].is_variable_height
    assert not vs["rover"].is_variable_height
    assert vs["rover"].height_max < vs["tall"].height_max < vs["tractor"].height_max
    assert vs["tractor"].drive == "car" and vs["tractor"].min_turning_radius > 0


@pytest.mark.parametrize("name", preset_names())
def test_a_preset_takes_unlabelled_ground_for_typical_ground(name):
    """docs/method.md, Section 5: ``ground.unknown`` is the median g of the preset's trail-ground and
    grass classes, so ground no camera labelled is neither better than every class nor worse."""
    v = load_vehicle(name)
    ground = ("asphalt", "bridge", "concrete", "dirt", "grass", "gravel", "mulch", "rock-bed", "sand")
    typical = float(np.median([v.ground_factor(class_id(c)) for c in ground]))
    assert v.ground_factor(-1) == pytest.approx(typical)


def test_issue_example_loads(tmp_path):
    p = tmp_path / "tall.toml"
    p.write_text(
        'name = "tall"\nheight_min = 2.0\nheight_max = 2.0\ntheta_max_deg = 30.0\nh_max = 0.25\n'
        "w_theta = 0.5\nw_h = 0.5\n[ground]\nunknown = 0.0\n"
    )
    v = load_vehicle(p)
    assert v.name == "tall" and v.h_max == 0.25 and v.ground["unknown"] == 0.0


def test_round_trip_through_toml(tmp_path):
    for name in preset_names():
        v = load_vehicle(name)
        p = tmp_path / f"{name}.toml"
        p.write_text(v.to_toml())
        assert load_vehicle(p) == v


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"h_max": -0.1}, "h_max"),
        ({"h_max": "high"}, "h_max"),
        ({"theta_max_deg": 95.0}, "theta_max_deg"),
        ({"w_h": 0.7}, "w_h"),
        ({"height_min": 3.0}, "height_min"),
        ({"colour": "red"}, "colour"),
        ({"drive": "hover"}, "drive"),
        ({"drive": "car"}, "min_turning_radius"),
        ({"ground": {"lava": 0.5}}, "ground.lava"),
        ({"ground": {"grass": 1.5}}, "ground.grass"),
        ({"v_max": float("nan")}, "v_max"),
    ],
)
def test_bad_values_name_the_key(change, key):
    with pytest.raises(ConfigError, match=f"'{key}'"):
        vehicle_from_mapping({**BASE, **change})


def test_missing_key_is_named():
    data = dict(BASE)
    del data["h_max"]
    with pytest.raises(ConfigError, match="'h_max'"):
        vehicle_from_mapping(data)


def test_unknown_name_and_broken_file(tmp_path):
    with pytest.raises(ConfigError, match="neither a preset"):
        load_vehicle("no-such-vehicle")
    p = tmp_path / "bad.toml"
    p.write_text("name = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_vehicle(p)


def test_ground_factor_lookup():
    v = vehicle_from_mapping({**BASE, "ground": {"unknown": 0.1, "water": 1.0, "asphalt": 0.0}})
    ids = np.array([-1, class_id("water"), class_id("asphalt"), class_id("grass"), 99])
    np.testing.assert_allclose(v.ground_factor(ids), [0.1, 1.0, 0.0, 0.1, 0.1])


def test_a_vehicle_is_checked_on_construction_as_on_load():
    """Issue 15: ``Vehicle(height_min=-1, theta_max_deg=400)`` raised nothing; now the same named-key
    message as the TOML loader's (without the file's name)."""
    import dataclasses

    from perception import VEHICLE_LIMITS, ConfigError, Vehicle, vehicle_from_mapping

    base = dict(name="v", height_min=0.5, height_max=0.5, theta_max_deg=20.0, h_max=0.1, w_theta=0.5, w_h=0.5)
    with pytest.raises(ConfigError, match=r"^vehicle 'v': key 'height_min' must be in \(0, 20\], got -1$"):
        Vehicle(**{**base, "height_min": -1})
    with pytest.raises(ConfigError, match=r"key 'theta_max_deg' must be in \(0, 90\), got 400"):
        Vehicle(**{**base, "theta_max_deg": 400})
    with pytest.raises(ConfigError, match=r"^src: key 'theta_max_deg' must be in \(0, 90\), got 400$"):
        vehicle_from_mapping({**base, "theta_max_deg": 400}, source="src")
    with pytest.raises(ConfigError, match="key 'width'"):
        dataclasses.replace(Vehicle(**base), width=1e6)
    with pytest.raises(ConfigError, match=r"key 'ground\.lava' is not a RUGD class"):
        Vehicle(**base, ground={"lava": 0.5})
    v = Vehicle(**{**base, "height_min": 1, "height_max": 2})  # ints become floats
    assert isinstance(v.height_min, float) and dict(v.ground) == {"unknown": 0.0}
    for name in ("rover", "tall", "tractor", "forklift"):  # the presets lie within the limits
        veh = load_vehicle(name)
        for key, (lo, hi, _, _) in VEHICLE_LIMITS.items():
            assert lo <= getattr(veh, key) <= hi, (name, key)
