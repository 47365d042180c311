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
from demo2robot.physics.settle import rest_transform
from demo2robot.simulation import hand as handmod
from demo2robot.simulation.conditions import DEFAULT, PRINT_WHITE, Conditions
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


def build_object(spec: ObjectSpec, seed: int = 0, settle: bool = False) -> SceneObject:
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
    v = _footprint_centred(v)
    if settle:  # as it would lie when let go there (physics/settle.py)
        v = _footprint_centred(v @ rest_transform(v, fine.faces)[:3, :3].T)
    normals = np.asarray(trimesh.Trimesh(v, fine.faces, process=False).vertex_normals)
    T = np.eye(4)
    T[:3, :3] = trimesh.transformations.rotation_matrix(np.radians(spec.yaw_deg), [0, 0, 1])[:3, :3]
    T[:3, 3] = [spec.xy[0], spec.xy[1], 0.0]
    return SceneObject(spec, v, fine.faces, colors, normals, labels, cat.group_names, T)


def _footprint_centred(v: np.ndarray) -> np.ndarray:
    return v - [(v[:, 0].max() + v[:, 0].min()) / 2, (v[:, 1].max() + v[:, 1].min()) / 2, v[:, 2].min()]


def table_surface() -> Surface:
    hx, hy = TABLE_HALF
    v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], float)
    return Surface(v, np.array([[0, 1, 2], [0, 2, 3]]), pattern="table", name="table")


def cloth_height(x: np.ndarray, y: np.ndarray, amplitude: float, seed: int = 0, step: float = 0.006) -> np.ndarray:
    """A cloth's height over the table on the grid x, y (2-D, spacing `step`): a smooth random field
    (wrinkles 5-15 cm across) spanning [-amplitude, amplitude], plus a few sharp folds (ridges 2-3 cm wide
    with a crease along their crest, 15-50 cm long), clipped to +-amplitude."""
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng([seed, 1313])
    smooth = np.zeros_like(x)
    for sigma_m, weight in ((0.09, 1.0), (0.035, 0.45)):
        n = gaussian_filter(rng.normal(size=x.shape), sigma_m / step, mode="reflect")
        smooth += weight * n / max(n.std(), 1e-12)
    smooth -= np.median(smooth)
    # each sign scaled to reach its bound: the field spans exactly [-amplitude, amplitude]
    smooth = amplitude * np.where(smooth < 0, smooth / max(-smooth.min(), 1e-12), smooth / max(smooth.max(), 1e-12))
    folds = np.zeros_like(x)
    for _ in range(4):
        p = rng.uniform([x.min() * 0.7, y.min() * 0.7], [x.max() * 0.7, y.max() * 0.7])
        a = rng.uniform(0, np.pi)
        d = np.array([np.cos(a), np.sin(a)])
        along = (x - p[0]) * d[0] + (y - p[1]) * d[1]
        across = -(x - p[0]) * d[1] + (y - p[1]) * d[0]
        half_len, width, height = rng.uniform(0.08, 0.25), rng.uniform(0.01, 0.015), rng.uniform(0.6, 1.0) * amplitude
        taper = np.clip(1 - (along / half_len) ** 2, 0, 1)
        folds += height * taper * np.clip(1 - np.abs(across) / width, 0, 1) ** 1.5
    return np.clip(smooth + folds, -amplitude, amplitude)


