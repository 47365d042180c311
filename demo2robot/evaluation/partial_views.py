"""What a fixed camera would fuse of an object: the faces that 1-3 cameras on one side see.

Used to benchmark partial matching (benchmarks/bench_partial.py) on the synthetic suite's labelled
instances, and by its tests. Cameras sit at 25 deg elevation around the object's vertical axis,
`step` degrees apart in azimuth about `azimuth`.
"""

from __future__ import annotations

import numpy as np

from demo2robot.features.render import cameras_for, render_views
from demo2robot.geometry.mesh import Mesh, clean, keep_faces

ELEVATION = np.radians(25.0)


def side_directions(views: int, azimuth_deg: float = 0.0, step_deg: float = 60.0) -> np.ndarray:
    """Unit vectors from the object to `views` cameras on one side, `step_deg` apart in azimuth."""
    az = np.radians(azimuth_deg + step_deg * (np.arange(views) - (views - 1) / 2))
    return np.column_stack([np.cos(az) * np.cos(ELEVATION), np.sin(az) * np.cos(ELEVATION),
                            np.full(len(az), np.sin(ELEVATION))])


def seen_part(mesh: Mesh, directions: np.ndarray, resolution: int = 256) -> Mesh:
    """The faces some camera's pixel hits, cleaned (clean keeps the largest connected piece: a fused
    scan is one surface, and specks of a rim seen edge-on are not)."""
    views = render_views(mesh, cameras_for(mesh.vertices, directions, resolution))
    seen = np.zeros(len(mesh.faces), bool)
    for v in views:
        seen[np.unique(v.face_ids[v.mask])] = True
    return clean(keep_faces(mesh, seen))
