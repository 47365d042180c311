"""The perception parts that real recordings broke, each on a constructed case with a known answer:
the cloth table, the fixed camera, the learned skin colour, hands from landmarks and the arm."""

import numpy as np
import pytest

from demo2robot.io.recording import Intrinsics
from demo2robot.perception.segmentation import above_table, fit_table_plane
from demo2robot.perception.table import fit_table

W, H = 320, 240
INTR = Intrinsics.pinhole(W, H, 300.0)


def _table_depth(folds: float, rng, tilt: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Depth of a table 0.8 m away seen at `tilt` rad, its surface displaced along its normal by smooth
    folds of +-`folds` m, with two boxes on it; returns (depth, true object mask)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], axis=-1)
    n = np.array([0.0, -np.sin(tilt), -np.cos(tilt)])  # towards the camera, `tilt` off the optical axis
    d0 = 0.8
    t = d0 / -(rays @ n)  # ray-plane intersection
    p = rays * t[..., None]
    # folds: smooth sines on the table plane plus one sharp ridge
    x, y = p[..., 0], p[..., 1] * np.cos(tilt) - p[..., 2] * np.sin(tilt)
    bump = folds * (0.6 * np.sin(x / 0.07 + 1.0) * np.cos(y / 0.09) + 0.4 * np.exp(-((x - 0.05) / 0.01) ** 2))
    depth = t * (1 - bump / d0)  # the surface moved by `bump` towards the camera (small-angle)
    objects = np.zeros((H, W), bool)
    for cu, cv, half, height in ((90, 150, 22, 0.06), (220, 120, 18, 0.09)):
        box = (np.abs(u - cu) < half) & (np.abs(v - cv) < half)
        depth[box] -= height * 0.9  # the box top, nearer the camera
        objects |= box
    depth += rng.normal(0, 0.0007, depth.shape)  # a RealSense's noise at 0.8 m
    return depth.astype(np.float32), objects


def test_cloth_table_with_folds_is_table_and_boxes_are_objects():
    rng = np.random.default_rng(0)
    depth, objects = _table_depth(0.03, rng)  # +-2 cm
    # the old single plane with a 4 mm threshold takes the folds for objects
    plane = fit_table_plane(depth, INTR)
    old = above_table(depth, INTR, plane)
    assert (old & ~objects).mean() > 0.15
    table = fit_table(depth, INTR)
    h = table.heights(depth, INTR)
    above = (h > table.tolerance) & (depth > 0)
    assert (above & ~objects).sum() < 0.035 * (~objects).sum()  # folds stay table (but the 1 cm-wide ridge)
    assert (above & objects).sum() > 0.9 * objects.sum()  # the boxes stand on it
    assert 0.01 < table.max_departure < 0.04


def test_flat_table_keeps_the_4mm_threshold():
    rng = np.random.default_rng(1)
    depth, objects = _table_depth(0.0, rng)
    table = fit_table(depth, INTR)
    assert table.tolerance == pytest.approx(0.004)
    assert table.max_departure < 0.004


