"""A refiner checkpoint's score by the trainer's own criterion, on the VALIDATION split: the training
set's validation instances (generator seed 1, 4 per category, never trained on), ordered pairs
without self-pairs, functional map at k = 10 without ZoomOut. The figure each training epoch prints,
for a checkpoint trained elsewhere or earlier (the shipped one).

    .venv/bin/python benchmarks/bench_refiner_val.py CKPT.pt [CKPT.pt ...]
"""

from __future__ import annotations

import sys
import time

from demo2robot.refine.checkpoint import load_checkpoint
from demo2robot.refine.diffusionnet import diffusing_channels
from demo2robot.training.data import synthetic_training_set
from demo2robot.training.train import TrainConfig, Validator, lifting_extractor


def main() -> None:
    data = synthetic_training_set(14)
    validator = None
    for path in sys.argv[1:]:
        t0 = time.perf_counter()
        model, _ = load_checkpoint(path, backbone="colour")
        if validator is None:  # the samples depend on the backbone and input layout only
            validator = Validator(data.split("val"), lifting_extractor(TrainConfig()), model.config)
        print(f"{path}: validation AUC {validator(model):.4f}, channels diffusing per block "
              f"{diffusing_channels(model)} ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
