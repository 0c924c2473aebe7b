"""Projection of points onto segmented images: exact pixels, occlusion, several cameras, fusion."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception import (
    CLASS_NAMES,
    CameraModel,
    ClassVotes,
    ConfigError,
    InputError,
    ProjectionParams,
    Segmentation,
    fuse_votes,
    project_labels,
    visible_pixels,
)

W, H = 64, 48
K = np.array([[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]])


def _cam(T=None, dist=None, w=W, h=H, k=K):
    T = np.eye(4) if T is None else T
    dist = np.zeros(5) if dist is None else dist
    return CameraModel(width=w, height=h, K=k, dist=dist, T_cam_from_ref=T)


def _looking_along_x(position):
    """World z up; a camera at ``position`` looking along world +x (optical z = world x)."""
    R = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # rows: cam x, y, z in world
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ np.asarray(position, float)
    return T


def test_known_points_land_on_their_pixels():
    rows = np.array([0, 5, 23, 47, 10])
    cols = np.array([0, 63, 31, 20, 40])
    z = np.array([2.0, 3.0, 4.0, 5.0, 6.5])
    x = (cols - K[0, 2]) * z / K[0, 0]
    y = (rows - K[1, 2]) * z / K[1, 1]
    idx, r, c, d = visible_pixels(np.stack([x, y, z], 1), _cam())
    np.testing.assert_array_equal(idx, np.arange(5))
    np.testing.assert_array_equal(r, rows)
    np.testing.assert_array_equal(c, cols)
    np.testing.assert_allclose(d, z)


def test_world_frame_extrinsic_and_labels():
    cam = _cam(_looking_along_x([1.0, 2.0, 1.5]))
    # a point 4 m ahead, 0.84 m to the left (world +y) and 0.42 m lower: u = 31.5 - 10.5, v = 23.5 + 5.25
    pts = np.array([[5.0, 2.84, 1.08]])
    mask = np.full((H, W), 3, np.int16)
    mask[29, 21] = 17
    votes = project_labels(pts, [cam], [mask])
    np.testing.assert_array_equal(votes.class_ids, [17])
    np.testing.assert_array_equal(votes.indices, [0])


@pytest.mark.parametrize("dist", [[0.0] * 5, [-0.25, 0.08, 0.001, -0.002, 0.0], [0.1, -0.05, 0, 0, 0.01]])
def test_pixels_match_opencv_projection(dist):
    rng = np.random.default_rng(3)
    dist = np.asarray(dist)
    T = _looking_along_x([0.0, 0.0, 1.0])
    cam = _cam(T, dist)
    pts = np.stack([rng.uniform(2, 10, 3000), rng.uniform(-4, 4, 3000), rng.uniform(-1, 3, 3000)], 1)
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    uv_cv, _ = cv2.projectPoints(pts, rvec, T[:3, 3], K, dist)
    uv_cv = uv_cv.reshape(-1, 2)
    inside = (uv_cv[:, 0] > 0) & (uv_cv[:, 0] < W - 1) & (uv_cv[:, 1] > 0) & (uv_cv[:, 1] < H - 1)
    clear = np.all(np.abs(uv_cv - np.floor(uv_cv) - 0.5) > 0.02, axis=1)  # away from pixel borders
    sel = np.flatnonzero(inside & clear)
    # no occlusion for this check: every point is its own surface
    idx, r, c, _ = visible_pixels(
        pts[sel], cam, params=ProjectionParams(splat_radius_m=0, depth_tolerance_m=1e3)
    )
    np.testing.assert_array_equal(idx, np.arange(len(sel)))
    np.testing.assert_array_equal(c, np.round(uv_cv[sel, 0]).astype(int))
    np.testing.assert_array_equal(r, np.round(uv_cv[sel, 1]).astype(int))


def test_behind_camera_and_outside_image_take_no_label():
    pts = np.array([[0.0, 0.0, -3.0], [100.0, 0.0, 2.0], [0.0, 0.0, 3.0], [0.0, 0.0, 80.0]])
    idx, *_ = visible_pixels(pts, _cam())
    np.testing.assert_array_equal(idx, [2])  # behind, outside, seen, beyond max_depth_m


def test_a_point_behind_another_takes_no_label():
    front = np.array([0.1, -0.1, 4.0])
    behind = front * 2.0  # the same ray, twice as far
    near_same_surface = front * 1.02  # within the depth tolerance: the same surface
    idx, *_ = visible_pixels(np.stack([front, behind, near_same_surface]), _cam())
    np.testing.assert_array_equal(idx, [0, 2])
    mask = np.full((H, W), 9, np.int16)
    votes = project_labels(np.stack([behind, front]), [_cam()], [mask])
    np.testing.assert_array_equal(votes.indices, [1])


def test_sparse_wall_still_occludes_thanks_to_splats():
    # a wall at 5 m sampled every 0.1 m (10 px apart at f = 500) and a far point between its samples
    k = K.copy()
    k[0, 0] = k[1, 1] = 500.0
    k[0, 2], k[1, 2] = 319.5, 239.5
    cam = _cam(w=640, h=480, k=k)
    g = np.arange(-1.0, 1.01, 0.1)
    gx, gy = np.meshgrid(g, g)
    wall = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 5.0)], 1)
    far = np.array([[0.12, 0.13, 14.0]])  # pixel (244, 324): in a gap between wall samples
    pts = np.concatenate([wall, far])
    seen, *_ = visible_pixels(pts, cam)
    assert len(wall) not in seen and len(seen) == len(wall)
    unsplatted, *_ = visible_pixels(pts, cam, params=ProjectionParams(splat_radius_m=0))
    assert len(wall) in unsplatted  # without splats the wall has holes


def _rover_camera():
    k = np.array([[300.0, 0, 171.5], [0, 300.0, 137.0], [0, 0, 1]])
    return CameraModel(width=344, height=275, K=k, T_cam_from_ref=_looking_along_x([0.0, 0.0, 0.6]))


def _ground(x_max=20.0):
    gx, gy = np.meshgrid(np.arange(1.5, x_max, 0.1), np.arange(-6, 6, 0.1))
    return np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)


def test_ground_seen_at_a_grazing_angle_is_not_self_occluded():
    # rover-like camera 0.6 m above flat ground sampled on a 0.1 m grid (a voxelised scan)
    cam, ground = _rover_camera(), _ground()
    _, _, vis = cam.project(ground)
    seen, *_ = visible_pixels(ground, cam)
    assert len(seen) >= 0.98 * vis.sum()


def test_a_box_hides_the_ground_behind_it():
    cam, ground = _rover_camera(), _ground()
    yy, zz = np.meshgrid(np.arange(-0.5, 0.51, 0.1), np.arange(0.0, 1.01, 0.1))
    box = np.stack([np.full(yy.size, 6.0), yy.ravel(), zz.ravel()], 1)  # front face at 6 m, 1 m tall
    pts = np.concatenate([ground, box])
    seen = np.zeros(len(pts), bool)
    seen[visible_pixels(pts, cam)[0]] = True
    _, _, vis = cam.project(ground)
    behind = vis & (ground[:, 0] > 6.5) & (np.abs(ground[:, 1]) < 0.3)
    beside = vis & (ground[:, 0] > 6.5) & (np.abs(ground[:, 1]) > 1.5) & (ground[:, 0] < 15)
    assert seen[len(ground) :].all()
    assert seen[: len(ground)][behind].mean() < 0.05
    assert seen[: len(ground)][beside].mean() > 0.98


def test_several_cameras_and_confidence_weights():
    left = _cam(_looking_along_x([0.0, 0.5, 1.0]))
    right = _cam(_looking_along_x([0.0, -0.5, 1.0]))
    pts = np.array([[6.0, 0.0, 1.0], [6.0, 3.5, 1.0], [-3.0, 0.0, 1.0]])  # both, left only, none
    a = Segmentation(np.full((H, W), 4, np.int16), np.full((H, W), 0.8, np.float32))
    b = Segmentation(np.full((H, W), 11, np.int16), np.full((H, W), 0.5, np.float32))
    params = ProjectionParams(range_scale_m=np.inf)
    votes = project_labels(pts, [left, right], [a, b], params=params)
    np.testing.assert_array_equal(votes.indices, [0, 1, 0])
    np.testing.assert_array_equal(votes.camera, [0, 0, 1])
    np.testing.assert_array_equal(votes.class_ids, [4, 4, 11])
    np.testing.assert_allclose(votes.weights, [0.8, 0.8, 0.5])
    # range weighting halves a vote at range_scale_m
    far = project_labels(pts[:1], [left], [a], params=ProjectionParams(range_scale_m=6.0))
    np.testing.assert_allclose(far.weights, [0.4])
    # pixels below min_confidence vote nothing
    none = project_labels(pts, [left, right], [a, b], params=ProjectionParams(min_confidence=0.9))
    assert len(none) == 0
    # unknown pixels vote nothing
    unk = project_labels(pts, [left], [np.full((H, W), -1, np.int16)])
    assert len(unk) == 0


def test_sky_pixels_give_no_vote():
    """A LiDAR return is never sky: a sky pixel on a point (a blurred horizon) votes nothing."""
    sky, gravel = CLASS_NAMES.index("sky"), CLASS_NAMES.index("gravel")
    cam = _cam(_looking_along_x([0.0, 0.0, 1.0]))
    pts = np.array([[6.0, 0.0, 1.0], [6.0, 0.0, 0.2]])  # on the optical axis, and lower in the image
    mask = np.full((H, W), gravel, np.int16)
    mask[: H // 2 + 2] = sky
    votes = project_labels(pts, [cam], [mask])
    np.testing.assert_array_equal(votes.indices, [1])
    np.testing.assert_array_equal(votes.class_ids, [gravel])
    both = project_labels(pts, [cam], [mask], params=ProjectionParams(ignore_classes=()))
    np.testing.assert_array_equal(both.class_ids, [sky, gravel])
    with pytest.raises(ConfigError, match="ignore_classes"):
        ProjectionParams(ignore_classes=("clouds",)).validate()


def test_fusion_is_a_weighted_majority():
    votes = ClassVotes(
        indices=np.array([0, 0, 0, 2, 2]),
        class_ids=np.array([5, 5, 8, 1, 3], np.int16),
        weights=np.array([0.4, 0.4, 0.9, 0.5, 0.5], np.float32),
        camera=np.zeros(5, np.int16),
    )
    cls, support = fuse_votes(3, votes)
    np.testing.assert_array_equal(cls, [8, -1, 1])  # weight beats count; a tie goes to the lower id
    np.testing.assert_allclose(support, [0.9 / 1.7, 0.0, 0.5], rtol=1e-6)
    # votes of another scan add up with the first
    more = ClassVotes(
        np.array([0]), np.array([5], np.int16), np.array([0.2], np.float32), np.zeros(1, np.int16)
    )
    cls2, _ = fuse_votes(3, [votes, more])
    assert cls2[0] == 5


def test_fusion_matches_a_dense_reference():
    rng = np.random.default_rng(7)
    n, m = 300, 4000
    votes = ClassVotes(
        rng.integers(0, n, m),
        rng.integers(0, 25, m).astype(np.int16),
        rng.random(m).astype(np.float32),
        np.zeros(m, np.int16),
    )
    dense = np.zeros((n, 25))
    np.add.at(dense, (votes.indices, votes.class_ids), votes.weights)
    cls, support = fuse_votes(n, votes)
    has = dense.sum(1) > 0
    np.testing.assert_array_equal(cls[has], dense[has].argmax(1))
    assert np.all(cls[~has] == -1)
    np.testing.assert_allclose(support[has], dense[has].max(1) / dense[has].sum(1), rtol=1e-5)


def test_bad_inputs_name_the_problem():
    cam = _cam()
    with pytest.raises(InputError, match="64 x 48"):
        project_labels(np.zeros((1, 3)), [cam], [np.zeros((10, 10), np.int16)])
    with pytest.raises(InputError, match="one per camera"):
        project_labels(np.zeros((1, 3)), [cam, cam], [np.zeros((H, W), np.int16)])
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        project_labels(np.zeros((4, 2)), [cam], [np.zeros((H, W), np.int16)])
    with pytest.raises(InputError, match="NaN"):
        project_labels(np.full((1, 3), np.nan), [cam], [np.zeros((H, W), np.int16)])
    with pytest.raises(ConfigError, match="depth_tolerance_m"):
        visible_pixels(np.zeros((1, 3)), cam, params=ProjectionParams(depth_tolerance_m=-1))
    with pytest.raises(InputError, match="indices"):
        fuse_votes(
            2,
            ClassVotes(np.array([5]), np.array([1], np.int16), np.ones(1, np.float32), np.zeros(1, np.int16)),
        )


# ---- into the analysis: the class sets g, and T follows -----------------------------------------


def test_t_falls_where_g_rises_everything_else_equal():
    from perception import assess, class_id, load_vehicle

    rover = load_vehicle("rover")
    rng = np.random.default_rng(0)
    slope = rng.uniform(0, rover.theta_max_deg, 200)
    step = rng.uniform(0, rover.h_max, 200)
    names = sorted(rover.ground, key=lambda n: rover.ground[n])  # classes by rising g
    g = rover.ground_factor(np.array([class_id(n) for n in names]))
    t = np.stack([assess(slope, step, np.full(200, gi), rover) for gi in g])
    assert np.all(np.diff(t, axis=0) <= 1e-7)  # never higher on worse ground
    rising = np.diff(g) > 0
    assert np.all(np.diff(t, axis=0)[rising][:, t[0] > 0] < 0)  # strictly lower where T > 0


def _down_camera(w=64, h=64):
    """50 px focal length, 3 m above (1.5, 1.5), looking straight down; image u along world x."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = -T[:3, :3] @ np.array([1.5, 1.5, 3.0])
    return CameraModel(
        width=w,
        height=h,
        K=np.array([[50.0, 0, (w - 1) / 2], [0, 50.0, (h - 1) / 2], [0, 0, 1]]),
        T_cam_from_ref=T,
    )


