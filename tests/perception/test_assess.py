"""The final assessment: corrected Eq. 2, limits, and its invariants (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from perception import InputError, assess, load_vehicle, preset_names

VEHICLES = {name: load_vehicle(name) for name in preset_names()}


def test_known_values_of_the_corrected_equation():
    tall = VEHICLES["tall"]  # theta_max 30, h_max 0.25, w = 0.5 / 0.5
    t = assess(np.array([0.0, 15.0, 30.0, 0.0, 10.0]), np.array([0.0, 0.0, 0.0, 0.25, 0.05]), 0.0, tall)
    np.testing.assert_allclose(t, [1.0, 0.75, 0.5, 0.5, 1 - 0.5 / 3 - 0.1], rtol=1e-6)
    assert t.dtype == np.float32
    # bad ground scales T down (the printed Eq. 2 would give T = 1 for g = 1)
    np.testing.assert_allclose(
        assess(np.zeros(3), np.zeros(3), np.array([0.0, 0.4, 1.0]), tall), [1.0, 0.6, 0.0]
    )


def test_beyond_the_limits_is_exactly_zero_and_unknown_is_nan():
    rover = VEHICLES["rover"]
    slope = np.array([rover.theta_max_deg + 0.01, 0.0, np.nan, np.nan, 5.0])
    step = np.array([0.0, rover.h_max + 1e-4, rover.h_max * 2, 0.0, np.nan])
    t = assess(slope, step, 0.0, rover)
    assert t[0] == 0.0 and t[1] == 0.0 and t[2] == 0.0  # lethal even with an unknown slope
    assert np.isnan(t[3]) and np.isnan(t[4])


def test_bad_inputs():
    tall = VEHICLES["tall"]
    with pytest.raises(InputError, match="broadcast"):
        assess(np.zeros(3), np.zeros(4), 0.0, tall)
    with pytest.raises(InputError, match=r"g must be in \[0, 1\]"):
        assess(np.zeros(2), np.zeros(2), np.array([0.5, 1.5]), tall)


finite_slope = st.floats(0, 89.9, allow_nan=False)
finite_step = st.floats(0, 3.0, allow_nan=False)
ground = st.floats(0, 1, allow_nan=False)


@given(st.sampled_from(sorted(VEHICLES)), finite_slope, finite_step, ground)
def test_t_is_always_in_unit_interval(name, slope, step, g):
    t = assess(np.array([slope]), np.array([step]), np.array([g]), VEHICLES[name])
    assert 0.0 <= t[0] <= 1.0


@given(st.sampled_from(sorted(VEHICLES)), finite_slope, finite_slope, finite_step, finite_step, ground)
def test_never_higher_for_a_steeper_slope_or_a_higher_step(name, s1, s2, h1, h2, g):
    v = VEHICLES[name]
    (s_lo, s_hi), (h_lo, h_hi) = sorted((s1, s2)), sorted((h1, h2))
    t = assess(np.array([s_lo, s_hi, s_lo]), np.array([h_lo, h_lo, h_hi]), g, v)
    assert t[1] <= t[0] and t[2] <= t[0]


@given(st.sampled_from(sorted(VEHICLES)), finite_slope, finite_step, ground, ground)
def test_never_higher_on_worse_ground(name, slope, step, g1, g2):
    g_lo, g_hi = sorted((g1, g2))
    t = assess(np.array([slope, slope]), np.array([step, step]), np.array([g_lo, g_hi]), VEHICLES[name])
    assert t[1] <= t[0]
