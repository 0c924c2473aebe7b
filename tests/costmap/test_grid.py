from __future__ import annotations

import numpy as np
import pytest

from costmap import CostGrid, load_grid, save_grid
from perception import InputError


def _grid():
    cost = np.ones((4, 6), np.float32)
    cost[1, 2] = np.inf
    cost[3, 5] = np.nan
    return CostGrid(
        np.array([-1.0, 2.0]), 0.5, {"cost": cost, "count": np.arange(24).reshape(4, 6)}, "rover", "1/T"
    )


def test_index_formula():
    g = _grid()
    # cell (i, j) covers x in [x0 + j res, x0 + (j+1) res), y in [y0 + i res, ...)
    rows, cols, inside = g.world_to_index(
        np.array([[-1.0, 2.0], [-0.01, 2.49], [0.0, 2.5], [1.99, 3.99], [2.0, 3.0]])
    )
    assert rows.tolist()[:4] == [0, 0, 1, 3] and cols.tolist()[:4] == [0, 1, 2, 5]
    assert inside.tolist() == [True, True, True, True, False]
    np.testing.assert_allclose(g.index_to_world([1], [2]), [[0.25, 2.75]])
    assert g.extent_m == (-1.0, 2.0, 2.0, 4.0)


def test_npz_round_trip(tmp_path):
    g = _grid()
    p = save_grid(tmp_path / "g.npz", g)
    with np.load(p) as z:
        assert {"origin", "resolution", "cost", "count", "vehicle", "cost_rule"} <= set(z.files)
        assert z["cost"].shape == (4, 6)
    back = load_grid(p)
    np.testing.assert_array_equal(back.cost, g.cost)
    assert back.vehicle == "rover" and back.cost_rule == "1/T" and back.resolution_m == 0.5


def test_bad_grids(tmp_path):
    with pytest.raises(InputError, match="resolution"):
        CostGrid([0, 0], 0.0, {})
    with pytest.raises(InputError, match="shape"):
        CostGrid([0, 0], 1.0, {"a": np.zeros((2, 2)), "b": np.zeros((3, 2))})
    bad = tmp_path / "x.npz"
    np.savez(bad, cost=np.zeros((2, 2)))
    with pytest.raises(InputError, match="origin"):
        load_grid(bad)


def test_world_to_cell_handles_nonfinite_and_far_points():
    from costmap import world_to_cell

    xy = np.array([[np.nan, 0.5], [0.5, np.inf], [1e300, -1e300], [0.5, 0.5], [-0.01, 0.0]])
    rows, cols, inside = world_to_cell(xy, np.zeros(2), 0.5, (4, 4))
    assert inside.tolist() == [False, False, False, True, False]
    assert rows[3] == 1 and cols[3] == 1 and cols[4] == -1
    assert rows.dtype == np.int64


def test_lethal_mask_inflated_or_not():
    from costmap import LethalReason

    cost = np.array([[np.inf, np.inf, 1.0, np.nan]], np.float32)
    lethal = np.array([[LethalReason.HEIGHT_GAP, LethalReason.INFLATION, 0, 0]], np.uint8)
    g = CostGrid([0, 0], 1.0, {"cost": cost, "lethal": lethal})
    assert g.lethal_mask().tolist() == [[True, True, False, False]]
    assert g.lethal_mask(inflated=False).tolist() == [[True, False, False, False]]
