"""Correspondence picture: source coloured by its coordinates, target by its matched source point's colour."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.viz.render import draw_mesh, draw_points, figure, save_figure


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


def render_correspondence(
    source: Mesh,
    target: Mesh,
    target_to_source: np.ndarray,
    path: str | Path,
    title: str = "",
    source_keypoints: np.ndarray | None = None,
    source_to_target: np.ndarray | None = None,
) -> Path:
    """Write a PNG with the source (left) and the target coloured through the map (right).

    source_keypoints: source vertex indices to mark; on the target they are drawn where
    source_to_target sends them (required with keypoints), in the same colours.
    """
    src_v = principal_frame(source.vertices)
    tgt_v = principal_frame(target.vertices)
    src_colors = coordinate_colors(src_v)
    fig = figure(10, 4.6)
    ax_s = draw_mesh(fig.add_subplot(1, 2, 1, projection="3d"), src_v, source.faces, src_colors,
                     f"source: {source.name or 'mesh'} ({source.n_vertices} vertices)")
    ax_t = draw_mesh(fig.add_subplot(1, 2, 2, projection="3d"), tgt_v, target.faces, src_colors[target_to_source],
                     f"target: {target.name or 'mesh'} ({target.n_vertices} vertices), colours via the map")
    if source_keypoints is not None and len(source_keypoints):
        if source_to_target is None:
            raise ValueError("keypoints need the source_to_target map")
        kp = np.asarray(source_keypoints, np.int64)
        marks = _keypoint_palette(len(kp))
        labels = [str(i) for i in range(len(kp))]
        draw_points(ax_s, src_v[kp], marks, labels=labels)
        draw_points(ax_t, tgt_v[source_to_target[kp]], marks, labels=labels)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.text(0.5, 0.01, "colours: the source's position in its own principal frame (long axis -> red, second -> "
             "green, third -> blue); each target vertex takes the colour of the source point the map sends it to. "
             "Both meshes in their own canonical pose; numbered dots: keypoints.", ha="center", fontsize=7, wrap=True)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return save_figure(fig, path)


def _keypoint_palette(n: int) -> np.ndarray:
    import matplotlib

    return matplotlib.colormaps["tab10"](np.arange(n) % 10)[:, :3]
