"""A URDF's meshes vetted before the recording embeds them.

Rerun's URDF support reads every mesh a URDF names and stores its bytes in the
recording. A URDF is the user's or a vendor's file, not ours: a mesh
``file:///etc/shadow`` (or ``../../etc/shadow``, or a ``.stl`` symlink to it) would
copy that file into a recording that is then shared; a FIFO would hang the write; a
3 GB file would overflow the recording. So a mesh is kept only when it

* resolves (symbolic links followed) inside the URDF's own folder or a declared package
  root (``ROS_PACKAGE_PATH`` entries, ``AMENT_PREFIX_PATH`` entries' ``share``),
* is a regular file of at most ``MAX_MESH_BYTES``, the kept ones ``MAX_TOTAL_BYTES`` in all,

and every other one is left out of the recording (its ``<visual>`` or ``<collision>``
removed) with one line naming the link, the mesh and why. Rerun then reads a copy of
the URDF whose kept meshes name their checked absolute paths.
"""

from __future__ import annotations

import os
import stat
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from hgcli.robot.urdf import parse

MAX_MESH_BYTES = 64 << 20  # a detailed robot link's mesh: a few MB
MAX_TOTAL_BYTES = 256 << 20


@dataclass(frozen=True)
class VettedUrdf:
    """The URDF text rerun may read (kept meshes by absolute path) and what was left out."""

    text: str
    warnings: tuple[str, ...]


def package_roots() -> tuple[Path, ...]:
    """Folders holding ROS packages, as the environment declares them."""
    roots = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    roots += [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
              if p]  # fmt: skip
    return tuple(roots)


def vet(urdf: Path, roots: Sequence[Path] | None = None) -> VettedUrdf:
    """Check every mesh of ``urdf`` (read and bounded already by the robot file's
    checks); ``roots``: package folders (default :func:`package_roots`)."""
    roots = package_roots() if roots is None else tuple(roots)
    tree = parse(urdf)
    allowed = [Path(os.path.realpath(urdf.parent)), *(Path(os.path.realpath(r)) for r in roots)]
    warnings: list[str] = []
    total = 0
    for link in tree.iter("link"):
        for kind in ("visual", "collision"):
            for element in list(link.findall(kind)):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                name = mesh.get("filename", "")
                found, why = _resolve(name, urdf.parent, roots, allowed)
                if found is not None:
                    size = found.stat().st_size
                    if total + size > MAX_TOTAL_BYTES:
                        found, why = None, f"the meshes kept reach {MAX_TOTAL_BYTES >> 20} MiB"
                    else:
                        total += size
                if found is None:
                    link.remove(element)
                    if kind == "visual":  # a collision shape is not drawn: no need to say
                        warnings.append(f"{urdf}: the recording shows link {link.get('name')}"
                                        f" without its mesh {name} ({why})")  # fmt: skip
                else:
                    mesh.set("filename", str(found))
    return VettedUrdf(ElementTree.tostring(tree, encoding="unicode"), tuple(warnings))


def _resolve(
    name: str, folder: Path, roots: Sequence[Path], allowed: Sequence[Path]
) -> tuple[Path | None, str]:
    """(the mesh's checked real path, "") or (None, why it is left out)."""
    if name.startswith("package://"):
        package, _, rest = name[len("package://") :].partition("/")
        candidates = [r / package / rest for r in roots]
        present = [c for c in candidates if os.path.lexists(c)]
        if not present:
            return None, "no ROS_PACKAGE_PATH or AMENT_PREFIX_PATH entry holds that package"
        path = present[0]
    elif "://" in name and not name.startswith("file://"):
        return None, "hgobs reads meshes from files, not from other URIs"
    else:
        path = Path(name.removeprefix("file://"))
        path = path if path.is_absolute() else folder / path
    real = Path(os.path.realpath(path))
    if not any(real.is_relative_to(a) for a in allowed):
        return None, "outside the URDF's folder and the package paths"
    try:
        info = os.stat(real)
    except OSError:
        return None, "no such file"
    if not stat.S_ISREG(info.st_mode):
        return None, "not a regular file"
    if info.st_size > MAX_MESH_BYTES:
        return None, f"{info.st_size >> 20} MiB, over the limit of {MAX_MESH_BYTES >> 20} MiB"
    return real, ""
