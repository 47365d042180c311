"""The support surface: a plane plus a smooth height map over it, so that a real cloth table (folds and
sags of 1-2 cm at 1 m, against 1 mm of depth noise) is still "the table" and not an object.

The height map is a bilinear grid of heights above the RANSAC plane, fitted to the pixels near the
plane by asymmetric least squares: points below the surface pull it down at full weight, points above
it (objects, hands) at a tiny weight, because everything that is not the table stands on it. The
tolerance for "on the table" comes from the measured residuals, never below the flat-table 4 mm.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from demo2robot.io.recording import Intrinsics
from demo2robot.perception.pointcloud import point_image
from demo2robot.perception.segmentation import Plane, fit_table_plane


@dataclass(frozen=True)
class TableConfig:
    band: float = 0.03  # m either side of the plane: candidates for the cloth surface
    grid: tuple[int, int] = (16, 12)  # height-map cells across the image (x, y), any resolution
    smoothness: float = 0.1  # weight of the height map's second differences (per cell)
    above_weight: float = 0.02  # weight of points above the fitted surface (objects) in each refit
    iterations: int = 4
    min_tolerance: float = 0.004  # m: the flat-table threshold; real residuals raise it
    max_tolerance: float = 0.02  # m: a lower object would be lost in the table
    sigmas: float = 4.0  # tolerance = this many times the measured spread at the pixel's depth
    sample: int = 20000  # surface points used in the fit


@dataclass(frozen=True)
class TableModel:
    plane: Plane
    grid: np.ndarray  # (gy + 1, gx + 1) surface heights above the plane at the grid nodes (m)
    image_size: tuple[int, int]  # (width, height) the grid spans
    tolerance: float  # m: heights within this of the surface are table (at the table's median depth)
    residual_mad: float  # m: robust spread of the table pixels about the surface (the measured noise)
    max_departure: float  # m: largest |surface - plane| (how far the cloth departs from a plane)
    noise: tuple[float, float] = (0.0, 0.0)  # spread = s0 + s2 z^2 (m): depth noise grows with distance squared
    limits: tuple[float, float, float] = (0.004, 0.02, 4.0)  # min and max tolerance (m), sigmas

    def tolerance_at(self, depth: np.ndarray) -> np.ndarray:
        """Per-pixel tolerance from the measured noise at that depth."""
        lo, hi, k = self.limits
        s0, s2 = self.noise
        return np.clip(k * (s0 + s2 * depth.astype(np.float64) ** 2), lo, hi)

    def above(self, depth: np.ndarray, intr: Intrinsics, max_height: float, max_depth: float) -> np.ndarray:
        """Pixels standing on the table: more than the tolerance above it, below max_height, within range."""
        h = self.heights(depth, intr)
        return (depth > 0) & (depth < max_depth) & (h > self.tolerance_at(depth)) & (h < max_height)

    @cached_property
    def _surface(self) -> np.ndarray:
        return self.surface_uncached()

    def surface(self) -> np.ndarray:
        """(H, W) surface height above the plane at every pixel; computed once per model (a fixed
        camera's one table serves every frame)."""
        return self._surface

    def surface_uncached(self) -> np.ndarray:
        """(H, W) surface height above the plane at every pixel (bilinear in the grid)."""
        w, h = self.image_size
        gy, gx = self.grid.shape[0] - 1, self.grid.shape[1] - 1
        x = np.linspace(0, gx, w, endpoint=False) + 0.5 * gx / w
        y = np.linspace(0, gy, h, endpoint=False) + 0.5 * gy / h
        x0, y0 = np.minimum(x.astype(int), gx - 1), np.minimum(y.astype(int), gy - 1)
        fx, fy = x - x0, y - y0
        g = self.grid
        top = g[y0][:, x0] * (1 - fx) + g[y0][:, x0 + 1] * fx
        bottom = g[y0 + 1][:, x0] * (1 - fx) + g[y0 + 1][:, x0 + 1] * fx
        return top * (1 - fy)[:, None] + bottom * fy[:, None]

    def heights(self, depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
        """(H, W) height of every pixel above the table surface (0 where there is no depth)."""
        h = point_image(depth, intr) @ self.plane.normal + self.plane.d - self.surface()
        return np.where(depth > 0, h, 0.0)


def fit_table(depth: np.ndarray, intr: Intrinsics, config: TableConfig = TableConfig(), seed: int = 0) -> TableModel | None:
    plane = fit_table_plane(depth, intr, seed=seed)
    if plane is None:
        return None
    h = point_image(depth, intr) @ plane.normal + plane.d
    near = (depth > 0) & (np.abs(h) < config.band)
    v, u = np.nonzero(near)
    if len(u) < 100:
        return None
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(u), min(config.sample, len(u)), replace=False)
    u, v, z = u[pick], v[pick], h[v[pick], u[pick]]
    grid = _fit_grid(u, v, z, intr.width, intr.height, config)
    flat = TableModel(plane, grid, (intr.width, intr.height), config.min_tolerance, 0.0, float(np.abs(grid).max()))
    return measure_noise(flat, depth, intr, config, seed)


def measure_noise(table: TableModel, depth: np.ndarray, intr: Intrinsics, config: TableConfig = TableConfig(),
                  seed: int = 0) -> TableModel:
    """The table with its noise model and tolerance measured on one frame's depth (a fixed camera's
    surface is fitted on the median of several frames, whose noise is lower than any single frame's)."""
    h = table.heights(depth, intr)
    near = (depth > 0) & (np.abs(h) < config.max_tolerance)
    v, u = np.nonzero(near)
    pick = np.random.default_rng(seed).choice(len(u), min(config.sample, len(u)), replace=False)
    r, depth_at = h[v[pick], u[pick]], depth[v[pick], u[pick]].astype(np.float64)
    mad = float(1.4826 * np.median(np.abs(r - np.median(r)))) if len(r) else 0.0
    noise = _noise_model(r, depth_at)
    limits = (config.min_tolerance, config.max_tolerance, config.sigmas)
    model = TableModel(table.plane, table.grid, table.image_size, config.min_tolerance, mad, table.max_departure,
                       noise, limits)
    tol = float(model.tolerance_at(np.array([np.median(depth_at) if len(depth_at) else 0.0]))[0])
    return TableModel(table.plane, table.grid, table.image_size, tol, mad, table.max_departure, noise, limits)


def _noise_model(residuals: np.ndarray, depth: np.ndarray, bins: int = 6) -> tuple[float, float]:
    """s0 + s2 z^2 through the robust spread (1.4826 MAD) of the residuals in depth bins (non-negative
    least squares): a RealSense's error grows with distance squared, so one threshold for the whole
    table is too tight far away (noise taken for objects) or too loose near."""
    from scipy.optimize import nnls
    if len(residuals) < 50:
        return 0.0, 0.0
    edges = np.quantile(depth, np.linspace(0, 1, bins + 1))
    zs, ss = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (depth >= a) & (depth <= b)
        if sel.sum() >= 20:
            q = residuals[sel]
            zs.append(float(np.median(depth[sel])))
            ss.append(float(1.4826 * np.median(np.abs(q - np.median(q)))))
    if not zs:
        return 0.0, 0.0
    zs, ss = np.array(zs), np.array(ss)
    coef, _ = nnls(np.column_stack([np.ones_like(zs), zs ** 2]), ss)
    return float(coef[0]), float(coef[1])


def _fit_grid(u, v, z, width: int, height: int, config: TableConfig) -> np.ndarray:
    """Asymmetric least squares for the bilinear height grid (small dense normal equations)."""
    gx, gy = config.grid
    x, y = (u + 0.5) / width * gx, (v + 0.5) / height * gy
    x0, y0 = np.minimum(x.astype(int), gx - 1), np.minimum(y.astype(int), gy - 1)
    fx, fy = x - x0, y - y0
    nx = gx + 1
    cols = np.stack([y0 * nx + x0, y0 * nx + x0 + 1, (y0 + 1) * nx + x0, (y0 + 1) * nx + x0 + 1], axis=1)
    vals = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
    n = (gx + 1) * (gy + 1)
    L = _second_differences(gx + 1, gy + 1)
    # per-cell smoothness, scaled with the number of points so that the balance does not depend on it
    reg = config.smoothness * len(z) / n * (L.T @ L)
    # normal equations accumulated from each point's four bilinear weights (A is 4-sparse per row)
    pair_i, pair_j = np.repeat(cols, 4, axis=1), np.tile(cols, (1, 4))
    pair_v = np.repeat(vals, 4, axis=1) * np.tile(vals, (1, 4))
    w = np.ones(len(z))
    g = np.zeros(n)
    for _ in range(config.iterations):
        AtA = np.bincount((pair_i * n + pair_j).ravel(), (pair_v * w[:, None]).ravel(), n * n).reshape(n, n)
        Atz = np.bincount(cols.ravel(), (vals * (w * z)[:, None]).ravel(), n)
        g = np.linalg.solve(AtA + reg + 1e-9 * np.eye(n), Atz)
        r = z - (vals * g[cols]).sum(axis=1)
        w = np.where(r > config.min_tolerance, config.above_weight, 1.0)
    return g.reshape(gy + 1, gx + 1)


def _second_differences(nx: int, ny: int) -> np.ndarray:
    rows = []
    for j in range(ny):
        for i in range(nx):
            for di, dj in ((1, 0), (0, 1)):
                if 0 < i < nx - 1 if di else 0 < j < ny - 1:
                    r = np.zeros(nx * ny)
                    r[j * nx + i] = -2
                    r[(j - dj) * nx + i - di] = 1
                    r[(j + dj) * nx + i + di] = 1
                    rows.append(r)
    return np.array(rows)