def _textured_plane(shift_px: int) -> tuple[np.ndarray, np.ndarray]:
    """A flat textured table straight below the camera: moving the camera parallel to it leaves the
    depth image unchanged; only the texture shows the motion."""
    import cv2
    rng = np.random.default_rng(3)
    blocks = rng.uniform(0, 255, (H // 8, (W + 40) // 8, 3)).astype(np.uint8)  # a printed cloth
    tex = cv2.resize(blocks, (W + 40, H), interpolation=cv2.INTER_NEAREST)
    color = np.ascontiguousarray(tex[:, shift_px:shift_px + W])
    return color, np.full((H, W), 0.7, np.float32)


def test_static_camera_is_detected_and_a_slide_over_a_flat_table_is_not():
    from demo2robot.perception.static_camera import detect_static
    colors, depths = zip(*[_textured_plane(0) for _ in range(6)])
    depths = [d.copy() for d in depths]
    depths[3][100:200, 0:80] = 0.5  # an arm in front of the background: not motion
    assert detect_static(list(colors), depths).static
    colors, depths = zip(*[_textured_plane(4 * k) for k in range(6)])
    assert not detect_static(list(colors), list(depths)).static


def _dim_skin(n, rng):
    """Skin under dim, cool light: chromaticity r 0.27-0.36, g 0.33-0.36 (the real recording's)."""
    base = np.array([0.315, 0.345, 0.34]) * rng.uniform(60, 140, (n, 1))
    return np.clip(base + rng.normal(0, 2.0, (n, 3)), 0, 255).astype(np.uint8)


def test_learned_skin_model_finds_dim_skin_where_the_fixed_box_fails():
    from demo2robot.perception.skin_colour import SkinColourModel, skin_box
    rng = np.random.default_rng(0)
    skin = _dim_skin(2000, rng)
    white = np.full((500, 3), 200, np.uint8) + rng.integers(0, 8, (500, 3)).astype(np.uint8)
    orange = np.tile(np.array([230, 120, 40], np.uint8), (500, 1))
    blue = np.tile(np.array([40, 90, 200], np.uint8), (500, 1))
    assert skin_box(skin[None]).mean() < 0.05  # the box misses it
    model = SkinColourModel.learn(skin[:1000], 45)
    assert model.classify(skin[None, 1000:]).mean() > 0.95
    for other in (white, orange, blue):
        assert model.classify(other[None]).mean() < 0.02


def test_learned_skin_model_ignores_what_the_landmarks_also_cover():
    """Landmarks drawn a finger wide (or set partly off the hand) also cover what the hand is over:
    in seed 10 of the simulated carrot demo nearly half the pixels under them were the teal kettle.
    The model must be the skin's colour, not the mix: the mix's model took the kettle for skin."""
    from demo2robot.perception.skin_colour import SkinColourModel
    rng = np.random.default_rng(1)
    skin = np.clip(np.array([190, 130, 115]) * rng.uniform(0.6, 1.2, (1100, 1)) + rng.normal(0, 3, (1100, 3)), 0, 255)
    teal = np.clip(np.array([30, 140, 135]) * rng.uniform(0.6, 1.2, (900, 1)) + rng.normal(0, 3, (900, 3)), 0, 255)
    samples = np.concatenate([skin, teal]).astype(np.uint8)[rng.permutation(2000)]
    model = SkinColourModel.learn(samples, 45)
    assert model.classify(skin.astype(np.uint8)[None]).mean() > 0.95
    assert model.classify(teal.astype(np.uint8)[None]).mean() < 0.02
    assert abs(model.share - 0.55) < 0.03 and model.describe()["dominant_share"] == model.share
    # one exact colour (a flat, saturated image): every disc around it ties, and the model must still be it
    flat = np.tile(np.array([190, 130, 115], np.uint8), (500, 1))
    model = SkinColourModel.learn(flat, 45)
    assert model.share == 1.0 and np.isfinite(model.cov).all() and model.classify(flat[None]).all()


class _FakeLandmarks:
    """A landmark model that reports a hand where the test drew it (MediaPipe cannot see drawings)."""
    name = "fake"

    def __init__(self, per_frame):
        self.per_frame, self.k = per_frame, 0

    def detect(self, color):
        from demo2robot.perception.landmarks import HandLandmarks
        out = self.per_frame[self.k]
        self.k += 1
        return [HandLandmarks(uv, 0.9) for uv in out]


def _hand_landmarks(wrist, direction, palm_px=40.0):
    """21 points of an open hand pointing along `direction` from `wrist` (pixels)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    side = np.array([-d[1], d[0]])
    wrist = np.asarray(wrist, float)
    pts = [wrist]
    for f, off in enumerate((-0.5, -0.25, 0.0, 0.25, 0.5)):
        base = wrist + d * palm_px * (0.6 if f == 0 else 1.0) + side * off * palm_px
        for j in range(1, 5):
            pts.append(base + d * palm_px * 0.25 * j)
    return np.array(pts)


def _scene_with_arm(skin_rgb, sleeve_rgb=None):
    """A grey table, a blue box, and a skin-coloured arm (forearm darker: its shaded side) reaching in
    from the bottom edge to the box; depth: table 0.8 m, box top 0.72 m, arm 0.70-0.74 m."""
    import cv2
    color = np.full((H, W, 3), 90, np.uint8)
    depth = np.full((H, W), 0.8, np.float32)
    above = np.zeros((H, W), bool)
    box = np.zeros((H, W), np.uint8)
    cv2.rectangle(box, (140, 60), (200, 110), 1, -1)
    box = box.astype(bool)
    color[box], depth[box], above[box] = (40, 80, 200), 0.72, True
    arm = np.zeros((H, W), np.uint8)
    cv2.line(arm, (170, 239), (170, 150), 1, 28)
    arm = arm.astype(bool)
    forearm = arm.copy()
    forearm[:200] = False
    hand_lm = _hand_landmarks((170, 150), (0, -1))
    hand = np.zeros((H, W), np.uint8)
    from demo2robot.perception.hands import landmark_mask
    hand = landmark_mask([__import__("demo2robot.perception.landmarks", fromlist=["x"]).HandLandmarks(hand_lm, 0.9)],
                         (H, W))[0]
    skin = np.array(skin_rgb, float)
    color[arm | hand] = skin.astype(np.uint8)
    color[forearm] = (skin * (0.45 if sleeve_rgb is None else 0)).astype(np.uint8) + (
        np.array(sleeve_rgb, np.uint8) if sleeve_rgb is not None else 0)
    depth[arm | hand] = 0.70
    above |= arm | hand
    return color, depth, above, hand_lm, box & ~(arm | hand), arm | hand


def test_hands_from_landmarks_learn_the_skin_and_extend_to_the_arm():
    from demo2robot.perception.hands import detect_hands
    color, depth, above, lm, box, truth = _scene_with_arm((80, 88, 86))  # dim, cool skin: not in the box
    fake = _FakeLandmarks([[lm]] * 3)
    masks, report = detect_hands([color] * 3, [depth] * 3, [above] * 3, None, "auto", model=fake)
    assert report.backend == "mediapipe+colour" and report.landmark_frames == 3 and not report.warnings
    m = masks[0]
    assert (m.arm & truth).sum() > 0.9 * truth.sum()  # the shaded forearm too
    assert not (m.arm & box).any() and not (m.hand & box).any()
    assert len(m.fingertips) == 5
    # without landmarks the fixed box finds nothing of this hand, and says so
    masks, report = detect_hands([color], [depth], [above], None, "skin")
    assert not masks[0].hand.any() and report.backend == "skin-box"


def test_fixed_camera_fallback_takes_what_came_in_from_the_border():
    from demo2robot.perception.hands import arm_from_border
    color, depth, above, lm, box, truth = _scene_with_arm((80, 88, 86))
    fresh = truth.copy()  # nearer than the background: the arm and hand came in
    hand, arm = arm_from_border(fresh, above, depth, focal=300.0)
    assert (arm == truth).mean() > 0.98
    v = np.nonzero(hand)[0]
    assert v.min() < 130 and v.max() < 200  # the far end (the fingers), not the forearm at the edge
    floating = np.zeros_like(fresh)
    floating[20:60, 20:60] = True  # something new that did not come from the border: not an arm
    hand, arm = arm_from_border(floating, floating, depth, focal=300.0)
    assert not arm.any()


def test_a_dwell_at_an_object_with_no_touch_seen_is_reported_and_a_seen_touch_is_not():
    from scipy.spatial import cKDTree
    from demo2robot.perception.unseen_touch import hand_object_distance, unseen_dwells
    rng = np.random.default_rng(0)
    tree = cKDTree(rng.uniform(0, 0.1, (500, 3)) * [1, 1, 0])  # an object's top face, z = 0
    hand = rng.uniform(0, 0.1, (400, 3)) * [1, 1, 0] + [0, 0, 0.05]
    hand[:10, 2] = 0.001  # a few mixed edge pixels on the surface do not decide it
    assert abs(hand_object_distance(hand, tree) - 0.05) < 0.005
    assert hand_object_distance(hand + [0, 0, 0.2], tree) == 0.08  # past the bound: the bound
    assert hand_object_distance(hand[:0], tree) is None
    stamps = np.arange(20) * 100_000_000  # 10 Hz
    d = [None] * 3 + [0.05] * 6 + [0.2] * 11  # the hand within 5 cm of an object in frames 3-8
    assert unseen_dwells(d, stamps, []) == [(3, 8)]
    assert unseen_dwells(d, stamps, [(14, 16)]) == [(3, 8)]  # a touch elsewhere does not explain it
    assert unseen_dwells(d, stamps, [(7, 7)]) == []  # seen, if only in one frame
    assert unseen_dwells(d, stamps, [(9, 11)]) == []  # seen as the hand left
    assert unseen_dwells(d, stamps, [(0, 2)]) == []  # seen as the hand came
    assert unseen_dwells(d, stamps, [(0, 1)]) == [(3, 8)]  # a frame apart: another touch
    assert unseen_dwells([x if x is None else 0.08 for x in d], stamps, [], near=0.08) == []  # at 8 cm: not within
    assert unseen_dwells(d[:5] + [0.2] * 15, stamps, []) == []  # 0.1 s: passing by, not a dwell
    assert unseen_dwells([x if x is None else x + 0.05 for x in d], stamps, []) == []  # 10 cm away
    assert unseen_dwells(d, stamps * 3, []) == [(3, 8)]  # at 3.3 Hz too
    assert unseen_dwells(d[:4] + [0.05] * 2 + [0.2] * 14, stamps * 3, []) == [(3, 5)]  # 0.6 s at 3.3 Hz
