"""The two synthetic splits the matcher's benchmarks choose and score on (imported by the bench scripts)."""

from __future__ import annotations

from demo2robot.datasets.densecorr3d import DenseCorr3D


def synthetic_split(split: str) -> DenseCorr3D:
    """val: the training set's validation instances (generator seed 1, 4 per category, never trained
    on): choose settings here. test: the bench's suite (`demo2robot bench --suite synthetic`: seed 0,
    8 instances, 6 held out), scored once per change that ships."""
    if split == "val":
        from demo2robot.training.data import synthetic_training_set
        return DenseCorr3D(synthetic_training_set(14).root)
    from demo2robot.cli import synthetic_root
    from demo2robot.datasets.synthetic.generate import generate_dataset
    root = synthetic_root(0, 8, 6)
    generate_dataset(root, None, 8, 6, 0, lambda s: None)
    return DenseCorr3D(root)
