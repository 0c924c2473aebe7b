"""The jerk-limited speed profile along arc length: an online Ruckig loop (the only module that imports
ruckig; community version, position and velocity interfaces, no intermediate waypoints).

One degree of freedom, the arc length ``s``, from rest at 0 to rest at the end ``L``, under
piecewise-constant limits ``v <= w_k`` on ``[b_k, b_{k+1})``, ``|a| <= a_max``, ``|jerk| <= j_max``.

Every control cycle (``dt``) the loop proposes moves, each a Ruckig trajectory from the current state
``(s, v, a)`` followed for one cycle, and keeps the fastest one after which the state is **safe**:

- *go*: velocity interface to the current zone's limit;
- *brake into zone k*: position interface to ``(b_k, w_k, a = 0)`` for the upcoming zones with the
  least braking slack, and to ``(L, 0, 0)`` for the end -- these enter a slower zone at exactly its
  limit;
- *brake*: velocity interface to the lowest limit within stopping distance (always safe from a safe
  state, so the loop never gets stuck).

A state is safe when the vehicle can still honour every upcoming zone: for each zone ahead with
``w_k`` below the velocity peak ``v + a**2 / (2 j_max)`` (a > 0), the exact braking distance of
Ruckig's velocity-interface profile from ``(v, a)`` to ``(w_k, 0)`` (closed form,
:func:`brake_distance`, checked against Ruckig in the tests) must fit before ``b_k``; the end counts
as a zone of limit 0. Only zones within ``d_stop + v a_max / j_max`` can bind (braking to a speed above 0 can take
longer than stopping, by at most the final jerk phase). A move must also respect the
limit of every zone it enters during the cycle (checked at each entry and on sub-samples).

**Cruising.** At the zone's limit with no acceleration, ``(v, a) = (w_c, 0)``, a cycle is a plain
cruise step ``s + w_c dt`` as long as it lands inside the zone (an acceleration would exceed ``w_c``
on the first sub-sample, still in the zone) and at a safe point: not beyond ``b_k - d(w_c -> w_k)``
for any lower zone ahead, nor ``L - d(w_c -> 0)``. :meth:`_Loop.cruise` counts those cycles in
closed form and the loop emits them at once instead of asking Ruckig cycle by cycle: the same samples
up to rounding (tested), at a cost that no longer grows with long uniform stretches (a street at top
speed, unknown ground at creep speed).
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from perception import InputError

if TYPE_CHECKING:
    from ruckig import Trajectory

__all__ = ["ProfileCase", "RuckigProfile", "brake_distance", "ruckig_profile"]

_TOL = 1e-9  # m and m/s: numerical slack of the safety checks
_SUBSTEPS = 4  # sub-samples per cycle at which a move is checked against the limits


def _floats(x: Any) -> str:
    return "[" + ", ".join(repr(float(v)) for v in np.asarray(x).ravel()) + "]"


@dataclass(frozen=True, repr=False)
class ProfileCase:
    """Input of :func:`ruckig_profile` and :func:`planner.time_optimal_profile` (a plain struct).

    ``repr(case)`` is Python that rebuilds the case, so a failing profile can be pasted and rerun.

    Attributes
    ----------
    boundaries_m : (Z + 1,) float64 ndarray
        Zone borders along the path, m, increasing from 0 to the length.
    limit_mps : (Z,) float64 ndarray
        Speed limit of each zone, m/s, > 0.
    a_max_mps2 : float
        Acceleration and braking limit, m/s^2.
    j_max_mps3 : float
        Jerk limit, m/s^3.
    dt_s : float
        Control cycle, s.
    """

    boundaries_m: np.ndarray
    limit_mps: np.ndarray
    a_max_mps2: float
    j_max_mps3: float
    dt_s: float = 0.02

    def __post_init__(self) -> None:
        object.__setattr__(self, "boundaries_m", np.asarray(self.boundaries_m, dtype=np.float64).ravel())
        object.__setattr__(self, "limit_mps", np.asarray(self.limit_mps, dtype=np.float64).ravel())
        self.validate()

    def validate(self) -> None:
        """Raise :class:`perception.InputError` naming the bad field and value."""
        b, w = self.boundaries_m, self.limit_mps
        if len(b) < 2 or len(w) != len(b) - 1:
            raise InputError(f"ProfileCase: need Z + 1 boundaries for Z limits, got {len(b)} and {len(w)}")
        if not np.all(np.isfinite(b)) or b[0] != 0.0 or np.any(np.diff(b) <= 0):
            raise InputError("ProfileCase.boundaries_m must be finite, start at 0 and increase strictly")
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InputError(f"ProfileCase.limit_mps must be finite and > 0, min is {float(np.min(w))!r}")
        for name in ("a_max_mps2", "j_max_mps3", "dt_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"ProfileCase.{name} must be finite and > 0, got {value!r}")

    def __repr__(self) -> str:
        return (
            f"ProfileCase(boundaries_m={_floats(self.boundaries_m)}, limit_mps={_floats(self.limit_mps)}, "
            f"a_max_mps2={self.a_max_mps2!r}, j_max_mps3={self.j_max_mps3!r}, dt_s={self.dt_s!r})"
        )

    def limit_at(self, s: np.ndarray) -> np.ndarray:
        """Limit of the zone holding each arc length (the zone that starts at or before it), m/s."""
        k = np.searchsorted(self.boundaries_m, np.asarray(s, dtype=np.float64), side="right") - 1
        return self.limit_mps[np.clip(k, 0, len(self.limit_mps) - 1)]


@dataclass(frozen=True, repr=False, kw_only=True)
class RuckigProfile:
    """The jerk-limited profile, one sample per control cycle (the last at the exact stop).

    Attributes
    ----------
    case : ProfileCase
    t_s, s_m, v_mps, a_mps2 : (N,) float64 ndarray
        Time, arc length, speed and acceleration.
    v_limit_mps : (N,) float64 ndarray
        The limit at each sample's arc length.
    time_s : float
        Traversal time, s.
    max_overspeed_mps : float
        Largest ``v - v_limit`` over the samples and every checked zone entry (0 when never above).
    statistics : dict
        ``cycles``, ``median_cycle_us`` (wall time per cycle), ``moves`` (how often each kind won).
    """

    case: ProfileCase
    t_s: np.ndarray
    s_m: np.ndarray
    v_mps: np.ndarray
    a_mps2: np.ndarray
    v_limit_mps: np.ndarray
    time_s: float
    max_overspeed_mps: float
    statistics: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        return (
            f"RuckigProfile(time_s={self.time_s!r}, max_overspeed_mps={self.max_overspeed_mps!r}, "
            f"samples={len(self.t_s)}, case={self.case!r})"
        )


def brake_distance(v: float, a: float, v_target: float, a_max: float, j_max: float) -> float:
    """Distance until the speed is down to ``v_target`` on Ruckig's velocity-interface profile.

    The profile from ``(v, a)`` to ``(v_target, a = 0)`` with ``|a| <= a_max``, ``|jerk| <= j_max``:
    jerk ``-j_max`` to the peak deceleration, an optional constant ``-a_max`` phase, jerk ``+j_max``
    back to 0 -- it reaches ``v_target`` at its end. When the vehicle already brakes harder than
    needed (releasing the brake at once would undershoot ``v_target``), the distance is the one to
    the first crossing of ``v_target`` while releasing. Only meaningful for ``v_target`` below the
    velocity peak ``v + max(a, 0)**2 / (2 j_max)``. Plain floats: the loop calls it a few times per
    cycle, where numpy's per-call overhead would dominate.

    Parameters
    ----------
    v : float, m/s
    a : float, m/s^2
    v_target : float, m/s
    a_max : float, m/s^2
    j_max : float, m/s^3

    Returns
    -------
    float, m
    """
    # (conditional expressions instead of max(): this runs a few times per control cycle)
    j = j_max
    rel = v - v_target
    aa = a * a
    if a < 0 and rel < aa / (2 * j):
        q = aa - 2 * j * rel
        tau = (-a - math.sqrt(q if q > 0.0 else 0.0)) / j
        return tau * (v + tau * (a / 2 + j * tau / 6))
    q = (aa + 2 * j * rel) / 2
    ap = -math.sqrt(q if q > 0.0 else 0.0)
    t2 = 0.0
    if ap < -a_max:
        t2 = ((aa - 2 * a_max * a_max) / (2 * j) + rel) / a_max
        t2 = t2 if t2 > 0.0 else 0.0
        ap = -a_max
    t1 = (a - ap) / j
    t1 = t1 if t1 > 0.0 else 0.0
    t3 = -ap / j
    d1 = t1 * (v + t1 * (a / 2 - j * t1 / 6))
    v1 = v + t1 * (a - j * t1 / 2)
    v2 = v1 + ap * t2
    return d1 + t2 * (v1 + ap * t2 / 2) + t3 * (v2 + t3 * (ap / 2 + j * t3 / 6))


def _next_lower(w: list[float]) -> list[int]:
    """For each zone, the first later zone with a strictly lower limit (len(w) when none)."""
    nxt = [len(w)] * len(w)
    stack: list[int] = []
    for k, wk in enumerate(w):
        while stack and w[stack[-1]] > wk:
            nxt[stack.pop()] = k
        stack.append(k)
    return nxt


class _Loop:
    """State and Ruckig objects of one profile computation (plain floats in the per-cycle code)."""

    def __init__(self, case: ProfileCase) -> None:
        self.b = case.boundaries_m.tolist()
        self.w = case.limit_mps.tolist()
        self.nxt = _next_lower(self.w)
        self.last_zone = len(self.w) - 1
        self.length = self.b[-1]
        self.a_max = case.a_max_mps2
        self.j_max = case.j_max_mps3
        self.dt = case.dt_s
        import ruckig  # on first use: importing planner does not load it

        self._rk = ruckig
        self.otg = ruckig.Ruckig(1)
        self.inp = ruckig.InputParameter(1)
        self.inp.max_acceleration = [self.a_max]
        self.inp.max_jerk = [self.j_max]

    def zone(self, s: float) -> int:
        k = bisect.bisect_right(self.b, s) - 1
        return k if k < self.last_zone else self.last_zone

    def _horizon(self, v: float, a: float) -> tuple[float, float]:
        """(peak speed, distance beyond which no zone can bind) from (v, a)."""
        peak = v + a * a / (2 * self.j_max) if a > 0 else v
        d_stop = brake_distance(v, a, 0.0, self.a_max, self.j_max) if peak > 0 else 0.0
        # braking to a speed above 0 can take longer than stopping (the final jerk phase runs at
        # that speed): no profile to a lower speed needs more than d_stop + v * a_max / j_max
        return peak, d_stop + max(v, 0.0) * self.a_max / self.j_max + _TOL

    def _chain(self, c: int, s_max: float) -> Iterator[int]:
        """Zones after ``c`` that set a new lowest limit, up to arc length ``s_max``."""
        k = self.nxt[c]
        while k < len(self.w) and self.b[k] <= s_max:
            yield k
            k = self.nxt[k]

    def slack(self, s: float, v: float, a: float) -> tuple[float, list[float], list[float]]:
        """Braking slack of the current zone (m/s) and of the zones ahead that can bind (m).

        The zones ahead are walked along the chain of successively lower limits (a zone behind a
        lower one is implied by it) up to the horizon; the end of the path counts as a zone of limit
        0 when it lies within the horizon. Returns (current slack, slacks ahead, their limits).
        """
        c = self.zone(s)
        peak, horizon = self._horizon(v, a)
        slacks, limits = [], []
        for k in self._chain(c, s + horizon):
            if self.w[k] < peak:
                limits.append(self.w[k])
                slacks.append(self.b[k] - s - brake_distance(v, a, self.w[k], self.a_max, self.j_max))
        if self.length - s <= horizon and peak > 0:
            limits.append(0.0)
            slacks.append(self.length - s - brake_distance(v, a, 0.0, self.a_max, self.j_max))
        return self.w[c] - peak, slacks, limits

    def cruise(self, s: float, v: float, a: float) -> int:
        """How many cycles from (s, v, a) are plain cruise steps at the zone's limit (module text);
        0 unless ``v`` is that limit and ``a`` is 0."""
        c = self.zone(s)
        w = self.w[c]
        if abs(a) > 1e-12 or abs(v - w) > 1e-12 or w <= 0.0:
            return 0
        stop = brake_distance(w, 0.0, 0.0, self.a_max, self.j_max)
        last = self.length - stop  # the latest safe point (every binding zone below)
        reach = stop + w * self.a_max / self.j_max  # no braking to a lower speed takes longer
        for k in self._chain(c, math.inf):
            if self.b[k] - reach > last:
                break  # this zone and those after it cannot bind before ``last``
            last = min(last, self.b[k] - brake_distance(w, 0.0, self.w[k], self.a_max, self.j_max))
        end = min(self.b[c + 1] - 1e-9, last - 1e-9)  # strictly inside the zone, safe with a margin
        return max(0, math.ceil((end - s) / (w * self.dt)) - 1)

    def safe(self, s: float, v: float, a: float) -> bool:
        """Every slack of :meth:`slack` is >= -tolerance (the same test, stopping at the first one
        that fails: the loop's hottest call)."""
        c = self.zone(s)
        j, a_max, w = self.j_max, self.a_max, self.w
        peak = v + a * a / (2 * j) if a > 0 else v
        if w[c] - peak < -_TOL:
            return False
        d_stop = brake_distance(v, a, 0.0, a_max, j) if peak > 0 else 0.0
        horizon = d_stop + max(v, 0.0) * a_max / j + _TOL
        if peak > 0 and self.length - s <= horizon and self.length - s - d_stop < -_TOL:
            return False
        b, nxt, n = self.b, self.nxt, len(w)
        s_max = s + horizon
        k = nxt[c]
        while k < n and b[k] <= s_max:
            if w[k] < peak and b[k] - s - brake_distance(v, a, w[k], a_max, j) < -_TOL:
                return False
            k = nxt[k]
        return True

    def _calc(
        self, s: float, v: float, a: float, target: tuple[float, float] | None, v_top: float
    ) -> Trajectory | None:
        inp = self.inp
        inp.current_position = [s]
        inp.current_velocity = [v]
        inp.current_acceleration = [a]
        inp.max_velocity = [max(v_top, v)]
        inp.target_acceleration = [0.0]
        if target is None:  # velocity interface to v_top
            inp.control_interface = self._rk.ControlInterface.Velocity
            inp.target_velocity = [v_top]
        else:
            inp.control_interface = self._rk.ControlInterface.Position
            inp.min_velocity = [0.0]
            inp.target_position = [target[0]]
            inp.target_velocity = [target[1]]
        traj = self._rk.Trajectory(1)
        try:
            self.otg.calculate(inp, traj)
        except self._rk.RuckigError:
            return None
        return traj

    def in_step_ok(self, traj: Trajectory, s: float, tau: float, s_end: float) -> bool:
        """The move respects the limits of the zones it enters within ``tau`` (entries, sub-samples);
        ``s_end`` is its position at ``tau``."""
        for k in range(self.zone(s) + 1, self.zone(s_end) + 1):
            t_in = traj.get_first_time_at_position(0, self.b[k])
            if t_in is not None and traj.at_time(t_in)[1][0] - self.w[k] > _TOL:
                return False
        for i in range(1, _SUBSTEPS):
            p, vv, _ = traj.at_time(tau * i / _SUBSTEPS)
            if vv[0] - self.w[self.zone(p[0])] > _TOL:
                return False
        return True

    def _moves(
        self, s: float, v: float, a: float
    ) -> Iterator[tuple[str, Trajectory | None, float, float | None]]:
        """Candidate moves, fastest first: (kind, trajectory, how long to follow it, its target position)."""
        c = self.zone(s)
        v_here = self.w[c]
        peak, horizon = self._horizon(v, a)
        # keep accelerating through rising limits: towards the highest limit within reach
        hi = bisect.bisect_right(self.b, s + horizon + v_here * self.dt)
        v_reach = max(self.w[c:hi], default=v_here)
        if v_reach > v_here:
            yield "go", self._calc(s, v, a, None, v_reach), self.dt, None
        yield "go", self._calc(s, v, a, None, v_here), self.dt, None
        # brake into the nearest lower zones (those a faster move would make binding) and the end
        targets = [(self.b[k], self.w[k]) for k in self._chain(c, s + 2.0 * horizon + v_here * self.dt)][:3]
        for target in [*targets, (self.length, 0.0)]:
            traj = self._calc(s, v, a, target, v_here)
            tau = min(self.dt, traj.duration) if traj is not None else self.dt
            yield "brake_into_zone", traj, tau, target[0]
        # the fallback: brake to the lowest binding limit without raising the peak (safe from a safe
        # state: it honours every binding zone and makes no other zone binding)
        _, _, limits = self.slack(s, v, a)
        yield "brake", self._calc(s, v, a, None, min([peak, v_here, *limits])), self.dt, None

    def step(self, s: float, v: float, a: float) -> tuple[str, float, float, float, float]:
        """One control cycle from (s, v, a): (kind, duration, s', v', a')."""
        best = None
        last = None
        for kind, traj, tau, land in self._moves(s, v, a):
            if traj is None:
                continue
            last = (kind, traj, tau)
            pos, vel, acc = traj.at_time(tau)
            p = reached = pos[0]
            vv, aa = vel[0], acc[0]
            if land is not None and tau >= traj.duration:
                p = land  # landed on the zone border: snap to it exactly
            if (
                p > self.length + _TOL
                or not self.safe(p, vv, aa)
                or not self.in_step_ok(traj, s, tau, reached)
            ):
                continue
            if kind == "go":
                return kind, tau, p, vv, aa  # the fastest move: take it when it is safe
            if best is None or (vv, p) > (best[3] + 1e-12, best[2]):
                best = (kind, tau, p, vv, aa)
        if best is None:  # numerically marginal: brake, which is safe by construction
            kind, traj, tau = last
            p, vv, aa = (x[0] for x in traj.at_time(tau))
            best = (kind, tau, p, vv, aa)
        return best


def ruckig_profile(case: ProfileCase, *, skip_cruise: bool = True) -> RuckigProfile:
    """Jerk-limited, time-efficient profile from rest to rest under the zone limits.

    Parameters
    ----------
    case : ProfileCase
    skip_cruise : bool
        Emit the cycles of steady cruising at once (module text: the same samples up to rounding);
        False asks Ruckig every cycle (for checks).

    Returns
    -------
    RuckigProfile
        Never above the limits by more than the numerical tolerance (reported as
        ``max_overspeed_mps``), starting and ending at rest at the path's ends.
    """
    loop = _Loop(case)
    dt, length = loop.dt, loop.length
    s = v = a = 0.0
    t = 0.0
    out = [(0.0, 0.0, 0.0, 0.0)]
    moves = {"go": 0, "brake_into_zone": 0, "brake": 0}
    cycle_us: list[float] = []
    cruises: list[np.ndarray] = []  # blocks of cruise samples, emitted at once (inserted below)
    at: list[int] = []  # where each block goes: after this many samples of ``out``
    cruised = 0
    max_cycles = int(20 * length / (0.05 * float(np.min(case.limit_mps))) / dt) + 10_000
    cycles = 0
    while cycles < max_cycles:
        m = loop.cruise(s, v, a) if skip_cruise else 0
        if m > 0:
            k = np.arange(1, m + 1, dtype=np.float64)
            cruises.append(np.column_stack([t + k * dt, s + k * (v * dt), np.full(m, v), np.zeros(m)]))
            at.append(len(out))
            t, s, a = t + m * dt, s + m * (v * dt), 0.0
            cycles += m
            cruised += m
            moves["go"] += m
        tick = time.perf_counter()
        kind, tau, s, v, a = loop.step(s, v, a)
        moves[kind] += 1
        t += tau
        out.append((t, s, v, a))
        cycle_us.append((time.perf_counter() - tick) * 1e6)
        cycles += 1
        if s >= length - 1e-9 and abs(v) <= 1e-9:
            break
    else:
        raise InputError(f"speed profile did not reach the end within {max_cycles} cycles: {case!r}")
    arr = np.array(out)
    if cruises:
        arr = np.insert(arr, np.repeat(at, [len(c) for c in cruises]), np.vstack(cruises), axis=0)
    if abs(arr[-1, 1] - length) > 1e-6 or abs(arr[-1, 2]) > 1e-6:
        raise InputError(f"speed profile ended at s = {arr[-1, 1]}, v = {arr[-1, 2]}: {case!r}")
    arr[-1, 1:] = (length, 0.0, 0.0)  # the last move lands on the end up to rounding
    limit = case.limit_at(arr[:, 1])
    over = float(max(0.0, np.max(arr[:, 2] - limit)))
    return RuckigProfile(
        case=case,
        t_s=arr[:, 0],
        s_m=arr[:, 1],
        v_mps=arr[:, 2],
        a_mps2=arr[:, 3],
        v_limit_mps=limit,
        time_s=float(arr[-1, 0]),
        max_overspeed_mps=over,
        statistics={
            "cycles": cycles,
            "cruise_cycles": cruised,
            "median_cycle_us": float(np.median(cycle_us)) if cycle_us else 0.0,
            "moves": moves,
        },
    )
