import json
import subprocess
import sys

import numpy as np
import pytest

from demo2robot.datasets.densecorr3d import DenseCorr3D
from demo2robot.datasets.synthetic.generate import generate_dataset
from demo2robot.errors import InputError
from demo2robot.evaluation.bench import run_dataset
from demo2robot.evaluation.methods import build_methods
from demo2robot.evaluation.metrics import auc, distance_to_groups, semantic_errors
from demo2robot.evaluation.pairs import read_pairs, read_vertex_list
from demo2robot.evaluation.report import markdown, write_json
from demo2robot.io.meshes import save_mesh
from demo2robot.matching.matcher import MatchConfig


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "demo2robot", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    generate_dataset(root, ["mug", "eggplant"], instances=2, held_out_instances=2, seed=1)
    return root


def test_identity_map_scores_perfectly_and_random_map_much_worse(dataset):
    inst = DenseCorr3D(dataset).split("test")[0]
    m = inst.simple_mesh
    dist = distance_to_groups(m.vertices, m.faces, inst.groups)
    identity = semantic_errors(m.vertices, m.faces, inst.groups, inst.labels, np.arange(m.n_vertices), dist)
    assert identity.max() == 0 and auc(identity) == 1.0
    rand = np.random.default_rng(0).integers(0, m.n_vertices, m.n_vertices)
    random_err = semantic_errors(m.vertices, m.faces, inst.groups, inst.labels, rand, dist)
    assert 100 * random_err.mean() > 20 and auc(random_err) < 0.5


def test_vts_is_one_based_and_txt_zero_based(tmp_path):
    (tmp_path / "a.vts").write_text("1\n5\n3\n")
    (tmp_path / "a.txt").write_text("0 4 2\n")
    np.testing.assert_array_equal(read_vertex_list(tmp_path / "a.vts"), [0, 4, 2])
    np.testing.assert_array_equal(read_vertex_list(tmp_path / "a.txt"), [0, 4, 2])
    (tmp_path / "bad.vts").write_text("0\n1\n")
    with pytest.raises(InputError, match="1-based"):
        read_vertex_list(tmp_path / "bad.vts")
    (tmp_path / "p.txt").write_text("# comment\nx.off y.off - a.vts camel\n")
    spec = read_pairs(tmp_path / "p.txt")[0]
    assert spec.source_gt is None and spec.target_gt == tmp_path / "a.vts" and spec.name == "camel"


def test_report_json_has_exactly_the_contract_shape(dataset, tmp_path):
    config = MatchConfig(vertices=None, features="geometric")
    methods = build_methods(["demo2robot", "nn", "hungarian"], ablation=True, config=config)
    result = run_dataset("synthetic", DenseCorr3D(dataset), methods, config)
    data = json.loads(write_json(result.report, tmp_path / "r.json").read_text())
    assert set(data) == {"suite", "methods", "warnings"} and data["suite"] == "synthetic" and data["warnings"] == []
    assert set(data["methods"]) == {"demo2robot", "nn", "hungarian", "demo2robot-no-entropy",
                                    "demo2robot-no-sum-to-1", "demo2robot-no-new-terms", "demo2robot-no-zoomout"}
    for rep in data["methods"].values():
        assert set(rep) == {"all", "held_out", "categories", "sec_per_pair", "all_with_self", "held_out_with_self"}
        assert set(rep["all"]) == {"auc", "err"} and set(rep["held_out"]) == {"auc", "err"}
        assert set(rep["categories"]) == {"mug", "eggplant"}
        for cat in rep["categories"].values():
            # the headline: 2 x 1 ordered pairs of distinct shapes; the paper's 2 x 2 beside it
            assert set(cat) == {"auc", "err", "pairs", "self_pairs", "with_self"}
            assert cat["pairs"] == 2 and cat["self_pairs"] == 2
            assert 0 <= cat["auc"] <= 1 and cat["err"] >= 0
            # a shape matched to itself scores near 1: leaving it out can only lower the score here
            assert cat["with_self"]["auc"] >= cat["auc"]
        assert rep["sec_per_pair"] > 0
    text = markdown(result)
    assert "| **All** | 4 |" in text and "| All, n^2 (self-pairs in) | 8 |" in text


