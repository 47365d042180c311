"""Colour-transfer picture: the source and the target coloured from it, each from two sides."""

from __future__ import annotations

from pathlib import Path

from demo2robot.geometry.mesh import Mesh
from demo2robot.viz.render import draw_mesh, figure, save_figure


def render_color_transfer(source: Mesh, colored_target: Mesh, path: str | Path) -> Path:
    fig = figure(9, 4.6)
    for col, (mesh, title) in enumerate(((source, "source"), (colored_target, "target, colours from the source"))):
        for row, azim in enumerate((-60.0, 120.0)):
            ax = fig.add_subplot(2, 2, 1 + col + 2 * row, projection="3d")
            draw_mesh(ax, mesh.vertices, mesh.faces, mesh.vertex_colors, title if row == 0 else "", azim=azim)
    fig.tight_layout()
    return save_figure(fig, path)
