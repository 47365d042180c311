"""Hand and arm pixels of every frame of a recording.

With landmarks (MediaPipe, the default): each hand's skeleton, drawn a finger wide, is the hand; the
pixels under it teach a skin-colour model for this recording (light and skin tone then do not matter),
which finds the hand where the landmark model lost it and the forearm it never covers. The arm is
grown from the hand through skin-coloured pixels (a looser threshold: its shaded underside) and, with
a fixed camera, through everything that was not there before the hand came. Only the hand (the
fingertips, where known) can touch an object; the arm is cut out of the objects.

Without landmarks (mediapipe missing, or it found no hand): the fixed chromaticity box, with a warning.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2robot.errors import InputError
from demo2robot.perception.landmarks import BONES, PALM, HandLandmarks, LandmarkModel, load_mediapipe
from demo2robot.perception.skin_colour import SkinColourModel, skin_box

MIN_AREA_FRACTION = 0.003  # of the image: smaller skin blobs are noise
MIN_SEED_PIXELS = 400  # landmark pixels needed (over the recording) to learn a colour model
LEARNED_MIN_BRIGHTNESS = 45  # R+G+B: the learned model works in dim light, not in the dark
FINGER_WIDTH = 0.22  # of the wrist-to-knuckle length: a finger's width (drawing the skeleton)
HAND_LENGTH = 0.12  # m, wrist to fingertips: the far end of an arm that came in is the hand
FINGER_REACH = 0.04  # m: how far shaded fingers reach beyond the skin the colour box finds


@dataclass
class HandMasks:
    """One frame."""

    hand: np.ndarray  # (H, W) hand pixels: contacts are sought beside these
    arm: np.ndarray  # (H, W) hand and forearm: never object, never a contact
    fingertips: np.ndarray  # (k, 2) fingertip landmark pixels (u, v); empty without landmarks
    finger_px: float  # a finger's width in pixels in this frame (0 without landmarks)


@dataclass
class HandsReport:
    backend: str  # what found the hands: "mediapipe+colour" or "skin-box"
    landmark_frames: int
    colour_model: dict | None
    warnings: list[str] = field(default_factory=list)
    classifier: SkinColourModel | None = field(default=None, repr=False)  # the learned model, when there is one

    def skin(self, color: np.ndarray) -> np.ndarray:
        """The pixels this recording's hand detector would call skin by colour alone."""
        return self.classifier.classify(color) if self.classifier is not None else skin_box(color)


def landmark_mask(hands: list[HandLandmarks], shape: tuple[int, int]) -> tuple[np.ndarray, float]:
    """The skeleton of each hand drawn a finger wide, palm filled."""
    import cv2
    out = np.zeros(shape, np.uint8)
    width = 0.0
    for hand in hands:
        w = max(3.0, FINGER_WIDTH * hand.palm_px)
        width = max(width, w)
        pts = np.round(hand.uv).astype(np.int32)
        cv2.fillPoly(out, [pts[list(PALM)]], 1)
        for a, b in BONES:
            cv2.line(out, tuple(pts[a]), tuple(pts[b]), 1, int(round(w)), cv2.LINE_8)
        for tip in hand.fingertips:
            cv2.circle(out, tuple(np.round(tip).astype(int)), int(round(w / 2)), 1, -1)
    return out.astype(bool), width


def _clean(mask: np.ndarray, close: bool = True) -> np.ndarray:
    """Speckle removed; `close` also fills small holes (the box's blobs), which would fill the object
    pixels between a hand's fingers too, so the learned model's masks are not closed."""
    import cv2
    m = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    if close:
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    return m.astype(bool)


