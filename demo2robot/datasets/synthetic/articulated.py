"""Untextured articulated bodies (humanoids, quadrupeds) with exact vertex-to-vertex ground truth.

One rest mesh per body type and seed (smooth union of tapered bones, marching cubes, quadric
decimation); every instance is that mesh skinned to a new pose (linear blend skinning), and for the
non-isometric categories to new proportions too (limb length, thickness, head size per identity).
So all instances of a body type share connectivity and "vertex i matches vertex i" is the ground
truth, left and right limbs included: a left/right flip scores as the error it is. No colour, so
appearance features see shading only; a random rotation per instance removes any canonical pose.

This is the project's stand-in for the untextured human and animal benchmarks (FAUST, SCAPE,
SMAL, TOSCA) that cannot be downloaded here; `write_articulated_pairs` writes a pair list that
`demo2robot bench --pairs` scores like any public one.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from demo2robot.datasets.synthetic.generate import random_pose
from demo2robot.datasets.synthetic.sdf import ImplicitShape, Tube, segment
from demo2robot.geometry.mesh import Mesh, clean

ARTICULATED_VERSION = 3
REST_VERTICES = 5000  # about FAUST's 6890


@dataclass(frozen=True)
class Bone:
    name: str
    parent: int  # index into the skeleton, -1 for the root
    head: np.ndarray  # (3,) rest position of the joint
    tail: np.ndarray
    radius: tuple[float, float]  # at head, at tail
    group: str  # proportions are drawn per group: "arm", "leg", "spine", "head", "tail"
    hinge: np.ndarray | None = None  # a one-axis joint (elbow, knee) bends by a positive turn about this rest axis
    limit: float = 0.5  # largest joint rotation, radians


def _bones(spec: list[tuple]) -> list[Bone]:
    names = [s[0] for s in spec]
    out = []
    for name, parent, head, tail, r, group, *rest in spec:
        hinge = np.asarray(rest[0], float) if rest and rest[0] is not None else None
        limit = rest[1] if len(rest) > 1 else 0.5
        out.append(Bone(name, names.index(parent) if parent else -1, np.asarray(head, float),
                        np.asarray(tail, float), r, group, hinge, limit))
    return out


def humanoid(rng: np.random.Generator) -> list[Bone]:
    """An A-pose body about 1.7 units tall, z up, facing -y (nose, bust and feet to the front, seat
    behind); left limbs at +x."""
    scale = rng.uniform(0.95, 1.05, 3)  # one per seed: the rest build differs between splits, joints still meet
    j = lambda *p: np.asarray(p, float) * scale  # noqa: E731
    spec = [("pelvis", None, j(0, 0, 0.95), j(0, 0, 1.15), (0.15, 0.14), "spine", None, 0.3),
            ("chest", "pelvis", j(0, 0, 1.15), j(0, 0, 1.42), (0.14, 0.16), "spine", None, 0.35),
            ("neck", "chest", j(0, 0, 1.42), j(0, 0, 1.53), (0.055, 0.05), "head", None, 0.5),
            ("head", "neck", j(0, 0, 1.53), j(0, -0.02, 1.72), (0.095, 0.085), "head", None, 0.4),
            # front and back told apart, as on a real body (round tubes alone are front/back
            # symmetric, so a turn half-way about the spine would be as isometric as the truth)
            ("nose", "head", j(0, -0.06, 1.63), j(0, -0.12, 1.615), (0.028, 0.02), "head", None, 0.0),
            ("bust", "chest", j(-0.08, -0.07, 1.3), j(0.08, -0.07, 1.3), (0.07, 0.07), "spine", None, 0.0),
            ("seat", "pelvis", j(-0.075, 0.07, 0.98), j(0.075, 0.07, 0.98), (0.09, 0.09), "spine", None, 0.0)]
    for side, s in (("l", 1.0), ("r", -1.0)):
        # the elbow's axis: upper arm x forward, so a positive turn brings the hand forward; the right
        # one is the left's mirror image (an axis is a pseudovector: x kept, y and z negated)
        elbow = (-0.18, 0.0, -0.2 * s)
        spec += [(f"shoulder_{side}", "chest", j(0, 0, 1.38), j(s * 0.2, 0, 1.38), (0.06, 0.055), "arm", None, 0.2),
                 (f"upper_arm_{side}", f"shoulder_{side}", j(s * 0.2, 0, 1.38), j(s * 0.4, 0, 1.2), (0.05, 0.042), "arm", None, 1.0),
                 (f"forearm_{side}", f"upper_arm_{side}", j(s * 0.4, 0, 1.2), j(s * 0.58, -0.02, 1.03), (0.04, 0.032), "arm", elbow, 1.6),
                 (f"hand_{side}", f"forearm_{side}", j(s * 0.58, -0.02, 1.03), j(s * 0.66, -0.03, 0.93), (0.035, 0.025), "arm", None, 0.5),
                 (f"thigh_{side}", "pelvis", j(s * 0.09, 0, 0.95), j(s * 0.11, 0, 0.52), (0.085, 0.06), "leg", None, 0.7),
                 (f"shin_{side}", f"thigh_{side}", j(s * 0.11, 0, 0.52), j(s * 0.12, 0.01, 0.1), (0.055, 0.04), "leg", (1, 0, 0), 1.4),
                 (f"foot_{side}", f"shin_{side}", j(s * 0.12, 0.01, 0.1), j(s * 0.13, -0.16, 0.04), (0.045, 0.035), "leg", None, 0.4)]
    return _bones(spec)


def quadruped(rng: np.random.Generator) -> list[Bone]:
    """A four-legged animal about 1.2 units long, x forward, z up; left legs at +y; a tail behind, ears on top."""
    scale = rng.uniform(0.95, 1.05, 3)
    j = lambda *p: np.asarray(p, float) * scale  # noqa: E731
    spec = [("hips", None, j(-0.35, 0, 0.62), j(0.0, 0, 0.64), (0.14, 0.15), "spine", None, 0.25),
            ("ribs", "hips", j(0.0, 0, 0.64), j(0.3, 0, 0.66), (0.15, 0.16), "spine", None, 0.3),
            ("neck", "ribs", j(0.3, 0, 0.66), j(0.48, 0, 0.85), (0.08, 0.06), "head", None, 0.6),
            ("head", "neck", j(0.48, 0, 0.85), j(0.68, 0, 0.8), (0.08, 0.045), "head", None, 0.5),
            ("tail", "hips", j(-0.35, 0, 0.62), j(-0.7, 0, 0.5), (0.04, 0.015), "tail", None, 1.0)]
    for side, s in (("l", 1.0), ("r", -1.0)):
        spec += [(f"ear_{side}", "head", j(0.52, s * 0.05, 0.9), j(0.5, s * 0.07, 1.0), (0.025, 0.012), "head", None, 0.3)]
        for end, x, parent in (("front", 0.25, "ribs"), ("hind", -0.3, "hips")):
            spec += [(f"{end}_upper_{side}", parent, j(x, s * 0.09, 0.6), j(x + 0.02, s * 0.1, 0.33), (0.06, 0.045), "leg", None, 0.6),
                     (f"{end}_lower_{side}", f"{end}_upper_{side}", j(x + 0.02, s * 0.1, 0.33), j(x, s * 0.1, 0.04), (0.04, 0.03), "leg", (0, 1, 0), 1.2)]
    return _bones(spec)


BODIES: dict[str, Callable[[np.random.Generator], list[Bone]]] = {"humanoid": humanoid, "quadruped": quadruped}


def _frame(axis: np.ndarray) -> np.ndarray:
    """Columns: the unit axis and two unit vectors across it."""
    a = axis / np.linalg.norm(axis)
    ref = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(a, ref)
    e1 /= np.linalg.norm(e1)
    return np.stack([a, e1, np.cross(a, e1)], axis=1)


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ab = b - a
    u = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - a - u[:, None] * ab, axis=1), u


@dataclass(frozen=True)
class RestBody:
    kind: str
    bones: list[Bone]
    mesh: Mesh
    weights: np.ndarray  # (n, n_bones) skinning weights, rows sum to 1


@lru_cache(maxsize=8)  # a few seconds each; every instance of a body type and seed starts from it
def rest_body(kind: str, seed: int, vertices: int = REST_VERTICES, resolution: int = 110) -> RestBody:
    """The body type's rest mesh and skinning weights (a function of kind and seed; do not modify it)."""
    import pymeshlab

    rng = np.random.default_rng([seed, zlib.crc32(kind.encode())])
    bones = BODIES[kind](rng)
    tubes = [Tube(b.name, segment(b.head, b.tail),
                  (lambda r0, r1: (lambda t, th: r0 + (r1 - r0) * t))(*b.radius)) for b in bones]
    v, f = ImplicitShape(tubes, blend=0.025).surface(resolution)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(v, f))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=2 * vertices, preservenormal=True, planarquadric=True)
    m = ms.current_mesh()
    mesh = clean(Mesh(m.vertex_matrix(), m.face_matrix().astype(np.int64), name=f"{kind}_rest"))
    # skinning: each bone by its distance from the surface point to the bone's own surface, softly
    # (a joint's vertices blend the two bones over a few centimetres)
    d = np.stack([_segment_distance(mesh.vertices, b.head, b.tail)[0] for b in bones], axis=1)
    d -= np.array([np.mean(b.radius) for b in bones])[None, :]
    w = np.exp(-(d - d.min(axis=1, keepdims=True)) / 0.015)
    w[w < 1e-3] = 0.0
    return RestBody(kind, bones, mesh, w / w.sum(axis=1, keepdims=True))


