import numpy as np
import pytest
import trimesh
from PIL import Image

from demo2robot.datasets.samples import blob_creature
from demo2robot.geometry.mesh import Mesh, clean, largest_component, normalise
from demo2robot.geometry.prepare import prepare_mesh
from demo2robot.geometry.remesh import DECIMATE_ABOVE, next_length, remesh_to_budget
from demo2robot.io.meshes import load_mesh, save_mesh


def _two_colour_texture(path):
    img = np.zeros((8, 16, 3), np.uint8)
    img[:, :8] = (255, 0, 0)  # left half red (u < 0.5)
    img[:, 8:] = (0, 0, 255)  # right half blue
    Image.fromarray(img).save(path)


def test_obj_keeps_file_vertex_order_and_per_corner_uvs(tmp_path):
    _two_colour_texture(tmp_path / "tex.png")
    (tmp_path / "m.mtl").write_text("newmtl mat\nKd 1 1 1\nmap_Kd tex.png\n")
    # vertex 0 is shared by two faces with different UVs (a seam): trimesh would split it
    (tmp_path / "m.obj").write_text(
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
        "vt 0.1 0.5\nvt 0.2 0.5\nvt 0.3 0.5\nvt 0.9 0.5\nvt 0.8 0.5\nvt 0.7 0.5\n"
        "usemtl mat\nf 1/1 2/2 3/3\nf 1/4 3/5 4/6\n"
    )
    mesh = load_mesh(tmp_path / "m.obj")
    assert mesh.n_vertices == 4 and mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    np.testing.assert_allclose(mesh.vertices[3], [0, 1, 0])
    centre = np.full((2, 3), 1 / 3)
    colors = mesh.sample_colors(np.array([0, 1]), centre)
    np.testing.assert_allclose(colors[0], [1, 0, 0], atol=1e-6)  # face 0 samples the red half
    np.testing.assert_allclose(colors[1], [0, 0, 1], atol=1e-6)  # face 1, same vertex 0, the blue half


def test_obj_vertex_colours_and_polygons(tmp_path):
    (tmp_path / "q.obj").write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nv 0 1 0 1 1 1\nf 1 2 3 4\n")
    mesh = load_mesh(tmp_path / "q.obj")
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    np.testing.assert_allclose(mesh.vertex_colors[2], [0, 0, 1])


@pytest.mark.parametrize("suffix", [".ply", ".off", ".obj", ".glb", ".stl"])
def test_formats_round_trip_in_file_order(tmp_path, suffix):
    shape = blob_creature(0, subdivisions=2).mesh
    perm = np.random.default_rng(0).permutation(shape.n_vertices)  # an order trimesh would not pick
    inv = np.argsort(perm)
    mesh = Mesh(shape.vertices[perm], inv[shape.faces], shape.vertex_colors[perm])
    if suffix == ".stl":  # STL stores triangle soup: check geometry only
        trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(tmp_path / "m.stl")
        back = load_mesh(tmp_path / "m.stl")
        assert back.n_faces == mesh.n_faces
        return
    if suffix == ".glb":
        colors = np.c_[(mesh.vertex_colors * 255).astype(np.uint8), np.full(mesh.n_vertices, 255, np.uint8)]
        trimesh.Trimesh(mesh.vertices, mesh.faces, vertex_colors=colors, process=False).export(tmp_path / "m.glb")
        path = tmp_path / "m.glb"
    else:
        path = save_mesh(mesh, tmp_path / f"m{suffix}")
    back = load_mesh(path)
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-5)
    assert (back.faces == mesh.faces).all()
    if suffix in (".ply", ".glb"):
        np.testing.assert_allclose(back.vertex_colors, mesh.vertex_colors, atol=1 / 255 + 1e-6)


