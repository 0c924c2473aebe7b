"""Real scans of ``../shared/data/monoforce`` through ``analyse_files``, for the small rover.

Every region and threshold below was read off the figures of ``docs/real-data.md``
(``bench/real_demos.py``) and the camera images, and is stated in the robot's base frame
(x ahead, y left, m):

- husky (grass field with dirt mounds; its scan is 7 s before the first pose, so it is placed
  with the lidar-to-base_link extrinsic): the mown field behind-right of the robot and the bare
  track straight ahead are flat and traversable.
- tradr_2022 (a pose at the scan stamp; front camera): short grass up to ~4 m ahead rising a few
  degrees, then a bank with tall weeds 4.5-6.5 m ahead that rises ~1 m: too steep for the rover.
  The front camera labels only points ahead of the robot, and the near ground mostly grass.
"""

from __future__ import annotations

import numpy as np
import pytest

from perception import CLASS_NAMES, load_vehicle
from perception._analyse_files import analyse_files
from perception.io import invert_rigid, iter_file_frames, read_transforms


def _base_frame(cloud, T_world_base):
    """x ahead, y left of the robot's base, m (ground plane)."""
    rel = cloud.xyz[:, :2] - T_world_base[:2, 3]
    ahead = T_world_base[:2, 0] / np.linalg.norm(T_world_base[:2, 0])
    left = np.array([-ahead[1], ahead[0]])
    return rel @ ahead, rel @ left


@pytest.fixture(scope="module")
def husky(shared_data, tmp_path_factory):
    root = shared_data / "monoforce" / "husky"
    (scan,) = (root / "clouds").glob("*.npz")
    out = tmp_path_factory.mktemp("husky") / "husky.npz"
    cloud = analyse_files(
        [scan],
        "rover",
        out,
        extrinsics=root / "calibration" / "transformations.yaml",
        world_frame="base_link",
    )
    return cloud, *_base_frame(cloud, np.eye(4))


def _tradr_2022(shared_data, tmp_path_factory, *, camera: bool):
    root = shared_data / "monoforce" / "tradr_2022"
    (scan,) = (root / "clouds").glob("*.npz")
    (image,) = (root / "images").glob("*_camera_front.png")
    poses = root / "poses" / "lidar_poses.csv"
    out = tmp_path_factory.mktemp("tradr_2022") / "tradr_2022.npz"
    labels = {"images": [image], "cameras": [root / "calibration" / "cameras" / "camera_front.yaml"]}
    cloud = analyse_files([scan], "rover", out, poses=poses, **(labels if camera else {}))
    (frame,) = iter_file_frames([scan], poses=poses)
    T_base_lidar = read_transforms(root / "calibration" / "transformations.yaml").lookup(
        "base_link", "os_sensor"
    )
    return cloud, *_base_frame(cloud, frame.T_world_from_sensor @ invert_rigid(T_base_lidar))


@pytest.fixture(scope="module")
def tradr_2022(shared_data, tmp_path_factory):
    """With the front camera's labels."""
    return _tradr_2022(shared_data, tmp_path_factory, camera=True)


@pytest.fixture(scope="module")
def tradr_2022_geometry(shared_data, tmp_path_factory):
    """Geometry only (g = ground.unknown everywhere)."""
    return _tradr_2022(shared_data, tmp_path_factory, camera=False)


def _near_and_bank(cloud, x, y):
    s = cloud.surface
    near = s & (x > 0.5) & (x < 3) & (np.abs(y) < x)
    bank = s & (x > 4.5) & (x < 6.5) & (np.abs(y) < 0.8 * x)
    assert near.sum() > 500 and bank.sum() > 500
    return near, bank


