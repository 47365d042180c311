"""Write synthetic categories in the DenseCorr3D layout.

<root>/<category>/<instance>/color_mesh.obj   fine marching-cubes surface, `v x y z r g b` colours
                            /simple_mesh.obj  isotropic remesh (~2000 vertices), same pose and units
                            /groups.txt       one line per semantic group (category order), 0-based
                                              vertex indices into simple_mesh.obj; a line may be
                                              empty when an instance lacks the part (a tail)
<root>/{train,val,test}_files.txt             one `<category>/<instance>` per line
<root>/categories.json                        group names and held-out flags (ours; the loader
                                              does not need it)

Every instance is a pure function of (seed, category, index), so any subset of categories or
instances can be regenerated identically.
"""

from __future__ import annotations

import json
import shutil
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import trimesh

from demo2robot.datasets.synthetic.categories import CATEGORIES, Category
from demo2robot.datasets.synthetic.task_objects import ALL_CATEGORIES
from demo2robot.geometry.mesh import Mesh, clean
from demo2robot.geometry.remesh import remesh_to_budget
from demo2robot.io.atomic import atomic_output

# Bump whenever a category's geometry, groups or colours change: it names the cached benchmark set
# and the completion marker, so a stale set is regenerated instead of silently reused.
GENERATOR_VERSION = 4  # 3: kettles cut flat at the bottom; 4: ornaments too
SIMPLE_VERTICES = 2000
RESOLUTION = 80  # marching-cubes cells along the longest side


@dataclass(frozen=True)
class SyntheticInstance:
    category: str
    name: str
    color_mesh: Mesh  # posed
    simple_mesh: Mesh  # posed, same frame
    labels: np.ndarray  # (n_simple,) group index per simple-mesh vertex, -1 never occurs
    n_groups: int

    def groups(self) -> list[np.ndarray]:
        return [np.flatnonzero(self.labels == g) for g in range(self.n_groups)]


def instance_rng(seed: int, category: str, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(category.encode()), index]))


def random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = rng.normal(size=4)
    R = trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3]
    return R, rng.uniform(-0.5, 0.5, 3)


def make_instance(category: Category, index: int, seed: int = 0, simple_vertices: int = SIMPLE_VERTICES,
                  resolution: int = RESOLUTION) -> SyntheticInstance:
    rng = instance_rng(seed, category.name, index)
    model = category.build(rng)
    v, f = model.shape.surface(resolution)
    fine = clean(Mesh(v, f))
    fine_colors = model.colors(model.shape.coords(fine.vertices)).astype(np.float32)
    simple = remesh_to_budget(fine, simple_vertices)
    labels = model.groups(model.shape.coords(simple.vertices)).astype(np.int64)
    R, t = random_pose(rng)
    name = f"{category.name}_{index:03d}"
    color_mesh = Mesh(fine.vertices @ R.T + t, fine.faces, np.clip(fine_colors, 0, 1), name=name)
    simple_mesh = Mesh(simple.vertices @ R.T + t, simple.faces, name=name)
    return SyntheticInstance(category.name, name, color_mesh, simple_mesh, labels, len(category.group_names))


def write_obj(mesh: Mesh, path: Path) -> None:
    """OBJ with file-order vertices (and `v x y z r g b` colours when the mesh has them)."""
    lines = []
    if mesh.vertex_colors is not None:
        for p, c in zip(mesh.vertices, mesh.vertex_colors):
            lines.append(f"v {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {c[0]:.4f} {c[1]:.4f} {c[2]:.4f}")
    else:
        lines.extend(f"v {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}" for p in mesh.vertices)
    lines.extend(f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces)
    with atomic_output(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")


def write_instance(instance: SyntheticInstance, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_obj(instance.color_mesh, folder / "color_mesh.obj")
    write_obj(instance.simple_mesh, folder / "simple_mesh.obj")
    with atomic_output(folder / "groups.txt") as tmp:
        tmp.write_text("\n".join(" ".join(map(str, g)) for g in instance.groups()) + "\n")
    return folder


def split_counts(n: int, held_out: bool) -> tuple[int, int, int]:
    """(train, val, test): held-out categories are test only; others keep at least 4 to test."""
    if held_out:
        return 0, 0, n
    test = max(min(4, n), n // 2)
    val = 1 if n - test >= 2 else 0
    return n - test - val, val, test


def generate_dataset(
    root: str | Path,
    categories: Iterable[str] | None = None,
    instances: int = 8,
    held_out_instances: int = 6,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    split_rule: Callable[[int, bool], tuple[int, int, int]] | None = None,
) -> Path:
    """Write the categories into `root`; a category folder appears only when complete."""
    root = Path(root)
    names = list(categories) if categories else list(CATEGORIES)
    unknown = [n for n in names if n not in ALL_CATEGORIES]
    if unknown:
        raise ValueError(f"unknown categories: {', '.join(unknown)} (known: {', '.join(ALL_CATEGORIES)})")
    root.mkdir(parents=True, exist_ok=True)
    splits: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for name in names:
        cat = ALL_CATEGORIES[name]
        n = held_out_instances if cat.held_out else instances
        final = root / name
        marker = final / ".complete"
        expected = f"version={GENERATOR_VERSION} seed={seed} instances={n}"
        if not (marker.exists() and marker.read_text() == expected):
            staging = root / f".{name}.partial"
            shutil.rmtree(staging, ignore_errors=True)
            for i in range(n):
                if progress:
                    progress(f"{name} {i + 1}/{n}")
                write_instance(make_instance(cat, i, seed), staging / f"{name}_{i:03d}")
            (staging / ".complete").write_text(expected)
            shutil.rmtree(final, ignore_errors=True)
            staging.rename(final)
        train, val, test = (split_rule or split_counts)(n, cat.held_out)
        ids = [f"{name}/{name}_{i:03d}" for i in range(n)]
        splits["train"] += ids[:train]
        splits["val"] += ids[train:train + val]
        splits["test"] += ids[train + val:]
    for split, ids in splits.items():
        with atomic_output(root / f"{split}_files.txt") as tmp:
            tmp.write_text("".join(f"{i}\n" for i in ids))
    meta = {name: {"groups": list(ALL_CATEGORIES[name].group_names), "held_out": ALL_CATEGORIES[name].held_out,
                   "family": ALL_CATEGORIES[name].family} for name in names}
    with atomic_output(root / "categories.json") as tmp:
        tmp.write_text(json.dumps(meta, indent=1))
    return root
