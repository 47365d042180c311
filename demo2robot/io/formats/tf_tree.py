"""The transform between two frames of a static TF tree (/tf_static), through any chain of parents."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Edge:
    parent: str
    child: str
    T_parent_child: np.ndarray  # (4, 4): p_parent = T p_child, as a TransformStamped says


def transform_between(edges: list[Edge], target: str, source: str) -> np.ndarray | None:
    """T_target_source (p_target = T p_source), or None when the two frames are not connected."""
    target, source = target.lstrip("/"), source.lstrip("/")  # ROS 1 frame ids may start with '/'
    links: dict[str, list[tuple[str, np.ndarray]]] = {}
    for e in edges:
        p, c = e.parent.lstrip("/"), e.child.lstrip("/")
        links.setdefault(p, []).append((c, e.T_parent_child))
        links.setdefault(c, []).append((p, np.linalg.inv(e.T_parent_child)))
    poses = {target: np.eye(4)}  # T_target_frame
    queue = deque([target])
    while queue:
        frame = queue.popleft()
        for other, T_frame_other in links.get(frame, []):
            if other not in poses:
                poses[other] = poses[frame] @ T_frame_other
                queue.append(other)
    return poses.get(source)
