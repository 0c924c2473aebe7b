"""Edges and step heights on the support image; steps and a pothole through the analyser.

The step of an edge belongs to its upper side (``EdgeResult.step_m``): Canny may mark either side of
a sharp step, and the pixels below it are ground a wheel stands on."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_synth import box, column_mask, ground_without, step_scene, surface

from perception import TraversabilityAnalyser
from perception._edges import detect_edges

KW = dict(voxel_m=0.1, low_grad=0.15, high_grad=0.25, sample_px=2, min_step_m=0.03, fill_px=1)


def _ramp_image(slope_deg, shape=(40, 40)):
    x = np.arange(shape[0])[:, None] * 0.1 * np.ones(shape)
    return (np.tan(np.radians(slope_deg)) * x).astype(np.float32)


@pytest.mark.parametrize("h", [0.06, 0.1, 0.3, 1.0])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_step_height_is_read_across_the_edge(h, dtype):
    img = np.zeros((40, 40), dtype=dtype)
    img[20:] = h
    res = detect_edges(img, **KW)
    rows = np.flatnonzero(res.edge.any(axis=1))
    assert set(rows) <= {19, 20} and res.edge[:, 3:-3].any(axis=0).all()
    # the step sits on the riser's top row, all along it, and nowhere else
    np.testing.assert_allclose(res.step_m[20, 3:-3], h, atol=1e-5)
    stepped = res.step_m > 0
    stepped[20] = False
    assert not stepped.any()


@pytest.mark.parametrize("slope_deg", [10.0, 25.0, 40.0])
def test_an_even_slope_is_not_a_step(slope_deg):
    rng = np.random.default_rng(0)
    img = _ramp_image(slope_deg) + rng.normal(0, 0.003, (40, 40)).astype(np.float32)
    res = detect_edges(img, **KW)
    assert res.edge.sum() <= 3  # noise may leave a stray edge, never a line of them


def test_step_on_a_slope_is_measured_without_the_slope():
    img = _ramp_image(15.0)
    img[:, 20:] += 0.2  # a 0.2 m kerb across the slope
    res = detect_edges(img, **KW)
    inner = res.edge[3:-3]
    assert inner.any(axis=1).all()
    np.testing.assert_allclose(res.step_m[3:-3, 20], 0.2, atol=0.01)  # the kerb's top column
    assert np.all(res.step_m[3:-3][:, np.r_[0:20, 21:40]] == 0)


def test_unknown_pixels_never_create_edges():
    img = np.zeros((40, 40), dtype=np.float32)
    img[10:30, 10:30] = np.nan  # a hole with no data
    img[::7, ::5] = np.nan  # and scattered single missing pixels (filled for the gradient)
    res = detect_edges(img, **KW)
    assert not res.edge.any()
    # a real step next to the hole is still found, but not on the hole's pixels
    img[35:, :] = 0.5
    res = detect_edges(img, **KW)
    assert res.edge[33:37].any() and not res.edge[np.isnan(img)].any()


def test_thin_wall_is_a_step_on_both_sides():
    img = np.zeros((40, 40), dtype=np.float32)
    img[20] = 2.0  # one pixel wide, 2 m tall
    res = detect_edges(img, **KW)
    assert res.edge[19, 3:-3].all() and res.edge[21, 3:-3].all()  # Canny finds both sides ...
    np.testing.assert_allclose(res.step_m[20, 3:-3], 2.0, atol=1e-5)  # ... and the wall gets the step
    assert np.all(res.step_m[np.r_[0:20, 21:40]] == 0)


def test_no_data_at_all():
    res = detect_edges(np.full((5, 5), np.nan), **KW)
    assert not res.edge.any() and np.all(res.step_m == 0)


@pytest.mark.parametrize("h", [0.1, 0.3])
def test_steps_through_the_analyser(h):
    ana = TraversabilityAnalyser("tall")  # h_max = 0.25
    ana.update(step_scene(h))
    c = ana.cloud
    inner = column_mask(c, 0.5, 3.5, 0.5, 3.5)
    edge = inner & c.surface & (c.step_m > 0)
    assert np.all(np.abs(c.xyz[edge, 0] - 2.0) < 0.11)  # on the riser's columns
    assert len(np.unique(np.floor(c.xyz[edge, 1] / 0.1))) == 30  # along the whole riser
    np.testing.assert_allclose(c.step_m[edge], h, atol=0.02)
    if h > ana.vehicle.h_max:
        assert np.all(c.traversability[edge] == 0.0)
    else:
        t = c.traversability[edge]
        assert np.all(t > 0) and np.all(t <= 1 - ana.vehicle.w_h * h / ana.vehicle.h_max + 1e-6)
    far = inner & (np.abs(c.xyz[:, 0] - 2.0) > 0.6)
    flat = np.float32(1 - ana.vehicle.ground_factor(-1))  # unlabelled flat ground
    assert np.all(c.traversability[far] == flat) and np.all(c.step_m[far] == 0)


def test_pothole_is_a_negative_obstacle():
    hole = (1.5, 2.5, 1.5, 2.5)
    walls = box(*hole, -0.3, 0.0)
    pts = np.concatenate([ground_without(0, 4, 0, 4, [hole]), surface(*hole, -0.3), walls[walls[:, 2] < 0]])
    ana = TraversabilityAnalyser("tall")
    ana.update(pts)
    c = ana.cloud
    edge = c.surface & (c.step_m > 0)
    rim = column_mask(c, 1.3, 2.7, 1.3, 2.7) & ~column_mask(c, 1.7, 2.3, 1.7, 2.3)
    assert np.all(rim[edge])
    sides = edge & ~(column_mask(c, 0, 1.7, 0, 1.7) | column_mask(c, 2.3, 4, 2.3, 4))  # not the corners
    sides &= ~(column_mask(c, 0, 1.7, 2.3, 4) | column_mask(c, 2.3, 4, 0, 1.7))
    np.testing.assert_allclose(c.step_m[sides], 0.3, atol=0.02)
    assert np.all(c.traversability[edge & (c.step_m > 0.25)] == 0.0) and sides.sum() >= 40