@dataclass(frozen=True)
class Proportions:
    length: dict[str, float]  # per bone group
    thickness: dict[str, float]

    @staticmethod
    def identity() -> "Proportions":
        groups = ("arm", "leg", "spine", "head", "tail")
        return Proportions({g: 1.0 for g in groups}, {g: 1.0 for g in groups})

    @staticmethod
    def draw(rng: np.random.Generator) -> "Proportions":
        groups = ("arm", "leg", "spine", "head", "tail")
        length = {g: float(rng.uniform(0.8, 1.25)) for g in groups}
        thick = {g: float(rng.uniform(0.75, 1.35)) for g in groups}
        length["head"] = thick["head"] = float(rng.uniform(0.8, 1.3))  # a head scales as a whole
        return Proportions(length, thick)


def draw_pose(bones: list[Bone], rng: np.random.Generator) -> np.ndarray:
    """(n_bones, 3) joint rotations (axis-angle in the rest frame): hinges bend one way (knees back,
    elbows forward), the others about any axis, each within its limit."""
    pose = np.zeros((len(bones), 3))
    for i, b in enumerate(bones):
        if b.hinge is not None:
            pose[i] = b.hinge / np.linalg.norm(b.hinge) * rng.uniform(0.0, b.limit)
        else:
            axis = rng.normal(size=3)
            pose[i] = axis / np.linalg.norm(axis) * rng.uniform(0.0, b.limit)
    return pose


