"""RGB-D recordings in MCAP with Foxglove schemas: the only module that knows MCAP.

Topics (protobuf encoding, zstd chunks):
  /camera/color/image         foxglove.CompressedImage (jpeg | png) or foxglove.RawImage rgb8
  /camera/depth/image         foxglove.RawImage 16UC1, millimetres, registered to colour
  /camera/color/calibration   foxglove.CameraCalibration (K, D, distortion model)
  /tf                         foxglove.FrameTransform parent -> camera, when the camera pose is known
  /ground_truth/...           synthetic recordings only (meshes, poses, contact points); the
                              pipeline never reads them (`Recording` skips the prefix)
A metadata record "demo2robot" holds device, serial, depth scale, task, software version.

Chunks are written as they fill, so a recording killed with SIGKILL still reads up to its last
complete chunk; `read_recording` accepts such a file and says so (`Recording.truncated`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from demo2robot.errors import InputError

COLOR_TOPIC = "/camera/color/image"
DEPTH_TOPIC = "/camera/depth/image"
CALIBRATION_TOPIC = "/camera/color/calibration"
TF_TOPIC = "/tf"
GT_PREFIX = "/ground_truth/"
GT_OBJECTS_TOPIC = "/ground_truth/objects"
GT_POSES_TOPIC = "/ground_truth/object_poses"
GT_CAMERA_TOPIC = "/ground_truth/camera_pose"
GT_CONTACTS_TOPIC = "/ground_truth/contacts"
GT_HAND_EYE_TOPIC = "/ground_truth/camera_to_flange"
GT_EYE_TO_HAND_TOPIC = "/ground_truth/camera_to_base"
ARM_POSE_TOPIC = "/arm/tool_pose"  # T_base_tool0 of the arm carrying the camera, per frame
METADATA_NAME = "demo2robot"
CAMERA_FRAME = "camera_color_optical_frame"
CHUNK_SIZE = 256 * 1024  # small chunks: a killed recording loses at most a few frames


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    K: np.ndarray  # (3, 3)
    D: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    distortion_model: str = "plumb_bob"

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @staticmethod
    def pinhole(width: int, height: int, fx: float, fy: float | None = None) -> "Intrinsics":
        fy = fx if fy is None else fy
        K = np.array([[fx, 0, (width - 1) / 2], [0, fy, (height - 1) / 2], [0, 0, 1]], dtype=np.float64)
        return Intrinsics(width, height, K)


@dataclass(frozen=True)
class RecordingMetadata:
    device: str
    serial: str = ""
    depth_scale: float = 0.001  # metres per depth unit (16UC1 millimetres)
    task: str = ""
    scene: str = ""
    software_version: str = ""
    extra: dict[str, str] = field(default_factory=dict)

    def to_record(self) -> dict[str, str]:
        return {"device": self.device, "serial": self.serial, "depth_scale": repr(self.depth_scale),
                "task": self.task, "scene": self.scene, "software_version": self.software_version, **self.extra}

    @staticmethod
    def from_record(data: dict[str, str]) -> "RecordingMetadata":
        known = {"device", "serial", "depth_scale", "task", "scene", "software_version"}
        return RecordingMetadata(device=data.get("device", ""), serial=data.get("serial", ""),
                                 depth_scale=float(data.get("depth_scale", "0.001")), task=data.get("task", ""),
                                 scene=data.get("scene", ""), software_version=data.get("software_version", ""),
                                 extra={k: v for k, v in data.items() if k not in known})


@dataclass
class RGBDFrame:
    index: int
    stamp_ns: int
    color: np.ndarray  # (H, W, 3) uint8 RGB
    depth: np.ndarray  # (H, W) float32 metres, 0 where invalid
    camera_pose: np.ndarray | None = None  # (4, 4) T_parent_camera from /tf, when known
    arm_pose: np.ndarray | None = None  # (4, 4) T_base_tool0 from /arm/tool_pose (hand-eye recordings)


@dataclass
class Recording:
    path: Path
    metadata: RecordingMetadata
    intrinsics: Intrinsics
    frames: list[RGBDFrame]
    pose_frame: str | None  # parent frame of /tf camera poses
    truncated: bool  # no footer: the writer was killed; read up to the last complete chunk


@dataclass(frozen=True)
class GroundTruthObject:
    name: str
    category: str
    vertices: np.ndarray  # object frame, metres
    faces: np.ndarray
    colors: np.ndarray  # (N, 3) float in [0, 1]
    labels: np.ndarray  # (N,) semantic group per vertex
    group_names: tuple[str, ...]


@dataclass
class GroundTruth:
    objects: dict[str, GroundTruthObject]
    object_poses: dict[str, list[tuple[int, np.ndarray]]]  # name -> [(stamp, T_world_object)]
    camera_poses: list[tuple[int, np.ndarray]]  # [(stamp, T_world_camera)]
    contacts: list[dict]  # {"object", "keypoint", "group", "position_object" [3], "stamp_ns"}
    camera_to_flange: np.ndarray | None = None  # hand-eye recordings: the true T_flange_camera
    camera_to_base: np.ndarray | None = None  # eye-to-hand recordings: the true T_base_camera

    def object_pose_at(self, name: str, stamp: int) -> np.ndarray:
        poses = self.object_poses[name]
        best = min(poses, key=lambda p: abs(p[0] - stamp))
        return best[1]

    def camera_pose_at(self, stamp: int) -> np.ndarray:
        return min(self.camera_poses, key=lambda p: abs(p[0] - stamp))[1]


# ------------------------------------------------------------------ protobuf helpers

def _pb():
    from foxglove_schemas_protobuf import (CameraCalibration_pb2, CompressedImage_pb2, FrameTransform_pb2,
                                            RawImage_pb2, SceneUpdate_pb2)
    return CameraCalibration_pb2, CompressedImage_pb2, FrameTransform_pb2, RawImage_pb2, SceneUpdate_pb2


def _stamp(message_time, ns: int) -> None:
    message_time.seconds, message_time.nanos = divmod(int(ns), 1_000_000_000)


def _quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_quat()


def _matrix(translation, rotation) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T


def _set_pose(msg, T: np.ndarray) -> None:
    q = _quaternion_xyzw(T[:3, :3])
    msg.translation.x, msg.translation.y, msg.translation.z = (float(v) for v in T[:3, 3])
    msg.rotation.x, msg.rotation.y, msg.rotation.z, msg.rotation.w = (float(v) for v in q)


# ------------------------------------------------------------------ writing

class _McapWriter:
    """Protobuf (Foxglove) and JSON channels in one zstd-chunked MCAP file."""

    def __init__(self, path: str | Path, library: str, metadata: dict[str, str]):
        from mcap.writer import CompressionType, Writer
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=library)
        self._writer.add_metadata(METADATA_NAME, metadata)
        self._channels: dict[str, int] = {}
        self._closed = False

    def _channel(self, topic: str, message_class=None, json_schema: dict | None = None) -> int:
        if topic not in self._channels:
            if message_class is not None:
                from mcap_protobuf.schema import register_schema
                schema_id = register_schema(self._writer, message_class)
                encoding = "protobuf"
            else:
                schema_id = self._writer.register_schema(name=topic.strip("/").replace("/", "."), encoding="jsonschema",
                                                         data=json.dumps(json_schema).encode())
                encoding = "json"
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding=encoding,
                                                                  schema_id=schema_id)
        return self._channels[topic]

    def _write_pb(self, topic: str, message, stamp_ns: int) -> None:
        channel = self._channel(topic, type(message))
        self._writer.add_message(channel_id=channel, log_time=int(stamp_ns), publish_time=int(stamp_ns),
                                 data=message.SerializeToString())

    def write_json(self, topic: str, payload: dict, stamp_ns: int, schema: dict | None = None) -> None:
        """A JSON message; without a schema the channel's is derived from its first message (Foxglove
        drops a topic whose JSON schema declares no properties)."""
        channel = self._channel(topic, json_schema=schema or json_schema_of(payload))
        self._writer.add_message(channel_id=channel, log_time=int(stamp_ns), publish_time=int(stamp_ns),
                                 data=json.dumps(payload).encode())

    def write_mesh(self, topic: str, name: str, frame: str, vertices: np.ndarray, faces: np.ndarray,
                   colors: np.ndarray | None, stamp_ns: int, metadata: dict[str, str] | None = None) -> None:
        """A mesh as a foxglove.SceneUpdate triangle list (viewable in Foxglove's 3D panel)."""
        *_, SceneUpdate_pb2 = _pb()
        update = SceneUpdate_pb2.SceneUpdate()
        entity = update.entities.add(frame_id=frame, id=name)
        _stamp(entity.timestamp, stamp_ns)
        tri = entity.triangles.add()
        tri.pose.orientation.w = 1.0
        for v in vertices:
            p = tri.points.add()
            p.x, p.y, p.z = (float(c) for c in v)
        if colors is None:
            tri.color.r = tri.color.g = tri.color.b = tri.color.a = 0.8
        else:
            for c in colors:
                col = tri.colors.add()
                col.r, col.g, col.b, col.a = float(c[0]), float(c[1]), float(c[2]), 1.0
        tri.indices.extend(int(i) for i in np.asarray(faces).ravel())
        for key, value in (metadata or {}).items():
            entity.metadata.add(key=key, value=value)
        self._write_pb(topic, update, stamp_ns)

    def write_pose(self, topic: str, parent: str, child: str, T: np.ndarray, stamp_ns: int) -> None:
        _, _, FrameTransform_pb2, _, _ = _pb()
        tf = FrameTransform_pb2.FrameTransform(parent_frame_id=parent, child_frame_id=child)
        _stamp(tf.timestamp, stamp_ns)
        _set_pose(tf, T)
        self._write_pb(topic, tf, stamp_ns)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RecordingWriter(_McapWriter):
    """Streams frames into an MCAP file; `close()` (or leaving the `with`) writes the summary and footer."""

    def __init__(self, path: str | Path, metadata: RecordingMetadata, intrinsics: Intrinsics,
                 color_format: str = "jpeg", jpeg_quality: int = 80):
        if color_format not in ("jpeg", "png", "rgb8"):
            raise ValueError(f"colour format must be jpeg, png or rgb8, not {color_format!r}")
        super().__init__(path, f"demo2robot {metadata.software_version}".strip(), metadata.to_record())
        self.intrinsics = intrinsics
        self.color_format = color_format
        self.jpeg_quality = jpeg_quality
        self._calibration_written = False

    # -- camera streams
    def write_calibration(self, stamp_ns: int) -> None:
        CameraCalibration_pb2, *_ = _pb()
        intr = self.intrinsics
        msg = CameraCalibration_pb2.CameraCalibration(frame_id=CAMERA_FRAME, width=intr.width, height=intr.height,
                                                      distortion_model=intr.distortion_model)
        _stamp(msg.timestamp, stamp_ns)
        msg.D.extend(float(d) for d in intr.D)
        msg.K.extend(float(k) for k in intr.K.ravel())
        msg.R.extend([1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0])
        msg.P.extend(float(p) for p in np.hstack([intr.K, np.zeros((3, 1))]).ravel())
        self._write_pb(CALIBRATION_TOPIC, msg, stamp_ns)
        self._calibration_written = True

    def write_frame(self, stamp_ns: int, color: np.ndarray, depth_mm: np.ndarray,
                    camera_pose: np.ndarray | None = None, pose_frame: str = "world") -> None:
        """One RGB-D frame: colour (H, W, 3) uint8 RGB, depth (H, W) uint16 millimetres."""
        _, CompressedImage_pb2, FrameTransform_pb2, RawImage_pb2, _ = _pb()
        h, w = self.intrinsics.height, self.intrinsics.width
        if color.shape != (h, w, 3) or depth_mm.shape != (h, w):
            raise ValueError(f"frame is {color.shape} / {depth_mm.shape}, calibration says {w}x{h}")
        if not self._calibration_written:
            self.write_calibration(stamp_ns)
        if self.color_format == "rgb8":
            img = RawImage_pb2.RawImage(frame_id=CAMERA_FRAME, width=w, height=h, encoding="rgb8", step=3 * w,
                                        data=np.ascontiguousarray(color, dtype=np.uint8).tobytes())
        else:
            img = CompressedImage_pb2.CompressedImage(frame_id=CAMERA_FRAME, format=self.color_format,
                                                      data=_encode_color(color, self.color_format, self.jpeg_quality))
        _stamp(img.timestamp, stamp_ns)
        self._write_pb(COLOR_TOPIC, img, stamp_ns)
        depth = RawImage_pb2.RawImage(frame_id=CAMERA_FRAME, width=w, height=h, encoding="16UC1", step=2 * w,
                                      data=np.ascontiguousarray(depth_mm, dtype="<u2").tobytes())
        _stamp(depth.timestamp, stamp_ns)
        self._write_pb(DEPTH_TOPIC, depth, stamp_ns)
        if camera_pose is not None:
            tf = FrameTransform_pb2.FrameTransform(parent_frame_id=pose_frame, child_frame_id=CAMERA_FRAME)
            _stamp(tf.timestamp, stamp_ns)
            _set_pose(tf, camera_pose)
            self._write_pb(TF_TOPIC, tf, stamp_ns)

    # -- ground truth (synthetic recordings)
    def write_arm_pose(self, T_base_tool: np.ndarray, stamp_ns: int, base: str = "base") -> None:
        self.write_pose(ARM_POSE_TOPIC, base, "tool0", T_base_tool, stamp_ns)

    def write_gt_object(self, obj: GroundTruthObject, stamp_ns: int) -> None:
        """The object's mesh, with its category, group names and per-vertex labels in the entity's metadata."""
        # in the frame the object-pose topic names as its child, so Foxglove places it from `world`
        self.write_mesh(GT_OBJECTS_TOPIC, obj.name, obj.name, obj.vertices, obj.faces, obj.colors, stamp_ns,
                        {"category": obj.category, "group_names": json.dumps(list(obj.group_names)),
                         "labels": json.dumps([int(x) for x in obj.labels])})

    def write_gt_pose(self, topic: str, child: str, T: np.ndarray, stamp_ns: int) -> None:
        self.write_pose(topic, "world", child, T, stamp_ns)

    def write_gt_contact(self, contact: dict, stamp_ns: int) -> None:
        self.write_json(GT_CONTACTS_TOPIC, contact, stamp_ns, schema={
            "type": "object", "properties": {
                "object": {"type": "string"}, "keypoint": {"type": "string"}, "group": {"type": "string"},
                "position_object": {"type": "array", "items": {"type": "number"}},
                "position_world": {"type": "array", "items": {"type": "number"}}}})


def json_schema_of(value) -> dict:
    """The JSON schema of a value's shape: objects with their properties, arrays with their items;
    every number is a `number` (an integer field may carry a float in a later message)."""
    if isinstance(value, dict):
        return {"type": "object", "properties": {str(k): json_schema_of(v) for k, v in value.items()}}
    if isinstance(value, (list, tuple)):
        return {"type": "array", "items": json_schema_of(value[0]) if value else {}}
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, (int, float)):
        return {"type": "number"}
    if isinstance(value, str):
        return {"type": "string"}
    return {"type": "null"} if value is None else {}


