"""A recipe and its calibration are checked before any expensive stage, every problem at once on one
line (file, line, step); the demo's contact indices as soon as the demo is known: before any stage
for a processed demo folder or a cached demo, else right after the demo stage, before the scan."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from demo2robot.errors import InputError
from helpers import assert_one_line_error, run_cli

ROOT = Path(__file__).resolve().parents[1]


def _fake_demo(contacts: int):
    from demo2robot.datasets.samples import blob_creature
    from demo2robot.perception.demo import Contact, Demo
    mesh = blob_creature(1, subdivisions=2).mesh
    return Demo("demo.mcap", "camera_0", [mesh], [Contact(k, 0, mesh.vertices[k], k, 3, (3, 9), 0.9)
                                                 for k in range(contacts)],
                [np.eye(4)], np.zeros((4, 4, 3), np.uint8), 6, 3, "skin")


def _processed_demo_folder(folder: Path, contacts: int) -> Path:
    from demo2robot.io.meshes import save_mesh
    demo = _fake_demo(contacts)
    folder.mkdir()
    save_mesh(demo.templates[0], folder / "template.ply", demo.frame)
    folder.joinpath("contacts.json").write_text(json.dumps({
        "frame": demo.frame, "templates": [{"index": 0, "mesh": "template.ply"}],
        "contacts": [{"id": c.index, "template": 0, "position": c.position.tolist(), "vertex": c.vertex,
                      "frame_index": c.frame, "frames": list(c.frames), "confidence": c.confidence}
                     for c in demo.contacts]}))
    return folder


def _recipe(tmp_path: Path, edit, name="recipe.yaml") -> Path:
    """peel_banana (two steps, two arms) with absolute input paths, edited."""
    data = yaml.safe_load((ROOT / "recipes" / "peel_banana.yaml").read_text())
    for key in ("demo", "target", "calibration"):
        data[key] = str((ROOT / "recipes" / data[key]).resolve())
    edit(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_recipe_and_calibration_problems_are_said_at_once(tmp_path):
    cal = yaml.safe_load((ROOT / "calib" / "dual_arm.yaml").read_text())
    cal["arms"]["a1"]["hom"] = cal["arms"]["a1"].pop("home")
    cal_path = tmp_path / "cal.yaml"
    cal_path.write_text(yaml.safe_dump(cal, sort_keys=False))

    def edit(d):
        d["calibration"] = str(cal_path)
        d["steps"][0]["arm"] = "ur9"
        d["steps"][1]["gripper_afer"] = d["steps"][1].pop("gripper_after", "close")
    recipe = _recipe(tmp_path, edit)
    first, second = (s["name"] for s in yaml.safe_load(recipe.read_text())["steps"])
    proc = run_cli("execute", recipe, "--dry-run")
    assert_one_line_error(proc, f"{recipe}: line ", f"step {first!r}: arm 'ur9' is not in cal.yaml (it has a1, ur5)",
                          f"step {second!r}.gripper_afer: unknown key (did you mean 'gripper_after'?)",
                          f"; {cal_path}: line ", "arms.a1.hom: unknown key (did you mean 'home'?)")


def test_a_processed_demo_folders_contacts_are_checked_before_any_stage(tmp_path):
    folder = _processed_demo_folder(tmp_path / "demo", contacts=2)

    def edit(d):
        d["demo"] = str(folder)
        d["steps"][0]["contact"] = 3
        d["steps"][1]["contact"] = 1
        d["steps"][1]["ofset"] = 1.0
    recipe = _recipe(tmp_path, edit)
    first = yaml.safe_load(recipe.read_text())["steps"][0]["name"]
    line = next(k for k, text in enumerate(recipe.read_text().splitlines(), 1) if "contact: 3" in text)
    proc = run_cli("execute", recipe, "--dry-run")
    assert_one_line_error(proc, f"line {line}: step {first!r}: contact 3, but the demo has contacts 0-1 (demo)",
                          ".ofset: unknown key")
    assert "progress" not in proc.stderr and "scan" not in proc.stderr  # no stage ran


def test_a_cached_demos_contacts_are_checked_before_any_stage(tmp_path):
    """The demo stage's cache entry (here a planted one) is known before perception: its contacts are."""
    from demo2robot.perception.frames import PerceptionConfig
    from demo2robot.recipes.stage_cache import cached_stage
    recording = tmp_path / "my_demo.mcap"
    recording.write_bytes(b"a recording whose processed demo the cache keeps")
    cached_stage("demo", [recording], PerceptionConfig(), lambda: _fake_demo(contacts=1))

    def edit(d):
        d["demo"] = str(recording)
        d["steps"][1]["contact"] = 2
    recipe = _recipe(tmp_path, edit)
    second = yaml.safe_load(recipe.read_text())["steps"][1]["name"]
    proc = run_cli("execute", recipe, "--dry-run")
    assert_one_line_error(proc, str(recipe), f"step {second!r}: contact 2, but the demo has only contact 0 (my_demo.mcap)")
    assert "demo: reused the processed my_demo.mcap" in proc.stderr


def test_contacts_are_checked_right_after_the_demo_stage_before_the_scan(tmp_path, monkeypatch):
    from demo2robot.recipes import executor
    from demo2robot.recipes.schema import load_recipe
    from demo2robot.robot.calibration import load_calibration
    monkeypatch.setenv("DEMO2ROBOT_CACHE", "off")
    monkeypatch.setattr(executor, "open_recording", lambda path: None)
    monkeypatch.setattr(executor, "process_demo", lambda rec, config: _fake_demo(contacts=2))

    def no_scan(*args):
        raise AssertionError("the scan ran before the contacts were checked")
    monkeypatch.setattr(executor, "process_scan", no_scan)
    recipe = load_recipe(_recipe(tmp_path, lambda d: d["steps"][0].update(contact=7)))
    stages = []
    with pytest.raises(InputError) as exc:
        executor.plan_recipe(recipe, load_calibration(recipe.path(recipe.calibration)), stages.append)
    line = next(k for k, text in enumerate(recipe.source.read_text().splitlines(), 1) if "contact: 7" in text)
    assert str(exc.value) == (f"{recipe.source}: line {line}: step {recipe.steps[0].name!r}: contact 7, but the demo "
                              "has contacts 0-1 (peel_banana_demo.mcap)")
    assert stages == ["processing the demo"]


def test_inputs_are_judged_by_their_contents_all_at_once(tmp_path):
    """A demo that is a YAML file and a target named .mcap that holds text: both said, with what each
    may be, before any stage."""
    fake = tmp_path / "fake.mcap"
    fake.write_text("not an mcap")

    def edit(d):
        d["demo"] = str(ROOT / "calib" / "dual_arm.yaml")
        d["target"] = str(fake)
    proc = run_cli("execute", _recipe(tmp_path, edit), "--dry-run")
    assert_one_line_error(proc, "demo: dual_arm.yaml is not a recording this reads",
                          "(expected a recording or a processed demo folder)",
                          "target: fake.mcap is not an MCAP file", "(expected a recording or a scanned mesh")
