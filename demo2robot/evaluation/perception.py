"""Accuracy of demo and scan processing against a synthetic recording's ground truth:
fused-mesh Chamfer distance to the true object, and contact keypoint error."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import inverse, transform
from demo2robot.geometry.sampling import sample_surface
from demo2robot.io.recording import GroundTruth, Intrinsics, Recording


@dataclass(frozen=True)
class SurfaceError:
    accuracy: float  # mean distance fused -> true surface (m)
    completeness: float  # mean distance true surface seen by the camera -> fused (m)
    seen_fraction: float  # of the true surface, the part that any frame saw

    @property
    def chamfer(self) -> float:
        return (self.accuracy + self.completeness) / 2


def gt_to_output(rec: Recording, gt: GroundTruth, frame: str) -> np.ndarray:
    """T_output_world: the output frame is the world when poses came from /tf, else the first camera."""
    if frame == "camera_0":
        return inverse(gt.camera_pose_at(rec.frames[0].stamp_ns))
    return np.eye(4)


def visible_points(points: np.ndarray, mesh_world: Mesh, cameras: list[np.ndarray], intr: Intrinsics,
                   tolerance: float = 0.002) -> np.ndarray:
    """Which (world) surface points are the first hit from at least one camera, inside its image."""
    from demo2robot.geometry.surface import ray_distances, raycasting_scene
    scene = raycasting_scene(mesh_world.vertices, mesh_world.faces)
    seen = np.zeros(len(points), bool)
    for T in cameras:
        cam = transform(inverse(T), points)
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = intr.fx * cam[:, 0] / z + intr.cx, intr.fy * cam[:, 1] / z + intr.cy
        inside = (z > 0.05) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
        d = points - T[:3, 3]
        dist = np.linalg.norm(d, axis=1)
        t = ray_distances(scene, np.broadcast_to(T[:3, 3], d.shape), d / dist[:, None])
        seen |= inside & (np.abs(t - dist) < tolerance)
    return seen


def surface_error(fused: Mesh, truth_world: Mesh, T_out_world: np.ndarray, cameras_world: list[np.ndarray],
                  intr: Intrinsics, n: int = 20000, seed: int = 0) -> SurfaceError:
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(seed)
    truth_pts = sample_surface(truth_world, n, rng)[0]
    seen = visible_points(truth_pts, truth_world, cameras_world, intr)
    truth_out = transform(T_out_world, truth_pts)
    fused_pts = sample_surface(fused, n, rng)[0]
    acc = cKDTree(transform(T_out_world, sample_surface(truth_world, 4 * n, rng)[0])).query(fused_pts)[0]
    comp = cKDTree(fused_pts).query(truth_out[seen])[0] if seen.any() else np.array([np.inf])
    return SurfaceError(float(acc.mean()), float(comp.mean()), float(seen.mean()))


def object_world_mesh(gt: GroundTruth, name: str, stamp: int) -> Mesh:
    o = gt.objects[name]
    return Mesh(transform(gt.object_pose_at(name, stamp), o.vertices), o.faces)


def contact_errors(rec: Recording, gt: GroundTruth, frame: str, contacts: list[np.ndarray],
                   spans: list[tuple[int, int]] | None = None, slack: int = 2) -> list[float]:
    """Distance from each true contact (time order) to its found contact, in the output frame at the
    first frame's object poses (where `demo` traces contacts back to); inf where none was found.

    With the found contacts' frame `spans`, a true contact's touch lasts from its frame (less `slack`)
    to the next true contact's, and its found contact is one not yet paired whose span overlaps that
    time: one that starts in it before one that started earlier, then the nearest start. A missed
    touch then counts as missed instead of shifting every later pairing. Without spans, by order, as
    a recipe's steps take the contacts (a missed or extra contact shifts the later steps)."""
    if spans is not None and len(spans) != len(contacts):
        raise ValueError(f"{len(spans)} spans for {len(contacts)} contacts")
    T = gt_to_output(rec, gt, frame)
    stamps = np.array([f.stamp_ns for f in rec.frames])
    truth = sorted(gt.contacts, key=lambda c: c["stamp_ns"])
    starts = [int(np.argmin(np.abs(stamps - c["stamp_ns"]))) for c in truth] + [len(stamps) + slack]
    out, used = [], set()
    for k, c in enumerate(truth):
        if spans is None:
            j = k if k < len(contacts) else None
        else:
            lo, hi = starts[k] - slack, max(starts[k + 1] - slack, starts[k] + 1)
            inside = [(a < lo, abs(a - starts[k]), j) for j, (a, b) in enumerate(spans)
                      if j not in used and b >= lo and a < hi]
            j = min(inside)[2] if inside else None
            if j is not None:
                used.add(j)
        if j is None:
            out.append(float("inf"))
            continue
        p = transform(T @ gt.object_pose_at(c["object"], int(stamps[0])), np.array(c["position_object"])[None])[0]
        out.append(float(np.linalg.norm(p - contacts[j])))
    return out


def demo_contact_errors(rec: Recording, gt: GroundTruth, demo) -> list[float]:
    """contact_errors for a perception.demo.Demo, paired by time; a demo that failed (None) misses every
    touch."""
    if demo is None:
        return [float("inf")] * len(gt.contacts)
    return contact_errors(rec, gt, demo.frame, [c.position for c in demo.contacts], [c.frames for c in demo.contacts])
