"""Semantic-group picture: each group in its own colour, from two opposite viewpoints."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.viz.correspondence import principal_frame
from demo2robot.viz.render import draw_mesh, figure, save_figure


def group_colors(labels: np.ndarray, n_groups: int) -> np.ndarray:
    import matplotlib

    palette = matplotlib.colormaps["tab20"](np.arange(max(n_groups, 1)) % 20)[:, :3]
    colors = np.full((len(labels), 3), 0.5)
    has = labels >= 0
    colors[has] = palette[labels[has]]
    return colors


def render_groups(mesh: Mesh, labels: np.ndarray, names: list[str], path: str | Path, title: str = "") -> Path:
    import matplotlib.patches as mpatches

    v = principal_frame(mesh.vertices)
    colors = group_colors(labels, len(names))
    fig = figure(10, 4.8)
    for i, azim in enumerate((-60, 120)):
        draw_mesh(fig.add_subplot(1, 2, i + 1, projection="3d"), v, mesh.faces, colors, "front" if i == 0 else "back", azim=azim)
    handles = [mpatches.Patch(color=group_colors(np.array([g]), len(names))[0], label=f"{g}: {n} ({int((labels == g).sum())})")
               for g, n in enumerate(names)]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(names), 4), fontsize=7)
    fig.suptitle(title or mesh.name, fontsize=11)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return save_figure(fig, path)
