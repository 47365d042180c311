"""ROS bags as a Recording: ROS 2 (MCAP or sqlite3; the .mcap file or the bag folder), ROS 1 `.bag`,
and RealSense Viewer `.bag` files (ROS 1 bags with librealsense's own topic layout), read with rosbags.

Two passes over the bag: the first reads the calibrations, static transforms and every image's
header stamp; the second decodes only the images that pair up, so at most one decoded copy of the
frames is ever held.

RealSense Viewer bags are read from librealsense's file format as its writer's source describes it
(topics, `Depth Units`, each stream's `tf/<ref>` = the extrinsic from the reference stream to that
stream) and from bags the tests write in that layout; no file the Viewer itself recorded was at hand.
"""

from __future__ import annotations

import re
from contextlib import closing
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.io.formats import ros_messages as rm
from demo2robot.io.formats.options import PinholeSpec, ReadOptions
from demo2robot.io.formats.pairing import pair_nearest
from demo2robot.io.formats.register_depth import register_depth
from demo2robot.io.formats.ros_topics import BagTopics, choose_topics, realsense_stream_tf, stream_namespace
from demo2robot.io.formats.tf_tree import Edge, transform_between
from demo2robot.io.recording import Intrinsics, Recording, RecordingMetadata, RGBDFrame

DEFAULT_DEPTH_SCALE = 0.001  # realsense2_camera's 16UC1 is millimetres
_DEVICE_INFO = re.compile(r"^/device_\d+/info$")
_DEPTH_UNITS = "/option/Depth Units/value"  # RealSense Viewer: metres per depth unit of that sensor


@dataclass
class _Scan:
    """What the first pass learns."""
    stamps: dict[str, list[int]] = field(default_factory=dict)  # image topic -> stamp of each message, in order
    frame_ids: dict[str, str] = field(default_factory=dict)  # image / info topic -> header.frame_id
    infos: dict[str, Intrinsics] = field(default_factory=dict)
    tf_edges: list[Edge] = field(default_factory=list)
    rs_depth_to_color: np.ndarray | None = None  # realsense2_camera's extrinsics/depth_to_color
    rs_stream_tf: dict[str, np.ndarray] = field(default_factory=dict)  # RealSense Viewer: stream ns -> T_stream_ref
    depth_units: dict[str, float] = field(default_factory=dict)  # RealSense Viewer: sensor ns -> metres per unit
    device: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class _Registration:
    depth_intrinsics: Intrinsics
    color_intrinsics: Intrinsics
    T_color_depth: np.ndarray
    source: str  # where the extrinsic came from, for the metadata


def read_ros_bag(path: Path, options: ReadOptions) -> Recording:
    reader = _open(path)
    ros1 = path.suffix.lower() == ".bag"
    deserialize = _deserializer(path, reader, ros1)
    with closing(reader):
        connections = {c.topic: c.msgtype for c in reader.connections}
        topics = choose_topics(path, connections, options.topics)
        scan = _scan(path, reader, deserialize, topics)
        color_intr = _color_intrinsics(path, topics, scan, options)
        registration = _registration(path, topics, scan, color_intr, options)
        scale = options.depth_scale or _depth_units(topics, scan) or DEFAULT_DEPTH_SCALE
        pairs = pair_nearest(np.array(scan.stamps.get(topics.color, []), np.int64),
                             np.array(scan.stamps.get(topics.depth, []), np.int64), options.pair_tolerance_ns)
        if not pairs:
            raise InputError(path, f"no colour frame of {topics.color} ({len(scan.stamps.get(topics.color, []))} "
                                   f"messages) has a depth frame of {topics.depth} "
                                   f"({len(scan.stamps.get(topics.depth, []))} messages) within "
                                   f"{options.pair_tolerance_ns / 1e6:g} ms")
        colors, depths, color_intr = _decode_pairs(path, reader, deserialize, topics, pairs, scale, color_intr,
                                                   registration, options.intrinsics)
    stamps = scan.stamps[topics.color]
    frames = [RGBDFrame(k, int(stamps[i]), colors[i], depths[j]) for k, (i, j) in enumerate(pairs)]
    if all(not np.any(f.depth) for f in frames):
        raise InputError(path, f"every depth image on {topics.depth} is zero")
    kind = "realsense-bag" if topics.color.startswith("/device_") else ("ros1-bag" if ros1 else "ros2-bag")
    extra = {"source_format": kind, "color_topic": topics.color, "depth_topic": topics.depth,
             "depth_registration": "aligned" if registration is None else f"registered from {registration.source}"}
    meta = RecordingMetadata(device=scan.device.get("Name", "unknown"), serial=scan.device.get("Serial Number", ""),
                             depth_scale=float(scale), extra=extra)
    return Recording(path, meta, color_intr, frames, None, False)


def _open(path: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC if path.suffix.lower() == ".bag" else Stores.ROS2_HUMBLE)
    try:
        reader = AnyReader([path], default_typestore=store)
        reader.open()  # reads the header, index and message definitions
        return reader
    except Exception as exc:  # rosbags raises several kinds; all mean the same to a user
        raise InputError(path, f"not a readable ROS bag ({type(exc).__name__}: {exc})") from None


