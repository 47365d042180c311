"""Normalised geodesic error and AUC, as the field reports them (URSSM, DiffusionNet, pyFM).

Err = geodesic distance on the *source* mesh between the predicted and the true source vertex,
divided by sqrt(total area of that mesh). AUC = mean accuracy over thresholds linspace(0, 0.1, 40).
"""

from __future__ import annotations

import numpy as np

from demo2robot.geometry.geodesic import heat_solver
from demo2robot.geometry.mesh import face_areas

AUC_THRESHOLDS = np.linspace(0.0, 0.1, 40)


def geodesic_errors(vertices: np.ndarray, faces: np.ndarray, predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Normalised geodesic error of each predicted vertex against the true one, on one mesh."""
    predicted, truth = np.asarray(predicted, np.int64), np.asarray(truth, np.int64)
    solver = heat_solver(vertices, faces)
    errors = np.empty(len(truth))
    # One heat solve per distinct true vertex covers every prediction that shares it.
    order = np.argsort(truth, kind="stable")
    uniq, starts = np.unique(truth[order], return_index=True)
    bounds = np.append(starts, len(order))
    for u, s, e in zip(uniq, bounds[:-1], bounds[1:]):
        idx = order[s:e]
        d = solver.compute_distance(int(u))
        d[u] = 0.0  # the heat method's distance at its own source is small but not 0
        errors[idx] = d[predicted[idx]]
    return errors / np.sqrt(face_areas(vertices, faces).sum())


def accuracy_curve(errors: np.ndarray, thresholds: np.ndarray = AUC_THRESHOLDS) -> np.ndarray:
    return (errors[None, :] <= thresholds[:, None]).mean(axis=1)


def auc(errors: np.ndarray, thresholds: np.ndarray = AUC_THRESHOLDS) -> float:
    return float(accuracy_curve(errors, thresholds).mean())


def distance_to_groups(vertices: np.ndarray, faces: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
    """(G, n) geodesic distance from every vertex to the nearest vertex of each group (inf if empty)."""
    solver = heat_solver(vertices, faces)
    out = np.full((len(groups), len(vertices)), np.inf)
    for g, members in enumerate(groups):
        if len(members):
            out[g] = solver.compute_distance_multisource([int(i) for i in members])
            out[g, members] = 0.0  # the heat method smooths near its sources: members are exactly 0
    return np.maximum(out, 0.0)


def semantic_errors(
    source_vertices: np.ndarray,
    source_faces: np.ndarray,
    source_groups: list[np.ndarray],
    target_labels: np.ndarray,
    predicted: np.ndarray,
    group_distances: np.ndarray | None = None,
) -> np.ndarray:
    """The paper's DenseCorr3D error: for each target vertex with a group, the geodesic distance on
    the source from the predicted source vertex to the nearest vertex of the true group, divided by
    sqrt(source area). Targets without a group, or whose group is empty on the source, are skipped."""
    if group_distances is None:
        group_distances = distance_to_groups(source_vertices, source_faces, source_groups)
    valid = target_labels >= 0
    valid[valid] = np.isfinite(group_distances[target_labels[valid], 0])
    d = group_distances[target_labels[valid], predicted[valid]]
    return d / np.sqrt(face_areas(source_vertices, source_faces).sum())