def test_normalise_longest_side_and_centre():
    mesh = blob_creature(4, subdivisions=2).mesh
    normed, t = normalise(mesh)
    lo, hi = normed.vertices.min(0), normed.vertices.max(0)
    assert (hi - lo).max() == pytest.approx(0.3)
    np.testing.assert_allclose((lo + hi) / 2, 0, atol=1e-12)
    np.testing.assert_allclose(t.invert(normed.vertices), mesh.vertices, atol=1e-9)


def test_largest_component_and_unreferenced_vertices_removed():
    big = trimesh.creation.icosphere(2)
    small = trimesh.creation.icosphere(1, radius=0.1)
    v = np.vstack([big.vertices, small.vertices + 3, [[9, 9, 9]]])
    f = np.vstack([big.faces, small.faces + len(big.vertices)])
    cleaned = clean(Mesh(v, f))
    assert cleaned.n_vertices == len(big.vertices)
    assert largest_component(Mesh(v, f)).n_faces == len(big.faces)


@pytest.mark.parametrize("target", [300, 1000])
def test_remesh_reaches_budget_from_below(target):
    mesh, _ = normalise(blob_creature(2, subdivisions=4).mesh)
    out = remesh_to_budget(mesh, target)
    assert 0.75 * target <= out.n_vertices <= target
    edges = out.vertices[out.faces[:, [1, 2, 0]]] - out.vertices[out.faces]
    lengths = np.linalg.norm(edges, axis=2).ravel()
    assert lengths.std() / lengths.mean() < 0.35  # isotropic: edge lengths close to uniform


def _counting_remesh(monkeypatch) -> list[tuple[int, bool]]:
    """(input vertices, surface check) of every pymeshlab remeshing call."""
    import demo2robot.geometry.remesh as remesh

    calls = []
    real = remesh.isotropic_remesh

    def counted(v, f, length, iterations=10, check_surface=True):
        calls.append((len(v), check_surface))
        return real(v, f, length, iterations, check_surface)
    monkeypatch.setattr(remesh, "isotropic_remesh", counted)
    return calls


def test_fast_remesh_decimates_big_inputs_and_stays_within_budget(monkeypatch):
    import demo2robot.geometry.remesh as remesh
    from demo2robot.geometry.surface import closest_points

    mesh, _ = normalise(blob_creature(2, subdivisions=5).mesh)
    target = 1000
    assert mesh.n_vertices > DECIMATE_ABOVE * target
    calls = _counting_remesh(monkeypatch)
    out = remesh_to_budget(mesh, target, fast=True)
    assert 0.75 * target <= out.n_vertices <= target
    # every call remeshes the decimated mesh, unchecked, and the aimed lengths need few of them
    assert calls and all(n <= 1.1 * DECIMATE_ABOVE * target and not checked for n, checked in calls)
    assert len(calls) <= 3
    edges = out.vertices[out.faces[:, [1, 2, 0]]] - out.vertices[out.faces]
    lengths = np.linalg.norm(edges, axis=2).ravel()
    assert lengths.std() / lengths.mean() < 0.35

    # the decimation keeps the surface (under 1 mm on the 0.3 m shape), and the remesh from it is as
    # close to the input as the paper's search on the input itself
    def gap(m):
        return np.linalg.norm(closest_points(m.vertices, m.faces, mesh.vertices).points - mesh.vertices, axis=1)
    decimated = clean(Mesh(*remesh.decimate(mesh.vertices, mesh.faces, int(DECIMATE_ABOVE * target))))
    assert gap(decimated).max() < 1e-3
    paper = remesh_to_budget(mesh, target)
    assert np.percentile(gap(out), 99) < 1.25 * np.percentile(gap(paper), 99) + 5e-4


