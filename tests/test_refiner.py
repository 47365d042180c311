"""DiffusionNet refiner, losses, checkpoints and a tiny end-to-end training run."""

import numpy as np
import pytest
import torch
import trimesh

from conftest import random_rotation
from demo2robot.errors import InputError
from demo2robot.geometry.gradients import tangent_frames, tangent_gradients
from demo2robot.geometry.spectral import spectral_basis
from demo2robot.refine.checkpoint import load_checkpoint, save_checkpoint
from demo2robot.refine.diffusionnet import MeshOperators, SpectralDiffusion
from demo2robot.refine.model import Refiner, RefinerConfig, refiner_inputs
from demo2robot.training.losses import preservation_loss, semantic_distance_loss


def ops_of(v, f, k=40):
    basis = spectral_basis(v, f, k)
    return basis, MeshOperators.of_mesh(basis, v, f)


@pytest.fixture(scope="module")
def bumpy():
    s = trimesh.creation.icosphere(subdivisions=3)
    v = np.asarray(s.vertices) * (1 + 0.2 * np.sin(3 * s.vertices[:, :1]))  # not a sphere: gradients are non-trivial
    return v * 0.15, np.asarray(s.faces, np.int64)


def test_tangent_gradient_of_a_linear_function(unit_sphere):
    v, f = unit_sphere
    g = tangent_gradients(v, f)
    b1, b2 = tangent_frames(g.normals)
    est = (g.grad_x @ v[:, 2])[:, None] * b1 + (g.grad_y @ v[:, 2])[:, None] * b2
    true = np.array([0.0, 0.0, 1.0]) - g.normals * g.normals[:, 2:3]  # e_z projected on the tangent plane
    assert np.abs(est - true).max() < 0.02


def test_refiner_output_is_unit_length_and_rotation_invariant(bumpy):
    v, f = bumpy
    torch.manual_seed(0)
    config = RefinerConfig(backbone="colour", feature_dim=5, hks=8, posenc_frequencies=0, width=16, blocks=2, out_dim=12)
    model = Refiner(config)
    for p in model.parameters():  # time > 0 so that diffusion and gradients both take part
        torch.nn.init.normal_(p, std=0.3) if p.dim() > 1 else torch.nn.init.uniform_(p, 0.001, 0.01)
    lifted = np.random.default_rng(0).normal(size=(len(v), 5)).astype(np.float32)
    basis, ops = ops_of(v, f)
    out = model.features(refiner_inputs(lifted, basis, v, config), ops)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)
    vr = v @ random_rotation(3).T
    basis_r, ops_r = ops_of(vr, f)
    out_r = model.features(refiner_inputs(lifted, basis_r, vr, config), ops_r)
    assert np.abs(out - out_r).max() < 2e-3  # intrinsic operators, tangent-frame invariant gradient features


def test_a_diffusion_time_pushed_below_zero_comes_back(bumpy):
    """A step that sends a time below 0 must not kill the channel: the gradient at 0 still flows."""
    v, f = bumpy
    _, ops = ops_of(v, f)
    d = SpectralDiffusion(2)
    x = torch.as_tensor(v[:, :2], dtype=torch.float32)
    want = d.__class__(2)
    with torch.no_grad():
        want.time[:] = 0.05
        target = want(x, ops)
        d.time[:] = -0.3  # as a too-large step leaves it
    opt = torch.optim.Adam(d.parameters(), lr=0.005)
    for _ in range(60):
        opt.zero_grad()
        ((d(x, ops) - target) ** 2).sum().backward()
        opt.step()
    assert torch.allclose(d.time, want.time, atol=0.01)


def test_positional_encoding_makes_it_pose_dependent(bumpy):
    v, f = bumpy
    config = RefinerConfig(backbone="colour", feature_dim=2, hks=4, posenc_frequencies=3, width=8, blocks=1, out_dim=4)
    basis, _ = ops_of(v, f)
    x = refiner_inputs(np.zeros((len(v), 2), np.float32), basis, v, config)
    assert x.shape == (len(v), config.in_dim) == (len(v), 2 + 4 + 18)
    xr = refiner_inputs(np.zeros((len(v), 2), np.float32), ops_of(v @ random_rotation(1).T, f)[0], v @ random_rotation(1).T, config)
    assert np.abs(x[:, 6:] - xr[:, 6:]).max() > 0.5 and np.abs(x[:, 2:6] - xr[:, 2:6]).max() < 1e-3


