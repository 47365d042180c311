"""Training under torchrun: two CPU processes on the gloo backend follow one process's trajectory."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from demo2robot.training.distributed import Ranks, pick_device
from demo2robot.training.train import batches
from helpers import assert_one_line_error, run_cli

# 6 samples in batches of 10 meshes (5 pairs): steps of 5 pairs (3 / 2 across two ranks) and of 1 pair
# (rank 1 has none and takes part at weight 0), both sides of the split a real run meets
TINY = ["--width", "16", "--blocks", "1", "--out-dim", "8", "--epochs", "2", "--variants", "3", "--batch", "10",
        "--pairs", "256", "--lr", "3e-3", "--vertices", "300,400", "--resolution", "96", "--device", "cpu"]


@pytest.fixture(scope="module")
def tiny_data():
    from demo2robot.training.data import synthetic_training_set

    # apple and banana slices remesh at once (a mug's take 80 s of redraws)
    return synthetic_training_set(3, categories=["apple", "banana"]).root


def _train(tmp_path, data, name, processes):
    out = tmp_path / f"{name}.pt"
    launch = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={processes}"] \
        if processes > 1 else [sys.executable]
    proc = subprocess.run([*launch, "-m", "demo2robot.training", "--data", str(data), *TINY, "--out", str(out)],
                          capture_output=True, text=True, env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return torch.load(out, weights_only=False), proc


def test_two_gloo_processes_follow_one_process_loss_trajectory(tmp_path, tiny_data):
    one, _ = _train(tmp_path, tiny_data, "one", 1)
    two, proc = _train(tmp_path, tiny_data, "two", 2)
    assert two["training"]["processes"] == 2 and one["training"]["processes"] == 1
    assert "2 processes on cpu" in proc.stdout and proc.stdout.count("checkpoint:") == 1  # rank 0 alone reports
    l1, l2 = np.array(one["training"]["step_losses"]), np.array(two["training"]["step_losses"])
    assert len(l1) == len(l2) == 4  # 2 epochs x (5 + 1 pairs)
    assert np.allclose(l1, l2, rtol=1e-5, atol=1e-6), (l1, l2)
    assert len(set(np.round(l1, 4))) == 4  # the steps differ: a trajectory, not one repeated number
    for key, value in one["state"].items():  # float16 in the checkpoint
        assert torch.allclose(value.float(), two["state"][key].float(), rtol=1e-2, atol=2e-3), key
    e1, e2 = one["training"]["epochs"], two["training"]["epochs"]
    assert [e["diffusing"] for e in e1] == [e["diffusing"] for e in e2]
    assert all(abs(a["val_auc"] - b["val_auc"]) < 0.01 for a, b in zip(e1, e2))


def test_a_different_seed_gives_a_different_trajectory_so_the_comparison_can_fail(tmp_path, tiny_data):
    from demo2robot.datasets.densecorr3d import DenseCorr3D
    from demo2robot.training.train import TrainConfig, train

    config = dict(width=16, blocks=1, out_dim=8, epochs=1, variants=3, batch=10, pairs=256, lr=3e-3,
                  vertices_min=300, vertices_max=400, render={"resolution": 96})
    data = DenseCorr3D(tiny_data)
    a = train(data, TrainConfig(**config, seed=0)).step_losses
    b = train(data, TrainConfig(**config, seed=1)).step_losses
    assert not np.allclose(a, b, rtol=1e-5, atol=1e-6)


def test_ranks_split_work_by_index_and_a_single_process_keeps_it_all():
    assert list(Ranks(1, 3).mine(8)) == [1, 4, 7]
    assert Ranks().gather(4, lambda k: k * k) == [0, 1, 4, 9]
    assert Ranks().total(1.5, 2.0) == [1.5, 2.0]
    assert pick_device("cpu").type == "cpu"
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            pick_device("cuda")


def test_the_batch_plan_depends_on_the_seed_only():
    class S:
        def __init__(self, cat, inst):
            self.category, self.instance = cat, inst

    pool = [S("a", i // 2) for i in range(6)] + [S("b", 9)]
    p1 = batches(pool, 4, np.random.default_rng(3))
    assert p1 == batches(pool, 4, np.random.default_rng(3))
    assert all(pool[i].category == pool[j].category for g in p1 for i, j in g)


def test_bad_train_options_are_one_line_errors(tmp_path):
    assert_one_line_error(run_cli("train", "--out", tmp_path / "x.pt", "--vertices", "300"), "--vertices")
    assert_one_line_error(run_cli("train", "--out", tmp_path / "x.pt", "--device", "tpu"), "--device tpu")
    assert not (tmp_path / "x.pt").exists()


def test_a_dinov2_refiner_trains_from_a_weights_folder_and_match_loads_it(tmp_path, tiny_data):
    """The path a user with the weights takes, on a tiny DINOv2 the test builds: train -> match --checkpoint."""
    import json

    from transformers import Dinov2Config, Dinov2Model

    folder = tmp_path / "dino"
    Dinov2Model(Dinov2Config(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, intermediate_size=64)).save_pretrained(folder)
    ckpt = tmp_path / "dino.pt"
    opts = [o if o != "2" else "1" for o in TINY]  # one epoch
    proc = run_cli("train", "--data", tiny_data, *opts, "--backbone", "dinov2-small", "--weights", folder, "--out", ckpt)
    assert proc.returncode == 0, proc.stderr
    assert "backbone dinov2-small" in proc.stdout
    from demo2robot.datasets.densecorr3d import DenseCorr3D

    a, b = [i.color_mesh_path for i in DenseCorr3D(tiny_data).split("val") if i.category == "apple"][:2]
    m = run_cli("match", a, b, "--out", tmp_path / "m.npz", "--features", "dinov2", "--dinov2-size", "small",
                "--weights", folder, "--checkpoint", ckpt, "--vertices", 300, "--resolution", 96, "--json")
    assert m.returncode == 0, m.stderr
    features = json.loads(m.stdout)["features"]
    assert features["backbone"] == "dinov2-small" and features["refiner"] and "dino.pt" in str(features["refiner"])
    # the checkpoint names its backbone: another size of DINOv2 is refused, in one line
    wrong = run_cli("match", a, b, "--out", tmp_path / "w.npz", "--features", "dinov2", "--dinov2-size", "base",
                    "--weights", folder, "--checkpoint", ckpt, "--vertices", 300)
    assert_one_line_error(wrong, "dinov2-small")
    assert not (tmp_path / "w.npz").exists()
