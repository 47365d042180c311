"""Load and save coloured meshes with vertex indices exactly as the file writes them.

OBJ is parsed here (positions, `v x y z r g b` colours, per-corner `vt` UVs, materials with
`map_Kd` textures), because trimesh re-orders or splits vertices at UV seams. Other formats
(PLY, OFF, STL, GLB/GLTF) go through trimesh with processing off, which keeps their order.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image

from demo2robot.errors import InputError
from demo2robot.io.atomic import atomic_output
from demo2robot.geometry.mesh import Mesh, Texture, remove_degenerate_faces

MESH_FORMATS = {".obj", ".ply", ".off", ".stl", ".glb", ".gltf"}


def load_mesh(path: str | Path) -> Mesh:
    """Load a triangle mesh; raise InputError naming the file and the problem."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file")
    if path.is_dir():
        raise InputError(path, "is a directory, not a mesh file")
    suffix = path.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise InputError(path, f"unknown mesh format '{suffix or '(none)'}' (expected one of {', '.join(sorted(MESH_FORMATS))})")
    if not os.access(path, os.R_OK):
        raise InputError(path, "file is not readable (permission denied)")
    if path.stat().st_size == 0:
        raise InputError(path, "file is empty")
    try:
        mesh = _load_obj(path) if suffix == ".obj" else _load_trimesh(path)
    except InputError:
        raise
    except Exception as exc:  # any parser failure is a bad file, not a crash
        raise InputError(path, f"cannot parse {suffix[1:].upper()} file ({type(exc).__name__}: {exc})") from None
    return validate_mesh(mesh, path)


def validate_mesh(mesh: Mesh, path: str | Path) -> Mesh:
    if mesh.n_vertices == 0:
        raise InputError(path, "mesh has no vertices")
    if mesh.n_faces == 0:
        raise InputError(path, "has no faces: a point cloud, but a triangle mesh is needed")
    if not np.isfinite(mesh.vertices).all():
        bad = int((~np.isfinite(mesh.vertices)).any(axis=1).sum())
        raise InputError(path, f"{bad} vertices have NaN or infinite coordinates")
    if mesh.faces.min() < 0 or mesh.faces.max() >= mesh.n_vertices:
        raise InputError(path, "a face refers to a vertex index that does not exist")
    if remove_degenerate_faces(mesh).n_faces == 0:
        raise InputError(path, f"all {mesh.n_faces} faces are degenerate (zero area)")
    return mesh


def _load_trimesh(path: Path) -> Mesh:
    import trimesh

    loaded = trimesh.load(str(path), process=False, maintain_order=True)
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        if not geoms:
            raise InputError(path, "has no faces: a point cloud, but a triangle mesh is needed")
        loaded = geoms[0] if len(geoms) == 1 else trimesh.util.concatenate(geoms)
    if isinstance(loaded, trimesh.PointCloud) or not hasattr(loaded, "faces"):
        raise InputError(path, "has no faces: a point cloud, but a triangle mesh is needed")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
    colors, texture = None, None
    visual = loaded.visual
    if visual is not None and visual.kind == "texture" and getattr(visual, "uv", None) is not None:
        image = getattr(visual.material, "image", None) or getattr(visual.material, "baseColorTexture", None)
        if image is not None and len(visual.uv) == len(vertices):
            texture = Texture(image=_image_array(image), corner_uv=np.asarray(visual.uv, float)[faces])
    if texture is None and visual is not None and visual.kind in ("vertex", "face", "texture"):
        rgba = np.asarray(visual.to_color().vertex_colors if visual.kind == "texture" else visual.vertex_colors)
        if rgba.shape[0] == len(vertices):
            colors = (rgba[:, :3] / 255.0).astype(np.float32)
    return Mesh(vertices=vertices, faces=faces, vertex_colors=colors, texture=texture, name=path.stem)


def _image_array(image) -> np.ndarray:
    return np.asarray(image.convert("RGB"), dtype=np.float32) / 255.0


