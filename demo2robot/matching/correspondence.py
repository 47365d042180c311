"""The map file that `demo2robot match` writes: MAP.npz, the contract later stages read.

target_to_source[i]: source-file vertex matched to target-file vertex i (both in file order).
source_to_target[j]: likewise from source to target.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.io.atomic import atomic_output


@dataclass(frozen=True)
class Correspondence:
    target_to_source: np.ndarray
    source_to_target: np.ndarray
    fmap: np.ndarray  # (k_N, k_M) functional map on the remeshed bases
    features: str

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        with atomic_output(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(
                    fh,
                    target_to_source=self.target_to_source.astype(np.int64),
                    source_to_target=self.source_to_target.astype(np.int64),
                    fmap=self.fmap,
                    features=np.array(self.features),
                )
        return path

    @staticmethod
    def load(path: str | Path) -> "Correspondence":
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                return Correspondence(data["target_to_source"], data["source_to_target"], data["fmap"], str(data["features"]))
        except FileNotFoundError:
            raise InputError(path, "no such file") from None
        except (KeyError, ValueError, OSError) as exc:
            raise InputError(path, f"not a demo2robot map file ({exc})") from None
