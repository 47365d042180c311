"""`demo2robot execute --dry-run` on the six task recipes from the bundled recordings: the logged command
streams respect every limit, and the transferred keypoints land on the right semantic group of the
synthetic targets."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from demo2robot.evaluation.execution import check_keypoints
from demo2robot.io.recording import read_json_topic
from demo2robot.recipes.schema import load_recipe
from demo2robot.robot.calibration import load_calibration
from demo2robot.robot.planner import arm_setup
from helpers import assert_one_line_error, run_cli

ROOT = Path(__file__).resolve().parents[1]
FAST = ["peel_banana", "point_object_parts_with_pen"]  # the pen's dry run is in test_execute_pen.py
SLOW = ["flower_arrangement", "place_shoes", "decorate_christmas_tree", "pull_out_carrot"]




_runs: dict[str, dict] = {}


def dry_run(task: str, tmp: Path) -> dict:
    if task not in _runs:
        log = tmp / task / "run.mcap"
        proc = run_cli("execute", ROOT / "recipes" / f"{task}.yaml", "--dry-run", "--log", log, "--json")
        assert proc.returncode == 0, proc.stderr
        _runs[task] = json.loads(proc.stdout)
    return _runs[task]


def semantic_hits(task: str, summary: dict) -> list[bool]:
    checks = check_keypoints(task, ROOT / "recordings" / f"{task}_target.mcap", summary["keypoints"])
    recipe = load_recipe(ROOT / "recipes" / f"{task}.yaml")
    for kp in summary["keypoints"]:
        assert recipe.steps[[s.name for s in recipe.steps].index(kp["step"])].contact == kp["contact"]
        # every candidate map's measures at the keypoint, the descriptor rank among them
        assert set(kp["descriptor_rank"]) == set(kp["local_distortion"]) == set(kp["vote_spread"])
        assert all(0.0 <= r <= 1.0 for r in kp["descriptor_rank"].values())
    return [c.hit for c in checks]


def check_streams(task: str, summary: dict) -> None:
    """Read the log back: one command per control period, inside every limit of its arm."""
    recipe = load_recipe(ROOT / "recipes" / f"{task}.yaml")
    cal = load_calibration(recipe.path(recipe.calibration))
    for arm, report in summary["arms"].items():
        setup = arm_setup(arm, cal)
        msgs = read_json_topic(summary["log"], f"/{arm}/joint_command")
        assert len(msgs) == report["samples"] > 0
        t = np.array([m[0] for m in msgs]) / 1e9
        q = np.array([m[1]["positions"] for m in msgs])
        qd = np.array([m[1]["velocities"] for m in msgs])
        period = 1.0 / setup.cal.rate_hz
        dt = np.diff(t)
        assert np.all(dt > 0) and np.all(np.isclose(dt[dt < 2 * period], period, atol=1e-6))
        lim = setup.limits
        assert np.all(q >= lim.lower - 1e-9) and np.all(q <= lim.upper + 1e-9)
        assert np.all(np.abs(qd) <= lim.velocity * 1.001 + 1e-9)
        contiguous = np.isclose(dt, period, atol=1e-6)
        acc = np.diff(qd, axis=0) / period
        assert np.all(np.abs(acc[contiguous]) <= lim.acceleration * 1.05 + 1e-6)
        # the tool stays in the workspace box and above the table
        lo, hi = np.array(cal.workspace.lo), np.array(cal.workspace.hi)
        for k in range(0, len(q), 25):
            tool = setup.tcp_in_world(q[k])[:3, 3]
            flange = (setup.T_world_base @ setup.robot.fk(q[k]))[:3, 3]
            assert np.all(flange >= lo - 0.3) and np.all(flange <= hi + 0.3)
            assert tool[2] > cal.table_z - 1e-3


def test_dry_run_peel(tmp_path_factory):
    check_dry_run("peel_banana", tmp_path_factory)


def test_the_peel_recipe_in_physics_holds_the_banana_in_the_a1_while_the_ur5_pulls(tmp_path):
    """Issue 14's test, here beside the peel dry run: it reuses that run's cached demo, scan and match."""
    from test_foxglove import foxglove_problems
    log = tmp_path / "physics.mcap"
    proc = run_cli("execute", ROOT / "recipes" / "peel_banana.yaml", "--sim", "physics", "--log", log, "--json")
    assert proc.returncode in (0, 3), proc.stderr  # 3: a criterion failed (reported, not an error)
    physics = json.loads(proc.stdout)["physics"]
    assert physics["objects"] == "ground truth" and physics["aborted"] is None
    held = next(c for c in physics["criteria"] if c["criterion"].startswith("held_by"))
    assert held["ok"] is True, held
    ur5 = [g for g in physics["gripper"] if g["arm"] == "ur5" and g["step"] == "peel"]
    assert ur5 and ur5[0]["holding"] is not None  # the UR5 closed on the banana while the A1 held it
    assert [t["object"] for t in physics["tears"]] == ["banana"]  # pulled along it, the stem tore off
    assert physics["realtime_factor"] > 1
    assert foxglove_problems(log) == []
    assert read_json_topic(log, "/physics/success")[0][1]["criteria"]


def check_dry_run(task: str, tmp_path_factory) -> None:
    """A fast recipe's dry run: limits, picture, grasps, arms and what Foxglove needs (the pen's in test_execute_pen.py)."""
    summary = dry_run(task, tmp_path_factory.mktemp(task))
    check_streams(task, summary)
    assert Path(summary["picture"]).is_file()
    assert all(r["peak_velocity_fraction"] <= 1.0 for r in summary["arms"].values())
    assert len(summary["grasps"]) == len(load_recipe(ROOT / "recipes" / f"{task}.yaml").steps)
    if task == "peel_banana":
        assert set(summary["arms"]) == {"a1", "ur5"}  # the paper's dual-arm set-up
        assert summary["arms"]["ur5"]["rate_hz"] == 125 and summary["arms"]["a1"]["rate_hz"] == 200
    # what Foxglove needs: schemas with properties, every mesh placed from `world`, dates not 1970,
    # and a layout with a plot per arm
    from test_foxglove import foxglove_problems
    assert foxglove_problems(Path(summary["log"])) == []
    stamps = [m[0] for m in read_json_topic(summary["log"], f"/{next(iter(summary['arms']))}/joint_command")]
    assert min(stamps) > 1.6e18  # ns since 1970: after 2020
    layout = json.loads(Path(summary["layout"]).read_text())
    plotted = {p["value"] for c in layout["configById"].values() for p in c.get("paths", [])}
    for arm in summary["arms"]:
        assert f"/{arm}/joint_command.positions[0]" in plotted and f"/{arm}/gripper.width" in plotted
    assert layout["configById"]["3D!scene"]["followTf"] == summary["frame"]


@pytest.mark.slow
@pytest.mark.parametrize("task", SLOW)
def test_dry_run_slow(task, tmp_path_factory):
    summary = dry_run(task, tmp_path_factory.mktemp(task))
    check_streams(task, summary)


def test_transferred_keypoints_land_in_the_right_semantic_group(tmp_path_factory):
    """The issue's goal: 90% of keypoints. Over all six recipes (benchmarks/RESULTS.md) 9 of 10 as
    shipped, 45 of 50 over perturbed repeats: only the ornament's loop is taken on the cap (its
    contact is estimated 1 mm from the cap's surface). The recipes run by default (peel: 2, pen: 3)
    were right in every repeat, so they are held to the goal here; all ten in the next test. With 5
    keypoints 90 % means every one, so each recipe is checked in its own file (the pen's in
    test_execute_pen.py), and the two files run side by side under xdist."""
    hits = semantic_hits("peel_banana", dry_run("peel_banana", tmp_path_factory.mktemp("peel_banana")))
    assert all(hits), hits


@pytest.mark.slow
def test_all_recipes_keypoints_at_the_goal(tmp_path_factory):
    """All ten keypoints: 9 of 10 as shipped, the issue's 90 %."""
    hits = []
    for task in FAST + SLOW:
        hits += semantic_hits(task, dry_run(task, tmp_path_factory.mktemp(task)))
    assert sum(hits) >= 9, hits