def _obj_index(token: str, count: int) -> int:
    i = int(token)
    return i - 1 if i > 0 else count + i


def _load_obj(path: Path) -> Mesh:
    positions: list[list[float]] = []
    colors: list[list[float]] = []
    uvs: list[list[float]] = []
    faces: list[list[int]] = []
    corner_uv_idx: list[list[int]] = []
    face_material: list[str | None] = []
    material: str | None = None
    mtllibs: list[str] = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line_no, line in enumerate(fh, 1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            tag = parts[0]
            try:
                if tag == "v":
                    positions.append([float(x) for x in parts[1:4]])
                    if len(parts) >= 7:
                        colors.append([float(x) for x in parts[4:7]])
                elif tag == "vt":
                    uvs.append([float(x) for x in parts[1:3]])
                elif tag == "f":
                    corners = [c.split("/") for c in parts[1:]]
                    vi = [_obj_index(c[0], len(positions)) for c in corners]
                    ti = [_obj_index(c[1], len(uvs)) if len(c) > 1 and c[1] else -1 for c in corners]
                    for k in range(1, len(vi) - 1):  # fan triangulation of polygons
                        faces.append([vi[0], vi[k], vi[k + 1]])
                        corner_uv_idx.append([ti[0], ti[k], ti[k + 1]])
                        face_material.append(material)
                elif tag == "usemtl":
                    material = " ".join(parts[1:])
                elif tag == "mtllib":
                    mtllibs.append(" ".join(parts[1:]))
            except (ValueError, IndexError):
                raise InputError(path, f"line {line_no}: malformed '{tag}' record") from None
    if positions and any(len(p) != 3 for p in positions):
        raise InputError(path, "a vertex has fewer than 3 coordinates")
    vertices = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    face_arr = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    vertex_colors = None
    if colors and len(colors) == len(positions):
        c = np.asarray(colors, dtype=np.float32)
        vertex_colors = np.clip(c / 255.0 if c.max() > 1.0 else c, 0.0, 1.0)
    texture = None
    materials = _read_mtl(path, mtllibs)
    if face_arr.size and uvs and materials:
        texture, kd_colors = _texture_atlas(path, materials, face_material, np.asarray(uvs, float),
                                            np.asarray(corner_uv_idx, dtype=np.int64))
        if texture is None and kd_colors is not None and vertex_colors is None:
            vertex_colors = _face_to_vertex_colors(len(vertices), face_arr, kd_colors)
    elif face_arr.size and materials and vertex_colors is None:
        kd = np.array([materials.get(m, {}).get("Kd", (0.8, 0.8, 0.8)) for m in face_material], np.float32)
        if any("Kd" in v for v in materials.values()):
            vertex_colors = _face_to_vertex_colors(len(vertices), face_arr, kd)
    return Mesh(vertices=vertices, faces=face_arr, vertex_colors=vertex_colors, texture=texture, name=path.stem)


def _read_mtl(obj_path: Path, libs: list[str]) -> dict[str, dict]:
    materials: dict[str, dict] = {}
    for lib in libs:
        mtl = obj_path.parent / lib
        if not mtl.exists():
            continue
        current: dict | None = None
        for line in mtl.read_text(encoding="utf-8", errors="replace").splitlines():
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "newmtl":
                current = materials.setdefault(" ".join(parts[1:]), {})
            elif current is not None and parts[0] == "Kd" and len(parts) >= 4:
                current["Kd"] = tuple(float(x) for x in parts[1:4])
            elif current is not None and parts[0] == "map_Kd" and len(parts) >= 2:
                current["map_Kd"] = (mtl.parent / parts[-1]).resolve()  # options precede the file name
    return materials


def _texture_atlas(path, materials, face_material, uvs, corner_idx):
    """Stack the materials' textures into one image and re-address every corner's UV in it.

    Faces of untextured materials keep their Kd colour through a 1-pixel swatch in the atlas.
    Returns (Texture, None), or (None, per-face Kd colours) when no material has a texture.
    """
    names = sorted({m for m in face_material if m is not None} | ({None} if None in face_material else set()))
    images: dict[str | None, np.ndarray] = {}
    for name in names:
        props = materials.get(name, {}) if name is not None else {}
        tex = props.get("map_Kd")
        if tex is not None:
            if not Path(tex).exists():
                raise InputError(path, f"texture '{tex}' named in the material library does not exist")
            with Image.open(tex) as im:
                images[name] = _image_array(im)
    if not images:
        kd = np.array([materials.get(m, {}).get("Kd", (0.8, 0.8, 0.8)) for m in face_material], np.float32)
        return None, kd
    for name in names:
        if name not in images:
            kd = materials.get(name, {}).get("Kd", (0.8, 0.8, 0.8)) if name is not None else (0.8, 0.8, 0.8)
            images[name] = np.tile(np.asarray(kd, np.float32), (2, 2, 1))
    width = max(im.shape[1] for im in images.values())
    offsets, row = {}, 0
    for name in names:
        offsets[name] = row
        row += images[name].shape[0]
    atlas = np.zeros((row, width, 3), np.float32)
    for name in names:
        im = images[name]
        atlas[offsets[name]:offsets[name] + im.shape[0], : im.shape[1]] = im
    corner_uv = np.zeros(corner_idx.shape + (2,))
    has_uv = corner_idx >= 0
    corner_uv[has_uv] = uvs[corner_idx[has_uv]]
    mats = np.array([names.index(m) for m in face_material])
    for k, name in enumerate(names):
        sel = mats == k
        h, w = images[name].shape[:2]
        uv = np.mod(corner_uv[sel], 1.0)
        x = uv[..., 0] * (w - 1)
        y = (1.0 - uv[..., 1]) * (h - 1) + offsets[name]
        corner_uv[sel, :, 0] = x / max(width - 1, 1)
        corner_uv[sel, :, 1] = 1.0 - y / max(row - 1, 1)
    return Texture(image=atlas, corner_uv=corner_uv), None


def _face_to_vertex_colors(n_vertices: int, faces: np.ndarray, face_colors: np.ndarray) -> np.ndarray:
    acc = np.zeros((n_vertices, 3))
    cnt = np.zeros(n_vertices)
    for c in range(3):
        np.add.at(acc, faces[:, c], face_colors)
        np.add.at(cnt, faces[:, c], 1.0)
    return (acc / np.maximum(cnt, 1.0)[:, None]).astype(np.float32)


FRAME_COMMENT = b"comment demo2robot frame "


def save_mesh(mesh: Mesh, path: str | Path, frame: str | None = None) -> Path:
    """Write PLY/OBJ/OFF with vertex colours (when present), vertex order unchanged. `frame`: the
    coordinate frame the vertices are in (`camera_0`, `world`, ...), kept in a PLY header comment so
    that a mesh read back later says where it is."""
    import trimesh

    path = Path(path)
    colors = None
    if mesh.vertex_colors is not None:
        colors = np.concatenate([np.clip(mesh.vertex_colors, 0, 1) * 255, np.full((mesh.n_vertices, 1), 255)], 1)
        colors = colors.astype(np.uint8)
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, vertex_colors=colors, process=False)
    with atomic_output(path) as tmp:
        tm.export(str(tmp), file_type=path.suffix.lower().lstrip("."))
        if frame is not None and path.suffix.lower() == ".ply":
            data = tmp.read_bytes()
            head = data.index(b"\n", data.index(b"format")) + 1  # after the format line, as PLY wants
            tmp.write_bytes(data[:head] + FRAME_COMMENT + frame.encode() + b"\n" + data[head:])
    return path


def mesh_frame(path: str | Path) -> str | None:
    """The frame a PLY written by save_mesh names, or None."""
    with open(path, "rb") as f:
        header = f.read(4096)
    end = header.find(b"end_header")
    for line in header[: end if end >= 0 else len(header)].splitlines():
        if line.startswith(FRAME_COMMENT):
            return line[len(FRAME_COMMENT):].decode().strip()
    return None
