"""A real monoforce scan through the analyser (when it exists) and the incremental builder."""

from __future__ import annotations

import numpy as np
import pytest

from costmap import LAYERS, CostmapBuilder, build_costmap


def test_real_scan_in_sectors_incremental_equals_full(shared_data):
    import perception

    analyser_cls = getattr(perception, "TraversabilityAnalyser", None)
    if analyser_cls is None:
        pytest.skip("perception.TraversabilityAnalyser is not exported yet")
    from perception.io import read_cloud

    scans = sorted((shared_data / "monoforce" / "husky_oru" / "clouds").glob("*.npz"))
    if not scans:
        pytest.skip("no husky_oru scan in the shared data")
    points = read_cloud(scans[0])
    sector = (np.degrees(np.arctan2(points[:, 1], points[:, 0])) + 180.0) // 90.0
    analyser, builder = analyser_cls("forklift"), CostmapBuilder("forklift")
    for k in (0, 1, 2, 3, 3):  # four quarters revealed one by one, the last one twice
        result = analyser.update(points[sector == k])
        builder.update(analyser.cloud, result.analysed)
        grid = builder.grid
        full = build_costmap(analyser.cloud, "forklift", origin_xy_m=grid.origin_xy_m, shape=grid.shape)
        for name in LAYERS:
            np.testing.assert_array_equal(grid.layers[name], full.layers[name], err_msg=name)
    assert np.isfinite(grid.layers["traversability"]).sum() > 1000
    assert np.isposinf(grid.cost).any() and (grid.cost[np.isfinite(grid.cost)] >= 1).all()