def _deserializer(path: Path, reader, ros1: bool):
    """The bag's own message definitions first; the ROS distribution's for types it lacks
    (a ROS 2 bag may carry definitions for only some of its topics)."""
    from rosbags.typesys import Stores, get_typestore
    fallback = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)

    def deserialize(raw: bytes, msgtype: str, topic: str):
        try:
            return reader.deserialize(raw, msgtype)
        except Exception as exc:
            if msgtype in fallback.fielddefs:
                try:
                    return fallback.deserialize_ros1(raw, msgtype) if ros1 else fallback.deserialize_cdr(raw, msgtype)
                except Exception:
                    pass
            raise InputError(path, f"{topic}: cannot decode {msgtype} ({type(exc).__name__}: {exc})") from None
    return deserialize


def _wanted(topic: str, msgtype: str, topics: BagTopics) -> bool:
    return (topic in (topics.color, topics.depth, topics.color_info, topics.depth_info)
            or (msgtype == rm.TF_MESSAGE and topic.endswith("tf_static"))
            or (msgtype.endswith("/Extrinsics") and topic.endswith("extrinsics/depth_to_color"))
            or realsense_stream_tf(topic, msgtype)
            or (msgtype == rm.FLOAT32 and topic.endswith(_DEPTH_UNITS))
            or (msgtype == rm.KEY_VALUE and bool(_DEVICE_INFO.match(topic))))


def _scan(path: Path, reader, deserialize, topics: BagTopics) -> _Scan:
    scan = _Scan()
    conns = [c for c in reader.connections if _wanted(c.topic, c.msgtype, topics)]
    for conn, log_time, raw in reader.messages(connections=conns):
        topic, msgtype = conn.topic, conn.msgtype
        if topic in (topics.color, topics.depth):
            msg = deserialize(raw, msgtype, topic)
            stamp = rm.stamp_ns(msg)
            scan.stamps.setdefault(topic, []).append(stamp if stamp > 0 else int(log_time))
            scan.frame_ids.setdefault(topic, str(msg.header.frame_id))
        elif msgtype == rm.CAMERA_INFO:
            if topic not in scan.infos:
                msg = deserialize(raw, msgtype, topic)
                try:
                    scan.infos[topic] = rm.camera_info_intrinsics(msg)
                except ValueError as exc:
                    raise InputError(path, f"{topic}: {exc}") from None
                scan.frame_ids[topic] = str(msg.header.frame_id)
        elif msgtype == rm.TF_MESSAGE:
            for tf in deserialize(raw, msgtype, topic).transforms:
                scan.tf_edges.append(Edge(str(tf.header.frame_id), str(tf.child_frame_id),
                                          rm.transform_matrix(tf.transform.translation, tf.transform.rotation)))
        elif msgtype.endswith("/Extrinsics"):
            try:
                scan.rs_depth_to_color = rm.extrinsics_matrix(deserialize(raw, msgtype, topic))
            except InputError:
                pass  # a bag without this type's definition: /tf_static may still say it
        elif msgtype == rm.TRANSFORM:
            msg = deserialize(raw, msgtype, topic)
            scan.rs_stream_tf[topic.rsplit("/tf/", 1)[0]] = rm.transform_matrix(msg.translation, msg.rotation)
        elif msgtype == rm.FLOAT32:
            value = np.float32(deserialize(raw, msgtype, topic).data)
            scan.depth_units[topic[: -len(_DEPTH_UNITS)]] = float(str(value))  # 0.001, not float32's 0.0010000000475
        elif msgtype == rm.KEY_VALUE:
            msg = deserialize(raw, msgtype, topic)
            scan.device.setdefault(str(msg.key), str(msg.value))
    for topic, kind in ((topics.color, "colour"), (topics.depth, "depth")):
        if not scan.stamps.get(topic):
            raise InputError(path, f"the {kind} topic {topic} has no messages")
    return scan


def _color_intrinsics(path: Path, topics: BagTopics, scan: _Scan, options: ReadOptions) -> Intrinsics | None:
    """The colour camera's calibration; None when --intrinsics stands in (sized by the first image)."""
    if options.intrinsics is not None:
        return None
    if topics.color_info is None or topics.color_info not in scan.infos:
        what = (f"{topics.color_info} has no messages" if topics.color_info
                else f"camera_info topics: {', '.join(topics.info_topics) or 'none'}")
        raise InputError(path, f"no sensor_msgs/CameraInfo for {topics.color} ({what}); "
                               "give --info-topic or --intrinsics fx,fy,cx,cy")
    return scan.infos[topics.color_info]


def _same_camera(a: Intrinsics, b: Intrinsics) -> bool:
    return (a.width, a.height) == (b.width, b.height) and np.allclose(a.K, b.K, atol=1e-6)


