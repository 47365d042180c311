import numpy as np
import pytest
import torch

from demo2robot.datasets.samples import blob_creature
from demo2robot.evaluation.metrics import geodesic_errors
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.prepare import prepare_mesh
from demo2robot.geometry.spectral import spectral_basis
from demo2robot.geometry.descriptors import geometric_features
from demo2robot.matching.fmap import (
    FmapConfig, build_problem, energy_and_grad, energy_terms, entropy_samples_of, fit_functional_map, soft_map,
)
from demo2robot.matching.pointwise import extract_p2p, zoomout, zoomout_sizes

from conftest import random_rotation


@pytest.fixture(scope="module")
def self_pair():
    """A shape and a rigidly moved, differently remeshed copy of itself, with true correspondence."""
    shape = blob_creature(11, subdivisions=5, rotate=False).mesh
    R = random_rotation(3)
    moved = Mesh(shape.vertices @ R.T + 1.0, shape.faces, name="moved")
    src, tgt = prepare_mesh(shape, 700), prepare_mesh(moved, 800)
    bs = spectral_basis(src.mesh.vertices, src.mesh.faces, 60)
    bt = spectral_basis(tgt.mesh.vertices, tgt.mesh.faces, 60)
    f, g = geometric_features(bs), geometric_features(bt)
    # truth on the remeshes: nearest source vertex to each target vertex, in the source frame
    from scipy.spatial import cKDTree

    tgt_in_src_frame = src.transform.apply((tgt.transform.invert(tgt.mesh.vertices) - 1.0) @ R)
    truth = cKDTree(src.mesh.vertices).query(tgt_in_src_frame)[1]
    return dict(src=src.mesh, tgt=tgt.mesh, bs=bs, bt=bt, f=f, g=g, truth=truth)


def _torch_energy(C, bs, bt, f, g, cfg):
    """The paper's energy written naively on dense torch tensors (the reference)."""
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    k = cfg.k
    PhiM, PhiN = t(bs.evecs[:, :k]), t(bt.evecs[:, :k])
    aM, aN = t(bs.mass), t(bt.mass)
    pinvM, pinvN = PhiM.T * aM, PhiN.T * aN
    F, G = pinvM @ t(f), pinvN @ t(g)
    desc = ((C @ F - G) ** 2).sum()
    D = (t(bt.evals[:k])[:, None] - t(bs.evals[:k])[None, :]) ** 2
    lap = (D / D.sum() * C**2).sum()
    comm = 0.0
    for p in range(f.shape[1]):
        X = pinvM @ (t(f[:, p])[:, None] * PhiM)
        Y = pinvN @ (t(g[:, p])[:, None] * PhiN)
        comm = comm + ((C @ X - Y @ C) ** 2).sum()
    Pi = PhiN @ C @ pinvM
    nN, nM = Pi.shape
    s2o = ((Pi.sum(1) - 1) ** 2).sum() + ((Pi.sum(0) - nN / nM) ** 2).sum()
    Pc = Pi.clamp(1e-12, 1.0)
    ent = -(Pc * torch.log(Pc)).sum()
    total = desc + cfg.alpha * lap + cfg.beta * comm + cfg.entropy * ent + cfg.sum_to_one * s2o
    return total, dict(descriptor=desc, laplacian=lap, commutativity=comm, sum_to_one=s2o, entropy=ent)


def test_energy_and_gradient_match_torch_autograd(self_pair):
    p = self_pair
    # entropy weight up so its gradient shows; float64 for a tight comparison
    cfg = FmapConfig(entropy_samples=None, entropy=1e-2, entropy_dtype="float64")
    problem = build_problem(p["bs"], p["bt"], p["f"], p["g"], cfg)
    C0 = np.random.default_rng(0).normal(scale=0.3, size=(10, 10)) + np.eye(10)
    e, grad = energy_and_grad(C0.ravel(), problem)
    Ct = torch.tensor(C0, requires_grad=True)
    e_ref, terms_ref = _torch_energy(Ct, p["bs"], p["bt"], p["f"], p["g"], cfg)
    e_ref.backward()
    assert e == pytest.approx(e_ref.item(), rel=1e-9)
    np.testing.assert_allclose(grad, Ct.grad.numpy().ravel(), rtol=1e-6, atol=1e-9 * np.abs(grad).max())
    terms = energy_terms(C0, problem)
    for name, value in terms_ref.items():
        assert terms[name] == pytest.approx(value.item(), rel=1e-9), name


