"""The RGB-D inputs users have, all read into the project's `Recording`.

`open_recording` takes the project's own MCAP (read by io/recording.py, unchanged), ROS 2 bags (a
.mcap / .db3 file or the bag folder), ROS 1 bags and RealSense Viewer .bag files (ros_bag.py, through
rosbags), and folders of colour + 16-bit depth images (frame_folder.py). `write_recording` turns any
of them into the project's MCAP (`demo2robot convert`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from demo2robot.errors import InputError
from demo2robot.io.formats.convert import write_recording
from demo2robot.io.formats.detect import InputFormat, detect_format
from demo2robot.io.formats.options import PinholeSpec, ReadOptions, TopicChoice
from demo2robot.io.recording import Intrinsics, Recording

__all__ = ["InputFormat", "PinholeSpec", "ReadOptions", "TopicChoice", "detect_format", "open_recording",
           "write_recording"]


MEMORY_BUDGET = 1.5e9  # bytes of decoded frames: a minute at 30 fps of 640x480 (3.9 GB) is read at every 3rd frame


def open_recording(path: str | Path, topics: TopicChoice | None = None,
                   intrinsics: str | Path | PinholeSpec | Intrinsics | None = None, depth_scale: float | None = None,
                   fps: float | None = None, pair_tolerance_ms: float = 20.0) -> Recording:
    """Any supported input as a Recording (colour RGB uint8, depth float32 metres registered to colour).

    topics: ROS bags' colour / depth / camera_info topics (default: found by type and name).
    intrinsics: `fx,fy,cx,cy`, an intrinsics file, or a spec: needed by frame folders without an
    intrinsics file; for bags it replaces the colour camera_info. depth_scale: metres per 16-bit depth
    unit (default: the format's own, millimetres). fps: stamps of frame folders (default 30).
    The project's MCAP ignores these options: its file says all of it.
    """
    path = Path(path)
    fmt = detect_format(path)
    if fmt is InputFormat.PROJECT_MCAP:
        from demo2robot.io.recording import read_recording
        rec = read_recording(path, memory_budget=MEMORY_BUDGET)
        if not rec.metadata.device:  # an MCAP of this layout without the "demo2robot" metadata record
            rec.metadata = replace(rec.metadata, device="unknown")
        return rec
    options = _options(topics, intrinsics, depth_scale, fps, pair_tolerance_ms)
    if fmt is InputFormat.FRAME_FOLDER:
        from demo2robot.io.formats.frame_folder import read_frame_folder
        return read_frame_folder(path, options)
    from demo2robot.io.formats.ros_bag import read_ros_bag
    return read_ros_bag(path, options)


def _options(topics, intrinsics, depth_scale, fps, pair_tolerance_ms) -> ReadOptions:
    from demo2robot.io.formats.intrinsics_spec import parse_intrinsics
    if depth_scale is not None and not depth_scale > 0:
        raise InputError(None, f"--depth-scale must be positive metres per unit (got {depth_scale})")
    if fps is not None and not fps > 0:
        raise InputError(None, f"--fps must be positive (got {fps})")
    if not pair_tolerance_ms >= 0:
        raise InputError(None, f"the pairing tolerance must not be negative (got {pair_tolerance_ms} ms)")
    if isinstance(intrinsics, Intrinsics):
        K = intrinsics.K
        spec = PinholeSpec(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), tuple(intrinsics.D),
                           intrinsics.distortion_model, intrinsics.width, intrinsics.height, "the given intrinsics")
    elif intrinsics is None or isinstance(intrinsics, PinholeSpec):
        spec = intrinsics
    else:
        spec = parse_intrinsics(intrinsics)
    return ReadOptions(topics or TopicChoice(), spec, depth_scale, fps or 30.0, round(pair_tolerance_ms * 1e6))
