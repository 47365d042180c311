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
from demo2robot.geometry.rigid import transform
from demo2robot.geometry.surface import ray_distances, raycasting_scene


class Touch:
    """A tool (in its own frame) and a target (world), each ray-cast scene built once for every pose of
    the tool that a poke tries."""

    def __init__(self, tool: Mesh, target: Mesh):
        self.tool, self.target = tool, target
        self._tool = raycasting_scene(tool.vertices, tool.faces) if len(tool.faces) else None
        self._target = raycasting_scene(target.vertices, target.faces) if len(target.faces) else None

    def travel(self, T_world_tool: np.ndarray, direction: np.ndarray, limit: float) -> float:
        """m the tool, posed at T_world_tool, moves along `direction` (world) before its surface first
        meets the target's, at most `limit`. Rays both ways (tool vertices forward onto the target,
        target vertices backward onto the tool, in the tool's frame), so neither mesh's coarse triangles
        let the other's corners pass."""
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        R, t = T_world_tool[:3, :3], T_world_tool[:3, 3]
        best = float(limit)
        if self._target is not None and len(self.tool.vertices):
            best = min(best, ray_distances(self._target, transform(T_world_tool, self.tool.vertices), d).min())
        if self._tool is not None and len(self.target.vertices):
            best = min(best, ray_distances(self._tool, (self.target.vertices - t) @ R, -(R.T @ d)).min())
        return float(best)


def travel_to_touch(tool: Mesh, target: Mesh, direction: np.ndarray, limit: float) -> float:
    """Touch.travel for a tool already placed in the world."""
    return Touch(tool, target).travel(np.eye(4), direction, limit)
