"""Any Recording written as the project's own MCAP, appearing only when complete."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.io.atomic import atomic_output
from demo2robot.io.recording import Recording, RecordingWriter


def depth_units(depth: np.ndarray, scale: float) -> np.ndarray:
    """Metres back to uint16 units of `scale` (exact for depth that came from such units);
    0 where invalid or beyond the 16-bit range."""
    units = np.rint(np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0) / scale)
    return np.where((units > 0) & (units <= 65535), units, 0).astype(np.uint16)


def write_recording(rec: Recording, out: Path, color_format: str = "png") -> Path:
    """png keeps colour pixel-exact (jpeg would compress a second time)."""
    scale = rec.metadata.depth_scale
    with atomic_output(out) as tmp:
        with RecordingWriter(tmp, rec.metadata, rec.intrinsics, color_format=color_format) as writer:
            for frame in rec.frames:
                writer.write_frame(frame.stamp_ns, frame.color, depth_units(frame.depth, scale),
                                   frame.camera_pose, rec.pose_frame or "world")
                if frame.arm_pose is not None:
                    writer.write_arm_pose(frame.arm_pose, frame.stamp_ns)
    return out
