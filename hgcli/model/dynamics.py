"""Link-side rigid-body dynamics from a URDF, with pinocchio (PyPI ``pin``).

The link side of the reduced elastic-joint model (paper eq. (2b); docs/math.md §1):

    M(q) q̈ + c(q, q̇) + g(q) = −D(q_e) E,

with M the joint-space inertia matrix (pinocchio's CRBA), c the Coriolis and
centrifugal torques and g the gravity torques (pinocchio's RNEA). The URDF holds
the links only; springs and rotors are the robot file's. Gravity points along the
robot file's ``gravity`` vector [m/s²] (default (0, 0, −9.81): −z).

Validated at load: every robot-file joint must be a revolute joint of the URDF,
and every movable URDF joint must be a robot-file joint (an unlisted one would be
held at zero and silently bias the model).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hgcli.errors import RobotFileError
from hgcli.signals import FloatArray, IntArray
from hgcli.util.threads import worker_threads

DEFAULT_GRAVITY_MPS2 = (0.0, 0.0, -9.81)
_REVOLUTE = ("JointModelR", "JointModelRevoluteUnaligned", "JointModelRUB")


@dataclass(frozen=True)
class LinkDynamics:
    """A pinocchio model of the links, columns in robot-file joint order."""

    urdf: Path
    joints: tuple[str, ...]
    model: Any  # pinocchio.Model
    order: IntArray  # configuration index of each robot-file joint
    weightless: Any  # the same model without gravity: RNEA gives M q̈ + c
    notes: tuple[str, ...] = ()  # what the URDF parser remarked while reading it

    @property
    def dof(self) -> int:
        return len(self.joints)

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """τ = M(q) q̈ + c(q, q̇) + g(q) [N·m] for every row of (T, N) arrays."""
        return self._rnea(self.model, q, dq, ddq)

    def inertial_torque(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """M(q) q̈ + c(q, q̇) [N·m] (no gravity), (T, N)."""
        return self._rnea(self.weightless, q, dq, ddq)

    def _configurations(self, values: FloatArray) -> FloatArray:
        """(T, N) robot-file-ordered values as the model's configuration vectors, (T, nq)."""
        full = np.zeros((len(values), self.model.nq))
        full[:, self.order] = values
        return full

    def _rnea(self, model: Any, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """pinocchio's batched RNEA over the rows (``rneaInParallel``: the loop in C++ on
        :func:`~hgcli.util.threads.worker_threads` threads; 600 000 rows of 7 joints 0.86 s
        on one, 0.46 s on two, a Python loop over ``rnea`` twice one thread's time). The
        rows are independent, so the torques do not depend on the threads.

        A model of one joint goes through ``rnea`` row by row: pinocchio 3's batched call
        takes its 1 × T arrays for vectors (tested: wrong torques past the first row, and
        a corrupted heap)."""
        import pinocchio as pin

        rows = [np.asfortranarray(self._configurations(x).T) for x in (q, dq, ddq)]
        if model.nv < 2:
            data = model.createData()
            columns = zip(*(r.T for r in rows), strict=True)
            out = np.array([pin.rnea(model, data, *row) for row in columns]).reshape(len(q), -1)
            return np.asarray(out[:, self.order])
        batch = np.asfortranarray(np.zeros((model.nv, len(q))))
        threads = worker_threads()
        pin.rneaInParallel(threads, pin.ModelPool(model, threads), *rows, batch)
        return np.asarray(batch.T[:, self.order])

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q) [kg·m²], (T, N, N): column j is the weightless RNEA at rest with q̈ = e_j
        (batched as ``_rnea``; measured on 60 000 rows of 2 joints 0.09 s, a Python loop
        over pinocchio's CRBA 0.29 s)."""
        zero = np.zeros((len(q), self.dof))
        columns = []
        for j in range(self.dof):
            unit = zero.copy()
            unit[:, j] = 1.0
            columns.append(self._rnea(self.weightless, q, zero, unit))
        return np.stack(columns, axis=2)

    def gravity_torque(self, q: FloatArray) -> FloatArray:
        """g(q) [N·m], (T, N): the RNEA at rest."""
        zero = np.zeros((len(q), self.dof))
        return self.inverse_dynamics(q, zero, zero)


def load_link_dynamics(
    urdf: Path, joints: Sequence[str], gravity_mps2: Sequence[float] = DEFAULT_GRAVITY_MPS2
) -> LinkDynamics:
    """The link dynamics of ``urdf`` for the robot file's ``joints`` (raises RobotFileError)."""
    import pinocchio as pin

    from hgcli.util.native import captured_stderr

    with captured_stderr() as said:  # urdfdom prints its reasons past Python
        try:
            model = pin.buildModelFromUrdf(str(urdf))
            error = None
        except (RuntimeError, ValueError) as err:
            error = err
    if error is not None:
        why = "; ".join(said.lines()) or str(error)
        raise RobotFileError(urdf, f"pinocchio cannot read the URDF: {why}") from error
    remarks = tuple(f"{urdf}: urdf parser: {line}" for line in said.lines())
    names = [model.names[i] for i in range(1, model.njoints)]
    missing = [j for j in joints if j not in names]
    if missing:
        raise RobotFileError(
            urdf, f"joints {', '.join(missing)} of the robot file are not in the URDF"
            f" (its movable joints: {', '.join(names) or 'none'})",
        )  # fmt: skip
    unlisted = [n for n in names if n not in joints]
    if unlisted:
        raise RobotFileError(
            urdf, f"URDF joints {', '.join(unlisted)} move but are not in the robot file;"
            " hgobs would hold them at zero and bias the model",
        )  # fmt: skip
    order = []
    for joint in joints:
        index = model.getJointId(joint)
        kind = model.joints[index].shortname()
        if not kind.startswith(_REVOLUTE) or model.joints[index].nq != 1:
            raise RobotFileError(urdf, f"joint {joint} is {kind}, not a revolute joint")
        order.append(model.joints[index].idx_q)
    if len(gravity_mps2) != 3:
        raise RobotFileError(urdf, f"gravity must have 3 components, not {len(gravity_mps2)}")
    model.gravity.linear = np.asarray(gravity_mps2, dtype=float)
    weightless = pin.Model(model)
    weightless.gravity.linear = np.zeros(3)
    order_array = np.asarray(order, dtype=np.int64)
    return LinkDynamics(Path(urdf), tuple(joints), model, order_array, weightless, remarks)
