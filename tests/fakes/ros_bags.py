"""Small ROS bags written with rosbags and the real message definitions of its typestores
(sensor_msgs, tf2_msgs, ... as shipped in ROS 2 Humble and ROS 1 Noetic), in the topic layouts of
realsense2_camera (ROS 2 and ROS 1) and of the RealSense Viewer."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

EXTRINSICS_MSG = "float64[9] rotation\nfloat64[3] translation\n"  # realsense2_camera_msgs/msg/Extrinsics


@dataclass
class Stream:
    """One camera stream: its images, stamps, calibration and how to encode them."""
    images: list[np.ndarray]  # colour (H, W, 3) uint8 RGB, or depth (H, W) uint16 / float32
    stamps_ns: list[int]
    K: np.ndarray
    encoding: str  # rgb8 | bgr8 | 16UC1 | mono16 | 32FC1 | png (CompressedImage) | compressedDepth | ...
    frame_id: str
    D: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class BagSpec:
    color: Stream
    depth: Stream | None
    color_topic: str
    depth_topic: str
    color_info_topic: str | None
    depth_info_topic: str | None = None
    tf_static: list[tuple[str, str, np.ndarray]] = field(default_factory=list)  # (parent, child, T_parent_child)
    extrinsics: np.ndarray | None = None  # T_color_depth, written as realsense2's extrinsics/depth_to_color
    extrinsics_topic: str = "/camera/camera/extrinsics/depth_to_color"
    realsense_tf: dict[str, np.ndarray] = field(default_factory=dict)  # RealSense Viewer: topic -> Transform
    depth_units: tuple[str, float] | None = None  # RealSense Viewer: (topic, metres per unit)
    device_info: dict[str, str] = field(default_factory=dict)  # RealSense Viewer /device_0/info
    extra_images: dict[str, np.ndarray] = field(default_factory=dict)  # other image topics (mono8)


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    name = "realsense2_camera/msg/Extrinsics" if ros1 else "realsense2_camera_msgs/msg/Extrinsics"
    ts.register(get_types_from_msg(EXTRINSICS_MSG, name))
    return ts, name


class _Msgs:
    def __init__(self, ts, ros1: bool):
        self.ts, self.ros1, self.t = ts, ros1, ts.types

    def header(self, stamp_ns: int, frame_id: str):
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        H = self.t["std_msgs/msg/Header"]
        return H(seq=0, stamp=stamp, frame_id=frame_id) if self.ros1 else H(stamp=stamp, frame_id=frame_id)

    def image(self, img: np.ndarray, encoding: str, stamp_ns: int, frame_id: str):
        h, w = img.shape[:2]
        if encoding in ("png", "jpeg"):
            ok, buf = cv2.imencode("." + ("jpg" if encoding == "jpeg" else "png"), np.ascontiguousarray(img[..., ::-1]))
            assert ok
            return "sensor_msgs/msg/CompressedImage", self.t["sensor_msgs/msg/CompressedImage"](
                header=self.header(stamp_ns, frame_id), format=f"rgb8; {encoding} compressed bgr8",
                data=np.frombuffer(buf.tobytes(), np.uint8))
        if encoding == "compressedDepth":  # compressed_depth_image_transport: 12-byte ConfigHeader + PNG
            ok, buf = cv2.imencode(".png", img.astype(np.uint16))
            assert ok
            data = struct.pack("<iff", 0, 0.0, 0.0) + buf.tobytes()
            return "sensor_msgs/msg/CompressedImage", self.t["sensor_msgs/msg/CompressedImage"](
                header=self.header(stamp_ns, frame_id), format="16UC1; compressedDepth png",
                data=np.frombuffer(data, np.uint8))
        if encoding == "bgr8":
            data = np.ascontiguousarray(img[..., ::-1])
        elif encoding in ("16UC1", "mono16"):
            data = img.astype("<u2")
        elif encoding == "32FC1":
            data = img.astype("<f4")
        else:
            data = np.ascontiguousarray(img)
        raw = data.tobytes()
        step = len(raw) // h
        return "sensor_msgs/msg/Image", self.t["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame_id), height=h, width=w, encoding=encoding, is_bigendian=0,
            step=step, data=np.frombuffer(raw, np.uint8))

    def camera_info(self, K: np.ndarray, D, w: int, h: int, stamp_ns: int, frame_id: str):
        CI, ROI = self.t["sensor_msgs/msg/CameraInfo"], self.t["sensor_msgs/msg/RegionOfInterest"]
        P = np.hstack([K, np.zeros((3, 1))]).ravel()
        fields = dict(header=self.header(stamp_ns, frame_id), height=h, width=w, distortion_model="plumb_bob",
                      binning_x=0, binning_y=0, roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
        arrays = dict(D=np.array(D, np.float64), K=np.asarray(K, np.float64).ravel(), R=np.eye(3).ravel(), P=P)
        fields.update(arrays if self.ros1 else {k.lower(): v for k, v in arrays.items()})
        return "sensor_msgs/msg/CameraInfo", CI(**fields)

    def transform(self, T: np.ndarray):
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        return self.t["geometry_msgs/msg/Transform"](
            translation=self.t["geometry_msgs/msg/Vector3"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            rotation=self.t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))

    def tf_message(self, edges, stamp_ns: int):
        TS = self.t["geometry_msgs/msg/TransformStamped"]
        return "tf2_msgs/msg/TFMessage", self.t["tf2_msgs/msg/TFMessage"](transforms=[
            TS(header=self.header(stamp_ns, parent), child_frame_id=child, transform=self.transform(T))
            for parent, child, T in edges])


def write_bag(path: Path, spec: BagSpec, ros1: bool = False) -> Path:
    """A ROS 2 bag folder (MCAP storage) at `path`, or a ROS 1 .bag file when ros1."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    ts, extrinsics_type = _typestore(ros1)
    m = _Msgs(ts, ros1)
    messages: list[tuple[int, str, str, object]] = []  # (log time, topic, type, message)
    t0 = min(spec.color.stamps_ns)
    if spec.color_info_topic:
        h, w = spec.color.images[0].shape[:2]
        messages.append((t0, spec.color_info_topic,
                         *m.camera_info(spec.color.K, spec.color.D, w, h, t0, spec.color.frame_id)))
    if spec.depth is not None and spec.depth_info_topic:
        h, w = spec.depth.images[0].shape[:2]
        messages.append((t0, spec.depth_info_topic,
                         *m.camera_info(spec.depth.K, spec.depth.D, w, h, t0, spec.depth.frame_id)))
    if spec.tf_static:
        messages.append((t0, "/tf_static", *m.tf_message(spec.tf_static, t0)))
    if spec.extrinsics is not None:
        E = ts.types[extrinsics_type]
        msg = E(rotation=spec.extrinsics[:3, :3].T.ravel().astype(np.float64),  # column-major, as librealsense
                translation=spec.extrinsics[:3, 3].astype(np.float64))
        messages.append((t0, spec.extrinsics_topic, extrinsics_type, msg))
    for topic, T in spec.realsense_tf.items():
        messages.append((t0, topic, "geometry_msgs/msg/Transform", m.transform(T)))
    if spec.depth_units:
        messages.append((t0, spec.depth_units[0], "std_msgs/msg/Float32",
                         ts.types["std_msgs/msg/Float32"](data=spec.depth_units[1])))
    for key, value in spec.device_info.items():
        messages.append((t0, "/device_0/info", "diagnostic_msgs/msg/KeyValue",
                         ts.types["diagnostic_msgs/msg/KeyValue"](key=key, value=value)))
    for stream, topic in ((spec.color, spec.color_topic), (spec.depth, spec.depth_topic)):
        if stream is None:
            continue
        for img, stamp in zip(stream.images, stream.stamps_ns):
            messages.append((stamp, topic, *m.image(img, stream.encoding, stamp, stream.frame_id)))
    for topic, img in spec.extra_images.items():
        messages.append((t0, topic, *m.image(img, "mono8", t0, "other")))
    messages.sort(key=lambda x: x[0])
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    writer = Writer1(path) if ros1 else Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        conns = {}
        for stamp, topic, msgtype, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], int(stamp), serialize(msg, msgtype))
    return path