def test_image_classes_reassess_t_in_the_analyser():
    from perception import TraversabilityAnalyser, class_id

    xy = np.stack(np.meshgrid(np.arange(0, 3, 0.05), np.arange(0, 3, 0.05)), -1).reshape(-1, 2)
    ana = TraversabilityAnalyser("rover")
    ana.update(np.c_[xy, np.zeros(len(xy))])
    before = ana.cloud
    # flat, unlabelled ground: g = ground.unknown, the rover's typical ground
    np.testing.assert_allclose(before.traversability[before.surface], 1 - ana.vehicle.ground_factor(-1))
    cam = _down_camera()
    mask = np.full((64, 64), class_id("asphalt"), np.int16)  # rover: g = 0
    mask[:, 32:] = class_id("sand")  # rover: g = 0.6
    votes = project_labels(before.xyz, [cam], [mask])
    changed = ana.add_class_votes(votes.indices, votes.class_ids, votes.weights)
    after = ana.cloud
    x = after.xyz[:, 0]
    left, right = after.surface & (x < 1.3), after.surface & (x > 1.7)
    assert left.any() and right.any()
    np.testing.assert_array_equal(after.class_id[left], class_id("asphalt"))
    np.testing.assert_array_equal(after.class_id[right], class_id("sand"))
    np.testing.assert_allclose(after.traversability[left], 1.0)
    np.testing.assert_allclose(after.traversability[right], 0.4, atol=1e-6)  # T = (1 - g) on flat ground
    assert set(np.flatnonzero(right)) <= set(changed) and after.updated[changed].all()
    # the slope and step, the other inputs of T, did not move
    np.testing.assert_array_equal(after.slope_deg, before.slope_deg)
    np.testing.assert_array_equal(after.step_m, before.step_m)


