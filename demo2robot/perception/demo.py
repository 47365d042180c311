"""From a human demo recording to template meshes and contact keypoints (the paper's section 6.2):

1. per frame: table plane, object pixels, hand pixels;
2. camera poses (/tf, or odometry);
3. TSDF-fuse the objects from the frames before the hand arrives (they are still then);
4. contact events: frames where the hand touches an object;
5. track the touched objects from there on (ICP against their templates) and trace every contact back
   to the first frame's object: the keypoint in the template's frame.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from demo2robot.errors import InputError
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import inverse, transform
from demo2robot.io.recording import Recording
from demo2robot.perception.contacts import (contact_point, events, fingertip, fingertip_centre, fingertip_region,
                                            hand_core, scaled, touching_pixels)
from demo2robot.perception.frames import FrameAnalysis, PerceptionConfig, SceneAnalysis, analyse_frames, camera_poses
from demo2robot.perception.fusion import RegionVerdict, fuse_objects
from demo2robot.perception.report import PerceptionReport, scene_report
from demo2robot.perception.pointcloud import backproject
from demo2robot.perception.tracking import ObjectTracker
from demo2robot.perception.unseen_touch import NEAR, hand_object_distance, unseen_dwells


@dataclass(frozen=True)
class Contact:
    index: int
    object: int  # index into Demo.templates
    position: np.ndarray  # (3,) on the template surface, template (= output) frame
    vertex: int  # nearest template vertex
    frame: int  # first frame of the contact event
    frames: tuple[int, int]
    confidence: float
    # where the fingertip was seen on the object (else placed from the touched pixels beside the hand,
    # which lie up to a finger's width from where it presses)
    from_fingertip: bool = True


@dataclass
class Demo:
    recording: str
    frame: str  # the frame the meshes and keypoints are in: /tf's parent or "camera_0"
    templates: list[Mesh]
    contacts: list[Contact]
    camera_poses: list[np.ndarray]  # T_frame_camera
    first_color: np.ndarray
    hand_frames: int
    fused_frames: int
    hands_backend: str
    report: PerceptionReport | None = None


def _first_hand_frame(analysis: SceneAnalysis, min_hand_px: int) -> int:
    return next((k for k, a in enumerate(analysis) if a.hand.sum() >= min_hand_px), len(analysis))


def _fusion_frames(analysis: SceneAnalysis, first_event: int, min_hand_px: int) -> int:
    """Frames before the hand first appears (or, if it is there from the start, before the first touch)."""
    k = _first_hand_frame(analysis, min_hand_px)
    return k if k >= 3 else first_event


def process_demo(rec: Recording, config: PerceptionConfig = PerceptionConfig(), progress=None) -> Demo:
    say = progress or (lambda stage, k, n: None)
    analysis = analyse_frames(rec, config, lambda k, n: say("segmenting", k, n))
    hand_frames = sum(int(a.hand.any()) for a in analysis)
    if hand_frames == 0:
        raise InputError(rec.path, _no_hand_message(rec, analysis, config.hands))
    try:
        return _demo_from(rec, analysis, config, say, hand_frames)
    except InputError as exc:
        if exc.path is not None and _colour_without_landmarks_from_start(analysis, config):
            return _retry_with_box(rec, config, progress, analysis.hands.landmark_frames, exc.problem)
        raise


def _min_hand_px(config: PerceptionConfig, analysis: SceneAnalysis) -> int:
    """Hand pixels that make a frame one the hand is in (not a few stray skin-coloured ones)."""
    return scaled(config.contact, analysis.pixel_scale).min_pixels * 20


def _colour_without_landmarks_from_start(analysis: SceneAnalysis, config: PerceptionConfig) -> bool:
    """Whether the colour learned from the landmarks sees a hand within the first 3 frames where the
    landmark model found none: the colour may then be an object's. A hand truly in view from the start
    that MediaPipe can see gets landmarks there, and keeps its colour."""
    if config.hands != "auto" or analysis.hands.classifier is None:
        return False
    first = _first_hand_frame(analysis, _min_hand_px(config, analysis))
    return first < 3 and not any(len(a.fingertips) for a in analysis.frames[: first + 3])


def _demo_from(rec: Recording, analysis: SceneAnalysis, config: PerceptionConfig, say, hand_frames: int) -> Demo:
    intr = rec.intrinsics
    ccfg = scaled(config.contact, analysis.pixel_scale)
    regions = [_touch_region(a, f.depth, ccfg) for f, a in zip(rec.frames, analysis)]
    touching = [touching_pixels(f.depth, r, _candidates(a, r, ccfg), ccfg) for f, a, r in zip(rec.frames, analysis, regions)]
    spans = events([len(t) for t in touching], ccfg)
    if not spans:
        poses, _ = camera_poses(rec, analysis, config)
        hidden = "; ".join(f"it stayed within {NEAR * 100:.0f} cm of an object in frames {a}-{b}, a touch hidden "
                           "behind the hand?" for a, b in _unseen_dwells(rec, analysis, poses, []))
        raise InputError(rec.path, "no hand-object contact found (the hand never touches an object on the table "
                                   f"where the camera sees it{'; ' + hidden if hidden else ''})")
    n_fuse = _fusion_frames(analysis, spans[0][0], _min_hand_px(config, analysis))
    if n_fuse < 3:
        raise InputError(rec.path, f"only {n_fuse} frames before the hand touches the object: too few to fuse a template")
    # the poses after the checks above (only the no-contact message needs them): odometry is slow
    poses, frame_name = camera_poses(rec, analysis, config)
    say("odometry", 1, 1)
    verdicts: list[RegionVerdict] = []
    static = analysis.motion is not None and analysis.motion.static
    objects = fuse_objects(rec, analysis.frames[:n_fuse], poses[:n_fuse], config, static, verdicts)
    if not objects:
        found = "; ".join(v.describe() for v in verdicts) or "nothing above the table"
        raise InputError(rec.path, f"no object surface could be fused from the frames before the hand arrives ({found})")
    say("fusion", 1, 1)

    trackers = [ObjectTracker(o) for o in objects]
    from scipy.spatial import cKDTree
    trees = [cKDTree(o.vertices) for o in objects]
    # per event: (frame, object, point, whether the point came from the fingertip)
    samples: list[list[tuple[int, int, np.ndarray, bool]]] = [[] for _ in spans]
    span_of = {k: e for e, (a, b) in enumerate(spans) for k in range(a, b + 1)}
    start = spans[0][0]
    for k in range(start, len(rec.frames)):
        f, a = rec.frames[k], analysis[k]
        world = transform(poses[k], backproject(f.depth, intr, a.objects)[0])
        for t in trackers:
            t.update(world)
        if k in span_of and len(touching[k]):
            mask = np.zeros(f.depth.size, bool)
            mask[touching[k]] = True
            # the fingertip from the hand itself: the rim's edge pixels would pass for its lowest point
            hand_pts, _ = backproject(f.depth, intr, hand_core(regions[k] & a.hand))
            touch_pts = backproject(f.depth, intr, mask.reshape(f.depth.shape))[0]
            tip = fingertip(hand_pts, a.plane.height(hand_pts), touch_pts)
            p = transform(poses[k], contact_point(touch_pts, tip)[None])[0]
            # which object: the nearest template surface at its current pose
            dists = [trees[i].query(transform(inverse(t.pose), p[None]))[0][0] for i, t in enumerate(trackers)]
            i = int(np.argmin(dists))
            q, on_tip = transform(inverse(trackers[i].pose), p[None])[0], False
            if config.contact.point == "fingertip" and tip is not None:
                centre = fingertip_centre(tip, hand_pts, ccfg.finger_radius, ccfg.fit_support, ccfg.fit_min_points)
                on_surface = _fingertip_on_surface(centre, poses[k], trackers[i].pose, objects[i], trees[i], config.contact)
                if on_surface is not None:
                    q, on_tip = on_surface, True
            samples[span_of[k]].append((k, i, q, on_tip))
        say("tracking", k - start + 1, len(rec.frames) - start)

    contacts, used, dropped = [], [], []
    needs_motion = analysis.hands.backend.endswith("+border") and analysis.background is not None
    for e, (a, b) in enumerate(spans):
        if not samples[e]:
            continue
        objs = [s[1] for s in samples[e]]
        obj = max(set(objs), key=objs.count)
        if needs_motion and not moved_away(objects[obj], rec, analysis.background, a):
            # the border fallback cannot tell a hand from an object it carries (set down beside this one)
            dropped.append(f"a touch in frames {a}-{b} was dropped: with the border fallback only a touch "
                           "that moves the object counts, and the object did not move")
            continue
        mine = [s for s in samples[e] if s[1] == obj]
        # fingertip estimates, where there are any, are nearer the true point than the touched pixels
        on_tip = [s for s in mine if s[3]]
        mine = on_tip or mine
        pts = np.array([s[2] for s in mine])
        # the first frames of a touch, before the object moves with the hand, are the most reliable
        p = np.median(pts[: max(3, len(pts) // 2)], axis=0)
        _, vid = trees[obj].query(p)
        spread = float(np.median(np.linalg.norm(pts - p, axis=1)))
        conf = min(1.0, len(pts) / 3) * float(np.exp(-spread / 0.01))
        if obj not in used:
            used.append(obj)
        contacts.append(Contact(len(contacts), obj, objects[obj].vertices[vid], int(vid), a, (a, b), round(conf, 3),
                                bool(on_tip)))
    if not contacts:
        raise InputError(rec.path, "no hand-object contact found (" + "; ".join(dropped or ["no touch traced to an object"]) + ")")
    contacts = _merge(contacts, config.contact.merge_distance)
    # templates: the touched objects, in the order they are first touched
    order = {old: new for new, old in enumerate(used)}
    contacts = [replace(c, object=order[c.object]) for c in contacts]
    templates = [objects[i] for i in used]
    report = scene_report(analysis, frame_name, verdicts)
    report.warnings.extend(dropped + plausibility_warnings(templates, contacts, analysis, ccfg)
                           + skin_coloured_warnings(contacts, rec, analysis, poses[0])
                           + unseen_touch_warnings(rec, analysis, poses, spans))
    return Demo(str(rec.path), frame_name, templates, contacts, poses, rec.frames[0].color.copy(),
                hand_frames, n_fuse, analysis.hands.backend, report)


def _retry_with_box(rec: Recording, config: PerceptionConfig, progress, landmark_frames: int, problem: str) -> Demo:
    """The demo again with the fixed colour box for hands, after the colour learned from the landmarks
    saw a hand from the first frames on, where the landmarks saw none, and the demo failed. Landmarks
    set on an object (MediaPipe once called a pink kettle a hand, in one frame before the hand came)
    teach that object's colour, which then makes the object a hand in every frame: touching its
    neighbours from the start, or cut out of the objects to fuse. The box learns nothing from the
    landmarks. Tried only after such a failure, so it never changes a demo that works."""
    learned = (f"the skin colour learned from the hand landmarks of {landmark_frames} "
               f"frame{'s' if landmark_frames != 1 else ''} saw a hand from the first frames on, where the "
               "landmarks saw none")
    try:
        demo = process_demo(rec, replace(config, hands="skin"), progress)
    except InputError as exc:
        raise InputError(rec.path, f"{problem} ({learned}: were they on an object? With the fixed colour box "
                                   f"instead: {exc.problem})") from None
    demo.report.landmark_frames = landmark_frames
    demo.report.warnings.insert(0, (
        f"{learned}, and the demo failed ({problem}): were the landmarks on an object? Hands were found by "
        "the fixed colour box instead (tuned on the simulator's light): check the template and the contacts"))
    return demo


def moved_away(template: Mesh, rec: Recording, background: np.ndarray, start: int, margin: float = 0.012,
               fraction: float = 0.3) -> bool:
    """A fixed camera's evidence that an object moved after frame `start`: where it stood in the first
    frame (its template projected), the view now reaches further (the table behind it) in some frame."""
    import cv2
    from demo2robot.perception.pointcloud import project
    intr = rec.intrinsics
    uv, z = project(template.vertices, intr)
    ok = (z > 0) & np.isfinite(uv).all(axis=1)
    mask = np.zeros((intr.height, intr.width), np.uint8)
    u, v = np.round(uv[ok]).astype(int).T
    inside = (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
    mask[v[inside], u[inside]] = 1
    mask = cv2.erode(cv2.dilate(mask, np.ones((5, 5), np.uint8)), np.ones((3, 3), np.uint8)).astype(bool)
    mask &= background > 0
    if mask.sum() < 20:
        return False
    for f in rec.frames[start:]:
        behind = (f.depth > background + margin)[mask].mean()
        if behind >= fraction:
            return True
    return False


MIN_TEMPLATE, MAX_TEMPLATE = 0.03, 0.60  # m: a hand-held object's size
MIN_CONFIDENCE = 0.5


def plausibility_warnings(templates: list[Mesh], contacts: list[Contact], analysis: SceneAnalysis, config) -> list[str]:
    """What a person checking the result would question: sizes no hand-held object has, unsure
    contacts, a contact not placed by a fingertip, a contact in the frame the hand first appears in (it
    came in touching: a print taken for skin?)."""
    out = []
    for k, m in enumerate(templates):
        size = float(np.ptp(m.vertices, axis=0).max()) if m.n_vertices else 0.0
        if not MIN_TEMPLATE <= size <= MAX_TEMPLATE:
            out.append(f"template {k} is {size * 100:.1f} cm across (a hand-held object is "
                       f"{MIN_TEMPLATE * 100:.0f}-{MAX_TEMPLATE * 100:.0f} cm): probably not the touched object")
    first_hand = next((k for k, a in enumerate(analysis) if a.hand.sum() >= config.min_pixels), None)
    for c in contacts:
        if c.confidence < MIN_CONFIDENCE:
            out.append(f"contact {c.index} has confidence {c.confidence:.2f} (under {MIN_CONFIDENCE}): "
                       "the touch was seen in few frames or its position scatters")
        if not c.from_fingertip:
            out.append(f"contact {c.index} was placed from the touched pixels beside the hand: the fingertip was "
                       "not seen on the object, and the point may be a finger's width (1-2 cm) from where it pressed")
        if first_hand is not None and c.frame <= first_hand:
            out.append(f"contact {c.index} starts in frame {c.frame}, where the hand first appears: "
                       "it was never seen reaching the object (is something on the object taken for skin?)")
    return out


SKIN_NEAR_CONTACT = 0.02  # m: a finger's reach around the contact, where the hand's outline decides it
# of the object's surface there, before the hand came; chosen on the validation presets (seeds 0-1):
# 0.41 and 0.98 on the skin-coloured print's runs, at most 0.08 on every other run
MAX_SKIN_FRACTION = 0.2


def skin_fraction_near(point: np.ndarray, surface: np.ndarray, skin: np.ndarray,
                       radius: float = SKIN_NEAR_CONTACT) -> float:
    """How much of the object `surface` (points, output frame) within `radius` of `point` is `skin`
    (per point). Where the object is skin-coloured the hand's outline against it is a guess, and so
    is a contact placed beside it."""
    near = np.linalg.norm(surface - point, axis=1) < radius
    return float(skin[near].mean()) if near.sum() >= 10 else 0.0


def skin_coloured_warnings(contacts: list[Contact], rec: Recording, analysis: SceneAnalysis,
                           T_out_cam0: np.ndarray) -> list[str]:
    """A warning per contact on a skin-coloured part of its object, judged on the first frame (before
    the hand came) with the recording's own hand detector."""
    f, a = rec.frames[0], analysis[0]
    pts, idx = backproject(f.depth, rec.intrinsics, a.objects)
    if not len(pts) or not contacts:
        return []
    surface, skin = transform(T_out_cam0, pts), analysis.hands.skin(f.color).reshape(-1)[idx]
    out = []
    for c in contacts:
        frac = skin_fraction_near(c.position, surface, skin)
        if frac > MAX_SKIN_FRACTION:
            out.append(f"contact {c.index} is on a skin-coloured part of the object ({frac:.0%} of its surface "
                       f"within {SKIN_NEAR_CONTACT * 100:.0f} cm, a print?): the hand's outline there, and so the "
                       "contact, is uncertain")
    return out


