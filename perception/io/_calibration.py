"""Camera calibration in ROS ``camera_info`` YAML, and extrinsics as a file of named transforms.

Intrinsics (``calibration/cameras/<name>.yaml`` of monoforce, as written by ROS camera_calibration)::

    image_width: 1920
    image_height: 1200
    camera_name: camera_front
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [...]}    # optional
    projection_matrix: {rows: 3, cols: 4, data: [...]}       # optional

Extrinsics (``calibration/transformations.yaml``): keys ``T_<parent>__<child>`` holding a 4 x 4
row-major ``data`` list (numbers or strings), the pose of ``child`` in ``parent``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._camera import CameraModel
from .._errors import InputError
from ._points import require_file
from ._tf import FrameGraph

__all__ = [
    "DISTORTION_MODELS",
    "camera_from_calibration",
    "camera_from_info",
    "read_camera_info",
    "read_transforms",
]

#: ROS distortion model names understood, with their coefficient counts. The count decides, as in
#: OpenCV: 8 coefficients are read as rational (k1..k6) even when a file says ``plumb_bob``
#: (tradr_2022 does). Fisheye (``equidistant``) is not supported by :class:`CameraModel`.
DISTORTION_MODELS: dict[str, tuple[int, ...]] = {
    "plumb_bob": (0, 4, 5, 8),
    "rational_polynomial": (0, 5, 8),
    "none": (0,),
    "": (0, 4, 5, 8),
}


def _load_yaml(path: Path, what: str) -> Any:
    import yaml

    require_file(path, what)
    try:
        return yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {path}: not valid YAML ({str(exc).splitlines()[0]})") from None


def _matrix(node: object, shape: tuple[int, int] | None, where: str) -> np.ndarray:
    """A ``{rows, cols, data}`` mapping (or a plain list) as a float array of ``shape``."""
    rows = cols = None
    if isinstance(node, Mapping):
        if "data" not in node:
            raise InputError(f"{where}: no 'data' list")
        rows, cols, data = node.get("rows"), node.get("cols"), node["data"]
    else:
        data = node
    if isinstance(data, np.ndarray):
        data = data.ravel().tolist()
    if not isinstance(data, Sequence) or isinstance(data, str):
        raise InputError(f"{where}: 'data' must be a list of numbers, got {type(data).__name__}")
    try:
        flat = np.array([float(v) for v in data], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where}: 'data' holds something that is not a number") from None
    if rows is not None or cols is not None:
        try:  # husky_oru writes only cols for one key: infer the other
            r = int(rows) if rows is not None else flat.size // max(int(cols), 1)  # type: ignore[arg-type]
            c = int(cols) if cols is not None else flat.size // max(r, 1)
        except (TypeError, ValueError):
            raise InputError(f"{where}: rows and cols must be integers, got {rows!r}, {cols!r}") from None
        if r * c != flat.size:
            raise InputError(f"{where}: rows x cols = {r} x {c} but data has {flat.size} values")
        if shape is not None and (r, c) != shape:
            raise InputError(f"{where}: must be {shape[0]} x {shape[1]}, file says {r} x {c}")
    if shape is None:
        return flat
    if flat.size != shape[0] * shape[1]:
        raise InputError(
            f"{where}: must be {shape[0]} x {shape[1]} ({shape[0] * shape[1]} values), got {flat.size}"
        )
    if not np.all(np.isfinite(flat)):
        raise InputError(f"{where}: contains NaN or inf")
    return flat.reshape(shape)


def camera_from_info(
    width: int,
    height: int,
    K: object,
    D: object = (),
    distortion_model: str = "plumb_bob",
    *,
    name: str = "camera",
    T_cam_from_ref: np.ndarray | None = None,
    where: str = "camera_info",
) -> CameraModel:
    """A :class:`CameraModel` from the fields of a ROS CameraInfo (message or YAML).

    Parameters
    ----------
    width, height : int
        Image size, pixels.
    K : 9 numbers or (3, 3)
        Intrinsic matrix, row-major, pixels.
    D : sequence of 0, 4, 5 or 8 numbers
        Distortion coefficients, OpenCV order.
    distortion_model : str
        ``plumb_bob``, ``rational_polynomial`` or ``none``; see :data:`DISTORTION_MODELS`.
    name : str
        Camera name.
    T_cam_from_ref : (4, 4) ndarray, optional
        Extrinsic (reference frame -> optical frame); identity when not given.
    where : str
        Named in errors (file or topic).

    Raises
    ------
    InputError
        Wrong matrix size, an unknown distortion model or coefficient count, a non-positive size.
    """
    model = str(distortion_model or "").strip().lower()
    if model not in DISTORTION_MODELS:
        raise InputError(
            f"{where}: distortion_model {distortion_model!r} is not supported "
            f"(supported: {', '.join(m for m in DISTORTION_MODELS if m)})"
        )
    K_arr = _matrix(K, (3, 3), f"{where}: camera_matrix")
    D_arr = np.asarray([float(v) for v in np.asarray(D, dtype=object).ravel()], dtype=np.float64)
    if D_arr.size not in DISTORTION_MODELS[model]:
        raise InputError(
            f"{where}: distortion model {model or '(unset)'} needs "
            f"{' or '.join(map(str, DISTORTION_MODELS[model]))} coefficients, got {D_arr.size}"
        )
    if D_arr.size == 0:
        D_arr = np.zeros(5)
    try:
        return CameraModel(
            int(width),
            int(height),
            K_arr,
            D_arr,
            np.eye(4) if T_cam_from_ref is None else T_cam_from_ref,
            name=name,
        )
    except (InputError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: {exc}") from None


def read_camera_info(
    path: str | Path, *, T_cam_from_ref: np.ndarray | None = None, name: str | None = None
) -> CameraModel:
    """Read a ROS camera_info YAML file (``camera_calibration`` output) into a :class:`CameraModel`.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    T_cam_from_ref : (4, 4) ndarray, optional
        Extrinsic to attach (reference frame -> optical frame); identity when not given.
    name : str, optional
        Camera name; default the file's ``camera_name`` or the file stem.

    Returns
    -------
    CameraModel
        ``K`` and ``D`` as in the file (images are taken raw, not rectified; ``projection_matrix``
        and ``rectification_matrix`` are checked for size but not used).

    Raises
    ------
    InputError
        Missing file, missing key (named), wrong matrix size (named), bad distortion model.
    """
    path = Path(path)
    doc = _load_yaml(path, "camera calibration")
    if not isinstance(doc, Mapping):
        raise InputError(f"camera calibration {path}: expected a mapping of keys, got {type(doc).__name__}")
    where = f"camera calibration {path}"
    for key in ("image_width", "image_height", "camera_matrix"):
        if key not in doc:
            raise InputError(f"{where}: missing key {key!r}")
    for key, shape in (("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4))):
        if key in doc:
            _matrix(doc[key], shape, f"{where}: {key}")
    dist = doc.get("distortion_coefficients", ())
    D = _matrix(dist, None, f"{where}: distortion_coefficients") if dist else ()
    try:
        width, height = int(doc["image_width"]), int(doc["image_height"])
    except (TypeError, ValueError):
        raise InputError(f"{where}: image_width/image_height must be integers") from None
    return camera_from_info(
        width,
        height,
        doc["camera_matrix"],
        D,
        doc.get("distortion_model", "plumb_bob"),
        name=name or str(doc.get("camera_name") or path.stem),
        T_cam_from_ref=T_cam_from_ref,
        where=where,
    )


def read_transforms(path: str | Path) -> FrameGraph:
    """Read a file of named extrinsics, ``T_<parent>__<child>: {rows: 4, cols: 4, data: [16 values]}``.

    Parameters
    ----------
    path : str or Path
        YAML file (``calibration/transformations.yaml`` of monoforce).

    Returns
    -------
    FrameGraph
        Static edges ``(parent, child) -> T_parent_from_child``; rotations re-orthonormalised.

    Raises
    ------
    InputError
        A key not of the form ``T_<parent>__<child>``, a matrix that is not 4 x 4 or not rigid
        (naming the key).
    """
    path = Path(path)
    doc = _load_yaml(path, "transform file")
    if not isinstance(doc, Mapping) or not doc:
        raise InputError(f"transform file {path}: expected keys T_<parent>__<child>")
    static: dict[tuple[str, str], np.ndarray] = {}
    for key, node in doc.items():
        key = str(key)
        parent, sep, child = key[2:].partition("__")
        if not key.startswith("T_") or not sep or not parent or not child:
            raise InputError(f"transform file {path}: key {key!r} is not of the form T_<parent>__<child>")
        where = f"transform file {path}, key {key}"
        T = _matrix(node, (4, 4), where)
        try:
            graph = FrameGraph(static={(parent, child): T})
        except InputError as exc:
            raise InputError(f"{where}: {str(exc).split(': ', 1)[-1]}") from None
        static[(parent, child)] = graph.static[(parent, child)]
    return FrameGraph(static=static)


def camera_from_calibration(
    calibration_dir: str | Path,
    camera: str = "camera_front",
    *,
    ref_frame: str = "os_sensor",
    intrinsics: str | Path | None = None,
) -> CameraModel:
    """A camera of a monoforce-style ``calibration/`` folder, with its extrinsic to ``ref_frame``.

    Parameters
    ----------
    calibration_dir : str or Path
        Folder holding ``transformations.yaml`` and ``cameras/<camera>.yaml``.
    camera : str
        Camera name: the YAML file stem and the optical frame in the transforms.
    ref_frame : str
        Frame the camera's ``T_cam_from_ref`` maps from: the cloud's frame (``os_sensor`` for
        monoforce's Ouster clouds).
    intrinsics : str or Path, optional
        A camera_info YAML to use instead of ``cameras/<camera>.yaml`` (marv and tradr of the
        shared data ship extrinsics but no intrinsics).

    Raises
    ------
    InputError
        No intrinsics file (naming what the folder has), unknown frames, bad matrices.
    """
    root = Path(calibration_dir)
    yaml_path = Path(intrinsics) if intrinsics is not None else root / "cameras" / f"{camera}.yaml"
    if not yaml_path.is_file():
        have = (
            sorted(p.stem for p in (root / "cameras").glob("*.yaml")) if (root / "cameras").is_dir() else []
        )
        raise InputError(
            f"calibration {root}: no intrinsics {yaml_path} for camera {camera!r} "
            f"(cameras with intrinsics: {', '.join(have) if have else 'none'}); pass intrinsics=FILE"
        )
    graph = read_transforms(root / "transformations.yaml")
    T = graph.lookup(camera, ref_frame)
    return read_camera_info(yaml_path, T_cam_from_ref=T, name=camera)
