import numpy as np
import pytest

from demo2robot import cache
from demo2robot.datasets.samples import blob_creature
from demo2robot.geometry.descriptors import hks, wks
from demo2robot.geometry.geodesic import geodesic_from, geodesic_matrix
from demo2robot.geometry.spectral import laplacian, spectral_basis

from conftest import random_rotation

SPHERE_EIGS = np.array([0] + [2] * 3 + [6] * 5 + [12] * 7, float)  # l(l+1), multiplicity 2l+1


@pytest.mark.parametrize("method", ["cotangent", "robust"])
def test_sphere_eigenvalues_approach_l_l_plus_1(unit_sphere, method):
    v, f = unit_sphere
    basis = spectral_basis(v, f, k=16, method=method)
    assert basis.evals[0] == pytest.approx(0, abs=1e-6)
    np.testing.assert_allclose(basis.evals[1:], SPHERE_EIGS[1:], rtol=0.01)
    # M-orthonormal basis
    gram = basis.evecs.T @ (basis.mass[:, None] * basis.evecs)
    np.testing.assert_allclose(gram, np.eye(16), atol=1e-8)
    assert basis.mass.sum() == pytest.approx(4 * np.pi, rel=0.01)


def test_point_cloud_laplacian_spectrum(unit_sphere):
    v, _ = unit_sphere
    basis = spectral_basis(v, None, k=9)
    np.testing.assert_allclose(basis.evals[1:], SPHERE_EIGS[1:9], rtol=0.05)


def test_auto_method_uses_robust_laplacian_on_non_manifold_edges(unit_sphere):
    v, f = unit_sphere
    # A fin: an extra triangle on an existing edge makes that edge non-manifold.
    fin_vertex = v[f[0, 0]] * 1.5
    v2 = np.vstack([v, fin_vertex])
    f2 = np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]])
    L_auto, m_auto = laplacian(v2, f2, "auto")
    L_rob, m_rob = laplacian(v2, f2, "robust")
    assert abs(L_auto - L_rob).max() == pytest.approx(0)
    np.testing.assert_allclose(m_auto, m_rob)


def test_hks_and_wks_unchanged_under_rigid_motion():
    shape = blob_creature(3, subdivisions=3, rotate=False).mesh
    R = random_rotation(7)
    moved = shape.vertices @ R.T + np.array([0.3, -2.0, 5.0])
    b0 = spectral_basis(shape.vertices, shape.faces, 40)
    b1 = spectral_basis(moved, shape.faces, 40)
    np.testing.assert_allclose(b0.evals, b1.evals, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(hks(b0, 16), hks(b1, 16), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(wks(b0, 16), wks(b1, 16), rtol=1e-5, atol=1e-8)
    # ...but they do tell points apart
    assert np.std(hks(b0, 16)[:, 0]) > 1e-3 * np.mean(hks(b0, 16)[:, 0])


def test_heat_geodesics_match_great_circles(unit_sphere):
    v, f = unit_sphere
    d = geodesic_from(v, f, [0, 100])
    for row, src in zip(d, [0, 100]):
        truth = np.arccos(np.clip(v @ v[src], -1, 1))
        far = truth > 0.3
        rel = np.abs(row[far] - truth[far]) / truth[far]
        assert rel.mean() < 0.02 and rel.max() < 0.06


def test_operators_are_cached_by_content(unit_sphere, tmp_path, monkeypatch):
    monkeypatch.setenv("DEMO2ROBOT_CACHE", str(tmp_path))
    v, f = unit_sphere
    spectral_basis(v, f, k=8)
    files = list((tmp_path / "spectral").glob("*.npz"))
    assert len(files) == 1
    spectral_basis(v, f, k=8)  # hit: no new entry
    assert len(list((tmp_path / "spectral").glob("*.npz"))) == 1
    spectral_basis(v * 1.01, f, k=8)  # other content: other key
    assert len(list((tmp_path / "spectral").glob("*.npz"))) == 2
    small = blob_creature(0, subdivisions=2).mesh
    g1 = geodesic_matrix(small.vertices, small.faces)
    assert g1.shape == (small.n_vertices, small.n_vertices)
    np.testing.assert_allclose(g1, g1.T)
    assert len(list((tmp_path / "geodesic").glob("*.npz"))) == 1
    # cache off: nothing written
    monkeypatch.setenv("DEMO2ROBOT_CACHE", "off")
    assert cache.cache_dir() is None
    spectral_basis(v * 1.02, f, k=8)
    assert len(list((tmp_path / "spectral").glob("*.npz"))) == 2


def test_eigenbasis_is_reproducible_call_to_call(unit_sphere):
    """ARPACK's default start vector is random: a cache miss must not give a different basis."""
    from demo2robot.geometry.spectral import eigenbasis
    v, f = unit_sphere
    L, mass = laplacian(v, f, "cotangent")
    a, b = eigenbasis(L, mass, 20), eigenbasis(L, mass, 20)
    assert np.array_equal(a.evecs, b.evecs) and np.array_equal(a.evals, b.evals)