def test_semantic_loss_is_minus_one_exactly_when_distances_are_proportional():
    d = torch.rand(100) + 0.1
    assert semantic_distance_loss(3.0 * d, d).item() == pytest.approx(-1.0, abs=1e-6)
    assert semantic_distance_loss(d.flip(0), d).item() > -0.99
    lifted = torch.randn(50, 4)
    assert preservation_loss(lifted, lifted, torch.ones(50, dtype=torch.bool)).item() < 1e-5
    assert preservation_loss(lifted, torch.zeros(50, 4), torch.ones(50, dtype=torch.bool)).item() > 0.5


@pytest.fixture
def small_model():
    torch.manual_seed(1)
    return Refiner(RefinerConfig(backbone="colour", feature_dim=24, width=8, blocks=1, out_dim=6))


def test_checkpoint_round_trip_keeps_config_and_metadata(small_model, tmp_path, bumpy):
    path = tmp_path / "r.pt"
    save_checkpoint(small_model, path, "data=x", {"best_epoch": 1})
    model, meta = load_checkpoint(path, backbone="colour")
    assert model.config == small_model.config and meta["training"] == {"best_epoch": 1}
    assert meta["data_hash"] and meta["data_description"] == "data=x"
    v, f = bumpy
    basis, ops = ops_of(v, f)
    x = refiner_inputs(np.ones((len(v), 24), np.float32), basis, v, model.config)
    np.testing.assert_allclose(model.features(x, ops), small_model.features(x, ops), atol=5e-3)  # float16 storage


def test_bad_checkpoints_are_one_line_input_errors(small_model, tmp_path):
    path = tmp_path / "r.pt"
    save_checkpoint(small_model, path, "d", {})
    with pytest.raises(InputError, match="trained on backbone 'colour', not 'randconv'"):
        load_checkpoint(path, backbone="randconv")
    with pytest.raises(InputError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"\x00junk" * 10)
    with pytest.raises(InputError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(InputError, match="not a demo2robot refiner checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    truncated = tmp_path / "cut.pt"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(InputError, match="not a readable checkpoint"):
        load_checkpoint(truncated)


def test_shipped_checkpoint_loads_for_the_offline_backbone():
    from demo2robot.features.backbones.base import OFFLINE_DEFAULT, make_backbone
    from demo2robot.refine.checkpoint import shipped_checkpoint

    path = shipped_checkpoint(OFFLINE_DEFAULT)
    assert path is not None and path.stat().st_size < 20 * 2**20
    model, meta = load_checkpoint(path, backbone=OFFLINE_DEFAULT)
    assert model.config.feature_dim == make_backbone(OFFLINE_DEFAULT).dim
    assert "held_out" not in meta["data_description"]
    for held in ("pear", "eggplant", "cucumber"):  # held-out categories never trained on
        assert f"{held}/" not in meta["data_description"]


def test_tiny_training_run_learns_and_writes_a_loadable_checkpoint(tmp_path):
    from demo2robot.training.data import synthetic_training_set
    from demo2robot.training.train import TrainConfig, save, train

    data = synthetic_training_set(3, categories=["mug", "banana"])
    config = TrainConfig(width=16, blocks=1, out_dim=8, epochs=2, variants=1, batch=4, pairs=256, lr=3e-3,
                         vertices_min=300, vertices_max=400, render={"resolution": 96})
    logs = []
    result = train(data, config, epoch_done=logs.append)
    assert [e.epoch for e in logs] == [1, 2] and all(np.isfinite(e.val_auc) for e in logs)
    assert logs[-1].semantic < 0  # -cos with D_semantic: positively correlated already
    save(result, tmp_path / "t.pt", data, config)
    model, meta = load_checkpoint(tmp_path / "t.pt", backbone="colour")
    assert meta["training"]["best_epoch"] in (1, 2) and "mug/mug_000" in meta["data_description"]
    with pytest.raises(ValueError, match="held-out"):
        synthetic_training_set(3, categories=["pear"])
