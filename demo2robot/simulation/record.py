"""Write a simulated task recording: the rendered RGB-D stream, calibration, /tf when the camera is
arm-mounted, and the ground truth (meshes with groups, object and camera poses, true contacts; on request
the hand and arm mask).

/ground_truth/hand_mask (SimConfig.gt_hand_mask): foxglove.RawImage, encoding "mono8", one per colour
frame at its stamp, registered to it: 255 where the hand is the nearest surface, 170 the bare forearm,
85 a sleeve, 0 anything else (hand + arm = mask > 0). `read_hand_masks` reads them back.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from demo2robot import __version__
from demo2robot.io.recording import (CAMERA_FRAME, GT_CAMERA_TOPIC, GT_POSES_TOPIC, GroundTruthObject, Intrinsics,
                                     RecordingMetadata, RecordingWriter)
from demo2robot.simulation.conditions import DEFAULT, Conditions
from demo2robot.simulation.rgbd import render_rgbd
from demo2robot.geometry.rigid import transform
from demo2robot.simulation.scene import TaskScene
from demo2robot.simulation.tasks import SCENES, TaskSpec

# 320x240 at fx = 307 px: a D435's colour stream at 640x480 binned 2x2, to keep the bundled files small
SIM_WIDTH, SIM_HEIGHT, SIM_FOCAL = 320, 240, 307.0
HAND_MASK_TOPIC = "/ground_truth/hand_mask"
MASK_VALUES = {"hand": 255, "forearm": 170, "sleeve": 85}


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
    #    (never by default with a fixed camera: a tripod, pose unknown)
    seed: int = 0
    conditions: Conditions = DEFAULT  # light, skin, prints, cloth table, fixed camera, forearm (conditions.py)
    gt_hand_mask: bool = False  # write /ground_truth/hand_mask per frame
    task_spec: TaskSpec | None = None  # a scene not in SCENES (the task bench's trials); names it `scene`


def hand_mask(surfaces, surface_ids: np.ndarray) -> np.ndarray:
    """(H, W) uint8: MASK_VALUES where the hand, forearm or sleeve is the nearest surface, else 0."""
    mask = np.zeros(surface_ids.shape, np.uint8)
    for k, s in enumerate(surfaces):
        if s.name in MASK_VALUES:
            mask[surface_ids == k] = MASK_VALUES[s.name]
    return mask


def _write_mask(writer: RecordingWriter, mask: np.ndarray, stamp_ns: int) -> None:
    from foxglove_schemas_protobuf import RawImage_pb2
    h, w = mask.shape
    msg = RawImage_pb2.RawImage(frame_id=CAMERA_FRAME, width=w, height=h, encoding="mono8", step=w,
                                data=np.ascontiguousarray(mask, np.uint8).tobytes())
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(int(stamp_ns), 1_000_000_000)
    writer._write_pb(HAND_MASK_TOPIC, msg, stamp_ns)


def read_hand_masks(path: str | Path) -> list[tuple[int, np.ndarray]]:
    """(stamp ns, (H, W) uint8 mask) of every /ground_truth/hand_mask message, in file order."""
    from foxglove_schemas_protobuf import RawImage_pb2
    from mcap.reader import make_reader
    out = []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=[HAND_MASK_TOPIC]):
            msg = RawImage_pb2.RawImage()
            msg.ParseFromString(message.data)
            img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, :msg.width]
            out.append((int(message.log_time), img.copy()))
    return out


def record_sim(out: str | Path, config: SimConfig, should_stop: Callable[[], bool] = lambda: False,
               progress: Callable[[int, int], None] | None = None) -> int:
    """Render and write the scene; returns the number of frames written (fewer if stopped)."""
    if config.task_spec is None and config.scene not in SCENES:
        raise KeyError(config.scene)
    task = config.task_spec or SCENES[config.scene]
    cond = config.conditions
    scene = TaskScene(task, config.role, seed=config.seed, conditions=cond)
    intr = Intrinsics.pinhole(config.width, config.height, config.focal)
    states = scene.timeline(config.scan_frames, config.fps, intrinsics=intr)
    if config.max_frames is not None and config.max_frames < len(states):
        first_hand = next((k for k, st in enumerate(states) if st.hand is not None), None)
        lost = "" if first_hand is None or first_hand < config.max_frames else \
            f"; the hand first appears in frame {first_hand}, so this recording has none"
        logging.getLogger(__name__).warning(
            "%d frames keep only part of the scripted %s %s scene, which needs %d frames%s", config.max_frames,
            config.scene, config.role, len(states), lost)
        states = states[:config.max_frames]
    if config.camera_tf is None:
        with_tf = config.role == "target" and not cond.fixed_camera
    else:
        with_tf = config.camera_tf
    extra = {"role": config.role, "camera": "arm-mounted" if with_tf else "handheld"}
    if cond.fixed_camera:
        extra["camera"] = "fixed"
    if cond != DEFAULT:
        extra["conditions"] = repr(cond)
    meta = RecordingMetadata(device="sim", serial=f"sim-{config.seed}", task=task.name, scene=config.scene,
                             software_version=__version__, extra=extra)
    gains = cond.gains()
    rng = np.random.default_rng(config.seed + (0 if config.role == "demo" else 1))
    written = 0
    with RecordingWriter(out, meta, intr, color_format=config.color_format) as writer:
        for name, o in scene.objects.items():
            writer.write_gt_object(GroundTruthObject(name, o.spec.category, o.vertices, o.faces, o.colors, o.labels,
                                                     o.group_names), 0)
        for k, state in enumerate(states):
            if should_stop():
                break
            surfaces = scene.surfaces(state)
            frame = render_rgbd(surfaces, intr, state.camera, rng, gains=gains, color_noise=cond.color_noise)
            writer.write_frame(state.stamp_ns, frame.color, frame.depth_mm, state.camera if with_tf else None)
            if config.gt_hand_mask:
                _write_mask(writer, hand_mask(surfaces, frame.surface_ids), state.stamp_ns)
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
