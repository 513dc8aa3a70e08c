"""Write ``gripper3.urdf``: a three-finger gripper of this example's own design.

Three two-link fingers stand on a round palm at 120° spacing; each finger has a spread-free
base flexion joint and a distal joint that mimics it (ratio 0.8), so the gripper has three
actuated joints. Run ``python -m cmt_gripper3.build_urdf`` to regenerate the file.
"""

from __future__ import annotations

import math
from pathlib import Path

PALM_RADIUS = 0.035  # m
PALM_THICKNESS = 0.02  # m
PROXIMAL = (0.009, 0.045)  # cylinder radius, length (m)
DISTAL = (0.008, 0.035)
FINGER_ANGLES = {"f0": 0.0, "f1": 120.0, "f2": 240.0}  # degrees around the palm axis


def _cyl(r, length, z):
    return (
        f'<collision><origin xyz="0 0 {z:.4f}"/><geometry><cylinder radius="{r}" length="{length}"/></geometry></collision>'
        f'<visual><origin xyz="0 0 {z:.4f}"/><geometry><cylinder radius="{r}" length="{length}"/></geometry></visual>'
    )


def build() -> str:
    out = ['<?xml version="1.0"?>', '<robot name="gripper3">']
    out.append(
        '<link name="palm">'
        f'<inertial><mass value="0.3"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>'
        + _cyl(PALM_RADIUS, PALM_THICKNESS, PALM_THICKNESS / 2) + "</link>"
    )
    inertial = '<inertial><mass value="0.03"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>'
    for name, deg in FINGER_ANGLES.items():
        a = math.radians(deg)
        x, y = 0.8 * PALM_RADIUS * math.cos(a), 0.8 * PALM_RADIUS * math.sin(a)
        # flexion axis tangent to the palm circle, so positive angles close towards the centre
        yaw = a + math.pi / 2
        out.append(f'<link name="{name}_proximal">{inertial}{_cyl(*PROXIMAL, PROXIMAL[1] / 2)}</link>')
        out.append(f'<link name="{name}_distal">{inertial}{_cyl(*DISTAL, DISTAL[1] / 2)}</link>')
        out.append(f'<link name="{name}_tip"/>')
        out.append(
            f'<joint name="{name}_base" type="revolute"><parent link="palm"/><child link="{name}_proximal"/>'
            f'<origin xyz="{x:.5f} {y:.5f} {PALM_THICKNESS}" rpy="0 0 {yaw:.6f}"/><axis xyz="-1 0 0"/>'
            '<limit lower="-0.3" upper="1.4" effort="5" velocity="2"/></joint>'
        )
        out.append(
            f'<joint name="{name}_distal" type="revolute"><parent link="{name}_proximal"/><child link="{name}_distal"/>'
            f'<origin xyz="0 0 {PROXIMAL[1]}"/><axis xyz="-1 0 0"/>'
            '<limit lower="-0.24" upper="1.12" effort="5" velocity="2"/>'
            f'<mimic joint="{name}_base" multiplier="0.8" offset="0"/></joint>'
        )
        out.append(
            f'<joint name="{name}_tip_joint" type="fixed"><parent link="{name}_distal"/><child link="{name}_tip"/>'
            f'<origin xyz="0 0 {DISTAL[1]}"/></joint>'
        )
    out.append("</robot>")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    path = Path(__file__).with_name("gripper3.urdf")
    path.write_text(build())
    print(f"wrote {path}")
