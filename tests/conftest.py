import os

import numpy as np
import pytest
import trimesh


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Every test run gets its own operator cache, so no result comes from a stale entry."""
    os.environ["DEMO2ROBOT_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield


@pytest.fixture(scope="session")
def unit_sphere():
    s = trimesh.creation.icosphere(subdivisions=4)
    return np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)


def random_rotation(seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=4)
    return trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3]
