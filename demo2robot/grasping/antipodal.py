"""Antipodal grasp sampling at a keypoint (the role AnyGrasp plays in the paper, done analytically).

1. Sample contact points on the surface within `radius` of the keypoint (area-weighted).
2. For each, closing directions inside its friction cone about the inward normal; a ray from
   the contact along that direction finds where it leaves the object: the opposite contact.
   Pairs wider than the gripper's opening are dropped.
3. Keep pairs whose connecting line lies in both linearised (8-face) friction cones, and whose
   contact wrenches (soft-finger, with torsional friction) have the origin strictly inside their
   convex hull: force closure, with the Ferrari-Canny epsilon as the quality.
4. For each pair, approach directions around the closing axis (the recipe's preferred one first);
   reject poses whose fingers (opened by a clearance) or palm hit the object or go below the table;
   each kept pose's pre-shape is the widest opening whose closing stroke sweeps nothing (fully open,
   if nothing is near).
5. Score = keypoint distance + antipodal quality + approach preference; return the best first.

`contact_depth` (a fingertip pinch): the contacts sit that far behind the fingertips instead of the
gripper's `tip_overshoot`; the pose stays the TCP's, so the contacts lie ahead of it along the approach.
With a table given, a pinch is posed only where the usual depth's fingertips would be under it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from demo2robot.geometry.holes import close_bottom
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.surface import raycasting_scene
from demo2robot.grasping.friction import contact_wrenches, force_closure_quality, inside_cone
from demo2robot.grasping.gripper import GripperModel, finger_sweeps, gripper_boxes


class GraspConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mu: float = Field(0.5, gt=0, description="Coulomb friction coefficient")
    cone_faces: int = Field(8, ge=3)
    radius: float = Field(0.02, gt=0, description="m around the keypoint where first contacts are sampled")
    contacts: int = Field(64, ge=1, description="first contacts sampled")
    directions: int = Field(4, ge=1, description="closing directions tried per contact (the normal first)")
    approaches: int = Field(12, ge=1, description="approach directions tried around each closing axis")
    torsion: float = Field(0.005, ge=0, description="m: soft-finger torsional friction radius")
    approach: list[float] | None = Field(None, min_length=3, max_length=3, description="preferred approach (world), e.g. [0, 0, -1] from above")
    table_height: float | None = Field(None, description="z of the table plane (world); nothing may go below it")
    weight_distance: float = 1.0
    weight_quality: float = 1.0
    weight_approach: float = 1.0
    max_grasps: int = Field(10, ge=1)
    # a thing lying low on the table (a banana's stem, 0-13 mm high) has no room for the contact line
    # 5 mm inside the pads: a pinch holds it nearer the pads' ends, the TCP staying where it is
    contact_depth: float | None = Field(None, ge=0, description="m from the fingertips back to the contacts "
                                        "(None: the gripper's tip_overshoot; less: a fingertip pinch)")
    seed: int = 0


@dataclass(frozen=True)
class Grasp:
    # (4, 4) world <- TCP at the grasp (x closing axis, z approach); the contacts' midpoint is its origin,
    # or lies `ahead` of it along z for a fingertip pinch
    pose: np.ndarray
    width: float  # m between the contacts
    contacts: np.ndarray  # (2, 3)
    normals: np.ndarray  # (2, 3) outward surface normals at the contacts
    quality: float  # Ferrari-Canny epsilon (force closure: > 0)
    distance: float  # m from the keypoint to the nearer contact
    score: float  # lower is better
    ahead: float = 0.0  # m from the TCP to the contacts' midpoint along the approach (a pinch)
    # m between the pads on the way in (None: fully open): the widest of fully open, PRESHAPE_STEPS
    # past the width and the clearance whose closing fingers sweep nothing of the object or the table
    # (a fully open far finger had landed on a kettle's body beside its handle)
    opening: float | None = None

    @property
    def approach(self) -> np.ndarray:
        return self.pose[:3, 2]


class _Surface:
    """Ray casting and area-weighted sampling on one mesh (open3d's BVH)."""

    def __init__(self, mesh: Mesh):
        import open3d as o3d

        self.o3d = o3d
        self.mesh = mesh
        v, f = mesh.vertices, mesh.faces
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        self.areas = 0.5 * np.linalg.norm(n, axis=1)
        self.normals = n / np.maximum(2 * self.areas[:, None], 1e-30)
        self.centroids = v[f].mean(axis=1)
        self.scene = raycasting_scene(v, f)

    def sample_near(self, point: np.ndarray, radius: float, count: int, rng: np.random.Generator):
        near = np.flatnonzero(np.linalg.norm(self.centroids - point, axis=1) <= radius)
        if near.size == 0:
            near = np.array([int(np.argmin(np.linalg.norm(self.centroids - point, axis=1)))])
        faces = rng.choice(near, size=count, p=self.areas[near] / self.areas[near].sum())
        r1, r2 = rng.uniform(size=(2, count))
        s = np.sqrt(r1)
        bary = np.column_stack([1 - s, s * (1 - r2), s * r2])
        pts = np.einsum("qc,qcd->qd", bary, self.mesh.vertices[self.mesh.faces[faces]])
        return pts, self.normals[faces]

    def exits(self, origins: np.ndarray, directions: np.ndarray):
        """First hit along each ray: (distance, face id; inf / -1 on a miss)."""
        rays = np.hstack([origins, directions]).astype(np.float32)
        hit = self.scene.cast_rays(self.o3d.core.Tensor(rays))
        return hit["t_hit"].numpy().astype(np.float64), hit["primitive_ids"].numpy().astype(np.int64)


def _perturbed(inward: np.ndarray, mu: float, count: int, rng: np.random.Generator) -> np.ndarray:
    """The inward normal, then random directions well inside its friction cone."""
    from demo2robot.grasping.friction import tangent_basis

    out = [inward]
    t1, t2 = tangent_basis(inward)
    for _ in range(count - 1):
        a, r = rng.uniform(0, 2 * np.pi), mu * 0.6 * np.sqrt(rng.uniform())
        d = inward + r * (np.cos(a) * t1 + np.sin(a) * t2)
        out.append(d / np.linalg.norm(d))
    return np.array(out)


def _frame(axis: np.ndarray, approach_hint: np.ndarray) -> np.ndarray | None:
    """Rotation with x = axis and z = the hint made perpendicular to it (None if parallel)."""
    z = approach_hint - (approach_hint @ axis) * axis
    if np.linalg.norm(z) < 1e-6:
        return None
    z /= np.linalg.norm(z)
    return np.column_stack([axis, np.cross(z, axis), z])


def _approach_candidates(axis: np.ndarray, preferred: np.ndarray | None, count: int) -> list[np.ndarray]:
    """Rotations about the closing axis, starting from the preferred approach (or any)."""
    base = _frame(axis, preferred) if preferred is not None else None
    if base is None:
        helper = np.array([0.0, 0.0, -1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        base = _frame(axis, helper)
    out = []
    for k in range(count):
        a = 2 * np.pi * k / count
        # rotate z (and y) about x by a: alternate sides so near-preferred poses come first
        a = (a + np.pi) % (2 * np.pi) - np.pi
        c, s = np.cos(a), np.sin(a)
        rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        out.append(base @ rot)
    out.sort(key=lambda R: -(R[:, 2] @ base[:, 2]))
    return out


# m a side beyond the grasp's width tried for the pre-shape, widest first (after fully open)
PRESHAPE_STEPS = (0.02, 0.01)


def _hits(R: np.ndarray, centre: np.ndarray, boxes, local: np.ndarray, table_height: float | None) -> bool:
    """`local`: the object's points in the grasp frame, (cloud - centre) @ R, computed once per pose."""
    for box in boxes:
        if box.contains(local).any():
            return True
        if table_height is not None and np.min((box.corners() @ R.T + centre)[:, 2]) < table_height:
            return True
    return False


def _collides(R: np.ndarray, centre: np.ndarray, width: float, gripper: GripperModel, local: np.ndarray,
              table_height: float | None) -> bool:
    return _hits(R, centre, gripper_boxes(gripper, min(gripper.max_opening, width + 2 * gripper.clearance)), local,
                 table_height)


def _preshape(R: np.ndarray, centre: np.ndarray, width: float, gripper: GripperModel, local: np.ndarray,
              table_height: float | None) -> float | None:
    """The widest opening whose fingers sweep nothing on their way closed to the sampler's clearance
    (and whose palm stays clear): None for fully open, else width + 2 x a step, else the clearance
    itself (the caller checked it free)."""
    least = width + 2 * gripper.clearance
    if least >= gripper.max_opening:
        return None  # the clearance is the full opening
    steps = [o for o in (width + 2 * s for s in PRESHAPE_STEPS) if o < gripper.max_opening]
    for opening in (gripper.max_opening, *steps):
        if opening > least and not _hits(R, centre, finger_sweeps(gripper, opening, least), local, table_height):
            return None if opening == gripper.max_opening else float(opening)
    return float(least)


@dataclass(frozen=True)
class AntipodalPairs:
    """The force-closure contact pairs near a keypoint (steps 1-3), before any gripper pose: the
    expensive part, shared by every contact depth tried at one radius."""
    keypoint: np.ndarray
    cloud: np.ndarray  # object points the gripper may not enter
    pairs: list[tuple]  # (p1, p2, n1, n2, quality), in sampling order


def grasp_surface(mesh: Mesh, table_z: float, reach: float) -> Mesh:
    """The scan closed down to the table under every low rim, pinched ones included, for the grasp
    sampler. A part that floats a few mm over the table (a banana's stem) is seen from above
    only: its open arch's rim normals lie outside the friction cone, so no pair closes on it, though
    pads coming from above would close on its sides all the same. A wall hung under that rim gives
    them those sides; the fingertips stay above the table either way. The matcher keeps the fused
    surface: the same walls moved its keypoints (peel validation 4 -> 2 of 12). Rims up to `reach`
    (the pads' length) above the table are closed: a lying banana's rose to 28 mm, over the fusion's 25;
    only holes that face the table (within 60 degrees of straight down: a fixed camera's one-sided shoe
    is open sideways, and walls from that rim had blocked every grasp on its heel)."""
    return close_bottom(mesh, np.array([0.0, 0.0, 1.0]), table_z, max_height=reach, pinched=True, facing=0.5)


def sample_grasps(mesh: Mesh, keypoint: np.ndarray, gripper: GripperModel = GripperModel(),
                  config: GraspConfig = GraspConfig()) -> list[Grasp]:
    """Ranked force-closure grasps near `keypoint` on `mesh` (metres, world frame); [] if none."""
    return posed_grasps(antipodal_pairs(mesh, keypoint, gripper, config), gripper, config)


def antipodal_pairs(mesh: Mesh, keypoint: np.ndarray, gripper: GripperModel, config: GraspConfig) -> AntipodalPairs:
    rng = np.random.default_rng(config.seed)
    surface = _Surface(mesh)
    keypoint = np.asarray(keypoint, float)
    length = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0))) / 2 or 1.0  # torque scale
    cloud = _collision_cloud(surface, rng)
    pts, normals = surface.sample_near(keypoint, config.radius, config.contacts, rng)
    eps = 1e-4 * length
    pairs = []
    for p1, n1 in zip(pts, normals):
        for d in _perturbed(-n1, config.mu, config.directions, rng):
            t, fid = surface.exits(p1[None] + eps * d[None], d[None])
            if fid[0] < 0 or t[0] + eps > gripper.max_opening or t[0] + eps < gripper.min_opening:
                continue
            p2, n2 = p1 + (t[0] + eps) * d, surface.normals[fid[0]]
            axis = (p2 - p1) / np.linalg.norm(p2 - p1)
            # the line between the contacts in both friction cones (forces pushing inwards)
            if not (inside_cone(axis, -n1, config.mu, config.cone_faces) and inside_cone(-axis, -n2, config.mu, config.cone_faces)):
                continue
            centre = (p1 + p2) / 2
            w = np.vstack([contact_wrenches(p1, -n1, config.mu, config.cone_faces, config.torsion, centre, length),
                           contact_wrenches(p2, -n2, config.mu, config.cone_faces, config.torsion, centre, length)])
            quality = force_closure_quality(w)
            if quality > 0:
                pairs.append((p1, p2, n1, n2, quality))
    return AntipodalPairs(keypoint, cloud, pairs)


