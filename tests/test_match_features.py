"""`match` and `color-transfer` with learned features, through the CLI."""

import json

import numpy as np
import pytest
import torch

from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import make_instance, write_obj
from demo2robot.io.meshes import load_mesh
from demo2robot.matching.matcher import MatchConfig
from test_cli import run_cli

LEARNED_STAGES = {"load", "remesh", "operators", "render", "backbone", "lift", "refine", "fmap", "p2p", "total"}


def _match_json(*args) -> tuple[dict, str]:
    """`match ARGS --json`, which must succeed: (its summary, its stderr)."""
    proc = run_cli("match", *args, "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), proc.stderr


@pytest.fixture(scope="module")
def mugs(tmp_path_factory):
    d = tmp_path_factory.mktemp("mugs")
    paths = []
    for i in (0, 1):
        p = d / f"mug{i}.obj"
        write_obj(make_instance(CATEGORIES["mug"], i).color_mesh, p)
        paths.append(p)
    return paths


def test_default_features_are_the_offline_backbone_with_the_shipped_refiner(mugs, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))  # no DINOv2 anywhere: auto picks the offline default
    monkeypatch.delenv("DEMO2ROBOT_DINOV2", raising=False)
    a, b = mugs
    proc = run_cli("match", a, b, "--out", tmp_path / "m.npz", "--json", "--vertices", 800)
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["features"]["kind"] == "colour" and s["features"]["backbone"] == "colour"
    assert s["features"]["refiner"] == "refiner-colour.pt" and s["features"]["views"] == 5
    assert set(s["timings"]) >= LEARNED_STAGES
    assert "backbone colour" in proc.stderr  # the log says which backbone was used


def test_keypoints_transfer_to_the_target(mugs, tmp_path):
    a, b = mugs
    src = load_mesh(a)
    kp = tmp_path / "kp.json"
    kp.write_text(json.dumps({"keypoints": [{"name": "rim", "point": src.vertices[10].tolist()}, {"name": "v", "vertex": 5}]}))
    proc = run_cli("match", a, b, "--out", tmp_path / "m.npz", "--json", "--vertices", 600, "--keypoints", kp)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)["keypoints"]
    assert [k["name"] for k in out] == ["rim", "v"]
    assert out[0]["source_vertex"] == 10 and out[0]["snap_distance"] == pytest.approx(0.0, abs=1e-9)
    with np.load(tmp_path / "m.npz") as data:
        s2t = data["source_to_target"]
    tgt = load_mesh(b)
    for k in out:
        assert k["target_vertex"] == s2t[k["source_vertex"]]
        np.testing.assert_allclose(k["target_point"], tgt.vertices[k["target_vertex"]])


@pytest.mark.parametrize("content, problem", [
    ("{", "not a JSON file"), ("[]", "non-empty list"), ('[{"name": "x"}]', "exactly one of"),
    ('[{"vertex": 99999999}]', "outside"), ('[{"point": [1, 2]}]', "bad keypoint"),
])
def test_bad_keypoint_files_are_one_line_errors(mugs, tmp_path, content, problem):
    kp = tmp_path / "kp.json"
    kp.write_text(content)
    out = tmp_path / "m.npz"
    proc = run_cli("match", *mugs, "--out", out, "--vertices", 300, "--keypoints", kp, "--features", "geometric")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert problem in proc.stderr and str(kp) in proc.stderr and not out.exists()


def test_checkpoint_for_another_backbone_or_corrupt_is_refused(mugs, tmp_path):
    from demo2robot.refine.checkpoint import save_checkpoint
    from demo2robot.refine.model import Refiner, RefinerConfig

    other = tmp_path / "randconv.pt"
    save_checkpoint(Refiner(RefinerConfig(backbone="randconv", feature_dim=160, width=8, blocks=1, out_dim=4)), other, "d", {})
    out = tmp_path / "m.npz"
    proc = run_cli("match", *mugs, "--out", out, "--features", "colour", "--checkpoint", other, "--vertices", 300)
    assert proc.returncode == 2 and "trained on backbone 'randconv', not 'colour'" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    proc = run_cli("match", *mugs, "--out", out, "--features", "colour", "--checkpoint", bad, "--vertices", 300)
    assert proc.returncode == 2 and "not a readable checkpoint" in proc.stderr and not out.exists()


