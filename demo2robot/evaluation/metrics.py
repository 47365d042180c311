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
        errors[idx] = solver.compute_distance(int(u))[predicted[idx]]
    return errors / np.sqrt(face_areas(vertices, faces).sum())


def accuracy_curve(errors: np.ndarray, thresholds: np.ndarray = AUC_THRESHOLDS) -> np.ndarray:
    return (errors[None, :] <= thresholds[:, None]).mean(axis=1)


def auc(errors: np.ndarray, thresholds: np.ndarray = AUC_THRESHOLDS) -> float:
    return float(accuracy_curve(errors, thresholds).mean())
