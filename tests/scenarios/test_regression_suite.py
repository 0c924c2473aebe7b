"""The regression suite: every built-in scenario's expectations, end to end (``trav run`` per vehicle).

Cases run with the simulator's classes (``labels="truth"``, a perfect segmentation, as ``trav eval``
does by default), so that a retrained segmentation model does not move them; the demo scenario also
runs with the shipped model. Scenarios marked ``slow`` in their file are ``@pytest.mark.slow``.

:data:`KNOWN` marks expectations that fail because a lower layer is wrong (named in the reason and in
docs/running.md). Such a case xfails while exactly those checks fail; any other failing check fails
the test, and a known failure that starts to hold fails it too (remove the mark).
"""

from __future__ import annotations

from functools import lru_cache

import pytest

from scenarios import RunParams, load_scenario, run_scenario, scenario_names, simulate_frames

#: (scenario, vehicle, labels) -> {check: why it fails (the layer at fault)}; see docs/running.md.
KNOWN: dict[tuple[str, str, str], dict[str, str]] = {}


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
