"""Reader for the DenseCorr3D layout (the real dataset and the synthetic one alike).

<root>/<category>/<instance>/{color_mesh.obj, simple_mesh.obj, groups.txt} and
<root>/{train,val,test}_files.txt listing `<category>/<instance>` (when a split file is missing,
every instance folder counts as test). Ground truth lives on simple_mesh: groups.txt line g
holds the 0-based simple_mesh vertices of semantic group g, the same g across a category.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from demo2robot.cache import cached_arrays, content_key
from demo2robot.errors import InputError
from demo2robot.geometry.geodesic import geodesic_matrix
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.sampling import farthest_point_sampling
from demo2robot.io.meshes import load_mesh

SPLITS = ("train", "val", "test")
MAX_GROUP_SAMPLES = 400  # vertices per group in the Hungarian matching of D_semantic


def read_groups(path: Path, n_vertices: int) -> list[np.ndarray]:
    if not path.exists():
        raise InputError(path, "no such file")
    groups = []
    for line_no, line in enumerate(path.read_text().splitlines(), 1):
        try:
            idx = np.array([int(x) for x in line.split()], dtype=np.int64)
        except ValueError:
            raise InputError(path, f"line {line_no}: not a list of vertex indices") from None
        if idx.size and (idx.min() < 0 or idx.max() >= n_vertices):
            raise InputError(path, f"line {line_no}: vertex index outside 0..{n_vertices - 1}")
        groups.append(idx)
    if not groups:
        raise InputError(path, "has no groups")
    return groups


def labels_from_groups(groups: list[np.ndarray], n_vertices: int) -> np.ndarray:
    """Group index per vertex, -1 where no group claims it (first group wins on overlaps)."""
    labels = np.full(n_vertices, -1, dtype=np.int64)
    for g in range(len(groups) - 1, -1, -1):
        labels[groups[g]] = g
    return labels


@dataclass
class Instance:
    category: str
    name: str
    folder: Path

    @property
    def id(self) -> str:
        return f"{self.category}/{self.name}"

    @cached_property
    def simple_mesh(self) -> Mesh:
        return load_mesh(self.folder / "simple_mesh.obj")

    @property
    def color_mesh_path(self) -> Path:
        return self.folder / "color_mesh.obj"

    @cached_property
    def groups(self) -> list[np.ndarray]:
        return read_groups(self.folder / "groups.txt", self.simple_mesh.n_vertices)

    @cached_property
    def labels(self) -> np.ndarray:
        return labels_from_groups(self.groups, self.simple_mesh.n_vertices)

    def geodesics(self) -> np.ndarray:
        """All-pairs geodesic distances on simple_mesh (cached on disk)."""
        return geodesic_matrix(self.simple_mesh.vertices, self.simple_mesh.faces)

    def group_distances(self) -> np.ndarray:
        """(G, G) D_semantic between this mesh's groups (appendix "Calculation of Semantic Distance")."""
        mesh = self.simple_mesh
        key = content_key(mesh.vertices, mesh.faces, *self.groups, cap=MAX_GROUP_SAMPLES)
        return cached_arrays("semantic", key, lambda: {"D": semantic_distance_matrix(self.geodesics(), self.groups, mesh.vertices)})["D"]


def semantic_distance(geodesic: np.ndarray, group_a: np.ndarray, group_b: np.ndarray) -> float:
    """Mean geodesic distance of the Hungarian-matched vertex pairs of two groups (min(m, n) pairs)."""
    if group_a.size == 0 or group_b.size == 0:
        return float("nan")
    cost = geodesic[np.ix_(group_a, group_b)]
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean())


def semantic_distance_matrix(geodesic: np.ndarray, groups: list[np.ndarray], vertices: np.ndarray) -> np.ndarray:
    """D_semantic for every pair of groups; groups above MAX_GROUP_SAMPLES vertices are thinned
    by farthest-point sampling (the matched-pair mean of an even subsample tracks the full one)."""
    thin = [g if g.size <= MAX_GROUP_SAMPLES else g[farthest_point_sampling(vertices[g], MAX_GROUP_SAMPLES)] for g in groups]
    G = len(groups)
    D = np.zeros((G, G))
    for a in range(G):
        for b in range(a, G):
            D[a, b] = D[b, a] = semantic_distance(geodesic, thin[a], thin[b])
    return D


def cross_semantic_distance(a_label: int, b_label: int, b: Instance) -> float:
    """D_semantic between a vertex of group a_label on one mesh and a vertex of group b_label on
    mesh b: the corresponding group of a_label on b, measured against b_label there."""
    return float(b.group_distances()[a_label, b_label])


class DenseCorr3D:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError(self.root, "dataset folder does not exist")

    def _listed(self, split: str) -> list[str] | None:
        path = self.root / f"{split}_files.txt"
        if not path.exists():
            return None
        return [line.strip().strip("/") for line in path.read_text().splitlines() if line.strip()]

    def all_instances(self) -> list[Instance]:
        found = []
        for cat in sorted(p for p in self.root.iterdir() if p.is_dir() and not p.name.startswith(".")):
            for inst in sorted(p for p in cat.iterdir() if (p / "simple_mesh.obj").exists()):
                found.append(Instance(cat.name, inst.name, inst))
        return found

    def split(self, split: str) -> list[Instance]:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}")
        listed = self._listed(split)
        if listed is None:
            return self.all_instances() if split == "test" else []
        out = []
        for entry in listed:
            parts = Path(entry).parts
            if len(parts) < 2:
                raise InputError(self.root / f"{split}_files.txt", f"entry '{entry}' is not <category>/<instance>")
            folder = self.root / entry
            if not (folder / "simple_mesh.obj").exists():
                raise InputError(folder, "listed in the split file but has no simple_mesh.obj")
            out.append(Instance(parts[-2], parts[-1], folder))
        return out

    def categories(self, split: str = "test") -> dict[str, list[Instance]]:
        by_cat: dict[str, list[Instance]] = {}
        for inst in self.split(split):
            by_cat.setdefault(inst.category, []).append(inst)
        return by_cat

    def held_out(self) -> set[str]:
        """Categories with test instances but none to train on (the paper's out-of-distribution ones)."""
        train = {i.category for i in self.split("train")} | {i.category for i in self.split("val")}
        return {c for c in self.categories("test") if c not in train}
