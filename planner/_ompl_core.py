"""OMPL 2.0.1 (nanobind bindings) over a cost grid: the only module of trav-stack that imports ompl
(:func:`planner._ompl.solve_ompl` loads it on its first call, so importing planner does not).

State spaces, in *planning units* (cell units divided by ``scale`` so that the space stays at most
:data:`MAX_EXTENT` units wide):

- ``"2d"``: ``RealVectorStateSpace(2)`` for skid-steer and omnidirectional vehicles (centre line);
- ``"turn_move_turn"``: ``SE2StateSpace`` for the same vehicles with a body (below);
- ``"reeds_shepp"`` / ``"dubins"``: SE(2) with the vehicle's minimum turning radius, for car-like ones.

The objective subclasses ``PathLengthOptimizationObjective`` and overrides ``motionCost`` with the
exact cell-cost integral of the motion (:class:`planner._traverse.CellCosts`) and ``stateCost``
with the cost of the state's cell. Measured traps of 2.0.1 it works around:

- ``StateCostIntegralObjective.stateCost`` overridden in Python is never called;
- ``setCostToGoHeuristic`` cannot be set from Python, and a plain ``OptimizationObjective`` has no
  cost-to-go (BIT* and the informed samplers then degrade to blind search). The path-length base
  brings goal-distance cost-to-go and the ellipse-informed sampler; both are admissible because the
  cheapest cell costs 1 per unit length;
- the path-length base's ``motionCostHeuristic`` calls the (overridden) ``motionCost``: a
  non-admissible "heuristic" that also stopped BIT* after its first solution, so the heuristics are
  overridden with the space's distance;
- PRM and PRM* deadlock with Python callbacks (their roadmap grows in a second thread); AORRTC
  crashes on spaces wider than ~200 units and ignores a custom cost;
  ``PlannerTerminationCondition(fn, period)`` with a Python fn can hang, so ``solve(seconds)`` (a
  C++ timer) is used.

A motion is valid when every cell it crosses or touches is traversable (straight motions exactly;
curves on chords of at most :data:`CURVE_STEP` cell whose sagitta ``step**2 / (8 R)`` is at most
:data:`CURVE_SAGITTA` cell).

With a footprint (:attr:`CellCosts.footprint`) the body is checked too:

- ``"turn_move_turn"`` (2-D vehicles with a body): SE(2) states (u, v, yaw), the yaw's weight in the
  distance 0 (so the distance is Euclidean, the goal state is reached at any yaw and the cost-to-go
  stays admissible). A state is valid when the body is free at its yaw; a motion a -> b turns on the
  spot at a from a's yaw to the segment's heading (the shorter way), drives the straight segment at
  that heading (forward only) and turns at b to b's yaw; a zero-length motion is a pure turn. Turns
  cost nothing and are not made at the start and the goal (their yaw is free: the first and last
  segments' headings). The bins a vertex's two turns sweep always hold those of the direct turn from
  the incoming to the outgoing heading (a continuous turn covers the shorter arc or at least half a
  circle, i.e. every bin; the sweeps are widened by 1e-9 rad against rounding), so the polyline of
  the positions is valid under the exact turn rule of :meth:`CellCosts.polyline`;
- SE(2) (cars): a state at its yaw; each chord of a curve over the yaw range between its ends,
  widened by the yaw a curve of radius R can add within one chord (``arc / (2 R)``); the masks are
  built with the chords' sagitta added (``plan`` passes :data:`CURVE_SAGITTA`).
"""

from __future__ import annotations

import itertools
import math
import time
from typing import Any

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

from perception import InputError

from ._ompl import CURVE_SAGITTA, CURVE_STEP, EXCLUDED_PLANNERS, MAX_EXTENT, PLANNERS, SPACES, OmplResult
from ._traverse import CellCosts

__all__ = ["solve"]

_CACHE_SIZE = 200_000
_COARSE_STEP = 4.0  # cells: curves are first screened on samples this far apart
_SHAVE = 1.0 - 1e-9
_TURN_WIDEN = 1e-9  # rad: turn sweeps of the turn-move-turn space (module text)


class _Validity(ob.StateValidityChecker):
    def __init__(self, si: ob.SpaceInformation, problem: _Problem) -> None:
        super().__init__(si)
        self._p = problem

    def isValid(self, state: ob.State) -> bool:
        return self._p.state_valid(state)


