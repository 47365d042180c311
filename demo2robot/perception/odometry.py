"""Camera motion through a recording: kiss-icp on the depth points, or open3d's RGB-D odometry
(photometric + geometric, frame to frame). Both return T_first_camera per frame (first = identity).

kiss-icp is tuned for driving-scale lidar; at tabletop range its voxel size and thresholds must be set
explicitly (5 mm voxels, a 3 cm initial threshold) or it does not register at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.geometry.rigid import rotation_angle_deg
from demo2robot.io.recording import Intrinsics
from demo2robot.perception.pointcloud import backproject


@dataclass(frozen=True)
class OdometryConfig:
    method: str = "rgbd"  # rgbd | kiss-icp
    voxel_size: float = 0.005  # kiss-icp voxel at tabletop range
    max_depth: float = 1.2


def kiss_icp_trajectory(depths: list[np.ndarray], masks: list[np.ndarray], intr: Intrinsics,
                        config: OdometryConfig) -> list[np.ndarray]:
    from kiss_icp.config import KISSConfig
    from kiss_icp.config.config import AdaptiveThresholdConfig, DataConfig, MappingConfig
    from kiss_icp.kiss_icp import KissICP
    kiss = KissICP(KISSConfig(data=DataConfig(max_range=config.max_depth, min_range=0.05, deskew=False),
                              mapping=MappingConfig(voxel_size=config.voxel_size, max_points_per_voxel=20),
                              adaptive_threshold=AdaptiveThresholdConfig(initial_threshold=0.03, min_motion_th=0.002)))
    poses = []
    for depth, mask in zip(depths, masks):
        pts, _ = backproject(depth, intr, mask & (depth < config.max_depth))
        kiss.register_frame(pts, np.zeros(len(pts)))
        poses.append(kiss.last_pose.copy())
    return poses


def rgbd_trajectory(colors: list[np.ndarray], depths: list[np.ndarray], masks: list[np.ndarray], intr: Intrinsics,
                    config: OdometryConfig) -> list[np.ndarray]:
    """Hybrid (colour + depth) RGB-D odometry frame to frame, initialised with the previous motion, then
    loop closures to earlier keyframes that look the same way and a pose-graph optimisation (open3d's
    reconstruction-system recipe). An orbit scan ends where it began and a demo's camera then rests:
    without loop edges the frame-to-frame drift would all land in the contacts."""
    import open3d as o3d
    reg = o3d.pipelines.registration
    pinhole = o3d.camera.PinholeCameraIntrinsic(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    option = o3d.pipelines.odometry.OdometryOption(
        iteration_number_per_pyramid_level=o3d.utility.IntVector([20, 10, 5]), depth_diff_max=0.03,
        depth_min=0.05, depth_max=config.max_depth)
    jac = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()

    def image(color, depth, mask):
        d = np.where(mask, depth, 0).astype(np.float32)
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(color)), o3d.geometry.Image(d), depth_scale=1.0,
            depth_trunc=config.max_depth, convert_rgb_to_intensity=True)

    def register(i, j, init):
        """T_j_i (frame i's points into frame j) and its information matrix, or None."""
        ok, T, info = o3d.pipelines.odometry.compute_rgbd_odometry(frames[i], frames[j], pinhole, init, jac, option)
        return (T, info) if ok else None

    grey = [np.asarray(c, np.float32).mean(axis=2) for c in colors]

    def agreement(T, i, j):
        return photo_geometric_agreement(T, depths[i], masks[i], grey[i], depths[j], grey[j], intr)

    frames = [image(c, d, m) for c, d, m in zip(colors, depths, masks)]
    poses, delta = [np.eye(4)], np.eye(4)
    graph = reg.PoseGraph()
    graph.nodes.append(reg.PoseGraphNode(np.eye(4)))
    for k in range(1, len(frames)):
        # dense alignment only converges near the answer: start from feature matches, constant velocity
        # and standing still, keep the result with the most depth correspondences
        inits = [delta, np.eye(4)]
        feat = feature_motion(colors[k], depths[k], masks[k], colors[k - 1], depths[k - 1], masks[k - 1], intr)
        if feat is not None:
            inits.insert(0, feat)
        results = [r for r in (register(k, k - 1, init) for init in inits) if r is not None]
        found = max(results, key=lambda r: agreement(r[0], k, k - 1)) if results else None
        T, info = found if found else (delta, np.eye(6))
        delta = T
        poses.append(poses[-1] @ T)
        graph.nodes.append(reg.PoseGraphNode(poses[-1]))
        graph.edges.append(reg.PoseGraphEdge(k, k - 1, T, info, uncertain=False))
        for j in _loop_candidates(poses, k, config):
            found = register(k, j, np.linalg.inv(poses[j]) @ poses[k])
            if found is not None and _agrees(found[0], np.linalg.inv(poses[j]) @ poses[k]):
                graph.edges.append(reg.PoseGraphEdge(k, j, found[0], found[1], uncertain=True))
    if len(frames) > 2:
        criteria = reg.GlobalOptimizationConvergenceCriteria()
        opts = reg.GlobalOptimizationOption(max_correspondence_distance=0.02, edge_prune_threshold=0.25,
                                            reference_node=0)
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(), criteria, opts)
        poses = [np.asarray(n.pose).copy() for n in graph.nodes]
    return poses


