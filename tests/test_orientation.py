"""Face orientation: consistent winding, outward where the surface is closed, and the untextured fit
that reads it."""

import numpy as np
import trimesh

from demo2robot.geometry.mesh import Mesh, Texture
from demo2robot.geometry.orientation import OPEN, enclosure, face_flips, orient_faces


def _sphere() -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    return Mesh(np.asarray(s.vertices, float), np.asarray(s.faces, np.int64))


def _reversed(faces: np.ndarray, which: np.ndarray | None = None) -> np.ndarray:
    out = faces.copy()
    which = np.ones(len(faces), bool) if which is None else which
    out[which] = out[which][:, [0, 2, 1]]
    return out


def _cap(mesh: Mesh, below: float) -> Mesh:
    """The faces of `mesh` above height `below`: an open surface."""
    keep = mesh.vertices[mesh.faces].mean(axis=1)[:, 2] > below
    return Mesh(mesh.vertices, mesh.faces[keep])


def test_a_closed_surface_is_wound_one_way_and_outward():
    sphere = _sphere()
    v, f = sphere.vertices, sphere.faces
    assert not face_flips(v, f).any() and orient_faces(sphere) is sphere  # already right: untouched
    assert face_flips(v, _reversed(f)).all()  # inward: every face turned
    mixed = np.random.default_rng(0).random(len(f)) < 0.4
    assert np.array_equal(face_flips(v, _reversed(f, mixed)), mixed)  # mixed: exactly the wrong ones
    volume, boundary = enclosure(v, f)
    assert boundary == 0 and abs(volume - 4 / 3 * np.pi * 0.1 ** 3) < 0.02 * volume
    # a small hole (a sixth of the radius) still has an inside: turned outward
    holed = _cap(sphere, -0.098)
    assert enclosure(holed.vertices, holed.faces)[1] > 0
    assert face_flips(holed.vertices, _reversed(holed.faces)).all()


def test_an_open_scan_keeps_its_side_and_gets_its_odd_faces_mended():
    """A hemisphere (one view of a ball) is too open to say which side is out, so its winding stays as
    it is, either way; faces against the majority are turned to it."""
    half = _cap(_sphere(), 0.0)
    v, f = half.vertices, half.faces
    assert not face_flips(v, f).any() and not face_flips(v, _reversed(f)).any()
    odd = np.zeros(len(f), bool)
    odd[np.random.default_rng(1).choice(len(f), 20, replace=False)] = True
    assert np.array_equal(face_flips(v, _reversed(f, odd)), odd)


def test_thin_and_pierced_closed_bodies_are_turned_outward():
    """A closed plate (a lid, a card) encloses almost no volume, and twenty pinholes add up to more
    boundary than one small hole: both still have an inside."""
    plate = trimesh.creation.box(extents=(0.2, 0.2, 0.002))
    v, f = np.asarray(plate.vertices, float), np.asarray(plate.faces, np.int64)
    assert enclosure(v, f)[0] > 0 and face_flips(v, _reversed(f)).all()
    sphere = _sphere()
    pins = np.random.default_rng(3).choice(len(sphere.faces), 20, replace=False)
    pierced = np.delete(sphere.faces, pins, axis=0)
    hole_sq, area = enclosure(sphere.vertices, pierced)[1], Mesh(sphere.vertices, pierced).area()
    tri = sphere.vertices[sphere.faces[pins]]
    perimeters = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).sum(axis=1)
    # each hole on its own is small; all twenty taken as one boundary would not be
    assert 0 < hole_sq < OPEN * area < perimeters.sum() ** 2
    assert face_flips(sphere.vertices, _reversed(pierced)).all()


def test_duplicate_faces_and_a_second_body_do_not_confuse_it():
    """A face duplicated with the opposite winding (as in the shared camel fixture) makes its edges
    non-manifold: the rest is still turned outward, and the face and its twin, cut off from it, stay
    as they are. A second, inward sphere is its own component and is turned on its own."""
    sphere = _sphere()
    v, f = sphere.vertices, sphere.faces
    inward = _reversed(f)
    doubled = np.vstack([inward, f[:1]])
    flips = face_flips(v, doubled)
    assert flips[1: len(f)].all() and not flips[0] and not flips[-1]
    two_v = np.vstack([v, v + 0.5])
    two_f = np.vstack([f, _reversed(f) + len(v)])
    flips = face_flips(two_v, two_f)
    assert not flips[: len(f)].any() and flips[len(f):].all()


def test_uv_corners_follow_the_flipped_faces():
    sphere = _sphere()
    rng = np.random.default_rng(2)
    uv = rng.random((len(sphere.faces), 3, 2))
    image = rng.random((8, 8, 3)).astype(np.float32)
    inward = Mesh(sphere.vertices, _reversed(sphere.faces), texture=Texture(image, _reversed(uv)))
    fixed = orient_faces(inward)
    assert np.array_equal(fixed.faces, sphere.faces) and np.array_equal(fixed.texture.corner_uv, uv)


def test_the_untextured_fit_is_the_same_on_a_target_wound_inward():
    """The orientation term reads each map's turning order: on a target with inward faces a right map
    looks mirrored, and before the working mesh was oriented, the fit made the real mirror image
    (here 0.020 -> 0.239; the articulated validation bodies: benchmarks/RESULTS.md)."""
    from demo2robot.datasets.synthetic.articulated import make_body_instances
    from demo2robot.evaluation.metrics import geodesic_errors
    from demo2robot.features.config import FeatureConfig
    from demo2robot.matching.matcher import MatchConfig, match_inputs, prepare_input, untextured_fit
    source, target = make_body_instances("quadruped", seed=3, identities=1, poses=2)
    base = MatchConfig(features=FeatureConfig(kind="geometric"))
    config = base.model_copy(update={"fmap": untextured_fit(base.fmap)})
    src = prepare_input(source, config)
    keep = np.linspace(0, source.n_vertices - 1, 500).astype(int)
    errors = []
    for faces in (target.faces, _reversed(target.faces)):
        t2s = match_inputs(src, prepare_input(Mesh(target.vertices, faces), config), config).target_to_source
        errors.append(float(np.mean(geodesic_errors(source.vertices, source.faces, t2s[keep], keep))))
    assert errors[0] < 0.1 and errors[1] < 1.5 * errors[0] + 0.02, errors
