"""ROS messages to arrays: PointCloud2 of any layout, images of each encoding, CameraInfo."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import InputError
from perception.io import (
    IMAGE_ENCODINGS,
    camera_info_to_camera,
    compressed_image_to_rgb,
    image_to_rgb,
    pointcloud2_to_fields,
)

S = 1_000_000_000


def _layout(order, xyz_type, extra, gap, big):
    """A structured dtype with the fields in ``order``, ``gap`` bytes of padding after each."""
    e = ">" if big else "<"
    types = {
        "x": xyz_type,
        "y": xyz_type,
        "z": xyz_type,
        "intensity": "f4",
        "ring": "u2",
        "t": "u4",
        "rgb": "u1",
    }
    names = [n for n in order if n in ("x", "y", "z") or n in extra]
    formats, offsets, off = [], [], 0
    for n in names:
        fmt = (e + types[n], (3,)) if n == "rgb" else e + types[n]
        formats.append(fmt)
        offsets.append(off)
        off += np.dtype(fmt).itemsize + gap
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": off + 3})


@settings(max_examples=60, deadline=None)
@given(
    order=st.permutations(["x", "y", "z", "intensity", "ring", "t", "rgb"]),
    xyz_type=st.sampled_from(["f4", "f8"]),
    extra=st.sets(st.sampled_from(["intensity", "ring", "t", "rgb"])),
    gap=st.integers(0, 5),
    big=st.booleans(),
    height=st.sampled_from([1, 2, 4]),
    row_pad=st.integers(0, 9),
    seed=st.integers(0, 1000),
)
def test_pointcloud2_any_layout(ros2, order, xyz_type, extra, gap, big, height, row_pad, seed):
    rng = np.random.default_rng(seed)
    dt = _layout(order, xyz_type, extra, gap, big)
    rec = np.zeros(8 * height, dtype=dt)
    xyz = rng.normal(size=(len(rec), 3)) + 5.0
    rec["x"], rec["y"], rec["z"] = xyz.T
    for name in extra:
        rec[name] = rng.integers(0, 200, size=rec[name].shape)
    msg = ros2.cloud(S, "os_sensor", rec, height=height, row_pad=row_pad if height > 1 else 0)
    out = pointcloud2_to_fields(msg)
    np.testing.assert_allclose(out["xyz"], xyz.astype(xyz_type), rtol=1e-7)
    assert set(out) == {"xyz", *extra}
    for name in extra:
        np.testing.assert_array_equal(out[name], rec[name])
        assert out[name].dtype.isnative


def test_pointcloud2_organised_no_returns_and_errors(ros1):
    rec = np.zeros(6, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    rec["x"] = [1, 0, 2, 0, np.nan, 3]
    out = pointcloud2_to_fields(ros1.cloud(S, "l", rec, height=2))
    assert np.isnan(out["xyz"][[1, 3, 4]]).all() and np.isfinite(out["xyz"][[0, 2, 5]]).all()
    assert np.isfinite(pointcloud2_to_fields(ros1.cloud(S, "l", rec[[0, 1]]))["xyz"]).all()  # unorganised
    noz = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("intensity", "<f4")])
    with pytest.raises(InputError, match=r"/points: PointCloud2 has no z field \(fields: x, y, intensity\)"):
        pointcloud2_to_fields(ros1.cloud(S, "l", noz), where="/points")
    msg = ros1.cloud(S, "l", rec)
    msg.data = msg.data[:-5]
    with pytest.raises(InputError, match="truncated message"):
        pointcloud2_to_fields(msg)
    msg = ros1.cloud(S, "l", rec)
    msg.fields[2].offset = 10
    with pytest.raises(InputError, match=r"field 'z' .* does not fit point_step 12"):
        pointcloud2_to_fields(msg)
    msg.fields[2].offset, msg.fields[2].datatype = 8, 9
    with pytest.raises(InputError, match="unknown PointField datatype 9"):
        pointcloud2_to_fields(msg)
    empty = pointcloud2_to_fields(ros1.cloud(S, "l", rec[:0]))
    assert empty["xyz"].shape == (0, 3)


RGB = np.random.default_rng(3).integers(0, 256, size=(6, 8, 3), dtype=np.uint8)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "mono8", "mono16", "16UC1", "8UC3"])
def test_raw_images(ros2, encoding):
    gray = RGB[..., 0]
    pixels = {
        "rgb8": RGB,
        "bgr8": RGB[..., ::-1],
        "8UC3": RGB[..., ::-1],
        "rgba8": np.dstack([RGB, np.full(RGB.shape[:2], 255, np.uint8)]),
        "bgra8": np.dstack([RGB[..., ::-1], np.zeros(RGB.shape[:2], np.uint8)]),
        "mono8": gray,
        "mono16": (gray.astype(">u2") << 8) | 0x5A,
        "16UC1": (gray.astype("<u2") << 8) | 0x33,
    }[encoding]
    for pad in (0, 5):
        out = image_to_rgb(ros2.image(S, "cam", np.ascontiguousarray(pixels), encoding, pad=pad))
        assert out.shape == (6, 8, 3) and out.dtype == np.uint8
        expected = np.dstack([gray] * 3) if encoding in ("mono8", "mono16", "16UC1") else RGB
        np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_images_follow_cv_bridge_names(ros2, pattern):
    """A flat colour mosaicked with ``pattern`` demosaics back to that colour."""
    colour = {"r": 200, "g": 120, "b": 40}
    mosaic = np.zeros((8, 8), np.uint8)
    for k, (dy, dx) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        mosaic[dy::2, dx::2] = colour[pattern[k]]
    out = image_to_rgb(ros2.image(S, "cam", mosaic, f"bayer_{pattern}8"))
    np.testing.assert_allclose(out[2:-2, 2:-2].reshape(-1, 3).mean(0), [200, 120, 40], atol=2)


def test_image_errors_and_compressed(ros2):
    with pytest.raises(InputError, match="image encoding 'yuv422' not supported"):
        image_to_rgb(ros2.image(S, "cam", RGB, "yuv422"))
    msg = ros2.image(S, "cam", RGB, "rgb8")
    msg.data = msg.data[:-1]
    with pytest.raises(InputError, match="bytes for a 8 x 6 rgb8 image"):
        image_to_rgb(msg)
    np.testing.assert_array_equal(compressed_image_to_rgb(ros2.compressed(S, "cam", RGB, "png")), RGB)
    jpeg = compressed_image_to_rgb(ros2.compressed(S, "cam", np.full((16, 16, 3), 90, np.uint8), "jpg"))
    assert np.abs(jpeg.astype(int) - 90).max() <= 3
    bad = ros2.compressed(S, "cam", RGB)
    bad.data = bad.data[:20]
    with pytest.raises(InputError, match="cannot decode the 'png' image"):
        compressed_image_to_rgb(bad)
    assert set(IMAGE_ENCODINGS) >= {"rgb8", "bgr8", "mono8", "bayer_rggb8"}


@pytest.mark.parametrize("version", ["ros1", "ros2"])
def test_camera_info(ros1, ros2, version):
    ros = ros1 if version == "ros1" else ros2
    K = [[400.0, 0, 320], [0, 410.0, 240], [0, 0, 1]]
    cam = camera_info_to_camera(ros.camera_info(S, "cam_optical", K, [0.1, -0.01, 0, 0, 0.001], 640, 480))
    np.testing.assert_array_equal(cam.K, K)
    assert cam.dist[0] == 0.1 and cam.name == "cam_optical" and (cam.width, cam.height) == (640, 480)
    rational = camera_info_to_camera(
        ros.camera_info(S, "c", K, np.arange(8) * 0.01, 640, 480, "rational_polynomial")
    )
    assert rational.dist[7] == pytest.approx(0.07)
    with pytest.raises(InputError, match="uncalibrated CameraInfo"):
        camera_info_to_camera(ros.camera_info(S, "c", np.zeros((3, 3)), [], 640, 480))
    with pytest.raises(InputError, match="needs 0 or 4 or 5 or 8 coefficients, got 3"):
        camera_info_to_camera(ros.camera_info(S, "c", K, [0.1, 0, 0], 640, 480))


def test_twelve_bit_mono16_keeps_its_contrast(ros2):
    """A 12-bit camera writes into the low bits of mono16: its top 8 of 12 bits are kept, not of 16."""
    twelve = (RGB[..., 0].astype(np.uint16) << 4) | 0x9  # 0 .. 4089
    out = image_to_rgb(ros2.image(S, "cam", np.ascontiguousarray(twelve.astype(">u2")), "mono16"))
    np.testing.assert_array_equal(out[..., 0], RGB[..., 0])


def test_to_8bit_shifts_by_the_highest_value():
    from perception.io._images import to_8bit

    assert to_8bit(np.array([0, 255], np.uint16)).tolist() == [0, 255]  # 8 bits: no shift
    assert to_8bit(np.array([0, 4095], np.uint16)).tolist() == [0, 255]  # 12 bits: >> 4
    assert to_8bit(np.array([256, 65535], np.uint16)).tolist() == [1, 255]  # 16 bits: >> 8
    assert to_8bit(np.zeros((0,), np.uint16)).dtype == np.uint8
    u8 = np.array([7], np.uint8)
    assert to_8bit(u8) is u8
