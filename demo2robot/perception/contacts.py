"""Hand-object contacts in one frame, and contact events over a recording.

A pixel of an object is touched when it lies in a thin ring around the hand mask and its depth agrees
with the hand's depth there (the hand is at the object, not passing in front of it). The paper samples
contact points where hand and object regions overlap in contact frames (section 6.2); with depth we can
also reject overlaps that are only occlusions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class ContactConfig:
    fringe_px: int = 2  # the hand's own unclassified edge pixels: never object
    # arm pixels this close to the hand and at its depth are its rim (a shaded finger's edge only the
    # loose colour model finds) and touch like the hand; 0: they are arm, as before stop 38
    rim_px: int = 2
    ring_px: int = 6  # how far from the hand mask an object pixel may be (pixels at 320x240)
    depth_tolerance: float = 0.01  # m between the hand's and the object's depth at the contact
    min_blob_px: int = 60  # object pixels must belong to a blob this large (not a sliver beside the hand)
    min_pixels: int = 10  # fewer touching pixels is not a contact
    max_gap: int = 2  # frames without contact inside one event
    merge_distance: float = 0.02  # m: consecutive events on one object this close are one contact
    point: Literal["fingertip", "ring"] = "fingertip"  # "fingertip": surface nearest the fingertip; "ring": touched pixels beside the hand
    finger_radius: float = 0.008  # m, a fingertip's radius: its centre lies this far behind the visible skin
    # x finger_radius: the skin around the tip that a sphere is fitted to (fingertip_centre); None: the
    # centre is one radius behind the tip along the ray
    fit_support: float | None = 0.6
    fit_min_points: int = 8  # skin pixels within the support needed for a fit (a fixed camera at 0.9 m sees about 6)
    snap_distance: float = 0.02  # m: a fingertip further than this from the touched object is not on it


def scaled(config: ContactConfig, scale: float) -> ContactConfig:
    """The pixel settings (chosen at 320 px wide) for an image `scale` times as wide."""
    from dataclasses import replace
    if scale == 1.0:
        return config
    return replace(config, fringe_px=max(1, round(config.fringe_px * scale)), ring_px=max(1, round(config.ring_px * scale)),
                   rim_px=max(1, round(config.rim_px * scale)) if config.rim_px else 0,
                   min_blob_px=round(config.min_blob_px * scale ** 2), min_pixels=round(config.min_pixels * scale ** 2),
                   fit_min_points=round(config.fit_min_points * scale ** 2))


def fingertip_region(fingertips: np.ndarray, finger_px: float, hand: np.ndarray) -> np.ndarray:
    """The hand pixels within a finger width of a fingertip landmark: only these touch objects."""
    import cv2
    out = np.zeros(hand.shape, np.uint8)
    r = max(2, int(round(finger_px)))
    for u, v in fingertips:
        cv2.circle(out, (int(round(u)), int(round(v))), r, 1, -1)
    return out.astype(bool) & hand


def touching_pixels(depth: np.ndarray, hand: np.ndarray, above: np.ndarray, config: ContactConfig) -> np.ndarray:
    """Flat indices of object pixels (above the table, not hand) that the hand touches in this frame."""
    import cv2
    if not hand.any():
        return np.zeros(0, np.int64)
    h8 = hand.astype(np.uint8)
    fringe = cv2.dilate(h8, np.ones((2 * config.fringe_px + 1,) * 2, np.uint8)).astype(bool)
    objects = (above & ~fringe & (depth > 0)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(objects, connectivity=8)
    objects = (stats[:, 4] >= config.min_blob_px)[labels] & (labels > 0)
    k = np.ones((2 * config.ring_px + 1, 2 * config.ring_px + 1), np.uint8)
    near = cv2.dilate(h8, k).astype(bool) & objects
    if not near.any():
        return np.zeros(0, np.int64)
    hand_valid = hand & (depth > 0)
    d_max = cv2.dilate(np.where(hand_valid, depth, 0).astype(np.float32), k)
    d_min = cv2.erode(np.where(hand_valid, depth, 100.0).astype(np.float32), k)
    ok = near & (depth >= d_min - config.depth_tolerance) & (depth <= d_max + config.depth_tolerance)
    return np.flatnonzero(ok)


def hand_core(hand: np.ndarray) -> np.ndarray:
    """The hand mask without its outline: edge pixels mix the hand's colour with the depth of whatever
    lies behind it (the table), and would pass for the lowest point of the hand."""
    import cv2
    core = cv2.erode(hand.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return core if core.sum() >= 20 else hand


def fingertip(hand_points: np.ndarray, heights: np.ndarray, touch_points: np.ndarray | None = None,
              reach: float = 0.025) -> np.ndarray | None:
    """The lowest point of the hand near the touched pixels (camera frame): a hand reaching down onto a
    tabletop object touches it with the finger that reaches furthest down there; the other fingers rest
    higher. Only hand points within `reach` of a touched pixel count, so that stray hand pixels far from
    the contact (an arm leaving the image over the table) are not taken for the tip."""
    if touch_points is not None and len(touch_points) and len(hand_points):
        from scipy.spatial import cKDTree
        near = cKDTree(touch_points).query(hand_points, distance_upper_bound=reach)[0] < reach
        hand_points, heights = hand_points[near], heights[near]
    if len(hand_points) < 10:
        return None
    low = np.argsort(heights)[: max(3, len(heights) // 200)]  # a few lowest points, against depth noise
    return np.median(hand_points[low], axis=0)


def fingertip_centre(tip: np.ndarray, hand_points: np.ndarray, radius: float, support: float | None,
                     min_points: int = ContactConfig.fit_min_points, max_offset: float = 0.3) -> np.ndarray:
    """The centre of the fingertip sphere whose visible skin includes `tip` (camera frame).

    The tip is the hand's lowest point, which on a finger reaching down lies towards its silhouette,
    not where the view ray meets the sphere; so one radius along the ray misses the centre (by 4-7 mm
    on the bundled demos). A sphere of the finger's radius fitted to the skin within `support` radii
    of the tip finds it (soft-L1 loss: depth noise and the finger's shaft). The fit is kept only if
    it is a finger seen from outside: the tip on it (within `max_offset` radii of its surface) and
    most of the fitted points' outward normals facing the camera (a cap also fits a concave sphere in
    front of it). Otherwise, with fewer than `min_points` points, a failed fit, or support None, the
    centre is one radius behind the tip along the ray. Weak: the fit needs noise well under the
    fitted cap's depth (1.6 mm for 4.8 mm around an 8 mm tip); 1 mm of noise in every direction
    already misleads it on a dense synthetic finger, where no check catches it."""
    ray = tip / np.linalg.norm(tip)
    behind = tip + radius * ray
    if support is None or len(hand_points) == 0:
        return behind
    near = hand_points[np.linalg.norm(hand_points - tip, axis=1) < support * radius]
    if len(near) < min_points:
        return behind
    from scipy.optimize import least_squares
    fit = least_squares(lambda c: np.linalg.norm(near - c, axis=1) - radius, behind, loss="soft_l1",
                        f_scale=0.1 * radius)
    c = fit.x
    on_sphere = abs(np.linalg.norm(c - tip) - radius) < max_offset * radius
    facing = np.einsum("ij,ij->i", near - c, -near) > 0
    return c if fit.success and on_sphere and facing.mean() > 0.5 else behind


def contact_point(touch_points: np.ndarray, tip: np.ndarray | None, radius: float = 0.03, nearest: int = 8) -> np.ndarray:
    """Median of the touching points closest to the fingertip (all of them when none is within `radius`)."""
    if tip is not None:
        d = np.linalg.norm(touch_points - tip, axis=1)
        if (d < radius).sum() >= 3:
            touch_points = touch_points[np.argsort(d)[:nearest]]
    return np.median(touch_points, axis=0)


def events(counts: list[int], config: ContactConfig) -> list[tuple[int, int]]:
    """[start, end] frame ranges (inclusive) where contact lasts, allowing short gaps."""
    return runs([n >= config.min_pixels for n in counts], config.max_gap)


def runs(flags: list[bool], max_gap: int = 0) -> list[tuple[int, int]]:
    """[first, last] indices (inclusive) of the runs of True, bridging gaps of up to `max_gap` Falses."""
    out: list[list[int]] = []
    for i, on in enumerate(flags):
        if not on:
            continue
        if out and i - out[-1][1] <= max_gap + 1:
            out[-1][1] = i
        else:
            out.append([i, i])
    return [(a, b) for a, b in out]
