"""Writes the Galaxea A1 URDF from the manufacturer's published joint table (../shared/robots/
galaxea_a1_kinematics.md: model A1_URDF_0607_0028). No meshes are available, so every link gets a
cylinder along the offset to the next joint, sized from that offset; the gripper is a box.

Run `python -m demo2robot.robot.models.a1_urdf` to regenerate demo2robot/robot/models/a1.urdf.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# name, parent, child, xyz, rpy, lower, upper, velocity (rad/s), effort (Nm)
JOINTS = [
    ("arm_joint1", "base_link", "arm_seg1", (-0.0011147, 0, 0.0892), (0, 0, 3.1416), -2.8798, 2.8798, 20.944, 40),
    ("arm_joint2", "arm_seg1", "arm_seg2", (0, -4e-05, 0.0615), (1.5708, 0, 0), 0.0, 3.1415, 20.944, 40),
    ("arm_joint3", "arm_seg2", "arm_seg3", (0.34928, 0.02, 0), (0, 0, 1.5708), -3.3161, 0.0, 7.5398, 27),
    ("arm_joint4", "arm_seg3", "arm_seg4", (0.07, -0.00395, -4e-05), (-1.5708, 1.5708, 0), -2.8798, 2.8798, 25.133, 7),
    ("arm_joint5", "arm_seg4", "arm_seg5", (0, 0, 0.2776), (-1.5708, 0, 3.1416), -1.6581, 1.6581, 25.133, 7),
    ("arm_joint6", "arm_seg5", "arm_seg6", (0, -0.1575, -0.00023266), (1.5708, 0, 0), -2.8798, 2.8798, 25.133, 7),
]
MASSES = {"base_link": 1.0, "arm_seg1": 1.391, "arm_seg2": 1.3, "arm_seg3": 0.818, "arm_seg4": 0.816,
          "arm_seg5": 0.801, "arm_seg6": 0.465}
RADII = {"base_link": 0.06, "arm_seg1": 0.05, "arm_seg2": 0.045, "arm_seg3": 0.04, "arm_seg4": 0.035,
         "arm_seg5": 0.03, "arm_seg6": 0.03}


def _rpy_z_to(v: np.ndarray) -> tuple[float, float, float]:
    """Roll-pitch-yaw (URDF convention) of a rotation taking +z onto v."""
    v = v / np.linalg.norm(v)
    pitch = np.arctan2(np.hypot(v[0], v[1]), v[2])
    yaw = np.arctan2(v[1], v[0])
    return 0.0, float(pitch), float(yaw)


def _f(values) -> str:
    return " ".join(f"{x:.6g}" for x in values)


def urdf() -> str:
    offsets = {parent: np.array(xyz, float) for _, parent, _, xyz, *_ in JOINTS}
    offsets["arm_seg6"] = np.array([0.0, 0.0, 0.09])  # the gripper body beyond the flange
    out = ['<?xml version="1.0"?>', '<robot name="galaxea_a1">']
    for link, mass in MASSES.items():
        v = offsets[link]
        length = float(np.linalg.norm(v))
        inertia = 0.1 * mass * max(length, 0.05) ** 2
        out.append(f'  <link name="{link}">')
        out.append(f'    <inertial><origin xyz="{_f(v / 2)}"/><mass value="{mass}"/>'
                   f'<inertia ixx="{inertia:.3g}" iyy="{inertia:.3g}" izz="{inertia:.3g}" ixy="0" ixz="0" iyz="0"/></inertial>')
        if link == "arm_seg6":  # parallel gripper: palm box and the finger volume
            out.append('    <collision><origin xyz="0 0 0.045"/><geometry><box size="0.08 0.05 0.09"/></geometry></collision>')
        elif length > 0.02:
            out.append(f'    <collision><origin xyz="{_f(v / 2)}" rpy="{_f(_rpy_z_to(v))}"/>'
                       f'<geometry><cylinder radius="{RADII[link]}" length="{length:.4f}"/></geometry></collision>')
        out.append('  </link>')
    for name, parent, child, xyz, rpy, lo, hi, vel, eff in JOINTS:
        out.append(f'  <joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                   f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/><axis xyz="0 0 1"/>'
                   f'<limit lower="{lo}" upper="{hi}" velocity="{vel}" effort="{eff}"/></joint>')
    out.append('  <link name="tool0"/>')
    out.append('  <joint name="arm_seg6-tool0" type="fixed"><parent link="arm_seg6"/><child link="tool0"/>'
               '<origin xyz="0 0 0"/></joint>')
    out.append('</robot>')
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    path = Path(__file__).with_name("a1.urdf")
    path.write_text(urdf())
    print(f"wrote {path}")
