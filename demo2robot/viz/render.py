"""Headless mesh drawing with matplotlib (CPU, no display): shaded faces in a 3D axis."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.io.atomic import atomic_output


def figure(width: float, height: float):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.figure(figsize=(width, height), dpi=110)


def save_figure(fig, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def draw_mesh(ax, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray, title: str = "",
              elev: float = 20.0, azim: float = -60.0):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tris = vertices[faces]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    shade = 0.45 + 0.55 * np.abs(normals @ light)  # two-sided Lambert so open meshes read well
    face_colors = np.clip(colors[faces].mean(axis=1) * shade[:, None], 0, 1)
    # Back-face culling: matplotlib sorts polygons by depth only roughly, so far faces
    # otherwise bleed through near ones. Meshes without consistent orientation keep all.
    e, a = np.radians(elev), np.radians(azim)
    eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    facing = normals @ eye > -0.05
    if facing.mean() > 0.3:
        tris, face_colors = tris[facing], face_colors[facing]
    ax.add_collection3d(Poly3DCollection(tris, facecolors=face_colors, edgecolors="none", linewidths=0))
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1), zoom=1.5)
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    ax.set_title(title, fontsize=10)
    return ax


def draw_points(ax, points: np.ndarray, colors, size: float = 40.0, labels: list[str] | None = None) -> None:
    """Keypoints on top of a drawn mesh (depth-sorting is matplotlib's: drawn last, shown on top)."""
    ax.scatter(points[:, 0], points[:, 1], points[:, 2], c=colors, s=size, edgecolors="black", linewidths=0.6,
               depthshade=False, zorder=10)
    for i, p in enumerate(points if labels else []):
        ax.text(p[0], p[1], p[2], f" {labels[i]}", fontsize=7, zorder=11)