def _recipe(tmp_path: Path, edit, task: str = "place_shoes") -> Path:
    data = yaml.safe_load((ROOT / "recipes" / f"{task}.yaml").read_text())
    for key in ("demo", "target", "calibration"):
        data[key] = str((ROOT / "recipes" / data[key]).resolve())
    edit(data)
    path = tmp_path / "recipe.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_bad_recipes_fail_cleanly(tmp_path):
    unknown = _recipe(tmp_path, lambda d: d["steps"][0].update(speed="fast"))
    assert_one_line_error(run_cli("execute", unknown, "--dry-run"), "recipe.yaml", "step 'pick_heel'.speed: unknown key")

    def misspell(d):  # the mistakes users make, all reported at once, each with its line and its fix
        d["calibraton"] = d.pop("calibration")
        d["steps"][0]["gripper_afer"] = d["steps"][0].pop("gripper_after", "close")
    proc = run_cli("execute", _recipe(tmp_path, misspell), "--dry-run")
    assert_one_line_error(proc, "calibraton: unknown key (did you mean 'calibration'?)",
                          "step 'pick_heel'.gripper_afer: unknown key (did you mean 'gripper_after'?)")
    assert "line " in proc.stderr and "missing" not in proc.stderr  # the misspelling explains the missing key
    bad_yaml = tmp_path / "indent.yaml"
    bad_yaml.write_text("task: x\nsteps:\n  - name: a\n - name: b\n")
    assert_one_line_error(run_cli("execute", bad_yaml, "--dry-run"), "indent.yaml", "not valid YAML (line 4")
    missing = _recipe(tmp_path, lambda d: d.update(demo="/nowhere/demo.mcap"))
    assert_one_line_error(run_cli("execute", missing, "--dry-run"), "demo file", "does not exist")
    assert_one_line_error(run_cli("execute", tmp_path / "none.yaml", "--dry-run"), "no such recipe")
    real = _recipe(tmp_path, lambda d: None)
    assert_one_line_error(run_cli("execute", real), "--arm ur5=ADDRESS")
    # a step that would open the fingers on what an earlier step of its arm still holds
    regrasp = _recipe(tmp_path, lambda d: d["steps"][1].update(gripper_after="close"), "point_object_parts_with_pen")
    assert_one_line_error(run_cli("execute", regrasp, "--dry-run"), "step 'poke_back'",
                          "still holds what step 'grasp_pen' closed on", "release: true")


