"""Correspondence picture: source coloured by its coordinates, target by its matched source point's colour."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.io.atomic import atomic_output


def coordinate_colors(vertices: np.ndarray) -> np.ndarray:
    """RGB = vertex position rescaled to the unit cube, the field's usual map visualisation."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    return np.clip((vertices - lo) / np.maximum(hi - lo, 1e-12), 0, 1)


def principal_frame(vertices: np.ndarray) -> np.ndarray:
    """Vertices rotated (det +1, never mirrored) so the longest axis is horizontal in the view."""
    centred = vertices - vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    if np.linalg.det(vt) < 0:
        vt[2] *= -1
    # Third-moment sign fix so two similar shapes face the same way.
    proj = centred @ vt.T
    for axis in (0, 1):
        if np.sum(proj[:, axis] ** 3) < 0:
            vt[axis] *= -1
            vt[2] *= -1
    return centred @ vt.T


def _draw(ax, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray, title: str) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tris = vertices[faces]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    shade = 0.45 + 0.55 * np.abs(normals @ light)  # two-sided Lambert so open meshes read well
    face_colors = np.clip(colors[faces].mean(axis=1) * shade[:, None], 0, 1)
    ax.add_collection3d(Poly3DCollection(tris, facecolors=face_colors, edgecolors="none", linewidths=0))
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1), zoom=1.5)
    ax.view_init(elev=20, azim=-60)
    ax.set_axis_off()
    ax.set_title(title, fontsize=10)


def render_correspondence(
    source: Mesh, target: Mesh, target_to_source: np.ndarray, path: str | Path, title: str = ""
) -> Path:
    """Write a PNG with the source (left) and the target coloured through the map (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    src_v = principal_frame(source.vertices)
    tgt_v = principal_frame(target.vertices)
    src_colors = coordinate_colors(src_v)
    fig = plt.figure(figsize=(10, 4.6), dpi=110)
    _draw(fig.add_subplot(1, 2, 1, projection="3d"), src_v, source.faces, src_colors,
          f"source: {source.name or 'mesh'} ({source.n_vertices} vertices)")
    _draw(fig.add_subplot(1, 2, 2, projection="3d"), tgt_v, target.faces, src_colors[target_to_source],
          f"target: {target.name or 'mesh'} ({target.n_vertices} vertices), colours via the map")
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