def test_fast_remesh_falls_back_to_the_checked_search_where_a_thin_part_collapses(monkeypatch):
    import demo2robot.geometry.remesh as remesh

    mesh, _ = normalise(blob_creature(2, subdivisions=4).mesh)
    calls = _counting_remesh(monkeypatch)
    # any gap counts as a collapsed part: the paper's checked search on the input, exactly
    monkeypatch.setattr(remesh, "THIN_PART_GAP", 0.0)
    out = remesh_to_budget(mesh, 500, fast=True)
    assert not calls[0][1] and calls[-1] == (mesh.n_vertices, True)
    paper = remesh_to_budget(mesh, 500)
    assert np.array_equal(out.vertices, paper.vertices) and np.array_equal(out.faces, paper.faces)
    # no gap counts: the unchecked result stands
    calls.clear()
    monkeypatch.setattr(remesh, "THIN_PART_GAP", np.inf)
    remesh_to_budget(mesh, 500, fast=True)
    assert calls and not any(checked for _, checked in calls)


def test_next_length_follows_the_measured_exponent_and_always_grows():
    # count ~ length^-2 seen once: the equilateral guess
    assert next_length([(1.0, 4000)], 1000) == pytest.approx(2.0)
    # a stalled count (length^-1 between two tries) asks for a bigger step than the equilateral guess
    assert next_length([(1.0, 4000), (2.0, 2000)], 1000) == pytest.approx(4.0)
    # an exponent outside 1..3 is clipped; a count that did not move still grows the length
    assert next_length([(1.0, 4000), (1.1, 4000)], 1000) > 1.1
    assert next_length([(1.0, 1001)], 1000) >= 1.01
    # from a count under the aim, a shorter length (the way back from a probe far under budget)
    assert next_length([(1.0, 500)], 1000) == pytest.approx(0.5 ** 0.5)


def test_prepare_maps_back_to_input_and_samples_colours():
    shape = blob_creature(5, subdivisions=4).mesh
    # colour = a smooth function of position, so sampled colours can be checked exactly
    lo, hi = shape.vertices.min(0), shape.vertices.max(0)
    colour_of = lambda p: (p - lo) / (hi - lo)  # noqa: E731
    shape = Mesh(shape.vertices, shape.faces, colour_of(shape.vertices).astype(np.float32))
    prepared = prepare_mesh(shape, 500)
    work = prepared.mesh
    assert work.n_vertices <= 500
    assert prepared.from_input.shape == (shape.n_vertices,)
    assert prepared.from_input.max() < work.n_vertices and prepared.input_vertex.max() < shape.n_vertices
    # remeshed vertices lie on the input surface...
    in_input_units = prepared.transform.invert(work.vertices)
    np.testing.assert_allclose(prepared.transform.invert(prepared.on_input.points), in_input_units, atol=0.02 * (hi - lo).max())
    # ...and carry the input's colour there (linear field, barycentric sampling is exact on faces)
    np.testing.assert_allclose(work.vertex_colors, colour_of(prepared.transform.invert(prepared.on_input.points)), atol=2e-3)
    # input -> remesh -> input lands near where it started
    back = shape.vertices[prepared.input_vertex[prepared.from_input]]
    spacing = np.sqrt(shape.area() / work.n_vertices)
    assert np.median(np.linalg.norm(back - shape.vertices, axis=1)) < 1.5 * spacing


def test_obj_with_two_textured_materials_and_an_untextured_one(tmp_path):
    for name, rgb in (("red.png", (255, 0, 0)), ("green.png", (0, 255, 0))):
        Image.fromarray(np.full((4, 6, 3), rgb, np.uint8)).save(tmp_path / name)
    (tmp_path / "m.mtl").write_text(
        "newmtl a\nmap_Kd red.png\nnewmtl b\nmap_Kd -bm 1.0 green.png\nnewmtl c\nKd 0 0 1\n"
    )
    (tmp_path / "m.obj").write_text(
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nvt 0.2 0.2\nvt 0.8 0.2\nvt 0.8 0.8\n"
        "usemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 1/1 3/2 4/3\nusemtl c\nf 2/1 5/2 3/3\n"
    )
    mesh = load_mesh(tmp_path / "m.obj")
    colors = mesh.sample_colors(np.arange(3), np.full((3, 3), 1 / 3))
    np.testing.assert_allclose(colors, [[1, 0, 0], [0, 1, 0], [0, 0, 1]], atol=1e-6)