def _blobs_touching(mask: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """The connected parts of `mask` that overlap `seed`."""
    import cv2
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros_like(mask)
    hit = np.zeros(n, bool)
    hit[np.unique(labels[seed & mask])] = True
    hit[0] = False
    return hit[labels]


def _standing_blobs(skin: np.ndarray, above: np.ndarray, fresh: np.ndarray | None = None) -> np.ndarray:
    """Skin blobs large enough and standing mostly above the table (not a patch of the table). With a
    fixed camera (`fresh`: pixels in front of the scene before the hand came) a blob must also be mostly
    new: a hand comes in, a skin-coloured print on an object was there all along."""
    import cv2
    n, labels, stats, _ = cv2.connectedComponentsWithStats(skin.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    min_area = MIN_AREA_FRACTION * skin.size
    for i in range(1, n):
        if stats[i, 4] >= min_area:
            blob = labels == i
            keep[i] = above[blob].mean() > 0.5 and (fresh is None or fresh[blob].mean() > 0.5)
    out = keep[labels]
    if fresh is not None:
        # a print the hand touches joins its blob: only the new pixels (and their edge) are hand
        out &= cv2.dilate(fresh.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    return out


def arm_from_border(fresh: np.ndarray, above: np.ndarray, depth: np.ndarray, focal: float) -> tuple[np.ndarray, np.ndarray]:
    """A fixed camera's last resort when no skin is recognised: the arm is what came in (nearer than the
    scene before) from the image border, and the hand is its far end, HAND_LENGTH along it from the
    entry (geodesic distance inside the region). Returns (hand, arm)."""
    import cv2
    from skimage.graph import MCP_Geometric
    m = _clean(fresh & above) & (depth > 0)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m.astype(np.uint8), connectivity=8)
    hand, arm = np.zeros_like(m), np.zeros_like(m)
    h, w = m.shape
    for i in range(1, n):
        if stats[i, 4] < MIN_AREA_FRACTION * m.size:
            continue
        blob = labels == i
        edge = np.zeros_like(blob)
        edge[0, :], edge[-1, :], edge[:, 0], edge[:, -1] = blob[0, :], blob[-1, :], blob[:, 0], blob[:, -1]
        if not edge.any():
            continue  # not entering from the border: an object that moved, not an arm
        cost = np.where(blob, 1.0, np.inf)
        dist, _ = MCP_Geometric(cost).find_costs(np.argwhere(edge))
        dist = np.where(blob, dist, 0.0)
        length_px = focal * HAND_LENGTH / float(np.median(depth[blob]))
        arm |= blob
        hand |= blob & (dist >= dist.max() - length_px)
    return hand, arm


def detect_hands(colors: list[np.ndarray], depths: list[np.ndarray], above: list[np.ndarray],
                 new: list[np.ndarray] | None, backend: str = "auto",
                 model: LandmarkModel | None = None, progress=None, focal: float = 300.0) -> tuple[list[HandMasks], HandsReport]:
    """`above`: pixels above the table per frame; `new`: with a fixed camera, pixels nearer the camera
    than the scene before the hand came (None with a moving camera). `model` replaces MediaPipe (tests).
    `focal`: the camera's focal length in pixels (a hand's size in the image)."""
    if backend not in ("auto", "mediapipe", "skin"):
        raise InputError(None, f"unknown hand detector {backend!r} (auto, mediapipe or skin)")
    warnings: list[str] = []
    why = ""
    if model is None and backend != "skin":
        model, why = load_mediapipe()
        if model is None and backend == "mediapipe":
            raise InputError(None, f"--hands mediapipe: {why}")
    shape = depths[0].shape
    found: list[list[HandLandmarks]] = []
    for k, c in enumerate(colors):
        found.append(model.detect(c) if model is not None else [])
        if progress:
            progress(k + 1, len(colors))
    if hasattr(model, "close"):
        model.close()  # MediaPipe's graph holds threads and buffers until closed
    seeds = [landmark_mask(h, shape) if h else (np.zeros(shape, bool), 0.0) for h in found]
    seed_px = [s & (d > 0) for (s, _), d in zip(seeds, depths)]
    n_seed = sum(int(s.sum()) for s in seed_px)
    colour = None
    if n_seed >= MIN_SEED_PIXELS:
        import cv2
        core = [cv2.erode(s.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) for s in seed_px]
        samples = np.concatenate([c[m] for c, m in zip(colors, core) if m.any()])
        colour = SkinColourModel.learn(samples, LEARNED_MIN_BRIGHTNESS)
    elif backend == "mediapipe":
        raise InputError(None, "--hands mediapipe: no hand landmarks found in any frame")
    elif backend == "auto":
        reason = why or "it found no hand in any frame"
        warnings.append(f"hand landmarks unavailable ({reason}): hands found by the fixed skin-colour box, "
                        "which was tuned on the simulator's light and fails under dim or coloured light")

    out = []
    border_frames = 0
    for k, (c, d, a) in enumerate(zip(colors, depths, above)):
        fresh = new[k] if new is not None else np.zeros(shape, bool)
        seed, width = seeds[k]
        seed = seed & (d > 0)
        if colour is None:
            hand = _standing_blobs(_clean(skin_box(c)), a, new[k] if new is not None else None)
            arm = hand | _blobs_touching(fresh & (d > 0), hand) if new is not None else hand.copy()
            if new is not None and hand.any():
                # shaded fingers fall outside the box; what came in with the skin, a finger's length
                # from it, is still the hand
                reach = focal * FINGER_REACH / float(np.median(d[hand & (d > 0)]))
                hand = arm & _near(hand, reach / 2)
            if new is not None and not hand.any():
                hand, arm = arm_from_border(fresh, a, d, focal)
                border_frames += int(hand.any())
            out.append(HandMasks(hand, arm, np.zeros((0, 2)), 0.0))
            continue
        skin = _clean(colour.classify(c), close=False) & (a | fresh)
        if seed.any():
            hand = seed | _blobs_touching(skin, seed) & _near(seed, width)
        else:
            # the landmark model lost the hand: colour alone
            hand = _standing_blobs(skin, a | fresh, new[k] if new is not None else None)
        arm = hand | _blobs_touching(skin, hand)
        loose = _clean(colour.classify(c, scale=4.0), close=False) & (a | fresh)
        arm |= _blobs_touching(loose, arm)
        if new is not None:
            arm |= _blobs_touching(fresh & (d > 0), arm)  # what came in with the hand: the forearm
        tips = np.concatenate([h.fingertips for h in found[k]]) if found[k] else np.zeros((0, 2))
        out.append(HandMasks(hand, arm, tips, width))
    backend_name = "mediapipe+colour" if colour is not None else "skin-box"
    if border_frames:
        backend_name = "skin-box+border"
        warnings.append(f"in {border_frames} frames no skin was recognised: the hand was taken as the far end "
                        "of what came in from the image border (a fixed camera's fallback; it cannot tell a "
                        "hand from an object the hand carries)")
    return out, HandsReport(backend_name, sum(1 for h in found if h), colour.describe() if colour else None,
                            warnings, colour)


def _near(mask: np.ndarray, width: float) -> np.ndarray:
    """Pixels within two finger widths of the mask: skin beside the drawn skeleton is still the hand."""
    import cv2
    r = max(2, int(round(2 * width)))
    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)).astype(bool)
