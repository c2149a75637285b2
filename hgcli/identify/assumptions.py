"""What a number rests on that nothing in the log or robot file could check.

Each relation that identifies E takes something as given: the motor side the logged
torque's scale (a torque constant, a current in the wrong unit), the link side the
URDF's masses and inertias, the joint torque sensors their calibration. A second
relation tests the first: where the motor and link sides agree, neither the torque's
scale nor the URDF can be wrong by more than their σ without the other showing it
(docs/nuisances.md, the joint solution). A number from one relation alone rests on its
assumption unchecked, and says so (JSON ``unchecked``, the table, the CSV).
"""

from __future__ import annotations

from hgcli.identify.result import Assumption, JointEstimate, Relation
from hgcli.identify.settings import Method

RESTS_ON = {  # each relation's own assumption
    Relation.MOTOR: Assumption.TORQUE_SCALE,
    Relation.LINK: Assumption.URDF,
    Relation.SPRING: Assumption.SENSOR_SCALE,
}
ALONE = {  # the relations a method's number comes from, where it is not the joint solution
    Method.REGRESSION: frozenset({Relation.MOTOR}),
    Method.PAPER: frozenset({Relation.MOTOR}),
    Method.LINK: frozenset({Relation.LINK}),
    Method.SPRING: frozenset({Relation.SPRING}),
}


def unchecked(estimate: JointEstimate) -> tuple[Assumption, ...]:
    """The assumptions ``estimate``'s E rests on unchecked (none where not identified)."""
    if not estimate.identified:
        return ()
    if estimate.method is Method.PAPER_FULL:  # one relation, both sides' assumptions
        return (Assumption.TORQUE_SCALE, Assumption.URDF)
    if estimate.method is Method.JOINT:
        relations = estimate.trusted_side or frozenset()
    else:
        relations = ALONE[estimate.method]
    if len(relations) != 1:
        return ()  # two relations that agree check each other
    return (RESTS_ON[next(iter(relations))],)