@pytest.mark.parametrize("dist", [[0.0] * 5, [-0.25, 0.08, 0.001, -0.002, 0.0], [0.1, -0.05, 0, 0, 0.01]])
def test_no_point_the_camera_sees_within_a_depth_lies_beyond_its_reach(dist):
    """``CameraModel.reach_m(d)`` bounds the distance of every point ``project`` finds inside the image
    at a depth <= d, so a search may cut the cloud to that sphere first."""
    rng = np.random.default_rng(5)
    cam = _cam(_looking_along_x([1.0, -2.0, 1.5]), np.asarray(dist, float))
    pts = cam.position + rng.uniform(-60, 60, (200_000, 3))
    _, depth, vis = cam.project(pts)
    d = 30.0
    seen = vis & (depth <= d)
    far = np.linalg.norm(pts[seen] - cam.position, axis=1)
    assert seen.sum() > 1000 and far.max() <= cam.reach_m(d)
    assert far.max() > 0.7 * cam.reach_m(d)  # a bound, not a wild one


class _FixedSegmenter:
    """Stands in for :class:`Segmenter`: each image's classes are its red channel, confidence 0.8."""

    def predict(self, images, *, confidence=True):
        return [
            Segmentation(
                class_id=np.asarray(im[..., 0], dtype=np.int16),
                confidence=np.full(im.shape[:2], 0.8, np.float32),
            )
            for im in images
        ]


