"""Checking a recipe's success criteria against a physics run's history (pure functions of it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.physics.scene import PhysicsObject, torn_name
from demo2robot.physics.world import History
from demo2robot.recipes.success import Criterion

REST_SPEED = 0.02  # m/s: an object slower than this at the end lies still
MAX_POINTS = 400  # surface points per part or tool in the distance checks


@dataclass
class CriterionResult:
    criterion: str  # its description
    kind: str
    ok: bool | None  # None: cannot be checked in this scene (a scanned mesh has no parts)
    detail: str


def name_problems(recipe, objects: list[PhysicsObject]) -> list[str]:
    """Objects, parts and arms that the recipe's success criteria and physics tears name and the scene
    or the run lacks (one message each)."""
    by_name = {o.name: o for o in objects}
    arms = sorted({s.arm for s in recipe.steps})
    out = []
    for k, t in enumerate(recipe.physics.tear):
        o = by_name.get(t.object)
        if o is None:
            out.append(f"physics.tear[{k}]: no object {t.object!r} in the physics scene (it has {', '.join(by_name)})")
        elif o.labels is None:
            out.append(f"physics.tear[{k}]: {t.object} is a scanned mesh with no parts to tear")
        else:
            out += [f"physics.tear[{k}]: {t.object} has no part {p!r} (its parts: {', '.join(o.group_names)})"
                    for p in t.parts if p not in o.group_names]
    for k, c in enumerate(recipe.success):
        s = c.spec
        for field in ("object", "tool"):
            name = getattr(s, field, None)
            if name is not None and name not in by_name:
                out.append(f"success[{k}] ({c.kind}): no object {name!r} in the physics scene "
                           f"(it has {', '.join(by_name)})")
        part, obj = getattr(s, "part", None), by_name.get(s.object)
        if part is not None and obj is not None and obj.labels is not None and part not in obj.group_names:
            out.append(f"success[{k}] ({c.kind}): {s.object} has no part {part!r} (its parts: {', '.join(obj.group_names)})")
        for arm in c.arms():
            if arm not in arms:
                out.append(f"success[{k}] ({c.kind}): no arm {arm!r} in the run (arms: {', '.join(arms)})")
    return out


def step_window(h: History, steps: list[str]) -> tuple[float, float] | None:
    spans = [(s.t0, s.t1) for s in h.segments if s.step in steps]
    return (min(a for a, _ in spans), max(b for _, b in spans)) if spans else None


def _holding_window(h: History, arm: str, window: tuple[float, float]) -> tuple[float, float]:
    """The part of `window` from the arm's close onto an object to its next opening, where these fall in it."""
    t0, t1 = window
    closes = [g.t for g in h.gripper if g.arm == arm and g.expect_object and t0 <= g.t <= t1]
    if closes:
        t0 = closes[0]
    opens = [g.t0 for g in h.gripper if g.arm == arm and not g.expect_object and t0 < g.t0 <= t1]
    if opens:
        t1 = opens[0]
    return t0, t1


def _release_sample(h: History, name: str) -> int | None:
    """The history sample where an arm that held the object starts opening its fingers."""
    for g in h.gripper:
        if g.expect_object or g.holding is not None:
            continue
        k = int(np.searchsorted(h.t, g.t0))
        if 0 < k <= len(h.t) and h.held[k - 1].get(g.arm) == name:
            return k - 1
    return None


def _samples(h: History, window: tuple[float, float] | None) -> np.ndarray:
    t = np.asarray(h.t)
    return np.arange(len(t)) if window is None else np.flatnonzero((t >= window[0]) & (t <= window[1]))


