"""A skin-coloured articulated hand proxy: a palm, an index finger that makes the contact, a thumb and
three fingers that curl as the hand grasps. Built from capsules in the hand frame:

origin = centre of the index fingertip sphere, -z = the direction the finger points (into the object),
x = across the palm (towards the thumb).
"""

from __future__ import annotations

import numpy as np
import trimesh

FINGERTIP_RADIUS = 0.008  # m: the index tip touches the surface at r from its centre
SKIN = np.array([0.87, 0.64, 0.52])
# hand frame: the back of the palm, where the wrist and forearm start
WRIST = np.array([-0.035, 0.0, 0.155])
FOREARM_RADIUS = 0.026


def _capsule(a: np.ndarray, b: np.ndarray, radius: float) -> trimesh.Trimesh:
    axis = b - a
    length = float(np.linalg.norm(axis))
    cap = trimesh.creation.capsule(height=max(length, 1e-4), radius=radius, count=[8, 8])
    cap.apply_translation([0, 0, length / 2])  # trimesh's capsule is centred; ours starts at a
    T = trimesh.geometry.align_vectors([0, 0, 1], axis / max(length, 1e-9))
    T[:3, 3] = a
    cap.apply_transform(T)
    return cap


def _bent_finger(base: np.ndarray, direction: np.ndarray, bend_axis: np.ndarray, lengths, radius: float,
                 curl: float) -> list[trimesh.Trimesh]:
    """Three phalanges from `base`, each bent by `curl` radians about `bend_axis`."""
    parts, p, d = [], base, direction / np.linalg.norm(direction)
    for length in lengths:
        d = trimesh.transformations.rotation_matrix(curl, bend_axis)[:3, :3] @ d
        q = p + length * d
        parts.append(_capsule(p, q, radius))
        p = q
    return parts


def hand_mesh(curl: float = 0.0) -> trimesh.Trimesh:
    """The hand in its own frame; curl in [0, 1] closes the thumb and the three other fingers."""
    r = FINGERTIP_RADIUS
    # index finger: straight, from the tip back up the +z axis
    parts = [_capsule(np.zeros(3), np.array([0, 0, 0.075]), r)]
    palm_centre = np.array([-0.01, 0.0, 0.115])
    palm = trimesh.creation.box(extents=[0.085, 0.028, 0.09])
    palm.apply_translation(palm_centre + [-0.025, 0, 0])
    parts.append(palm)
    bend = np.array([0.0, 1.0, 0.0])
    for k, x in enumerate([-0.022, -0.042, -0.06]):  # middle, ring, little finger knuckles
        base = np.array([x, 0.0, 0.072 - 0.004 * k])
        # the other fingers stay folded above the index tip, so that only the index finger touches
        parts += _bent_finger(base, np.array([0, 0, -1.0]), np.array([1.0, 0, 0]), [0.03, 0.022, 0.018],
                              0.0085, 0.55 + 0.6 * curl)
    # thumb: from the palm's side towards the index tip, closing with the grasp
    thumb_base = np.array([0.0, 0.0, 0.1])
    parts += _bent_finger(thumb_base, np.array([0.4, 0.3, -1.0]), bend, [0.035, 0.03], 0.01, -0.25 - 0.35 * curl)
    mesh = trimesh.util.concatenate(parts)
    return mesh


def hand_pose(contact: np.ndarray, normal: np.ndarray, camera_eye: np.ndarray, roll: float = 0.0,
              reach: str = "far") -> np.ndarray:
    """T_world_hand with the fingertip touching `contact` (surface normal `normal`, outward).

    The finger points into the surface, tilted towards coming from above (a hand reaches down onto a
    table) and from beyond the object rather than from the camera's side (a demonstrator faces the
    camera, so the hand does not hide its own contact); the fingertip sphere's centre sits one radius
    outside the surface. reach="near": the hand comes from the camera's side instead, diagonally (its arm
    then passes between the camera and the object, over it).
    """
    if reach not in ("far", "near"):
        raise ValueError(f"reach must be far or near, not {reach!r}")
    n = normal / np.linalg.norm(normal)
    up = np.array([0.0, 0.0, 1.0])
    to_cam = (camera_eye - contact) * [1, 1, 0]
    to_cam /= max(np.linalg.norm(to_cam), 1e-9)
    side = np.cross(up, to_cam)
    # hand frame +z: from the tip back up the finger
    if reach == "far":
        back = n + 0.9 * up + 0.2 * side - 0.7 * to_cam
    else:  # from the camera's side, a little to one side, so that the arm passes beside the camera
        back = n + 0.9 * up + 0.5 * side + 0.8 * to_cam
    back /= np.linalg.norm(back)
    ref = np.array([1.0, 0.0, 0.0]) if abs(back[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(ref, back)
    x /= np.linalg.norm(x)
    y = np.cross(back, x)
    R = np.column_stack([x, y, back]) @ trimesh.transformations.rotation_matrix(roll, [0, 0, 1])[:3, :3]
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = contact + FINGERTIP_RADIUS * n
    return T


def arm_axis(T_world_hand: np.ndarray, elevation_deg: float = 25.0) -> np.ndarray:
    """The forearm's direction (world, unit) from the wrist: along the hand's back direction seen from above,
    rising at `elevation_deg` (a forearm held lower than the steep finger)."""
    back = T_world_hand[:3, 2]
    h = np.array([back[0], back[1], 0.0])
    if np.linalg.norm(h) < 1e-6:
        h = T_world_hand[:3, 0] * [1, 1, 0]
    h /= np.linalg.norm(h)
    a = h * np.cos(np.radians(elevation_deg)) + np.array([0, 0, 1.0]) * np.sin(np.radians(elevation_deg))
    return a / np.linalg.norm(a)


def arm_meshes(T_world_hand: np.ndarray, length: float = 0.6, sleeve_from: float | None = None,
               elevation_deg: float = 25.0) -> tuple[trimesh.Trimesh, trimesh.Trimesh | None]:
    """The forearm (world frame) from the wrist along `arm_axis`, `length` metres; with `sleeve_from`, the arm
    is bare skin for that many metres from the wrist and a (wider) sleeve beyond. Returns (skin, sleeve)."""
    wrist = T_world_hand[:3, :3] @ WRIST + T_world_hand[:3, 3]
    a = arm_axis(T_world_hand, elevation_deg)
    if sleeve_from is None or sleeve_from >= length:
        return _capsule(wrist, wrist + length * a, FOREARM_RADIUS), None
    skin = _capsule(wrist, wrist + max(sleeve_from, 0.01) * a, FOREARM_RADIUS)
    sleeve = _capsule(wrist + sleeve_from * a, wrist + length * a, FOREARM_RADIUS + 0.012)
    return skin, sleeve