def test_camera_labels_read_only_the_points_the_cameras_can_reach(monkeypatch):
    """``apply_camera_labels`` projects the points within the cameras' reach (``rows_near``), not the
    whole map, with the votes, classes and T of projecting every point."""
    import perception._labels as labels_module
    from perception import TraversabilityAnalyser, apply_camera_labels, class_id

    xy = np.stack(np.meshgrid(np.arange(0, 8, 0.05), np.arange(-3, 3, 0.05)), -1).reshape(-1, 2)
    far = xy + np.array([400.0, 0.0])  # the same ground 400 m on, beyond every camera's reach
    pts = np.concatenate([np.c_[xy, 0.02 * xy[:, 0]], np.c_[far, np.zeros(len(far))]])
    cams = [
        _cam(_looking_along_x([0.0, -1.0, 1.0]), w=64, h=48),
        _cam(_looking_along_x([1.0, 1.0, 1.2]), w=64, h=48),
    ]
    images = []
    for k in range(2):
        im = np.zeros((48, 64, 3), np.uint8)
        im[..., 0] = class_id("grass")
        im[:, 32 + 8 * k :, 0] = class_id("sand")
        images.append(im)
    segs = _FixedSegmenter().predict(images)

    ref = TraversabilityAnalyser("rover")
    ref.update(pts)
    votes = project_labels(ref.cloud.xyz, cams, segs)
    want = ref.add_class_votes(votes.indices, votes.class_ids, votes.weights)

    ana = TraversabilityAnalyser("rover")
    ana.update(pts)
    projected = []
    real = labels_module.project_labels
    monkeypatch.setattr(
        labels_module, "project_labels", lambda xyz, *a, **k: projected.append(len(xyz)) or real(xyz, *a, **k)
    )
    got = apply_camera_labels(ana, images, cams, segmenter=_FixedSegmenter())
    assert len(want) > 500
    np.testing.assert_array_equal(got, want)
    a, b = ana.cloud, ref.cloud
    np.testing.assert_array_equal(a.class_id, b.class_id)
    np.testing.assert_array_equal(a.traversability, b.traversability)
    assert projected == [len(ana) // 2]  # the near ground's voxels only: the far copy was never read
