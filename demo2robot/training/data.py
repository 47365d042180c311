"""The synthetic training set: generator instances disjoint from the benchmark's (another seed),
of the categories that are not held out, so held-out categories are never seen in training."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from demo2robot.cache import cache_dir
from demo2robot.datasets.densecorr3d import DenseCorr3D
from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import GENERATOR_VERSION, generate_dataset

TRAIN_SEED = 1  # the benchmark uses seed 0
VAL_INSTANCES = 4  # per category: 12 ordered pairs without self-pairs to choose by


def training_root(instances: int, seed: int = TRAIN_SEED) -> Path:
    base = cache_dir() or Path(".demo2robot-cache")
    return base / "datasets" / f"synthetic-train-v{GENERATOR_VERSION}-s{seed}-n{instances}"


def synthetic_training_set(instances: int = 14, seed: int = TRAIN_SEED, categories: list[str] | None = None,
                           progress: Callable[[str], None] | None = None) -> DenseCorr3D:
    names = categories or [n for n, c in CATEGORIES.items() if not c.held_out]
    held = [n for n in names if CATEGORIES[n].held_out]
    if held:
        raise ValueError(f"held-out categories are never trained on: {', '.join(held)}")
    val = min(VAL_INSTANCES, max(0, instances - 1))
    root = generate_dataset(training_root(instances, seed), names, instances, 1, seed, progress,
                            split_rule=lambda n, held_out: (n - val, val, 0))
    return DenseCorr3D(root)
