"""What perception saw and how sure it is, for a demo and a scan alike: the summary `demo` and `scan`
print and contacts.json carries, with its warnings."""

from __future__ import annotations

from dataclasses import dataclass

from demo2robot.perception.frames import SceneAnalysis
from demo2robot.perception.fusion import RegionVerdict


@dataclass
class PerceptionReport:
    """What the perception saw and how sure it is: the demo's summary and its warnings."""

    camera: str  # "static", "moving (odometry)" or "/tf"
    hands: str  # the hands backend that found the hands
    landmark_frames: int
    skin_model: dict | None
    table_tolerance: float  # m
    table_departure: float  # m: how far the table surface departs from a plane
    objects: list[RegionVerdict]
    warnings: list[str]

    def to_json(self) -> dict:
        return {"camera": self.camera, "hands": self.hands, "landmark_frames": self.landmark_frames,
                "skin_model": self.skin_model, "table_tolerance_mm": round(self.table_tolerance * 1000, 1),
                "table_departure_mm": round(self.table_departure * 1000, 1),
                "objects": [{"size_cm": round(v.size * 100, 1), "height_cm": round(v.height * 100, 1),
                             "kept": v.kept, "reason": v.reason} for v in self.objects],
                "warnings": self.warnings}

    @staticmethod
    def from_json(d: dict) -> "PerceptionReport":
        """Back from contacts.json (a processed demo folder keeps its warnings)."""
        objects = [RegionVerdict(o["size_cm"] / 100, o["height_cm"] / 100, 0, o["kept"], o["reason"])
                   for o in d.get("objects", [])]
        return PerceptionReport(d["camera"], d["hands"], d["landmark_frames"], d.get("skin_model"),
                                d["table_tolerance_mm"] / 1000, d["table_departure_mm"] / 1000, objects,
                                list(d.get("warnings", [])))


def scene_report(analysis: SceneAnalysis, frame_name: str, verdicts: list[RegionVerdict]) -> PerceptionReport:
    if frame_name != "camera_0":
        camera = "/tf"
    else:
        camera = "static" if analysis.motion is not None and analysis.motion.static else "moving (odometry)"
    t = analysis[0].table
    h = analysis.hands
    return PerceptionReport(camera, h.backend, h.landmark_frames, h.colour_model, t.tolerance, t.max_departure,
                            list(verdicts), list(h.warnings))