JOINT_COMMAND_SCHEMA = {"type": "object", "properties": {
    "positions": {"type": "array", "items": {"type": "number"}, "description": "rad"},
    "velocities": {"type": "array", "items": {"type": "number"}, "description": "rad/s"}},
    "required": ["positions", "velocities"]}


class RunLogWriter(_McapWriter):
    """The log of an `execute` run: meshes, keypoints, grasps, and per arm `/<arm>/joint_command`
    (JSON) at each command's scheduled time, one message per control period."""

    def __init__(self, path: str | Path, metadata: dict[str, str]):
        from demo2robot import __version__
        super().__init__(path, f"demo2robot {__version__}", metadata)

    def write_joint_command(self, arm: str, stamp_ns: int, positions, velocities) -> None:
        self.write_json(f"/{arm}/joint_command", {"positions": [float(x) for x in positions],
                                                  "velocities": [float(x) for x in velocities]},
                        stamp_ns, JOINT_COMMAND_SCHEMA)


def read_json_topic(path: str | Path, topic: str) -> list[tuple[int, dict]]:
    """(log_time, payload) of every message on a JSON topic, in file order (tests and tools)."""
    raw = _read_raw(Path(path), keep=lambda t: t == topic)
    return [(int(m.log_time), json.loads(m.data)) for _, m in raw.messages]


