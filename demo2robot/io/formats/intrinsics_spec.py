"""Camera intrinsics given by the user: `fx,fy,cx,cy`, or a JSON / YAML file in a few common shapes.

Files: {"fx", "fy", "cx", "cy"} (or pyrealsense2's "ppx", "ppy"; optional "width", "height",
"D"/"coeffs", "distortion_model"/"model"), {"K": 3x3 or 9 row-major}, Open3D's PinholeCameraIntrinsic
JSON ({"width", "height", "intrinsic_matrix": 9 column-major}) and ROS camera_calibration YAML
(image_width, image_height, camera_matrix.data, distortion_model, distortion_coefficients.data).
"""

from __future__ import annotations

import json
from pathlib import Path

from demo2robot.errors import InputError
from demo2robot.io.formats.options import PinholeSpec

FOLDER_FILES = ("intrinsics.json", "camera.json", "intrinsics.yaml", "camera.yaml", "camera_info.yaml")


def parse_intrinsics(value: str | Path) -> PinholeSpec:
    """`fx,fy,cx,cy` or the path of an intrinsics file."""
    text = str(value).strip()
    parts = text.split(",")
    if len(parts) == 4:
        try:
            fx, fy, cx, cy = (float(p) for p in parts)
        except ValueError:
            raise InputError(None, f"--intrinsics must be fx,fy,cx,cy (numbers) or a file (got {text!r})") from None
        return _checked(PinholeSpec(fx, fy, cx, cy), None)
    path = Path(text)
    if not path.is_file():
        raise InputError(None, f"--intrinsics must be fx,fy,cx,cy or an intrinsics .json/.yaml file (got {text!r})")
    return read_intrinsics_file(path)


def find_intrinsics_file(folder: Path) -> Path | None:
    return next((folder / name for name in FOLDER_FILES if (folder / name).is_file()), None)


def read_intrinsics_file(path: Path) -> PinholeSpec:
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(path.read_text())
        else:
            import yaml
            data = yaml.safe_load(path.read_text())
    except Exception as exc:  # any parse error is the file's fault: one line naming it
        raise InputError(path, f"intrinsics file does not parse ({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise InputError(path, "intrinsics file must hold a mapping (fx, fy, cx, cy or K)")
    try:
        return _checked(_from_mapping(data, str(path)), path)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(path, f"no usable intrinsics: {exc} (expected fx, fy, cx, cy, a 3x3 K, "
                               "Open3D's intrinsic_matrix or ROS camera_matrix)") from None


def _from_mapping(data: dict, source: str) -> PinholeSpec:
    width = data.get("width", data.get("image_width"))
    height = data.get("height", data.get("image_height"))
    D = data.get("D", data.get("d", data.get("coeffs", data.get("distortion"))))
    if isinstance(data.get("distortion_coefficients"), dict):
        D = data["distortion_coefficients"].get("data")
    model = data.get("distortion_model", data.get("model", "plumb_bob"))
    if "fx" in data:
        fx, fy = float(data["fx"]), float(data.get("fy", data["fx"]))
        cx, cy = float(data.get("cx", data.get("ppx"))), float(data.get("cy", data.get("ppy")))
    elif "intrinsic_matrix" in data:  # Open3D: column-major
        m = [float(x) for x in data["intrinsic_matrix"]]
        fx, fy, cx, cy = m[0], m[4], m[6], m[7]
    else:
        K = data.get("K", data.get("k"))
        if isinstance(data.get("camera_matrix"), dict):
            K = data["camera_matrix"]["data"]
        if K is None:
            raise KeyError("no fx/fy/cx/cy, K, intrinsic_matrix or camera_matrix")
        flat = [float(x) for row in K for x in (row if isinstance(row, (list, tuple)) else [row])]
        if len(flat) != 9:
            raise ValueError(f"K has {len(flat)} values, not 9")
        fx, fy, cx, cy = flat[0], flat[4], flat[2], flat[5]
    D = tuple(float(x) for x in D) if D else (0.0, 0.0, 0.0, 0.0, 0.0)
    model = "plumb_bob" if str(model).lower() in ("", "none", "brown_conrady", "distortion.brown_conrady") else str(model)
    return PinholeSpec(fx, fy, cx, cy, D, model, None if width is None else int(width),
                       None if height is None else int(height), source)


def _checked(spec: PinholeSpec, path: Path | None) -> PinholeSpec:
    if not (spec.fx > 0 and spec.fy > 0):
        raise InputError(path, f"focal lengths must be positive (fx={spec.fx}, fy={spec.fy})")
    return spec
