"""The speed profile of a path: Ruckig's jerk-limited loop per cusp-free piece, compared with CasADi's
time optima under the same limits (jerk-limited, and the LP bound without a jerk limit)."""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from perception import Vehicle

from ._casadi import jerk_limited_optimum, time_optimal_profile
from ._ruckig import ProfileCase, ruckig_profile
from ._speed import SpeedLimits, SpeedParams

__all__ = ["SpeedProfile", "speed_profile"]


@dataclass(frozen=True, kw_only=True)
class SpeedProfile:
    """Speed along the path (one sample per control cycle; reversals are stops).

    Attributes
    ----------
    s : (N,) float64 ndarray
        Arc length along the path, m.
    t : (N,) float64 ndarray
        Time, s.
    v : (N,) float64 ndarray
        Speed (>= 0; the poses' yaw tells forward from reverse), m/s.
    a : (N,) float64 ndarray
        Acceleration along the path, m/s^2.
    v_limit : (N,) float64 ndarray
        The speed limit at each sample, m/s.
    traversal_time_s : float
        Time from the start to the stop at the goal, s.
    optimum_time_s : float
        CasADi's minimum time under the same limits (speed zones, ``a_max``, ``j_max``: the
        jerk-limited NLP), s; the LP bound where IPOPT did not converge or was not asked for.
    lp_bound_time_s : float
        CasADi's minimum time without a jerk limit (the velocity-squared LP): a lower bound, s.
    time_ratio : float
        ``traversal_time_s / optimum_time_s``.
    max_overspeed_mps : float
        Largest ``v - v_limit`` (0 when never above), m/s.
    statistics : dict
        Cycles, median wall time per cycle, LP time, moves, pieces.
    """

    s: np.ndarray
    t: np.ndarray
    v: np.ndarray
    a: np.ndarray
    v_limit: np.ndarray
    traversal_time_s: float
    optimum_time_s: float
    lp_bound_time_s: float
    time_ratio: float
    max_overspeed_mps: float
    statistics: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and numbers (the ``speed_profile`` object of PLAN.json)."""
        return {
            "s": self.s.tolist(),
            "t": self.t.tolist(),
            "v": self.v.tolist(),
            "a": self.a.tolist(),
            "v_limit": self.v_limit.tolist(),
            "traversal_time_s": self.traversal_time_s,
            "optimum_time_s": self.optimum_time_s,
            "lp_bound_time_s": self.lp_bound_time_s,
            "time_ratio": self.time_ratio,
            "max_overspeed_mps": self.max_overspeed_mps,
            "statistics": self.statistics,
        }


def _merge_equal(b: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zones ``(b, w)`` ((Z + 1,) borders, m, and (Z,) limits, m/s) with neighbours of equal limit
    merged: the same limit everywhere, in fewer and longer zones (the Ruckig loop then cruises
    through them at once, and the optima place their nodes along the merged zones)."""
    change = np.concatenate([[True], w[1:] != w[:-1]])
    return np.append(b[:-1][change], b[-1]), w[change]


def speed_profile(limits: SpeedLimits, vehicle: Vehicle, params: SpeedParams | None = None) -> SpeedProfile:
    """Jerk-limited profile (Ruckig) and its time optimum (CasADi) under ``limits``.

    Parameters
    ----------
    limits : SpeedLimits
    vehicle : Vehicle
        ``a_max`` and ``j_max``.
    params : SpeedParams, optional
        ``dt_s`` (the control cycle).

    Returns
    -------
    SpeedProfile
    """
    params = params or SpeedParams()
    params.validate()
    b, w = limits.boundaries_m, limits.limit_mps
    cuts = np.concatenate([[0.0], limits.stops_m, [limits.length_m]])
    parts = []
    t_offset = 0.0
    optimum = 0.0
    cycles = cruised = 0
    cycle_us: list[float] = []
    moves: dict[str, int] = {}
    lp_s = nlp_s = lp_bound = 0.0
    unconverged = 0
    for lo, hi in itertools.pairwise(cuts):
        i0 = int(np.searchsorted(b, lo - 1e-9, side="left"))
        i1 = int(np.searchsorted(b, hi + 1e-9, side="right")) - 1
        zb, zw = _merge_equal(b[i0 : i1 + 1] - lo, w[i0:i1])
        case = ProfileCase(zb, zw, vehicle.a_max, vehicle.j_max, params.dt_s)
        prof = ruckig_profile(case)
        tick = time.perf_counter()
        lp = time_optimal_profile(case)
        lp_s += time.perf_counter() - tick
        lp_bound += lp.time_s
        opt = lp
        if params.jerk_optimum:
            tick = time.perf_counter()
            nlp = jerk_limited_optimum(case, warm=lp)
            nlp_s += time.perf_counter() - tick
            if nlp.converged:
                opt = nlp
            else:
                unconverged += 1
        optimum += opt.time_s
        cycles += prof.statistics["cycles"]
        cruised += prof.statistics["cruise_cycles"]
        cycle_us.append(prof.statistics["median_cycle_us"])
        for k, n in prof.statistics["moves"].items():
            moves[k] = moves.get(k, 0) + n
        start = 1 if parts else 0  # the stop at a cusp is the previous piece's last sample
        parts.append(
            np.column_stack(
                [
                    prof.s_m[start:] + lo,
                    prof.t_s[start:] + t_offset,
                    prof.v_mps[start:],
                    prof.a_mps2[start:],
                ]
            )
        )
        t_offset += prof.time_s
    arr = np.vstack(parts)
    v_limit = limits.at(arr[:, 0])
    over = float(max(0.0, np.max(arr[:, 2] - v_limit)))
    return SpeedProfile(
        s=arr[:, 0],
        t=arr[:, 1],
        v=arr[:, 2],
        a=arr[:, 3],
        v_limit=v_limit,
        traversal_time_s=t_offset,
        optimum_time_s=optimum,
        lp_bound_time_s=lp_bound,
        time_ratio=t_offset / optimum if optimum > 0 else 1.0,
        max_overspeed_mps=over,
        statistics={
            "cycles": cycles,
            "cruise_cycles": cruised,
            "median_cycle_us": float(np.median(cycle_us)),
            "moves": moves,
            "pieces": len(cuts) - 1,
            "lp_time_s": lp_s,
            "nlp_time_s": nlp_s,
            "optimum": (
                "LP bound (no jerk limit)"
                if not params.jerk_optimum or unconverged == len(cuts) - 1
                else "jerk-limited NLP (ipopt)"
                + (f", LP bound on {unconverged} pieces" if unconverged else "")
            ),
            "nlp_unconverged_pieces": unconverged,
            "dt_s": params.dt_s,
        },
    )
