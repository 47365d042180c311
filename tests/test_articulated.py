"""The untextured articulated bodies: shared connectivity, exact skinning at rest, near-isometric
poses, other proportions that are not, and a pair list the bench reads."""

import numpy as np

from demo2robot.datasets.synthetic.articulated import (Proportions, draw_pose, make_body_instances, rest_body, skin,
                                                        write_articulated_pairs)
from demo2robot.evaluation.pairs import ground_truth_rows, read_pairs
from demo2robot.io.meshes import load_mesh


def edge_ratios(a: np.ndarray, b: np.ndarray, faces: np.ndarray) -> np.ndarray:
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    length = lambda v: np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)  # noqa: E731
    return length(b) / length(a)


def test_skinning_is_exact_at_rest_and_every_bone_moves_its_own_side():
    body = rest_body("humanoid", seed=5)
    zero = np.zeros((len(body.bones), 3))
    assert np.allclose(skin(body, zero, Proportions.identity()), body.mesh.vertices, atol=1e-12)
    assert np.allclose(body.weights.sum(axis=1), 1.0)
    names = [b.name for b in body.bones]
    for side, sign in (("l", 1.0), ("r", -1.0)):  # left limbs at +x: the ground truth keeps sides apart
        hand = body.weights[:, names.index(f"hand_{side}")] > 0.9
        assert hand.sum() > 20 and np.all(np.sign(body.mesh.vertices[hand, 0]) == sign)
        # bending this side's elbow moves this side's hand and leaves the other hand where it was
        pose = zero.copy()
        pose[names.index(f"forearm_{side}")] = [0.0, -1.2, 0.0]
        moved = np.linalg.norm(skin(body, pose, Proportions.identity()) - body.mesh.vertices, axis=1)
        other = body.weights[:, names.index(f"hand_{'r' if side == 'l' else 'l'}")] > 0.9
        assert moved[hand].min() > 0.1 and moved[other].max() < 1e-12


def test_poses_are_near_isometric_and_other_identities_are_not():
    meshes = make_body_instances("quadruped", seed=7, identities=2, poses=2)
    faces = meshes[0].faces
    assert all(np.array_equal(m.faces, faces) for m in meshes)
    pose = edge_ratios(meshes[0].vertices, meshes[1].vertices, faces)  # identity 0, two poses
    other = edge_ratios(meshes[0].vertices, meshes[2].vertices, faces)  # another identity's proportions
    assert np.median(np.abs(pose - 1)) < 0.03 and np.percentile(pose, 95) < 1.3
    assert np.median(np.abs(other - 1)) > 2 * np.median(np.abs(pose - 1))
    # the two poses really differ (not only by the random rotation): distances between vertices change
    idx = np.random.default_rng(0).choice(len(meshes[0].vertices), 200, replace=False)
    d = lambda v: np.linalg.norm(v[idx, None] - v[None, idx], axis=2)  # noqa: E731
    assert np.abs(d(meshes[0].vertices) - d(meshes[1].vertices)).max() > 0.1


def test_the_pair_list_is_deterministic_and_the_bench_reads_it(tmp_path):
    path = write_articulated_pairs(tmp_path / "a", seed=3, pairs_per_category=1)
    again = write_articulated_pairs(tmp_path / "b", seed=3, pairs_per_category=1)
    other = write_articulated_pairs(tmp_path / "c", seed=4, pairs_per_category=1)
    specs = read_pairs(path)
    assert [s.name for s in specs] == ["humanoid_isometric", "humanoid_nonisometric",
                                       "quadruped_isometric", "quadruped_nonisometric"]
    iso, non = specs[0], specs[1]
    assert iso.source.stem.split("_")[1] == iso.target.stem.split("_")[1]  # one identity, two poses
    assert non.source.stem.split("_")[1] != non.target.stem.split("_")[1]  # two identities
    for spec in specs:
        a, b = load_mesh(spec.source), load_mesh(spec.target)
        src, tgt = ground_truth_rows(spec, a.n_vertices, b.n_vertices)
        assert np.array_equal(src, tgt) and len(src) == a.n_vertices == b.n_vertices
        assert a.vertex_colors is None  # untextured: `auto` features must take geometry
    name = specs[0].source.relative_to(path.parent)
    assert load_mesh(path.parent / name).vertices.tolist() == load_mesh(again.parent / name).vertices.tolist()
    assert not np.allclose(load_mesh(path.parent / name).vertices, load_mesh(other.parent / name).vertices)


def test_elbows_bend_forward_on_both_sides_and_hinges_one_way():
    body = rest_body("humanoid", seed=1)
    names = [b.name for b in body.bones]
    for side in ("l", "r"):  # mirror-image elbows: both hands come forward (-y), not one up and one down
        pose = np.zeros((len(body.bones), 3))
        i = names.index(f"forearm_{side}")
        pose[i] = body.bones[i].hinge / np.linalg.norm(body.bones[i].hinge) * 1.0
        hand = body.weights[:, names.index(f"hand_{side}")] > 0.9
        moved = skin(body, pose, Proportions.identity())[hand].mean(axis=0) - body.mesh.vertices[hand].mean(axis=0)
        assert moved[1] < -0.1, (side, moved)
    body = rest_body("quadruped", seed=1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = draw_pose(body.bones, rng)
        for b, p in zip(body.bones, pose):
            assert np.linalg.norm(p) <= b.limit + 1e-12
            if b.hinge is not None:  # along the hinge and turning the positive way only
                assert np.isclose(np.dot(p, b.hinge) / np.linalg.norm(b.hinge), np.linalg.norm(p))
