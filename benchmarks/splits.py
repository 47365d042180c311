"""The synthetic splits the matcher's benchmarks choose and score on (imported by the bench scripts)."""

from __future__ import annotations

from demo2robot.datasets.densecorr3d import DenseCorr3D

VAL_HELD_OUT_INSTANCES = 5  # per held-out category: 20 ordered pairs without self-pairs
# val-held-out-wide: a second draw of the held-out categories at a seed nothing else uses, 8 each
# (56 ordered pairs per category): the first (5 each) had the pear and eggplant right in every row
WIDE_SEED, WIDE_INSTANCES = 2, 8


def listed_as(split: str) -> str:
    """The dataset's list that holds a split's shapes: the val-held-out draws hold out every category, so
    all of theirs are in "test", as in the bench's suite."""
    return "val" if split == "val" else "test"


def synthetic_split(split: str) -> DenseCorr3D:
    """val: the training set's validation instances (generator seed 1, 4 per category, never trained
    on): choose settings here. val-held-out: the held-out categories (pear, eggplant, cucumber, never
    trained on) drawn at the training seed 1, so none is a test instance (the test draws them at seed
    0): choose here what the held-out goal depends on. val-held-out-wide: the same categories drawn
    again at seed 2, 8 each. test: the bench's suite (`demo2robot bench --suite synthetic`: seed 0, 8
    instances, 6 held out), scored once per change that ships."""
    if split == "val":
        from demo2robot.training.data import synthetic_training_set
        return DenseCorr3D(synthetic_training_set(14).root)
    from demo2robot.cli import synthetic_root
    from demo2robot.datasets.synthetic.categories import CATEGORIES
    from demo2robot.datasets.synthetic.generate import generate_dataset
    if split in ("val-held-out", "val-held-out-wide"):
        from demo2robot.training.data import TRAIN_SEED
        seed, n = (TRAIN_SEED, VAL_HELD_OUT_INSTANCES) if split == "val-held-out" else (WIDE_SEED, WIDE_INSTANCES)
        # held-out categories only: all in the dataset's "test" list with nothing to train on, so
        # DenseCorr3D.held_out() names them, as in the bench's suite
        root = synthetic_root(seed, 0, n)
        generate_dataset(root, [name for name, c in CATEGORIES.items() if c.held_out], 0, n, seed, lambda s: None)
        return DenseCorr3D(root)
    root = synthetic_root(0, 8, 6)
    generate_dataset(root, None, 8, 6, 0, lambda s: None)
    return DenseCorr3D(root)