def test_unreachable_waypoint_refuses_the_plan(tmp_path):
    # peel_banana: its demo, scan and matching are in the stage cache from test_dry_run_peel (100 s otherwise)
    far = _recipe(tmp_path, lambda d: d["steps"][0].update(moves=[{"offset": [0.0, 1.5, 0.3]}]), "peel_banana")
    log = tmp_path / "run.mcap"
    proc = run_cli("execute", far, "--dry-run", "--log", log)
    assert_one_line_error(proc, "plan refused", "step 'hold_base'")
    assert not log.exists()


def test_a_grasp_search_tries_a_pinch_before_a_wider_radius(monkeypatch):
    """A thing too low for the default contact depth (a lying banana's stem) is pinched at the
    keypoint before the sampler looks farther from it."""
    from types import SimpleNamespace

    from demo2robot.grasping.gripper import GripperModel
    from demo2robot.recipes import executor
    from demo2robot.robot.safety import PlanRejected
    asked = []

    def posed(pairs, gripper, config):
        asked.append((config.radius, config.contact_depth))
        return []

    surfaces, sampled_on = [], []

    def closed(mesh, table_z, reach):
        surfaces.append((mesh, table_z, reach))
        return "closed scan"

    monkeypatch.setattr(executor, "grasp_surface", closed)
    monkeypatch.setattr(executor, "antipodal_pairs", lambda mesh, *a: sampled_on.append(mesh))
    monkeypatch.setattr(executor, "posed_grasps", posed)
    step = load_recipe(ROOT / "recipes" / "peel_banana.yaml").steps[1]
    setup = SimpleNamespace(cal=SimpleNamespace(gripper=GripperModel()))
    with pytest.raises(PlanRejected, match="no force-closure grasp"):
        executor._plan_step(step, setup, None, "scan", np.array([0.4, 0.0, 0.01]), SimpleNamespace(table_z=0.0), None, 0, 0.0)
    # the pairs come from the scan closed down to the table, to the pads' length, once per step
    assert surfaces == [("scan", 0.0, GripperModel().finger_depth)] and set(sampled_on) == {"closed scan"}
    pinch = executor.PINCH_DEPTH
    assert asked == [(0.02, None), (0.02, pinch), (0.03, None), (0.03, pinch), (0.045, None), (0.045, pinch)]
    asked.clear()  # a gripper whose contacts already sit within 2 mm of its tips gets no second pass
    setup.cal.gripper = GripperModel(tip_overshoot=0.001)
    with pytest.raises(PlanRejected):
        executor._plan_step(step, setup, None, "scan", np.array([0.4, 0.0, 0.01]), SimpleNamespace(table_z=0.0), None, 0, 0.0)
    assert asked == [(0.02, None), (0.03, None), (0.045, None)]


def test_a_poke_tries_other_rolls_about_the_tool_axis(monkeypatch):
    """A poke fixes only the tip and the approach axis: when one roll needs an IK branch change on the
    approach (a CI run refused the pen recipe so), the next roll is planned instead."""
    from types import SimpleNamespace

    from demo2robot.recipes import executor
    from demo2robot.robot.safety import PlanRejected
    tried = []

    def motion(step, setup, q0, T_goal, grasp, keypoint, t_index, start, via=None, branch=0, origins=None):
        tried.append(T_goal)
        if len(tried) == 1:
            raise PlanRejected("plan refused: arm ur5, step 'poke': approach needs a 180 deg joint jump")
        return SimpleNamespace(trajectory=None, touch_from=0.0)

    monkeypatch.setattr(executor, "_motion", motion)
    monkeypatch.setattr(executor, "check_trajectory", lambda *a, **k: None)
    monkeypatch.setattr(executor, "check_scene", lambda *a, **k: None)
    step = load_recipe(ROOT / "recipes" / "point_object_parts_with_pen.yaml").steps[1]
    assert step.action == "poke"
    setup = SimpleNamespace(robot=None, limits=None, T_world_base=None, T_flange_tcp=None,
                            cal=SimpleNamespace(limits=SimpleNamespace(tcp_speed=0.25)))
    executor._plan_step(step, setup, None, None, np.array([0.4, 0.0, 0.1]), SimpleNamespace(table_z=0.0), None, 0, 0.0)
    assert len(tried) == 2
    first, second = tried
    np.testing.assert_allclose(first[:3, 2], second[:3, 2])  # same approach axis
    np.testing.assert_allclose(first[:3, 3], second[:3, 3])  # same tip position
    assert abs(first[:3, 0] @ second[:3, 0]) < 0.5  # turned about it


