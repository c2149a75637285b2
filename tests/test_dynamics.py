"""Link-side dynamics from the URDF (pinocchio) against the simulator's own formulas."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hgcli.errors import RobotFileError
from hgcli.model.dynamics import load_link_dynamics
from hgcli.sim.arm_urdf import planar_urdf
from hgcli.sim.planar import PlanarDynamics
from hgcli.sim.presets import build_config


@pytest.mark.parametrize("links", [1, 2, 3, 7])
def test_urdf_dynamics_equal_the_simulators(tmp_path: Path, links: int) -> None:
    arm = build_config(links, 2.0, 1000.0).model.arm
    names = tuple(f"joint{i + 1}" for i in range(links))
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(planar_urdf("arm", arm, names))
    model = load_link_dynamics(urdf, names[::-1])  # any joint order: columns follow it
    sim = PlanarDynamics.of(arm)
    rng = np.random.default_rng(links)
    q, dq, tau = (rng.normal(size=(20, links)) for _ in range(3))
    ddq = sim.link_acceleration(q, dq, tau)
    flip = slice(None, None, -1)
    # The URDF text carries 9 significant digits of each mass and length: 1e-7 relative.
    assert np.allclose(model.inverse_dynamics(q[:, flip], dq[:, flip], ddq[:, flip]),
                       tau[:, flip], rtol=1e-7, atol=1e-7)  # fmt: skip
    assert np.allclose(model.mass_matrix(q[:, flip]), sim.mass_matrix(q)[:, flip][:, :, flip],
                       rtol=1e-7, atol=1e-10)  # fmt: skip
    assert np.allclose(model.gravity_torque(q[:, flip]), sim.gravity_torque(q)[:, flip],
                       rtol=1e-7, atol=1e-7)  # fmt: skip


def test_gravity_direction_comes_from_the_robot_file(planar2_files) -> None:  # type: ignore[no-untyped-def]
    urdf = planar2_files.urdf
    down = load_link_dynamics(urdf, ("joint1", "joint2"))
    none = load_link_dynamics(urdf, ("joint1", "joint2"), (0.0, 0.0, 0.0))
    sideways = load_link_dynamics(urdf, ("joint1", "joint2"), (0.0, -9.81, 0.0))
    q = np.array([[0.3, -0.2]])
    assert np.all(np.abs(down.gravity_torque(q)) > 1.0)
    assert np.allclose(none.gravity_torque(q), 0.0)
    assert np.allclose(sideways.gravity_torque(q), 0.0)  # along the joint axes: no torque


@pytest.mark.parametrize(
    ("joints", "message"),
    [
        (("joint1", "elbow"), "joints elbow of the robot file are not in the URDF"),
        (("joint1",), "URDF joints joint2 move but are not in the robot file"),
    ],
)
def test_urdf_that_does_not_match_the_robot_file(planar2_files, joints, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(RobotFileError, match=message):
        load_link_dynamics(planar2_files.urdf, joints)


def test_prismatic_joint_is_refused(tmp_path: Path) -> None:
    urdf = tmp_path / "slide.urdf"
    urdf.write_text(
        '<robot name="s"><link name="a"/><link name="b"><inertial><mass value="1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
        '<joint name="j" type="prismatic"><parent link="a"/><child link="b"/>'
        '<axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(RobotFileError, match=r"joint j is .*not a revolute joint"):
        load_link_dynamics(urdf, ("j",))
