"""PLAN.json files: :func:`plan_to_dict`, :func:`save_plan` and :func:`load_plan`."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from perception import InputError, write_json_atomic

from ._profile import SpeedProfile
from ._result import Plan, PlanStatus

__all__ = ["PLAN_FORMAT", "load_plan", "plan_to_dict", "save_plan"]

#: ``format`` tag of PLAN.json files.
PLAN_FORMAT = "trav-stack/plan"
_VERSION = 1


def plan_to_dict(p: Plan) -> dict[str, Any]:
    """The PLAN.json object (plain lists and numbers; inf and NaN become null when written)."""
    return {
        "format": PLAN_FORMAT,
        "version": _VERSION,
        "status": p.status.value,
        "reason": p.reason,
        "planner": p.planner,
        "vehicle": p.vehicle,
        "frame_id": p.frame_id,
        "local_origin_m": np.asarray(p.local_origin_m, dtype=np.float64).tolist(),
        "start": p.start.tolist(),
        "goal": p.goal.tolist(),
        "length_m": p.length_m,
        "cost": p.cost,
        "traversal_time_s": p.traversal_time_s,
        "poses": p.poses.tolist(),
        "speed_profile": p.profile.to_dict() if p.profile is not None else None,
        "statistics": dict(p.statistics),
    }


def save_plan(path: str | Path, p: Plan) -> Path:
    """Write ``p`` as PLAN.json atomically; returns the path."""
    path = Path(path)
    write_json_atomic(path, plan_to_dict(p))
    return path


def _num(v: Any) -> float:
    return math.inf if v is None else float(v)


def load_plan(path: str | Path) -> Plan:
    """Read a PLAN.json written by :func:`save_plan`."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"plan {path}: cannot read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"plan {path}: not JSON ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != PLAN_FORMAT:
        raise InputError(f"plan {path}: not a {PLAN_FORMAT} file")
    try:
        sp = d["speed_profile"]
        prof = None
        if sp is not None:
            prof = SpeedProfile(
                **{k: np.asarray(sp[k], dtype=np.float64) for k in ("s", "t", "v", "a", "v_limit")},
                traversal_time_s=_num(sp["traversal_time_s"]),
                optimum_time_s=_num(sp["optimum_time_s"]),
                lp_bound_time_s=_num(sp.get("lp_bound_time_s")),
                time_ratio=_num(sp["time_ratio"]),
                max_overspeed_mps=_num(sp["max_overspeed_mps"]),
                statistics=dict(sp.get("statistics", {})),
            )
        nan3 = [math.nan] * 3
        return Plan(
            status=PlanStatus(d["status"]),
            poses=np.asarray(d["poses"], dtype=np.float64).reshape(-1, 3),
            length_m=_num(d["length_m"]),
            cost=_num(d["cost"]),
            profile=prof,
            traversal_time_s=_num(d["traversal_time_s"]),
            planner=str(d["planner"]),
            statistics=MappingProxyType(dict(d.get("statistics", {}))),
            reason=str(d.get("reason", "")),
            start=np.array([math.nan if v is None else v for v in d.get("start", nan3)], dtype=np.float64),
            goal=np.array([math.nan if v is None else v for v in d.get("goal", nan3)], dtype=np.float64),
            vehicle=str(d.get("vehicle", "")),
            frame_id=str(d.get("frame_id", "world")),
            local_origin_m=np.asarray(d.get("local_origin_m", [0.0, 0.0, 0.0]), dtype=np.float64).reshape(3),
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"plan {path}: bad or missing field ({exc})") from None
