"""`execute --sim physics`: the checked plan's commands, exactly as they would go to the real arms
(recipes/run.py's order: read states, move to the start, stream, grippers at the dwells), drive MuJoCo
arms in a scene with the objects as free bodies; then the recipe's success criteria are checked.

The objects are the target recording's ground truth when it has one (an evaluation: perception and
matching errors become failures), else the scanned meshes (a preview of a real recording)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.physics.criteria import CriterionResult, evaluate, name_problems
from demo2robot.physics.scene import PhysicsObject, TearSpec, torn_name
from demo2robot.physics.world import History, World

SETTLE_S = 0.3  # s the objects settle on the table before the first command
LOG_PERIOD = 0.05  # s between logged object poses


@dataclass
class PhysicsOutcome:
    source: str  # "ground truth" or "scanned meshes"
    objects: list[PhysicsObject]
    results: list[CriterionResult]
    aborted: str | None
    history: History
    sim_seconds: float
    step_seconds: float  # wall time spent stepping the physics
    picture: Path | None = None

    @property
    def success(self) -> bool:
        return self.aborted is None and all(r.ok is not False for r in self.results)

    @property
    def realtime_factor(self) -> float:
        return self.sim_seconds / max(self.step_seconds, 1e-9)

    def as_dict(self) -> dict:
        return {"success": self.success, "objects": self.source, "aborted": self.aborted,
                "criteria": [{"criterion": r.criterion, "ok": r.ok, "detail": r.detail} for r in self.results],
                "picture": str(self.picture) if self.picture else None,
                "sim_seconds": round(self.sim_seconds, 3), "realtime_factor": round(self.realtime_factor, 1),
                "collisions": [{"t": round(c.t, 3), "between": [c.first, c.second], "force_n": round(c.force, 1)}
                               for c in self.history.collisions[:20]],
                "tears": [{"t": round(t, 3), "object": name, "force_n": round(f, 1)} for t, name, f in self.history.tears],
                "gripper": [{"arm": g.arm, "step": g.step, "t": round(g.t, 3), "width": round(g.width, 4),
                             "reached": round(g.reached, 4), "holding": g.holding} for g in self.history.gripper]}


def ground_truth_objects(target: Path, recipe=None) -> list[PhysicsObject] | None:
    """The true objects at their first poses, when the target is a synthetic recording; else None.
    The recipe's `physics: tear:` entries make their parts tearable."""
    from demo2robot.io.recording import read_ground_truth
    if not (target.is_file() and target.suffix.lower() == ".mcap"):
        return None
    gt = read_ground_truth(target)
    if not gt.objects:
        return None
    tears = {t.object: TearSpec(tuple(t.parts), t.force) for t in (recipe.physics.tear if recipe else [])}
    return [PhysicsObject(name, o.category, o.vertices, o.faces, gt.object_poses[name][0][1], o.labels,
                          tuple(o.group_names), o.colors, tears.get(name)) for name, o in gt.objects.items()]


def scanned_objects(scan) -> list[PhysicsObject]:
    """The scan's meshes as objects named object_K (scan order), each frame at its footprint's centre."""
    out = []
    for k, m in enumerate(scan.objects):
        c = np.array([*np.median(m.vertices[:, :2], axis=0), m.vertices[:, 2].min()])
        T = np.eye(4)
        T[:3, 3] = c
        out.append(PhysicsObject(f"object_{k}", "scanned", m.vertices - c, m.faces, T, colors=m.vertex_colors))
    return out


def check_names(recipe, objects: list[PhysicsObject]) -> None:
    problems = name_problems(recipe, objects)
    if problems:
        raise InputError(recipe.source, "; ".join(problems))


