"""From a loaded mesh to the matcher's working mesh, with maps back to the input.

normalise -> clean -> merge close vertices -> isotropic remesh -> orient faces -> sample colours,
keeping for every remeshed vertex its closest point on the input surface and for every input vertex
its nearest remeshed vertex, so maps and colours computed on the remesh lift back to the file's
vertices.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from demo2robot.geometry.mesh import Mesh, Similarity, clean, normalise
from demo2robot.geometry.orientation import orient_faces
from demo2robot.geometry.remesh import merge_close_vertices, remesh_to_budget
from demo2robot.geometry.surface import SurfacePoints, closest_points


@dataclass(frozen=True)
class PreparedMesh:
    input: Mesh  # as loaded: input units, file order
    transform: Similarity  # input units -> normalised (longest side 0.3)
    mesh: Mesh  # normalised, cleaned, remeshed, coloured
    on_input: SurfacePoints  # closest point on the normalised input surface of each remeshed vertex
    input_vertex: np.ndarray  # (n_remeshed,) nearest input vertex of each remeshed vertex
    from_input: np.ndarray  # (n_input,) nearest remeshed vertex of each input vertex
    faces_rewound: int = 0  # faces of the remesh reversed by orient_faces (inward or odd ones)

    def lift_to_input(self, values_on_remesh: np.ndarray) -> np.ndarray:
        """Per-vertex values on the remesh -> per-vertex values on the input mesh."""
        return values_on_remesh[self.from_input]


def prepare_mesh(mesh: Mesh, target_vertices: int | None = 2000, merge_fraction: float = 0.01,
                 fast_remesh: bool = False) -> PreparedMesh:
    """`fast_remesh`: remesh_to_budget's fast search instead of the paper's."""
    normalised, transform = normalise(mesh)
    work = clean(normalised)
    if target_vertices:
        if merge_fraction > 0:
            v, f = merge_close_vertices(work.vertices, work.faces, merge_fraction)
            work = clean(Mesh(v, f, name=mesh.name))
        work = remesh_to_budget(work, target_vertices, fast=fast_remesh)
    # after the remesh, which keeps an input's inward or mixed winding (and adds a few odd faces of
    # its own on fused scans): the orientation term and the refiner's normals read it
    oriented = orient_faces(work)
    rewound = int((oriented.faces != work.faces).any(axis=1).sum())
    work = oriented
    on_input = closest_points(normalised.vertices, normalised.faces, work.vertices)
    colors = normalised.sample_colors(on_input.face_ids, on_input.bary)
    work = replace(work, vertex_colors=colors, texture=None, name=mesh.name)
    input_vertex = cKDTree(normalised.vertices).query(work.vertices)[1].astype(np.int64)
    from_input = closest_points(work.vertices, work.faces, normalised.vertices).nearest_corner(work.faces)
    return PreparedMesh(mesh, transform, work, on_input, input_vertex, from_input, rewound)
