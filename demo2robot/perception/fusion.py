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
class RegionVerdict:
    """An object candidate and why it was kept or left out (the demo's summary lists them)."""

    size: float  # m, largest extent
    height: float  # m above the table (99th percentile)
    points: int
    kept: bool
    reason: str  # "" when kept

    def describe(self) -> str:
        what = f"{self.size * 100:.1f} cm wide, {self.height * 100:.1f} cm tall"
        return what if self.kept else f"{what}: {self.reason}"


@dataclass(frozen=True)
class ObjectRegion:
    lo: np.ndarray
    hi: np.ndarray
    points: np.ndarray  # the cluster's (down-sampled) points

    @property
    def centre(self) -> np.ndarray:
        return (self.lo + self.hi) / 2


def object_regions(depths: list[np.ndarray], masks: list[np.ndarray], poses: list[np.ndarray], intr: Intrinsics,
                   config: FusionConfig, up: np.ndarray | None = None, floor: float = 0.0, min_height: float = 0.0,
                   border: np.ndarray | None = None, verdicts: list[RegionVerdict] | None = None) -> list[ObjectRegion]:
    """Clusters of above-table points over all frames, largest first. `up`/`floor`: the table in the
    output frame (heights); `min_height`: a cluster lower than this everywhere is a fold of the cloth;
    `border`: per frame, the pixels at the image border (a fixed camera: an object cut by the image
    edge is incomplete). Every candidate's verdict is appended to `verdicts`."""
    import open3d as o3d
    verdicts = [] if verdicts is None else verdicts
    pts = [transform(T, backproject(d, intr, m & (d < config.max_depth))[0]) for d, m, T in zip(depths, masks, poses)]
    if not pts or sum(len(p) for p in pts) == 0:
        return []
    at_border = None
    if border is not None:
        at_border = np.concatenate([transform(T, backproject(d, intr, m & b & (d < config.max_depth))[0])
                                    for d, m, b, T in zip(depths, masks, border, poses)])
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(pts))).voxel_down_sample(0.004)
    # keep only points seen from several frames' worth of density: single-frame speckle is noise
    pcd, _ = pcd.remove_statistical_outlier(12, 2.0)
    labels = np.asarray(pcd.cluster_dbscan(config.cluster_eps, 6))
    P = np.asarray(pcd.points)
    out = []
    border_tree = None
    if at_border is not None and len(at_border):
        from scipy.spatial import cKDTree
        border_tree = cKDTree(at_border)
    for k in range(labels.max() + 1 if len(labels) else 0):
        q = P[labels == k]
        lo, hi = np.percentile(q, 0.5, axis=0), np.percentile(q, 99.5, axis=0)
        size = float((hi - lo).max())
        height = float(np.percentile(q @ up - floor, 99)) if up is not None else 0.0
        reason = ""
        if len(q) < config.min_cluster_points:
            reason = f"too small ({len(q)} points, under {config.min_cluster_points})"
        elif size > config.max_object_size:
            reason = f"too big (over {config.max_object_size * 100:.0f} cm)"
        elif up is not None and height < min_height:
            reason = f"too flat (under {min_height * 100:.1f} cm: a fold of the cloth?)"
        elif border_tree is not None and np.isfinite(border_tree.query(q, distance_upper_bound=0.006)[0]).mean() > 0.002:
            reason = "touches the image border (seen only in part)"
        verdicts.append(RegionVerdict(size, height, len(q), not reason, reason))
        if not reason:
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


def fuse_objects(rec, analysis, poses: list[np.ndarray], config, static: bool = False,
                 verdicts: list[RegionVerdict] | None = None) -> list[Mesh]:
    """Every object on the table in the given frames (a Recording's first len(analysis) frames), fused.
    `static`: a fixed camera, whose objects cut by the image edge are left out."""
    frames = rec.frames[:len(analysis)]
    colors, depths, masks = [f.color for f in frames], [f.depth for f in frames], [a.objects for a in analysis]
    # the first frame's table plane, in the output frame: heights, and objects are closed down to it
    plane, T0 = analysis[0].plane, poses[0]
    up = T0[:3, :3] @ plane.normal
    floor = float(up @ (T0[:3, :3] @ (-plane.d * plane.normal) + T0[:3, 3]))
    border = None
    if static:
        b = np.zeros(depths[0].shape, bool)
        b[:2, :], b[-2:, :], b[:, :2], b[:, -2:] = True, True, True, True
        border = [b] * len(depths)
    min_height = 2 * analysis[0].table.tolerance
    regions = object_regions(depths, masks, poses, rec.intrinsics, config.fusion, up, floor, min_height, border, verdicts)
    meshes = [fuse_region(colors, depths, masks, poses, rec.intrinsics, r, config.fusion) for r in regions]
    closed = [close_bottom(m, up, floor) for m in meshes if m.n_faces >= 200]
    # to 0.1 um: multithreaded odometry and fusion differ between runs in the last bits, and remeshing
    # downstream turns last-bit differences into different meshes; rounded, reruns give the same result
    return [replace(m, vertices=np.round(m.vertices, 7)) for m in closed]
