import numpy as np
import pytest
import trimesh

from demo2robot.datasets.densecorr3d import DenseCorr3D, labels_from_groups, semantic_distance
from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import generate_dataset, make_instance, split_counts
from demo2robot.io.meshes import load_mesh


def test_categories_echo_the_paper():
    assert len(CATEGORIES) >= 12
    assert sum(c.held_out for c in CATEGORIES.values()) >= 3
    assert {"banana", "apple", "carrot", "pear", "mushroom", "bell_pepper", "eggplant", "cucumber",
            "mug", "shoe", "hammer", "chair", "quadruped"} <= set(CATEGORIES)
    for cat in CATEGORIES.values():
        assert len(cat.group_names) >= 6, cat.name


@pytest.mark.parametrize("name", sorted(CATEGORIES))
def test_every_category_gives_closed_outward_surfaces_with_all_groups(name):
    cat = CATEGORIES[name]
    counts = np.zeros(len(cat.group_names), int)
    for seed in range(2):
        model = cat.build(np.random.default_rng(seed))
        v, f = model.shape.surface(48)
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight and mesh.volume > 0  # closed, outward-facing
        labels = model.groups(model.shape.coords(v))
        assert labels.min() >= 0 and labels.max() < len(cat.group_names)
        counts += np.bincount(labels, minlength=len(cat.group_names))
        colors = model.colors(model.shape.coords(v))
        assert colors.shape == (len(v), 3) and colors.min() >= 0 and colors.max() <= 1
    optional = {"stretcher", "tail"}  # parts that some instances lack
    for g, gname in enumerate(cat.group_names):
        assert counts[g] > 0 or gname in optional, f"{name}: group {gname} never appears"


def test_instances_are_deterministic_and_vary():
    cat = CATEGORIES["banana"]
    a, b = make_instance(cat, 0, seed=5), make_instance(cat, 0, seed=5)
    np.testing.assert_array_equal(a.simple_mesh.vertices, b.simple_mesh.vertices)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.color_mesh.vertex_colors, b.color_mesh.vertex_colors)
    c = make_instance(cat, 1, seed=5)
    assert c.simple_mesh.n_vertices != a.simple_mesh.n_vertices or not np.allclose(c.simple_mesh.vertices, a.simple_mesh.vertices)


def test_topology_varies_within_a_category():
    genera = set()
    for i in range(8):
        model = CATEGORIES["chair"].build(np.random.default_rng(i))
        mesh = trimesh.Trimesh(*model.shape.surface(56), process=False)
        genera.add(int((2 - mesh.euler_number) // 2))
    assert len(genera) > 1


def test_split_counts_like_the_paper():
    assert split_counts(8, held_out=False) == (3, 1, 4)
    assert split_counts(6, held_out=True) == (0, 0, 6)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    generate_dataset(root, ["banana", "cucumber"], instances=2, held_out_instances=2, seed=3)
    return root


def test_written_layout_loads_and_groups_cover_every_vertex_once(tiny_dataset):
    ds = DenseCorr3D(tiny_dataset)
    instances = ds.split("test")
    assert {i.category for i in instances} == {"banana", "cucumber"}
    assert ds.held_out() == {"banana", "cucumber"}  # 2 instances: everything goes to test
    for inst in instances:
        simple = inst.simple_mesh
        assert 1500 <= simple.n_vertices <= 2000
        assert len(inst.groups) == len(CATEGORIES[inst.category].group_names)
        members = np.sort(np.concatenate(inst.groups))
        np.testing.assert_array_equal(members, np.arange(simple.n_vertices))  # each vertex exactly once
        color = load_mesh(inst.color_mesh_path)
        assert color.vertex_colors is not None and color.n_vertices > simple.n_vertices
        # both meshes are in the same pose and units
        assert np.abs(color.vertices.mean(0) - simple.vertices.mean(0)).max() < 0.05 * np.ptp(color.vertices, 0).max()


def test_regeneration_is_a_no_op_when_complete(tiny_dataset):
    stamp = (tiny_dataset / "banana" / "banana_000" / "simple_mesh.obj").stat().st_mtime_ns
    generate_dataset(tiny_dataset, ["banana"], instances=2, held_out_instances=2, seed=3)
    assert (tiny_dataset / "banana" / "banana_000" / "simple_mesh.obj").stat().st_mtime_ns == stamp


def test_semantic_distance_matrix(tiny_dataset):
    inst = DenseCorr3D(tiny_dataset).split("test")[0]
    D = inst.group_distances()
    G = len(inst.groups)
    assert D.shape == (G, G)
    np.testing.assert_allclose(D, D.T)
    np.testing.assert_allclose(np.diag(D), 0, atol=1e-6)
    # banana bands: semantic distance grows with the band gap along the fruit
    assert D[1, 2] < D[1, 3] < D[1, 4]
    geo = inst.geodesics()
    assert semantic_distance(geo, inst.groups[0], inst.groups[0]) == pytest.approx(0, abs=1e-6)


def test_labels_from_groups_marks_unclaimed_vertices():
    labels = labels_from_groups([np.array([0, 1]), np.array([], int), np.array([3])], 5)
    np.testing.assert_array_equal(labels, [0, 0, -1, 2, -1])
