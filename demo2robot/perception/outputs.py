"""Files a demo or a scan leaves behind: coloured meshes (PLY), contacts.json and contacts.png.
Every file is written under a temporary name and renamed when complete."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from demo2robot.geometry.rigid import inverse, transform
from demo2robot.io.atomic import atomic_output
from demo2robot.io.meshes import save_mesh
from demo2robot.io.recording import Intrinsics
from demo2robot.perception.demo import Demo
from demo2robot.perception.pointcloud import project
from demo2robot.perception.scan import Scan


def template_name(k: int) -> str:
    return "template.ply" if k == 0 else f"template_{k}.ply"


def write_demo(demo: Demo, out: Path, intr: Intrinsics) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    for k, mesh in enumerate(demo.templates):
        save_mesh(mesh, out / template_name(k), demo.frame)  # atomic itself
    summary = {
        "recording": demo.recording, "frame": demo.frame, "hands": demo.hands_backend,
        "fused_frames": demo.fused_frames, "frames_with_hand": demo.hand_frames,
        "templates": [{"index": k, "mesh": template_name(k), "vertices": m.n_vertices} for k, m in enumerate(demo.templates)],
        "contacts": [{"id": c.index, "template": c.object, "mesh": template_name(c.object),
                      "position": [round(float(x), 6) for x in c.position], "vertex": c.vertex,
                      "frame_index": c.frame, "frames": list(c.frames), "confidence": c.confidence,
                      "estimate": "fingertip" if c.from_fingertip else "touched pixels"}
                     for c in demo.contacts],
    }
    if demo.report is not None:
        summary["perception"] = demo.report.to_json()
        summary["warnings"] = list(demo.report.warnings)
    with atomic_output(out / "contacts.png") as tmp:
        _draw_contacts(demo, intr, tmp)
    with atomic_output(out / "contacts.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2))
    return summary


def _draw_contacts(demo: Demo, intr: Intrinsics, path: Path) -> None:
    import cv2
    img = np.ascontiguousarray(demo.first_color[..., ::-1])
    scale = max(1, int(round(640 / img.shape[1])))
    img = cv2.resize(img, (img.shape[1] * scale, img.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
    if demo.contacts:
        cam = transform(inverse(demo.camera_poses[0]), np.array([c.position for c in demo.contacts]))
        uv, z = project(cam, intr)
        palette = [(0, 0, 255), (255, 0, 0), (0, 200, 0), (0, 200, 255), (255, 0, 255)]
        for c, (u, v), zz in zip(demo.contacts, uv * scale, z):
            if zz <= 0 or not np.isfinite(u):
                continue
            col = palette[c.index % len(palette)]
            cv2.circle(img, (int(u), int(v)), 7, col, 2, cv2.LINE_AA)
            cv2.putText(img, f"contact {c.index}, confidence {c.confidence:.2f}", (int(u) + 9, int(v) - 9), cv2.FONT_HERSHEY_SIMPLEX,
                        0.5, col, 1, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    path.write_bytes(buf.tobytes())


def read_demo(folder: Path) -> Demo:
    """A folder `demo` wrote (contacts.json and its templates), as the Demo the executor plans from:
    a recipe's `demo:` may name it instead of a recording, so that perception is not run again."""
    from demo2robot.errors import InputError
    from demo2robot.io.meshes import load_mesh
    from demo2robot.perception.demo import Contact
    from demo2robot.perception.report import PerceptionReport
    folder = Path(folder)
    try:
        summary = json.loads((folder / "contacts.json").read_text())
        templates = [load_mesh(folder / t["mesh"]) for t in summary["templates"]]
        contacts = [Contact(c["id"], c["template"], np.array(c["position"], float), c["vertex"], c["frame_index"],
                            tuple(c["frames"]), c["confidence"], c.get("estimate", "fingertip") == "fingertip")
                    for c in summary["contacts"]]
        report = PerceptionReport.from_json(summary["perception"]) if "perception" in summary else None
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise InputError(folder, f"is not a processed demo folder (contacts.json and its templates): {exc}") from None
    return Demo(summary.get("recording", str(folder)), summary["frame"], templates, contacts, [np.eye(4)],
                np.zeros((1, 1, 3), np.uint8), summary.get("frames_with_hand", 0), summary.get("fused_frames", 0),
                summary.get("hands", ""), report)


def read_scanned_mesh(path: Path) -> Scan:
    """A target mesh (a `scan` output, or any mesh) as a one-object Scan. Its frame comes from the PLY
    header `scan` writes; a mesh without one is refused, since the arms would not know where it is."""
    from demo2robot.errors import InputError
    from demo2robot.io.meshes import load_mesh, mesh_frame
    frame = mesh_frame(path) if Path(path).suffix.lower() == ".ply" else None
    if frame is None:
        raise InputError(path, "names no coordinate frame (write it with `demo2robot scan`, whose PLY header "
                               "says 'comment demo2robot frame NAME'), so the arms would not know where it is")
    mesh = load_mesh(path)
    return Scan(str(path), frame, [mesh], [np.eye(4)], mesh.vertices.mean(axis=0))


MESH_SUFFIXES = {".ply", ".obj", ".off", ".stl", ".glb", ".gltf"}


def write_scan(scan: Scan, out: Path, all_objects: bool) -> list[Path]:
    paths = [save_mesh(scan.target, out, scan.frame)]
    if all_objects:
        for k, mesh in enumerate(scan.objects[1:], start=1):
            paths.append(save_mesh(mesh, out.with_name(f"{out.stem}_{k}{out.suffix}"), scan.frame))
    return paths
