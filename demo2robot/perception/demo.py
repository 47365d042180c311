"""From a human demo recording to template meshes and contact keypoints (the paper's section 6.2):

1. per frame: table plane, object pixels, hand pixels;
2. camera poses (/tf, or odometry);
3. TSDF-fuse the objects from the frames before the hand arrives (they are still then);
4. contact events: frames where the hand touches an object;
5. track the touched objects from there on (ICP against their templates) and trace every contact back
   to the first frame's object: the keypoint in the template's frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.errors import InputError
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import inverse, transform
from demo2robot.io.recording import Recording
from demo2robot.perception.contacts import contact_point, events, fingertip, hand_core, touching_pixels
from demo2robot.perception.frames import FrameAnalysis, PerceptionConfig, analyse_frames, camera_poses
from demo2robot.perception.fusion import fuse_objects
from demo2robot.perception.pointcloud import backproject
from demo2robot.perception.tracking import ObjectTracker


@dataclass(frozen=True)
class Contact:
    index: int
    object: int  # index into Demo.templates
    position: np.ndarray  # (3,) on the template surface, template (= output) frame
    vertex: int  # nearest template vertex
    frame: int  # first frame of the contact event
    frames: tuple[int, int]
    confidence: float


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


def _fusion_frames(analysis: list[FrameAnalysis], first_event: int, min_hand_px: int) -> int:
    """Frames before the hand first appears (or, if it is there from the start, before the first touch)."""
    for k, a in enumerate(analysis):
        if a.hand.sum() >= min_hand_px:
            return k if k >= 3 else first_event
    return len(analysis)


def process_demo(rec: Recording, config: PerceptionConfig = PerceptionConfig(), progress=None) -> Demo:
    say = progress or (lambda stage, k, n: None)
    analysis = analyse_frames(rec, config, lambda k, n: say("segmenting", k, n))
    hand_frames = sum(int(a.hand.any()) for a in analysis)
    if hand_frames == 0:
        raise InputError(rec.path, "no hand found in any frame (is a hand in view? try --hands mediapipe)")
    poses, frame_name = camera_poses(rec, analysis, config)
    say("odometry", 1, 1)

    intr = rec.intrinsics
    touching = [touching_pixels(f.depth, a.hand, a.above, config.contact) for f, a in zip(rec.frames, analysis)]
    spans = events([len(t) for t in touching], config.contact)
    if not spans:
        raise InputError(rec.path, "no hand-object contact found (the hand never touches an object on the table)")
    n_fuse = _fusion_frames(analysis, spans[0][0], config.contact.min_pixels * 20)
    if n_fuse < 3:
        raise InputError(rec.path, f"only {n_fuse} frames before the hand touches the object: too few to fuse a template")
    objects = fuse_objects(rec, analysis[:n_fuse], poses[:n_fuse], config)
    if not objects:
        raise InputError(rec.path, "no object surface could be fused from the frames before the hand arrives")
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
            hand_pts, _ = backproject(f.depth, intr, hand_core(a.hand))
            touch_pts = backproject(f.depth, intr, mask.reshape(f.depth.shape))[0]
            tip = fingertip(hand_pts, a.plane.height(hand_pts), touch_pts)
            p = transform(poses[k], contact_point(touch_pts, tip)[None])[0]
            # which object: the nearest template surface at its current pose
            dists = [trees[i].query(transform(inverse(t.pose), p[None]))[0][0] for i, t in enumerate(trackers)]
            i = int(np.argmin(dists))
            q, on_tip = transform(inverse(trackers[i].pose), p[None])[0], False
            if config.contact.point == "fingertip" and tip is not None:
                on_surface = _fingertip_on_surface(tip, poses[k], trackers[i].pose, objects[i], trees[i], config.contact)
                if on_surface is not None:
                    q, on_tip = on_surface, True
            samples[span_of[k]].append((k, i, q, on_tip))
        say("tracking", k - start + 1, len(rec.frames) - start)

    contacts, used = [], []
    for e, (a, b) in enumerate(spans):
        if not samples[e]:
            continue
        objs = [s[1] for s in samples[e]]
        obj = max(set(objs), key=objs.count)
        mine = [s for s in samples[e] if s[1] == obj]
        # fingertip estimates, where there are any, are nearer the true point than the touched pixels
        mine = [s for s in mine if s[3]] or mine
        pts = np.array([s[2] for s in mine])
        # the first frames of a touch, before the object moves with the hand, are the most reliable
        p = np.median(pts[: max(3, len(pts) // 2)], axis=0)
        _, vid = trees[obj].query(p)
        spread = float(np.median(np.linalg.norm(pts - p, axis=1)))
        conf = min(1.0, len(pts) / 3) * float(np.exp(-spread / 0.01))
        if obj not in used:
            used.append(obj)
        contacts.append(Contact(len(contacts), obj, objects[obj].vertices[vid], int(vid), a, (a, b), round(conf, 3)))
    contacts = _merge(contacts, config.contact.merge_distance)
    # templates: the touched objects, in the order they are first touched
    order = {old: new for new, old in enumerate(used)}
    contacts = [Contact(c.index, order[c.object], c.position, c.vertex, c.frame, c.frames, c.confidence) for c in contacts]
    return Demo(str(rec.path), frame_name, [objects[i] for i in used], contacts, poses, rec.frames[0].color.copy(),
                hand_frames, n_fuse, config.hands)


def _fingertip_on_surface(tip_cam: np.ndarray, T_world_cam: np.ndarray, T_world_obj: np.ndarray, template: Mesh,
                          tree, config) -> np.ndarray | None:
    """The template point the fingertip presses on. The camera sees the top of the finger, never the
    contact under it, so the touched pixels beside the finger are off the true point by up to a finger
    width (beside a thin stem they are on the next part). The fingertip is a sphere: its centre lies
    one radius behind the skin the camera sees, along the ray, and the contact is the surface nearest it."""
    centre = tip_cam + config.finger_radius * tip_cam / np.linalg.norm(tip_cam)
    c = transform(inverse(T_world_obj) @ T_world_cam, centre[None])[0]
    d, vid = tree.query(c)
    return template.vertices[vid].copy() if d < config.snap_distance else None


def _merge(contacts: list[Contact], distance: float) -> list[Contact]:
    """One touch that flickers off for a few frames is one contact: merge neighbours in time on the same
    object that trace back to the same place (keeping the more confident estimate)."""
    out: list[Contact] = []
    for c in contacts:
        prev = out[-1] if out else None
        if prev is not None and prev.object == c.object and np.linalg.norm(prev.position - c.position) < distance:
            best = prev if prev.confidence >= c.confidence else c
            out[-1] = Contact(prev.index, c.object, best.position, best.vertex, prev.frame, (prev.frames[0], c.frames[1]),
                              max(prev.confidence, c.confidence))
        else:
            out.append(Contact(len(out), c.object, c.position, c.vertex, c.frame, c.frames, c.confidence))
    return out
