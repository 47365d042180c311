"""Everything wrong with a recipe and its calibration, found before any expensive stage and said at
once, on one line: each problem with its file, its line and the step by name, the likely key for an
unknown one, the valid values for a wrong one (the calibration's arms; the demo's contacts where the
demo is known without perception: a processed demo folder, or the demo stage's cache entry). A demo
that perception must process has its contacts checked right after that stage (check_contacts)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from demo2robot.errors import InputError
from demo2robot.io.yaml_model import Problem, YamlFile, read_yaml, say_problems, validate_yaml
from demo2robot.recipes.schema import Recipe
from demo2robot.robot.calibration import Calibration

if TYPE_CHECKING:
    from demo2robot.perception.demo import Demo
    from demo2robot.perception.frames import PerceptionConfig

log = logging.getLogger("demo2robot")
INPUTS = ("demo", "target", "calibration")


@dataclass
class CheckedRecipe:
    recipe: Recipe
    calibration: Calibration
    demo: Demo | None  # known without perception, else None


def read_recipe(path: str | Path) -> Recipe:
    """The recipe alone (its model and its input files), for callers that load the calibration apart."""
    doc, recipe, problems, _ = _recipe_file(Path(path))
    if problems:
        raise InputError(doc.path, say_problems(problems))
    return recipe


def check_recipe(path: str | Path) -> CheckedRecipe:
    """The recipe, its calibration and what is known of the demo, or one InputError with every problem
    of both files."""
    doc, recipe, problems, inputs = _recipe_file(Path(path))
    problems += _content_problems(doc, inputs)
    cal, cal_problems, arms = _calibration(inputs.get("calibration"))
    steps = _steps(recipe, doc)
    if arms:
        problems += _arm_problems(doc, steps, arms, inputs["calibration"])
    demo = None
    if "demo" in inputs:
        try:
            demo = known_demo(inputs["demo"])
        except InputError as exc:  # a processed demo folder that cannot be read
            problems.append((doc.line(("demo",)), f"demo: {exc}"))
    if demo is not None:
        problems += [(doc.line(("steps", i, "contact")), p) for i, p in _contact_problems(steps, demo, inputs["demo"])]
    said = [(f, say_problems(p)) for f, p in ((doc.path, problems), (inputs.get("calibration"), cal_problems)) if p]
    if said:
        raise InputError(said[0][0], "; ".join([said[0][1]] + [f"{f}: {p}" for f, p in said[1:]]))
    return CheckedRecipe(recipe, cal, demo)


def known_demo(path: Path, config: PerceptionConfig | None = None) -> Demo | None:
    """The demo if no perception has to run for it: a processed demo folder, or the demo stage's
    cache entry for this recording (same bytes, settings and code); else None."""
    from demo2robot.perception.frames import PerceptionConfig
    from demo2robot.perception.outputs import read_demo
    from demo2robot.recipes.stage_cache import lookup_stage
    if (path / "contacts.json").is_file():
        demo = read_demo(path)
        log.info("demo: the processed demo folder %s (no perception run)", path)
        return demo
    demo = lookup_stage("demo", [path], config or PerceptionConfig())
    if demo is not None:
        log.info("demo: reused the processed %s (same recording, settings and code)", path.name)
    return demo


def check_contacts(recipe: Recipe, demo: Demo) -> None:
    """After the demo stage, before the scan: every step's contact index exists in this demo."""
    steps = [(i, f"step {s.name!r}", s.arm, s.contact) for i, s in enumerate(recipe.steps)]
    wrong = _contact_problems(steps, demo, recipe.path(recipe.demo))
    if wrong:
        doc = read_yaml(recipe.source, "recipe") if recipe.source and recipe.source.is_file() else None
        # the file only for the lines: the model is the one given
        lines = [(doc.line(("steps", i, "contact")) if doc else None, p) for i, p in wrong]
        raise InputError(recipe.source, say_problems(lines))