def cloth_surface(conditions: Conditions, keep_flat_xy: np.ndarray, seed: int = 0) -> tuple[Surface, np.ndarray]:
    """The table as a cloth: a grid mesh over the table with `cloth_height`, pressed flat (z = 0) within
    1.5 cm of `keep_flat_xy` (where objects stand) and back to full height 7.5 cm further out; coloured
    by `conditions.table_color`. Returns the surface and its height grid (nx, ny)."""
    from scipy.spatial import cKDTree
    hx, hy = TABLE_HALF
    step = conditions.table_grid
    xs = np.linspace(-hx, hx, int(round(2 * hx / step)) + 1)
    ys = np.linspace(-hy, hy, int(round(2 * hy / step)) + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    H = cloth_height(X, Y, conditions.table_folds, seed, step) if conditions.table_folds > 0 else np.zeros_like(X)
    if conditions.table_folds > 0 and len(keep_flat_xy):
        d, _ = cKDTree(keep_flat_xy).query(np.column_stack([X.ravel(), Y.ravel()]))
        w = np.clip((d - 0.015) / 0.06, 0, 1)
        H = H * (w * w * (3 - 2 * w)).reshape(H.shape)
    nx, ny = X.shape
    v = np.column_stack([X.ravel(), Y.ravel(), H.ravel()])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, e = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, e])])
    albedo = conditions.table_albedo()
    if albedo is None:
        return Surface(v, faces, pattern="table", name="table"), H
    return Surface(v, faces, color=albedo, pattern="cloth", name="table"), H