def test_dinov2_without_weights_exits_2_with_instructions(mugs, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.delenv("DEMO2ROBOT_DINOV2", raising=False)
    proc = run_cli("match", *mugs, "--out", tmp_path / "m.npz", "--features", "dinov2", "--vertices", 300)
    assert proc.returncode == 2 and "hf download facebook/dinov2-base" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_auto_with_dinov2_but_no_refiner_runs_and_warns(mugs, tmp_path):
    from transformers import Dinov2Config, Dinov2Model

    folder = tmp_path / "dino"
    Dinov2Model(Dinov2Config(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, intermediate_size=64)).save_pretrained(folder)
    s, stderr = _match_json(*mugs, "--out", tmp_path / "m.npz", "--features", "auto", "--weights", folder,
                            "--vertices", 300, "--resolution", 112)
    assert s["features"]["backbone"] == "dinov2-base" and s["features"]["refiner"] is None
    # the paper's weakest ablation is never taken silently: on stderr and in the JSON, with the way out
    (warning,) = s["features"]["warnings"]
    assert "weakest ablation" in warning and "demo2robot train --backbone dinov2-base --weights DIR" in warning
    assert warning in stderr


def test_auto_on_an_untextured_pair_takes_geometric_features_and_says_so(mugs, tmp_path):
    from demo2robot.datasets.samples import blob_creature
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.io.meshes import save_mesh

    m = blob_creature(1, subdivisions=3).mesh
    plain = save_mesh(Mesh(m.vertices, m.faces, name="plain"), tmp_path / "plain.off")
    # one untextured side is enough: both meshes of a pair must carry the same features
    for a, b in ((plain, plain), (mugs[0], plain)):
        s, stderr = _match_json(a, b, "--out", tmp_path / "m.npz", "--vertices", 300)
        assert s["features"]["kind"] == "geometric" and s["features"]["backbone"] is None
        assert s["features"]["auto_untextured"] is True  # and the fit for such pairs (matcher.untextured_fit)
        assert s["fmap"]["orientation"] == 1e-4 and s["fmap"]["terms"]["orientation"] > 0
        assert s["fmap"]["eigenvalues"] == "sum"  # HKS/WKS keep the per-channel convention's Laplacian term
        (warning,) = s["features"]["warnings"]
        assert "plain: no texture or vertex colours" in warning and "geometric features" in warning
        assert warning in stderr
    s, _ = _match_json(plain, plain, "--out", tmp_path / "m.npz", "--vertices", 300, "--orientation", "0")
    assert s["fmap"]["orientation"] == 0 and "orientation" not in s["fmap"]["terms"]  # the user's, 0 too, is kept
    # a backbone the user names is kept: it renders the plain mesh grey, and the log says so
    s, stderr = _match_json(mugs[0], plain, "--out", tmp_path / "m.npz", "--vertices", 300, "--features", "colour",
                            "--no-geometric-check")  # the learned map's own fit (the check may keep HKS/WKS's)
    assert s["features"]["kind"] == "colour" and s["geometric_check"] is None
    assert s["features"]["fmap_norm"] == "vertex" and s["fmap"]["eigenvalues"] == "max"  # the paper's pair
    assert "plain has no texture or vertex colours: features come from shading only" in stderr


def test_candidate_maps_match_an_untextured_target_with_geometric_features():
    from demo2robot.datasets.samples import blob_creature
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.matching.contact_transfer import candidate_maps
    from demo2robot.recipes.schema import MatchOptions

    mug = make_instance(CATEGORIES["mug"], 0).color_mesh
    m = blob_creature(1, subdivisions=3).mesh
    options = MatchOptions(vertices=400, zoomout_sizes=[30])
    maps = candidate_maps({}, "a", mug, "b", Mesh(m.vertices, m.faces, name="plain"), options)
    assert list(maps) == ["geometric"]  # auto and its geometric alternative are one candidate
    assert maps["geometric"].result.features.kind == "geometric"
    # execute keeps the paper's fit even here: the orientation term lost task keypoints on the
    # validation task scenes and maps a left shoe's outside onto a right shoe's inside (recipe schema)
    assert maps["geometric"].result.fit.orientation == 0
    # the intrinsic descriptors that judge maps the agreement gate shuts out: one row per remeshed vertex
    d, r = maps["geometric"].descriptors, maps["geometric"].result
    assert d.source.shape[0] == len(r.source.mesh.vertices) and d.target.shape[0] == len(r.target.mesh.vertices)
    assert d.source.shape[1] == d.target.shape[1] and d.target_area.shape == (len(r.target.mesh.vertices),)
    assert np.all(d.target_area > 0)


def test_untextured_pairs_get_the_orientation_aware_fit_and_textured_ones_the_papers():
    from demo2robot.datasets.samples import blob_creature
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.matching.fmap import FmapConfig
    from demo2robot.matching.matcher import UNTEXTURED_FIT, for_appearance

    mug = make_instance(CATEGORIES["mug"], 0).color_mesh
    m = blob_creature(1, subdivisions=3).mesh
    plain = Mesh(m.vertices, m.faces, name="plain")
    config, warning = for_appearance(MatchConfig(), [mug, plain])
    assert warning and config.features.kind == "geometric"
    assert config.fmap.k == UNTEXTURED_FIT["k"] and config.fmap.orientation == UNTEXTURED_FIT["orientation"]
    assert config.fmap.entropy == MatchConfig().fmap.entropy  # the paper's terms stay
    own = MatchConfig(fmap=FmapConfig(orientation=0.0))
    assert for_appearance(own, [plain, plain], keep_fit=True)[0].fmap == own.fmap  # `match --orientation 0`
    partial = MatchConfig(partial={"mode": "on"})  # the partial solver has no orientation term: the paper's fit
    assert for_appearance(partial, [plain, plain])[0].fmap == partial.fmap
    assert for_appearance(MatchConfig(), [mug, mug]) == (MatchConfig(), None)
    named = MatchConfig(features="geometric")  # features the user names: no switch, the paper's fit
    assert for_appearance(named, [plain, plain]) == (named, None)


def test_color_transfer_writes_a_coloured_simplified_target(mugs, tmp_path):
    a, b = mugs
    out, png = tmp_path / "c.ply", tmp_path / "c.png"
    # match's feature options take effect here too, and --json is the one thing on stdout
    proc = run_cli("color-transfer", a, b, "--out", out, "--png", png, "--vertices", 600, "--json", "--no-refiner",
                   "--views", 3, "--resolution", 128, "--upsample", "jbu")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    used = {"kind": "colour", "backbone": "colour", "refiner": None, "upsample": "jbu", "views": 3, "resolution": 128}
    assert {k: s["features"][k] for k in used} == used
    assert s["output"] == str(out) and s["picture"] == str(png) and set(s["timings"]) >= LEARNED_STAGES
    colored = load_mesh(out)
    assert colored.n_vertices == s["vertices"]["output"] <= 600 and colored.vertex_colors is not None
    src = load_mesh(a)
    # every transferred colour is one of the source's colours (up to PLY's 8-bit rounding)
    d = np.abs(colored.vertex_colors[:, None, :] - src.vertex_colors[None, ::7, :]).max(-1).min(1)
    assert np.quantile(d, 0.9) < 0.05
    assert png.read_bytes()[:4] == b"\x89PNG"
    # the target keeps its size and place: colours are moved, not geometry
    tgt = load_mesh(b)
    np.testing.assert_allclose(colored.vertices.min(0), tgt.vertices.min(0), atol=0.05 * np.ptp(tgt.vertices))
    no_colour = tmp_path / "plain.off"
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.io.meshes import save_mesh

    save_mesh(Mesh(tgt.vertices, tgt.faces), no_colour)
    proc = run_cli("color-transfer", no_colour, b, "--out", tmp_path / "x.ply")
    assert proc.returncode == 2 and "has no texture or vertex colours to transfer" in proc.stderr
    assert not (tmp_path / "x.ply").exists()


def test_train_command_writes_a_checkpoint_match_can_use(mugs, tmp_path):
    ckpt = tmp_path / "tiny.pt"
    proc = run_cli("train", "--data", "synthetic", "--categories", "mug", "--instances", 3, "--out", ckpt,
                   "--epochs", 1, "--variants", 1, "--width", 8, "--blocks", 1, "--out-dim", 8, "--resolution", 96)
    assert proc.returncode == 0, proc.stderr
    assert "checkpoint:" in proc.stdout and "validation AUC" in proc.stdout and ckpt.exists()
    proc = run_cli("match", *mugs, "--out", tmp_path / "m.npz", "--checkpoint", ckpt, "--features", "colour",
                   "--vertices", 300, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["features"]["refiner"] == "tiny.pt"
    proc = run_cli("train", "--data", tmp_path / "nowhere", "--out", tmp_path / "x.pt")
    assert proc.returncode == 2 and "dataset folder does not exist" in proc.stderr
    proc = run_cli("train", "--categories", "pear", "--out", tmp_path / "x.pt")
    assert proc.returncode == 2 and "held-out" in proc.stderr and not (tmp_path / "x.pt").exists()


def test_the_eigenvalue_scaling_follows_the_features_unless_named():
    """FmapConfig.eigenvalues auto: each mesh's eigenvalues over its largest with per-vertex features on
    whole shapes, the sum with per-channel ones and in partial fits; a named one is kept."""
    from demo2robot.features.extract import FeaturesUsed
    from demo2robot.matching.fmap import FmapConfig
    from demo2robot.matching.matcher import fit_for
    vertex, column = FeaturesUsed(kind="colour", fmap_norm="vertex"), FeaturesUsed(kind="geometric")
    assert fit_for(FmapConfig(), vertex).eigenvalues == "max"
    assert fit_for(FmapConfig(), column).eigenvalues == "sum"
    assert fit_for(FmapConfig(eigenvalues="sum"), vertex).eigenvalues == "sum"
    assert fit_for(FmapConfig(eigenvalues="max"), column).eigenvalues == "max"
    assert fit_for(FmapConfig(), vertex, partial=True).eigenvalues == "sum"


def test_execute_keeps_the_per_channel_scale():
    """The recipe default is column (the paper's scale lost task keypoints on validation scenes), and
    both the primary features and the alternatives get it."""
    from demo2robot.matching.contact_transfer import _config, _prepared
    from demo2robot.recipes.schema import MatchOptions
    options = MatchOptions(vertices=300)
    assert options.fmap_norm == "column" and _config(options).features.fmap_norm == "column"
    mug = make_instance(CATEGORIES["mug"], 0).color_mesh
    entry = _prepared({}, "mug", mug, options)
    assert {k: v.used.fmap_norm for k, v in entry.items()} == {"auto": "column", "geometric": "column"}
