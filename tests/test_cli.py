import json
import re
import subprocess
import sys

import numpy as np
import pytest

from demo2robot.datasets.samples import blob_creature
from demo2robot.io.meshes import save_mesh

TIMING_KEYS = {"load", "remesh", "operators", "descriptors", "fmap", "p2p", "total"}


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "demo2robot", *map(str, args)], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("pair")
    a = save_mesh(blob_creature(1, subdivisions=4).mesh, d / "a.ply")
    b = save_mesh(blob_creature(2, subdivisions=3).mesh, d / "b.off")
    return a, b


def test_match_contract_json_and_map_file(pair, tmp_path):
    a, b = pair
    out = tmp_path / "m.npz"
    proc = run_cli("match", a, b, "--out", out, "--vertices", 400, "--json", "--features", "geometric")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)  # stdout holds the JSON object and nothing else
    assert set(summary["timings"]) >= TIMING_KEYS
    assert all(v >= 0 for v in summary["timings"].values())
    assert summary["features"]["kind"] == "geometric" and summary["output"] == str(out)
    counts = summary["vertices"]
    assert counts["source_input"] == 2562 and counts["target_input"] == 642
    assert counts["source_remeshed"] <= 400 and counts["target_remeshed"] <= 400
    with np.load(out) as data:
        t2s, s2t = data["target_to_source"], data["source_to_target"]
    assert t2s.shape == (642,) and s2t.shape == (2562,)
    assert t2s.dtype.kind == "i" and 0 <= t2s.min() and t2s.max() < 2562
    assert s2t.dtype.kind == "i" and 0 <= s2t.min() and s2t.max() < 642
    assert len(np.unique(t2s)) > 100  # a real map, not a collapse onto a few vertices


def test_match_says_how_many_faces_it_rewound(pair, tmp_path):
    """A target wound inward (as meshes from other tools come) is turned outward, and the JSON says so."""
    from dataclasses import replace

    from demo2robot.io.meshes import load_mesh
    a, b = pair
    target = load_mesh(b)
    inward = save_mesh(replace(target, faces=target.faces[:, ::-1].copy()), tmp_path / "inward.off")
    proc = run_cli("match", a, inward, "--out", tmp_path / "m.npz", "--vertices", 400, "--json", "--features", "geometric")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["faces_rewound"]["source"] == 0
    assert summary["faces_rewound"]["target"] > 0.9 * 2 * summary["vertices"]["target_remeshed"]  # all of a sphere's


def test_match_takes_the_orientation_term(pair, tmp_path):
    a, b = pair
    proc = run_cli("match", a, b, "--out", tmp_path / "m.npz", "--vertices", 300, "--features", "geometric",
                   "--orientation", "1e-5", "--json")
    assert proc.returncode == 0, proc.stderr
    fmap = json.loads(proc.stdout)["fmap"]
    assert fmap["orientation"] == 1e-5 and fmap["terms"]["orientation"] > 0
    bad = run_cli("match", a, b, "--out", tmp_path / "n.npz", "--orientation", "-1")
    assert bad.returncode == 2 and "--orientation must be at least 0" in bad.stderr
    assert not (tmp_path / "n.npz").exists()


@pytest.mark.parametrize("features", ["hks", "wks"])
def test_match_feature_choices_and_picture(pair, tmp_path, features):
    a, b = pair
    out, pic = tmp_path / "m.npz", tmp_path / "m.png"
    proc = run_cli("match", a, b, "--out", out, "--vertices", 300, "--features", features, "--picture", pic, "--p2p", "argmax")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert out.exists() and pic.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _write_bad_inputs(d):
    cases = {}
    cases["missing"] = d / "nope.ply"
    cases["directory"] = d / "folder.obj"
    cases["directory"].mkdir()
    cases["empty"] = d / "empty.ply"
    cases["empty"].write_bytes(b"")
    cases["garbage"] = d / "garbage.ply"
    cases["garbage"].write_bytes(b"ply\nformat nonsense\n\x00\x01\x02")
    cases["nan"] = d / "nan.off"
    cases["nan"].write_text("OFF\n3 1 0\n0 0 0\nnan 1 0\n0 1 0\n3 0 1 2\n")
    cases["inf"] = d / "inf.obj"
    cases["inf"].write_text("v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n")
    cases["degenerate"] = d / "flat.obj"
    cases["degenerate"].write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\nf 1 1 2\n")
    cases["format"] = d / "mesh.xyz"
    cases["format"].write_text("0 0 0\n1 0 0\n")
    cases["pointcloud"] = d / "cloud.ply"
    cases["pointcloud"].write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                   "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    cases["pointcloud_obj"] = d / "cloud.obj"
    cases["pointcloud_obj"].write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    cases["bad_index"] = d / "badindex.obj"
    cases["bad_index"].write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    return cases


BAD = ["missing", "directory", "empty", "garbage", "nan", "inf", "degenerate", "format", "pointcloud", "pointcloud_obj", "bad_index"]


