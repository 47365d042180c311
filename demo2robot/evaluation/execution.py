"""Where the transferred keypoints of an `execute` run land on the synthetic targets: on the right
object and semantic group (ground truth from the target recording and the task scene)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo2robot.geometry.rigid import transform
from demo2robot.io.recording import read_ground_truth
from demo2robot.simulation.tasks import TASKS


@dataclass(frozen=True)
class KeypointCheck:
    step: str
    expected_object: str
    expected_group: str
    found_object: str
    found_group: str
    distance: float  # m from the keypoint to the nearest true surface vertex

    @property
    def hit(self) -> bool:
        return self.found_object == self.expected_object and self.found_group == self.expected_group and self.distance < 0.02


def check_keypoints(task: str, target_recording: Path, keypoints: list[dict]) -> list[KeypointCheck]:
    """keypoints: the run summary's [{"step", "contact", "position"}]; the demo's contacts come in the
    task's step order, so contact k is the task's step k."""
    spec = TASKS[task]
    gt = read_ground_truth(target_recording)
    surfaces = {name: transform(gt.object_poses[name][0][1], o.vertices) for name, o in gt.objects.items()}
    out = []
    for kp in keypoints:
        demo_step = spec.steps[kp["contact"]]
        target = next(o for o in spec.target_objects if o.name == demo_step.object)
        want = spec.keypoint(demo_step.keypoint).groups[target.category]
        p = np.asarray(kp["position"], float)
        best = min(((float(np.linalg.norm(v - p, axis=1).min()), name, int(np.argmin(np.linalg.norm(v - p, axis=1))))
                    for name, v in surfaces.items()))
        o = gt.objects[best[1]]
        out.append(KeypointCheck(kp["step"], demo_step.object, want, best[1], o.group_names[o.labels[best[2]]], best[0]))
    return out
