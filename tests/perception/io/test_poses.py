"""Stamps, pose CSVs, interpolation (linear + SLERP) and the frame graph."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from perception import InputError
from perception.io import (
    FrameGraph,
    PoseCoverageError,
    PoseTrack,
    as_rigid,
    invert_rigid,
    parse_stamp,
    read_pose_csv,
    stamp_from_path,
)

S = 1_000_000_000


def test_stamps():
    assert stamp_from_path("a/1727353472_601360559.npz") == 1727353472_601360559
    assert stamp_from_path("1666877643_267394304_camera_front.png") == 1666877643_267394304
    assert stamp_from_path("1727353472.5.pcd") == 1727353472_500000000
    assert stamp_from_path("12_5.bin") == 12_000000005  # after '_' the digits are nanoseconds
    with pytest.raises(InputError, match=r"cannot read a stamp from the file name '000001\.bin'"):
        stamp_from_path("000001.bin")
    assert parse_stamp("1714571311.192420483") == 1714571311_192420483
    assert parse_stamp(" 1666877650.2679234") == 1666877650_267923400
    assert parse_stamp("17") == 17 * S and parse_stamp("1.5e1") == 15 * S
    with pytest.raises(InputError, match="not a number"):
        parse_stamp("noon")


def _write_csv(path, stamps_s, T, header=True):
    rows = [",".join([s, *(f"{v:.12g}" for v in M[:3].ravel())]) for s, M in zip(stamps_s, T, strict=True)]
    path.write_text(
        ("stamp, T00, T01, T02, T03, T10, T11, T12, T13, T20, T21, T22, T23\n" if header else "")
        + "\n".join(rows)
        + "\n"
    )
    return path


def _poses(n, seed=0):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.3, size=(n, 3))).as_matrix()
    T[:, :3, 3] = rng.normal(scale=3.0, size=(n, 3))
    return T


def test_csv_round_trip_and_exact_stamps(tmp_path):
    T = _poses(4)
    stamps = ["100.000000001", "100.5", "101.25", "103"]
    track = read_pose_csv(_write_csv(tmp_path / "p.csv", stamps, T), frame_id="map", child_frame="os_sensor")
    assert track.stamps_ns.tolist() == [100 * S + 1, 100 * S + S // 2, 101 * S + S // 4, 103 * S]
    got = track.at(track.stamps_ns)
    np.testing.assert_allclose(got, T, atol=1e-9)
    assert (track.frame_id, track.child_frame) == ("map", "os_sensor")
    # no header line, rows out of order: sorted
    track2 = read_pose_csv(_write_csv(tmp_path / "q.csv", stamps[::-1], T[::-1], header=False))
    np.testing.assert_allclose(track2.at(track.stamps_ns), T, atol=1e-9)


def test_interpolation_linear_and_slerp():
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    T[1, :3, 3] = [2.0, 0, 0]
    track = PoseTrack.from_matrices([0, S], T)
    mid = track.at([S // 4])[0]
    np.testing.assert_allclose(mid[:3, 3], [0.5, 0, 0])
    np.testing.assert_allclose(Rotation.from_matrix(mid[:3, :3]).as_euler("zyx", degrees=True), [22.5, 0, 0])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), alpha=st.floats(0.0, 1.0))
def test_slerp_moves_at_constant_rate(seed, alpha):
    T = _poses(2, seed)
    track = PoseTrack.from_matrices([10 * S, 11 * S], T)
    P = track.at([10 * S + round(alpha * S)])[0]
    r0, r1, r = (Rotation.from_matrix(M[:3, :3]) for M in (T[0], T[1], P))
    total = (r0.inv() * r1).magnitude()
    assert (r0.inv() * r).magnitude() == pytest.approx(alpha * total, abs=1e-6)
    assert (r.inv() * r1).magnitude() == pytest.approx((1 - alpha) * total, abs=1e-6)
    np.testing.assert_allclose(P[:3, 3], (1 - alpha) * T[0, :3, 3] + alpha * T[1, :3, 3], atol=1e-6)
    np.testing.assert_allclose(P[:3, :3] @ P[:3, :3].T, np.eye(3), atol=1e-9)


def test_coverage_errors():
    track = PoseTrack.from_matrices([10 * S, 11 * S, 20 * S], _poses(3), child_frame="os_sensor")
    with pytest.raises(
        PoseCoverageError,
        match=r"stamp 9\.500000000 is outside the poses of os_sensor in world "
        r"\(10\.000000000 \.\. 20\.000000000, tolerance 0\.1 s\)",
    ):
        track.at([10 * S, 9 * S + S // 2])
    assert isinstance(PoseCoverageError("x"), InputError)
    np.testing.assert_allclose(track.at([20 * S + S // 20])[0], track.at([20 * S])[0])  # within tolerance
    with pytest.raises(PoseCoverageError, match=r"gap of 9\.000 s"):
        track.at([15 * S])
    assert track.at([15 * S], max_gap_s=10).shape == (1, 4, 4)
    single = PoseTrack.from_matrices([5 * S], _poses(1))
    np.testing.assert_allclose(single.at([5 * S]), _poses(1), atol=1e-12)


def test_bad_pose_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_pose_csv(tmp_path / "none.csv")
    (tmp_path / "short.csv").write_text("stamp,a\n1.0,1,0,0,0,0,1,0,0,0,0,1\n")
    with pytest.raises(InputError, match="line 2: expected stamp \\+ 12 values, got 12"):
        read_pose_csv(tmp_path / "short.csv")
    (tmp_path / "rot.csv").write_text("1.0,2,0,0,0,0,1,0,0,0,0,1,0\n")
    with pytest.raises(InputError, match=r"rot\.csv: .*not a rotation"):
        read_pose_csv(tmp_path / "rot.csv")
    (tmp_path / "dup.csv").write_text("1.0,1,0,0,0,0,1,0,0,0,0,1,0\n1.0,1,0,0,0,0,1,0,0,0,0,1,0\n")
    with pytest.raises(InputError, match="repeated stamps"):
        read_pose_csv(tmp_path / "dup.csv")
    (tmp_path / "txt.csv").write_text("1.0,1,0,0,0,0,1,0,0,0,0,1,zero\n")
    with pytest.raises(InputError, match="line 1: not numbers"):
        read_pose_csv(tmp_path / "txt.csv")


def test_monoforce_pose_files(shared_data):
    root = shared_data / "monoforce"
    # tradr: the scan's stamp is one of the pose stamps -> that pose exactly
    track = read_pose_csv(root / "tradr" / "poses" / "lidar_poses.csv")
    stamp = stamp_from_path("1725981157_851716757.npz")
    i = int(np.flatnonzero(track.stamps_ns == stamp)[0])
    np.testing.assert_allclose(track.at([stamp])[0][:3, 3], track.translations[i], atol=1e-12)
    # marv: the scan was recorded half an hour after the last pose
    marv = read_pose_csv(root / "marv" / "poses" / "lidar_poses.csv")
    with pytest.raises(
        PoseCoverageError, match=r"stamp 1727353472\.601360559 is outside .* 1727351656\.718612432"
    ):
        marv.at([stamp_from_path("1727353472_601360559.npz")])


def test_frame_graph_tracks_and_inverse():
    Rz = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    lidar = np.eye(4)
    lidar[:3, 3] = [0.0, 0.0, 1.0]
    moving = np.tile(np.eye(4), (2, 1, 1))
    moving[:, :3, 3] = [[0, 0, 0], [10, 0, 0]]
    moving[1, :3, :3] = Rz
    g = FrameGraph(
        static={("base", "lidar"): lidar},
        tracks={
            ("odom", "base"): PoseTrack.from_matrices([0, 4 * S], moving, frame_id="odom", child_frame="base")
        },
    )
    assert g.root_of("lidar") == "odom" and g.roots() == ("odom",)
    T = g.lookup("odom", "lidar", 2 * S)
    np.testing.assert_allclose(T[:3, 3], [5, 0, 1])
    np.testing.assert_allclose(g.lookup("lidar", "odom", 2 * S), invert_rigid(T), atol=1e-12)
    assert [e[:2] for e in g.path("odom", "lidar")] == [("base", "lidar"), ("odom", "base")]
    with pytest.raises(InputError, match="a stamp is needed"):
        g.lookup("odom", "lidar")
    np.testing.assert_allclose(g.lookup("lidar", "lidar"), np.eye(4))


def test_as_rigid_cleans_rounded_rotations():
    R = np.round(Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix(), 3)
    T = np.eye(4)
    T[:3, :3] = R
    out = as_rigid(T, "x")
    np.testing.assert_allclose(out[:3, :3] @ out[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(out[:3, :3], R, atol=2e-3)
    with pytest.raises(InputError, match="x: a transform must be 4 x 4"):
        as_rigid(np.eye(3), "x")
    with pytest.raises(InputError, match="NaN"):
        as_rigid(np.full((4, 4), np.nan), "x")
