"""Objects as smooth unions of tubes: a polyline axis with a radius that varies along it and around it.

Every primitive is a Tube, so every surface point gets the same parametric coordinates: the part
it belongs to, the fraction t along that part's axis (arc length) and the angle theta around it.
Semantic groups and colours are functions of those coordinates, evaluated wherever they are
needed (on the fine colour mesh and again on the remeshed simple mesh). Shapes are extracted by
marching cubes on the smooth-min field, so topology (holes, handles) comes from the parts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

RadiusFn = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (t, theta) -> radius


@dataclass
class Tube:
    name: str
    axis: np.ndarray  # (m, 3) polyline, m >= 2
    radius: RadiusFn
    ref: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))  # theta = 0 direction
    subtract: bool = False  # carve this tube out of the union (a mug's cavity)

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(approximate signed distance, t in [0, 1], theta in (-pi, pi]) for every point."""
        a = self.axis[:-1]
        seg = self.axis[1:] - a
        seg_len = np.linalg.norm(seg, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        total = cum[-1]
        best_d = np.full(len(points), np.inf)
        best_t = np.zeros(len(points))
        best_w = np.zeros_like(points)
        best_s = np.zeros(len(points), dtype=np.int64)
        for s in range(len(seg)):
            rel = points - a[s]
            u = np.clip(rel @ seg[s] / (seg_len[s] ** 2), 0.0, 1.0)
            w = rel - u[:, None] * seg[s]
            d = np.linalg.norm(w, axis=1)
            better = d < best_d
            best_d[better] = d[better]
            best_t[better] = (cum[s] + u[better] * seg_len[s]) / total
            best_w[better] = w[better]
            best_s[better] = s
        tangent = seg / seg_len[:, None]
        e1 = self.ref[None, :] - (tangent @ self.ref)[:, None] * tangent
        e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-12)
        e2 = np.cross(tangent, e1)
        theta = np.arctan2(np.einsum("ij,ij->i", best_w, e2[best_s]), np.einsum("ij,ij->i", best_w, e1[best_s]))
        return best_d - self.radius(best_t, theta), best_t, theta


@dataclass
class Box:
    """Axis-aligned rounded box: t runs along `main` (0 = x) from its low face, theta around it."""

    name: str
    centre: np.ndarray
    half: np.ndarray
    rounding: float = 0.02
    main: int = 0
    subtract: bool = False

    @property
    def axis(self) -> np.ndarray:  # extent, for bounds
        return np.stack([self.centre - self.half, self.centre + self.half])

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rel = points - self.centre
        q = np.abs(rel) - self.half + self.rounding
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        d = outside + np.minimum(q.max(axis=1), 0.0) - self.rounding
        t = np.clip((rel[:, self.main] + self.half[self.main]) / (2 * self.half[self.main]), 0, 1)
        a, b = [i for i in range(3) if i != self.main]
        return d, t, np.arctan2(rel[:, b], rel[:, a])


def smooth_union(distances: np.ndarray, k: float) -> np.ndarray:
    """Exponential smooth minimum over parts (axis 0): blends joints over a width ~k."""
    m = distances.min(axis=0)
    return m - k * np.log(np.exp(-(distances - m) / k).sum(axis=0))


@dataclass
class PartCoords:
    part: np.ndarray  # (N,) index into the shape's tubes (additive parts only)
    t: np.ndarray
    theta: np.ndarray
    points: np.ndarray  # (N, 3) canonical-frame positions


@dataclass
class ImplicitShape:
    tubes: list  # Tube | Box
    blend: float = 0.02

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.tubes]

    def field(self, points: np.ndarray) -> np.ndarray:
        adds = [t.evaluate(points)[0] for t in self.tubes if not t.subtract]
        d = smooth_union(np.stack(adds), self.blend)
        for t in self.tubes:
            if t.subtract:
                d = np.maximum(d, -t.evaluate(points)[0])
        return d

    def coords(self, points: np.ndarray) -> PartCoords:
        """Parametric coordinates of surface points: the additive part nearest to its surface."""
        evals = [t.evaluate(points) for t in self.tubes]
        dist = np.stack([np.abs(e[0]) if not t.subtract else np.full(len(points), np.inf)
                         for e, t in zip(evals, self.tubes)])
        # a carved surface (inside the cavity) belongs to the carving tube
        for i, (e, t) in enumerate(zip(evals, self.tubes)):
            if t.subtract:
                dist[i] = np.abs(e[0])
        part = np.argmin(dist, axis=0)
        idx = np.arange(len(points))
        t = np.stack([e[1] for e in evals])[part, idx]
        theta = np.stack([e[2] for e in evals])[part, idx]
        return PartCoords(part, t, theta, points)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box around every additive part: its axis extent grown by its largest radius."""
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        t, th = np.meshgrid(np.linspace(0, 1, 33), np.linspace(-np.pi, np.pi, 33))
        for part in self.tubes:
            if part.subtract:
                continue
            reach = part.rounding if isinstance(part, Box) else float(np.max(part.radius(t.ravel(), th.ravel())))
            lo = np.minimum(lo, part.axis.min(axis=0) - reach)
            hi = np.maximum(hi, part.axis.max(axis=0) + reach)
        margin = 2 * self.blend + 0.02
        return lo - margin, hi + margin

    def surface(self, resolution: int = 64) -> tuple[np.ndarray, np.ndarray]:
        """Marching-cubes triangle mesh of the zero level set (vertices, faces)."""
        from skimage.measure import marching_cubes

        lo, hi = self.bounds()
        spacing = (hi - lo).max() / (resolution - 1)
        dims = np.maximum(np.ceil((hi - lo) / spacing).astype(int) + 1, 4)
        grid = _grid(lo, lo + spacing * (dims - 1), dims)
        values = self.field(grid.reshape(-1, 3)).reshape(grid.shape[:3])
        verts, faces, _, _ = marching_cubes(values, level=0.0, spacing=(spacing,) * 3)
        return verts + lo, faces.astype(np.int64)


def _grid(lo: np.ndarray, hi: np.ndarray, n) -> np.ndarray:
    n = np.broadcast_to(np.asarray(n), (3,))
    axes = [np.linspace(lo[i], hi[i], int(n[i])) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


# Radius profiles and axes shared by the categories.

def arc(length: float, bend: float, n: int = 12, plane: tuple[int, int] = (0, 2), start=(0.0, 0.0, 0.0), direction: int = 0) -> np.ndarray:
    """Polyline of `length` along axis `direction`, bent by `bend` (sagitta / length) in `plane`."""
    s = np.linspace(0.0, 1.0, n)
    pts = np.zeros((n, 3))
    pts[:, direction] = s * length
    other = plane[1] if plane[0] == direction else plane[0]
    pts[:, other] = 4 * bend * length * s * (1 - s)
    return pts + np.asarray(start, float)


def segment(a, b, n: int = 2) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def dome(power: float = 0.5) -> Callable[[np.ndarray], np.ndarray]:
    """sin(pi t)^power: 0 at both ends, rounded for power ~0.5."""
    return lambda t: np.sin(np.pi * np.clip(t, 0, 1)) ** power


def constant(r: float) -> RadiusFn:
    return lambda t, th: np.full_like(t, r)


def superellipse(a: float, b: float, p: float = 4.0) -> Callable[[np.ndarray], np.ndarray]:
    """Cross-section radius at angle theta of |x/a|^p + |y/b|^p = 1 (p = 2: ellipse, large p: rectangle)."""
    return lambda th: (np.abs(np.cos(th) / a) ** p + np.abs(np.sin(th) / b) ** p) ** (-1.0 / p)
