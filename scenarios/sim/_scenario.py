"""Scenario files: a world, vehicles, a sensor rig, a trajectory (in one or more passes), start and goal,
and expectations, read from TOML and validated on load (see ``docs/simulation.md`` for every key).

Errors name the key: ``scenario forest.toml: key 'world.objects[2].height_m' must be > 0, got -1``
(array indices 0-based). Built-in scenarios live in ``scenarios/data/scenarios/<name>.toml``.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from costmap import ParamTables, StackParams, param_tables
from perception import AnalysisParams, ConfigError, Vehicle, load_vehicle

from ._lidar import LIDAR_PRESETS
from ._objects import OBJECT_TYPES
from ._rig import RigSpec
from ._schema import param, parse
from ._terrain import TERRAIN_TYPES
from ._trajectory import TrajectorySpec
from ._truth import TruthParams
from ._world import World, WorldSpec, build_world

__all__ = [
    "MAX_PLAN_YAW_DEG",
    "MAX_SCENARIO_SEED",
    "EvalSpec",
    "Expectations",
    "PassSpec",
    "PlanSpec",
    "Region",
    "Scenario",
    "load_scenario",
    "scenario_from_text",
    "scenario_names",
]


@dataclass(frozen=True)
class Region:
    """A region to avoid: an axis-aligned box ``[x0, y0, x1, y1]`` or a polygon, m."""

    name: str = param("")
    box_m: tuple[float, ...] | None = param(None, length=4)
    polygon_m: tuple[tuple[float, ...], ...] | None = param(None, min_length=3, inner=2)

    def _check(self) -> list[tuple[str, str]]:
        if (self.box_m is None) == (self.polygon_m is None):
            return [("box_m", "or 'polygon_m' must be given (exactly one of them)")]
        if self.box_m is not None and not (self.box_m[0] < self.box_m[2] and self.box_m[1] < self.box_m[3]):
            return [("box_m", "must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1")]
        return []

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) points, m -> (N,) bool inside."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self.box_m is not None:
            x0, y0, x1, y1 = self.box_m
            return (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        from matplotlib.path import Path as MplPath

        return MplPath(np.asarray(self.polygon_m)).contains_points(p)


@dataclass(frozen=True)
class Expectations:
    """What the regression suite checks (``[expect]``; ``[expect.by_vehicle.<name>]`` overrides keys).

    ``None`` means "not checked".
    """

    path_exists: bool | None = param(None)
    max_traversal_time_s: float | None = param(None, gt=0)
    min_traversability: float | None = param(None, ge=0, le=1, doc="lowest T allowed on the path")
    max_safety_violations: int = param(0, ge=0)
    max_over_true_limit_mps: float | None = param(
        0.15, ge=0, doc="largest speed above the limit the true terrain gives, m/s"
    )
    lethal_recall_min: float | None = param(0.98, ge=0, le=1)
    false_lethal_max: float | None = param(0.05, ge=0, le=1)
    t_mae_max: float | None = param(None, ge=0)
    slope_mae_max_deg: float | None = param(None, ge=0)
    avoid: tuple[Region, ...] = param(())


@dataclass(frozen=True)
class PassSpec:
    """A later pass over a changed world (``[[passes]]``): what changed, then the trajectory."""

    trajectory: TrajectorySpec = field()
    remove: tuple[str, ...] = param((), doc="ids of terrain pieces and objects that are gone")
    terrain: tuple[Any, ...] = param((), registry=TERRAIN_TYPES)
    objects: tuple[Any, ...] = param((), registry=OBJECT_TYPES)
    gap_s: float = param(60.0, ge=0, doc="time between the end of the previous pass and this one, s")


#: Largest |yaw| of ``[plan]`` start and goal, degrees: 100 turns (``planner._validate.MAX_YAW_RAD``).
MAX_PLAN_YAW_DEG = 36000.0

#: Largest scenario seed: the first planning seed is the scenario's seed + 1, and planning seeds go
#: up to 2^32 - 1 (``planner._validate.MAX_SEED``).
MAX_SCENARIO_SEED = 2**32 - 2


@dataclass(frozen=True)
class PlanSpec:
    """Start and goal poses ``[x, y, yaw_deg]``, m and degrees (|yaw| <= 36000: 100 turns)."""

    start: tuple[float, ...] = param(length=3)
    goal: tuple[float, ...] = param(length=3)

    def _check(self) -> list[tuple[str, str]]:
        for name in ("start", "goal"):
            if abs(getattr(self, name)[2]) > MAX_PLAN_YAW_DEG:
                return [(name, f"must have a yaw within +-{MAX_PLAN_YAW_DEG:g} degrees (100 turns)")]
        return []


@dataclass(frozen=True)
class EvalSpec:
    """How ``trav eval`` runs the perception (``[eval]``)."""

    voxel_m: float = param(0.1, gt=0.01, le=1.0)
    classes: str = param("truth", choices=("truth", "none"), doc="per-point classes given to the analysis")
    tolerance_m: float = param(
        0.2, ge=0, doc="lethal cells this close match (the analysis' step_sample_m), m"
    )
    surface_tolerance_m: float = param(0.15, gt=0, doc="a point this close to the true surface saw it")


@dataclass(frozen=True)
class _Head:
    name: str = param()
    description: str = param("")
    seed: int = param(0, ge=0, doc="the world's, the sensors' and (plus 1) the first planning seed")
    vehicles: tuple[str, ...] = param(("rover",), min_length=1)
    slow: bool = param(False, doc="too long for the default test suite")

    def _check(self) -> list[tuple[str, str]]:
        if self.seed > MAX_SCENARIO_SEED:
            return [
                (
                    "seed",
                    f"must be at most {MAX_SCENARIO_SEED} (the first planning seed, the scenario seed "
                    f"+ 1, must be at most {MAX_SCENARIO_SEED + 1})",
                )
            ]
        return []


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario. ``passes[0]`` is the ``[trajectory]`` over the base world."""

    name: str
    description: str
    seed: int
    vehicles: tuple[Vehicle, ...]
    world: WorldSpec
    rig: RigSpec
    passes: tuple[PassSpec, ...]
    plan: PlanSpec | None
    expect: Expectations
    by_vehicle: Mapping[str, Mapping[str, Any]]
    truth: TruthParams
    eval: EvalSpec
    slow: bool = False
    source: str = ""
    base_dir: Path | None = None
    text: str = field(default="", repr=False)
    params: ParamTables = field(default_factory=ParamTables)

    def grid_geometry(self, resolution_m: float) -> tuple[np.ndarray, tuple[int, int]]:
        """The world's grid at ``resolution_m``: its origin (2,) m and its shape (H, W), covering the
        world (the truth's, the run's and the evaluation's grids)."""
        origin = np.asarray(self.world.origin_m, dtype=np.float64)
        w, h = (int(np.ceil(size / resolution_m - 1e-9)) for size in self.world.size_m)
        return origin, (h, w)

    def stack_params(self, overrides: ParamTables | None = None) -> StackParams:
        """The analysis and cost-grid parameters of this scenario: the defaults with ``voxel_m`` from
        ``[eval]``, then its ``[analysis]`` and ``[costmap]`` keys, then those of ``overrides``
        (``--params FILE.toml``), validated.

        Raises
        ------
        ConfigError
            A value out of range, naming its source and key.
        """
        base = StackParams(analysis=AnalysisParams(voxel_m=self.eval.voxel_m))
        return self.params.then(overrides).apply(base)

    def vehicle(self, name: str | None = None) -> Vehicle:
        """The scenario's vehicle called ``name`` (default: the first); a preset or file otherwise."""
        if name is None:
            return self.vehicles[0]
        for v in self.vehicles:
            if v.name == name:
                return v
        return load_vehicle(name)

    def first_pass(self, *, spacing_m: float | None = None) -> Scenario:
        """This scenario with its first pass only (the base world), its scans every ``spacing_m`` m
        along the waypoints (default: the trajectory's own spacing): a denser or sparser drive, as
        the benchmarks of a moving sensor use.

        Raises
        ------
        ConfigError
            ``spacing_m`` not > 0, too many scans, or a first pass given as ``poses`` (no waypoints
            to space).
        """
        tr = self.passes[0].trajectory
        if spacing_m is not None:
            if tr.waypoints_m is None:
                raise ConfigError(f"scenario {self.name!r}: its first pass has poses, not waypoints to space")
            if not spacing_m > 0:
                raise ConfigError(f"spacing_m must be > 0, got {spacing_m}")
            tr = replace(tr, spacing_m=float(spacing_m))
            for key, why in tr._check():
                raise ConfigError(f"scenario {self.name!r}: trajectory {key} {spacing_m:g} m {why}")
        return replace(self, passes=(replace(self.passes[0], trajectory=tr),))

    def expectations_for(self, vehicle: str) -> Expectations:
        """``[expect]`` with the vehicle's overrides."""
        return replace(self.expect, **self.by_vehicle.get(vehicle, {}))

    def pass_layout(self, index: int) -> tuple[list[tuple[int, Any]], list[tuple[int, Any]]]:
        """Keyed terrain pieces and objects of the world during pass ``index``."""
        terrain = list(enumerate(self.world.terrain))
        objects = list(enumerate(self.world.objects))
        for p, ps in enumerate(self.passes[1 : index + 1], start=1):
            terrain = [(k, t) for k, t in terrain if not t.id or t.id not in ps.remove]
            objects = [(k, o) for k, o in objects if not o.id or o.id not in ps.remove]
            terrain += [(1000 * p + i, t) for i, t in enumerate(ps.terrain)]
            objects += [(1000 * p + i, o) for i, o in enumerate(ps.objects)]
        return terrain, objects

    def build_world(self, pass_index: int = -1) -> World:
        """The world during a pass (default: the last one, the final state)."""
        index = pass_index % len(self.passes)
        terrain, objects = self.pass_layout(index)
        return build_world(self.world, seed=self.seed, terrain=terrain, objects=objects)


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    root = resources.files("scenarios") / "data" / "scenarios"
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def _lidar_table(sensors: Any, src: str) -> Any:
    """Resolve ``sensors.lidar.preset`` into the full table of the preset plus overrides."""
    if (
        not isinstance(sensors, Mapping)
        or "lidar" not in sensors
        or not isinstance(sensors["lidar"], Mapping)
    ):
        return sensors
    table = dict(sensors["lidar"])
    preset = table.pop("preset", "OS1-64")
    if preset not in LIDAR_PRESETS:
        raise ConfigError(
            f"{src}: key 'sensors.lidar.preset' must be one of {', '.join(LIDAR_PRESETS)}, got {preset!r}"
        )
    return {**sensors, "lidar": {**asdict(LIDAR_PRESETS[preset]), **table}}