def test_a_held_tool_pokes_with_its_far_end_turned_along_the_approach():
    """tool: held: a pen taken from the table lies across the fingers, so its tip is beside them: the
    tip is the held object's point farthest from the TCP, and the poke turns it to point along the
    approach (before, tool_length put it below the TCP and physics left it 2.4 cm short)."""
    import pydantic

    from demo2robot.geometry.mesh import Mesh
    from demo2robot.geometry.rigid import make_T, transform
    from demo2robot.perception.scan import Scan
    from demo2robot.recipes.executor import held_tool, tool_pose, tool_tip
    from demo2robot.recipes.schema import Step
    from demo2robot.robot.obstacles import Carried, SceneState
    from demo2robot.robot.safety import PlanRejected
    # a pen 12 cm long lying along the TCP's y axis (across the closing axis x), held 2 cm from its back
    pen = Mesh(np.array([[0.0, y, z] for y in np.linspace(-0.02, 0.10, 13) for z in (-0.004, 0.004)]),
               np.zeros((0, 3), np.int64))
    T_world_tcp = make_T(np.diag([1.0, -1.0, -1.0]), np.array([0.3, 0.1, 0.2]))  # pointing down, as grasped
    world_pen = Mesh(transform(T_world_tcp, pen.vertices), pen.faces)
    held = Carried(None, 0, np.linalg.inv(T_world_tcp))  # the pen has not moved since the scan
    # in a plan: the arm's held object from the scene state, or a one-line refusal when it holds nothing
    step = Step(name="poke", arm="ur5", action="poke", contact=1, tool="held")
    scene, scan = SceneState([None]), Scan("t", "world", [world_pen], [np.eye(4)], np.zeros(3))
    with pytest.raises(PlanRejected, match="step 'poke': tool: held, but arm ur5 holds nothing"):
        held_tool(step, scene, scan)
    scene.held["ur5"] = held
    tip = tool_tip(held_tool(step, scene, scan))
    np.testing.assert_allclose(np.abs(tip), [0.0, 0.10, 0.004], atol=1e-12)
    keypoint, approach = np.array([0.45, -0.05, 0.06]), np.array([0.0, 0.0, -1.0])
    poses = [tool_pose(keypoint, approach, tip, deg) for deg in (0.0, 90.0)]
    for T in poses:
        np.testing.assert_allclose(transform(T, tip[None])[0], keypoint, atol=1e-12)  # the tip on the part
        np.testing.assert_allclose(T[:3, :3] @ tip / np.linalg.norm(tip), approach, atol=1e-12)  # pointing in
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert abs(poses[0][:3, 0] @ poses[1][:3, 0]) < 0.5  # the roll turns about the tool's axis (x is across it)
    # held as the pads left it (squared up: SceneState.step_done): the tip is the turned pen's end
    c, s15 = np.cos(np.radians(15.0)), np.sin(np.radians(15.0))
    turn = make_T(np.array([[c, -s15, 0.0], [s15, c, 0.0], [0.0, 0.0, 1.0]]))
    scene.held["ur5"] = Carried(None, 0, turn @ held.T_tcp_object)
    np.testing.assert_allclose(tool_tip(held_tool(step, scene, scan)), turn[:3, :3] @ tip, atol=1e-12)
    scene.held["ur5"] = held
    assert held_tool(step.model_copy(update={"tool": "length"}), scene, scan) is None
    with pytest.raises(pydantic.ValidationError, match="tool_length is for tool: length"):
        Step(name="poke", arm="ur5", action="poke", contact=1, tool="held", tool_length=0.05)
    with pytest.raises(pydantic.ValidationError, match="tool: held is for action: poke"):
        Step(name="grasp", arm="ur5", contact=0, tool="held")


def test_auto_never_targets_what_the_steps_own_arm_holds():
    """The pen task's target has two pens: a poke whose size match is the pen in the fingers takes the
    other (a bench trial poked the held pen with itself)."""
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.perception.scan import Scan
    from demo2robot.recipes.executor import choose_target

    def rod(length):
        return Mesh(np.array([[0.0, 0.0, 0.0], [length, 0.0, 0.0], [0.0, 0.01, 0.0]]), np.array([[0, 1, 2]]))
    scan = Scan("t", "world", [rod(0.14), rod(0.15), rod(0.30)], [np.eye(4)], np.zeros(3))
    assert choose_target(scan, rod(0.14), "auto") == 0
    assert choose_target(scan, rod(0.14), "auto", held=0) == 1
    assert choose_target(scan, rod(0.14), 0, held=0) == 0  # an index the recipe names is kept
    assert choose_target(Scan("t", "world", [rod(0.14)], [np.eye(4)], np.zeros(3)), rod(0.14), "auto", held=0) == 0


def test_auto_targets_by_length_whichever_way_it_lies_one_object_per_template():
    """A pen at 45 degrees of yaw spans 10 cm of x: the bounding box's longest side took the longer pen
    for it (bench trials grasped the pen that was to be poked). Two templates never share a target."""
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.perception.scan import Scan
    from demo2robot.recipes.executor import assign_targets, choose_target, object_length

    def rod(length, yaw_deg=0.0):
        a = np.radians(yaw_deg)
        d, n = np.array([np.cos(a), np.sin(a), 0.0]), np.array([-np.sin(a), np.cos(a), 0.0])
        return Mesh(np.array([np.zeros(3), length * d, 0.01 * n]), np.array([[0, 1, 2]]))
    assert object_length(rod(0.14, 45.0)) == pytest.approx(0.14, abs=1e-3)
    scan = Scan("t", "world", [rod(0.16), rod(0.14, 45.0)], [np.eye(4)], np.zeros(3))
    assert choose_target(scan, rod(0.14), "auto") == 1
    # a kettle (20 cm) and a carrot (16 cm) against a scan where both are nearest its 17 cm object
    scan = Scan("t", "world", [rod(0.17), rod(0.30, 30.0)], [np.eye(4)], np.zeros(3))
    assert [choose_target(scan, rod(x), "auto") for x in (0.20, 0.16)] == [0, 0]
    assigned = assign_targets(scan, {0: rod(0.20), 1: rod(0.16)})
    assert assigned == {0: 1, 1: 0}
    assert choose_target(scan, rod(0.20), "auto", assigned=assigned[0]) == 1
    assert choose_target(scan, rod(0.20), "auto", held=1, assigned=1) == 0  # never what the arm holds
    assert assign_targets(scan, {0: rod(0.30)}, taken={1}) == {0: 0}  # not what a step names by index
    assert assign_targets(Scan("t", "world", [rod(0.17)], [np.eye(4)], np.zeros(3)), {0: rod(0.2), 1: rod(0.1)}) == {}


