"""Refiner checkpoints: weights plus the config, the backbone they were trained on, and a hash
of the training-data description, so a checkpoint never silently runs on the wrong features."""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import torch
from pydantic import ValidationError

from demo2robot.errors import InputError
from demo2robot.io.atomic import atomic_output
from demo2robot.refine.model import Refiner, RefinerConfig

FORMAT = "demo2robot-refiner"
VERSION = 1
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "models"


def shipped_checkpoint(backbone: str) -> Path | None:
    """The checkpoint in the package for this backbone, if one ships."""
    path = SHIPPED_DIR / f"refiner-{backbone}.pt"
    return path if path.exists() else None


def data_hash(description: str) -> str:
    return hashlib.sha256(description.encode()).hexdigest()[:16]


def save_checkpoint(model: Refiner, path: str | Path, data_description: str, training: dict) -> None:
    """float16 weights (half the size; the features are unit-normalised, so the rounding is harmless)."""
    state = {k: (v.half() if v.is_floating_point() and not k.startswith("input_") else v) for k, v in model.state_dict().items()}
    payload = {"format": FORMAT, "version": VERSION, "config": model.config.model_dump(), "state": state,
               "data_description": data_description, "data_hash": data_hash(data_description), "training": training}
    buf = io.BytesIO()
    torch.save(payload, buf)
    with atomic_output(Path(path)) as tmp:
        tmp.write_bytes(buf.getvalue())


def load_checkpoint(path: str | Path, backbone: str | None = None) -> tuple[Refiner, dict]:
    """(model in eval mode, metadata). Refuses a checkpoint trained on another backbone."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "checkpoint does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated or foreign files
        raise InputError(path, f"not a readable checkpoint ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError(path, "not a demo2robot refiner checkpoint")
    if payload.get("version") != VERSION:
        raise InputError(path, f"checkpoint format version {payload.get('version')}, this demo2robot reads {VERSION}")
    try:
        config = RefinerConfig(**payload["config"])
    except (ValidationError, KeyError, TypeError) as exc:
        raise InputError(path, f"checkpoint config is invalid: {str(exc).splitlines()[0]}") from None
    if backbone is not None and config.backbone != backbone:
        raise InputError(path, f"checkpoint was trained on backbone '{config.backbone}', not '{backbone}' "
                               f"(use {_features_option(config.backbone)}, or train one for '{backbone}' with "
                               f"demo2robot train --backbone {backbone})")
    model = Refiner(config)
    try:
        model.load_state_dict({k: v.float() for k, v in payload["state"].items()})
    except (RuntimeError, KeyError, AttributeError) as exc:
        raise InputError(path, f"checkpoint weights do not fit its config: {str(exc).splitlines()[0]}") from None
    meta = {k: payload.get(k) for k in ("data_description", "data_hash", "training")}
    return model.eval(), meta


def _features_option(backbone: str) -> str:
    """The match options that select a backbone ('dinov2-small' is --features dinov2 --dinov2-size small)."""
    if backbone.startswith("dinov2-"):
        return f"--features dinov2 --dinov2-size {backbone.split('-', 1)[1]}"
    return f"--features {backbone}"
