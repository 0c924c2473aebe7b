"""Camera calibration files in the formats of ``../shared/data/monoforce/*/calibration``.

* ``cameras/<name>.yaml``: ROS ``camera_info`` (``image_width``, ``image_height``, ``camera_name``,
  ``camera_matrix`` {rows, cols, data}, ``distortion_model``, ``distortion_coefficients``).
* ``transformations.yaml``: ``T_base_link__<frame>``: {rows: 4, cols: 4, data: 16 row-major numbers},
  the pose of ``<frame>`` in ``base_link`` (maps points of the frame into base_link).

The built-in intrinsic ``husky_front`` is the front camera of monoforce's husky sample (BSD-3-Clause,
(c) 2023 Czech Technical University in Prague), 1920 x 1200 with plumb_bob distortion.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception import CameraModel, ConfigError

from ._schema import param

__all__ = [
    "BUILTIN_CAMERAS",
    "CameraSpec",
    "camera_info_yaml",
    "read_camera_info",
    "transformations_yaml",
]

#: name -> (width, height, K row-major, distortion), from monoforce's calibration files.
BUILTIN_CAMERAS: dict[str, tuple[int, int, tuple[float, ...], tuple[float, ...]]] = {
    "husky_front": (
        1920,
        1200,
        (1173.420117337192, 0.0, 955.544423747353, 0.0, 1173.756925663061, 581.524198130408, 0.0, 0.0, 1.0),
        (-0.222735008479, 0.065241670086, -0.000147533707, -0.000156485659, 0.0),
    ),
}


@dataclass(frozen=True)
class CameraSpec:
    """A camera of the sensor rig (``[[sensors.cameras]]``)."""

    name: str = param("camera_front")
    calibration: str = param("husky_front", doc="built-in intrinsics name or a camera_info YAML path")
    width: int | None = param(480, ge=16, le=4096, doc="resize the calibration to this width, px")
    height: int | None = param(300, ge=16, le=4096)
    mount_xyz_m: tuple[float, ...] = param((0.3, 0.0, 1.0), length=3, doc="position on the base, m")
    mount_rpy_deg: tuple[float, ...] = param((0.0, 12.0, 0.0), length=3, doc="roll, pitch (down), yaw")
    every: int = param(1, ge=1, doc="render every n-th scan pose")

    def _check(self) -> list[tuple[str, str]]:
        if (self.width is None) != (self.height is None):
            return [("height", "and 'width' must be given together")]
        if not self.name.replace("_", "").replace("-", "").isalnum():
            return [("name", "must be letters, digits, '_' or '-'")]
        return []

    def intrinsics(self, base_dir: Path | None = None) -> CameraModel:
        """The camera with an identity extrinsic, resized to ``width`` x ``height``."""
        if self.calibration in BUILTIN_CAMERAS:
            w, h, k, dist = BUILTIN_CAMERAS[self.calibration]
            cam = CameraModel(w, h, np.reshape(k, (3, 3)), np.asarray(dist), name=self.name)
        else:
            path = Path(self.calibration)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            cam = read_camera_info(path)
            cam = CameraModel(cam.width, cam.height, cam.K, cam.dist, name=self.name)
        if self.width is not None and self.height is not None:
            cam = cam.scaled(self.width, self.height)
        return cam


def _matrix(node: object, rows: int, cols: int, key: str, path: Path) -> np.ndarray:
    if not isinstance(node, dict) or "data" not in node:
        raise ConfigError(f"{path}: key '{key}' must be a table with 'data'")
    try:
        arr = np.asarray([float(v) for v in node["data"]], dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: key '{key}.data' must hold numbers") from None
    if arr.size != rows * cols and not (key == "distortion_coefficients" and arr.size in (4, 5, 8)):
        raise ConfigError(f"{path}: key '{key}.data' must have {rows * cols} numbers, got {arr.size}")
    return arr if key == "distortion_coefficients" else arr.reshape(rows, cols)


def read_camera_info(path: str | Path) -> CameraModel:
    """Read a ROS camera_info YAML (intrinsics only; the extrinsic is the identity).

    Raises
    ------
    ConfigError
        Missing file, not YAML, or a missing/bad key (named).
    """
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"camera calibration {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a camera_info file (expected a mapping)")
    for key in ("image_width", "image_height", "camera_matrix"):
        if key not in data:
            raise ConfigError(f"{path}: missing key '{key}'")
    K = _matrix(data["camera_matrix"], 3, 3, "camera_matrix", path)
    dist = (
        _matrix(data["distortion_coefficients"], 1, 5, "distortion_coefficients", path)
        if "distortion_coefficients" in data
        else np.zeros(5)
    )
    return CameraModel(
        int(data["image_width"]),
        int(data["image_height"]),
        K,
        dist,
        name=str(data.get("camera_name", path.stem)),
    )


def _floats(a: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):.12f}" for v in np.ravel(a)) + "]"


def camera_info_yaml(camera: CameraModel) -> str:
    """ROS camera_info YAML text of a camera (as in monoforce's ``calibration/cameras``)."""
    dist = camera.dist if np.any(camera.dist[5:]) else camera.dist[:5]
    model = "rational_polynomial" if len(dist) == 8 else "plumb_bob"
    P = np.concatenate([camera.K, np.zeros((3, 1))], axis=1)
    return (
        f"image_width: {camera.width}\n"
        f"image_height: {camera.height}\n"
        f"camera_name: {camera.name}\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: {_floats(camera.K)}\n"
        f"distortion_model: {model}\n"
        f"distortion_coefficients:\n  rows: 1\n  cols: {len(dist)}\n  data: {_floats(dist)}\n"
        f"rectification_matrix:\n  rows: 3\n  cols: 3\n  data: {_floats(np.eye(3))}\n"
        f"projection_matrix:\n  rows: 3\n  cols: 4\n  data: {_floats(P)}\n"
    )


def transformations_yaml(frames: dict[str, np.ndarray]) -> str:
    """``transformations.yaml`` text: one ``T_base_link__<frame>`` entry per (4, 4) pose in base_link."""
    lines = []
    for name, T in frames.items():
        lines.append(f"T_base_link__{name}:")
        lines.append("  cols: 4")
        lines.append("  data:")
        lines.extend(f"  - {float(v):.12f}" for v in np.ravel(T))
        lines.append("  rows: 4")
    return "\n".join(lines) + "\n"
