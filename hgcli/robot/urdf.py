"""A URDF as hgobs reads it: bounded before any parser sees it, then parsed once.

Every reader of a user's URDF goes through here: the robot file's check, the draft of
``hgobs robot init --urdf`` (its movable joints), the review's mesh vetting (its tree);
pinocchio (:mod:`hgcli.model.dynamics`) parses it for the dynamics after :func:`check`.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from hgcli.errors import RobotFileError, UsageError
from hgcli.util.files import regular_file

MAX_URDF_BYTES = 16 * 2**20  # a robot's URDF is kilobytes; meshes live in other files
MAX_URDF_JOINTS = 512  # robots have tens; pinocchio's parser recurses once per link
MOVABLE = ("revolute", "continuous", "prismatic")  # joint types that move


def check(urdf: Path) -> None:
    """Bound what the URDF parsers are given: its size, its joints, no DTD (an entity
    expansion would multiply it in memory); one line each."""
    regular_file(urdf, RobotFileError, "a URDF", MAX_URDF_BYTES)
    text = urdf.read_bytes()
    if b"<!DOCTYPE" in text.upper() or b"<!ENTITY" in text.upper():
        raise RobotFileError(urdf, "has a DTD (<!DOCTYPE/<!ENTITY>); a URDF needs none")
    joints = text.count(b"<joint ") + text.count(b"<joint\n") + text.count(b"<joint\t")
    if joints > MAX_URDF_JOINTS:
        raise RobotFileError(
            urdf, f"has {joints} joints; more than {MAX_URDF_JOINTS} are refused (a robot has tens)"
        )


def parse(urdf: Path) -> ElementTree.Element:
    """The URDF's XML tree (a file :func:`check` passed); RobotFileError if not XML."""
    try:
        return ElementTree.fromstring(urdf.read_bytes())
    except ElementTree.ParseError as err:
        raise RobotFileError(urdf, f"is not XML: {err}") from err


def movable_joints(urdf: Path) -> tuple[str, tuple[str, ...]]:
    """(robot name, movable joints in file order) of a URDF, checked as the robot file's."""
    if not os.path.lexists(urdf):
        raise UsageError(urdf, "no such URDF")
    check(urdf)  # a regular file within the bounds, else one line
    root = parse(urdf)
    joints = tuple(j.get("name", "") for j in root.iter("joint") if j.get("type") in MOVABLE)
    return root.get("name", urdf.stem), joints
