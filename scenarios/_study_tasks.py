"""The runs of a study: one :class:`StudyTask` per scenario x seed x vehicle variant, and its rows.

A task carries everything a worker process (or a Ray node) needs, as plain picklable values: the
scenario as given (a built-in name or a TOML path) with the SHA-256 of its text, the scenario seed,
the vehicle as its TOML text (:meth:`perception.Vehicle.to_toml`: a vehicle file or a swept variant
reaches the worker whole, it is never looked up again by name), the swept settings and the frozen
:class:`RunParams`. :func:`task_config` is what identifies a run (everything but where its files
go); :func:`task_key` hashes it, so a resumed study recognises a finished run and a changed
configuration is never taken for one.

:func:`run_task` runs a task (:func:`run_scenario` without files, unless the task has an
``out_dir``) and returns its tidy rows: one for the whole path (``terrain = "all"``) and one per
true terrain class it crossed (:func:`terrain_speeds`), each with the run's own figures.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import time
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from perception import (
    ConfigError,
    InputError,
    Vehicle,
    atomic_outputs,
    load_vehicle,
    vehicle_from_mapping,
)
from planner import check_planning_seeds

from ._by_terrain import ALL_TERRAIN, TERRAIN_FIELDS
from ._run import RunParams, run_scenario
from ._sweep import vehicle_variants
from .sim._scenario import MAX_SCENARIO_SEED, Scenario, load_scenario

__all__ = [
    "RUN_COLUMNS",
    "StudyTask",
    "check_plan_seeds",
    "run_task",
    "scenario_sha256",
    "staged_folder",
    "study_task",
    "study_tasks",
    "task_config",
    "task_key",
]

#: The run's own figures, repeated on each of its rows.
RUN_COLUMNS = (
    "status",
    "path_found",
    "reason",
    "cost",
    "optimum_time_s",
    "profile_time_ratio",
    "min_traversability",
    "min_traversability_true",
    "max_over_true_limit_mps",
    "over_true_limit_m",
    "safety_violations",
    "body_outside_m",
    "lethal_recall",
    "false_lethal_rate",
    "expectations_ok",
    "failures",
    "wall_s",
)

_PROFILE_SAMPLES = 200  # per path, for the speed-vs-T plot


def scenario_sha256(sc: Scenario) -> str:
    """SHA-256 (hex) of the scenario's TOML text: an edited scenario has another."""
    return hashlib.sha256(sc.text.encode()).hexdigest()


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True, kw_only=True)
class StudyTask:
    """One run of a study (picklable plain values; build it with :func:`study_task`).

    Attributes
    ----------
    scenario : str
        Built-in name or TOML path.
    scenario_sha256 : str
        SHA-256 of the scenario's text when the task was made (a worker refuses another text).
    seed : int
        Scenario seed: the world's random terrain and textures, the sensors' noise and (plus 1) the
        first planning seed.
    vehicle_toml : str
        The vehicle, as TOML text.
    settings : tuple of (str, value)
        The swept keys and their values in this run (empty without a sweep).
    params : RunParams
    out_dir : str or None
        Where the run's files go (None: none written). Not part of the configuration.
    """

    scenario: str
    scenario_sha256: str
    seed: int
    vehicle_toml: str
    settings: tuple[tuple[str, Any], ...] = ()
    params: RunParams = field(default_factory=RunParams)
    out_dir: str | None = None

    @property
    def vehicle(self) -> Vehicle:
        """The vehicle, read back from its TOML text."""
        return vehicle_from_mapping(tomllib.loads(self.vehicle_toml), source="study task vehicle")

    @property
    def vehicle_name(self) -> str:
        """The vehicle's ``name`` (read from its TOML text)."""
        return str(tomllib.loads(self.vehicle_toml)["name"])

    @property
    def label(self) -> str:
        """``<scenario>/<vehicle>`` plus the seed and settings, for messages and file names."""
        extra = "".join(f" {k}={v}" for k, v in self.settings)
        return f"{self.scenario}/{self.vehicle_name} seed {self.seed}{extra}"


def study_task(
    scenario: str | Scenario,
    vehicle: str | Vehicle | None = None,
    *,
    params: RunParams | None = None,
    seed: int | None = None,
    settings: Sequence[tuple[str, Any]] = (),
    out_dir: str | None = None,
) -> StudyTask:
    """A task for one scenario and vehicle (a name of the scenario's, a preset, a TOML path, a Vehicle)."""
    sc = load_scenario(scenario)
    veh = vehicle if isinstance(vehicle, Vehicle) else sc.vehicle(vehicle)
    spec = str(scenario) if not isinstance(scenario, Scenario) else sc.name
    params = (params or RunParams()).validate()
    seed = sc.seed if seed is None else int(seed)
    if seed < 0:
        raise InputError(f"study: a scenario seed must be >= 0, got {seed}")
    check_plan_seeds(sc, seed, params)
    return StudyTask(
        scenario=spec,
        scenario_sha256=scenario_sha256(sc),
        seed=seed,
        vehicle_toml=veh.to_toml(),
        settings=tuple(settings),
        params=params,
        out_dir=out_dir,
    )


