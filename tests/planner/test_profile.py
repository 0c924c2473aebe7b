"""Speed limits, the Ruckig loop and the CasADi optimum."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from ruckig import ControlInterface, InputParameter, Ruckig, Trajectory

from costmap import CostGrid
from perception import InputError, load_vehicle
from planner import (
    ProfileCase,
    SpeedLimits,
    SpeedParams,
    brake_distance,
    jerk_limited_optimum,
    phi,
    ruckig_profile,
    speed_limits,
    speed_profile,
    time_optimal_profile,
)


def test_phi_is_monotone_with_creep():
    t = np.linspace(0, 1, 101)
    for p in (0.5, 1.0, 2.0):
        f = phi(t, creep_ratio=0.1, exponent=p)
        assert f[0] == 0.0 and f[1] >= 0.1 and f[-1] == pytest.approx(1.0)
        assert np.all(np.diff(f[1:]) > 0)
    assert phi(np.array([np.nan]), creep_ratio=0.2)[0] == pytest.approx(0.2)


def test_limits_from_terrain_slope_and_curvature():
    veh = load_vehicle("rover")
    t = np.ones((10, 40), np.float32)
    t[:, 20:] = 0.5
    slope = np.zeros((10, 40), np.float32)
    slope[:, 30:] = veh.theta_max_deg / 2
    grid = CostGrid(
        [0, 0], 0.25, {"cost": np.ones((10, 40), np.float32), "traversability": t, "slope_deg": slope}
    )
    poses = np.array([[0.1, 1.2, 0.0], [9.9, 1.2, 0.0]])
    lim = speed_limits(grid, poses, veh)
    assert lim.boundaries_m[0] == 0 and lim.boundaries_m[-1] == pytest.approx(9.8)
    assert np.all(np.diff(lim.boundaries_m) <= 0.1 + 1e-9)
    x = 0.1 + 0.5 * (lim.boundaries_m[:-1] + lim.boundaries_m[1:])
    r = veh.v_creep / veh.v_max
    assert np.allclose(lim.terrain_mps[x < 5.0], veh.v_max)
    assert np.allclose(lim.terrain_mps[x > 5.0], veh.v_max * (r + (1 - r) * 0.5))
    assert np.allclose(lim.slope_mps[x > 7.5], veh.v_creep + (veh.v_max - veh.v_creep) * 0.5)
    assert np.all(np.isinf(lim.curvature_mps)) and len(lim.stops_m) == 0
    assert np.all(lim.limit_mps == np.minimum(lim.terrain_mps, lim.slope_mps))
    # a circle of radius 2 m: curvature 1/2, v = sqrt(a_lat * 2)
    ang = np.linspace(0, np.pi, 200)
    arc = np.column_stack([5 + 2 * np.cos(ang), 0.1 + 2 * np.sin(ang), ang + np.pi / 2])
    lim = speed_limits(CostGrid([0, 0], 0.25, {"cost": np.ones((20, 40), np.float32)}), arc, veh)
    mid = len(lim.curvature_mps) // 2
    assert lim.curvature_mps[mid] == pytest.approx(math.sqrt(veh.a_lat_max * 2.0), rel=0.02)
    with pytest.raises(InputError, match="poses"):
        speed_limits(grid, poses[:1], veh)
    with pytest.raises(ValueError, match="ds_m"):
        speed_limits(grid, poses, veh, SpeedParams(ds_m=0.0))


def test_reversal_is_a_stop():
    veh = load_vehicle("tractor")
    grid = CostGrid([0, 0], 0.5, {"cost": np.ones((10, 40), np.float32)})
    poses = np.array([[1.0, 2.0, 0.0], [6.0, 2.0, 0.0], [3.0, 2.0, 0.0]])  # forward, then back
    lim = speed_limits(grid, poses, veh)
    assert lim.stops_m.tolist() == [5.0]
    prof = speed_profile(lim, veh)
    at_cusp = np.flatnonzero(prof.s == 5.0)
    assert len(at_cusp) and np.all(prof.v[at_cusp] == 0.0)
    assert prof.statistics["pieces"] == 2


def test_brake_distance_is_ruckigs():
    rng = np.random.default_rng(3)
    otg, inp, traj = Ruckig(1), InputParameter(1), Trajectory(1)
    inp.control_interface = ControlInterface.Velocity
    a_max, j_max = 1.2, 2.5
    inp.max_acceleration, inp.max_jerk, inp.max_velocity = [a_max], [j_max], [10.0]
    checked = 0
    while checked < 200:
        v, a, vt = rng.uniform(0, 3), rng.uniform(-a_max, a_max), rng.uniform(0, 3)
        peak = v + a * a / (2 * j_max) if a > 0 else v
        if vt >= peak or (a < 0 and v - vt < a * a / (2 * j_max)):
            continue  # not braking, or the undershoot case (checked below)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v], [a]
        inp.target_velocity, inp.target_acceleration = [vt], [0.0]
        otg.calculate(inp, traj)
        assert brake_distance(v, a, vt, a_max, j_max) == pytest.approx(
            traj.at_time(traj.duration)[0][0], abs=1e-9
        )
        checked += 1
    # already braking harder than needed: the distance to the first crossing of v_target
    v, a, vt = 1.0, -1.0, 0.9
    d = brake_distance(v, a, vt, a_max, j_max)
    tau = (-a - math.sqrt(a * a - 2 * j_max * (v - vt))) / j_max
    assert v + a * tau + j_max * tau**2 / 2 == pytest.approx(vt)
    assert d == pytest.approx(v * tau + a * tau**2 / 2 + j_max * tau**3 / 6)


def _random_case(rng: np.random.Generator) -> ProfileCase:
    n = int(rng.integers(1, 40))
    b = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 1.0, n))])
    w = rng.uniform(0.15, 2.5, n)
    return ProfileCase(b, w, float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.8, 4.0)), 0.02)


@pytest.mark.parametrize("seed", range(6))
def test_profile_never_above_limit_starts_and_ends_at_rest(seed):
    case = _random_case(np.random.default_rng(seed))
    prof = ruckig_profile(case)
    assert prof.v_mps[0] == 0.0 and prof.v_mps[-1] == 0.0 and prof.a_mps2[-1] == 0.0
    assert prof.s_m[0] == 0.0 and prof.s_m[-1] == case.boundaries_m[-1]
    assert np.all(prof.v_mps <= case.limit_at(prof.s_m) + 1e-6) and prof.max_overspeed_mps <= 1e-6
    assert np.all(np.abs(prof.a_mps2) <= case.a_max_mps2 + 1e-9)
    jerk = np.diff(prof.a_mps2) / np.diff(prof.t_s)
    assert np.all(np.abs(jerk) <= case.j_max_mps3 * (1 + 1e-6) + 1e-9)
    assert np.all(np.diff(prof.s_m) >= -1e-12) and np.all(prof.v_mps >= -1e-12)
    opt = time_optimal_profile(case)
    assert opt.time_s <= prof.time_s  # the LP has no jerk limit: a lower bound
    assert np.all(opt.v_mps <= case.limit_at(opt.s_m) + 1e-6)


def test_case_repr_rebuilds_the_case():
    case = _random_case(np.random.default_rng(11))
    again = eval(repr(case), {"ProfileCase": ProfileCase})
    np.testing.assert_array_equal(again.boundaries_m, case.boundaries_m)
    np.testing.assert_array_equal(again.limit_mps, case.limit_mps)
    assert (again.a_max_mps2, again.j_max_mps3, again.dt_s) == (case.a_max_mps2, case.j_max_mps3, case.dt_s)
    assert "case=ProfileCase(" in repr(ruckig_profile(case))
    with pytest.raises(InputError, match="limit_mps"):
        ProfileCase([0.0, 1.0], [0.0], 1.0, 1.0)
    with pytest.raises(InputError, match="boundaries_m"):
        ProfileCase([0.0, 1.0, 1.0], [1.0, 1.0], 1.0, 1.0)


def test_optimum_of_a_flat_limit_is_the_trapezoid():
    # 20 m at <= 2 m/s with 1 m/s^2: 2 s up, 8 m cruise in 4 s... 2 + 8 + 2 = 12 s
    opt = time_optimal_profile(ProfileCase([0.0, 20.0], [2.0], 1.0, 5.0), ds_max_m=0.01)
    assert opt.time_s == pytest.approx(12.0, rel=1e-3)
    prof = ruckig_profile(ProfileCase([0.0, 20.0], [2.0], 1.0, 5.0))
    # with jerk 5: each ramp takes a / j = 0.2 s longer
    assert prof.time_s == pytest.approx(12.2, abs=0.03)


def test_jerk_limited_optimum_matches_the_analytic_time():
    # 10 m at <= 1.5 m/s, a 1 m/s^2, j 2 m/s^3: each ramp 1.5 / 1 + 1 / 2 = 2 s over 1.5 m, so
    # 2 + 7 / 1.5 + 2 s; Ruckig's profile is optimal here
    case = ProfileCase([0.0, 10.0], [1.5], 1.0, 2.0)
    nlp = jerk_limited_optimum(case)
    assert nlp.converged and nlp.time_s == pytest.approx(4.0 + 7.0 / 1.5, rel=2e-3)
    assert ruckig_profile(case).time_s == pytest.approx(4.0 + 7.0 / 1.5, abs=0.02)
    assert time_optimal_profile(case).time_s < nlp.time_s


@pytest.mark.parametrize("kind", ["lp", "nlp"])
@pytest.mark.usefixtures("ctrl_c")
def test_a_ctrl_c_during_a_casadi_solve_is_not_swallowed(monkeypatch, kind):
    """CasADi's solvers poll Python's signals and turn a Ctrl-C into a warning and an early stop
    (IPOPT's KeyboardInterruptException, seen as `trav study` ignoring Ctrl-C): the solve is
    emulated doing just that, and the interrupt must still reach the caller."""
    import casadi

    make = "conic" if kind == "lp" else "nlpsol"
    real = getattr(casadi, make)

    def swallowing(*args, **kwargs):
        solver = real(*args, **kwargs)

        def call(**inputs):
            try:
                signal.raise_signal(signal.SIGINT)  # the handler runs here, as in CasADi's poll
            except KeyboardInterrupt:
                pass  # what CasADi does with it
            return solver(**inputs)

        class Solver:
            __call__ = staticmethod(call)
            stats = staticmethod(solver.stats)

        return Solver()

    monkeypatch.setattr(casadi, make, swallowing)
    case = ProfileCase([0.0, 10.0], [1.5], 1.0, 2.0)
    with pytest.raises(KeyboardInterrupt):
        (time_optimal_profile if kind == "lp" else jerk_limited_optimum)(case)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is restored


@pytest.mark.parametrize("seed", range(8))
def test_skipping_the_cruise_cycles_gives_the_loop_s_profile(seed):
    """Cruise cycles are emitted in closed form: the same profile as asking Ruckig every cycle (up to
    rounding, which can move a borderline decision by one cycle)."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 25))
    b = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 8.0, n))])
    w = rng.choice([0.3, 0.8, 1.5, 2.0], n)  # long zones of a few limits: much cruising
    case = ProfileCase(b, w, float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.8, 4.0)), 0.02)
    every, skip = ruckig_profile(case, skip_cruise=False), ruckig_profile(case)
    assert skip.statistics["cruise_cycles"] > 0 and every.statistics["cruise_cycles"] == 0
    assert skip.statistics["cycles"] == every.statistics["cycles"] == len(skip.t_s) - 1
    assert skip.time_s == pytest.approx(every.time_s, rel=1e-6)
    for field in ("s_m", "v_mps", "t_s"):
        np.testing.assert_allclose(getattr(skip, field), getattr(every, field), atol=1e-3)
    assert skip.max_overspeed_mps <= 1e-9 and np.all(skip.v_mps <= case.limit_at(skip.s_m) + 1e-9)
    jerk = np.diff(skip.a_mps2) / np.diff(skip.t_s)
    assert np.all(np.abs(jerk) <= case.j_max_mps3 * (1 + 1e-6) + 1e-9)


def test_zones_of_equal_limit_are_merged_for_the_profile():
    veh = load_vehicle("rover")
    b = np.linspace(0.0, 30.0, 301)  # 300 zones of 0.1 m ...
    w = np.full(300, 1.2)
    w[150:160] = 0.5  # ... of two limits
    none = np.full(300, np.inf)
    limits = SpeedLimits(
        boundaries_m=b,
        limit_mps=w,
        terrain_mps=w,
        curvature_mps=none,
        slope_mps=none,
        traversability=np.ones(300),
        stops_m=np.zeros(0),
    )
    prof = speed_profile(limits, veh, SpeedParams(jerk_optimum=False))
    one = ruckig_profile(ProfileCase([0.0, 15.0, 16.0, 30.0], [1.2, 0.5, 1.2], veh.a_max, veh.j_max))
    assert prof.traversal_time_s == pytest.approx(one.time_s, rel=1e-9)
    assert prof.statistics["cruise_cycles"] > 0.5 * prof.statistics["cycles"]
