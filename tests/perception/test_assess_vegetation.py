"""The vegetation factor of the assessment: ``T *= 1 - w_vegetation v / vegetation_max_m``, lethal
above ``vegetation_max_m`` (``perception/_assess.py``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from perception import InputError, assess, load_vehicle, preset_names

VEHICLES = {name: load_vehicle(name) for name in preset_names()}
NAN = np.nan


def test_known_values_for_the_rover():
    rover = VEHICLES["rover"]  # vegetation_max_m 0.5, w_vegetation 0.5
    assert (rover.vegetation_max_m, rover.w_vegetation) == (0.5, 0.5)
    v = np.array([0.0, 0.1, 0.25, 0.5, 0.5001, 2.0])
    t = assess(np.zeros(6), np.zeros(6), 0.0, rover, vegetation_m=v)
    # 1 - 0.5 v / 0.5 = 1 - v up to the limit (included), 0 beyond
    np.testing.assert_allclose(t, [1.0, 0.9, 0.75, 0.5, 0.0, 0.0], rtol=1e-6)
    assert t.dtype == np.float32


def test_the_factor_multiplies_the_slope_step_and_ground_terms():
    tall = VEHICLES["tall"]  # theta_max 30, h_max 0.25, w 0.5 / 0.5; vegetation_max_m 1.0, w 0.5
    t = assess(
        np.array([15.0, 0.0, 15.0]),
        np.array([0.0, 0.125, 0.0]),
        np.array([0.0, 0.0, 0.4]),
        tall,
        vegetation_m=np.array([0.4, 0.8, 1.0]),
    )
    expected = [0.75 * (1 - 0.2), 0.75 * (1 - 0.4), 0.6 * 0.75 * (1 - 0.5)]
    np.testing.assert_allclose(t, expected, rtol=1e-6)


def test_the_forklift_pushes_through_less_than_the_rover():
    v = np.array([0.1, 0.2, 0.4])
    fork = assess(np.zeros(3), np.zeros(3), 0.0, VEHICLES["forklift"], vegetation_m=v)
    rover = assess(np.zeros(3), np.zeros(3), 0.0, VEHICLES["rover"], vegetation_m=v)
    np.testing.assert_allclose(fork, [1 - 0.5 * 0.1 / 0.15, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(rover, [0.9, 0.8, 0.6], rtol=1e-6)


def test_unknown_or_negative_vegetation_is_no_factor():
    rover = VEHICLES["rover"]
    slope, step = np.array([10.0, 10.0, 10.0, NAN]), np.array([0.05, 0.05, 0.05, 0.0])
    plain = assess(slope, step, 0.2, rover)
    same = assess(slope, step, 0.2, rover, vegetation_m=np.array([NAN, 0.0, -0.3, NAN]))
    np.testing.assert_array_equal(same, plain)
    assert np.isnan(same[3])  # an unknown slope stays unknown


def test_too_tall_vegetation_is_lethal_even_where_the_slope_is_unknown():
    rover = VEHICLES["rover"]
    t = assess(np.array([NAN, NAN]), np.zeros(2), 0.0, rover, vegetation_m=np.array([0.6, 0.3]))
    assert t[0] == 0.0
    assert np.isnan(t[1])


def test_a_vehicle_that_pushes_through_nothing():
    """vegetation_max_m = 0: any vegetation is lethal, bare ground is not slowed."""
    none = dataclasses.replace(VEHICLES["rover"], vegetation_max_m=0.0)
    t = assess(np.zeros(3), np.zeros(3), 0.0, none, vegetation_m=np.array([0.0, 0.01, NAN]))
    np.testing.assert_array_equal(t, [1.0, 0.0, 1.0])


def test_w_vegetation_zero_only_keeps_the_limit():
    free = dataclasses.replace(VEHICLES["rover"], w_vegetation=0.0)
    t = assess(np.zeros(3), np.zeros(3), 0.0, free, vegetation_m=np.array([0.1, 0.5, 0.51]))
    np.testing.assert_array_equal(t, [1.0, 1.0, 0.0])


def test_a_vegetation_array_of_another_shape_is_an_input_error():
    with pytest.raises(InputError, match="vegetation_m"):
        assess(np.zeros(3), np.zeros(3), 0.0, VEHICLES["rover"], vegetation_m=np.zeros(2))


_veg = st.floats(0.0, 3.0, allow_nan=False)


@given(
    st.sampled_from(sorted(VEHICLES)),
    st.floats(0, 60.0),
    st.floats(0, 0.5),
    st.floats(0, 1),
    _veg,
    _veg,
    st.floats(0.0, 1.0),
)
def test_more_vegetation_never_raises_t(name, slope, step, g, v1, v2, w):
    """T never rises with taller vegetation, is 0 above vegetation_max_m, and with none (0 or NaN)
    is what Eq. 2 alone gives; for any weight of the factor."""
    vehicle = dataclasses.replace(VEHICLES[name], w_vegetation=w)
    lo, hi = sorted((v1, v2))
    n = 4
    t = assess(np.full(n, slope), np.full(n, step), g, vehicle, vegetation_m=np.array([lo, hi, 0.0, NAN]))
    plain = assess(np.array([slope]), np.array([step]), g, vehicle)[0]
    assert t[1] <= t[0] <= t[2]
    assert t[2] == plain and t[3] == plain
    for v, tv in ((lo, t[0]), (hi, t[1])):
        if v > vehicle.vegetation_max_m:
            assert tv == 0.0
        else:  # the factor, as the formula says
            assert tv == pytest.approx(plain * (1 - w * v / vehicle.vegetation_max_m), abs=1e-6)