def task_config(task: StudyTask) -> dict[str, Any]:
    """What identifies a run: scenario (name and content hash), seed, vehicle (content hash),
    settings and run parameters; not where its files go."""
    return {
        "scenario": task.scenario,
        "scenario_sha256": task.scenario_sha256,
        "seed": task.seed,
        "vehicle": task.vehicle_name,
        "vehicle_sha256": _sha256(task.vehicle_toml),
        "settings": [[k, v] for k, v in task.settings],
        "params": asdict(task.params),
    }


def task_key(task: StudyTask) -> str:
    """SHA-256 (hex) of :func:`task_config` as canonical JSON."""
    return _sha256(json.dumps(task_config(task), sort_keys=True, separators=(",", ":")))


def study_tasks(
    scenarios: Sequence[str],
    vehicles: Sequence[str | Vehicle] | None = None,
    *,
    params: RunParams | None = None,
    seeds: Sequence[int] | None = None,
    repeats: int | None = None,
    settings: Mapping[str, Sequence[Any]] | None = None,
) -> list[StudyTask]:
    """The runs of a study: scenarios x seeds x vehicles x settings (in that nesting order).

    Parameters
    ----------
    scenarios : sequence of str
        Built-in names or TOML paths.
    vehicles : sequence of str or Vehicle, optional
        Paired with every scenario (names of its vehicles, presets, TOML paths); default: each
        scenario's own vehicles.
    params : RunParams, optional
    seeds : sequence of int, optional
        Scenario seeds (default: the scenario's own).
    repeats : int, optional
        Instead of ``seeds``: the scenario's seed and the ``repeats - 1`` following ones (a run is
        deterministic for its seed, so a repeat is a new seed).
    settings : mapping of str to sequence, optional
        Vehicle keys -> values to sweep (:func:`vehicle_variants`).

    Raises
    ------
    ConfigError
        An unknown scenario or vehicle, a bad setting (naming the key).
    InputError
        Both ``seeds`` and ``repeats``, a seed outside [0, :data:`MAX_SCENARIO_SEED`], repeats < 1,
        or planning seeds beyond ``2^32 - 1`` (a run plans with ``attempts`` seeds from the scenario
        seed + 1, or from ``params.seed``).
    """
    params = (params or RunParams()).validate()
    if seeds is not None and repeats is not None:
        raise InputError("study: give seeds or repeats, not both")
    if repeats is not None and not (isinstance(repeats, int) and repeats >= 1):
        raise InputError(f"study: repeats must be an integer >= 1, got {repeats!r}")
    for s in seeds or ():
        if isinstance(s, bool) or not (isinstance(s, int) and 0 <= s <= MAX_SCENARIO_SEED):
            raise InputError(
                f"study: a scenario seed must be an integer in [0, {MAX_SCENARIO_SEED}] (its first "
                f"planning seed, the scenario seed + 1, must be at most {MAX_SCENARIO_SEED + 1}), got {s!r}"
            )
    if seeds is not None and len(set(seeds)) != len(seeds):
        raise InputError(f"study: a seed is repeated in {list(seeds)}")
    tasks = []
    for name in scenarios:
        sc = load_scenario(name)  # fail early, naming the bad scenario
        digest = scenario_sha256(sc)
        chosen = (
            [sc.vehicle(v) if not isinstance(v, Vehicle) else v for v in vehicles]
            if vehicles
            else sc.vehicles
        )
        variants = [pair for v in chosen for pair in vehicle_variants(load_vehicle(v), settings)]
        run_seeds = list(seeds) if seeds is not None else [sc.seed + k for k in range(repeats or 1)]
        for seed in run_seeds:
            check_plan_seeds(sc, seed, params)
            for veh, values in variants:
                tasks.append(
                    StudyTask(
                        scenario=str(name),
                        scenario_sha256=digest,
                        seed=seed,
                        vehicle_toml=veh.to_toml(),
                        settings=values,
                        params=params,
                    )
                )
    return tasks