def test_husky_grass_field_and_track_are_traversable(husky):
    cloud, x, y = husky
    assert cloud.frame_id == "base_link" and len(cloud) > 10_000
    T, s = cloud.traversability, cloud.surface
    field = s & (x < 0) & (y < 0) & (np.hypot(x, y) > 1) & (np.hypot(x, y) < 4)
    assert field.sum() > 500
    # geometry only: T = (1 - ground.unknown) x the geometric factor (measured 0.93, and 0.91 x 0.75)
    flat = 1 - load_vehicle("rover").ground_factor(-1)
    assert np.mean(T[field] > 0) > 0.85 and np.nanmedian(T[field]) > 0.8 * flat
    assert np.nanmedian(cloud.slope_deg[field]) < 6  # measured 3.8 deg: base_link is level here
    # farther out the rings are 0.3-0.6 m apart: one ring per 0.25 m disc, the grown (1 m) disc
    # finds the plane (the single radius gave 36 % T > 0, median slope 9.5 deg)
    far = s & (x < 0) & (y < 0) & (np.hypot(x, y) > 4) & (np.hypot(x, y) < 6)
    assert far.sum() > 300 and np.mean(T[far] > 0) > 0.85  # measured 0.91
    assert np.nanmedian(cloud.slope_deg[far]) < 6  # measured 4.0 deg
    track = s & (x > 1) & (x < 3) & (np.abs(y) < 1)
    # measured: all > 0, median 0.94 x 0.75
    assert track.sum() > 200 and np.all(T[track] > 0) and np.nanmedian(T[track]) > 0.85 * flat


def test_tradr_2022_bank_is_steep_and_lethal_the_grass_before_it_is_not(tradr_2022_geometry):
    """The geometric part: slopes and steps alone (no camera)."""
    cloud, x, y = tradr_2022_geometry
    assert cloud.frame_id == "world"
    T = cloud.traversability
    near, bank = _near_and_bank(cloud, x, y)
    assert np.nanmedian(cloud.slope_deg[near]) < 8 and np.mean(T[near] > 0) > 0.8  # measured 5.5 deg, 0.89
    # the bank's ground: 22-28 deg against the rover's 25, so about half of it is lethal by its slope
    # (the weeds on it are vegetation over that ground now, not a wall of steps: docs/method.md)
    assert np.nanmedian(cloud.slope_deg[bank]) > 18 and np.mean(T[bank] == 0) > 0.5  # measured 23 deg, 0.60
    assert np.nanmedian(cloud.slope_deg[bank]) > np.nanmedian(cloud.slope_deg[near]) + 10
    assert np.nanmedian(T[bank]) < np.nanmedian(T[near]) - 0.3


def test_tradr_2022_camera_keeps_the_grass_before_the_bank_traversable(tradr_2022):
    """The camera part: the labels (g) may slow the near grass down but not make it lethal."""
    cloud, x, y = tradr_2022
    T = cloud.traversability
    near, bank = _near_and_bank(cloud, x, y)
    # 0.935 with the shipped model (0.93 with the one before it and with geometry alone); 0.82 with the
    # model of commit 33e4379, 0.59 with the one after it (it labelled the near grass tree and bush, g = 1)
    assert np.mean(T[near] > 0) > 0.7
    # the labels keep the bank as lethal as its geometry (measured 0.64; geometry alone 0.61, since the
    # weeds on it count as vegetation over the ground: 0.79 before)
    assert np.mean(T[bank] == 0) > 0.5


def test_tradr_2022_camera_labels_the_ground_ahead(tradr_2022):
    cloud, x, y = tradr_2022
    labelled = cloud.class_id >= 0
    assert (
        labelled.sum() > 1000
    )  # measured 2279 (1670 with the model before): unsure pixels and sky give no vote
    # the front camera (~75 deg wide) sees only what is ahead: never a point behind the robot
    assert np.all(x[labelled] > 0.3) and np.all(np.abs(y[labelled]) < 1.05 * x[labelled])


def test_tradr_2022_camera_labels_the_near_ground_grass(tradr_2022):
    cloud, x, y = tradr_2022
    labelled = cloud.class_id >= 0
    near = cloud.surface & labelled & (x > 0.5) & (x < 3) & (np.abs(y) < x)
    # measured 0.984 with the shipped model (0.998 with the one before it, 0.85 at commit 33e4379)
    assert np.mean(cloud.class_id[near] == CLASS_NAMES.index("grass")) > 0.6
