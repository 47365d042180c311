"""Tabletop scenes and their timelines: objects from the synthetic generator at metric size resting on a
table (world frame: table top is z = 0, z up), clutter boxes, a camera that orbits the objects (the scan)
and, in a demo, then watches a hand make each step's contact and move the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from demo2robot.datasets.synthetic.generate import RESOLUTION, instance_rng
from demo2robot.datasets.synthetic.task_objects import ALL_CATEGORIES
from demo2robot.features.render import look_at
from demo2robot.geometry.mesh import Mesh, clean
from demo2robot.geometry.rigid import transform
from demo2robot.simulation import hand as handmod
from demo2robot.simulation.rgbd import Surface
from demo2robot.simulation.tasks import ObjectSpec, TaskSpec

TABLE_HALF = (0.6, 0.45)
SKIN_VARIATION = 0.04


@dataclass
class SceneObject:
    spec: ObjectSpec
    vertices: np.ndarray  # object frame (origin at the footprint centre, z up), metres
    faces: np.ndarray
    colors: np.ndarray
    normals: np.ndarray
    labels: np.ndarray  # group per vertex (the fine colour mesh's vertices)
    group_names: tuple[str, ...]
    rest_pose: np.ndarray  # T_world_object at the start

    def group_point(self, group: str) -> tuple[np.ndarray, np.ndarray]:
        """A reachable surface point of `group` (object frame) and its normal: near the group's centre,
        preferring upward-facing vertices (a hand reaches down onto a table)."""
        g = self.group_names.index(group)
        idx = np.flatnonzero(self.labels == g)
        if not len(idx):
            raise ValueError(f"{self.spec.category} {self.spec.index} has no vertex in group {group!r}")
        up = self.normals[idx, 2]
        ok = idx[up > max(0.3, np.quantile(up, 0.6))] if np.any(up > 0.3) else idx[[np.argmax(up)]]
        centre = self.vertices[idx].mean(axis=0)
        best = ok[np.argmin(np.linalg.norm(self.vertices[ok] - centre, axis=1))]
        return self.vertices[best], self.normals[best]


def build_object(spec: ObjectSpec, seed: int = 0) -> SceneObject:
    """The generator's fine colour mesh (the same one `dataset synth` writes as color_mesh.obj, before its
    random pose), laid to rest, scaled to metres, with semantic groups on its own vertices."""
    cat = ALL_CATEGORIES[spec.category]
    model = cat.build(instance_rng(seed, cat.name, spec.index))
    fine = clean(Mesh(*model.shape.surface(RESOLUTION)))
    coords = model.shape.coords(fine.vertices)
    colors = np.clip(model.colors(coords), 0, 1).astype(np.float32)
    labels = model.groups(coords).astype(np.int64)
    R = trimesh.transformations.euler_matrix(*np.radians(spec.rest))[:3, :3]
    v = fine.vertices @ R.T
    v = v * (spec.extent / float((v.max(0) - v.min(0)).max()))
    v -= [(v[:, 0].max() + v[:, 0].min()) / 2, (v[:, 1].max() + v[:, 1].min()) / 2, v[:, 2].min()]
    normals = np.asarray(trimesh.Trimesh(v, fine.faces, process=False).vertex_normals)
    T = np.eye(4)
    T[:3, :3] = trimesh.transformations.rotation_matrix(np.radians(spec.yaw_deg), [0, 0, 1])[:3, :3]
    T[:3, 3] = [spec.xy[0], spec.xy[1], 0.0]
    return SceneObject(spec, v, fine.faces, colors, normals, labels, cat.group_names, T)


def table_surface() -> Surface:
    hx, hy = TABLE_HALF
    v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], float)
    return Surface(v, np.array([[0, 1, 2], [0, 2, 3]]), pattern="table", name="table")


def box_surface(x, y, sx, sy, sz, color) -> Surface:
    b = trimesh.creation.box(extents=[sx, sy, sz])
    b.apply_translation([x, y, sz / 2])
    return Surface(np.asarray(b.vertices), np.asarray(b.faces), color=np.asarray(color), name="clutter")


CLUTTER_COLOURS = ((0.15, 0.35, 0.75), (0.2, 0.6, 0.3), (0.55, 0.2, 0.6))


@dataclass
class FrameState:
    """Everything that is true at one frame: the pipeline sees only its render."""

    stamp_ns: int
    camera: np.ndarray  # T_world_camera
    object_poses: dict[str, np.ndarray]
    hand: np.ndarray | None  # T_world_hand
    curl: float
    contact: tuple[str, str, np.ndarray] | None  # (object, keypoint, point in object frame) while touching


def orbit_pose(centre: np.ndarray, distance: float, elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    eye = centre + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    R = look_at(eye, centre, np.array([0.0, 0.0, 1.0]))  # rows: right, down, forward (world -> camera)
    T = np.eye(4)
    T[:3, :3] = R.T
    T[:3, 3] = eye
    return T


class TaskScene:
    """A task's demo or target scene and its timeline of FrameStates."""

    def __init__(self, task: TaskSpec, role: str, seed: int = 0):
        if role not in ("demo", "target"):
            raise ValueError(role)
        self.task, self.role, self.seed = task, role, seed
        specs = task.demo_objects if role == "demo" else task.target_objects
        self.objects = {s.name: build_object(s, seed) for s in specs}
        centre = np.mean([o.rest_pose[:3, 3] for o in self.objects.values()], axis=0)
        self.centre = centre + [0, 0, 0.04]
        radius = max(np.linalg.norm(transform(o.rest_pose, o.vertices)[:, :2] - centre[:2], axis=1).max()
                     for o in self.objects.values())
        self.distance = float(np.clip(2.6 * radius, 0.38, 0.7))
        self.clutter = [box_surface(*d, CLUTTER_COLOURS[i % 3]) for i, d in enumerate(task.distractors)]
        rng = np.random.default_rng(seed)
        self.skin = np.clip(handmod.SKIN + rng.uniform(-SKIN_VARIATION, SKIN_VARIATION, 3), 0, 1)
        self._hand = {}

    # -- geometry at a frame
    def surfaces(self, state: FrameState) -> list[Surface]:
        out = [table_surface(), *self.clutter]
        for name, o in self.objects.items():
            out.append(Surface(transform(state.object_poses[name], o.vertices), o.faces, vertex_colors=o.colors, name=name))
        if state.hand is not None:
            key = round(state.curl, 3)
            if key not in self._hand:
                self._hand[key] = handmod.hand_mesh(state.curl)
            h = self._hand[key]
            out.append(Surface(transform(state.hand, np.asarray(h.vertices)), np.asarray(h.faces), color=self.skin, name="hand"))
        return out

    # -- timelines
    def timeline(self, scan_frames: int, fps: float, elevation: float = 45.0) -> list[FrameState]:
        poses = {n: o.rest_pose.copy() for n, o in self.objects.items()}
        az0 = self._start_azimuth()
        dt = int(1e9 / fps)
        states = []
        for k in range(scan_frames):
            cam = orbit_pose(self.centre, self.distance, elevation, az0 + 360.0 * k / scan_frames)
            states.append(FrameState(k * dt, cam, {n: p.copy() for n, p in poses.items()}, None, 0.0, None))
        if self.role == "target":
            return states
        cam = orbit_pose(self.centre, self.distance, elevation, az0)
        for step in self.task.steps:
            for pose_set, hand, curl, contact in self._step_frames(step, poses, cam[:3, 3]):
                states.append(FrameState(len(states) * dt, cam, pose_set, hand, curl, contact))
        return states

    def _start_azimuth(self) -> float:
        """Watch the demo from the side the first contact faces, so the touch is in view."""
        if self.role == "target" or not self.task.steps:
            return 30.0
        step = self.task.steps[0]
        o = self.objects[step.object]
        _, n = o.group_point(self.task.keypoint(step.keypoint).groups[o.spec.category])
        n_w = o.rest_pose[:3, :3] @ n
        return float(np.degrees(np.arctan2(n_w[1], n_w[0]))) if np.linalg.norm(n_w[:2]) > 0.2 else 30.0

    def contact_point(self, object_name: str, keypoint: str) -> tuple[np.ndarray, np.ndarray]:
        o = self.objects[object_name]
        return o.group_point(self.task.keypoint(keypoint).groups[o.spec.category])

    def _step_frames(self, step, poses, eye, approach=6, hold=3, move=6, retreat=3):
        """Reach, touch and close, move while held, open and withdraw; `poses` is updated in place."""
        p_obj, n_obj = self.contact_point(step.object, step.keypoint)
        T0 = poses[step.object].copy()
        touch = handmod.hand_pose(transform(T0, p_obj[None])[0], T0[:3, :3] @ n_obj, eye)
        back = touch[:3, 2]
        out = []

        def offset(T, d):
            T = T.copy()
            T[:3, 3] = T[:3, 3] + d
            return T

        def snapshot():
            return {n: p.copy() for n, p in poses.items()}

        for k in range(approach):
            s = 1 - (k + 1) / approach
            out.append((snapshot(), offset(touch, back * 0.2 * s + [0, 0, 0.08 * s]), 0.3 * (1 - s), None))
        for k in range(hold):
            out.append((snapshot(), touch, 0.3 + 0.7 * (k + 1) / hold, (step.object, step.keypoint, p_obj)))
        if step.move is not None:
            dx, dy, dz, dyaw = step.move
            pivot = transform(T0, p_obj[None])[0]
            for k in range(move):
                s = (k + 1) / move
                lift = dz * np.sin(np.pi * s) if dz else 0.0  # carried up and put down again
                M = np.eye(4)
                M[:3, :3] = trimesh.transformations.rotation_matrix(np.radians(dyaw * s), [0, 0, 1])[:3, :3]
                M[:3, 3] = pivot - M[:3, :3] @ pivot + [dx * s, dy * s, lift]
                poses[step.object] = M @ T0
                out.append((snapshot(), M @ touch, 1.0, (step.object, step.keypoint, p_obj)))
            touch = out[-1][1]
        for k in range(retreat):
            s = (k + 1) / retreat
            out.append((snapshot(), offset(touch, back * 0.2 * s + [0, 0, 0.1 * s]), 1.0 - 0.7 * s, None))
        return out