@pytest.mark.parametrize("case", BAD)
@pytest.mark.parametrize("side", ["source", "target"])
def test_bad_input_one_line_exit_2_no_output(pair, tmp_path, case, side):
    bad = _write_bad_inputs(tmp_path)[case]
    good = pair[0]
    out_dir = tmp_path / "out"
    out = out_dir / "m.npz"
    args = (bad, good) if side == "source" else (good, bad)
    proc = run_cli("match", *args, "--out", out, "--vertices", 300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(bad) in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()
    assert not out_dir.exists() or list(out_dir.iterdir()) == []


def test_quickstart_writes_map_and_picture(tmp_path):
    proc = run_cli("quickstart", "--out", tmp_path / "qs", "--vertices", 500)
    assert proc.returncode == 0, proc.stderr
    for name in ("map.npz", "correspondence.png", "source.ply", "target.ply"):
        assert (tmp_path / "qs" / name).exists()
    assert "map:" in proc.stdout and "picture:" in proc.stdout
    assert "geodesic error" in proc.stdout
    with np.load(tmp_path / "qs" / "map.npz") as data:
        assert data["target_to_source"].shape == (2562,)


def test_help_lists_only_working_commands():
    proc = run_cli("--help")
    assert proc.returncode == 0
    assert "match" in proc.stdout and "quickstart" in proc.stdout


def test_outputs_get_the_usual_file_mode(pair, tmp_path):
    import os
    import stat

    a, b = pair
    out = tmp_path / "m.npz"
    assert run_cli("match", a, b, "--out", out, "--vertices", 300).returncode == 0
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~mask


def test_a_missing_open3d_says_which_extra_to_install(monkeypatch, capsys):
    """open3d comes from one of two extras (open3d-cpu / open3d-full): without either, one line, exit 2."""
    import sys

    from demo2robot import cli

    def app():
        raise ModuleNotFoundError("No module named 'open3d'", name="open3d")

    monkeypatch.setattr(cli, "app", app)
    monkeypatch.setattr(sys, "argv", ["demo2robot", "scan", "x.mcap"])
    with pytest.raises(SystemExit) as info:
        cli.main()
    assert info.value.code == 2 and "demo2robot[open3d-cpu]" in capsys.readouterr().err


def test_progress_off_a_terminal_is_a_line_per_stage_after_10_s(monkeypatch):
    """A spinner shows nothing in a log file: there progress is printed as lines, a new stage at most
    every second and a long one every 5 s; nothing in the first 10 s (a quick error stays one line)."""
    import io

    from rich.console import Console

    from demo2robot import cli
    out = io.StringIO()
    monkeypatch.setattr(cli, "err", Console(file=out))  # not a terminal
    now = {"t": 0.0}
    monkeypatch.setattr(cli.time, "perf_counter", lambda: now["t"])
    with cli.counter_progress("demo") as report:
        for t, label in ((1, "segmenting 1/9"), (11, "segmenting 2/9"), (12, "segmenting 3/9"), (17, "segmenting 9/9"),
                         (17.5, "odometry 1/1"), (19, "fusion 1/1")):
            now["t"] = t
            report(label)
    assert out.getvalue().splitlines() == ["demo2robot: progress: demo: segmenting 2/9 (11 s)",
                                           "demo2robot: progress: demo: segmenting 9/9 (17 s)",
                                           "demo2robot: progress: demo: fusion 1/1 (19 s)"]


# what typer shows for a value without a metavar: <bool>, <int>, <path>, <list[str]>, {source} ...
PYTHON_TYPE = re.compile(r"<(bool|int|float|str|path|text|file|uuid|datetime|list\[.*?\]|tuple\[.*?\]|dict\[.*?\])>"
                         r"|\{[a-z_]+\}")


def _commands():
    """(words after `demo2robot`, click command) for the app, each group and each command."""
    import typer.main

    from demo2robot.cli import app
    todo = [((), typer.main.get_command(app))]
    while todo:
        words, command = todo.pop()
        yield words, command
        todo += [((*words, name), sub) for name, sub in getattr(command, "commands", {}).items()]


def test_no_help_names_a_value_by_its_python_type():
    """Every value is named as its metavar says (FILE, N, X,Y, NAME=ADDRESS), flags by nothing, and
    the usage line names the arguments plainly."""
    from typer.testing import CliRunner

    from demo2robot.cli import app
    runner = CliRunner()
    seen = 0
    for words, command in _commands():
        result = runner.invoke(app, [*words, "--help"], env={"COLUMNS": "250"})
        assert result.exit_code == 0, result.output
        found = PYTHON_TYPE.findall(result.output) and PYTHON_TYPE.search(result.output).group(0)
        assert not found, f"`demo2robot {' '.join(words)} --help` shows {found}"
        ctx = command.make_context(" ".join(("demo2robot", *words)), [], resilient_parsing=True)
        for p in command.get_params(ctx):
            shown = p.display_type_rich(ctx) if hasattr(p, "display_type_rich") else None
            assert shown in (None, "", p.metavar), f"{' '.join(words)} {p.name}: shows {shown!r}"
        seen += 1
    assert seen >= 15


def test_match_and_color_transfer_take_the_same_feature_options():
    """The options that make the feature config (cli.feature_config's parameters), defined once."""
    import inspect

    from demo2robot import cli
    commands = dict(_commands())
    names = set(inspect.signature(cli.feature_config).parameters)

    def feature_options(command):
        return {p.name: (tuple(p.opts), p.default, p.help, p.metavar) for p in command.params if p.name in names}
    match, transfer = feature_options(commands[("match",)]), feature_options(commands[("color-transfer",)])
    assert set(match) == names and match == transfer