@contextlib.contextmanager
def staged_folder(out_dir: str | Path) -> Iterator[Path]:
    """Yield a staging folder for the files of a run (:func:`run_scenario` ``out_dir``); when the
    block ends without an exception they replace those of ``out_dir`` all together
    (:func:`perception.atomic_outputs`), else none is moved and ``out_dir`` stays as it was."""
    with atomic_outputs() as stage:
        yield stage(Path(out_dir) / "metrics.json").parent


def check_plan_seeds(sc: Scenario, seed: int, params: RunParams) -> None:
    """InputError unless the run of ``sc`` with scenario seed ``seed`` plans with valid seeds: its
    ``params.attempts`` planning seeds, from ``params.seed`` or else from the scenario seed + 1, all
    at most ``2^32 - 1`` (a repeat past the scenario's own seed is named too)."""
    top = MAX_SCENARIO_SEED + 1
    if seed > MAX_SCENARIO_SEED:
        raise InputError(
            f"study: scenario {sc.name} seed {seed} (its seed {sc.seed} and the repeats after it) is "
            f"above {MAX_SCENARIO_SEED}: its first planning seed, the scenario seed + 1, must be at most {top}"
        )
    first = params.seed if params.seed is not None else seed + 1
    whence = (
        f"planning seed {params.seed}"
        if params.seed is not None
        else f"scenario {sc.name} seed {seed} (planning from seed + 1)"
    )
    check_planning_seeds(first, params.attempts, what=whence)


def _num(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def run_task(task: StudyTask) -> dict[str, Any]:
    """Run one task; returns ``{"key", "rows", "metrics", "profile"}`` (rows: the tidy rows)."""
    tick = time.perf_counter()
    sc = load_scenario(task.scenario)
    if scenario_sha256(sc) != task.scenario_sha256:
        raise ConfigError(f"scenario {task.scenario}: its file changed since the study started")
    if task.seed != sc.seed:
        sc = replace(sc, seed=task.seed)
    veh = task.vehicle
    own = any(v == veh for v in sc.vehicles)  # the scenario's own vehicle, unchanged
    if task.out_dir is None:
        r = run_scenario(sc, vehicle=veh, params=task.params)
    else:
        with staged_folder(task.out_dir) as folder:
            r = run_scenario(sc, vehicle=veh, out_dir=folder, params=task.params)
    pm = r.metrics["plan"]
    keys = {"scenario": r.scenario, "scenario_sha256": task.scenario_sha256[:12], "vehicle": r.vehicle}
    keys.update({k: v for k, v in task.settings})
    keys.update({"seed": task.seed, "labels": r.labels})
    run = {
        "status": pm["status"],
        "path_found": r.plan.ok,
        "reason": pm["reason"],
        "cost": pm["cost"] if r.plan.ok else None,
        "optimum_time_s": pm["optimum_time_s"],
        "profile_time_ratio": pm["time_ratio"],
        "min_traversability": pm["min_traversability"],
        "min_traversability_true": pm["min_traversability_true"],
        "max_over_true_limit_mps": pm["max_over_true_limit_mps"],
        "over_true_limit_m": pm["over_true_limit_m"],
        "safety_violations": r.safety.violations if r.safety is not None else None,
        "body_outside_m": r.safety.outside_reach_m if r.safety is not None else None,
        "lethal_recall": r.scores.lethal_recall,
        "false_lethal_rate": r.scores.false_lethal_rate,
        # a vehicle the scenario was not written for (or a swept variant) has no expectations of its own
        "expectations_ok": r.ok if own else None,
        "failures": "; ".join(r.failures) if own else "",
        "wall_s": round(time.perf_counter() - tick, 2),
    }
    terrain = list(r.metrics.get("terrain") or []) or [
        {"terrain": ALL_TERRAIN, **dict.fromkeys(TERRAIN_FIELDS)}
    ]
    rows = [{k: _num(v) for k, v in {**keys, **t, **run}.items()} for t in terrain]
    profile = None
    if r.plan.ok and r.limits is not None:
        prof = r.plan.profile
        k = np.unique(np.linspace(0, len(prof.s) - 1, min(_PROFILE_SAMPLES, len(prof.s))).round().astype(int))
        zone = np.clip(
            np.searchsorted(r.limits.boundaries_m, prof.s[k], side="right") - 1,
            0,
            len(r.limits.limit_mps) - 1,
        )
        profile = {
            "s": prof.s[k].tolist(),
            "v": prof.v[k].tolist(),
            "v_limit": prof.v_limit[k].tolist(),
            "t": r.limits.traversability[zone].tolist(),
            "v_max": veh.v_max,
            "v_creep": veh.v_creep,
        }
    return {"key": task_key(task), "rows": rows, "metrics": dict(r.metrics), "profile": profile}
