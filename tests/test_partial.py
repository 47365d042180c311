"""Partial functional maps: the open-area test that selects them, the coverage mask, and a one-sided
scan matched better than by the full-shape solver."""

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import make_instance
from demo2robot.evaluation.partial_views import seen_part, side_directions
from demo2robot.geometry.holes import open_area_fraction
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.spectral import spectral_basis
from demo2robot.io.meshes import save_mesh
from demo2robot.matching.matcher import MatchConfig, match_meshes
from demo2robot.matching.partial import PartialConfig, coverage_mask, decide
from helpers import assert_one_line_error, run_cli


def _sphere(subdivisions=4):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(np.asarray(s.vertices, float), np.asarray(s.faces, np.int64))


def test_open_area_is_zero_when_closed_and_a_third_for_a_hemisphere():
    sphere = _sphere()
    assert open_area_fraction(sphere) == 0.0
    upper = sphere.faces[sphere.vertices[sphere.faces].mean(axis=1)[:, 2] > 0]
    # a hemisphere's hole is the unit disc (pi) beside its 2 pi of surface: 1/3
    assert open_area_fraction(Mesh(sphere.vertices, upper)) == pytest.approx(1 / 3, abs=0.02)


def test_a_one_view_scan_is_open_and_a_partial_match_is_chosen_for_it():
    banana = make_instance(CATEGORIES["banana"], 0).color_mesh
    part = seen_part(banana, side_directions(1))
    assert 0.25 < open_area_fraction(part) < 0.5 and part.n_vertices < banana.n_vertices
    assert open_area_fraction(seen_part(banana, side_directions(3))) < open_area_fraction(part)  # more views, less open
    auto = PartialConfig(mode="auto")
    assert decide(0.0, 0.4, auto) == (False, True)
    assert decide(0.3, 0.4, auto) == (False, False)  # two parts: the full solver (it did better on validation)
    assert decide(0.3, 0.4, PartialConfig(mode="on")) == (True, True)
    assert decide(0.0, 0.0, auto) == (False, False)
    assert decide(0.0, 0.4, PartialConfig(mode="off")) == (False, False)


def test_coverage_mask_follows_where_points_land_and_has_the_asked_area():
    sphere = _sphere(3)
    basis = spectral_basis(sphere.vertices, sphere.faces, 40)
    up = np.flatnonzero(sphere.vertices[:, 2] > 0.2)
    images = np.random.default_rng(0).choice(up, 400)
    half = basis.mass.sum() / 2
    mask = coverage_mask(basis, images, np.ones(len(images)), half, 1.0)
    assert basis.mass @ mask == pytest.approx(half, rel=0.05)
    z = sphere.vertices[:, 2]
    assert z[mask > 0].mean() > 0.4 and (z[mask > 0] > -0.2).all()


@pytest.fixture(scope="module")
def banana_and_its_side():
    banana = make_instance(CATEGORIES["banana"], 0).color_mesh
    return banana, seen_part(banana, side_directions(1))


def test_a_one_sided_scan_gets_a_part_sized_mask_and_a_right_mask_makes_the_map_better(banana_and_its_side):
    from demo2robot.matching.matcher import lift_map, match_inputs, prepare_input
    from demo2robot.matching.partial import masked_point_maps, partial_zoomout_sizes

    whole, part = banana_and_its_side
    base = MatchConfig(vertices=1200, fast_remesh=True)
    src, tgt = prepare_input(whole, base), prepare_input(part, base)
    full = match_inputs(src, tgt, base)
    auto = match_inputs(src, tgt, base.model_copy(update={"partial": PartialConfig(mode="auto")}))
    assert full.overlap.kind == "full" and auto.overlap.kind == "full-to-partial"
    assert 0.3 < auto.overlap.source_overlap < 0.7 and auto.overlap.target_overlap == pytest.approx(1.0)
    # the partial steps given the true overlap (the whole's vertices within 5 mm of the scan):
    # matching only into it cuts the error by more than half; the estimated mask is what limits
    # the automatic mode (benchmarks/bench_partial.py)
    seen = src.prepared.transform.apply(part.vertices)
    truth = (cKDTree(seen).query(src.prepared.mesh.vertices)[0] < 0.005).astype(float)
    ones = np.ones(tgt.basis.evecs.shape[0])
    C = partial_zoomout_sizes(full.fmap.C, src.basis, tgt.basis, truth, ones, [base.zoomout])[base.zoomout]
    t2s = lift_map(masked_point_maps(C, src.basis, tgt.basis, truth, ones)[0], src.prepared, tgt.prepared)
    e_full = np.linalg.norm(whole.vertices[full.target_to_source] - part.vertices, axis=1).mean()
    e_true = np.linalg.norm(whole.vertices[t2s] - part.vertices, axis=1).mean()
    assert e_true < 0.5 * e_full, (e_true, e_full)


def test_closed_shapes_are_matched_exactly_as_before_in_auto(tmp_path):
    whole = make_instance(CATEGORIES["apple"], 0).color_mesh
    other = make_instance(CATEGORIES["apple"], 1).color_mesh
    base = MatchConfig(vertices=600, features="geometric")
    off = match_meshes(whole, other, base)
    auto = match_meshes(whole, other, base.model_copy(update={"partial": PartialConfig(mode="auto")}))
    assert auto.overlap.kind == "full"
    assert np.array_equal(off.target_to_source, auto.target_to_source)


def test_match_cli_reports_the_overlap_and_refuses_a_bad_mode(tmp_path, banana_and_its_side):
    whole, part = banana_and_its_side
    a, b = save_mesh(whole, tmp_path / "whole.ply"), save_mesh(part, tmp_path / "side.ply")
    proc = run_cli("match", a, b, "--out", tmp_path / "m.npz", "--partial", "auto", "--features", "geometric",
                   "--vertices", 600, "--remesh", "fast", "--json")
    assert proc.returncode == 0, proc.stderr
    overlap = json.loads(proc.stdout)["overlap"]
    assert overlap["kind"] == "full-to-partial" and overlap["source_open_area"] == 0 and overlap["target_open_area"] > 0.25
    assert_one_line_error(run_cli("match", a, b, "--out", tmp_path / "x.npz", "--partial", "maybe"), "--partial")
    assert not (tmp_path / "x.npz").exists()