def skin(body: RestBody, pose: np.ndarray, proportions: Proportions) -> np.ndarray:
    """Posed vertex positions: linear blend skinning of per-bone similarity-and-stretch transforms."""
    n_bones = len(body.bones)
    G = [np.eye(3)] * n_bones  # rotation of each bone's frame from rest to posed
    H = [np.zeros(3)] * n_bones  # posed head positions
    A = [np.eye(3)] * n_bones  # full linear part: rotate, stretch along the bone, thicken across it
    for i, b in enumerate(body.bones):  # parents come before children in every skeleton
        R = _frame(b.tail - b.head)
        S = np.diag([proportions.length[b.group], proportions.thickness[b.group], proportions.thickness[b.group]])
        if b.parent < 0:
            G[i], H[i] = Rotation.from_rotvec(pose[i]).as_matrix(), b.head.copy()
        else:
            p = body.bones[b.parent]
            G[i] = G[b.parent] @ Rotation.from_rotvec(pose[i]).as_matrix()
            H[i] = H[b.parent] + A[b.parent] @ (b.head - p.head)
        A[i] = G[i] @ R @ S @ R.T
    out = np.zeros_like(body.mesh.vertices)
    for i, b in enumerate(body.bones):
        w = body.weights[:, i]
        live = w > 0
        out[live] += w[live, None] * (H[i] + (body.mesh.vertices[live] - b.head) @ A[i].T)
    return out


def make_body_instances(kind: str, seed: int, identities: int, poses: int) -> list[Mesh]:
    """identities x poses instances of one body type, all with the rest mesh's connectivity."""
    body = rest_body(kind, seed)
    out = []
    for ident in range(identities):
        rng = np.random.default_rng([seed, zlib.crc32(kind.encode()), ident])
        props = Proportions.identity() if ident == 0 else Proportions.draw(rng)
        for k in range(poses):
            v = skin(body, draw_pose(body.bones, rng), props)
            R, t = random_pose(rng)
            v = v - v.mean(axis=0)
            out.append(Mesh(v @ R.T + t, body.mesh.faces.copy(), name=f"{kind}_{ident}_{k}"))
    return out


def write_articulated_pairs(root: str | Path, seed: int, pairs_per_category: int = 6) -> Path:
    """Write OFF meshes and `pairs.txt` under root: near-isometric pairs (one identity, two poses)
    and non-isometric ones (two identities) for each body type. Returns the pair list's path."""
    from demo2robot.io.atomic import atomic_output
    from demo2robot.io.meshes import save_mesh

    root = Path(root)
    lines = [f"# articulated untextured bodies, generator v{ARTICULATED_VERSION}, seed {seed}; "
             "ground truth: vertex i matches vertex i"]
    for kind in BODIES:
        # identities 0..P-1 give the pose pairs (two poses of one identity); 1..P+1 in a chain the
        # non-isometric ones (pose 0 of identity i against pose 1 of identity i + 1)
        meshes = make_body_instances(kind, seed, identities=pairs_per_category + 2, poses=2)
        for m in meshes:
            save_mesh(m, root / kind / f"{m.name}.off")
        iso = [(meshes[2 * i], meshes[2 * i + 1]) for i in range(pairs_per_category)]
        non = [(meshes[2 * i], meshes[2 * (i + 1) + 1]) for i in range(1, pairs_per_category + 1)]
        for category, chosen in ((f"{kind}_isometric", iso), (f"{kind}_nonisometric", non)):
            for a, b in chosen:
                lines.append(f"{kind}/{a.name}.off {kind}/{b.name}.off - - {category}")
    path = root / "pairs.txt"
    with atomic_output(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path