def test_a_collision_on_the_way_tries_detours_then_other_ik_branches(monkeypatch):
    """place_shoes: every grasp's nearest pre-grasp IK solution swept the forearm through a scanned box
    (8.6 mm deep, found when scanned objects became obstacles); another branch goes over it."""
    from types import SimpleNamespace

    from demo2robot.recipes import executor
    from demo2robot.robot.safety import CollisionRejected, PlanRejected
    tried = []

    def motion(step, setup, q0, T_goal, grasp, keypoint, t_index, start, via=None, branch=0, origins=None):
        tried.append((via, branch))
        if branch == 0:
            raise CollisionRejected("plan refused: forearm_link_0 comes within 5 mm of scanned object 2")
        return SimpleNamespace(trajectory=None, touch_from=0.0)

    monkeypatch.setattr(executor, "_motion", motion)
    for name in ("check_trajectory", "check_arm_clearance", "check_scene"):
        monkeypatch.setattr(executor, name, lambda *a, **k: None)
    step = load_recipe(ROOT / "recipes" / "point_object_parts_with_pen.yaml").steps[1]
    setup = SimpleNamespace(robot=None, limits=None, T_world_base=None, T_flange_tcp=None,
                            cal=SimpleNamespace(limits=SimpleNamespace(tcp_speed=0.25)))
    executor._plan_step(step, setup, None, None, np.array([0.4, 0.0, 0.1]), SimpleNamespace(table_z=0.0), None, 0, 0.0)
    assert tried == [(None, 0), ("lift", 0), ("home", 0), (None, 1)]

    def never(*a, **k):
        raise PlanRejected("plan refused: approach needs a 180 deg joint jump")  # not a collision: no detour
    tried.clear()
    monkeypatch.setattr(executor, "_motion", lambda *a, **k: (tried.append(1), never())[1])
    with pytest.raises(PlanRejected, match="all 8 grasp candidates failed: 8 x approach needs a # deg joint jump"):
        executor._plan_step(step, setup, None, None, np.array([0.4, 0.0, 0.1]), SimpleNamespace(table_z=0.0), None, 0, 0.0)
    assert len(tried) == 8  # one try per roll


def _recipe_with_target(task: str, target: Path, cal, tmp: Path) -> Path:
    """The bundled recipe of `task` with another target recording and calibration (saved beside it)."""
    from demo2robot.robot.calibration import save_calibration
    save_calibration(cal, tmp / "cal.yaml")
    data = yaml.safe_load((ROOT / "recipes" / f"{task}.yaml").read_text())
    data.update(demo=str(ROOT / "recordings" / f"{task}_demo.mcap"), target=str(target), calibration=str(tmp / "cal.yaml"))
    recipe = tmp / "recipe.yaml"
    recipe.write_text(yaml.safe_dump(data))
    return recipe


def test_a_wrist_camera_scan_without_tf_plans_in_the_world(tmp_path_factory):
    """No /tf: the target scan comes out in camera_0 (RGB-D odometry). With the calibration's
    camera_to_flange and the flange pose recorded with each frame, execute moves it into the world,
    and the keypoints land where the /tf run puts them, in the same semantic groups."""
    from scipy.spatial.transform import Rotation

    from demo2robot.geometry.rigid import inverse, make_T
    from demo2robot.io.recording import RecordingWriter, read_recording
    from demo2robot.robot.calibration import Pose, save_calibration
    tmp = tmp_path_factory.mktemp("wrist")
    reference = dry_run("peel_banana", tmp_path_factory.mktemp("peel_banana"))
    source = read_recording(ROOT / "recordings" / "peel_banana_target.mcap")
    cal = load_calibration(ROOT / "calib" / "dual_arm.yaml")
    T_flange_camera = make_T(Rotation.from_euler("xyz", [3, -5, 90], degrees=True).as_matrix(), [0.01, 0.06, 0.04])
    T_world_base = cal.arms["ur5"].base_pose.matrix()
    target = tmp / "target_wrist.mcap"
    with RecordingWriter(target, source.metadata, source.intrinsics, color_format="png") as w:
        for f in source.frames:
            w.write_frame(f.stamp_ns, f.color, np.round(f.depth * 1000.0).astype(np.uint16))  # no /tf
            w.write_arm_pose(inverse(T_world_base) @ f.camera_pose @ inverse(T_flange_camera), f.stamp_ns)
    cal.arms["ur5"].camera_to_flange = Pose.of(T_flange_camera)
    recipe = _recipe_with_target("peel_banana", target, cal, tmp)
    proc = run_cli("execute", recipe, "--dry-run", "--log", tmp / "run.mcap", "--json")
    assert proc.returncode == 0, proc.stderr
    wrist = json.loads(proc.stdout)
    assert wrist["frame"] == "world"
    for a, b in zip(wrist["keypoints"], reference["keypoints"]):
        # the odometry scan differs from the /tf one by a few tenths of a mm (Chamfer 0.80 both), and the
        # patch transfer moves with it: 16 mm measured on the banana (18 cm) after the table model changed,
        # 30 mm along the same band since the target banana lies on its side (as physics leaves it)
        assert np.linalg.norm(np.subtract(a["position"], b["position"])) < 0.035, (a, b)
    assert semantic_hits("peel_banana", wrist) == semantic_hits("peel_banana", reference)
    # without the extrinsic the same scan is refused, naming the recording and the frames
    cal.arms["ur5"].camera_to_flange = None
    save_calibration(cal, tmp / "cal.yaml")
    assert_one_line_error(run_cli("execute", recipe, "--dry-run", "--log", tmp / "run2.mcap"),
                          "target_wrist.mcap", "camera_0", "camera_to_flange")