def test_sampled_entropy_tracks_exact_entropy(self_pair):
    p = self_pair
    exact = build_problem(p["bs"], p["bt"], p["f"], p["g"], FmapConfig(entropy_samples=None))
    cfg = FmapConfig(entropy_samples=256)
    samples = entropy_samples_of(p["src"].vertices, cfg), entropy_samples_of(p["tgt"].vertices, cfg)
    sampled = build_problem(p["bs"], p["bt"], p["f"], p["g"], cfg, *samples)
    C = np.eye(10)
    assert energy_terms(C, sampled)["entropy"] == pytest.approx(energy_terms(C, exact)["entropy"], rel=0.1)


def test_self_match_of_moved_remeshed_copy_has_small_geodesic_error(self_pair):
    p = self_pair
    cfg = FmapConfig()
    samples = entropy_samples_of(p["src"].vertices, cfg), entropy_samples_of(p["tgt"].vertices, cfg)
    result = fit_functional_map(p["bs"], p["bt"], p["f"], p["g"], cfg, *samples)
    assert result.converged
    t2s = extract_p2p(result.C, p["bs"], p["bt"], "nn")
    err = geodesic_errors(p["src"].vertices, p["src"].faces, t2s, p["truth"])
    assert err.mean() < 0.05
    # ZoomOut refines the same map further
    C_zo = zoomout(result.C, p["bs"], p["bt"], 40)
    err_zo = geodesic_errors(p["src"].vertices, p["src"].faces, extract_p2p(C_zo, p["bs"], p["bt"], "nn"), p["truth"])
    assert err_zo.mean() < err.mean()
    for method in ("argmax", "hungarian"):
        m = extract_p2p(result.C, p["bs"], p["bt"], method)
        assert m.shape == (p["tgt"].n_vertices,) and m.min() >= 0 and m.max() < p["src"].n_vertices
        assert geodesic_errors(p["src"].vertices, p["src"].faces, m, p["truth"]).mean() < 0.1


def test_one_zoomout_run_gives_the_map_of_every_smaller_size(self_pair):
    p = self_pair
    C0 = np.eye(10)[:, :8]  # a non-square start, as a fit with k_N != k_M gives
    sizes = [8, 20, 35, 60, 500]  # at the start, in between, and beyond the bases (clipped)
    at = zoomout_sizes(C0, p["bs"], p["bt"], sizes)
    for size in sizes:
        assert np.array_equal(at[size], zoomout(C0, p["bs"], p["bt"], size)), size
    assert at[8] is C0 and at[500].shape == (min(p["bs"].k, p["bt"].k),) * 2


def _soft_assignment_stats(C, bs, bt):
    """(entropy of the clamped Pi, sum-to-1 residual) on the dense Pi, no sampling."""
    Pi = soft_map(C, bs, bt)
    nN, nM = Pi.shape
    Pc = np.clip(Pi, 1e-12, 1)
    entropy = -np.sum(Pc * np.log(Pc))
    residual = np.sum((Pi.sum(1) - 1) ** 2) + np.sum((Pi.sum(0) - nN / nM) ** 2)
    top10 = np.sort(np.clip(Pi, 0, None), axis=1)[:, -10:].sum(1) / np.clip(Pi, 0, None).sum(1)
    return entropy, residual, top10.mean()


def test_entropy_and_sum_to_one_terms_make_pi_sparser_and_a_soft_assignment():
    """Cross-instance pair (non-isometric), the paper's weights: both terms show in Pi."""
    a, b = blob_creature(1, 4).mesh, blob_creature(2, 4).mesh
    pa, pb = prepare_mesh(a, 800), prepare_mesh(b, 800)
    bs = spectral_basis(pa.mesh.vertices, pa.mesh.faces, 60)
    bt = spectral_basis(pb.mesh.vertices, pb.mesh.faces, 60)
    f, g = geometric_features(bs), geometric_features(bt)
    plain = fit_functional_map(bs, bt, f, g, FmapConfig(entropy=0, sum_to_one=0))
    samples = entropy_samples_of(pa.mesh.vertices, FmapConfig()), entropy_samples_of(pb.mesh.vertices, FmapConfig())
    paper = fit_functional_map(bs, bt, f, g, FmapConfig(), *samples)
    ent_plain, res_plain, top_plain = _soft_assignment_stats(plain.C, bs, bt)
    ent_paper, res_paper, top_paper = _soft_assignment_stats(paper.C, bs, bt)
    # measured here: entropy -1.8%, residual -15%, top-10 row mass +7%
    assert ent_paper < 0.99 * ent_plain
    assert res_paper < 0.9 * res_plain
    assert top_paper > 1.03 * top_plain
    # a heavier entropy weight pushes further in the same direction
    heavy = fit_functional_map(bs, bt, f, g, FmapConfig(entropy=1e-4), *samples)
    assert _soft_assignment_stats(heavy.C, bs, bt)[0] < ent_paper