def add_prints(o: SceneObject, kinds: tuple[str, ...], skin: np.ndarray, radius: float,
               rng: np.random.Generator) -> np.ndarray:
    """The object's colours with one print patch per kind, each a disc of `radius` m around a vertex that
    faces up at rest (in view), on that side of the object only: "skin", the hand's own albedo (an orange print on a box); "white", a
    white label with dark lines of text. Returns (colours, print index per vertex: -1 none)."""
    colors = o.colors.copy()
    which = np.full(len(colors), -1)
    n_world = o.normals @ o.rest_pose[:3, :3].T
    candidates = np.flatnonzero(n_world[:, 2] > 0.5)
    if not len(candidates):
        candidates = np.arange(len(colors))
    centres: list[np.ndarray] = []
    for k, kind in enumerate(kinds):
        pool = candidates
        for c in centres:  # apart from the patches already placed
            far = pool[np.linalg.norm(o.vertices[pool] - c, axis=1) > 1.6 * radius]
            pool = far if len(far) else pool
        pick = rng.choice(pool)
        centre = o.vertices[pick]
        centres.append(centre)
        d = np.linalg.norm(o.vertices - centre, axis=1)
        sel = (d < radius) & (o.normals @ o.normals[pick] > 0.3)  # on the side it is printed on, not around
        if kind == "skin":
            colors[sel] = skin
        elif kind == "white":
            colors[sel] = PRINT_WHITE
            line = (np.sin(o.vertices[:, 0] * 2 * np.pi / 0.008 + o.vertices[:, 1] * 0.3) > 0.6) & (d < 0.6 * radius)
            colors[sel & line] = (0.25, 0.25, 0.3)
        else:
            raise ValueError(f"unknown print {kind!r}: skin or white")
        which[sel] = k
    return colors.astype(np.float32), which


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

    def __init__(self, task: TaskSpec, role: str, seed: int = 0, conditions: Conditions = DEFAULT):
        if role not in ("demo", "target"):
            raise ValueError(role)
        self.task, self.role, self.seed = task, role, seed
        self.conditions = c = conditions
        specs = task.demo_objects if role == "demo" else task.target_objects
        # a target lies as physics would leave it (a physics run starts from the scanned pose); a demo's
        # objects keep their scripted poses: the hand holds and moves them, no physics runs on a demo
        self.objects = {s.name: build_object(s, seed, settle=role == "target") for s in specs}
        centre = np.mean([o.rest_pose[:3, 3] for o in self.objects.values()], axis=0)
        self.centre = centre + [0, 0, 0.04]
        radius = max(np.linalg.norm(transform(o.rest_pose, o.vertices)[:, :2] - centre[:2], axis=1).max()
                     for o in self.objects.values())
        self.distance = float(np.clip(2.6 * radius, 0.38, 0.7))
        self.clutter = [box_surface(*d, CLUTTER_COLOURS[i % 3]) for i, d in enumerate(task.distractors)]
        rng = np.random.default_rng(seed)
        self.skin = np.clip(handmod.SKIN + rng.uniform(-SKIN_VARIATION, SKIN_VARIATION, 3), 0, 1)
        if c.skin_albedo() is not None:
            self.skin = np.clip(c.skin_albedo(), 0, 1)
        self.prints: dict[str, np.ndarray] = {}  # object -> print index per vertex (-1: none)
        if c.prints:
            print_rng = np.random.default_rng([seed, 1717])
            for name, o in self.objects.items():
                o.colors, self.prints[name] = add_prints(o, c.prints, self.skin, c.print_radius * o.spec.extent,
                                                         print_rng)
        self._hand = {}
        self._table: Surface | None = None
        self.table_height: np.ndarray | None = None  # the cloth's height grid, once built
        self._seen_poses = {n: [o.rest_pose] for n, o in self.objects.items()}

    def table(self) -> Surface:
        """The table (built once: a cloth is pressed flat under every pose its objects take in the timeline)."""
        if self.conditions.flat_table:
            return table_surface()
        if self._table is None:
            pts = []
            for name, poses in self._seen_poses.items():
                o = self.objects[name]
                sub = o.vertices[::max(1, len(o.vertices) // 400)]
                for T in poses[::max(1, len(poses) // 12)] + poses[-1:]:
                    pts.append(transform(T, sub)[:, :2])
            for s in self.clutter:
                lo, hi = s.vertices[:, :2].min(0), s.vertices[:, :2].max(0)
                gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1e-9, 0.005), np.arange(lo[1], hi[1] + 1e-9, 0.005))
                pts.append(np.column_stack([gx.ravel(), gy.ravel()]))
            self._table, self.table_height = cloth_surface(self.conditions, np.concatenate(pts) if pts else
                                                           np.zeros((0, 2)), self.seed)
        return self._table

    def arm_surfaces(self, T_world_hand: np.ndarray) -> list[Surface]:
        c = self.conditions
        if not c.forearm:
            return []
        skin, sleeve = handmod.arm_meshes(T_world_hand, c.forearm_length, c.sleeve_from if c.sleeve else None,
                                          c.forearm_elevation)
        out = [Surface(np.asarray(skin.vertices), np.asarray(skin.faces), color=self.skin, name="forearm")]
        if sleeve is not None:
            out.append(Surface(np.asarray(sleeve.vertices), np.asarray(sleeve.faces), color=np.asarray(c.sleeve, float),
                               name="sleeve"))
        return out

    # -- geometry at a frame
    def surfaces(self, state: FrameState) -> list[Surface]:
        out = [self.table(), *self.clutter]
        for name, o in self.objects.items():
            out.append(Surface(transform(state.object_poses[name], o.vertices), o.faces, vertex_colors=o.colors, name=name))
        if state.hand is not None:
            key = round(state.curl, 3)
            if key not in self._hand:
                self._hand[key] = handmod.hand_mesh(state.curl)
            h = self._hand[key]
            out.append(Surface(transform(state.hand, np.asarray(h.vertices)), np.asarray(h.faces), color=self.skin, name="hand"))
            out += self.arm_surfaces(state.hand)
        return out

    # -- timelines
    def timeline(self, scan_frames: int, fps: float, elevation: float = 45.0, intrinsics=None) -> list[FrameState]:
        """The scan orbit (`scan_frames`), then in a demo the hand's steps. With a fixed camera: `scan_frames`
        hand-free frames and the steps, all from one viewpoint. `intrinsics` (edge entry: where the image
        ends) defaults to the simulated camera's 320x240."""
        c = self.conditions
        self._seen_poses = {n: [o.rest_pose] for n, o in self.objects.items()}
        poses = {n: o.rest_pose.copy() for n, o in self.objects.items()}
        az0 = self._start_azimuth()
        dt = int(1e9 / fps)
        states = []
        if c.fixed_camera:
            fixed = orbit_pose(self.centre, c.camera_distance, c.camera_elevation,
                               az0 if c.camera_azimuth is None else c.camera_azimuth)
        for k in range(scan_frames):
            cam = fixed.copy() if c.fixed_camera else \
                orbit_pose(self.centre, self.distance, elevation, az0 + 360.0 * k / scan_frames)
            states.append(FrameState(k * dt, cam, {n: p.copy() for n, p in poses.items()}, None, 0.0, None))
        if self.role == "target":
            return states
        cam = fixed if c.fixed_camera else orbit_pose(self.centre, self.distance, elevation, az0)
        if intrinsics is None:
            from demo2robot.io.recording import Intrinsics
            intrinsics = Intrinsics.pinhole(320, 240, 307.0)
        for step in self.task.steps:
            for pose_set, hand, curl, contact in self._step_frames(step, poses, cam, intrinsics):
                states.append(FrameState(len(states) * dt, cam.copy() if c.fixed_camera else cam, pose_set, hand,
                                         curl, contact))
        for st in states:
            for n, T in st.object_poses.items():
                self._seen_poses[n].append(T)
        self._table = None
        return states

    def _out_of_view(self, touch: np.ndarray, cam: np.ndarray, intr) -> np.ndarray:
        """The shift (world) along the arm that takes the open hand at `touch` just out of the image."""
        from demo2robot.geometry.rigid import inverse
        key = round(0.0, 3)
        if key not in self._hand:
            self._hand[key] = handmod.hand_mesh(0.0)
        v = np.asarray(self._hand[key].vertices)
        a = handmod.arm_axis(touch, self.conditions.forearm_elevation)
        T_cam_world = inverse(cam)
        for s in np.arange(0.02, 2.0, 0.01):
            T = touch.copy()
            T[:3, 3] = T[:3, 3] + s * a
            p = transform(T_cam_world @ T, v)
            z = p[:, 2]
            front = z > 0.02
            u = intr.fx * p[front, 0] / z[front] + intr.cx
            w = intr.fy * p[front, 1] / z[front] + intr.cy
            inside = (u >= -2) & (u <= intr.width + 1) & (w >= -2) & (w <= intr.height + 1)
            if not inside.any():
                return s * a
        return 2.0 * a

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

    def _step_frames(self, step, poses, cam, intr, approach=6, hold=3, move=6, retreat=3):
        """Reach, touch and close, move while held, open and withdraw; `poses` is updated in place. With edge
        entry the hand reaches in from just outside the image and withdraws back out of it."""
        c = self.conditions
        eye = cam[:3, 3]
        p_obj, n_obj = self.contact_point(step.object, step.keypoint)
        T0 = poses[step.object].copy()
        touch = handmod.hand_pose(transform(T0, p_obj[None])[0], T0[:3, :3] @ n_obj, eye, reach=c.reach)
        back = touch[:3, 2]
        out = []

        def offset(T, d):
            T = T.copy()
            T[:3, 3] = T[:3, 3] + d
            return T

        def snapshot():
            return {n: p.copy() for n, p in poses.items()}

        if c.edge_entry:
            away = self._out_of_view(touch, cam, intr)
            for k in range(c.entry_frames):  # the first frame just outside the image
                s = 1 - k / c.entry_frames
                out.append((snapshot(), offset(touch, away * s), 0.3 * (1 - s), None))
        else:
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
        if c.edge_entry:
            away = self._out_of_view(touch, cam, intr)
            for k in range(c.entry_frames):  # the last frame just outside the image again
                s = (k + 1) / c.entry_frames
                out.append((snapshot(), offset(touch, away * s), 1.0 - 0.7 * min(1.0, 3 * s), None))
            return out
        for k in range(retreat):
            s = (k + 1) / retreat
            out.append((snapshot(), offset(touch, back * 0.2 * s + [0, 0, 0.1 * s]), 1.0 - 0.7 * s, None))
        return out