def test_the_fingers_open_where_the_object_is_set_down_then_the_arm_retreats():
    """A step with moves, release and retreat: the release comes at the rest after the last move, and
    the retreat follows with open fingers (it used to come after the retreat: the object was lifted
    back up and let go in the air, which the carried-object check found on pull_out_carrot)."""
    from demo2robot.recipes import executor
    from demo2robot.robot.planner import arm_setup
    step = load_recipe(ROOT / "recipes" / "place_shoes.yaml").steps[0]
    assert step.release and step.retreat > 0 and step.moves
    setup = arm_setup("ur5", load_calibration(ROOT / "calib" / "dual_arm.yaml"))
    T_goal = executor._pose_from_approach(np.array([0.0, -0.15, 0.05]), np.array([0.0, 0.0, -1.0]))
    sp = executor._motion(step, setup, np.array(setup.cal.home), T_goal, None, T_goal[:3, 3], 0, 0.0)
    release = [e for e in sp.gripper if e.release]
    assert len(release) == 1 and release[0].t < sp.trajectory.duration - 0.5
    k = int(np.searchsorted(sp.trajectory.t, release[0].t - 1e-9))
    set_down = executor._moved(T_goal, step.moves[-1])
    assert np.linalg.norm(setup.tcp_in_world(sp.trajectory.q[k])[:3, 3] - set_down[:3, 3]) < 1e-3
    end = setup.tcp_in_world(sp.trajectory.q[-1])[:3, 3]
    assert end[2] - set_down[2, 3] == pytest.approx(step.retreat, abs=1e-3)  # straight back up, after opening


def test_a_pull_away_from_the_hold_runs_level_from_the_other_steps_keypoint_whichever_way_it_lies():
    """The peel's first pull (frame: away, away_from: hold_base) goes along the banana, away from where
    the A1 holds it, for any yaw (pulled straight up, the banana turned in the A1's fingers instead of
    tearing its stem); the UR5 grasps the target where an earlier step left it."""
    import pydantic

    from demo2robot.geometry.mesh import Mesh
    from demo2robot.recipes import executor
    from demo2robot.recipes.schema import Move
    from demo2robot.robot.obstacles import SceneState, scene_obstacles
    from demo2robot.robot.safety import PlanRejected
    recipe = load_recipe(ROOT / "recipes" / "peel_banana.yaml")
    pull = recipe.steps[1].moves[0]
    assert pull.frame == "away" and pull.away_from == "hold_base"
    for yaw in (0.0, 70.0, 200.0):
        d = np.array([np.cos(np.radians(yaw)), np.sin(np.radians(yaw)), 0.0])
        hold, stem = np.array([0.1, 0.2, 0.02]), np.array([0.1, 0.2, 0.01]) + 0.15 * d
        T = executor._pose_from_approach(stem, np.array([0.0, 0.0, -1.0]))
        moved = executor._moved(T, pull, executor.away_frame(hold, stem))
        np.testing.assert_allclose(moved[:3, 3] - stem, pull.offset[0] * d, atol=1e-12)
    # through the step's motion: the TCP goes through each move's pose, pulled from the origin given
    from demo2robot.robot.planner import arm_setup
    step = recipe.steps[1].model_copy(update={"release": False, "retreat": 0.0})
    setup = arm_setup("ur5", load_calibration(ROOT / "calib" / "dual_arm.yaml"))
    stem = np.array([0.0, -0.15, 0.05])
    T_goal = executor._pose_from_approach(stem, np.array([0.0, 0.0, -1.0]))
    sp = executor._motion(step, setup, np.array(setup.cal.home), T_goal, None, stem, 0, 0.0,
                          origins={"hold_base": stem + [0.1, 0.1, 0.0]})
    along = -np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    np.testing.assert_allclose(sp.move_poses[0][:3, 3], stem + 0.03 * along, atol=1e-12)
    np.testing.assert_allclose(sp.move_poses[1][:3, 3], stem + 0.03 * along + [0, 0, 0.04], atol=1e-12)
    tcp = np.array([setup.tcp_in_world(q)[:3, 3] for q in sp.trajectory.q])
    for T in sp.move_poses:
        assert np.linalg.norm(tcp - T[:3, 3], axis=1).min() < 1e-3
    with pytest.raises(PlanRejected, match="no level direction"):
        executor.away_frame(np.zeros(3), np.array([0.0, 0.0, 0.1]))
    with pytest.raises(pydantic.ValidationError, match="frame: away needs away_from"):
        Move(offset=[0.03, 0, 0], frame="away")
    bad = recipe.model_dump(exclude={"source"})
    bad["steps"][1]["moves"][0]["away_from"] = "peel"
    with pytest.raises(pydantic.ValidationError, match="away_from 'peel' is not an earlier step"):
        type(recipe).model_validate(bad)
    # a target an earlier step carried 10 cm up: planned where it is now, its keypoint kept as scanned
    box = Mesh(np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]), np.array([[0, 1, 2], [0, 1, 3]]))
    scene = SceneState(scene_obstacles([box]))
    up = np.eye(4)
    up[2, 3] = 0.1
    scene.obstacles[0] = scene.obstacles[0].moved(up)
    now, keypoint = executor.target_now(scene, 0, box, np.array([0.05, 0.0, 0.0]))
    np.testing.assert_allclose(now.vertices, box.vertices + [0, 0, 0.1])
    np.testing.assert_allclose(keypoint, [0.05, 0.0, 0.1])