def _registration(path: Path, topics: BagTopics, scan: _Scan, color_intr: Intrinsics | None,
                  options: ReadOptions) -> _Registration | None:
    """None when depth is already in colour pixels; else how to register it."""
    if topics.aligned_by_name:
        return None
    depth_intr = scan.infos.get(topics.depth_info) if topics.depth_info else None
    if depth_intr is None:
        if options.topics.depth:  # the user named this topic: take it as registered (sizes are checked)
            return None
        raise InputError(path, f"depth topic {topics.depth} is not aligned to colour and has no camera_info to "
                               "register it; name an aligned depth topic with --depth-topic")
    T, source = _depth_to_color(topics, scan)
    if T is None and color_intr is not None and _same_camera(depth_intr, color_intr):
        return None  # its own camera_info is the colour camera's: registered by whoever recorded it
    if color_intr is None:
        raise InputError(path, f"depth topic {topics.depth} is not aligned to colour: registering it needs the "
                               "colour camera_info, not --intrinsics")
    if T is None:
        raise InputError(path, f"depth topic {topics.depth} is not aligned to colour and the bag has no "
                               "depth-to-colour extrinsic (/tf_static, extrinsics/depth_to_color or RealSense "
                               "stream tf); record aligned_depth_to_color or /tf_static")
    return _Registration(depth_intr, color_intr, T, source)


def _depth_to_color(topics: BagTopics, scan: _Scan) -> tuple[np.ndarray | None, str]:
    if scan.rs_depth_to_color is not None:
        return scan.rs_depth_to_color, "extrinsics/depth_to_color"
    color_ns, depth_ns = stream_namespace(topics.color), stream_namespace(topics.depth)
    if color_ns in scan.rs_stream_tf and depth_ns in scan.rs_stream_tf:
        # each stream's tf is rs2_extrinsics from the reference stream to it: p_stream = T p_ref
        return scan.rs_stream_tf[color_ns] @ np.linalg.inv(scan.rs_stream_tf[depth_ns]), "RealSense stream tf"
    color_frame = scan.frame_ids.get(topics.color) or scan.frame_ids.get(topics.color_info or "", "")
    depth_frame = scan.frame_ids.get(topics.depth) or scan.frame_ids.get(topics.depth_info or "", "")
    if scan.tf_edges and color_frame and depth_frame:
        T = transform_between(scan.tf_edges, color_frame, depth_frame)
        if T is not None:
            return T, f"/tf_static {depth_frame} -> {color_frame}"
    return None, ""


def _depth_units(topics: BagTopics, scan: _Scan) -> float | None:
    sensor = stream_namespace(topics.depth).rsplit("/", 1)[0]  # /device_0/sensor_0/Depth_0 -> /device_0/sensor_0
    return scan.depth_units.get(sensor)


def _decode_pairs(path: Path, reader, deserialize, topics: BagTopics, pairs: list[tuple[int, int]], scale: float,
                  color_intr: Intrinsics | None, registration: _Registration | None, spec: PinholeSpec | None):
    want = {topics.color: {i for i, _ in pairs}, topics.depth: {j for _, j in pairs}}
    count = {topics.color: 0, topics.depth: 0}
    colors: dict[int, np.ndarray] = {}
    depths: dict[int, np.ndarray] = {}
    conns = [c for c in reader.connections if c.topic in want]
    for conn, _, raw in reader.messages(connections=conns):
        topic = conn.topic
        k = count[topic]
        count[topic] += 1
        if k not in want[topic]:
            continue
        msg = deserialize(raw, conn.msgtype, topic)
        try:
            if topic == topics.color:
                colors[k] = rm.decode_color(msg, conn.msgtype)
                h, w = colors[k].shape[:2]
                if color_intr is None:  # --intrinsics, sized by the first image
                    color_intr = spec.for_size(w, h)
                elif color_intr.width <= 0 or color_intr.height <= 0:  # a driver that leaves the size out
                    color_intr = replace(color_intr, width=w, height=h)
                _check_size(path, topic, colors[k].shape[:2], color_intr, "colour camera_info")
            else:
                depth, _ = rm.decode_depth(msg, conn.msgtype, scale)
                if registration is not None:
                    _check_size(path, topic, depth.shape, registration.depth_intrinsics, "depth camera_info")
                    depth = register_depth(depth, registration.depth_intrinsics.K, registration.color_intrinsics.K,
                                           registration.T_color_depth,
                                           (registration.color_intrinsics.width, registration.color_intrinsics.height))
                depths[k] = depth
        except ValueError as exc:
            raise InputError(path, f"{topic}: {exc}") from None
    for i, j in pairs:
        if colors[i].shape[:2] != depths[j].shape:
            (h, w), (hd, wd) = colors[i].shape[:2], depths[j].shape
            raise InputError(path, f"colour {w}x{h} ({topics.color}) and depth {wd}x{hd} ({topics.depth}) differ "
                                   "in size (depth must be registered to colour)")
    return colors, depths, color_intr


def _check_size(path: Path, topic: str, shape: tuple[int, ...], intr: Intrinsics, what: str) -> None:
    h, w = shape[:2]
    if intr.width > 0 and intr.height > 0 and (intr.width, intr.height) != (w, h):
        raise InputError(path, f"{topic}: images are {w}x{h}, its {what} says {intr.width}x{intr.height}")
