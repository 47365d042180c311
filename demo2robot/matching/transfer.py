"""Moving things across a correspondence: contact keypoints (section 6.2) and colours (section 6.3)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from scipy.spatial import cKDTree

from demo2robot.errors import InputError
from demo2robot.geometry.mesh import Mesh


class Keypoint(BaseModel):
    """A point on the source: a 3D position (input units) or a vertex id of the source file."""

    model_config = ConfigDict(extra="forbid")

    name: str = ""
    point: list[float] | None = Field(None, min_length=3, max_length=3)
    vertex: int | None = Field(None, ge=0)

    @model_validator(mode="after")
    def _one_of(self):
        if (self.point is None) == (self.vertex is None):
            raise ValueError("give exactly one of 'point' or 'vertex'")
        return self


class TransferredKeypoint(BaseModel):
    name: str
    source_vertex: int
    source_point: list[float]
    target_vertex: int
    target_point: list[float]
    snap_distance: float  # from the given source point to the source vertex it was snapped to (input units)


def load_keypoints(path: Path, source: Mesh) -> list[Keypoint]:
    """`[{"name": ..., "point": [x, y, z]} | {"name": ..., "vertex": i}, ...]`, or that list under "keypoints"."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not a JSON file ({exc.__class__.__name__})") from None
    if isinstance(data, dict):
        data = data.get("keypoints")
    if not isinstance(data, list) or not data:
        raise InputError(path, "expected a non-empty list of keypoints (or {\"keypoints\": [...]})")
    kps = []
    for i, item in enumerate(data):
        try:
            kps.append(Keypoint(**item) if isinstance(item, dict) else Keypoint(vertex=item))
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(map(str, first["loc"]))
            raise InputError(path, f"bad keypoint {i}: {where + ': ' if where else ''}{first['msg']}") from None
    for i, kp in enumerate(kps):
        if kp.vertex is not None and kp.vertex >= source.n_vertices:
            raise InputError(path, f"keypoint {i}: vertex {kp.vertex} outside 0..{source.n_vertices - 1}")
        if kp.point is not None and not np.all(np.isfinite(kp.point)):
            raise InputError(path, f"keypoint {i}: point is not finite")
        if not kp.name:
            kps[i] = kp.model_copy(update={"name": str(i)})
    return kps


def transfer_keypoints(keypoints: list[Keypoint], source_to_target: np.ndarray, source: Mesh, target: Mesh) -> list[TransferredKeypoint]:
    """Each keypoint snapped to its nearest source vertex, then carried to the target by the map."""
    tree = cKDTree(source.vertices)
    out = []
    for kp in keypoints:
        if kp.vertex is not None:
            sv, snap = kp.vertex, 0.0
        else:
            snap, sv = tree.query(np.asarray(kp.point))
        tv = int(source_to_target[sv])
        out.append(TransferredKeypoint(name=kp.name, source_vertex=int(sv), source_point=source.vertices[sv].tolist(),
                                       target_vertex=tv, target_point=target.vertices[tv].tolist(), snap_distance=float(snap)))
    return out


def transfer_colors(source_colors: np.ndarray, target: Mesh, target_to_source: np.ndarray) -> Mesh:
    """The target coloured vertex by vertex from its matched source vertex."""
    return replace(target, vertex_colors=np.asarray(source_colors, np.float32)[target_to_source], texture=None)