def _encode_color(color: np.ndarray, fmt: str, quality: int) -> bytes:
    import cv2
    bgr = np.ascontiguousarray(color[..., ::-1])
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if fmt == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 6]
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", bgr, params)
    if not ok:
        raise RuntimeError(f"could not encode a {fmt} image")
    return buf.tobytes()


# ------------------------------------------------------------------ reading

@dataclass
class _Raw:
    schemas: dict[int, object]
    channels: dict[int, object]
    messages: list  # (channel, Message)
    metadata: dict[str, dict[str, str]]
    truncated: bool


def _read_raw(path: Path, keep=lambda topic: True) -> _Raw:
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    if not path.is_file():
        raise InputError(path, "no such recording")
    schemas, channels, messages, metadata = {}, {}, [], {}
    footer = False
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is not None and keep(channel.topic):
                        messages.append((channel, record))
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    footer = True
        except Exception as exc:  # truncated or corrupt tail: keep what was read, if anything
            if not messages:
                raise InputError(path, f"not a readable MCAP recording ({type(exc).__name__}: {exc})") from None
    return _Raw(schemas, channels, messages, metadata, truncated=not footer)


def _decode(channel, message, cls):
    msg = cls()
    msg.ParseFromString(message.data)
    return msg


def _decode_color(path: Path, channel, message, is_raw: bool) -> np.ndarray:
    import cv2
    _, CompressedImage_pb2, _, RawImage_pb2, _ = _pb()
    if is_raw:
        raw = _decode(channel, message, RawImage_pb2.RawImage)
        if raw.encoding not in ("rgb8", "bgr8"):
            raise InputError(path, f"colour image encoding {raw.encoding!r} is not rgb8/bgr8")
        img = np.frombuffer(raw.data, np.uint8).reshape(raw.height, raw.step)[:, :3 * raw.width]
        img = img.reshape(raw.height, raw.width, 3)
        return img[..., ::-1].copy() if raw.encoding == "bgr8" else img.copy()
    comp = _decode(channel, message, CompressedImage_pb2.CompressedImage)
    bgr = cv2.imdecode(np.frombuffer(comp.data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(path, f"colour image at {message.log_time} ns does not decode as {comp.format}")
    return bgr[..., ::-1].copy()


def read_recording(path: str | Path, allow_truncated: bool = True, stride: int = 1, max_frames: int | None = None,
                   pose_tolerance_ns: int | None = None, memory_budget: float | None = None) -> Recording:
    """Frames paired by stamp, calibration and /tf poses; ground-truth topics are never decoded.

    `stride`, `max_frames`: keep every stride-th frame, at most max_frames of them (only those are
    decoded: a long recording need not fit in memory). Poses (/tf, /arm/tool_pose) may come from
    another clock: each frame takes the pose nearest its stamp within `pose_tolerance_ns` (default:
    half the median frame spacing); frames left without one are counted in a warning.
    `memory_budget` (bytes): decoded frames take 7 bytes a pixel (colour + float depth); a recording
    that would need more is read with the smallest stride that fits, and says so."""
    path = Path(path)
    if stride < 1 or (max_frames is not None and max_frames < 1):
        raise ValueError("stride and max_frames must be positive")
    raw = _read_raw(path, keep=lambda topic: not topic.startswith(GT_PREFIX))
    if raw.truncated and not allow_truncated:
        raise InputError(path, "recording is truncated (no MCAP footer)")
    CameraCalibration_pb2, _, FrameTransform_pb2, RawImage_pb2, _ = _pb()
    meta = RecordingMetadata.from_record(raw.metadata.get(METADATA_NAME, {}))
    by_topic: dict[str, list] = {}
    for channel, message in raw.messages:
        by_topic.setdefault(channel.topic, []).append((channel, message))
    if not by_topic.get(CALIBRATION_TOPIC):
        raise InputError(path, f"recording has no camera calibration ({CALIBRATION_TOPIC})")
    if not by_topic.get(DEPTH_TOPIC):
        raise InputError(path, f"recording has no depth images ({DEPTH_TOPIC})")
    if not by_topic.get(COLOR_TOPIC):
        raise InputError(path, f"recording has no colour images ({COLOR_TOPIC})")
    cal = _decode(*by_topic[CALIBRATION_TOPIC][0], CameraCalibration_pb2.CameraCalibration)
    if len(cal.K) != 9 or cal.width <= 0 or cal.height <= 0:
        raise InputError(path, "camera calibration has no valid K or image size")
    intr = Intrinsics(int(cal.width), int(cal.height), np.array(cal.K, dtype=np.float64).reshape(3, 3),
                      tuple(float(d) for d in cal.D), cal.distortion_model or "plumb_bob")
    schema_names = {cid: raw.schemas[ch.schema_id].name if ch.schema_id in raw.schemas else ""
                    for cid, ch in raw.channels.items()}

    poses: dict[int, np.ndarray] = {}
    pose_frame = None
    for channel, message in by_topic.get(TF_TOPIC, []):
        tf = _decode(channel, message, FrameTransform_pb2.FrameTransform)
        if tf.child_frame_id == CAMERA_FRAME:
            poses[message.log_time] = _matrix(tf.translation, tf.rotation)
            pose_frame = tf.parent_frame_id
    arm_poses = {}
    for channel, message in by_topic.get(ARM_POSE_TOPIC, []):
        tf = _decode(channel, message, FrameTransform_pb2.FrameTransform)
        arm_poses[message.log_time] = _matrix(tf.translation, tf.rotation)
    depths = {m.log_time: (c, m) for c, m in by_topic[DEPTH_TOPIC]}
    # the pair was cut by a kill between the two writes
    pairs = [(c, m) for c, m in by_topic[COLOR_TOPIC] if m.log_time in depths][::stride][:max_frames]
    if memory_budget is not None and pairs:
        fit = max(1, int(memory_budget // (7 * intr.width * intr.height)))
        if len(pairs) > fit:
            import logging
            step = -(-len(pairs) // fit)
            logging.getLogger("demo2robot.io.recording").warning(
                "%s: %d frames of %dx%d need %.1f GB decoded; keeping 1 frame in %d (%d frames) within %.1f GB",
                path, len(pairs), intr.width, intr.height, 7 * intr.width * intr.height * len(pairs) / 1e9, step,
                len(pairs[::step]), memory_budget / 1e9)
            pairs = pairs[::step]
    stamps = [m.log_time for _, m in pairs]
    tol = pose_tolerance_ns if pose_tolerance_ns is not None else _default_pose_tolerance(stamps)
    poses = _nearest(poses, stamps, tol)
    arm_poses = _nearest(arm_poses, stamps, tol)
    frames = []
    for channel, message in pairs:
        color = _decode_color(path, channel, message, schema_names.get(channel.id) == "foxglove.RawImage")
        dmsg = _decode(*depths[message.log_time], RawImage_pb2.RawImage)
        if dmsg.encoding not in ("16UC1", "mono16"):
            raise InputError(path, f"depth encoding {dmsg.encoding!r} is not 16UC1")
        depth = np.frombuffer(dmsg.data, "<u2").reshape(dmsg.height, dmsg.step // 2)[:, :dmsg.width]
        if depth.shape != color.shape[:2]:
            raise InputError(path, f"colour {color.shape[1]}x{color.shape[0]} and depth {depth.shape[1]}x{depth.shape[0]}"
                                   " differ in size (depth must be registered to colour)")
        if depth.shape != (intr.height, intr.width):
            raise InputError(path, f"images are {depth.shape[1]}x{depth.shape[0]}, calibration says {intr.width}x{intr.height}")
        frames.append(RGBDFrame(len(frames), int(message.log_time), color,
                                depth.astype(np.float32) * np.float32(meta.depth_scale), poses.get(message.log_time),
                                arm_poses.get(message.log_time)))
    if not frames:
        raise InputError(path, "recording has no colour frame with a matching depth frame")
    if all(not np.any(f.depth) for f in frames):
        raise InputError(path, "every depth image is zero")
    _warn_unpaired(path, frames, tol, pose_frame is not None, bool(by_topic.get(ARM_POSE_TOPIC)))
    if pose_frame is not None and any(f.camera_pose is None for f in frames):
        pose_frame = None  # poses on only some frames are not a trajectory
        for f in frames:
            f.camera_pose = None
    return Recording(path, meta, intr, frames, pose_frame, raw.truncated)


def _default_pose_tolerance(stamps: list[int]) -> int:
    """Half the median frame spacing (a pose then pairs with at most one frame); 50 ms for one frame."""
    if len(stamps) < 2:
        return 50_000_000
    return max(1, int(np.median(np.diff(np.sort(np.asarray(stamps, np.int64)))) // 2))


def _nearest(poses: dict[int, np.ndarray], stamps: list[int], tol: int) -> dict[int, np.ndarray]:
    """stamp -> the pose nearest it within tol (an exact stamp wins), for each stamp that has one."""
    if not poses:
        return {}
    keys = np.array(sorted(poses), np.int64)
    out = {}
    for s in stamps:
        if s in poses:
            out[s] = poses[s]
            continue
        i = int(np.searchsorted(keys, s))
        best = min((k for k in (i - 1, i) if 0 <= k < len(keys)), key=lambda k: abs(int(keys[k]) - s))
        if abs(int(keys[best]) - s) <= tol:
            out[s] = poses[int(keys[best])]
    return out


def _warn_unpaired(path: Path, frames: list[RGBDFrame], tol: int, camera_tf: bool, arm: bool) -> None:
    import logging
    log = logging.getLogger("demo2robot.io.recording")
    checks = (("camera_pose", TF_TOPIC, camera_tf, "camera poses are not used (odometry instead)"),
              ("arm_pose", ARM_POSE_TOPIC, arm, "those frames are left out of hand-eye"))
    for attr, topic, present, consequence in checks:
        if not present:
            continue
        missing = sum(getattr(f, attr) is None for f in frames)
        if missing:
            log.warning("%s: %d of %d frames have no %s pose within %.1f ms of their stamp: %s",
                        path, missing, len(frames), topic, tol / 1e6, consequence)


def read_ground_truth(path: str | Path) -> GroundTruth:
    """The /ground_truth topics of a synthetic recording (evaluation and tests only)."""
    path = Path(path)
    raw = _read_raw(path, keep=lambda topic: topic.startswith(GT_PREFIX))
    _, _, FrameTransform_pb2, _, SceneUpdate_pb2 = _pb()
    objects, poses, cams, contacts, hand_eye, eye_to_hand = {}, {}, [], [], None, None
    for channel, message in raw.messages:
        if channel.topic == GT_OBJECTS_TOPIC:
            update = _decode(channel, message, SceneUpdate_pb2.SceneUpdate)
            for e in update.entities:
                meta = {kv.key: kv.value for kv in e.metadata}
                tri = e.triangles[0]
                objects[e.id] = GroundTruthObject(
                    e.id, meta["category"], np.array([[p.x, p.y, p.z] for p in tri.points]),
                    np.array(tri.indices, dtype=np.int64).reshape(-1, 3),
                    np.array([[c.r, c.g, c.b] for c in tri.colors]), np.array(json.loads(meta["labels"])),
                    tuple(json.loads(meta["group_names"])))
        elif channel.topic == GT_POSES_TOPIC:
            tf = _decode(channel, message, FrameTransform_pb2.FrameTransform)
            poses.setdefault(tf.child_frame_id, []).append((message.log_time, _matrix(tf.translation, tf.rotation)))
        elif channel.topic in (GT_CAMERA_TOPIC, GT_HAND_EYE_TOPIC, GT_EYE_TO_HAND_TOPIC):
            tf = _decode(channel, message, FrameTransform_pb2.FrameTransform)
            if channel.topic == GT_HAND_EYE_TOPIC:
                hand_eye = _matrix(tf.translation, tf.rotation)
            elif channel.topic == GT_EYE_TO_HAND_TOPIC:
                eye_to_hand = _matrix(tf.translation, tf.rotation)
            else:
                cams.append((message.log_time, _matrix(tf.translation, tf.rotation)))
        elif channel.topic == GT_CONTACTS_TOPIC:
            contacts.append({**json.loads(message.data), "stamp_ns": int(message.log_time)})
    if not objects and hand_eye is None and eye_to_hand is None:
        raise InputError(path, "recording has no ground truth (not a synthetic recording)")
    return GroundTruth(objects, poses, cams, contacts, hand_eye, eye_to_hand)


def copy_recording(src: str | Path, dst: str | Path, drop_prefix: str | None = GT_PREFIX,
                   drop_topics: tuple[str, ...] = ()) -> Path:
    """Copy a recording without some topics (the ground truth by default), keeping schemas and metadata."""
    from mcap.writer import CompressionType, Writer
    src, dst = Path(src), Path(dst)

    def keep(topic: str) -> bool:
        return topic not in drop_topics and not (drop_prefix and topic.startswith(drop_prefix))

    raw = _read_raw(src, keep=keep)
    with open(dst, "wb") as f:
        w = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        w.start(profile="", library="demo2robot copy")
        for name, data in raw.metadata.items():
            w.add_metadata(name, data)
        schema_ids, channel_ids = {}, {}
        for channel, message in raw.messages:
            if channel.id not in channel_ids:
                s = raw.schemas.get(channel.schema_id)
                if s is not None and s.id not in schema_ids:
                    schema_ids[s.id] = w.register_schema(name=s.name, encoding=s.encoding, data=s.data)
                channel_ids[channel.id] = w.register_channel(topic=channel.topic,
                                                             message_encoding=channel.message_encoding,
                                                             schema_id=schema_ids.get(channel.schema_id, 0))
            w.add_message(channel_id=channel_ids[channel.id], log_time=message.log_time,
                          publish_time=message.publish_time, data=message.data)
        w.finish()
    return dst


def iter_topics(path: str | Path) -> Iterator[tuple[str, int]]:
    """(topic, message count) for a recording, for `demo2robot info`-style summaries and tests."""
    raw = _read_raw(Path(path))
    counts: dict[str, int] = {}
    for channel, _ in raw.messages:
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    yield from sorted(counts.items())


