"""The coloured triangle mesh that every stage passes around, and the paper's clean-up steps.

Appendix "Remeshing": scale the longest bounding-box side to 0.3 and centre the box at the
origin, keep the largest connected component, drop unreferenced vertices. Merging close
vertices and remeshing live in remesh.py (pymeshlab).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

NORMALISED_SIZE = 0.3  # metres: the paper's longest bounding-box side


@dataclass(frozen=True)
class Texture:
    """A UV texture: RGB image in [0, 1] and the UV of each face corner (OBJ seams keep theirs)."""

    image: np.ndarray  # (H, W, 3) float32
    corner_uv: np.ndarray  # (F, 3, 2) float64, v = 0 at the bottom of the image


@dataclass(frozen=True)
class Mesh:
    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (F, 3) int64
    vertex_colors: np.ndarray | None = None  # (N, 3) float32 in [0, 1]
    texture: Texture | None = None
    name: str = field(default="", compare=False)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def has_appearance(self) -> bool:
        """A texture or vertex colours: something a rendering backbone sees besides shading."""
        return self.vertex_colors is not None or self.texture is not None

    def face_areas(self) -> np.ndarray:
        return face_areas(self.vertices, self.faces)

    def area(self) -> float:
        return float(self.face_areas().sum())

    def sample_colors(self, face_ids: np.ndarray, bary: np.ndarray) -> np.ndarray | None:
        """Colour at surface points given by face index and barycentric weights (Q, 3)."""
        if self.texture is not None:
            uv = np.einsum("qc,qcd->qd", bary, self.texture.corner_uv[face_ids])
            return sample_image(self.texture.image, uv)
        if self.vertex_colors is not None:
            corners = self.vertex_colors[self.faces[face_ids]]  # (Q, 3, 3)
            return np.einsum("qc,qcd->qd", bary, corners).astype(np.float32)
        return None


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def sample_image(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an (H, W, 3) image at UV coordinates, wrapping like OpenGL's REPEAT."""
    h, w = image.shape[:2]
    x = (np.mod(uv[:, 0], 1.0)) * (w - 1)
    y = (1.0 - np.mod(uv[:, 1], 1.0)) * (h - 1)
    x0 = np.clip(np.floor(x).astype(int), 0, w - 1)
    y0 = np.clip(np.floor(y).astype(int), 0, h - 1)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)


@dataclass(frozen=True)
class Similarity:
    """x_normalised = scale * (x - centre); kept so results can be mapped back to input units."""

    centre: np.ndarray
    scale: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.scale * (points - self.centre)

    def invert(self, points: np.ndarray) -> np.ndarray:
        return points / self.scale + self.centre


def normalisation(vertices: np.ndarray, size: float = NORMALISED_SIZE) -> Similarity:
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float((hi - lo).max())
    if extent <= 0:
        raise ValueError("mesh has zero extent")
    return Similarity(centre=(lo + hi) / 2.0, scale=size / extent)


def normalise(mesh: Mesh, size: float = NORMALISED_SIZE) -> tuple[Mesh, Similarity]:
    t = normalisation(mesh.vertices, size)
    return replace(mesh, vertices=t.apply(mesh.vertices)), t


def remove_degenerate_faces(mesh: Mesh, rel_eps: float = 1e-12) -> Mesh:
    """Drop faces with repeated vertices or (numerically) zero area."""
    f = mesh.faces
    distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    diag = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0))) or 1.0
    keep = distinct & (mesh.face_areas() > rel_eps * diag * diag)
    return keep_faces(mesh, keep)


def keep_faces(mesh: Mesh, keep: np.ndarray) -> Mesh:
    texture = mesh.texture
    if texture is not None:
        texture = replace(texture, corner_uv=texture.corner_uv[keep])
    return replace(mesh, faces=mesh.faces[keep], texture=texture)


def remove_unreferenced_vertices(mesh: Mesh) -> tuple[Mesh, np.ndarray]:
    """Return the mesh without unused vertices and the kept vertices' old indices."""
    used = np.unique(mesh.faces)
    remap = np.full(mesh.n_vertices, -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    colors = None if mesh.vertex_colors is None else mesh.vertex_colors[used]
    return replace(mesh, vertices=mesh.vertices[used], faces=remap[mesh.faces], vertex_colors=colors), used


def face_components(n_vertices: int, faces: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the vertex graph: (count, label per vertex)."""
    rows = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    cols = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    graph = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n_vertices, n_vertices))
    return connected_components(graph, directed=False)


def largest_component(mesh: Mesh) -> Mesh:
    """Keep the faces of the connected component with the largest surface area."""
    count, labels = face_components(mesh.n_vertices, mesh.faces)
    if count <= 1:
        return mesh
    face_label = labels[mesh.faces[:, 0]]
    area_per = np.bincount(face_label, weights=mesh.face_areas(), minlength=count)
    return keep_faces(mesh, face_label == int(np.argmax(area_per)))


def clean(mesh: Mesh) -> Mesh:
    """Drop degenerate faces, keep the largest component, drop unreferenced vertices."""
    mesh = remove_degenerate_faces(mesh)
    mesh = largest_component(mesh)
    mesh, _ = remove_unreferenced_vertices(mesh)
    return mesh
