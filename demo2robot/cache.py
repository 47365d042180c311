"""On-disk cache of derived arrays (spectral bases, geodesics), keyed by a content hash.

The folder is $DEMO2ROBOT_CACHE, else $XDG_CACHE_HOME/demo2robot, else ~/.cache/demo2robot.
DEMO2ROBOT_CACHE=off disables it.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

# Bump when the meaning of a cached entry changes, so old entries are never read back.
CACHE_VERSION = "2"


def cache_dir() -> Path | None:
    env = os.environ.get("DEMO2ROBOT_CACHE")
    if env is not None:
        return None if env.strip().lower() in {"off", "0", "none", ""} else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "demo2robot"


def content_key(*arrays: np.ndarray, **params: object) -> str:
    """Hash of the arrays' dtype, shape and bytes plus the keyword parameters."""
    h = hashlib.sha256(CACHE_VERSION.encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    h.update(repr(sorted(params.items())).encode())
    return h.hexdigest()[:32]


def cached_arrays(kind: str, key: str, compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Return the arrays stored under (kind, key), computing and storing them on a miss."""
    root = cache_dir()
    if root is None:
        return compute()
    path = root / kind / f"{key}.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                return {name: data[name] for name in data.files}
        except (OSError, ValueError, EOFError):
            pass  # a corrupt entry is recomputed and overwritten
    arrays = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)  # readers never see a half-written entry
    except OSError:
        pass  # a read-only cache folder only costs recomputation
    return arrays
