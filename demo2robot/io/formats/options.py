"""What a user may tell the readers about an input that does not say it itself."""

from __future__ import annotations

from dataclasses import dataclass, field

from demo2robot.io.recording import Intrinsics


@dataclass(frozen=True)
class TopicChoice:
    """Explicit topics of a ROS bag; None: found by message type and name."""
    color: str | None = None
    depth: str | None = None
    info: str | None = None  # the colour camera's sensor_msgs/CameraInfo


@dataclass(frozen=True)
class PinholeSpec:
    """Intrinsics given without an image size (--intrinsics, intrinsics.json): the images give it."""
    fx: float
    fy: float
    cx: float
    cy: float
    D: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    distortion_model: str = "plumb_bob"
    width: int | None = None
    height: int | None = None
    source: str = "--intrinsics"

    def for_size(self, width: int, height: int) -> Intrinsics:
        import numpy as np
        if (self.width, self.height) != (None, None) and (self.width, self.height) != (width, height):
            raise ValueError(f"intrinsics from {self.source} are for {self.width}x{self.height}, "
                             f"the images are {width}x{height}")
        K = np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)
        return Intrinsics(width, height, K, tuple(self.D), self.distortion_model)


@dataclass(frozen=True)
class ReadOptions:
    topics: TopicChoice = field(default_factory=TopicChoice)
    intrinsics: PinholeSpec | None = None  # overrides (or stands in for) the input's own calibration
    depth_scale: float | None = None  # metres per depth unit; None: the format's own (mm; TUM 1/5000)
    fps: float = 30.0  # stamps of frame folders that have none
    pair_tolerance_ns: int = 20_000_000  # colour-depth stamp pairing
