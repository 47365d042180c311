"""The scan's picture: the chosen target and the other fused objects, in their fused colours, each
titled with its size, so that a wrong choice (or a fold of cloth taken for an object) shows at once."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.viz.render import draw_mesh, figure, save_figure


def render_scan(scan, path: str | Path, most: int = 4) -> Path:
    objects = scan.objects[:most]
    fig = figure(3.4 * len(objects), 3.6)
    for k, mesh in enumerate(objects):
        size = float(np.ptp(mesh.vertices, axis=0).max()) * 100
        colours = mesh.vertex_colors if mesh.vertex_colors is not None else np.full((mesh.n_vertices, 3), 0.7)
        what = "target" if k == 0 else f"object {k}"
        draw_mesh(fig.add_subplot(1, len(objects), k + 1, projection="3d"), mesh.vertices, mesh.faces,
                  np.asarray(colours, float), f"{what}: {size:.1f} cm, {mesh.n_vertices} vertices")
    more = f" ({len(scan.objects) - most} more not shown)" if len(scan.objects) > most else ""
    fig.suptitle(f"scan of {Path(scan.recording).name} in frame {scan.frame!r}: the target is first{more}", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
