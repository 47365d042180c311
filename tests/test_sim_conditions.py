"""The simulator's real-recording conditions (issue 13, item 8): each option changes what it should, the
ground truth stays true, and the default rendering is today's, byte for byte."""

from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from demo2robot.geometry.rigid import inverse, transform
from demo2robot.io.recording import Intrinsics, read_ground_truth, read_recording
from demo2robot.simulation import hand as handmod
from demo2robot.simulation.conditions import COOL, PRESETS, SKIN_TONES, Conditions, record_condition
from demo2robot.simulation.record import MASK_VALUES, SimConfig, hand_mask, read_hand_masks, record_sim
from demo2robot.simulation.rgbd import Surface, render_rgbd
from demo2robot.simulation.scene import TABLE_HALF, TaskScene
from demo2robot.simulation.tasks import SCENES

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"
INTR = Intrinsics.pinhole(320, 240, 307.0)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Small recordings of the presets the tests read back, made once."""
    root = tmp_path_factory.mktemp("conditions")
    cache = {}

    def get(name, role="demo", scan_frames=6):
        key = (name, role, scan_frames)
        if key not in cache:
            path = root / f"{name}_{role}_{scan_frames}.mcap"
            record_condition(path, name, role=role, scan_frames=scan_frames)
            cache[key] = path
        return cache[key]
    return get


def _border(mask):
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _hand_state(scene, states, offset=2):
    first = next(k for k, s in enumerate(states) if s.contact is not None)
    return states[first + offset]


def _chromaticity(pixels):
    p = pixels.reshape(-1, 3).astype(float)
    return (p / np.maximum(p.sum(1, keepdims=True), 1)).mean(0)


def test_default_conditions_render_todays_recordings(tmp_path):
    """A default SimConfig (and an explicit Conditions()) renders the bundled recording's frames: the
    same stamps and poses, the same pixels up to rounding. Byte for byte held with the packages the
    recordings were made with; today's set-up (numpy 2.4, open3d-cpu 0.20) moves 0.25 % of the colour
    pixels by up to 9 levels and 1e-5 of the depth pixels by 1 mm, at silhouette edges."""
    bundled = read_recording(RECORDINGS / "peel_banana_demo.mcap")
    n = 24  # the orbit and the hand's approach
    for k, cfg in enumerate([SimConfig(scene="peel_banana", max_frames=n),
                             SimConfig(scene="peel_banana", max_frames=n, conditions=Conditions())]):
        path = tmp_path / f"d{k}.mcap"
        assert record_sim(path, cfg) == n
        rec = read_recording(path)
        for a, b in zip(rec.frames, bundled.frames[:n]):
            assert a.stamp_ns == b.stamp_ns
            colour = np.abs(a.color.astype(int) - b.color.astype(int)).max(axis=2)
            assert (colour > 0).mean() < 0.01 and colour.max() <= 16
            depth = np.abs(a.depth.astype(float) - b.depth.astype(float))
            assert (depth > 0).mean() < 1e-3 and depth.max() <= 1.001e-3
            assert a.camera_pose is None and b.camera_pose is None


def test_light_gains_and_noise_scale_the_rendered_colour():
    quad = Surface(np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]),
                   color=np.array([0.6, 0.6, 0.6]))
    from demo2robot.simulation.scene import orbit_pose
    cam = orbit_pose(np.zeros(3), 0.5, 90.0 - 1e-3, 0.0)
    base = render_rgbd([quad], INTR, cam, np.random.default_rng(0)).color.reshape(-1, 3).astype(float)
    dim = PRESETS["dim_cool"]
    lit = render_rgbd([quad], INTR, cam, np.random.default_rng(0), gains=dim.gains(),
                      color_noise=dim.color_noise).color.reshape(-1, 3).astype(float)
    np.testing.assert_allclose(lit.mean(0) / base.mean(0), np.asarray(COOL) * dim.exposure, rtol=0.02)
    assert lit.std(0).min() > 2 * base.std(0).max()  # more sensor noise in dim light
    # default gains: no multiplication at all
    assert Conditions().gains() is None


def test_dim_cool_light_puts_light_skin_in_the_real_samples_chromaticity(recorded):
    path = recorded("dim_cool")
    rec, masks = read_recording(path), dict(read_hand_masks(path))
    pix = np.concatenate([f.color[masks[f.stamp_ns] == MASK_VALUES["hand"]] for f in rec.frames])
    assert len(pix) > 2000
    r, g, _ = _chromaticity(pix)
    assert 0.27 <= r <= 0.36 and 0.33 <= g <= 0.36, (r, g)
    default = read_recording(recorded("default"))
    assert np.mean([f.color.mean() for f in rec.frames]) < 0.75 * np.mean([f.color.mean() for f in default.frames])


def test_skin_tones_run_light_to_dark():
    task = SCENES["banana"]
    brightness = []
    for tone in SKIN_TONES:
        scene = TaskScene(task, "demo", conditions=Conditions(skin=tone))
        state = _hand_state(scene, scene.timeline(2, 10))
        surfaces = scene.surfaces(state)
        r = render_rgbd(surfaces, INTR, state.camera)
        m = hand_mask(surfaces, r.surface_ids) == MASK_VALUES["hand"]
        assert m.sum() > 500
        brightness.append(r.color[m].mean())
    assert all(a > b for a, b in zip(brightness, brightness[1:])), brightness
    assert brightness[0] > 2.2 * brightness[-1]
    # the default hand keeps its per-seed variation of hand.SKIN
    s0 = TaskScene(task, "demo", seed=0).skin
    assert not np.allclose(s0, TaskScene(task, "demo", seed=1).skin) and np.abs(s0 - handmod.SKIN).max() <= 0.04


@pytest.mark.parametrize("kind", ["skin", "white"])
def test_prints_put_skin_or_white_patches_on_the_objects(kind):
    task = SCENES["point_object_parts_with_pen"]  # two objects, one thin
    plain = TaskScene(task, "demo")
    scene = TaskScene(task, "demo", conditions=Conditions(prints=(kind,)))
    colour = scene.skin if kind == "skin" else np.array([0.95, 0.95, 0.93])
    for name, o in scene.objects.items():
        patch = np.all(np.abs(o.colors - colour) < 1e-3, axis=1)
        assert patch.sum() > 30, name
        assert (scene.prints[name] >= 0).sum() >= patch.sum()
        assert not np.all(np.abs(plain.objects[name].colors - colour) < 1e-3, axis=1).any()
        # in view from above: the patch's vertices face up at rest
        n_up = (o.normals[scene.prints[name] >= 0] @ o.rest_pose[:3, :3].T)[:, 2]
        assert np.median(n_up) > 0.3
    # and seen by the camera
    state = scene.timeline(1, 10)[0]
    surfaces = scene.surfaces(state)
    r = render_rgbd(surfaces, INTR, state.camera)
    objects = np.isin(r.surface_ids, [k for k, s in enumerate(surfaces) if s.name in scene.objects])
    c = r.color[objects].astype(float)
    rg = c / np.maximum(c.sum(1, keepdims=True), 1)
    target = colour / colour.sum()
    assert (np.linalg.norm(rg[:, :2] - target[:2], axis=1) < 0.01).sum() > 50


def test_cloth_table_folds_within_2cm_defeat_a_single_plane():
    task = SCENES["peel_banana"]
    scene = TaskScene(task, "demo", conditions=PRESETS["cloth_folds"])
    states = scene.timeline(4, 10)
    table = scene.table()
    z = table.vertices[:, 2]
    assert len(table.faces) > 10000
    assert z.max() > 0.017 and z.min() < -0.017 and np.abs(z).max() <= 0.02 + 1e-12
    # a plane (least squares, then the 4 mm inliers) leaves much of the cloth out
    A = np.column_stack([table.vertices[:, :2], np.ones(len(z))])
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    assert (np.abs(A @ coef - z) < 0.004).mean() < 0.5
    # sharp folds: steep slopes somewhere (a 2 cm ridge ~1-1.5 cm wide)
    H = scene.table_height
    step = 2 * TABLE_HALF[0] / (H.shape[0] - 1)
    assert np.abs(np.diff(H, axis=0)).max() / step > 0.8
    # pressed flat under the objects, wherever they are in the timeline: nothing floats or sinks
    for st in states:
        for name, T in st.object_poses.items():
            xy = transform(T, scene.objects[name].vertices)[:, :2]
            ix = np.rint((xy[:, 0] + TABLE_HALF[0]) / step).astype(int)
            iy = np.rint((xy[:, 1] + TABLE_HALF[1]) / step).astype(int)
            assert np.abs(H[ix, iy]).max() < 1e-4
    # the folds show in the depth
    st = states[0]
    surfaces = scene.surfaces(st)
    r = render_rgbd(surfaces, INTR, st.camera)
    flat = TaskScene(task, "demo")
    flat.timeline(4, 10)
    r0 = render_rgbd(flat.surfaces(st), INTR, st.camera)
    both = (r.surface_ids == 0) & (r0.surface_ids == 0) & (r.depth_mm > 0) & (r0.depth_mm > 0)
    diff = np.abs(r.depth_mm[both].astype(float) - r0.depth_mm[both])
    assert np.percentile(diff, 75) > 4


def test_black_cloth_is_dark():
    scene = TaskScene(SCENES["banana"], "demo", conditions=PRESETS["black_cloth"])
    st = scene.timeline(1, 10)[0]
    r = render_rgbd(scene.surfaces(st), INTR, st.camera)
    assert r.color[r.surface_ids == 0].mean() < 35
    default = TaskScene(SCENES["banana"], "demo")
    r0 = render_rgbd(default.surfaces(st), INTR, st.camera)
    assert r0.color[r0.surface_ids == 0].mean() > 80


@pytest.mark.parametrize("role", ["demo", "target"])
def test_fixed_camera_never_moves_and_publishes_no_tf(recorded, role):
    path = recorded("fixed_camera", role=role)
    rec, gt = read_recording(path), read_ground_truth(path)
    assert all(f.camera_pose is None for f in rec.frames)
    assert rec.metadata.extra["camera"] == "fixed"
    poses = np.array([T for _, T in gt.camera_poses])
    assert len(poses) == len(rec.frames) > 5
    assert np.all(poses == poses[0])
    centre = np.mean([T[:3, 3] for T in (gt.object_pose_at(n, 0) for n in gt.objects)], axis=0)
    eye = poses[0][:3, 3]
    d = np.linalg.norm(eye - centre)
    elevation = np.degrees(np.arcsin((eye[2] - centre[2]) / d))
    assert 0.6 <= d <= 1.0 and 30 <= elevation <= 60
    if role == "demo":
        assert len(gt.contacts) == 1
        masks = read_hand_masks(path)
        assert not any(m.any() for _, m in masks[:6])  # the hand-free frames first
        assert any(m.any() for _, m in masks[6:])


def test_edge_entry_hand_comes_in_from_the_image_border(recorded):
    path = recorded("edge_entry")
    masks = [m for _, m in read_hand_masks(path)]
    scene = TaskScene(SCENES["banana"], "demo", conditions=PRESETS["edge_entry"])
    states = scene.timeline(6, 10)
    assert len(masks) == len(states)
    first_hand = next(k for k, s in enumerate(states) if s.hand is not None)
    assert not masks[first_hand].any()  # starts just outside the image
    seen = [k for k, m in enumerate(masks) if m.any()]
    assert seen[0] <= first_hand + 2
    for k in seen[:3]:
        assert _border(masks[k]), k
    assert not masks[-1].any()  # and leaves again
    # the contact is still made and recorded
    gt = read_ground_truth(path)
    assert [c["keypoint"] for c in gt.contacts] == ["hold"]


def test_forearm_reaches_out_of_the_image_and_across_the_object(recorded):
    path = recorded("arm_across")
    masks = [m for _, m in read_hand_masks(path)]
    with_arm = [m for m in masks if (m == MASK_VALUES["sleeve"]).any() or (m == MASK_VALUES["forearm"]).any()]
    assert len(with_arm) >= 8
    assert all(_border(m) for m in with_arm)
    # the arm comes from the camera's side: between the camera and the object it hides part of it
    scene = TaskScene(SCENES["banana"], "demo", conditions=PRESETS["arm_across"])
    states = scene.timeline(2, 10)
    hidden = 0
    for st in states:
        if st.hand is None:
            continue
        surfaces = scene.surfaces(st)
        r = render_rgbd(surfaces, INTR, st.camera)
        no_arm = [s for s in surfaces if s.name not in ("forearm", "sleeve")]
        r0 = render_rgbd(no_arm, INTR, st.camera)
        obj = [k for k, s in enumerate(no_arm) if s.name == "banana"][0]
        hidden = max(hidden, int(((r0.surface_ids == obj) & (hand_mask(surfaces, r.surface_ids) > 0)
                                  & (hand_mask(no_arm, r0.surface_ids) == 0)).sum()))
    assert hidden > 30
    # the bare forearm (the "forearm" preset, from beyond the object) also leaves the image
    bare = TaskScene(SCENES["banana"], "demo", conditions=PRESETS["forearm"])
    st = _hand_state(bare, bare.timeline(2, 10), 1)
    surfaces = bare.surfaces(st)
    m = hand_mask(surfaces, render_rgbd(surfaces, INTR, st.camera).surface_ids)
    assert (m == MASK_VALUES["forearm"]).sum() > 300 and _border(m == MASK_VALUES["forearm"])
    # shaded underside: the arm's pixels span from lit to the ambient floor
    st = _hand_state(scene, states, 1)
    surfaces = scene.surfaces(st)
    r = render_rgbd(surfaces, INTR, st.camera)
    arm = hand_mask(surfaces, r.surface_ids) == MASK_VALUES["sleeve"]
    v = r.color[arm].astype(float).mean(1)
    assert np.percentile(v, 95) > 1.4 * np.percentile(v, 5)


@lru_cache(maxsize=None)
def _reference_timeline(task_name):
    return TaskScene(SCENES[task_name], "demo").timeline(3, 10)


def _reference_contacts(task_name):
    return [(s.contact[0], s.contact[1], tuple(s.contact[2])) for s in _reference_timeline(task_name)
            if s.contact is not None]


def _reference_final_poses(task_name):
    return _reference_timeline(task_name)[-1].object_poses


@pytest.mark.parametrize("name", [n for n in PRESETS if n != "default"])
def test_ground_truth_contacts_stay_true_under_every_preset(name):
    """Same contacts at the same frames and object points as the default; the fingertip touches them."""
    task = SCENES["peel_banana"]  # two steps, the first moves the banana
    scene = TaskScene(task, "demo", conditions=PRESETS[name])
    states = scene.timeline(3, 10)
    contacts = [(s.contact[0], s.contact[1], tuple(s.contact[2])) for s in states if s.contact is not None]
    assert contacts == _reference_contacts(task.name)
    final = {n: T for n, T in states[-1].object_poses.items()}
    for n, T in final.items():
        np.testing.assert_allclose(T, _reference_final_poses(task.name)[n], atol=1e-12)
    for s in states:
        if s.contact is None:
            continue
        obj, _, p = s.contact
        p_world = transform(s.object_poses[obj], p[None])[0]
        assert abs(np.linalg.norm(s.hand[:3, 3] - p_world) - handmod.FINGERTIP_RADIUS) < 1e-9
        assert np.allclose(transform(inverse(s.object_poses[obj]), p_world[None])[0], p)


def test_real_like_combines_them(recorded):
    path = recorded("real_like", scan_frames=4)
    rec, gt, masks = read_recording(path), read_ground_truth(path), dict(read_hand_masks(path))
    assert all(f.camera_pose is None for f in rec.frames)
    poses = np.array([T for _, T in gt.camera_poses])
    assert np.all(poses == poses[0])
    hand = [f for f in rec.frames if masks[f.stamp_ns].any()]
    assert hand and all(_border(masks[f.stamp_ns]) for f in hand)  # the forearm always reaches out of view
    pix = np.concatenate([f.color[masks[f.stamp_ns] == MASK_VALUES["hand"]] for f in hand])
    r, g, _ = _chromaticity(pix)
    assert 0.27 <= r <= 0.36 and 0.33 <= g <= 0.36, (r, g)
    assert np.mean([f.color.mean() for f in rec.frames]) < 40  # dim, black cloth
    assert len(gt.contacts) == 1


def test_record_condition_overrides_and_unknown_names(tmp_path):
    n = record_condition(tmp_path / "x.mcap", "fixed_camera", scan_frames=2, width=160, height=120,
                         camera_elevation=35.0, hand_mask=False)
    rec = read_recording(tmp_path / "x.mcap")
    assert len(rec.frames) == n and rec.frames[0].color.shape == (120, 160, 3)
    assert read_hand_masks(tmp_path / "x.mcap") == []
    with pytest.raises(KeyError):
        record_condition(tmp_path / "y.mcap", "no_such_preset")
    with pytest.raises(KeyError):
        Conditions(skin="green").skin_albedo()
    assert replace(PRESETS["real_like"], fixed_camera=False).fixed_camera is False