def _part_points(obj: PhysicsObject, part: str) -> np.ndarray:
    pts = obj.vertices[obj.labels == obj.group_names.index(part)]
    return pts[:: max(1, len(pts) // MAX_POINTS)]


def evaluate(criteria: list[Criterion], h: History, objects: list[PhysicsObject]) -> list[CriterionResult]:
    index = {name: i for i, name in enumerate(h.names)}  # history columns: objects and torn pieces
    by_name = {o.name: o for o in objects}
    return [_evaluate(c, h, by_name, index) for c in criteria]


def _evaluate(c: Criterion, h: History, by_name: dict[str, PhysicsObject], index: dict[str, int]) -> CriterionResult:
    s, what = c.spec, c.describe()
    i = index[s.object]
    obj = by_name[s.object]
    z = np.array([p[i][2] for p in h.positions])

    def result(ok, detail):
        return CriterionResult(what, c.kind, None if ok is None else bool(ok), detail)

    if c.kind == "lifted":
        held = np.array([(s.arm is None and s.object in d.values()) or d.get(s.arm) == s.object for d in h.held])
        rise = float((z[held] - z[0]).max()) if held.any() else 0.0
        return result(rise >= s.by, f"rose {100 * rise:.1f} cm while held (needs {100 * s.by:.1f})"
                      if held.any() else "never held")
    if c.kind == "held_by":
        window = step_window(h, s.through)
        if window is None:
            return result(False, f"steps {', '.join(s.through)} never ran")
        window = _holding_window(h, s.arm, window)
        k = _samples(h, window)
        if not len(k):
            return result(False, f"steps {', '.join(s.through)} never ran")
        frac = float(np.mean([h.held[j][s.arm] == s.object for j in k]))
        return result(frac >= s.fraction, f"held in {100 * frac:.0f}% of {', '.join(s.through)}")
    if c.kind == "placed":
        p0, p1 = h.positions[0][i], h.positions[-1][i]
        goal = p0[:2] + np.asarray(s.offset)
        if s.when == "release":
            k = _release_sample(h, s.object)
            if k is None:
                return result(False, "never let go after being held")
            err = float(np.linalg.norm(h.positions[k][i][:2] - goal))
            return result(err <= s.tolerance, f"let go {100 * err:.1f} cm from its goal (tolerance {100 * s.tolerance:.1f})")
        speed = np.linalg.norm(h.positions[-1][i] - h.positions[-2][i]) / max(h.t[-1] - h.t[-2], 1e-9) \
            if len(h.t) > 1 else 0.0
        err = float(np.linalg.norm(p1[:2] - goal))
        held = any(v == s.object for v in h.held[-1].values())
        ok = err <= s.tolerance and not held and speed < REST_SPEED
        return result(ok, f"{100 * err:.1f} cm from its goal (tolerance {100 * s.tolerance:.1f})"
                      + ("; still held" if held else "") + ("; still moving" if speed >= REST_SPEED else ""))
    if obj.labels is None:
        return result(None, f"{s.object} is a scanned mesh with no part labels")
    part = _part_points(obj, s.part)
    tears = obj.tear is not None and s.part in obj.tear.parts
    body = i
    if tears:
        i = index[torn_name(s.object)]  # the part moves with the piece that can tear off
    if c.kind == "moved_part":
        k = _samples(h, step_window(h, [s.during]) if s.during else None)
        centre = part.mean(axis=0)

        def where(j: int) -> np.ndarray:
            p = centre @ h.rotations[j][i].T + h.positions[j][i]
            # a part that can tear off counts only as it comes away from the rest of the object: a
            # peel whose grasp missed the stem end had swung the whole banana 4 cm in the A1's grip
            return (p - h.positions[j][body]) @ h.rotations[j][body] if tears else p
        start = where(0)
        moved = max((float(np.linalg.norm(where(j) - start)) for j in k), default=0.0)
        return result(moved >= s.by, f"{s.part} moved {100 * moved:.1f} cm{' from the body' if tears else ''} "
                      f"(needs {100 * s.by:.1f})")
    # touched_part
    window = step_window(h, [s.during])
    k = _samples(h, window)
    if window is None or not len(k):
        return result(False, f"step {s.during} never ran")
    if s.tool is not None:
        t_i = index[s.tool]
        tool = by_name[s.tool].vertices[:: max(1, len(by_name[s.tool].vertices) // MAX_POINTS)]
    best = np.inf
    for j in k:
        target = part @ h.rotations[j][i].T + h.positions[j][i]
        probe = (tool @ h.rotations[j][t_i].T + h.positions[j][t_i]) if s.tool is not None else h.tcp[j][s.arm][None]
        d = np.linalg.norm(probe[:, None] - target[None], axis=2).min()
        best = min(best, float(d))
    who = s.tool if s.tool is not None else f"{s.arm}'s TCP"
    return result(best <= s.within, f"{who} came within {100 * best:.1f} cm of {s.part} (needs {100 * s.within:.1f})")