def test_nearest_rows_brute_force_matches_a_kd_tree():
    from scipy.spatial import cKDTree

    from demo2robot.matching.pointwise import nearest_rows

    rng = np.random.default_rng(0)
    for d in (3, 30):  # k-d tree below the switch, blocked GEMM above
        P, Q = rng.normal(size=(700, d)), rng.normal(size=(2100, d))
        np.testing.assert_array_equal(nearest_rows(P, Q), cKDTree(P).query(Q)[1])


def test_the_orientation_term_tells_a_shape_from_its_mirror_image():
    """Ren et al. 2018's term: the true map of a rigidly moved copy commutes with the orientation
    operators (residual near 0); the true map onto the mirror image (x -> -x, faces turned so they
    stay outward) anticommutes (residual of the order of the operators themselves), which the
    intrinsic descriptors and every other term of the energy cannot see."""
    from demo2robot.geometry.gradients import tangent_gradients
    from demo2robot.matching.fmap import orientation_operators
    shape = blob_creature(4, subdivisions=4, rotate=False).mesh
    R = random_rotation(5)
    copies = {"moved": Mesh(shape.vertices @ R.T, shape.faces),
              "mirror": Mesh(shape.vertices * [-1.0, 1.0, 1.0], shape.faces[:, ::-1].copy())}
    k = 12

    def ops(mesh):
        basis = spectral_basis(mesh.vertices, mesh.faces, k)
        f = geometric_features(basis)
        return basis, orientation_operators(basis, tangent_gradients(mesh.vertices, mesh.faces), f)
    bm, O_M = ops(shape)
    residual = {}
    for name, mesh in copies.items():
        bn, O_N = ops(mesh)
        C = bn.project(bm.evecs)  # the true map (same vertices): Phi_N^+ Phi_M
        residual[name] = (np.linalg.norm(C @ O_M - O_N @ C) / np.linalg.norm(O_N),
                          np.linalg.norm(C @ O_M + O_N @ C) / np.linalg.norm(O_N))
        # the paper's terms alone score both true maps alike (intrinsic descriptors are mirror-blind)
        problem = build_problem(bm, bn, geometric_features(bm), geometric_features(bn), FmapConfig(k=k))
        assert energy_terms(C[:k, :k], problem)["descriptor"] < 1e-6 * np.sum(bn.project(geometric_features(bn)) ** 2)
    assert residual["moved"][0] < 0.05 < 0.5 < residual["moved"][1], residual
    assert residual["mirror"][1] < 0.05 < 0.5 < residual["mirror"][0], residual
    # and the term is in the energy only when asked
    bn, O_N = ops(copies["mirror"])
    on = build_problem(bm, bn, geometric_features(bm), geometric_features(bn), FmapConfig(k=k, orientation=1.0),
                       orientation=(O_M, O_N))
    assert "orientation" in on.terms and "orientation" not in build_problem(
        bm, bn, geometric_features(bm), geometric_features(bn), FmapConfig(k=k)).terms


def test_eigenvalues_over_the_largest_make_the_laplacian_term_blind_to_scale(self_pair):
    """FmapConfig.eigenvalues max: each mesh's eigenvalues over its own largest, so a
    target twice the size (eigenvalues / 4) gives the same term; the sum convention compares the raw
    eigenvalues and does not."""
    from dataclasses import replace
    bs, bt = self_pair["bs"], self_pair["bt"]
    f, g = self_pair["f"], self_pair["g"]
    bigger = replace(bt, evals=bt.evals / 4.0)
    for eig, same in (("max", True), ("sum", False)):
        cfg = FmapConfig(eigenvalues=eig)
        a, b = (build_problem(bs, t, f, g, cfg).terms["laplacian"].H for t in (bt, bigger))
        assert np.allclose(a, b) is same, eig
    D = np.diag(build_problem(bs, bt, f, g, FmapConfig(eigenvalues="max")).terms["laplacian"].H).reshape(10, 10)
    assert D.max() <= 1.0 and np.allclose(np.diag(D), 0, atol=0.05)  # near-isometric pair: a near-zero diagonal
