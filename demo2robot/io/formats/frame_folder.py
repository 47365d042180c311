"""A folder of colour images and 16-bit depth PNGs (registered to colour) as a Recording.

Layouts, tried in this order:
  TUM RGB-D   rgb/ + depth/ + rgb.txt + depth.txt (stamped lists; depth 5000 units per metre)
  subfolders  color/ (or colour/, rgb/, image/) + depth/, paired by file name (000000.jpg + 000000.png)
  flat        NAME_color.EXT + NAME_depth.EXT side by side (also color_NAME, NAME.color.EXT: the colour or
              depth word is one `_`/`-`/`.`-separated part of the name); a file's extension does not
              decide how it decodes (DexYCB's `_color.png` files are JPEG data)
Intrinsics from --intrinsics or a file in the folder (intrinsics.json, camera.yaml, ...); stamps from
the TUM lists, else frame index / fps.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.io.formats.intrinsics_spec import FOLDER_FILES, find_intrinsics_file, read_intrinsics_file
from demo2robot.io.formats.options import ReadOptions
from demo2robot.io.formats.pairing import pair_nearest
from demo2robot.io.recording import Recording, RecordingMetadata, RGBDFrame

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
COLOR_DIRS = ("color", "colour", "rgb", "image", "images")
DEPTH_DIRS = ("depth",)
COLOR_WORDS = ("color", "colour", "rgb")
DEPTH_WORDS = ("depth",)
DEFAULT_DEPTH_SCALE = 0.001  # millimetres
TUM_DEPTH_SCALE = 1 / 5000  # TUM RGB-D: 5000 units per metre


@dataclass(frozen=True)
class FramePair:
    color: Path
    depth: Path
    stamp_ns: int | None  # None: index / fps


@dataclass(frozen=True)
class FolderLayout:
    name: str  # tum | subfolders | flat
    pairs: list[FramePair]
    depth_scale: float  # the layout's own (before --depth-scale)


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _natural(key: str) -> tuple:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", key))


def _without_word(stem: str, words: tuple[str, ...]) -> str | None:
    """The name with its colour/depth part taken out, or None when it has none."""
    parts = re.split(r"([_.\-])", stem)
    for i, part in enumerate(parts):
        if part.lower() in words:
            rest = parts[:max(i - 1, 0)] + parts[i + 1:] if i > 0 else parts[i + 2:]
            return "".join(rest)
    return None


def _read_tum_list(path: Path) -> list[tuple[int, str]]:
    rows = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        if len(fields) < 2:
            raise InputError(path, f"line {line!r} is not 'timestamp filename'")
        try:
            rows.append((int(Decimal(fields[0]) * 1_000_000_000), fields[1]))  # exact: a float loses the ns
        except (ValueError, ArithmeticError):
            raise InputError(path, f"line {line!r} does not start with a timestamp in seconds") from None
    return rows


def find_layout(folder: Path, options: ReadOptions) -> FolderLayout:
    if (folder / "rgb.txt").is_file() and (folder / "depth.txt").is_file():
        colors, depths = _read_tum_list(folder / "rgb.txt"), _read_tum_list(folder / "depth.txt")
        pairs = pair_nearest(np.array([s for s, _ in colors], np.int64), np.array([s for s, _ in depths], np.int64),
                             options.pair_tolerance_ns)
        if not pairs:
            raise InputError(folder, f"no rgb.txt entry has a depth.txt entry within {options.pair_tolerance_ns / 1e6:g} ms")
        return FolderLayout("tum", [FramePair(folder / colors[i][1], folder / depths[j][1], colors[i][0])
                                    for i, j in pairs], TUM_DEPTH_SCALE)
    color_dir = next((folder / d for d in COLOR_DIRS if (folder / d).is_dir()), None)
    depth_dir = next((folder / d for d in DEPTH_DIRS if (folder / d).is_dir()), None)
    if color_dir is not None or depth_dir is not None:
        colors = _images(color_dir) if color_dir else []
        depths = {p.stem: p for p in _images(depth_dir)} if depth_dir else {}
        if not colors:
            raise InputError(folder, f"has no colour images in {', '.join(d + '/' for d in COLOR_DIRS)}"
                             + (f" (depth/ has {len(depths)})" if depths else ""))
        if not depths:
            raise InputError(folder, f"has {len(colors)} colour images in {color_dir.name}/ but no depth images "
                                     "(expected depth/ with 16-bit PNGs of the same names)")
        pairs = [FramePair(c, depths[c.stem], None) for c in sorted(colors, key=lambda p: _natural(p.stem))
                 if c.stem in depths]
        if not pairs:
            raise InputError(folder, f"no colour image in {color_dir.name}/ has a depth image of the same name in "
                                     f"depth/ (e.g. {colors[0].name})")
        return FolderLayout("subfolders", pairs, DEFAULT_DEPTH_SCALE)
    images = _images(folder)
    colors = {k: p for p in images if (k := _without_word(p.stem, COLOR_WORDS)) is not None}
    depths = {k: p for p in images if (k := _without_word(p.stem, DEPTH_WORDS)) is not None}
    if not colors:
        raise InputError(folder, "has no colour images (layouts: NAME_color.png + NAME_depth.png, color/ + depth/, "
                                 "TUM rgb/ + depth/ + rgb.txt + depth.txt)")
    if not depths:
        raise InputError(folder, f"has {len(colors)} colour images but no depth images (expected NAME_depth.png "
                                 f"beside {next(iter(colors.values())).name})")
    keys = sorted((k for k in colors if k in depths), key=_natural)
    if not keys:
        raise InputError(folder, f"no colour image has a depth image of the same name (e.g. "
                                 f"{next(iter(colors.values())).name}, {next(iter(depths.values())).name})")
    return FolderLayout("flat", [FramePair(colors[k], depths[k], None) for k in keys], DEFAULT_DEPTH_SCALE)


def _read_color(path: Path) -> np.ndarray:
    import cv2
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)  # decodes by content, whatever the extension says
    if bgr is None:
        raise InputError(path, "colour image does not decode")
    return bgr[..., ::-1].copy()


def _read_depth(path: Path, scale: float) -> np.ndarray:
    import cv2
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise InputError(path, "depth image does not decode")
    if raw.ndim != 2:
        raise InputError(path, f"depth image has {raw.shape[2]} channels; expected one (16-bit depth units)")
    if raw.dtype == np.uint16:
        return raw.astype(np.float32) * np.float32(scale)
    if raw.dtype == np.float32:  # a float TIFF is metres already
        return np.where(np.isfinite(raw) & (raw > 0), raw, 0).astype(np.float32)
    raise InputError(path, f"depth image is {raw.dtype} ({'8-bit' if raw.dtype == np.uint8 else 'unsupported'}); "
                           "expected 16-bit depth units (uint16 PNG)")


def read_frame_folder(folder: Path, options: ReadOptions) -> Recording:
    if not any(folder.iterdir()):
        raise InputError(folder, "folder is empty (expected colour images, 16-bit depth PNGs and intrinsics)")
    layout = find_layout(folder, options)
    spec = options.intrinsics
    if spec is None:
        file = find_intrinsics_file(folder)
        if file is None:
            raise InputError(folder, f"no intrinsics for this folder of frames: give --intrinsics fx,fy,cx,cy or put "
                                     f"{' / '.join(FOLDER_FILES[:2])} or camera.yaml in it")
        spec = read_intrinsics_file(file)
    scale = options.depth_scale or layout.depth_scale
    frames = []
    intr = None
    for k, pair in enumerate(layout.pairs):
        color, depth = _read_color(pair.color), _read_depth(pair.depth, scale)
        if color.shape[:2] != depth.shape:
            raise InputError(folder, f"{pair.color.name} is {color.shape[1]}x{color.shape[0]} but {pair.depth.name} is "
                                     f"{depth.shape[1]}x{depth.shape[0]} (depth must be registered to colour)")
        if intr is None:
            try:
                intr = spec.for_size(color.shape[1], color.shape[0])
            except ValueError as exc:
                raise InputError(folder, str(exc)) from None
        elif (intr.width, intr.height) != (color.shape[1], color.shape[0]):
            raise InputError(folder, f"{pair.color.name} is {color.shape[1]}x{color.shape[0]}, earlier frames "
                                     f"{intr.width}x{intr.height}")
        stamp = pair.stamp_ns if pair.stamp_ns is not None else round(k * 1e9 / options.fps)
        frames.append(RGBDFrame(k, int(stamp), color, depth))
    if all(not np.any(f.depth) for f in frames):
        raise InputError(folder, "every depth image is zero")
    meta = RecordingMetadata(device="unknown", depth_scale=float(scale),
                             extra={"source_format": f"frame-folder ({layout.name})", "fps": repr(options.fps)})
    return Recording(folder, meta, intr, frames, None, False)
