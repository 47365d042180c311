"""`execute` keeps each perception stage's result (the processed demo, the scanned target) keyed by
the content of its inputs, the settings and the code that produced it, so that editing a recipe's
moves re-plans in seconds instead of re-running perception. Entries live in the operator cache
(demo2robot/cache.py: $DEMO2ROBOT_CACHE, off disables it)."""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import pickle
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, TypeVar

import numpy as np

from demo2robot.cache import CACHE_VERSION, cache_dir

log = logging.getLogger(__name__)
T = TypeVar("T")
PACKAGE = Path(__file__).resolve().parents[1]
# the code each stage's result depends on: a change there must never be answered from an old entry
STAGE_CODE = {
    "demo": ("perception", "io", "geometry"),
    "scan": ("perception", "io", "geometry"),
    "match": ("matching", "features", "geometry", "refine", "models"),
}


def _compiled(p: Path) -> bool:
    # bytecode caches appear as modules are first imported (unless PYTHONDONTWRITEBYTECODE), so hashing
    # them made the next process's key differ from the one that wrote the entry; they only ever mirror
    # a .py that is hashed (a sourceless .pyc beside the code is imported, so it still counts)
    return "__pycache__" in p.parts


def _hash_path(h, path: Path) -> None:
    files = (sorted(p for p in path.rglob("*") if p.is_file() and not _compiled(p.relative_to(path)))
             if path.is_dir() else [path])
    for f in files:
        h.update(str(f.relative_to(path) if path.is_dir() else f.name).encode())
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)


@functools.lru_cache(maxsize=None)  # the source does not change while a process runs
def _code_hash(kind: str) -> str:
    h = hashlib.sha256()
    for part in STAGE_CODE[kind]:
        _hash_path(h, PACKAGE / part)
    return h.hexdigest()


def stage_key(kind: str, inputs: list, settings: object) -> str:
    """Inputs: files or folders (their bytes), or arrays (dtype, shape and bytes)."""
    h = hashlib.sha256(f"{CACHE_VERSION}/{kind}/{_code_hash(kind)}/{settings!r}".encode())
    for item in inputs:
        if isinstance(item, (str, Path)):
            _hash_path(h, Path(item))
        else:
            a = np.ascontiguousarray(item)
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
    return h.hexdigest()[:32]


def _entry(kind: str, inputs: list, settings: object) -> Path | None:
    root = cache_dir()
    return None if root is None else root / "stages" / kind / f"{stage_key(kind, inputs, settings)}.pkl"


def _read(path: Path | None):
    """The entry's value, or None when there is none (a corrupt or unreadable one counts as none)."""
    if path is None or not path.exists():
        return None
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError):
        return None


def lookup_stage(kind: str, inputs: list, settings: object):
    """The stage's kept result, or None: what a recipe check may know before any stage runs."""
    return _read(_entry(kind, inputs, settings))


def cached_stage(kind: str, inputs: list, settings: object, compute: Callable[[], T]) -> tuple[T, bool]:
    """(result, whether it came from the cache). A corrupt or unreadable entry is recomputed."""
    path = _entry(kind, inputs, settings)
    kept = _read(path)
    if kept is not None:  # no stage's result is None
        return kept, True
    if path is None:
        return compute(), False
    with _computing(path):
        kept = _read(path)  # another process may have kept it while this one waited
        if kept is not None:
            return kept, True
        value = compute()
        try:
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            with os.fdopen(fd, "wb") as fh:
                pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)  # readers never see a half-written entry
        except (OSError, pickle.PicklingError, TypeError, AttributeError):
            log.info("could not keep the %s stage in the cache (%s)", kind, path.parent.parent.parent)
    return value, False


@contextmanager
def _computing(path: Path):
    """Hold the entry's lock file while computing it: a second process (parallel bench trials on one
    demo) waits for the first's result instead of repeating minutes of perception. Without a writable
    folder or flock, there is no lock and at worst the work is done twice."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(path.with_suffix(".lock"), "a")
    except OSError:
        fh = None
    if fh is None:
        yield
        return
    with fh:  # closing the file (or the process dying) releases the lock
        try:
            import fcntl
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                log.info("waiting for another process computing this %s stage", path.parent.name)
                fcntl.flock(fh, fcntl.LOCK_EX)
        except (ImportError, OSError):
            pass
        yield