def _loop_candidates(poses: list[np.ndarray], k: int, config: OdometryConfig, max_edges: int = 2) -> list[int]:
    """Earlier keyframes (every third frame, not the neighbour) whose view is within 25 degrees and 8 cm."""
    out = []
    for j in range(0, k - 2, 3):
        rel = np.linalg.inv(poses[j]) @ poses[k]
        angle = rotation_angle_deg(rel[:3, :3])
        if angle < 25 and np.linalg.norm(rel[:3, 3]) < 0.08:
            out.append(j)
        if len(out) >= max_edges:
            break
    return out


def _agrees(T: np.ndarray, predicted: np.ndarray) -> bool:
    """A loop edge is kept only near the odometry's prediction: a wrong photometric minimum is far away."""
    rel = np.linalg.inv(predicted) @ T
    angle = rotation_angle_deg(rel[:3, :3])
    return angle < 10 and np.linalg.norm(rel[:3, 3]) < 0.05


def feature_motion(color_i, depth_i, mask_i, color_j, depth_j, mask_j, intr: Intrinsics,
                   threshold: float = 0.01, iterations: int = 300, seed: int = 0) -> np.ndarray | None:
    """T_j_i from ORB matches lifted to 3D by depth, RANSAC over rigid fits (Kabsch); None if too few."""
    import cv2
    orb = cv2.ORB_create(1500)
    gi, gj = (cv2.cvtColor(c, cv2.COLOR_RGB2GRAY) for c in (color_i, color_j))
    ki, di = orb.detectAndCompute(gi, (mask_i & (depth_i > 0)).astype(np.uint8))
    kj, dj = orb.detectAndCompute(gj, (mask_j & (depth_j > 0)).astype(np.uint8))
    if di is None or dj is None or len(ki) < 20 or len(kj) < 20:
        return None
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(di, dj)
    if len(matches) < 20:
        return None

    def lift(kps, idx, depth):
        uv = np.array([kps[m].pt for m in idx])
        u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        z = depth[v, u].astype(np.float64)
        return np.column_stack([(uv[:, 0] - intr.cx) * z / intr.fx, (uv[:, 1] - intr.cy) * z / intr.fy, z]), z > 0

    P, ok_i = lift(ki, [m.queryIdx for m in matches], depth_i)
    Q, ok_j = lift(kj, [m.trainIdx for m in matches], depth_j)
    P, Q = P[ok_i & ok_j], Q[ok_i & ok_j]
    if len(P) < 12:
        return None
    rng = np.random.default_rng(seed)
    best = np.zeros(len(P), bool)
    for _ in range(iterations):
        pick = rng.choice(len(P), 3, replace=False)
        T = kabsch(P[pick], Q[pick])
        inl = np.linalg.norm(P @ T[:3, :3].T + T[:3, 3] - Q, axis=1) < threshold
        if inl.sum() > best.sum():
            best = inl
    if best.sum() < 12:
        return None
    return kabsch(P[best], Q[best])


def kabsch(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Least-squares rigid T with T P ~ Q."""
    cp, cq = P.mean(axis=0), Q.mean(axis=0)
    U, _, Vt = np.linalg.svd((P - cp).T @ (Q - cq))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cq - R @ cp
    return T


def photo_geometric_agreement(T_j_i: np.ndarray, depth_i, mask_i, grey_i, depth_j, grey_j, intr: Intrinsics,
                              stride: int = 4, depth_tol: float = 0.01, grey_tol: float = 20.0) -> float:
    """Fraction of frame i's (sub-sampled) pixels that land in frame j at the same depth and brightness.
    Depth alone cannot tell shifts along a table top apart; brightness can."""
    sub = np.zeros_like(mask_i)
    sub[::stride, ::stride] = True
    P, idx = backproject(depth_i, intr, mask_i & sub)
    if not len(P):
        return 0.0
    Q = P @ T_j_i[:3, :3].T + T_j_i[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.round(intr.fx * Q[:, 0] / Q[:, 2] + intr.cx).astype(np.int64)
        v = np.round(intr.fy * Q[:, 1] / Q[:, 2] + intr.cy).astype(np.int64)
    inside = (Q[:, 2] > 0) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
    u, v, Q, idx = u[inside], v[inside], Q[inside], idx[inside]
    zj = depth_j[v, u]
    ok = (zj > 0) & (np.abs(zj - Q[:, 2]) < depth_tol) & (np.abs(grey_j[v, u] - grey_i.reshape(-1)[idx]) < grey_tol)
    return float(ok.sum()) / len(P)
