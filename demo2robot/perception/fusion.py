"""TSDF fusion (open3d) of the object pixels of posed RGB-D frames into coloured meshes, one per object.

Objects are found first, as clusters of the frames' above-table points in the common frame; each one is
then fused in its own uniform TSDF volume around its bounding box (open3d's UniformTSDFVolume; the
hashed ScalableTSDFVolume extracts nothing in the open3d 0.20 CPU build used here).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from demo2robot.geometry.holes import close_bottom
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import transform
from demo2robot.io.recording import Intrinsics
from demo2robot.perception.pointcloud import backproject


@dataclass(frozen=True)
class FusionConfig:
    voxel: float = 0.002  # m: about a pixel's footprint at 0.45 m with fx ~300
    truncation: float = 0.008
    max_depth: float = 1.2
    margin: float = 0.015  # around an object's point cluster
    max_resolution: int = 256  # voxels along the volume's side (memory and time); the voxel grows beyond
    cluster_eps: float = 0.012  # m between points of one object
    min_cluster_points: int = 150  # after 4 mm voxel down-sampling
    max_object_size: float = 0.5  # clusters larger than this are not tabletop objects


@dataclass(frozen=True)
class ObjectRegion:
    lo: np.ndarray
    hi: np.ndarray
    points: np.ndarray  # the cluster's (down-sampled) points

    @property
    def centre(self) -> np.ndarray:
        return (self.lo + self.hi) / 2


def object_regions(depths: list[np.ndarray], masks: list[np.ndarray], poses: list[np.ndarray], intr: Intrinsics,
                   config: FusionConfig) -> list[ObjectRegion]:
    """Clusters of above-table points over all frames, largest first."""
    import open3d as o3d
    pts = [transform(T, backproject(d, intr, m & (d < config.max_depth))[0]) for d, m, T in zip(depths, masks, poses)]
    if not pts or sum(len(p) for p in pts) == 0:
        return []
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(pts))).voxel_down_sample(0.004)
    # keep only points seen from several frames' worth of density: single-frame speckle is noise
    pcd, _ = pcd.remove_statistical_outlier(12, 2.0)
    labels = np.asarray(pcd.cluster_dbscan(config.cluster_eps, 6))
    P = np.asarray(pcd.points)
    out = []
    for k in range(labels.max() + 1 if len(labels) else 0):
        q = P[labels == k]
        if len(q) < config.min_cluster_points:
            continue
        lo, hi = np.percentile(q, 0.5, axis=0), np.percentile(q, 99.5, axis=0)
        if (hi - lo).max() > config.max_object_size:
            continue
        out.append(ObjectRegion(lo, hi, q))
    return sorted(out, key=lambda r: -len(r.points))


def fuse_region(colors: list[np.ndarray], depths: list[np.ndarray], masks: list[np.ndarray], poses: list[np.ndarray],
                intr: Intrinsics, region: ObjectRegion, config: FusionConfig) -> Mesh:
    """Integrate the masked depth of every frame (poses are T_world_camera) into a volume around `region`
    and return the largest connected piece of the surface, with its fused vertex colours."""
    import open3d as o3d
    length = float((region.hi - region.lo).max() + 2 * config.margin)
    resolution = int(min(config.max_resolution, np.ceil(length / config.voxel)))
    voxel = length / resolution
    origin = region.centre - length / 2
    volume = o3d.pipelines.integration.UniformTSDFVolume(
        length=length, resolution=resolution, sdf_trunc=max(config.truncation, 3 * voxel),
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8, origin=origin.reshape(3, 1))
    pinhole = o3d.camera.PinholeCameraIntrinsic(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    for color, depth, mask, T in zip(colors, depths, masks, poses):
        d = np.where(mask, depth, 0).astype(np.float32)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(color)), o3d.geometry.Image(d), depth_scale=1.0,
            depth_trunc=config.max_depth, convert_rgb_to_intensity=False)
        volume.integrate(rgbd, pinhole, np.linalg.inv(T))  # open3d wants the extrinsic (world -> camera)
    mesh = volume.extract_triangle_mesh()
    if len(mesh.triangles) == 0:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    labels, counts, _ = mesh.cluster_connected_triangles()
    labels = np.asarray(labels)
    faces = np.asarray(mesh.triangles)[labels == int(np.argmax(np.asarray(counts)))].astype(np.int64)
    used, inverse = np.unique(faces, return_inverse=True)
    colors_v = np.asarray(mesh.vertex_colors)
    return Mesh(np.asarray(mesh.vertices)[used], inverse.reshape(-1, 3),
                colors_v[used].astype(np.float32) if len(colors_v) else None)


def fuse_objects(rec, analysis, poses: list[np.ndarray], config) -> list[Mesh]:
    """Every object on the table in the given frames (a Recording's first len(analysis) frames), fused."""
    frames = rec.frames[:len(analysis)]
    colors, depths, masks = [f.color for f in frames], [f.depth for f in frames], [a.objects for a in analysis]
    regions = object_regions(depths, masks, poses, rec.intrinsics, config.fusion)
    meshes = [fuse_region(colors, depths, masks, poses, rec.intrinsics, r, config.fusion) for r in regions]
    # the first frame's table plane, in the output frame: objects are closed down to it
    plane, T0 = analysis[0].plane, poses[0]
    up = T0[:3, :3] @ plane.normal
    floor = float(up @ (T0[:3, :3] @ (-plane.d * plane.normal) + T0[:3, 3]))
    closed = [close_bottom(m, up, floor) for m in meshes if m.n_faces >= 200]
    # to 0.1 um: multithreaded odometry and fusion differ between runs in the last bits, and remeshing
    # downstream turns last-bit differences into different meshes; rounded, reruns give the same result
    return [replace(m, vertices=np.round(m.vertices, 7)) for m in closed]
