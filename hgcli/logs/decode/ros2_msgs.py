"""ROS 2 message definitions as ``ros2 bag record`` stores them in MCAP schemas.

rosbag2 stores the ``.msg`` text of the type followed by each dependency, every
one introduced by a line of 80 ``=`` and ``MSG: <package>/<Name>`` (the
``ros2msg`` schema encoding). Field names and types are those of ROS 2 Humble
and later; the comments are shortened.
"""

from __future__ import annotations

JOINT_STATE = "sensor_msgs/msg/JointState"

_SEPARATOR = "=" * 80

_JOINT_STATE_MSG = """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# All arrays in this message should have the same size, or be empty.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
"""

_HEADER_MSG = """\
# Standard metadata for higher-level stamped data types.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""

_TIME_MSG = """\
# This message communicates ROS Time.

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9).
uint32 nanosec
"""


def joint_state_schema() -> str:
    """The ``ros2msg`` schema text of sensor_msgs/msg/JointState with dependencies."""
    parts = [
        _JOINT_STATE_MSG,
        f"{_SEPARATOR}\nMSG: std_msgs/Header\n{_HEADER_MSG}",
        f"{_SEPARATOR}\nMSG: builtin_interfaces/Time\n{_TIME_MSG}",
    ]
    return "\n".join(parts)


# What rosbag2 (Humble+) writes as the channel's ``offered_qos_profiles`` for a
# default reliable, volatile publisher with depth 10.
DEFAULT_QOS_YAML = """\
- history: 3
  depth: 0
  reliability: 1
  durability: 2
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: 1
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""