def run_physics(plan, cal, target: Path, log_path: Path | None, start_ns: int = 0,
                strip: Path | None = None) -> PhysicsOutcome:
    from demo2robot.physics.arm import PhysicsArm
    from demo2robot.physics.collision import convex_parts
    from demo2robot.physics.scene import build_scene
    from demo2robot.recipes.run import RunAborted, execute_plan, prepare_run
    objects = ground_truth_objects(target, plan.recipe)
    source = "ground truth" if objects is not None else "scanned meshes"
    if objects is None:
        objects = scanned_objects(plan.scan)
    check_names(plan.recipe, objects)
    # the arms stand at home, as the dry run's simulated arms do; prepare_run plans the move to the start
    home = {name: np.asarray(setup.cal.home, float) for name, setup in plan.arms.items()}
    model, data, layout = build_scene(plan.arms, home, objects, cal.table_z, convex_parts)
    world = World(model, data, layout, objects)
    world.settle_objects(SETTLE_S)
    arms = {name: PhysicsArm(name, setup.cal, world) for name, setup in plan.arms.items()}
    start = prepare_run(plan, cal, arms)
    if start.problems:
        raise InputError(None, f"refused before any motion: {'; '.join(start.problems)}")
    outcome: dict = {}

    def finish(log, error) -> None:  # also after an abort: the log shows what happened
        world.snapshot("end")
        outcome["results"] = evaluate(plan.recipe.success, world.history, objects)
        if log is not None:
            write_physics_log(log, world, objects, outcome["results"], error, start_ns)

    aborted = None
    try:
        execute_plan(plan, arms, log_path, start, start_ns, on_close=finish)
    except RunAborted as exc:
        aborted = str(exc)
    if "results" not in outcome:
        finish(None, None)
    picture = None
    if strip is not None:
        from demo2robot.physics.render import render_strip
        centre = np.mean([o.pose[:3, 3] for o in objects], axis=0) if objects else np.zeros(3)
        picture = render_strip(model, data, world.history, centre, strip)
    return PhysicsOutcome(source, objects, outcome["results"], aborted, world.history, world.t,
                          world.step_seconds, picture)


TEAR_SCHEMA = {"type": "object", "properties": {"object": {"type": "string"}, "force_n": {"type": "number"}}}
GRIPPER_SCHEMA = {"type": "object", "properties": {
    "arm": {"type": "string"}, "step": {"type": "string"}, "width": {"type": "number"},
    "reached": {"type": "number"}, "holding": {"type": "string", "description": "'' when nothing is held"}}}
COLLISION_SCHEMA = {"type": "object", "properties": {
    "between": {"type": "array", "items": {"type": "string"}}, "force_n": {"type": "number"}}}
SUCCESS_SCHEMA = {"type": "object", "properties": {
    "success": {"type": "boolean"}, "aborted": {"type": "string"},
    "criteria": {"type": "array", "items": {"type": "object", "properties": {
        "criterion": {"type": "string"}, "ok": {"type": "string"}, "detail": {"type": "string"}}}}}}


def _logged_pieces(o: PhysicsObject) -> list[tuple[str, np.ndarray]]:
    """(body name, faces) of each body the object is simulated as: itself, or its body and torn piece."""
    if o.tear is None:
        return [(o.name, o.faces)]
    inside = o.tear_faces()
    return [(o.name, o.faces[~inside]), (torn_name(o.name), o.faces[inside])]


def write_physics_log(log, world: World, objects: list[PhysicsObject], results: list[CriterionResult],
                      error: BaseException | None, start_ns: int) -> None:
    """Simulated object meshes and poses (/physics/objects, /tf), gripper and collision events and the
    criteria's outcome, on the run log's clock (simulated time from the first command)."""
    h = world.history

    def stamp(t: float) -> int:
        return start_ns + int(round(t * 1e9))
    frame = "world"
    for o in objects:
        for name, faces in _logged_pieces(o):
            log.write_mesh("/physics/objects", name, f"sim/{name}", o.vertices, faces, o.colors, stamp(h.t[0]))
    every = max(1, int(round(LOG_PERIOD / max(h.t[1] - h.t[0], 1e-9)))) if len(h.t) > 1 else 1
    for k in range(0, len(h.t), every):
        for i, name in enumerate(h.names):
            log.write_pose("/tf", frame, f"sim/{name}", h.pose(k, i), stamp(h.t[k]))
    for t, name, force in h.tears:
        log.write_json("/physics/tears", {"object": name, "force_n": force}, stamp(t), TEAR_SCHEMA)
    for g in h.gripper:
        log.write_json("/physics/gripper", {"arm": g.arm, "step": g.step, "width": g.width, "reached": g.reached,
                                            "holding": g.holding or ""}, stamp(g.t), GRIPPER_SCHEMA)
    for c in h.collisions:
        log.write_json("/physics/collisions", {"between": [c.first, c.second], "force_n": c.force}, stamp(c.t),
                       COLLISION_SCHEMA)
    ok = error is None and all(r.ok is not False for r in results)
    log.write_json("/physics/success", {"success": ok, "aborted": "" if error is None else str(error), "criteria": [
        {"criterion": r.criterion, "ok": "unchecked" if r.ok is None else str(r.ok).lower(), "detail": r.detail}
        for r in results]}, stamp(h.t[-1]), SUCCESS_SCHEMA)