def test_the_fingers_open_fully_at_the_start_and_take_the_pre_shape_at_the_pre_grasp():
    """A grasp with a pre-shape: fully open when the step starts (the last step may have let go there
    without a retreat), then, resting at the pre-grasp, the pre-shape, then the close at the grasp."""
    from demo2robot.grasping.antipodal import Grasp
    from demo2robot.recipes import executor
    from demo2robot.robot.planner import arm_setup
    step = load_recipe(ROOT / "recipes" / "place_shoes.yaml").steps[0]
    setup = arm_setup("ur5", load_calibration(ROOT / "calib" / "dual_arm.yaml"))
    T_goal = executor._pose_from_approach(np.array([0.0, -0.15, 0.05]), np.array([0.0, 0.0, -1.0]))
    contacts = T_goal[:3, 3] + np.outer([-1, 1], 0.015 * T_goal[:3, 0])
    grasp = Grasp(T_goal, 0.03, contacts, np.zeros((2, 3)), 0.05, 0.0, 0.0, opening=0.045)
    sp = executor._motion(step, setup, np.array(setup.cal.home), T_goal, grasp, T_goal[:3, 3], 0, 0.0)
    full, pre, close = sp.gripper[:3]
    assert full.t == 0.0 and full.width == setup.cal.gripper.max_opening and not full.grasp
    assert pre.width == 0.045 and not pre.grasp and close.grasp and close.width < grasp.width
    k = int(np.searchsorted(sp.trajectory.t, pre.t - 1e-9))
    tcp = setup.tcp_in_world(sp.trajectory.q[k])[:3, 3]
    assert np.linalg.norm(tcp - (T_goal[:3, 3] - step.pregrasp * T_goal[:3, 2])) < 1e-3  # at the pre-grasp
    rest = (sp.trajectory.t >= pre.t - 1e-9) & (sp.trajectory.t <= pre.t + executor.GRIPPER_SECONDS - 1e-3)
    assert np.abs(sp.trajectory.qd[rest]).max() < 1e-9  # and resting while the fingers move
    plain = executor._motion(step, setup, np.array(setup.cal.home), T_goal,
                             Grasp(T_goal, 0.03, contacts, np.zeros((2, 3)), 0.05, 0.0, 0.0), T_goal[:3, 3], 0, 0.0)
    assert [e.width for e in plain.gripper[:1]] == [setup.cal.gripper.max_opening] and not plain.gripper[1].release
    assert len(plain.gripper) == len(sp.gripper) - 1  # no pre-shape: the fingers stay fully open


def test_a_second_dry_run_reuses_perception_and_matching(tmp_path_factory):
    """The edit loop: the same recipe again (here unchanged; a move's edit changes no stage input)
    takes the processed demo, the scan and the maps from the stage cache, and plans the same."""
    first = dry_run("peel_banana", tmp_path_factory.mktemp("peel_banana"))
    log = tmp_path_factory.mktemp("again") / "run.mcap"
    proc = run_cli("execute", ROOT / "recipes" / "peel_banana.yaml", "--dry-run", "--log", log, "--json")
    assert proc.returncode == 0, proc.stderr
    for stage in ("demo: reused", "scan: reused", "matching template 0 -> target object 0: reused"):
        assert stage in proc.stderr, proc.stderr
    assert json.loads(proc.stdout)["keypoints"] == first["keypoints"]


def test_the_stage_cache_misses_on_any_change_of_input_settings_or_code(tmp_path, monkeypatch):
    from demo2robot.recipes import stage_cache
    monkeypatch.setenv("DEMO2ROBOT_CACHE", str(tmp_path / "cache"))
    rec = tmp_path / "r.bin"
    rec.write_bytes(b"frames")
    calls = []

    def compute():
        calls.append(1)
        return {"n": len(calls)}
    assert stage_cache.cached_stage("demo", [rec], "cfg", compute) == ({"n": 1}, False)
    assert stage_cache.cached_stage("demo", [rec], "cfg", compute) == ({"n": 1}, True)
    assert stage_cache.cached_stage("demo", [rec], "other cfg", compute)[1] is False
    rec.write_bytes(b"frames!")
    assert stage_cache.cached_stage("demo", [rec], "cfg", compute)[1] is False
    assert stage_cache.cached_stage("match", [np.zeros(3)], "cfg", compute)[1] is False
    assert stage_cache.cached_stage("match", [np.zeros(3)], "cfg", compute)[1] is True
    monkeypatch.setattr(stage_cache, "_code_hash", lambda kind: "edited code")
    assert stage_cache.cached_stage("match", [np.zeros(3)], "cfg", compute)[1] is False
    monkeypatch.setenv("DEMO2ROBOT_CACHE", "off")
    assert stage_cache.cached_stage("demo", [rec], "cfg", compute)[1] is False


