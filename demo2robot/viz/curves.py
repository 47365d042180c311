"""Accuracy-versus-threshold curves of benchmark methods."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot.viz.render import figure, save_figure


def plot_accuracy_curves(curves: dict[str, np.ndarray], thresholds: np.ndarray, path: str | Path, title: str = "") -> Path:
    fig = figure(6.4, 4.4)
    ax = fig.add_subplot(1, 1, 1)
    import matplotlib

    # tab10 repeats after ten lines, and ablation runs draw more than ten
    palette = matplotlib.colormaps["tab10" if len(curves) <= 10 else "tab20"].colors
    for i, (name, curve) in enumerate(curves.items()):
        ax.plot(thresholds, curve, label=f"{name} (AUC {curve.mean():.3f})", linewidth=2, color=palette[i % len(palette)],
                linestyle="-" if i < len(palette) else "--")
    ax.set_xlabel("normalised geodesic error threshold")
    ax.set_ylabel("fraction of correspondences within threshold")
    ax.set_xlim(thresholds[0], thresholds[-1])
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
