"""Pair lists for public benchmarks: `source target source_gt target_gt [name]` per line.

Paths are relative to the list file. Ground-truth files hold one vertex index per line (or
per whitespace-separated token): `.vts` files are 1-based (the SHREC/FAUST/SMAL convention),
anything else 0-based. Row k of source_gt corresponds to row k of target_gt. `-` stands for
every vertex in order (meshes that share connectivity, like the camel poses).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError


@dataclass(frozen=True)
class PairSpec:
    source: Path
    target: Path
    source_gt: Path | None  # None: identity
    target_gt: Path | None
    name: str


def read_vertex_list(path: Path) -> np.ndarray:
    """Vertex indices from a ground-truth file, converted to 0-based."""
    if not path.exists():
        raise InputError(path, "no such file")
    try:
        values = np.array(path.read_text().split(), dtype=np.float64)
    except ValueError:
        raise InputError(path, "not a list of vertex indices") from None
    if values.size == 0:
        raise InputError(path, "file is empty")
    if np.any(values != np.round(values)):
        raise InputError(path, "vertex indices must be integers")
    idx = values.astype(np.int64)
    if path.suffix.lower() == ".vts":
        if idx.min() < 1:
            raise InputError(path, ".vts indices are 1-based, found 0 or less")
        idx = idx - 1
    elif idx.min() < 0:
        raise InputError(path, "negative vertex index")
    return idx


def read_pairs(path: str | Path) -> list[PairSpec]:
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file")
    base = path.parent
    specs = []
    for line_no, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) not in (4, 5):
            raise InputError(path, f"line {line_no}: expected 'source target source_gt target_gt [name]'")
        resolve = lambda p: None if p == "-" else (base / p)  # noqa: E731
        name = parts[4] if len(parts) == 5 else "pairs"
        specs.append(PairSpec(base / parts[0], base / parts[1], resolve(parts[2]), resolve(parts[3]), name))
    if not specs:
        raise InputError(path, "lists no pairs")
    return specs


def ground_truth_rows(spec: PairSpec, n_source: int, n_target: int) -> tuple[np.ndarray, np.ndarray]:
    src = np.arange(n_source) if spec.source_gt is None else read_vertex_list(spec.source_gt)
    tgt = np.arange(n_target) if spec.target_gt is None else read_vertex_list(spec.target_gt)
    if len(src) != len(tgt):
        where = spec.target_gt or spec.source_gt or spec.target
        raise InputError(where, f"{len(tgt)} target ground-truth rows but {len(src)} source rows"
                                + (" ('-' needs meshes with the same vertex count)" if where == spec.target else ""))
    if src.max() >= n_source:
        raise InputError(spec.source_gt or spec.source, f"vertex index {src.max()} beyond the source's {n_source} vertices")
    if tgt.max() >= n_target:
        raise InputError(spec.target_gt or spec.target, f"vertex index {tgt.max()} beyond the target's {n_target} vertices")
    return src, tgt
