"""Write a simulated task recording: the rendered RGB-D stream, calibration, /tf when the camera is
arm-mounted, and the ground truth (meshes with groups, object and camera poses, true contacts)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from demo2robot import __version__
from demo2robot.io.recording import (GT_CAMERA_TOPIC, GT_POSES_TOPIC, GroundTruthObject, Intrinsics,
                                     RecordingMetadata, RecordingWriter)
from demo2robot.simulation.rgbd import render_rgbd
from demo2robot.geometry.rigid import transform
from demo2robot.simulation.scene import TaskScene
from demo2robot.simulation.tasks import SCENES

# 320x240 at fx = 307 px: a D435's colour stream at 640x480 binned 2x2, to keep the bundled files small
SIM_WIDTH, SIM_HEIGHT, SIM_FOCAL = 320, 240, 307.0


@dataclass(frozen=True)
class SimConfig:
    scene: str = "banana"
    role: str = "demo"  # "demo": scan orbit, then the hand's steps; "target": scan orbit only
    scan_frames: int = 20
    fps: float = 10.0
    max_frames: int | None = None
    width: int = SIM_WIDTH
    height: int = SIM_HEIGHT
    focal: float = SIM_FOCAL
    color_format: str = "jpeg"
    camera_tf: bool | None = None  # publish /tf camera poses (an arm-mounted camera); default: targets only
    seed: int = 0


def record_sim(out: str | Path, config: SimConfig, should_stop: Callable[[], bool] = lambda: False,
               progress: Callable[[int, int], None] | None = None) -> int:
    """Render and write the scene; returns the number of frames written (fewer if stopped)."""
    if config.scene not in SCENES:
        raise KeyError(config.scene)
    task = SCENES[config.scene]
    scene = TaskScene(task, config.role, seed=config.seed)
    states = scene.timeline(config.scan_frames, config.fps)
    if config.max_frames is not None:
        states = states[:config.max_frames]
    intr = Intrinsics.pinhole(config.width, config.height, config.focal)
    with_tf = (config.role == "target") if config.camera_tf is None else config.camera_tf
    meta = RecordingMetadata(device="sim", serial=f"sim-{config.seed}", task=task.name, scene=config.scene,
                             software_version=__version__,
                             extra={"role": config.role, "camera": "arm-mounted" if with_tf else "handheld"})
    rng = np.random.default_rng(config.seed + (0 if config.role == "demo" else 1))
    written = 0
    with RecordingWriter(out, meta, intr, color_format=config.color_format) as writer:
        for name, o in scene.objects.items():
            writer.write_gt_object(GroundTruthObject(name, o.spec.category, o.vertices, o.faces, o.colors, o.labels,
                                                     o.group_names), 0)
        for k, state in enumerate(states):
            if should_stop():
                break
            frame = render_rgbd(scene.surfaces(state), intr, state.camera, rng)
            writer.write_frame(state.stamp_ns, frame.color, frame.depth_mm, state.camera if with_tf else None)
            writer.write_gt_pose(GT_CAMERA_TOPIC, "camera", state.camera, state.stamp_ns)
            for name, T in state.object_poses.items():
                writer.write_gt_pose(GT_POSES_TOPIC, name, T, state.stamp_ns)
            previous = states[k - 1].contact if k else None
            if state.contact is not None and (previous is None or previous[:2] != state.contact[:2]):
                obj, keypoint, p = state.contact
                o = scene.objects[obj]
                group = task.keypoint(keypoint).groups[o.spec.category]
                writer.write_gt_contact({"object": obj, "keypoint": keypoint, "group": group,
                                         "position_object": [float(c) for c in p],
                                         "position_world": [float(c) for c in transform(state.object_poses[obj], p[None])[0]]},
                                        state.stamp_ns)
            written += 1
            if progress:
                progress(written, len(states))
    return written
