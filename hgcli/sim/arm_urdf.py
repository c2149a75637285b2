"""URDF of the simulated planar arm (link side; springs and rotors are not in URDF).

Links are uniform rods along their local +x axis; joints rotate about -y, so with
gravity along -z a positive angle raises the arm (the convention of
:mod:`hgcli.sim.planar`), and the zero pose is the arm stretched horizontally.
"""

from __future__ import annotations

from collections.abc import Sequence

from hgcli.sim.planar import PlanarArm

ROD_RADIUS_M = 0.03


def _link(name: str, mass: float, length: float) -> str:
    r = ROD_RADIUS_M
    axial = 0.5 * mass * r * r  # about the rod's own axis (x)
    transverse = mass * length * length / 12.0  # about y and z through the centre
    return f"""  <link name="{name}">
    <inertial>
      <origin xyz="{length / 2:.9g} 0 0" rpy="0 0 0"/>
      <mass value="{mass:.9g}"/>
      <inertia ixx="{axial:.9g}" ixy="0" ixz="0"
               iyy="{transverse:.9g}" iyz="0" izz="{transverse:.9g}"/>
    </inertial>
    <visual>
      <origin xyz="{length / 2:.9g} 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="{r}" length="{length:.9g}"/></geometry>
    </visual>
  </link>
"""


def planar_urdf(name: str, arm: PlanarArm, joint_names: Sequence[str]) -> str:
    """The URDF text of ``arm``, joints named ``joint_names``."""
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">\n', '  <link name="base_link"/>\n']
    parent, offset = "base_link", 0.0
    for i, (joint, mass, length) in enumerate(
        zip(joint_names, arm.link_mass_kg, arm.link_length_m, strict=True)
    ):
        child = f"link{i + 1}"
        parts.append(_link(child, mass, length))
        parts.append(
            f"""  <joint name="{joint}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{offset:.9g} 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="50"/>
  </joint>
"""
        )
        parent, offset = child, length
    parts.append("</robot>\n")
    return "".join(parts)
