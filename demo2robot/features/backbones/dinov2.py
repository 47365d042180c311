"""DINOv2 (Oquab et al.) through Hugging Face transformers, from local files only.

Where the weights come from, first match wins:
  1. `weights` (the CLI's --weights DIR): a folder written by `save_pretrained` / `hf download --local-dir`;
  2. $DEMO2ROBOT_DINOV2: the same kind of folder;
  3. the standard Hugging Face cache ($HF_HOME/hub) entry for facebook/dinov2-<size>, read with
     local_files_only, so nothing is ever downloaded at run time.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.features.backbones.base import FeatureMaps

ENV_VAR = "DEMO2ROBOT_DINOV2"
PATCH = 14
MEAN = np.array([0.485, 0.456, 0.406], np.float32)  # ImageNet statistics DINOv2 was trained with
STD = np.array([0.229, 0.224, 0.225], np.float32)
WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")
BATCH = 5


def hub_id(size: str) -> str:
    return f"facebook/dinov2-{size}"


def how_to_supply(size: str) -> str:
    return (f"on a machine with internet run `hf download {hub_id(size)} --local-dir DIR` "
            f"(or huggingface-cli download), copy DIR here and pass --weights DIR or set {ENV_VAR}=DIR; "
            f"or use --features colour (offline)")


def check_folder(folder: Path) -> Path:
    if not folder.is_dir():
        raise InputError(folder, "DINOv2 weights folder does not exist")
    if not (folder / "config.json").exists():
        raise InputError(folder, "has no config.json (expected a Hugging Face DINOv2 folder from save_pretrained or hf download)")
    if not any((folder / f).exists() for f in WEIGHT_FILES):
        raise InputError(folder, f"has config.json but no {' or '.join(WEIGHT_FILES)}")
    return folder


def cached_folder(size: str) -> Path | None:
    """The Hugging Face cache snapshot of facebook/dinov2-<size> when it is complete, else None."""
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return None
    config = try_to_load_from_cache(hub_id(size), "config.json")
    if not isinstance(config, str):
        return None
    folder = Path(config).parent
    return folder if any((folder / f).exists() for f in WEIGHT_FILES) else None


def locate(size: str, weights: str | Path | None = None) -> Path | None:
    if weights:
        return check_folder(Path(weights))
    if os.environ.get(ENV_VAR):
        return check_folder(Path(os.environ[ENV_VAR]))
    return cached_folder(size)


def available(size: str, weights: str | Path | None = None) -> bool:
    """True when DINOv2 weights can be loaded without a download (for --features auto)."""
    try:
        return locate(size, weights) is not None
    except InputError:
        return False


class Dinov2:
    def __init__(self, size: str = "base", weights: str | Path | None = None):
        import torch
        from transformers import Dinov2Model

        folder = locate(size, weights)
        if folder is None:
            raise InputError(None, f"DINOv2-{size} weights not found locally; {how_to_supply(size)}")
        from transformers.utils import logging as hf_logging

        hf_logging.disable_progress_bar()  # its loading bar on stderr would break one-line errors and logs
        try:
            self.model = Dinov2Model.from_pretrained(str(folder), local_files_only=True).eval()
        except Exception as exc:  # transformers and safetensors raise many types for a broken folder
            raise InputError(folder, f"could not load DINOv2 weights: {str(exc).splitlines()[0]}") from None
        self.torch = torch
        self.size = size
        self.folder = folder
        self.dim = int(self.model.config.hidden_size)
        self.name = f"dinov2-{size}"

    def __call__(self, images: np.ndarray, masks: np.ndarray) -> FeatureMaps:
        torch = self.torch
        import torch.nn.functional as F

        size = images.shape[1]
        grid = max(1, size // PATCH)
        x = torch.from_numpy(((images - MEAN) / STD).astype(np.float32)).permute(0, 3, 1, 2)
        x = F.interpolate(x, size=(grid * PATCH, grid * PATCH), mode="bilinear", align_corners=False, antialias=True)
        outs = []
        with torch.no_grad():
            for i in range(0, len(x), BATCH):
                tokens = self.model(pixel_values=x[i:i + BATCH]).last_hidden_state[:, 1:]  # drop CLS
                tokens = tokens[:, -grid * grid:]  # register tokens, if any, come before the patches
                outs.append(tokens.transpose(1, 2).reshape(tokens.shape[0], -1, grid, grid))
        return FeatureMaps(torch.cat(outs).numpy().astype(np.float32), size / grid)
