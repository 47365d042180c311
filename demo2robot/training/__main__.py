"""`python -m demo2robot.training [train options]`: the train command as a module, which is what
torchrun starts on every rank (torchrun --nproc-per-node N -m demo2robot.training --out CKPT.pt)."""

import sys

from demo2robot.cli import main

sys.argv[1:1] = ["train"]
main()