class _Motion(ob.MotionValidator):
    def __init__(self, si: ob.SpaceInformation, problem: _Problem) -> None:
        super().__init__(si)
        self._p = problem

    def checkMotion(self, a: ob.State, b: ob.State) -> bool:
        ok = math.isfinite(self._p.motion_cost(a, b))
        self._p.counts["motion_checks"] += 1
        self._p.counts["invalid_motions"] += not ok
        return ok


class _Objective(ob.PathLengthOptimizationObjective):
    def __init__(self, si: ob.SpaceInformation, problem: _Problem) -> None:
        super().__init__(si)
        self._p = problem

    def stateCost(self, s: ob.State) -> ob.Cost:
        return ob.Cost(self._p.state_cost(s))

    def motionCost(self, a: ob.State, b: ob.State) -> ob.Cost:
        return ob.Cost(self._p.motion_cost(a, b))

    def motionCostHeuristic(self, a: ob.State, b: ob.State) -> ob.Cost:
        return ob.Cost(self._p.distance(a, b))

    def motionCostBestEstimate(self, a: ob.State, b: ob.State) -> ob.Cost:
        return ob.Cost(self._p.distance(a, b))


class _Problem:
    """Space, validity, objective and caches of one planning query (planning units inside OMPL)."""

    def __init__(
        self,
        costs: CellCosts,
        space: str,
        turning_radius_cells: float,
        bounds: tuple[float, float, float, float] | None = None,
        endpoints: tuple[tuple[float, float], ...] = (),
    ) -> None:
        h, w = costs.shape
        u_lo, v_lo, u_hi, v_hi = bounds if bounds is not None else (0.0, 0.0, float(w), float(h))
        u_hi, v_hi = min(u_hi, float(w)), min(v_hi, float(h))
        self.costs = costs
        self.scale = max(1.0, max(u_hi - u_lo, v_hi - v_lo) / MAX_EXTENT)  # cell units per planning unit
        self.kind = space
        self.curve_step = min(CURVE_STEP, math.sqrt(8.0 * max(turning_radius_cells, 1e-6) * CURVE_SAGITTA))
        self.radius_cells = turning_radius_cells
        self.fp = costs.footprint
        if space == "turn_move_turn" and self.fp is None:
            raise InputError("the turn_move_turn space needs a footprint (CellCosts(..., footprint=masks))")
        if space == "2d" and self.fp is not None:
            raise InputError("a 2-D vehicle with a footprint plans in the turn_move_turn space, not '2d'")
        # turn-move-turn: the start and goal (cell units), where the yaw is free and no turn is made
        self._ends = {(round(p[0], 9), round(p[1], 9)) for p in (endpoints or ())}
        if space == "2d":
            self.space = ob.RealVectorStateSpace(2)
        elif space == "turn_move_turn":
            self.space = ob.SE2StateSpace()
            self.space.setSubspaceWeight(1, 0.0)  # the yaw does not count in the distance
        elif space == "reeds_shepp":
            self.space = ob.ReedsSheppStateSpace(turning_radius_cells / self.scale)
        else:
            self.space = ob.DubinsStateSpace(turning_radius_cells / self.scale, False)
        rv = ob.RealVectorBounds(2)
        # keep states strictly inside the grid: u = W maps to column W, outside
        rv.setLow(0, max(u_lo, 0.0) / self.scale)
        rv.setLow(1, max(v_lo, 0.0) / self.scale)
        rv.setHigh(0, u_hi / self.scale * (1.0 - 1e-12))
        rv.setHigh(1, v_hi / self.scale * (1.0 - 1e-12))
        self.space.setBounds(rv)
        self.si = ob.SpaceInformation(self.space)
        self._validity = _Validity(self.si, self)
        self._motion = _Motion(self.si, self)
        self.si.setStateValidityChecker(self._validity)
        self.si.setMotionValidator(self._motion)
        self.si.setup()
        self.objective = _Objective(self.si, self)
        self._out = self.space.allocState()  # scratch state for interpolation
        self.counts = {"state_checks": 0, "motion_checks": 0, "invalid_motions": 0, "cost_evaluations": 0}
        self._cache: dict[tuple[float, ...], float] = {}

    def close(self) -> None:
        """Break the reference cycles through OMPL (callback -> problem -> space information ->
        callback) so that everything is freed; the problem cannot plan afterwards."""
        for cb in (self._validity, self._motion, self.objective):
            cb._p = None
        self._cache.clear()

    # -- states -----------------------------------------------------------------------------
    def make_state(self, u: float, v: float, yaw: float) -> ob.State:
        s = self.space.allocState()
        if self.kind == "2d":
            s[0], s[1] = u / self.scale, v / self.scale
        else:
            s.setXY(u / self.scale, v / self.scale)
            s.setYaw((yaw + math.pi) % (2.0 * math.pi) - math.pi)  # SO(2) bounds exclude +pi
        return s

    def _key(self, s: ob.State) -> tuple[float, ...]:
        if self.kind == "2d":
            return (s[0], s[1])
        return (s.getX(), s.getY(), s.getYaw())

    def _is_end(self, u: float, v: float) -> bool:
        """(u, v), cell units, is the start's or the goal's position (turn-move-turn: free yaw)."""
        return (round(u, 9), round(v, 9)) in self._ends

    def _turn_ok(self, u: float, v: float, yaw0: float, yaw1: float) -> bool:
        """Turn-move-turn: the body can turn on the spot at (u, v), cell units, from ``yaw0`` to
        ``yaw1`` (rad, the shorter way); always at the start and the goal, where no turn is made."""
        return self._is_end(u, v) or self.fp.turn_free(u, v, yaw0, yaw1, _TURN_WIDEN)

    def state_valid(self, s: ob.State) -> bool:
        self.counts["state_checks"] += 1
        k = self._key(s)
        u, v = k[0] * self.scale, k[1] * self.scale
        if self.kind == "turn_move_turn":  # scalar lookups (this callback is the hottest)
            if self.costs.cell_bad(math.floor(v), math.floor(u)):
                return False
            if self._is_end(u, v):
                return self.fp.point_turn_free(u, v, every=False)  # free yaw: some heading must fit
            return self.fp.turn_free(u, v, k[2], k[2])  # a turn of 0: the bin of the yaw
        if not self.costs.point_valid(np.array([[u, v]]))[0]:
            return False
        if self.fp is None:
            return True
        return bool(self.fp.points_free(np.array([[u, v]]), self.fp.bits[self.fp.bin_of(k[2])])[0])

    def state_cost(self, s: ob.State) -> float:
        k = self._key(s)
        u, v = k[0] * self.scale, k[1] * self.scale
        return float(self.costs.cell_cost(np.array([math.floor(v)]), np.array([math.floor(u)]))[0])

    def distance(self, a: ob.State, b: ob.State) -> float:
        """Admissible cost heuristic: the space's distance (cost >= 1 per unit), shaved by 1e-9."""
        if self.kind == "2d":
            return math.hypot(a[0] - b[0], a[1] - b[1]) * _SHAVE
        if self.kind == "turn_move_turn":
            return math.hypot(a.getX() - b.getX(), a.getY() - b.getY()) * _SHAVE
        return self.si.distance(a, b) * _SHAVE

    # -- motions ----------------------------------------------------------------------------
    def curve(self, a: ob.State, b: ob.State, step: float | None = None, with_yaw: bool = True) -> np.ndarray:
        """Points of the motion a -> b, (n, 3) cell units and yaw (or (n, 2) without).

        Samples are evenly spaced along the curve, at most ``step`` cells apart; a Reeds-Shepp cusp
        (reversal) that falls between two samples is inserted exactly, so that no chord spans one.
        """
        ka, kb = self._key(a), self._key(b)
        if self.kind in ("2d", "turn_move_turn"):
            return np.array([[ka[0], ka[1], 0.0], [kb[0], kb[1], 0.0]]) * (self.scale, self.scale, 1.0)
        length = self.si.distance(a, b)
        n = max(2, math.ceil(length * self.scale / (step or self.curve_step)) + 1)
        out = self._out
        pts = np.empty((n, 3))
        for k in range(n):  # the spaces interpolate by fraction of arc length
            self.space.interpolate(a, b, k / (n - 1), out)
            pts[k] = (out.getX(), out.getY(), out.getYaw())
        if self.kind == "reeds_shepp" and length > 0:
            # without a cusp a chord is at least 0.996 of its arc (arcs of <= 0.3 rad)
            chord = np.hypot(*np.diff(pts[:, :2], axis=0).T)
            folded = np.flatnonzero(chord < 0.99 * length / (n - 1))
            found = [(k, self._cusp(a, b, k / (n - 1), (k + 1) / (n - 1))) for k in folded]
            found = [(k, c) for k, c in found if c is not None]
            if found:
                pts = np.insert(pts, [k + 1 for k, _ in found], [c for _, c in found], axis=0)
        pts = pts * (self.scale, self.scale, 1.0)
        return pts if with_yaw else pts[:, :2]

    def _cusp(self, a: ob.State, b: ob.State, t0: float, t1: float) -> tuple[float, float, float] | None:
        """The reversal of the motion between fractions t0 and t1 (None when there is none), by
        bisection on the direction of travel relative to the heading."""
        out = self._out
        eps = 1e-9

        def forward(t: float) -> bool:
            self.space.interpolate(a, b, t, out)
            x, y, yaw = out.getX(), out.getY(), out.getYaw()
            self.space.interpolate(a, b, min(t + eps, 1.0), out)
            return (out.getX() - x) * math.cos(yaw) + (out.getY() - y) * math.sin(yaw) >= 0.0

        lo, hi = t0, max(t1 - eps, t0)
        first = forward(lo)
        if forward(hi) == first:
            return None
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if forward(mid) == first:
                lo = mid
            else:
                hi = mid
        self.space.interpolate(a, b, hi, out)
        return out.getX(), out.getY(), out.getYaw()

    def motion_cost(self, a: ob.State, b: ob.State) -> float:
        """Exact cost of a motion, planning units (inf when invalid); cached."""
        key = self._key(a) + self._key(b)
        c = self._cache.get(key)
        if c is not None:
            return c
        self.counts["cost_evaluations"] += 1
        if self.kind == "2d":
            c = self.costs.segment(*(x * self.scale for x in key))
        elif self.kind == "turn_move_turn":
            c = self._turn_move_turn(key)
        elif not self.costs.point_valid(self.curve(a, b, _COARSE_STEP, with_yaw=False)).all():
            c = math.inf  # a coarse sample already lies in an invalid cell
        else:
            pts = self.curve(a, b)
            # the yaw a curve of radius R can add within one chord (an arc of at most curve_step)
            widen = 0.5 * self.curve_step / self.radius_cells if self.fp is not None else 0.0
            seg_cost, ok = self.costs.segments(
                pts[:-1, :2], pts[1:, :2], yaw0=pts[:-1, 2], yaw1=pts[1:, 2], widen_rad=widen
            )
            # chords are shorter than their arcs: charge each chord's mean cost over its arc, so that
            # the cost never drops below the curve length (BIT* crashes on a heuristic above the cost)
            chord = np.hypot(*(pts[1:, :2] - pts[:-1, :2]).T)
            arc = self.si.distance(a, b) * self.scale / max(len(chord), 1)
            c = float(np.sum(seg_cost * (arc / np.maximum(chord, 1e-12)))) if ok.all() else math.inf
        c /= self.scale
        if len(self._cache) >= _CACHE_SIZE:
            self._cache.clear()
        self._cache[key] = c
        return c

    def _turn_move_turn(self, key: tuple[float, ...]) -> float:
        """Cost, cell units, of the motion (u0, v0, yaw0) -> (u1, v1, yaw1) (positions in planning
        units): turn at the start to the segment's heading, the segment at that heading, turn at the
        end to yaw1; a pure turn when the positions coincide (inf when invalid, module text)."""
        u0, v0, y0, u1, v1, y1 = key
        u0, v0, u1, v1 = u0 * self.scale, v0 * self.scale, u1 * self.scale, v1 * self.scale
        du, dv = u1 - u0, v1 - v0
        if du == 0.0 and dv == 0.0:
            return 0.0 if self._turn_ok(u0, v0, y0, y1) else math.inf
        phi = math.atan2(dv, du)
        if not (self._turn_ok(u0, v0, y0, phi) and self._turn_ok(u1, v1, phi, y1)):
            return math.inf
        return self.costs.segment(u0, v0, u1, v1)

    def pose_cost(self, a: np.ndarray, b: np.ndarray) -> float:
        """Exact cost of the motion between poses (u, v, yaw) in cell units (inf when invalid)."""
        return self.motion_cost(self.make_state(*a), self.make_state(*b)) * self.scale

    def dense_poses(self, vertices: np.ndarray) -> np.ndarray:
        """Poses (u, v, yaw) along the motions between vertices, (K, 3) cell units and rad."""
        return self.dense_path([self.make_state(*p) for p in np.asarray(vertices, dtype=np.float64)])

    def dense_path(self, states: list[ob.State]) -> np.ndarray:
        """The solution as (K, 3) cell-unit points (u, v, yaw); curved motions sampled on chords."""
        if self.kind in ("2d", "turn_move_turn"):
            pts = np.array([self._key(s)[:2] for s in states]) * self.scale
            return np.column_stack([pts, np.zeros(len(pts))])
        last = np.array([self._key(states[-1])]) * (self.scale, self.scale, 1.0)
        return np.vstack([*(self.curve(a, b)[:-1] for a, b in itertools.pairwise(states)), last])


