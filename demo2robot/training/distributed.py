"""Where a training process sits: alone, or one of torchrun's ranks (DistributedDataParallel).

torchrun sets RANK, WORLD_SIZE and LOCAL_RANK; without them this is a single process and no
process group is made. Work that is a list of independent items (augmented samples, validation
samples, validation pairs) is split by index across ranks and gathered back in order, so every rank
ends with the same list a single process would have built.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable, TypeVar

import torch
import torch.distributed as dist

T = TypeVar("T")


@dataclass(frozen=True)
class Ranks:
    rank: int = 0
    world: int = 1
    device: torch.device = torch.device("cpu")

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world > 1

    def mine(self, n: int) -> range:
        """The item indices this rank computes: every world-th, from its rank."""
        return range(self.rank, n, self.world)

    def gather(self, n: int, compute: Callable[[int], T]) -> list[T]:
        """[compute(0), ..., compute(n - 1)], each item computed on one rank, on every rank."""
        local = {k: compute(k) for k in self.mine(n)}
        if not self.distributed:
            return [local[k] for k in range(n)]
        parts: list[dict[int, T] | None] = [None] * self.world
        dist.all_gather_object(parts, local)
        merged = {k: v for part in parts for k, v in part.items()}
        return [merged[k] for k in range(n)]

    def total(self, *values: float) -> list[float]:
        """Sums over ranks of a few floats (per-step losses for the log)."""
        if not self.distributed:
            return list(values)
        t = torch.tensor(values, dtype=torch.float64, device=self.device)
        dist.all_reduce(t)
        return t.tolist()

    def barrier(self) -> None:
        """Every rank waits here for the others."""
        if self.distributed:
            dist.barrier()


def pick_device(choice: str, local_rank: int = 0) -> torch.device:
    """'auto': this rank's GPU when CUDA is there, else the CPU."""
    if choice == "auto":
        choice = "cuda" if torch.cuda.is_available() else "cpu"
    if choice == "cuda":
        if not torch.cuda.is_available():
            raise ValueError("--device cuda: no CUDA device is visible to torch")
        return torch.device("cuda", local_rank)
    if choice == "cpu":
        return torch.device("cpu")
    raise ValueError(f"--device {choice}: expected auto, cpu or cuda")


def start(device_choice: str = "auto") -> Ranks:
    """The process group torchrun asks for (NCCL on GPUs, gloo on CPUs), or a single process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    device = pick_device(device_choice, local)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return Ranks(rank, world, device)


def stop(ranks: Ranks) -> None:
    if ranks.distributed and dist.is_initialized():
        dist.destroy_process_group()
