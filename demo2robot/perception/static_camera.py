"""Is the camera fixed? A tripod camera sees its background (the table and what lies beyond it) at the
same depth in every frame, except where the hand and arm cover it; a moving camera sees it shift.
A fixed camera needs no odometry at all (identity poses), which is both faster and right: odometry on
a fixed view follows the moving arm."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StaticConfig:
    agree: float = 0.01  # m, or 1 % of the depth: a background pixel that stayed
    min_agreeing: float = 0.8  # of the first frame's valid pixels, in every frame (real tripod 0.98, sim orbits <= 0.52)
    max_median_change: float = 0.004  # m over the agreeing-or-not pixels that are still visible
    grey: float = 25.0  # 8-bit levels: a pixel that stayed looks the same (an orbit around the table's
    # normal leaves a flat table's depth image unchanged; only its texture shows the motion)
    stride: int = 4
    foreground: float = 0.012  # m nearer the camera than the background: something came in front


@dataclass(frozen=True)
class CameraMotion:
    static: bool
    worst_agreeing: float  # lowest per-frame fraction of background pixels that stayed
    worst_median_change: float  # m


def detect_static(colors: list[np.ndarray], depths: list[np.ndarray], config: StaticConfig = StaticConfig()) -> CameraMotion:
    """Compare every frame with the first on a pixel grid. Pixels covered by something new (nearer) are
    not evidence of motion; pixels that moved away, or whose brightness changed, are."""
    s = config.stride
    ref = depths[0][::s, ::s]
    ref_grey = colors[0][::s, ::s].astype(np.float32).mean(axis=2)
    valid = ref > 0
    worst_agree, worst_change = 1.0, 0.0
    for c, d in zip(colors[1:], depths[1:]):
        cur = d[::s, ::s]
        grey = c[::s, ::s].astype(np.float32).mean(axis=2)
        both = valid & (cur > 0)
        if both.sum() < 0.2 * valid.sum():
            return CameraMotion(False, 0.0, float("inf"))
        diff = cur[both] - ref[both]
        tol = np.maximum(config.agree, 0.01 * ref[both])
        occluded = diff < -tol  # nearer: a hand in front of the background, not camera motion
        stayed = (np.abs(diff) <= tol) & (np.abs(grey[both] - ref_grey[both]) <= config.grey)
        agree = float(stayed.sum()) / max(1, int((~occluded).sum()))
        change = float(np.median(np.abs(diff[~occluded]))) if (~occluded).any() else 0.0
        worst_agree, worst_change = min(worst_agree, agree), max(worst_change, change)
    static = worst_agree >= config.min_agreeing and worst_change <= config.max_median_change
    return CameraMotion(bool(static), round(worst_agree, 3), round(worst_change, 5))


def background_depth(depths: list[np.ndarray]) -> np.ndarray:
    """Per-pixel far-most valid depth over the frames given (the scene behind anything passing in front);
    the median of the valid readings where a pixel has several, against flicker."""
    import warnings
    stack = np.stack(depths).astype(np.float32)
    stack[stack <= 0] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a pixel never seen: "All-NaN slice"
        bg = np.nanmedian(stack, axis=0)
    return np.nan_to_num(bg, nan=0.0)


def in_front(depth: np.ndarray, background: np.ndarray, margin: float) -> np.ndarray:
    """Pixels nearer than the background by `margin` (or seen where the background had no depth)."""
    return (depth > 0) & ((background <= 0) | (depth < background - margin))