def test_the_code_hash_reads_sources_not_the_bytecode_beside_them(tmp_path, monkeypatch):
    """A module imported for the first time writes its .pyc: the next process must find the entry."""
    import hashlib

    from demo2robot.recipes import stage_cache

    def digest(folder):
        h = hashlib.sha256()
        stage_cache._hash_path(h, folder)
        return h.hexdigest()
    pkg = tmp_path / "matching"
    pkg.mkdir()
    (pkg / "fmap.py").write_text("x = 1\n")
    before = digest(pkg)
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "fmap.cpython-311.pyc").write_bytes(b"bytecode")
    assert digest(pkg) == before
    (pkg / "sourceless.pyc").write_bytes(b"bytecode")  # imported as a module: it counts
    assert digest(pkg) != before
    (pkg / "sourceless.pyc").unlink()
    (pkg / "fmap.py").write_text("x = 2\n")
    assert digest(pkg) != before
    (pkg / "fmap.py").write_text("x = 1\n")
    (pkg / "weights.pt").write_bytes(b"checkpoint")  # data files beside the code still count
    assert digest(pkg) != before


def test_a_stage_computed_by_two_at_once_is_computed_once(tmp_path, monkeypatch):
    """Parallel bench trials on one demo: the second waits for the first's entry (the lock is a
    flock per open file, so two threads contend as two processes do)."""
    import threading
    import time as _time

    from demo2robot.recipes import stage_cache
    monkeypatch.setenv("DEMO2ROBOT_CACHE", str(tmp_path / "cache"))
    calls, results = [], []

    def compute():
        calls.append(1)
        _time.sleep(0.5)
        return {"n": len(calls)}

    def worker():
        results.append(stage_cache.cached_stage("demo", [np.zeros(3)], "cfg", compute))
    threads = [threading.Thread(target=worker) for _ in range(2)]
    for t in threads:
        t.start()
        _time.sleep(0.05)
    for t in threads:
        t.join()
    assert len(calls) == 1
    assert sorted(r[1] for r in results) == [False, True] and all(r[0] == {"n": 1} for r in results)


def test_a_recipe_can_name_a_processed_demo_folder_and_a_scanned_mesh(tmp_path_factory):
    """demo: the folder `demo` wrote, target: the PLY `scan` wrote (its header names its frame): no
    perception runs, and the plan puts the keypoints where the recordings put them. A mesh without a
    frame is refused."""
    from demo2robot.io.meshes import save_mesh
    from demo2robot.io.recording import read_recording
    from demo2robot.perception.frames import PerceptionConfig
    from demo2robot.perception.outputs import write_demo, write_scan
    from demo2robot.recipes.stage_cache import cached_stage
    reference = dry_run("peel_banana", tmp_path_factory.mktemp("peel_banana"))  # fills the stage cache
    tmp = tmp_path_factory.mktemp("processed")
    demo_rec, target_rec = ROOT / "recordings" / "peel_banana_demo.mcap", ROOT / "recordings" / "peel_banana_target.mcap"

    def not_cached():
        raise AssertionError("the dry run above keeps this stage")
    demo, _ = cached_stage("demo", [demo_rec], PerceptionConfig(), not_cached)
    (scan, _), _ = cached_stage("scan", [target_rec], PerceptionConfig(), not_cached)
    # the bundled peel demo has no warning of its own since stop 38 (its first touch is seen in 9
    # frames): the folder's report carries one more, which must travel into the run
    own = list(demo.report.warnings)
    demo = replace(demo, report=replace(demo.report, warnings=own + ["a warning the test added to the folder"]))
    write_demo(demo, tmp / "demo", read_recording(demo_rec, max_frames=1).intrinsics)
    write_scan(scan, tmp / "target.ply", all_objects=False)
    data = yaml.safe_load((ROOT / "recipes" / "peel_banana.yaml").read_text())
    data.update(demo=str(tmp / "demo"), target=str(tmp / "target.ply"), calibration=str(ROOT / "calib" / "dual_arm.yaml"))
    recipe = tmp / "recipe.yaml"
    recipe.write_text(yaml.safe_dump(data))
    proc = run_cli("execute", recipe, "--dry-run", "--log", tmp / "run.mcap", "--json")
    assert proc.returncode == 0, proc.stderr
    assert "the processed demo folder" in proc.stderr and "the target mesh target.ply in frame 'world'" in proc.stderr
    summary = json.loads(proc.stdout)
    for a, b in zip(summary["keypoints"], reference["keypoints"]):
        # the PLY keeps float32 vertices: the hold keypoint's medoid moves within its band (the target
        # banana lies on its side, the band wraps round it): 15 mm on 2026-12-15, 23.8 mm with the
        # packages a fresh set-up took on 2026-12-17; the semantic check below is the strict one
        assert np.linalg.norm(np.subtract(a["position"], b["position"])) < 0.03, (a, b)
    assert semantic_hits("peel_banana", summary) == semantic_hits("peel_banana", reference)
    # the demo's warnings travel with its folder into the run: stderr and the summary
    assert summary["warnings"] == [f"demo: {w}" for w in demo.report.warnings]
    assert reference["warnings"][:len(own)] == [f"demo: {w}" for w in own]
    assert "WARNING: demo: a warning the test added to the folder" in proc.stderr
    save_mesh(scan.target, tmp / "bare.ply")  # no frame in its header
    data["target"] = str(tmp / "bare.ply")
    recipe.write_text(yaml.safe_dump(data))
    assert_one_line_error(run_cli("execute", recipe, "--dry-run", "--log", tmp / "run2.mcap"), "bare.ply",
                          "names no coordinate frame")
