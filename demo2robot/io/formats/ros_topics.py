"""Which topics of a ROS bag are the colour stream, the depth stream and their calibrations.

Found by message type first, then by name: realsense2_camera's ROS 2 (`/camera/camera/...`) and ROS 1
(`/camera/...`) names, aligned (`aligned_depth_to_color`, `depth_registered`) before unaligned depth,
raw before compressed, and RealSense Viewer bags (`/device_0/sensor_N/Color_0/image/data`). A user's
--color-topic / --depth-topic / --info-topic win over all of it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from demo2robot.errors import InputError
from demo2robot.io.formats.options import TopicChoice
from demo2robot.io.formats.ros_messages import CAMERA_INFO, IMAGE, IMAGE_TYPES

_ALIGNED = ("aligned_depth_to_color", "depth_registered", "aligned_depth_to_colour")
_COLOR_WORDS = ("color", "colour", "rgb")


@dataclass(frozen=True)
class BagTopics:
    color: str
    color_type: str  # sensor_msgs/msg/Image or sensor_msgs/msg/CompressedImage
    depth: str
    depth_type: str
    color_info: str | None  # None: no CameraInfo found (the user's --intrinsics must stand in)
    depth_info: str | None  # the depth stream's own CameraInfo (needed to register unaligned depth)
    aligned_by_name: bool  # the depth topic says it is registered to colour
    info_topics: tuple[str, ...] = ()  # every CameraInfo topic (for error messages)


def _words(topic: str) -> str:
    return topic.lower()


def _is_color(topic: str) -> bool:
    t = _words(topic)
    return any(w in t for w in _COLOR_WORDS) and "depth" not in t and "infra" not in t


def _is_depth(topic: str) -> bool:
    t = _words(topic)
    # image_transport's lossy `/compressed` of a depth image is no depth; `/compressedDepth` is
    return "depth" in t and "infra" not in t and not t.endswith("/compressed") and "aligned_depth_to_infra" not in t


def is_aligned_name(topic: str) -> bool:
    return any(a in _words(topic) for a in _ALIGNED)


def _rank(topic: str, msgtype: str) -> tuple:
    # raw before compressed, the conventional leaf names before others, then the shortest name
    leaf_ok = topic.endswith(("/image_raw", "/image_rect_raw", "/image/data", "/image_rect_color", "/image"))
    return (msgtype != IMAGE, not leaf_ok, len(topic), topic)


def info_namespace(info_topic: str) -> str:
    """`/a/b/camera_info` -> `/a/b`; RealSense Viewer's `/.../Color_0/info/camera_info` -> `/.../Color_0`."""
    ns = info_topic.rsplit("/", 1)[0]
    return ns[: -len("/info")] if ns.endswith("/info") else ns


def info_for(image_topic: str, infos: list[str]) -> str | None:
    """The CameraInfo topic beside an image topic: the one whose namespace is the image's longest prefix."""
    best, best_len = None, -1
    for info in infos:
        ns = info_namespace(info)
        if (image_topic.startswith(ns + "/") or ns == "") and len(ns) > best_len:
            best, best_len = info, len(ns)
    return best


def _listing(images: dict[str, str]) -> str:
    return ", ".join(f"{t} ({m.rsplit('/', 1)[-1]})" for t, m in sorted(images.items())) or "none"


def choose_topics(path: Path, connections: dict[str, str], choice: TopicChoice) -> BagTopics:
    """connections: topic -> message type (rosbags' normalised `pkg/msg/Type`)."""
    images = {t: m for t, m in connections.items() if m in IMAGE_TYPES}
    infos = sorted(t for t, m in connections.items() if m == CAMERA_INFO)

    def explicit(topic: str, flag: str, kinds: tuple[str, ...]) -> str:
        if topic not in connections:
            raise InputError(path, f"{flag} {topic} is not in the bag (image topics: {_listing(images)})")
        if connections[topic] not in kinds:
            raise InputError(path, f"{flag} {topic} is {connections[topic]}, not {' or '.join(kinds)}")
        return topic

    if choice.color:
        color = explicit(choice.color, "--color-topic", IMAGE_TYPES)
    else:
        found = sorted((t for t in images if _is_color(t)), key=lambda t: _rank(t, images[t]))
        if not found:
            raise InputError(path, f"no colour image topic found (image topics: {_listing(images)}); "
                                   "choose one with --color-topic")
        color = found[0]
    if choice.depth:
        depth = explicit(choice.depth, "--depth-topic", IMAGE_TYPES)
    else:
        found = sorted((t for t in images if _is_depth(t)),
                       key=lambda t: (not is_aligned_name(t), *_rank(t, images[t])))
        if not found:
            raise InputError(path, f"no depth image topic found (image topics: {_listing(images)}); "
                                   "choose one with --depth-topic")
        depth = found[0]
    if color == depth:
        raise InputError(path, f"{color} cannot be both the colour and the depth topic")
    if choice.info:
        color_info = explicit(choice.info, "--info-topic", (CAMERA_INFO,))
    else:
        color_info = info_for(color, infos)
    depth_info = info_for(depth, [i for i in infos if i != color_info]) if not is_aligned_name(depth) else None
    return BagTopics(color, images[color], depth, images[depth], color_info, depth_info, is_aligned_name(depth),
                     tuple(infos))


_RS_STREAM_TF = re.compile(r"/tf/(ref_)?\d+$")


def realsense_stream_tf(topic: str, msgtype: str) -> bool:
    """RealSense Viewer bags: `/device_0/sensor_N/<Stream>/tf/<ref>` geometry_msgs/Transform, ref -> stream."""
    return msgtype == "geometry_msgs/msg/Transform" and bool(_RS_STREAM_TF.search(topic))


def stream_namespace(image_topic: str) -> str:
    """`/device_0/sensor_1/Color_0/image/data` -> `/device_0/sensor_1/Color_0`."""
    return image_topic[: -len("/image/data")] if image_topic.endswith("/image/data") else image_topic.rsplit("/", 1)[0]
