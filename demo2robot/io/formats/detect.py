"""Which reader a path needs, from what the file or folder holds (its name only where contents agree)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

from demo2robot.errors import InputError

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0"
SQLITE_MAGIC = b"SQLite format 3\x00"


class InputFormat(str, Enum):
    PROJECT_MCAP = "demo2robot MCAP"  # the project's own layout (Foxglove protobuf): io/recording.py
    ROS2_FILE = "ROS 2 bag file"  # one .mcap (CDR messages) or .db3 storage file
    ROS2_FOLDER = "ROS 2 bag folder"  # metadata.yaml + storage files
    ROS1_BAG = "ROS 1 bag"  # includes RealSense Viewer recordings
    FRAME_FOLDER = "folder of frames"


def detect_format(path: Path) -> InputFormat:
    if path.is_dir():
        return InputFormat.ROS2_FOLDER if (path / "metadata.yaml").is_file() else InputFormat.FRAME_FOLDER
    if not path.exists():
        if path.suffix.lower() == ".mcap":
            return InputFormat.PROJECT_MCAP  # read_recording's own "no such recording"
        raise InputError(path, "no such file or folder")
    with open(path, "rb") as f:
        head = f.read(16)
    if head.startswith(ROS1_MAGIC):
        if path.suffix.lower() != ".bag":  # rosbags tells ROS 1 from ROS 2 by the suffix
            raise InputError(path, "is a ROS 1 bag: rename it to end in .bag")
        return InputFormat.ROS1_BAG
    if path.suffix.lower() == ".bag":
        raise InputError(path, "not a ROS 1 bag (no '#ROSBAG V2.0' header)")
    if head.startswith(SQLITE_MAGIC) and path.suffix.lower() == ".db3":
        return InputFormat.ROS2_FILE
    if head.startswith(MCAP_MAGIC) and _mcap_is_ros2(path):
        if path.suffix.lower() != ".mcap":
            raise InputError(path, "is a ROS 2 MCAP bag: rename it to end in .mcap")
        return InputFormat.ROS2_FILE
    if head.startswith(MCAP_MAGIC) or path.suffix.lower() == ".mcap":
        return InputFormat.PROJECT_MCAP  # including a broken one: read_recording says what is wrong
    raise InputError(path, "is not a recording this reads: a .mcap (demo2robot or ROS 2), a ROS 2 bag folder, "
                           "a ROS 1 / RealSense .bag or a folder of colour + depth images")


def _mcap_is_ros2(path: Path) -> bool:
    """The first channel decides: ROS 2 bags carry CDR messages with ros2msg/ros2idl schemas."""
    from mcap.records import Channel, Schema
    from mcap.stream_reader import StreamReader
    schemas: dict[int, str] = {}
    try:
        with open(path, "rb") as f:
            for record in StreamReader(f, validate_crcs=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.encoding
                elif isinstance(record, Channel):
                    return record.message_encoding == "cdr" or schemas.get(record.schema_id, "").startswith("ros2")
    except Exception:  # corrupt or truncated: not ours to judge here
        return False
    return False