def posed_grasps(found: AntipodalPairs, gripper: GripperModel, config: GraspConfig) -> list[Grasp]:
    """Step 4-5 for the pairs at `config.contact_depth`: the first collision-free approach of each, ranked."""
    depth = gripper.tip_overshoot if config.contact_depth is None else config.contact_depth
    if depth >= gripper.finger_depth:
        raise ValueError(f"contact_depth {depth} m is past the pads ({gripper.finger_depth} m long)")
    ahead = gripper.tip_overshoot - depth
    fingers = gripper.model_copy(update={"tip_overshoot": depth})  # as they stand around the contact line
    preferred = None if config.approach is None else np.asarray(config.approach, float) / np.linalg.norm(config.approach)
    pinch = depth < gripper.tip_overshoot
    grasps: list[Grasp] = []
    for p1, p2, n1, n2, quality in found.pairs:
        axis = (p2 - p1) / np.linalg.norm(p2 - p1)
        centre = (p1 + p2) / 2
        width = float(np.linalg.norm(p2 - p1))
        for R in _approach_candidates(axis, preferred, config.approaches):
            local = (found.cloud - centre) @ R  # object points in the grasp frame
            # a pinch only where the pads' usual depth would put the fingertips under the table's
            # margin: higher up it holds a round part above its widest line by the pads' ends, and
            # the squeeze pushes it out past the tips (a lying pen pinched so slipped out as the arm
            # turned it to point); a tilted approach raises the tips, so it does not get round this
            if pinch and config.table_height is not None and (centre + gripper.tip_overshoot * R[:, 2])[2] >= config.table_height:
                continue
            if _collides(R, centre, width, fingers, local, config.table_height):
                continue
            opening = _preshape(R, centre, width, fingers, local, config.table_height)
            grasps.append(_scored(R, centre, p1, p2, n1, n2, quality, found.keypoint, preferred, config, ahead,
                                  opening))
            break  # the best collision-free approach for this contact pair
    grasps.sort(key=lambda g: g.score)
    return _distinct(grasps, config.max_grasps)


