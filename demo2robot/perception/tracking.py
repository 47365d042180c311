"""Object pose tracking by point-to-plane ICP of each frame's object points against the fused template,
so that a contact seen after the object was moved is traced back to the first frame's object."""

from __future__ import annotations

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import transform


class ObjectTracker:
    """Keeps T_world_now_from_template for one template (identity while the object has not moved)."""

    def __init__(self, template: Mesh, max_points: int = 4000, gate: float = 0.02, seed: int = 0):
        import open3d as o3d
        rng = np.random.default_rng(seed)
        keep = rng.choice(template.n_vertices, min(max_points, template.n_vertices), replace=False)
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(template.vertices),
                                      o3d.utility.Vector3iVector(template.faces))
        m.compute_vertex_normals()
        self.points = template.vertices[keep]
        self.normals = np.asarray(m.vertex_normals)[keep]
        self.pose = np.eye(4)
        self.gate = gate
        self.fitness = 1.0

    def update(self, world_points: np.ndarray, min_points: int = 80) -> np.ndarray:
        """Register this frame's candidate points (world frame, hand removed) and return the new pose."""
        import open3d as o3d
        from scipy.spatial import cKDTree
        model = transform(self.pose, self.points)
        d, _ = cKDTree(model).query(world_points, distance_upper_bound=self.gate)
        src = world_points[np.isfinite(d)]
        if len(src) < min_points:
            return self.pose
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model))
        target.normals = o3d.utility.Vector3dVector(self.normals @ self.pose[:3, :3].T)
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src))
        result = o3d.pipelines.registration.registration_icp(
            source, target, 0.01, np.eye(4), o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30))
        self.fitness = float(result.fitness)
        if result.fitness > 0.3:
            # result maps the frame's points onto the model at the old pose: the object moved by its inverse
            self.pose = np.linalg.inv(result.transformation) @ self.pose
        return self.pose
