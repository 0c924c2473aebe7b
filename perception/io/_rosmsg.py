"""ROS messages (as deserialised by ``rosbags``) to numpy arrays and camera models.

Works on the message objects of ROS 1 and ROS 2 alike (field names differ only in CameraInfo:
``K``/``D`` in ROS 1, ``k``/``d`` in ROS 2). Nothing here imports ROS or rosbags.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._camera import CameraModel
from .._errors import InputError
from ._calibration import camera_from_info
from ._images import check_image, to_8bit
from ._points import xyz_from_columns

__all__ = [
    "IMAGE_ENCODINGS",
    "camera_info_to_camera",
    "compressed_image_to_rgb",
    "image_to_rgb",
    "pointcloud2_to_fields",
    "pose_to_matrix",
    "stamp_ns",
]

#: sensor_msgs/PointField datatype -> numpy type code.
_POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}

#: Image encodings understood -> (channels, numpy type code, OpenCV conversion to RGB or None).
#: Bayer names follow cv_bridge (``bayer_rggb8`` is OpenCV's ``BayerBG``).
IMAGE_ENCODINGS: dict[str, tuple[int, str, str | None]] = {
    "rgb8": (3, "u1", None),
    "bgr8": (3, "u1", "COLOR_BGR2RGB"),
    "rgba8": (4, "u1", "COLOR_RGBA2RGB"),
    "bgra8": (4, "u1", "COLOR_BGRA2RGB"),
    "mono8": (1, "u1", "COLOR_GRAY2RGB"),
    "8uc1": (1, "u1", "COLOR_GRAY2RGB"),
    "8uc3": (3, "u1", "COLOR_BGR2RGB"),
    "mono16": (1, "u2", "COLOR_GRAY2RGB"),
    "16uc1": (1, "u2", "COLOR_GRAY2RGB"),
    "bayer_rggb8": (1, "u1", "COLOR_BayerBG2RGB"),
    "bayer_bggr8": (1, "u1", "COLOR_BayerRG2RGB"),
    "bayer_gbrg8": (1, "u1", "COLOR_BayerGR2RGB"),
    "bayer_grbg8": (1, "u1", "COLOR_BayerGB2RGB"),
}


def stamp_ns(msg: Any) -> int:
    """The ``header.stamp`` of a message (or a bare Time), ns since the epoch."""
    t = getattr(msg, "header", msg)
    t = getattr(t, "stamp", t)
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def pointcloud2_to_fields(msg: Any, *, where: str = "PointCloud2") -> dict[str, np.ndarray]:
    """Decode a sensor_msgs/PointCloud2 of any field layout.

    Parameters
    ----------
    msg : sensor_msgs/PointCloud2
        ``fields`` (name, offset, datatype, count), ``point_step``, ``row_step``, ``height``,
        ``width``, ``is_bigendian``, ``data``; padding between fields and at row ends is skipped.
    where : str
        Named in errors (the topic).

    Returns
    -------
    dict of str to ndarray
        ``"xyz"``: (height * width, 3) float64, m, in ``msg.header.frame_id``; NaN/inf kept, and
        in an organised cloud (height > 1) all-zero points (no return) set to NaN. Each other
        field by name in its own dtype (native byte order), (N,) or (N, count).

    Raises
    ------
    InputError
        No x, y or z field (listing the fields it has), a field beyond ``point_step``, an unknown
        datatype, or less data than ``row_step * height``.
    """
    names = [f.name for f in msg.fields]
    missing = [k for k in ("x", "y", "z") if k not in names]
    if missing:
        raise InputError(
            f"{where}: PointCloud2 has no {', '.join(missing)} field (fields: {', '.join(names) or 'none'})"
        )
    order = ">" if msg.is_bigendian else "<"
    point_step, width, height = int(msg.point_step), int(msg.width), int(msg.height)
    spec: dict[str, list[Any]] = {"names": [], "formats": [], "offsets": []}
    for f in msg.fields:
        if f.name in spec["names"]:
            continue
        code = _POINTFIELD_TYPES.get(int(f.datatype))
        if code is None:
            raise InputError(f"{where}: field {f.name!r} has unknown PointField datatype {f.datatype}")
        count = max(int(f.count), 1)
        if f.name in ("x", "y", "z") and count != 1:
            raise InputError(f"{where}: field {f.name!r} has count {count}; x, y and z must have count 1")
        size = np.dtype(code).itemsize * count
        if int(f.offset) + size > point_step:
            raise InputError(
                f"{where}: field {f.name!r} (offset {f.offset}, {size} bytes) does not fit point_step {point_step}"
            )
        spec["names"].append(f.name)
        spec["formats"].append((order + code, (count,)) if count > 1 else order + code)
        spec["offsets"].append(int(f.offset))
    dtype = np.dtype({**spec, "itemsize": point_step})
    data = np.asarray(msg.data, dtype=np.uint8).ravel()
    n = width * height
    row_bytes = width * point_step
    row_step = int(msg.row_step) if height > 1 or int(msg.row_step) else row_bytes
    if row_step < row_bytes:
        raise InputError(f"{where}: row_step {row_step} < width x point_step = {width} x {point_step}")
    need = row_step * (height - 1) + row_bytes if n else 0
    if data.size < need:
        raise InputError(f"{where}: {data.size} bytes of data, the layout needs {need} (truncated message)")
    if n == 0:
        rows = np.zeros(0, dtype=dtype)
    elif row_step == row_bytes:
        rows = data[: n * point_step].view(dtype)
    else:  # padded rows: drop the tail of each row, then view
        rows = np.lib.stride_tricks.as_strided(data, (height, row_bytes), (row_step, 1)).copy().view(dtype)
        rows = rows.reshape(-1)
    out = {"xyz": xyz_from_columns(rows["x"], rows["y"], rows["z"], organised=height > 1)}
    for name in spec["names"]:
        if name not in ("x", "y", "z"):
            col = rows[name]
            out[name] = col.astype(col.dtype.newbyteorder("="))
    return out


def image_to_rgb(msg: Any, *, where: str = "Image") -> np.ndarray:
    """Decode a sensor_msgs/Image to RGB.

    Returns
    -------
    (H, W, 3) uint8 ndarray
        RGB. Mono images are repeated over the channels; 16-bit images are brought to 8 bits by the
        power of two that fits their highest value (:func:`perception.io._images.to_8bit`).

    Raises
    ------
    InputError
        An encoding not in :data:`IMAGE_ENCODINGS`, or less data than ``step * height``.
    """
    import cv2

    enc = str(msg.encoding).lower()
    if enc not in IMAGE_ENCODINGS:
        raise InputError(
            f"{where}: image encoding {msg.encoding!r} not supported ({', '.join(IMAGE_ENCODINGS)})"
        )
    ch, code, conv = IMAGE_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dt = np.dtype(code).newbyteorder(">" if msg.is_bigendian else "<")
    row = w * ch * dt.itemsize
    data = np.asarray(msg.data, dtype=np.uint8).ravel()
    step = step or row
    if step < row or data.size < step * (h - 1) + row:
        raise InputError(f"{where}: {data.size} bytes for a {w} x {h} {msg.encoding} image with step {step}")
    img = np.lib.stride_tricks.as_strided(data, (h, row), (step, 1)).copy().view(dt).reshape(h, w, ch)
    if dt.itemsize == 2:
        img = to_8bit(img.astype(np.uint16))
    img = np.ascontiguousarray(img)
    if conv is None:
        return img
    src = img[..., 0] if ch == 1 else img
    return cv2.cvtColor(src, getattr(cv2, conv))


def compressed_image_to_rgb(msg: Any, *, where: str = "CompressedImage") -> np.ndarray:
    """Decode a sensor_msgs/CompressedImage (jpeg, png, ...) with OpenCV to (H, W, 3) uint8 RGB."""
    import cv2

    if "compresseddepth" in str(msg.format).lower():
        raise InputError(f"{where}: compressedDepth images are not colour images (format {msg.format!r})")
    buf = np.asarray(msg.data, dtype=np.uint8).ravel()
    if buf.size:
        check_image(buf.tobytes(), where=where)
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    except cv2.error as exc:
        raise InputError(
            f"{where}: cannot decode the {msg.format!r} image ({' '.join(str(exc).split())})"
        ) from None
    if img is None:
        raise InputError(f"{where}: cannot decode the {msg.format!r} image ({buf.size} bytes)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def camera_info_to_camera(msg: Any, *, name: str | None = None, where: str = "CameraInfo") -> CameraModel:
    """A sensor_msgs/CameraInfo (ROS 1 ``K``/``D`` or ROS 2 ``k``/``d``) as a :class:`CameraModel`.

    The extrinsic is identity: the reference frame is ``msg.header.frame_id`` (the optical frame)
    until a caller attaches one.
    """
    K = getattr(msg, "k", None)
    if K is None:
        K = getattr(msg, "K", None)
    D = getattr(msg, "d", None)
    if D is None:
        D = getattr(msg, "D", ())
    if K is None:
        raise InputError(f"{where}: not a CameraInfo message (no K)")
    if int(msg.width) == 0 or int(msg.height) == 0 or not np.any(np.asarray(K)):
        raise InputError(f"{where}: uncalibrated CameraInfo (size {msg.width} x {msg.height}, K = 0)")
    return camera_from_info(
        int(msg.width),
        int(msg.height),
        np.asarray(K, dtype=np.float64),
        np.asarray(D, dtype=np.float64),
        str(msg.distortion_model),
        name=name or msg.header.frame_id or "camera",
        where=where,
    )


def pose_to_matrix(msg: Any) -> np.ndarray:
    """geometry_msgs Pose or Transform (``position``/``translation`` + ``orientation``/``rotation``) as (4, 4)."""
    from scipy.spatial.transform import Rotation

    p = getattr(msg, "position", None) or msg.translation
    q = getattr(msg, "orientation", None) or msg.rotation
    T = np.eye(4)
    quat = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    if not np.all(np.isfinite(quat)) or np.linalg.norm(quat) < 1e-9:
        raise InputError(f"pose with a zero or non-finite quaternion {quat.tolist()}")
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = [p.x, p.y, p.z]
    return T