def _check_inside(points: np.ndarray, world: WorldSpec, key: str, src: str) -> None:
    x0, y0 = world.origin_m
    x1, y1 = x0 + world.size_m[0], y0 + world.size_m[1]
    for i, (x, y) in enumerate(np.asarray(points)[:, :2]):
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise ConfigError(
                f"{src}: key '{key}[{i}]' = [{x:g}, {y:g}] lies outside the world [{x0:g}..{x1:g}] x [{y0:g}..{y1:g}]"
            )


_TOP = (
    "scenario",
    "world",
    "sensors",
    "trajectory",
    "passes",
    "plan",
    "expect",
    "truth",
    "eval",
    "analysis",
    "costmap",
)


def scenario_from_text(text: str, *, source: str = "scenario", base_dir: Path | None = None) -> Scenario:
    """Parse and validate scenario TOML text; ``source`` starts every error message."""
    src = source
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None
    unknown = sorted(set(data) - set(_TOP))
    if unknown:
        raise ConfigError(f"{src}: unknown key '{unknown[0]}' (known tables: {', '.join(_TOP)})")
    for key in ("scenario", "world", "trajectory"):
        if key not in data:
            raise ConfigError(f"{src}: missing required table '[{key}]'")
    head = parse(_Head, data["scenario"], "scenario", src)
    world = parse(WorldSpec, data["world"], "world", src)
    rig = parse(RigSpec, _lidar_table(data.get("sensors", {}), src), "sensors", src)
    passes = [PassSpec(parse(TrajectorySpec, data["trajectory"], "trajectory", src))]
    raw_passes = data.get("passes", [])
    if not isinstance(raw_passes, list):
        raise ConfigError(f"{src}: key 'passes' must be an array of tables ([[passes]])")
    passes += [parse(PassSpec, t, f"passes[{i}]", src) for i, t in enumerate(raw_passes)]
    ids = {x.id for x in (*world.terrain, *world.objects) if x.id}
    for i, ps in enumerate(passes[1:]):
        for j, rid in enumerate(ps.remove):
            if rid not in ids:
                raise ConfigError(
                    f"{src}: key 'passes[{i}].remove[{j}]' names no terrain piece or object id, got {rid!r}"
                )
        ids |= {x.id for x in (*ps.terrain, *ps.objects) if x.id}
    for i, ps in enumerate(passes):
        key = "trajectory" if i == 0 else f"passes[{i - 1}].trajectory"
        tr = ps.trajectory
        pts = np.asarray(tr.waypoints_m if tr.waypoints_m is not None else tr.poses)
        _check_inside(pts, world, f"{key}.{'waypoints_m' if tr.waypoints_m is not None else 'poses'}", src)
    plan = parse(PlanSpec, data["plan"], "plan", src) if "plan" in data else None
    if plan is not None:
        _check_inside(np.array([plan.start, plan.goal]), world, "plan.start/goal", src)
    raw_expect = data.get("expect", {})
    expect = parse(Expectations, raw_expect, "expect", src, skip=("by_vehicle",))
    vehicles = []
    for i, name in enumerate(head.vehicles):
        path = Path(name)
        if path.suffix and base_dir is not None and not path.is_absolute():
            path = base_dir / path
        try:
            vehicles.append(load_vehicle(path if path.suffix else name))
        except ConfigError as exc:
            raise ConfigError(f"{src}: key 'scenario.vehicles[{i}]': {exc}") from None
    names = [v.name for v in vehicles]
    by_vehicle: dict[str, Mapping[str, Any]] = {}
    raw_by = raw_expect.get("by_vehicle", {}) if isinstance(raw_expect, Mapping) else {}
    if not isinstance(raw_by, Mapping):
        raise ConfigError(f"{src}: key 'expect.by_vehicle' must be a table of vehicle name -> table")
    for vname, table in raw_by.items():
        if vname not in names:
            raise ConfigError(
                f"{src}: key 'expect.by_vehicle.{vname}' is not a vehicle of the scenario ({', '.join(names)})"
            )
        parsed = parse(Expectations, table, f"expect.by_vehicle.{vname}", src)
        by_vehicle[vname] = MappingProxyType({k: getattr(parsed, k) for k in table})
    evals = parse(EvalSpec, data.get("eval", {}), "eval", src)
    tables = param_tables({k: data[k] for k in ("analysis", "costmap") if k in data}, source=src)
    voxel = tables.analysis.get("voxel_m")
    if voxel is not None and "voxel_m" in data.get("eval", {}) and voxel != evals.voxel_m:
        raise ConfigError(
            f"{src}: key 'analysis.voxel_m' ({voxel:g}) and key 'eval.voxel_m' ({evals.voxel_m:g}) "
            "differ; give one of them"
        )
    if voxel is not None:
        evals = replace(evals, voxel_m=voxel)
    scenario = Scenario(
        name=head.name,
        description=head.description,
        seed=head.seed,
        vehicles=tuple(vehicles),
        world=world,
        rig=rig,
        passes=tuple(passes),
        plan=plan,
        expect=expect,
        by_vehicle=MappingProxyType(by_vehicle),
        truth=parse(TruthParams, data.get("truth", {}), "truth", src),
        eval=evals,
        slow=head.slow,
        source=src,
        base_dir=base_dir,
        text=text,
        params=tables,
    )
    scenario.stack_params()  # values out of range are named on load
    return scenario


def load_scenario(spec: str | Path | Scenario) -> Scenario:
    """Load a built-in scenario by name, or a scenario TOML file (a :class:`Scenario` passes through).

    Raises
    ------
    ConfigError
        Unknown name, unreadable file, or a bad key (named in the message).
    """
    if isinstance(spec, Scenario):
        return spec
    text = str(spec)
    path = Path(text)
    if not path.suffix and text in scenario_names():
        ref = resources.files("scenarios") / "data" / "scenarios" / f"{text}.toml"
        return scenario_from_text(ref.read_text(), source=f"scenario {text}.toml")
    if not path.is_file():
        raise ConfigError(
            f"scenario {text!r} is neither a built-in scenario ({', '.join(scenario_names())}) nor an existing TOML file"
        )
    try:
        body = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"scenario {path}: cannot read ({exc})") from None
    return scenario_from_text(body, source=f"scenario {path.name}", base_dir=path.parent)
