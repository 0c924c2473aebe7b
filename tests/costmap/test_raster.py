"""The per-cell aggregation rules."""

from __future__ import annotations

import numpy as np
import pytest
from costmap_synth import make_cloud

from costmap import STAT_LAYERS, cell_stats


def _stats(cloud, cells):
    """Stats of the occupied cells of a 1 x 16 grid, by flat cell id."""
    layers = cell_stats(cloud, np.asarray(cells), (1, 16))
    occupied = np.flatnonzero(layers["count"].reshape(-1))
    return {name: {int(c): v.reshape(-1)[c].item() for c in occupied} for name, v in layers.items()}


def test_conservative_aggregates():
    xyz = np.zeros((6, 3))
    cloud = make_cloud(
        xyz,
        traversability=[0.9, 0.4, 0.7, np.nan, 1.0, 0.8],
        slope_deg=[5, 12, 3, 40, 1, 2],
        step_m=[0.01, 0.0, 0.05, 0.5, 0.0, 0.02],
        roughness=[0.01, 0.03, 0.02, 0.9, 0.0, 0.0],
        surface=[True, True, True, False, True, True],
        gap_m=[np.nan, 2.5, np.nan, 1.9, np.nan, np.nan],
        last_seen=[1, 4, 2, 9, 0, 3],
    )
    s = _stats(cloud, [7, 7, 7, 7, 9, 9])
    assert s["traversability"][7] == pytest.approx(0.4)  # min of the surface points
    assert s["slope_deg"][7] == 12 and s["step_m"][7] == pytest.approx(0.05)  # the overhead 40 deg ignored
    assert s["roughness"][7] == pytest.approx(0.03)
    assert s["gap_m"][7] == pytest.approx(1.9)  # min over all points, overhead included
    assert s["count"][7] == 4 and s["last_seen"][7] == 9
    assert s["traversability"][9] == pytest.approx(0.8) and np.isnan(s["gap_m"][9])


def test_class_mode_known_surface_classes_ties_to_smaller_id():
    cloud = make_cloud(
        np.zeros((9, 3)),
        class_id=[3, 3, 5, 5, -1, -1, -1, 7, 2],
        surface=[True, True, True, True, True, True, True, False, True],
    )
    s = _stats(cloud, [0, 0, 0, 0, 0, 0, 0, 1, 2])
    assert s["class_id"][0] == 3  # 3 and 5 tie; the unknowns do not vote
    assert s["class_id"][1] == -1  # overhead points do not vote
    assert s["class_id"][2] == 2


def test_cell_with_only_overhead_points_is_unknown():
    cloud = make_cloud(np.zeros((2, 3)), traversability=np.nan, surface=False, gap_m=3.0)
    s = _stats(cloud, [4, 4])
    assert np.isnan(s["traversability"][4]) and np.isnan(s["slope_deg"][4])
    assert s["count"][4] == 2 and s["gap_m"][4] == pytest.approx(3.0)


@pytest.mark.parametrize("seed", range(5))
def test_matches_a_per_cell_reference(seed):
    rng = np.random.default_rng(seed)
    n = 400
    cells = rng.integers(0, 50, n)
    cloud = make_cloud(
        np.zeros((n, 3)),
        traversability=np.where(rng.random(n) < 0.1, np.nan, rng.random(n)),
        surface=rng.random(n) < 0.8,
        slope_deg=rng.uniform(0, 30, n),
        gap_m=np.where(rng.random(n) < 0.3, rng.uniform(0, 4, n), np.nan),
        class_id=rng.integers(-1, 25, n),
        last_seen=rng.integers(0, 100, n),
    )
    points = rng.permutation(n)[: n // 2]
    layers = cell_stats(cloud, cells[points], (5, 12), points=points)
    assert set(layers) == set(STAT_LAYERS)
    flat = {k: v.reshape(-1) for k, v in layers.items()}
    for c in range(60):
        p = points[cells[points] == c]
        surf = p[cloud.surface[p] & np.isfinite(cloud.traversability[p])]

        def same(name, expected, c=c):
            got = flat[name][c]
            assert (np.isnan(got) and np.isnan(expected)) or got == expected, (name, c)

        t = cloud.traversability[surf]
        same("traversability", t.min() if len(t) else np.nan)
        slope = cloud.slope_deg[surf]
        same("slope_deg", slope.max() if len(slope) else np.nan)
        g = cloud.gap_m[p][np.isfinite(cloud.gap_m[p])]
        same("gap_m", g.min() if len(g) else np.nan)
        assert flat["count"][c] == len(p)
        assert flat["last_seen"][c] == (cloud.last_seen[p].max() if len(p) else -1)
        votes = cloud.class_id[surf][cloud.class_id[surf] >= 0]
        assert flat["class_id"][c] == (np.bincount(votes, minlength=25).argmax() if len(votes) else -1)
    assert flat["count"].sum() == len(points)
    for name, (dtype, _) in STAT_LAYERS.items():
        assert layers[name].dtype == dtype and layers[name].shape == (5, 12)
