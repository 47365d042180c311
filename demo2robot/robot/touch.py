"""How far a rigid tool can travel along a line before it first touches an object (both as scanned
triangle meshes, open3d's BVH ray casting): where an open-loop poke must stop.

A poke that puts the tool's tip point on the keypoint ignores the rest of the tool: a held pen's end
is a disc about 16 mm across, and coming down on a keypoint on the side of a lying pen its rim met the
pen's top first, up to 60 N of a stiff arm pushing on a 20-30 g object, which then rolled 1.7-2.3 cm
away before the second poke (validation trials 6 and 7 of the pen task).

Rays start at vertices only: where two coarse edges cross with no vertex of either over the other the
contact is missed (on the pen task's scans, edges 2 mm in the median, at most 0.23 mm short)."""

from __future__ import annotations

import numpy as np

from demo2robot.geometry.mesh import Mesh


def _hits(mesh: Mesh, origins: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Distance along `direction` from each origin to the first face of `mesh` it meets (inf: none)."""
    import open3d as o3d
    if len(origins) == 0 or len(mesh.faces) == 0:
        return np.full(len(origins), np.inf)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(mesh.faces, np.uint32)))
    rays = np.hstack([origins, np.broadcast_to(direction, origins.shape)]).astype(np.float32)
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)


def travel_to_touch(tool: Mesh, target: Mesh, direction: np.ndarray, limit: float) -> float:
    """m the `tool` (world, at the start of the motion) moves along `direction` before its surface first
    meets the `target`'s, at most `limit`. Rays both ways (tool vertices forward onto the target, target
    vertices backward onto the tool), so neither mesh's coarse triangles let the other's corners pass."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    forward = _hits(target, tool.vertices, d)
    backward = _hits(tool, target.vertices, -d)
    return float(min(limit, forward.min(initial=np.inf), backward.min(initial=np.inf)))
