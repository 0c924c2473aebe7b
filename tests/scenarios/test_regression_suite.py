"""The regression suite: every built-in scenario's expectations, end to end (``trav run`` per vehicle).

Cases run with the simulator's classes (``labels="truth"``, a perfect segmentation, as ``trav eval``
does by default), so that a retrained UNet does not move them; the demo scenario also runs with the
shipped model. Scenarios marked ``slow`` in their file are ``@pytest.mark.slow``.

:data:`KNOWN` marks expectations that fail because a lower layer is wrong (named in the reason and in
docs/running.md). Such a case xfails while exactly those checks fail; any other failing check fails
the test, and a known failure that starts to hold fails it too (remove the mark).
"""

from __future__ import annotations

from functools import lru_cache

import pytest

from scenarios import RunParams, load_scenario, run_scenario, scenario_names, simulate_frames

_DROP_ON_VEGETATION = (
    "perception (drop rule, perception/_drops.py): where litter, low plants or grass hide the ground, "
    "the lowest voxel of a column is a return in the vegetation, and behind it the rays 'prove' falls "
    "of 0.05-0.10 m (above drop_min_m 0.05) that are lethal whatever h_max: {where}; with "
    "drop_range_m = 0 the case plans"
)
_SPARSE_UNDERGROWTH = (
    "perception (support, perception/_ground.py): 128 of 3895 cells missed (recall 0.967): undergrowth "
    "0.67-0.89 m tall, 2.5-4.5 m beside the trail, with 1-4 points per cell; the lowest is taken as the "
    "ground the plant grows from, so the cost grid's vegetation height reads 0.05-0.28 m (T 0.07-0.15)"
)
_BOX_STAYS = (
    "perception (ray-cast clearing, perception/_rays.py): after the six scans of the empty gap the box's "
    "side faces keep their voxels (transparent points, cleared only by rays through their own voxel "
    "ray_margin_m below them) and its ground-level face voxels keep the box's class votes; see "
    "tests/scenarios/test_vegetation_scenarios.py"
)

#: (scenario, vehicle, labels) -> {check: why it fails (the layer at fault)}; see docs/running.md.
KNOWN: dict[tuple[str, str, str], dict[str, str]] = {
    ("forest_litter", "rover", "truth"): {
        "path_exists": _DROP_ON_VEGETATION.format(where="12 points on the trail, inflated, wall it off"),
        "lethal_recall_min": _SPARSE_UNDERGROWTH,
    },
    ("forest_litter", "tall", "truth"): {
        "path_exists": _DROP_ON_VEGETATION.format(where="points on the trail, inflated, wall it off"),
        "lethal_recall_min": (
            "perception: 2 of 53 cells missed (recall 0.962): the 0.36 m log at (22-23, 1.6-2.2) lies in "
            "0.65-0.75 m undergrowth; its cells hold 3 points and read step 0, vegetation 0.23-0.26 m"
        ),
    },
    ("grass_slope", "tall", "truth"): {
        "path_exists": _DROP_ON_VEGETATION.format(
            where="two grass points at (2.3, 5.2) and (3.0, 5.1) make the start (3, 4.5) lethal"
        )
    },
    ("box_leaves", "rover", "truth"): {"path_exists": _BOX_STAYS},
    ("box_leaves", "tall", "truth"): {"path_exists": _BOX_STAYS},
}


def _cases() -> list:
    out = []
    for name in scenario_names():
        sc = load_scenario(name)
        marks = [pytest.mark.slow] if sc.slow else []
        for v in sc.vehicles:
            out.append(pytest.param(name, v.name, "truth", marks=marks, id=f"{name}-{v.name}-truth"))
            if name == "small":
                out.append(pytest.param(name, v.name, "model", marks=marks, id=f"{name}-{v.name}-model"))
    return out


@lru_cache(maxsize=1)
def _frames(name: str, images: bool) -> tuple:
    return tuple(simulate_frames(load_scenario(name), images=images))


@pytest.mark.parametrize(("name", "vehicle", "labels"), _cases())
def test_scenario_meets_its_expectations(name, vehicle, labels):
    sc = load_scenario(name)
    r = run_scenario(
        sc, vehicle=vehicle, params=RunParams(labels=labels), frames=_frames(name, labels == "model")
    )
    failing = {c.name for c in r.checks if not c.ok}
    known = KNOWN.get((name, vehicle, labels), {})
    unexpected = failing - set(known)
    assert not unexpected, "\n".join(r.failures)
    fixed = set(known) - failing
    assert not fixed, f"known failure(s) {sorted(fixed)} of {name}/{vehicle} now hold: remove them from KNOWN"
    if known:
        pytest.xfail("; ".join(f"{k}: {why}" for k, why in sorted(known.items())))
    # every run checks the path's safety when it has a path
    if r.plan.ok:
        assert {"max_safety_violations", "speed_limit"} <= {c.name for c in r.checks}