def _recipe_file(path: Path) -> tuple[YamlFile, Recipe | None, list[Problem], dict[str, Path]]:
    """The model's problems and the input files that do not exist; the inputs that do, by key."""
    doc = read_yaml(path, "recipe")  # a YAML syntax error stops here: nothing else can be read
    recipe, problems = validate_yaml(doc, Recipe)
    data = doc.data if isinstance(doc.data, dict) else {}
    inputs = {}
    for name in INPUTS:
        if not isinstance(data.get(name), str):
            continue  # missing or not a path: the model says so
        p = Path(data[name])
        p = p if p.is_absolute() else (path.resolve().parent / p).resolve()
        # demo and target may be folders (a processed demo, a ROS 2 bag, frames); the calibration is a file
        if p.is_file() or (name != "calibration" and p.is_dir()):
            inputs[name] = p
        else:
            problems.append((doc.line((name,)), f"{name} file {p} does not exist"))
    if recipe is not None:
        recipe.source = path.resolve()
    return doc, recipe, problems, inputs


def _content_problems(doc: YamlFile, inputs: dict[str, Path]) -> list[Problem]:
    """demo and target files whose contents are not what they can be (told by their first bytes, not
    their names): a recording, or for the target also a scanned mesh; folders are judged when read."""
    from demo2robot.io.formats.detect import MCAP_MAGIC, detect_format
    from demo2robot.perception.outputs import MESH_SUFFIXES
    problems = []
    for name in ("demo", "target"):
        p = inputs.get(name)
        if p is None or p.is_dir() or (name == "target" and p.suffix.lower() in MESH_SUFFIXES):
            continue
        try:
            detect_format(p)
            with open(p, "rb") as f:
                head = f.read(len(MCAP_MAGIC))
            if p.suffix.lower() == ".mcap" and head != MCAP_MAGIC:
                raise InputError(p, "is not an MCAP file (it does not start with the MCAP magic bytes)")
        except InputError as exc:
            what = "a recording or a scanned mesh (.ply, .obj, ...)" if name == "target" else "a recording or a processed demo folder"
            problems.append((doc.line((name,)), f"{name}: {p.name} {exc.problem} (expected {what})"))
    return problems


def _calibration(path: Path | None) -> tuple[Calibration | None, list[Problem], list[str]]:
    """The calibration or its problems, and its arms' names (as the file names them if it has problems:
    a step's wrong arm is said beside them)."""
    if path is None:
        return None, [], []
    try:
        doc = read_yaml(path, "calibration file")
    except InputError as exc:  # not valid YAML: its one problem
        return None, [(None, exc.problem)], []
    cal, problems = validate_yaml(doc, Calibration)
    if cal is not None:
        return cal, problems, list(cal.arms)
    arms = doc.data.get("arms") if isinstance(doc.data, dict) else None
    return None, problems, [str(a) for a in arms] if isinstance(arms, dict) else []


def _steps(recipe: Recipe | None, doc: YamlFile) -> list[tuple[int, str, object, object]]:
    """(index, place, arm, contact) of each step: the model's, or as the file writes them when the
    model has problems (then arm and contact may be anything)."""
    if recipe is not None:
        return [(i, doc.place(("steps", i)), s.arm, s.contact) for i, s in enumerate(recipe.steps)]
    steps = doc.data.get("steps") if isinstance(doc.data, dict) else None
    if not isinstance(steps, list):
        return []
    return [(i, doc.place(("steps", i)), s.get("arm"), s.get("contact"))
            for i, s in enumerate(steps) if isinstance(s, dict)]


def _arm_problems(doc: YamlFile, steps: list, arms: list[str], cal_path: Path) -> list[Problem]:
    have = ", ".join(sorted(arms))
    return [(doc.line(("steps", i, "arm")), f"{place}: arm {arm!r} is not in {cal_path.name} (it has {have})")
            for i, place, arm, _ in steps if isinstance(arm, str) and arm not in arms]


def _contact_problems(steps: list, demo: Demo, demo_path: Path) -> list[tuple[int, str]]:
    """(step index, problem) for each contact index the demo does not have."""
    n = len(demo.contacts)
    have = "no contacts" if n == 0 else "only contact 0" if n == 1 else f"contacts 0-{n - 1}"
    # "but the demo has" is what the task bench puts down to perception (evaluation/tasks_bench.py)
    return [(i, f"{place}: contact {contact}, but the demo has {have} ({demo_path.name})")
            for i, place, _, contact in steps
            if isinstance(contact, int) and not isinstance(contact, bool) and contact >= n]
