"""Training and validation samples: a labelled DenseCorr3D instance, augmented as in the paper's
appendix (random rotation; half the time sliced in half along a random direction and seen by 1-2
cameras from that side; remeshing target drawn from 500-2500), with everything a refiner step
needs precomputed (lifted features, spectral basis, gradient operators, labels, D_semantic)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from demo2robot.datasets.densecorr3d import Instance
from demo2robot.features.extract import Extractor
from demo2robot.geometry.mesh import Mesh, clean, keep_faces
from demo2robot.geometry.prepare import PreparedMesh, prepare_mesh
from demo2robot.geometry.spectral import SpectralBasis, spectral_basis
from demo2robot.io.meshes import load_mesh
from demo2robot.refine.diffusionnet import MeshOperators
from demo2robot.refine.model import RefinerConfig, refiner_inputs

BASIS_SIZE = 100


@dataclass(frozen=True)
class Augmentation:
    rotate: bool = True
    slice_probability: float = 0.5
    vertices: tuple[int, int] = (500, 2500)


@dataclass
class Sample:
    instance: str
    category: str
    prepared: PreparedMesh
    vertices: np.ndarray  # (n, 3) normalised remesh
    faces: np.ndarray
    basis: SpectralBasis
    ops: MeshOperators
    lifted: np.ndarray  # (n, C)
    seen: np.ndarray  # (n,) bool
    labels: np.ndarray  # (n,) group per vertex, -1 unknown
    group_distances: np.ndarray  # (G, G) D_semantic on the full instance
    inputs: np.ndarray | None = None  # (n, in_dim), set by with_inputs

    def with_inputs(self, config: RefinerConfig) -> "Sample":
        return replace(self, inputs=refiner_inputs(self.lifted, self.basis, self.vertices, config))

    def on(self, device) -> "Sample":
        """The operators on the training device (the arrays stay NumPy; a step moves its slices)."""
        return replace(self, ops=self.ops.to(device))


def slice_half(mesh: Mesh, direction: np.ndarray) -> Mesh:
    """Faces whose centroid lies on the +direction side of the bounding-box centre, cleaned."""
    centre = (mesh.vertices.min(0) + mesh.vertices.max(0)) / 2
    keep = (mesh.vertices[mesh.faces].mean(axis=1) - centre) @ direction >= 0
    return clean(keep_faces(mesh, keep))


def hemisphere_cameras(direction: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.where((d @ direction)[:, None] < 0, -d, d)


def make_sample(instance: Instance, extractor: Extractor, rng: np.random.Generator | None,
                augmentation: Augmentation = Augmentation()) -> Sample:
    """One (augmented when rng is given) sample. Without rng: the bench's own setting, simple_mesh
    geometry unrotated and uncut, 5 views."""
    color = load_mesh(instance.color_mesh_path)
    simple = instance.simple_mesh
    directions = None
    if rng is None:
        geometry, appearance, target = simple, color, None
    else:
        R = Rotation.random(random_state=rng).as_matrix() if augmentation.rotate else np.eye(3)
        color = replace(color, vertices=color.vertices @ R.T)
        simple = replace(simple, vertices=simple.vertices @ R.T)
        if rng.uniform() < augmentation.slice_probability:
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            color = slice_half(color, u)
            directions = hemisphere_cameras(u, int(rng.integers(1, 3)), rng)
        geometry, appearance = color, color
        target = int(rng.integers(augmentation.vertices[0], augmentation.vertices[1] + 1))
    prepared = prepare_mesh(geometry, target)
    v, f = prepared.mesh.vertices, prepared.mesh.faces
    # labels: the nearest simple-mesh vertex, both in the prepared (normalised) frame
    simple_v = prepared.transform.apply(simple.vertices)
    labels = instance.labels[cKDTree(simple_v).query(v)[1]]
    basis = spectral_basis(v, f, BASIS_SIZE)
    shown = replace(appearance, vertices=prepared.transform.apply(appearance.vertices))
    lifted = extractor.lift(v, shown, directions=directions)
    ops = MeshOperators.of_mesh(basis, v, f)
    return Sample(instance.id, instance.category, prepared, v, f, basis, ops, lifted.features, lifted.views_seen > 0, labels,
                  instance.group_distances())