def _unseen_dwells(rec: Recording, analysis: SceneAnalysis, poses: list[np.ndarray],
                   spans: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The dwells of the hand at an object with no touch seen in them (unseen_touch.py), judged against
    the objects where the first frame saw them."""
    from scipy.spatial import cKDTree
    intr = rec.intrinsics
    objects = transform(poses[0], backproject(rec.frames[0].depth, intr, analysis[0].objects)[0])
    if len(objects) == 0:
        return []
    tree = cKDTree(objects)
    dist = [hand_object_distance(transform(P, backproject(f.depth, intr, fa.hand)[0]), tree, bound=NEAR)
            for f, fa, P in zip(rec.frames, analysis, poses)]
    return unseen_dwells(dist, np.array([f.stamp_ns for f in rec.frames]), spans, near=NEAR)


def unseen_touch_warnings(rec: Recording, analysis: SceneAnalysis, poses: list[np.ndarray],
                          spans: list[tuple[int, int]]) -> list[str]:
    """A warning per dwell of the hand at an object with no touch seen in it."""
    t = [f.stamp_ns / 1e9 for f in rec.frames]
    return [f"the hand stayed within {NEAR * 100:.0f} cm of an object in frames {a}-{b} ({t[b] - t[a]:.1f} s) "
            "and no touch was seen there: a touch hidden behind the hand may be missing from the contacts"
            for a, b in _unseen_dwells(rec, analysis, poses, spans)]


def _touch_region(a: FrameAnalysis, depth: np.ndarray, config) -> np.ndarray:
    """What may touch: the fingertips where the landmarks are known, else the whole hand mask; with the
    hand's own rim either way (`hand_rim`)."""
    hand = a.hand | hand_rim(a.hand, a.arm, depth, config.rim_px, config.depth_tolerance)
    if len(a.fingertips):
        return fingertip_region(a.fingertips, a.finger_px, hand)
    return hand


def hand_rim(hand: np.ndarray, arm: np.ndarray, depth: np.ndarray, width: int, tolerance: float) -> np.ndarray:
    """The arm pixels hugging the hand (within `width` px) at the hand's depth there (within
    `tolerance` of the hand pixels around them): a shaded finger's edge that only the loose colour
    model finds. Counted as arm, that rim hid the object pixels right beside a touching finger
    (`_candidates` keeps clear of the arm) and took its depth out of the comparison, so touches seen
    only there went unnoticed. Rim pixels at another depth (an edge pixel that sees the object or the
    table behind the finger) stay out: their depth would let a finger in front of an object touch it."""
    import cv2
    if width <= 0 or not hand.any():
        return np.zeros_like(hand)
    k = np.ones((2 * width + 1,) * 2, np.uint8)
    valid = hand & (depth > 0)
    near = cv2.dilate(hand.astype(np.uint8), k).astype(bool) & arm & ~hand & (depth > 0)
    d_max = cv2.dilate(np.where(valid, depth, 0).astype(np.float32), k)
    d_min = cv2.erode(np.where(valid, depth, 100.0).astype(np.float32), k)
    return near & (depth >= d_min - tolerance) & (depth <= d_max + tolerance)


def _candidates(a: FrameAnalysis, region: np.ndarray, config) -> np.ndarray:
    """Object pixels that may be touched: above the table and not the rest of the hand or the arm."""
    import cv2
    rest = a.arm & ~region
    if not rest.any():
        return a.above
    k = np.ones((2 * config.fringe_px + 1,) * 2, np.uint8)
    return a.above & ~cv2.dilate(rest.astype(np.uint8), k).astype(bool)


def _no_hand_message(rec: Recording, analysis: SceneAnalysis, requested: str) -> str:
    role = rec.metadata.extra.get("role", "")
    if role == "target":
        return "no hand in any frame, and the recording's metadata says it is a target scan (use `scan` for it)"
    h = analysis.hands
    if h.backend == "skin-box" and requested == "skin":
        return "no hand found in any frame by the fixed skin-colour box (is a hand in view?)"
    if h.backend == "skin-box":
        return ("no hand found in any frame (hand landmarks were unavailable and the fixed skin-colour box "
                "found nothing: is a hand in view? is mediapipe installed?)")
    return "no hand found in any frame (is a hand in view?)"


def _fingertip_on_surface(centre: np.ndarray, T_world_cam: np.ndarray, T_world_obj: np.ndarray, template: Mesh,
                          tree, config) -> np.ndarray | None:
    """The template point the fingertip presses on. The camera sees the top of the finger, never the
    contact under it, so the touched pixels beside the finger are off the true point by up to a finger
    width (beside a thin stem they are on the next part). The fingertip is a sphere (`centre`, camera
    frame: contacts.fingertip_centre), and the contact is the surface nearest its centre."""
    c = transform(inverse(T_world_obj) @ T_world_cam, centre[None])[0]
    d, vid = tree.query(c)
    return template.vertices[vid].copy() if d < config.snap_distance else None


def _merge(contacts: list[Contact], distance: float) -> list[Contact]:
    """One touch that flickers off for a few frames is one contact: merge neighbours in time on the same
    object that trace back to the same place (keeping a fingertip's estimate, else the more confident)."""
    out: list[Contact] = []
    for c in contacts:
        prev = out[-1] if out else None
        if prev is not None and prev.object == c.object and np.linalg.norm(prev.position - c.position) < distance:
            # a fingertip's estimate before the touched pixels' (see process_demo), then the more confident
            best = max((prev, c), key=lambda x: (x.from_fingertip, x.confidence))
            out[-1] = Contact(prev.index, c.object, best.position, best.vertex, prev.frame, (prev.frames[0], c.frames[1]),
                              max(prev.confidence, c.confidence), best.from_fingertip)
        else:
            out.append(replace(c, index=len(out)))
    return out
