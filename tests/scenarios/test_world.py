"""Worlds: the mesh equals the heightfield and the primitives, and the same seed gives the same bytes."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios import WorldSpec, build_world, simulate_scan
from scenarios.sim._lidar import LIDAR_PRESETS
from scenarios.sim._objects import BoxObject, Branch, Canopy, Log, Rock, Tree
from scenarios.sim._terrain import Hills, Mound, Pothole, Ramp, Rubble


def _spec(**kw):
    base = dict(
        size_m=(12.0, 10.0),
        terrain=(
            Hills(0.2, 5.0),
            Ramp((4, 5), 2.0, 2.0, 15.0),
            Pothole((8, 3), 0.5, 0.3),
            Rubble(0.1, 0.4, center_m=(9, 8), radius_m=1.0),
        ),
        objects=(
            Tree((6, 7), 6.0, branches=(Branch(1.2, 2.0, -90.0),)),
            Log((3, 2), 2.0, 0.15, 30.0),
            Rock((10, 5), 0.5, 0.4),
        ),
    )
    base.update(kw)
    return WorldSpec(**base)


def test_same_seed_same_bytes_other_seed_other_world():
    a, b = build_world(_spec(), seed=4), build_world(_spec(), seed=4)
    assert a.vertices.tobytes() == b.vertices.tobytes()
    assert a.triangles.tobytes() == b.triangles.tobytes()
    assert a.triangle_labels.tobytes() == b.triangle_labels.tobytes()
    c = build_world(_spec(), seed=5)
    assert a.vertices.tobytes() != c.vertices.tobytes()


def test_scan_same_seed_same_bytes():
    w = build_world(_spec(), seed=4)
    pose = np.eye(4)
    pose[:3, 3] = (6.0, 5.0, 1.2)
    spec = LIDAR_PRESETS["OS1-64"]
    s1 = simulate_scan(w, spec, pose, np.random.default_rng(1))
    s2 = simulate_scan(w, spec, pose, np.random.default_rng(1))
    assert s1.points.tobytes() == s2.points.tobytes() and s1.labels.tobytes() == s2.labels.tobytes()
    s3 = simulate_scan(w, spec, pose, np.random.default_rng(2))
    assert s1.points.tobytes() != s3.points.tobytes()


def test_heightfield_is_the_mesh():
    w = build_world(_spec(objects=()), seed=2)
    rng = np.random.default_rng(0)
    xy = rng.uniform((0.5, 0.5), (11.5, 9.5), size=(500, 2))
    origins = np.c_[xy, np.full(len(xy), 20.0)]
    hits = w.cast(origins, np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    np.testing.assert_allclose(20.0 - hits.t, w.heightfield.height_at(xy), atol=2e-4)
    assert np.all(hits.parts == 0)


@pytest.mark.parametrize(
    "obj",
    [
        BoxObject((5.0, 5.0), (2.0, 1.0, 0.8), yaw_deg=30.0),
        Log((5.0, 5.0), 3.0, 0.3, yaw_deg=60.0),
        Rock((5.0, 5.0), 0.8, 0.6),
        Canopy((5.0, 5.0), (3.0, 2.0), 2.0),
    ],
)
def test_primitive_columns_match_their_mesh(obj):
    """The truth's exact solid tops agree with what a ray sees on the faceted mesh (within facets)."""
    w = build_world(WorldSpec(size_m=(10.0, 10.0), objects=(obj,)), seed=0)
    g = np.linspace(3.0, 7.0, 41)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    top = np.full(len(x), -np.inf)
    for idx, _, hi, _, _ in w.column(x, y):
        top[idx] = np.maximum(top[idx], hi)
    hits = w.cast(np.c_[x, y, np.full(len(x), 30.0)], np.tile([0.0, 0.0, -1.0], (len(x), 1)))
    on_obj = np.isfinite(top) & (hits.parts > 0)
    assert on_obj.sum() > 20
    assert np.median(np.abs((30.0 - hits.t[on_obj]) - top[on_obj])) < 0.01


def test_hit_labels_are_the_object_classes():
    from perception import class_id

    w = build_world(
        WorldSpec(size_m=(10.0, 10.0), label="asphalt", objects=(BoxObject((5.0, 5.0), (1.0, 1.0, 1.0)),)),
        seed=0,
    )
    hits = w.cast(
        np.array([[5.0, 5.0, 5.0], [2.0, 2.0, 5.0]]), np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    )
    assert hits.labels.tolist() == [class_id("container/generic-object"), class_id("asphalt")]


def test_mound_cone_has_constant_slope():
    w = build_world(
        WorldSpec(size_m=(10.0, 10.0), terrain=(Mound((5.0, 5.0), 4.0, 2.0, profile="cone"),)), seed=0
    )
    xy = np.array([[5.0 + r, 5.0] for r in (1.0, 2.0, 3.0)])
    g = np.hypot(*w.heightfield.gradient_at(xy).T)
    np.testing.assert_allclose(g, 0.5, atol=0.02)
