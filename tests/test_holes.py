"""Closing a fused object's open bottom down to the table (geometry/holes.py)."""

import numpy as np
import trimesh

from demo2robot.geometry.holes import boundary_loops, close_bottom
from demo2robot.geometry.mesh import Mesh


def _open_hemisphere(lift=0.01):
    """A dome seen from above only: an open rim `lift` above the table (z = 0)."""
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    keep = s.triangles_center[:, 2] > 0.0
    m = trimesh.Trimesh(s.vertices, s.faces[keep], process=False)
    m.remove_unreferenced_vertices()
    v = np.asarray(m.vertices) + [0, 0, lift]
    return Mesh(v, np.asarray(m.faces), np.full((len(v), 3), 0.5, np.float32))


def test_rim_is_skirted_down_to_the_table_and_capped():
    mesh = _open_hemisphere()
    assert len(boundary_loops(mesh.faces)) == 1
    closed = close_bottom(mesh, np.array([0, 0, 1.0]), floor=0.0)
    tm = trimesh.Trimesh(closed.vertices, closed.faces, process=False)
    assert tm.is_watertight and tm.volume > 0  # closed and outward
    assert abs(closed.vertices[:, 2].min()) < 1e-12  # down to the table
    # a hemisphere of radius 5 cm on a 1 cm high cylinder-like skirt
    expected = 2 / 3 * np.pi * 0.05 ** 3 + np.pi * 0.05 ** 2 * 0.01
    assert abs(tm.volume - expected) / expected < 0.05
    assert closed.vertex_colors.shape == (closed.n_vertices, 3)


def test_small_holes_get_a_fan_and_high_rims_are_left_open():
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    faces = np.delete(np.asarray(s.faces), [0], axis=0)  # one missing triangle: a 3-edge hole
    closed = close_bottom(Mesh(np.asarray(s.vertices) + [0, 0, 0.05], faces), np.array([0, 0, 1.0]), floor=0.0)
    assert trimesh.Trimesh(closed.vertices, closed.faces, process=False).is_watertight
    high = _open_hemisphere(lift=0.04)  # a rim well above the table is not the object's bottom
    assert close_bottom(high, np.array([0, 0, 1.0]), floor=0.0).n_faces == high.n_faces


def test_a_rim_that_touches_itself_is_closed_with_pinched_walks():
    """A fused scan's jagged rim touches itself at vertices (two rim edges leave one vertex): a face
    lost beside the rim does that here, a 3-edge hole sharing one vertex with the rim. Following one
    edge per vertex leaves the underside open; walking every edge once, with the hole cut off where
    the walk comes back to that vertex, skirts the rim, fans the hole and closes the surface, for
    whichever of those faces is lost (the walk's order at the shared vertex must not matter)."""
    from demo2robot.geometry.holes import boundary_edges

    mesh = _open_hemisphere()
    rim = set(np.concatenate(boundary_loops(mesh.faces)).tolist())
    on_rim = np.isin(mesh.faces, list(rim)).sum(axis=1)
    up = np.array([0, 0, 1.0])
    lost = np.flatnonzero(on_rim == 1)
    assert len(lost) > 10
    for k in lost:
        pinched = Mesh(mesh.vertices, np.delete(mesh.faces, k, axis=0), mesh.vertex_colors)
        assert len(boundary_edges(close_bottom(pinched, up, floor=0.0).faces)) > 0
        loops = boundary_loops(pinched.faces, pinched=True)
        assert sorted(len(loop) for loop in loops) == [3, len(rim)]
        closed = close_bottom(pinched, up, floor=0.0, pinched=True)
        tm = trimesh.Trimesh(closed.vertices, closed.faces, process=False)
        assert tm.is_watertight and tm.volume > 0, k
        assert closed.vertex_colors.shape == (closed.n_vertices, 3)


def test_only_a_hole_facing_the_floor_is_skirted_when_asked():
    """A dome open sideways (a fixed camera's one-sided scan) lying low: `facing` keeps walls from
    being hung from its rim, which would run through the object; an open bottom is still closed."""
    dome = _open_hemisphere(lift=0.0)
    turn = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])[:3, :3]
    side = Mesh(dome.vertices @ turn.T + [0, 0, 0.03], dome.faces, dome.vertex_colors)  # open towards -y or +y
    up = np.array([0, 0, 1.0])
    assert close_bottom(side, up, floor=0.0, max_height=0.09).n_faces > side.n_faces
    assert close_bottom(side, up, floor=0.0, max_height=0.09, facing=0.5).n_faces == side.n_faces
    lifted = _open_hemisphere()
    assert close_bottom(lifted, up, floor=0.0, facing=0.5).n_faces > lifted.n_faces