def _seed_ompl(seed: int) -> None:
    """Seed OMPL's seed generator; RNGs created afterwards (this query's) are deterministic."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # setSeed logs an error once any RNG exists; it still reseeds
    try:
        ou.RNG.setSeed(int(seed))
    finally:
        ou.setLogLevel(level)


def _make_planner(name: str, si: ob.SpaceInformation) -> ob.Planner:
    key = name.lower()
    if key in EXCLUDED_PLANNERS:
        raise InputError(f"planner '{name}' is not supported: {EXCLUDED_PLANNERS[key]}")
    if key not in PLANNERS:
        raise InputError(f"unknown planner '{name}' (choose one of {', '.join(sorted(PLANNERS))})")
    return getattr(og, PLANNERS[key])(si)


def solve(
    costs: CellCosts,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    *,
    space: str = "2d",
    turning_radius_cells: float = 0.0,
    planner: str = "bitstar",
    time_limit_s: float = 1.0,
    seed: int = 1,
    bounds: tuple[float, float, float, float] | None = None,
    cost_threshold: float | None = None,
) -> tuple[OmplResult, _Problem]:
    """Plan from ``start`` to ``goal`` (cell units u, v and yaw rad) with one OMPL planner (with the
    body when ``costs`` has a footprint, module text: 2-D vehicles then plan in ``"turn_move_turn"``,
    where the start's and the goal's yaw are free).

    ``bounds`` (u_lo, v_lo, u_hi, v_hi), cell units, restrict the sampled region (default: the grid).
    ``cost_threshold`` (cost x cell units) is the objective's cost threshold: an optimising planner
    stops as soon as its path costs less (OMPL's ``setCostThreshold``); None (default) lets it run
    until ``time_limit_s``.

    Returns
    -------
    OmplResult
    problem : the query's space and exact motion costs (used by the post-processing of curves).
    """
    if space not in SPACES:
        raise InputError(f"state space must be one of {SPACES}, got {space!r}")
    _seed_ompl(seed)
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_ERROR)
    prob = None
    try:
        prob = _Problem(costs, space, turning_radius_cells, bounds, (start[:2], goal[:2]))
        pdef = ob.ProblemDefinition(prob.si)
        pdef.setStartAndGoalStates(prob.make_state(*start), prob.make_state(*goal))
        if cost_threshold is not None:
            prob.objective.setCostThreshold(ob.Cost(float(cost_threshold) / prob.scale))
        pdef.setOptimizationObjective(prob.objective)
        pl = _make_planner(planner, prob.si)
        pl.setProblemDefinition(pdef)
        pl.setup()
        t0 = time.perf_counter()
        status = pl.solve(float(time_limit_s))
        solve_time = time.perf_counter() - t0
        solved = bool(pdef.hasExactSolution())
        stats: dict[str, Any] = {
            "ompl_planner": pl.getName(),
            "state_space": space,
            "seed": int(seed),
            "time_limit_s": float(time_limit_s),
            "solve_time_s": solve_time,
            "planning_units_per_cell": 1.0 / prob.scale,
            **prob.counts,
        }
        if cost_threshold is not None:
            stats["cost_threshold_cells"] = float(cost_threshold)
        if hasattr(pl, "numIterations"):
            stats["iterations"] = int(pl.numIterations())
        if hasattr(pl, "numBatches"):
            stats["batches"] = int(pl.numBatches())
        if not solved:
            empty = OmplResult(
                solved=False,
                vertices=np.zeros((0, 3)),
                cost=math.inf,
                status=status.asString(),
                statistics=stats,
            )
            return empty, prob
        states = list(pdef.getSolutionPath().getStates())
        verts = np.array([prob._key(s) for s in states], dtype=np.float64)
        if space == "2d":
            verts = np.column_stack([verts, np.zeros(len(verts))])
        verts[:, :2] *= prob.scale
        cost = sum(prob.motion_cost(a, b) for a, b in itertools.pairwise(states)) * prob.scale
        return OmplResult(
            solved=True, vertices=verts, cost=cost, status=status.asString(), statistics=stats
        ), prob
    except BaseException:
        if prob is not None:
            prob.close()  # the caller never gets it: break the cycles through OMPL now
        raise
    finally:
        ou.setLogLevel(level)