def _collision_cloud(surface: _Surface, rng: np.random.Generator, count: int = 4000) -> np.ndarray:
    faces = rng.choice(len(surface.areas), size=count, p=surface.areas / surface.areas.sum())
    r1, r2 = rng.uniform(size=(2, count))
    s = np.sqrt(r1)
    bary = np.column_stack([1 - s, s * (1 - r2), s * r2])
    samples = np.einsum("qc,qcd->qd", bary, surface.mesh.vertices[surface.mesh.faces[faces]])
    return np.vstack([surface.mesh.vertices, samples])


def _scored(R, centre, p1, p2, n1, n2, quality, keypoint, preferred, config: GraspConfig, ahead: float,
            opening: float | None = None) -> Grasp:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, centre - ahead * R[:, 2]
    dist = float(min(np.linalg.norm(p1 - keypoint), np.linalg.norm(p2 - keypoint)))
    pref = 0.0 if preferred is None else (1 - float(R[:, 2] @ preferred)) / 2
    score = (config.weight_distance * dist / config.radius + config.weight_quality * (1 - min(quality / 0.1, 1.0))
             + config.weight_approach * pref)
    return Grasp(pose, float(np.linalg.norm(p2 - p1)), np.array([p1, p2]), np.array([n1, n2]), quality, dist, score,
                 ahead, opening)


def _distinct(grasps: list[Grasp], count: int, min_separation: float = 0.005) -> list[Grasp]:
    """The best grasps, skipping near-duplicates (TCPs closer than 5 mm with similar axes)."""
    kept: list[Grasp] = []
    for g in grasps:
        if all(np.linalg.norm(g.pose[:3, 3] - k.pose[:3, 3]) > min_separation or abs(g.pose[:3, 0] @ k.pose[:3, 0]) < 0.95
               for k in kept):
            kept.append(g)
        if len(kept) == count:
            break
    return kept
