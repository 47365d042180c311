"""The picture of a run: the target objects, the transferred keypoints and each step's grasp frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.viz.render import draw_mesh, draw_points, figure, save_figure


def render_plan(plan, path: str | Path) -> Path:
    fig = figure(9, 4.5)
    objects = {sp.target_object for sp in plan.steps}
    for col, (elev, azim) in enumerate(((35, -60), (75, -90))):
        ax = fig.add_subplot(1, 2, col + 1, projection="3d")
        verts = []
        for k in sorted(objects):
            m = plan.scan.objects[k]
            colors = m.vertex_colors if m.vertex_colors is not None else np.full((m.n_vertices, 3), 0.7)
            verts.append(m.vertices)
            draw_mesh(ax, m.vertices, m.faces, colors, elev=elev, azim=azim)
        allv = np.concatenate(verts)
        lo, hi = allv.min(axis=0), allv.max(axis=0)
        centre, half = (lo + hi) / 2, (hi - lo).max() / 2 + 0.02
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setter(c - half, c + half)
        kp = np.array([sp.keypoint for sp in plan.steps])
        draw_points(ax, kp, "red", 50, [sp.step.name for sp in plan.steps])
        for sp in plan.steps:  # the TCP's path: pre-grasp -> grasp -> each move (dashed), as the recipe says
            tcp = [sp.tcp_goal[:3, 3] - sp.step.pregrasp * sp.tcp_goal[:3, 2], sp.tcp_goal[:3, 3]]
            tcp = np.array(tcp + [T[:3, 3] for T in sp.move_poses])
            ax.plot(*tcp.T, color="black", linestyle="--", linewidth=1, zorder=11)
            ax.scatter(*tcp[2:].T, color="black", s=12, zorder=12)
        for sp in plan.steps:  # grasp frame: closing axis red, approach blue, drawn 4 cm long
            o, R = sp.tcp_goal[:3, 3], sp.tcp_goal[:3, :3]
            for axis, color in ((0, "tab:red"), (2, "tab:blue")):
                start = o - 0.04 * R[:, 2] if axis == 2 else o - 0.02 * R[:, 0]
                end = o if axis == 2 else o + 0.02 * R[:, 0]
                ax.plot(*np.stack([start, end]).T, color=color, linewidth=2, zorder=12)
        ax.set_title(f"{plan.recipe.task}: keypoints and grasps" if col == 0 else "from above", fontsize=9)
    fig.text(0.5, 0.02, "red dots: transferred keypoints (step names); at each grasp: blue = approach (4 cm), "
             "red = closing axis; dashed black: the TCP from the pre-grasp to the grasp, then through the "
             "recipe's moves (black dots)", ha="center", fontsize=7, wrap=True)
    return save_figure(fig, path)

