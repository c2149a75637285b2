"""The simulated robot's signals as real stacks log them: a vendor's state message, and
ros2_control's DynamicJointState (``hgobs simulate --layout``).

* ``hgobs_sim_msgs/msg/ArmState``: one message per sample with fixed-size arrays, as
  Franka's robot state has (``q`` link angles, ``theta`` motor angles on the link side,
  ``tau_j`` joint torque sensors, plus fields hgobs does not use: desired values,
  Cartesian data, a mode, an error flag message); unlike Franka's it also carries the
  motor torque (``tau_m``, link side). Entries are unnamed: in the robot file's order.
* ``control_msgs/msg/DynamicJointState`` (the definition of ros-controls/control_msgs):
  ``joint_names`` and per joint an ``InterfaceValue`` with interfaces ``position``,
  ``velocity``, ``effort`` (the motor torque), ``motor_position`` and, with joint torque
  sensors, ``joint_torque``; joints listed in reverse with a gripper that has only
  ``position`` and ``effort``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hgcli.logs.contract import Signal, Source
from hgcli.signals import FloatArray, TopicSamples
from hgcli.sim.message_topics import MessageTopic

VENDOR_TOPIC = "/robot_state"
DYNAMIC_TOPIC = "/dynamic_joint_states"
ARM_STATE = "hgobs_sim_msgs/msg/ArmState"
DYNAMIC_JOINT_STATE = "control_msgs/msg/DynamicJointState"
_SEPARATOR = "=" * 80

_HEADER = f"""{_SEPARATOR}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEPARATOR}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def _arm_state_msg(n: int) -> str:
    return f"""std_msgs/Header header
float64[6] cartesian_collision
float64[{n}] q          # link angles [rad]
float64[{n}] q_d
float64[{n}] dq
float64[{n}] theta      # motor angles, link side [rad]
float64[{n}] dtheta
float64[{n}] tau_j      # joint torque sensors [N*m]
float64[{n}] tau_m      # motor torques, link side [N*m]
float64[16] o_t_ee
float64 m_total
uint8 robot_mode
hgobs_sim_msgs/ArmErrors errors
{_SEPARATOR}
MSG: hgobs_sim_msgs/ArmErrors
bool joint_position_limits_violation
bool communication_constraints_violation
{_HEADER}"""


_DYNAMIC_MSG = f"""std_msgs/Header header

# List of resource names, e.g. ["arm_joint_1", "arm_joint_2", "gripper_joint"]
string[] joint_names
# Key-value pairs representing interfaces and their corresponding values for each joint
InterfaceValue[] interface_values
{_SEPARATOR}
MSG: control_msgs/InterfaceValue
# List of resource interface names
string[] interface_names
# Values corresponding to the list of interfaces in `interface_names`
float64[] values
{_HEADER}"""


def _columns(topic: TopicSamples, names: tuple[str, ...], effort: bool = False) -> FloatArray:
    values = topic.effort if effort else topic.position
    return np.asarray(values[:, [topic.names.index(n) for n in names]], dtype=np.float64)


def _header(types: Any, ros1: bool) -> Any:
    time = types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    extra = {"seq": 0} if ros1 else {}
    return types["std_msgs/msg/Header"](**extra, stamp=time, frame_id="base")


def vendor_state(
    topics: list[TopicSamples], names: tuple[str, ...]
) -> tuple[list[MessageTopic], tuple[tuple[Signal, Source], ...]]:
    """The link, motor (and sensor) topics as one ArmState topic, and its [signals]."""
    link, motor, *rest = topics
    n = len(names)
    zeros = np.zeros((link.count, n))
    values = {
        "q": _columns(link, names),
        "theta": _columns(motor, names),
        "tau_m": _columns(motor, names, effort=True),
        "dq": np.gradient(_columns(link, names), link.stamps_ns * 1e-9, axis=0),
        "tau_j": _columns(rest[0], names, effort=True) if rest else zeros,
    }

    def build(types: Any, ros1: bool) -> Any:
        zero = np.zeros(n)
        return types[ARM_STATE](
            header=_header(types, ros1), cartesian_collision=np.zeros(6), q=zero, q_d=zero,
            dq=zero, theta=zero, dtheta=zero, tau_j=zero, tau_m=zero, o_t_ee=np.eye(4).ravel(),
            m_total=1.5, robot_mode=2,
            errors=types["hgobs_sim_msgs/msg/ArmErrors"](
                joint_position_limits_violation=False, communication_constraints_violation=False
            ),
        )  # fmt: skip

    topic = MessageTopic(VENDOR_TOPIC, ARM_STATE, _arm_state_msg(n), link.stamps_ns, build, values)
    signals = [
        (Signal.LINK_ANGLE, Source(VENDOR_TOPIC, "q")),
        (Signal.MOTOR_ANGLE, Source(VENDOR_TOPIC, "theta")),
        (Signal.MOTOR_TORQUE, Source(VENDOR_TOPIC, "tau_m")),
    ]
    if rest:
        signals.append((Signal.SPRING_TORQUE, Source(VENDOR_TOPIC, "tau_j")))
    return [topic], tuple(signals)


def dynamic_joint_states(
    topics: list[TopicSamples], names: tuple[str, ...]
) -> tuple[list[MessageTopic], tuple[tuple[Signal, Source], ...]]:
    """The link, motor (and sensor) topics as one DynamicJointState topic, and its
    [signals]."""
    link, motor, *rest = topics
    listed = (*reversed(names), "gripper")
    interfaces = ["position", "velocity", "effort", "motor_position"]
    interfaces += ["joint_torque"] if rest else []
    values: dict[str, FloatArray] = {}
    for j, joint in enumerate(listed):
        if joint == "gripper":
            held = _columns(link, (joint,))[:, 0] if joint in link.names else np.zeros(link.count)
            values[f"interface_values.{j}.values"] = np.column_stack([held, np.zeros(link.count)])
            continue
        q = _columns(link, (joint,))[:, 0]
        velocity = np.gradient(q, link.stamps_ns * 1e-9)
        torque = _columns(motor, (joint,), effort=True)[:, 0]
        columns = [q, velocity, torque, _columns(motor, (joint,))[:, 0]]
        if rest:
            columns.append(_columns(rest[0], (joint,), effort=True)[:, 0])
        values[f"interface_values.{j}.values"] = np.column_stack(columns)

    def build(types: Any, ros1: bool) -> Any:
        entry = types["control_msgs/msg/InterfaceValue"]
        return types[DYNAMIC_JOINT_STATE](
            header=_header(types, ros1),
            joint_names=list(listed),
            interface_values=[
                entry(interface_names=["position", "effort"], values=np.zeros(2))
                if joint == "gripper"
                else entry(interface_names=interfaces, values=np.zeros(len(interfaces)))
                for joint in listed
            ],
        )

    topic = MessageTopic(DYNAMIC_TOPIC, DYNAMIC_JOINT_STATE, _DYNAMIC_MSG, link.stamps_ns, build,
                         values)  # fmt: skip
    signals = [
        (Signal.LINK_ANGLE, Source(DYNAMIC_TOPIC, "position")),
        (Signal.MOTOR_ANGLE, Source(DYNAMIC_TOPIC, "motor_position")),
        (Signal.MOTOR_TORQUE, Source(DYNAMIC_TOPIC, "effort")),
    ]
    if rest:
        signals.append((Signal.SPRING_TORQUE, Source(DYNAMIC_TOPIC, "joint_torque")))
    return [topic], tuple(signals)
