"""Inputs a reader could misread silently: transposed arrays, other .bin layouts, folders, stamp units."""

from __future__ import annotations

import numpy as np
import pytest

from perception import InputError
from perception.io import read_cloud, read_cloud_fields, read_pose_csv

RNG = np.random.default_rng(11)
PTS = RNG.normal(scale=8.0, size=(400, 3))


def test_a_transposed_array_is_refused_a_small_wide_cloud_is_not(tmp_path):
    np.save(tmp_path / "t.npy", PTS.T)
    with pytest.raises(InputError, match=r"shape \(3, 400\) looks transposed.*arr\.T"):
        read_cloud(tmp_path / "t.npy")
    np.savez(tmp_path / "t.npz", points=PTS.T)
    with pytest.raises(InputError, match="looks transposed"):
        read_cloud(tmp_path / "t.npz")
    # three points with colour and normals: (3, 9) is a cloud
    np.save(tmp_path / "few.npy", np.hstack([PTS[:3], np.ones((3, 6))]))
    f = read_cloud_fields(tmp_path / "few.npy")
    assert f["xyz"].shape == (3, 3) and f["extra"].shape == (3, 6)


def test_nuscenes_pcd_bin_is_float32_x5(tmp_path):
    data = np.hstack([PTS, RNG.uniform(0, 255, (400, 1)), RNG.integers(0, 32, (400, 1))]).astype("<f4")
    data.tofile(tmp_path / "n008__LIDAR_TOP__1533151603547590.pcd.bin")
    f = read_cloud_fields(tmp_path / "n008__LIDAR_TOP__1533151603547590.pcd.bin")
    np.testing.assert_array_equal(f["xyz"], data[:, :3].astype(np.float64))
    np.testing.assert_array_equal(f["intensity"], data[:, 3])
    np.testing.assert_array_equal(f["ring"], data[:, 4])
    (tmp_path / "odd.pcd.bin").write_bytes(data[:7].tobytes()[:-4])  # 136 bytes: not whole points
    with pytest.raises(InputError, match=r"nuScenes \.pcd\.bin must hold float32 x 5"):
        read_cloud(tmp_path / "odd.pcd.bin")


def test_a_bin_of_another_layout_is_refused(tmp_path):
    # float64 x 4 read as KITTI's float32 x 4: the high words make coordinates of 1e20 m and more
    np.hstack([PTS + 100.0, np.ones((400, 1))]).astype("<f8").tofile(tmp_path / "f64.bin")
    with pytest.raises(InputError, match=r"coordinates up to .* m: not KITTI \.bin's float32 x 4 layout"):
        read_cloud(tmp_path / "f64.bin")
    np.hstack([PTS, np.ones((400, 1))]).astype("<f4").tofile(tmp_path / "ok.bin")
    assert read_cloud(tmp_path / "ok.bin").shape == (400, 3)


def test_a_folder_is_named_as_one(tmp_path):
    (tmp_path / "scans").mkdir()
    with pytest.raises(InputError, match=r"cloud .*scans is a folder, not a file$"):
        read_cloud(tmp_path / "scans")
    bag = tmp_path / "run_bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    with pytest.raises(InputError, match=r"is a folder, not a file \(a ROS 2 bag: read it with --bag\)"):
        read_cloud(bag)
    with pytest.raises(InputError, match=r"pose file .* is a folder"):
        read_pose_csv(bag)
    with pytest.raises(InputError, match=r"cloud .*none\.ply does not exist"):
        read_cloud(tmp_path / "none.ply")


def _pose_rows(stamps: list[str]) -> str:
    return "".join(f"{t},1,0,0,{k},0,1,0,0,0,0,1,0\n" for k, t in enumerate(stamps))


@pytest.mark.parametrize(("unit", "scale"), [("s", None), ("ms", 10**3), ("us", 10**6), ("ns", 10**9)])
def test_pose_stamps_in_seconds_or_integer_ms_us_ns(tmp_path, unit, scale):
    seconds = [1666877650, 1666877651, 1666877652]
    written = (
        [f"{t}.25" for t in seconds] if scale is None else [str(t * scale + scale // 4) for t in seconds]
    )
    (tmp_path / f"{unit}.csv").write_text(_pose_rows(written))
    track = read_pose_csv(tmp_path / f"{unit}.csv")
    assert track.stamps_ns.tolist() == [t * 10**9 + 250_000_000 for t in seconds]


def test_pose_stamps_of_no_unit_are_refused_by_name(tmp_path):
    (tmp_path / "dec.csv").write_text(_pose_rows(["1666877650000.5", "1666877651000.5"]))
    with pytest.raises(InputError, match=r"pose file .*dec\.csv: stamps up to .* with decimals"):
        read_pose_csv(tmp_path / "dec.csv")
    (tmp_path / "big.csv").write_text(_pose_rows(["1" + "0" * 22, "2" + "0" * 22]))
    with pytest.raises(
        InputError, match=r"pose file .*big\.csv: stamp .* too large for seconds, ms, us or ns"
    ):
        read_pose_csv(tmp_path / "big.csv")


def test_a_twelve_bit_png_is_not_black(tmp_path):
    cv2 = pytest.importorskip("cv2")
    from perception.io import read_image

    grey = RNG.integers(0, 4096, (20, 30)).astype(np.uint16)
    grey[0, 0] = 4095
    cv2.imwrite(str(tmp_path / "g16.png"), grey)
    rgb = read_image(tmp_path / "g16.png")
    np.testing.assert_array_equal(rgb[..., 0], (grey >> 4).astype(np.uint8))
    assert rgb.max() == 255
