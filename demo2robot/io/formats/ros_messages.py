"""Deserialised sensor_msgs / geometry_msgs messages (ROS 1 or ROS 2, as rosbags gives them) to arrays.

The functions raise ValueError with a short reason; the bag reader adds the path and topic.
"""

from __future__ import annotations

import struct

import numpy as np

from demo2robot.io.recording import Intrinsics

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TRANSFORM = "geometry_msgs/msg/Transform"
KEY_VALUE = "diagnostic_msgs/msg/KeyValue"
FLOAT32 = "std_msgs/msg/Float32"
IMAGE_TYPES = (IMAGE, COMPRESSED_IMAGE)

COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "yuyv", "yuv422_yuy2", "uyvy", "yuv422")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
_COMPRESSED_DEPTH_HEADER = 12  # compressed_depth_image_transport's ConfigHeader: int32 format, float32 quant[2]


def stamp_ns(msg) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _rows(msg, bytes_per_pixel: int, dtype: str) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if h <= 0 or w <= 0 or step < w * bytes_per_pixel or data.size < h * step:
        raise ValueError(f"image {w}x{h} (step {step}) does not fit its {data.size} bytes")
    rows = data[:h * step].reshape(h, step)[:, :w * bytes_per_pixel]
    big = bool(msg.is_bigendian)
    return np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(">" if big else "<")).reshape(h, w, -1)


def decode_color(msg, msgtype: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB."""
    import cv2
    if msgtype == COMPRESSED_IMAGE:
        fmt = str(msg.format).lower()
        img = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"compressed colour image ({msg.format!r}) does not decode")
        # image_transport compresses colour as bgr8; an old png publisher kept rgb8 channel order
        return img.copy() if "compressed rgb8" in fmt else img[..., ::-1].copy()
    enc = str(msg.encoding).lower()
    if enc in ("rgb8", "bgr8"):
        img = _rows(msg, 3, "u1")
        return img.copy() if enc == "rgb8" else img[..., ::-1].copy()
    if enc in ("rgba8", "bgra8"):
        img = _rows(msg, 4, "u1")[..., :3]
        return img.copy() if enc == "rgba8" else img[..., ::-1].copy()
    if enc == "mono8":
        return np.repeat(_rows(msg, 1, "u1"), 3, axis=2)
    if enc in ("yuyv", "yuv422_yuy2", "uyvy", "yuv422"):  # ROS's "yuv422" is UYVY
        packed = _rows(msg, 2, "u1").reshape(int(msg.height), int(msg.width), 2)
        code = cv2.COLOR_YUV2RGB_YUYV if enc in ("yuyv", "yuv422_yuy2") else cv2.COLOR_YUV2RGB_UYVY
        return cv2.cvtColor(np.ascontiguousarray(packed), code)
    raise ValueError(f"colour encoding {msg.encoding!r} is not supported (supported: {', '.join(COLOR_ENCODINGS)})")


def decode_depth(msg, msgtype: str, scale: float) -> tuple[np.ndarray, str]:
    """(H, W) float32 metres, 0 where invalid, and the source encoding; scale: metres per 16-bit unit."""
    import cv2
    if msgtype == COMPRESSED_IMAGE:
        fmt = str(msg.format)
        data = np.asarray(msg.data, np.uint8).tobytes()
        if "compresseddepth" in fmt.lower():
            if "rvl" in fmt.lower():
                raise ValueError(f"compressedDepth format {fmt!r} (RVL) is not supported; record the raw depth topic")
            png = data[_COMPRESSED_DEPTH_HEADER:] if data[:8] != b"\x89PNG\r\n\x1a\n" else data
            raw = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
            if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
                raise ValueError(f"compressedDepth image ({fmt!r}) does not decode as a 16-bit PNG")
            if fmt.lower().startswith("32fc1"):  # inverse depth, quantised: depth = A / (q - B)
                a, b = struct.unpack("<ff", data[4:12])
                q = raw.astype(np.float64)
                with np.errstate(divide="ignore", invalid="ignore"):
                    depth = np.where(q > 0, a / (q - b), 0.0)
                return _clean(depth), "32FC1"
            return raw.astype(np.float32) * np.float32(scale), "16UC1"
        raw = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
            raise ValueError(f"compressed depth image ({fmt!r}) is not a 16-bit single-channel PNG")
        return raw.astype(np.float32) * np.float32(scale), "16UC1"
    enc = str(msg.encoding)
    if enc.upper() == "16UC1" or enc.lower() == "mono16":
        return _rows(msg, 2, "u2")[..., 0].astype(np.float32) * np.float32(scale), "16UC1"
    if enc.upper() == "32FC1":
        return _clean(_rows(msg, 4, "f4")[..., 0]), "32FC1"
    raise ValueError(f"depth encoding {enc!r} is not supported (supported: {', '.join(DEPTH_ENCODINGS)}, compressedDepth png)")


def _clean(depth: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth, np.float32)
    return np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(0)).astype(np.float32)


def camera_info_intrinsics(msg) -> Intrinsics:
    """ROS 2 names its fields k/d, ROS 1 K/D."""
    K = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else msg.K, np.float64).reshape(3, 3)
    D = np.asarray(getattr(msg, "d", None) if hasattr(msg, "d") else msg.D, np.float64).ravel()
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError("camera_info has no focal length (K is zero): the camera was not calibrated")
    return Intrinsics(int(msg.width), int(msg.height), K, tuple(float(d) for d in D) or (0.0,) * 5,
                      str(msg.distortion_model) or "plumb_bob")


def transform_matrix(translation, rotation) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T


def extrinsics_matrix(msg) -> np.ndarray:
    """realsense2_camera's Extrinsics (rotation column-major, as librealsense's rs2_extrinsics): p_to = R p_from + t."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(msg.rotation, np.float64).reshape(3, 3).T
    T[:3, 3] = np.asarray(msg.translation, np.float64)
    return T
