"""Colour and depth frames paired by nearest stamp: separate streams never share stamps exactly."""

from __future__ import annotations

import numpy as np


def pair_nearest(color_ns: np.ndarray, depth_ns: np.ndarray, tolerance_ns: int) -> list[tuple[int, int]]:
    """(colour index, depth index) pairs, in colour-stamp order.

    Each colour frame takes the depth frame nearest in time if it is within the tolerance; a depth
    frame nearest to two colour frames (one stream dropped a frame) goes to the closer one only.
    """
    color_ns = np.asarray(color_ns, np.int64)
    depth_ns = np.asarray(depth_ns, np.int64)
    if len(color_ns) == 0 or len(depth_ns) == 0:
        return []
    order = np.argsort(depth_ns, kind="stable")
    sorted_d = depth_ns[order]
    right = np.clip(np.searchsorted(sorted_d, color_ns), 0, len(sorted_d) - 1)
    left = np.clip(right - 1, 0, len(sorted_d) - 1)
    pick = np.where(np.abs(sorted_d[left] - color_ns) <= np.abs(sorted_d[right] - color_ns), left, right)
    gap = np.abs(sorted_d[pick] - color_ns)
    best: dict[int, tuple[int, int]] = {}  # depth index -> (gap, colour index)
    for i in np.flatnonzero(gap <= tolerance_ns):
        j = int(order[pick[i]])
        if j not in best or gap[i] < best[j][0]:
            best[j] = (int(gap[i]), int(i))
    pairs = [(i, j) for j, (_, i) in best.items()]
    return sorted(pairs, key=lambda p: (color_ns[p[0]], p[0]))