def test_bench_on_a_pair_list_via_cli(tmp_path):
    from demo2robot.datasets.samples import blob_creature
    from demo2robot.geometry.mesh import Mesh

    def plain(m):  # geometry only: no vertex colours
        return Mesh(m.vertices, m.faces, name=m.name)
    a = save_mesh(plain(blob_creature(1, subdivisions=3, rotate=False).mesh), tmp_path / "a.ply")
    b = save_mesh(plain(blob_creature(1, subdivisions=3, rotate=True).mesh), tmp_path / "b.ply")  # same shape, moved
    (tmp_path / "pairs.txt").write_text(f"{a.name} {b.name} - - blob\n")
    # default features (auto) on untextured shapes: HKS/WKS for the whole run, said in the report
    proc = run_cli("bench", "--pairs", tmp_path / "pairs.txt", "--methods", "demo2robot,nn",
                   "--json", tmp_path / "p.json", "--plot", tmp_path / "p.png", "--markdown", tmp_path / "p.md")
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "p.json").read_text())
    assert data["suite"] == "pairs"
    (warning,) = data["warnings"]
    assert "no texture or vertex colours" in warning and "geometric features" in warning
    assert data["methods"]["demo2robot"]["categories"]["blob"]["auc"] > 0.5
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_bench_bad_input_is_one_line_exit_2(tmp_path):
    proc = run_cli("bench", "--pairs", tmp_path / "missing.txt")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "missing.txt" in proc.stderr
    proc = run_cli("bench", "--suite", "densecorr3d", "--root", tmp_path / "nope")
    assert proc.returncode == 2 and "nope" in proc.stderr
    proc = run_cli("bench", "--methods", "magic")
    assert proc.returncode == 2 and "magic" in proc.stderr


def test_dataset_synth_show_groups_and_show_map_cli(tmp_path):
    proc = run_cli("dataset", "synth", "--out", tmp_path / "ds", "--categories", "hammer", "--instances", "1")
    assert proc.returncode == 0, proc.stderr
    inst = tmp_path / "ds" / "hammer" / "hammer_000"
    assert (inst / "groups.txt").exists()
    proc = run_cli("show-groups", inst, "--out", tmp_path / "g.png")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "g.png").exists()
    simple = inst / "simple_mesh.obj"
    proc = run_cli("match", simple, simple, "--out", tmp_path / "m.npz", "--vertices", 0)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("show-map", simple, simple, tmp_path / "m.npz", "--out", tmp_path / "m.png", "--keypoints", "0,10,100")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "m.png").exists()
    proc = run_cli("show-map", simple, inst / "color_mesh.obj", tmp_path / "m.npz", "--out", tmp_path / "x.png")
    assert proc.returncode == 2 and "m.npz" in proc.stderr  # map does not fit these meshes


def test_learned_feature_ablations_prepare_their_own_features(dataset):
    config = MatchConfig(vertices=None, features="colour")
    methods = build_methods(["demo2robot", "nn"], ablation=True, config=config)
    assert {"demo2robot-no-refiner", "demo2robot-jbu", "demo2robot-geometric", "lifted-randconv",
            "demo2robot-no-new-terms", "demo2robot-plus-geometric"} <= set(methods)
    assert methods["demo2robot-plus-geometric"].features.geometric_weight > 0
    chosen = {k: methods[k] for k in ("demo2robot", "demo2robot-no-refiner", "demo2robot-geometric")}
    result = run_dataset("synthetic", DenseCorr3D(dataset), chosen, config, categories=["mug"])
    reports = result.report.methods
    assert all(0 < r.all.auc <= 1 for r in reports.values())
    # three different feature sets: the rows really differ
    assert len({round(r.all.auc, 6) for r in reports.values()}) == 3


def test_single_ablation_rows_can_be_named():
    config = MatchConfig(vertices=None, features="geometric")
    assert list(build_methods(["demo2robot-no-zoomout", "nn"], False, config)) == ["demo2robot-no-zoomout", "nn"]
    with pytest.raises(ValueError, match="unknown methods: nope"):
        build_methods(["nope"], False, config)


def test_the_pyfm_peer_without_pyfm_installed_is_a_clear_error(monkeypatch):
    from demo2robot.evaluation import methods
    monkeypatch.setattr(methods, "pyfm_installed", lambda: False)
    with pytest.raises(ValueError, match=r"pyfm needs pyFM, a benchmark extra: pip install -e '.\[bench\]'"):
        build_methods(["pyfm"], False, MatchConfig(vertices=None, features="geometric"))
