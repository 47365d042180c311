"""Hand masks. The offline default is skin colour (a box in normalised rg chromaticity, which shading
does not move) in blobs standing above the table; mediapipe Hands is an optional backend when its
bundled models are installed."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from demo2robot.errors import InputError

# Skin in normalised chromaticity r = R/(R+G+B), g = G/(R+G+B): shading scales R, G, B together and
# leaves (r, g) alone, unlike a YCrCb box (shaded reds drift into it). Yellows have g > 0.37,
# oranges and reds r > 0.5.
R_RANGE = (0.40, 0.49)
G_RANGE = (0.28, 0.345)
MIN_BRIGHTNESS = 150  # R+G+B (8-bit): chromaticity of dark pixels is noise
MIN_AREA_FRACTION = 0.003  # of the image: smaller skin blobs are noise


class HandDetector(Protocol):
    name: str

    def mask(self, color: np.ndarray, above: np.ndarray) -> np.ndarray: ...


class SkinHandDetector:
    name = "skin"

    def mask(self, color: np.ndarray, above: np.ndarray) -> np.ndarray:
        import cv2
        c = color.astype(np.float32)
        total = c.sum(axis=2) + 1e-6
        r, g = c[..., 0] / total, c[..., 1] / total
        skin = (r >= R_RANGE[0]) & (r <= R_RANGE[1]) & (g >= G_RANGE[0]) & (g <= G_RANGE[1]) & (total >= MIN_BRIGHTNESS)
        m = skin.astype(np.uint8)
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        keep = np.zeros(n, bool)
        min_area = MIN_AREA_FRACTION * m.size
        for i in range(1, n):
            # a skin blob counts only if most of it stands above the table (not a patch of the table)
            blob = labels == i
            keep[i] = stats[i, 4] >= min_area and above[blob].mean() > 0.5
        return keep[labels]


class MediapipeHandDetector:
    """mediapipe Hands landmarks -> convex hull of each hand, intersected with above-table pixels."""

    name = "mediapipe"

    def __init__(self):
        try:
            import mediapipe as mp  # optional extra: needs a release that bundles its models (numpy<2)
        except ImportError:
            raise InputError(None, "the mediapipe hand backend needs `pip install 'demo2robot[mediapipe]'` "
                                   "(a mediapipe release with bundled models); use --hands skin otherwise") from None
        self._hands = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2,
                                               min_detection_confidence=0.5)

    def mask(self, color: np.ndarray, above: np.ndarray) -> np.ndarray:
        import cv2
        h, w = color.shape[:2]
        out = np.zeros((h, w), np.uint8)
        result = self._hands.process(np.ascontiguousarray(color))
        for hand in result.multi_hand_landmarks or []:
            pts = np.array([[lm.x * w, lm.y * h] for lm in hand.landmark], np.float32)
            hull = cv2.convexHull(pts).astype(np.int32)
            cv2.fillConvexPoly(out, hull, 1)
        out = cv2.dilate(out, np.ones((7, 7), np.uint8))
        return out.astype(bool) & above


def make_hand_detector(name: str) -> HandDetector:
    if name == "skin":
        return SkinHandDetector()
    if name == "mediapipe":
        return MediapipeHandDetector()
    raise InputError(None, f"unknown hand detector {name!r} (skin or mediapipe)")
