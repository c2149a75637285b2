"""The one registry of what identification estimates per joint, with units.

Every output (JSON, CSV, the table, the fleet table, the recording's summary)
iterates :data:`UNKNOWNS`; an estimate carries a :class:`Quantity` per unknown it
has a number for. Adding an unknown means adding its regressor and an entry here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType


class Unknown(Enum):
    """A per-joint quantity; the value is the JSON key stem."""

    STIFFNESS = "stiffness"
    CUBIC_STIFFNESS = "cubic_stiffness"
    CATALOG_K1 = "catalog_k1"
    CATALOG_K2 = "catalog_k2"
    CATALOG_K3 = "catalog_k3"
    CATALOG_T1 = "catalog_t1"
    CATALOG_T2 = "catalog_t2"
    HYSTERESIS_TORQUE = "hysteresis_torque"
    HYSTERESIS_LOSS = "hysteresis_loss"
    HYSTERESIS_VELOCITY = "hysteresis_velocity"
    VISCOUS_FRICTION = "viscous_friction"
    COULOMB_FRICTION = "coulomb_friction"
    COULOMB_VELOCITY = "coulomb_velocity"
    ROTOR_INERTIA = "rotor_inertia"
    SPRING_DAMPING = "spring_damping"
    DEFLECTION_OFFSET = "deflection_offset"
    TORQUE_DELAY = "torque_delay"
    LINK_CLOCK_OFFSET = "link_clock_offset"
    TORQUE_SCALE = "torque_scale"
    TORQUE_OFFSET = "torque_offset"


@dataclass(frozen=True)
class Quantity:
    """An estimate and its 1σ; ``std`` is None for a value given, not estimated."""

    value: float
    std: float | None = None


class Group(Enum):
    """Which table of ``hgobs identify`` shows an unknown."""

    STIFFNESS = "stiffness"
    NUISANCE = "nuisance"


@dataclass(frozen=True)
class UnknownInfo:
    """How one unknown is named, unitized and shown."""

    label: str  # short symbol for the table header
    unit: str  # display unit of the table (after ``display_scale``)
    unit_ascii: str  # SI unit of the stored value, ASCII, for JSON/CSV documentation
    suffix: str  # JSON key suffix after the stem ("_s", "_nm", "_rad", or "")
    csv_unit: str  # CSV column suffix: ``<stem>_<unit>`` and ``<stem>_std_<unit>``
    meaning: str
    group: Group = Group.NUISANCE
    display_scale: float = 1.0  # table value = stored value × this
    fmt: str = ".4g"
    table_std: bool = True  # the table shows ± σ

    def key(self, unknown: Unknown) -> str:
        """JSON key of the value, e.g. ``torque_delay_s``."""
        return unknown.value + self.suffix

    def std_key(self, unknown: Unknown) -> str:
        """JSON key of the 1σ, e.g. ``torque_delay_std_s``."""
        return f"{unknown.value}_std{self.suffix}"

    def csv_columns(self, unknown: Unknown) -> tuple[str, str]:
        """CSV columns of the value and its 1σ, e.g. ``stiffness_nm_per_rad``."""
        unit = f"_{self.csv_unit}" if self.csv_unit else ""
        return f"{unknown.value}{unit}", f"{unknown.value}_std{unit}"


UNKNOWNS: MappingProxyType[Unknown, UnknownInfo] = MappingProxyType(
    {
        Unknown.STIFFNESS: UnknownInfo(
            "E", "N·m/rad", "N*m/rad", "", "nm_per_rad",
            "spring constant of the joint", Group.STIFFNESS, fmt=".7g", table_std=False,
        ),
        Unknown.CUBIC_STIFFNESS: UnknownInfo(
            "k3", "N·m/rad³", "N*m/rad^3", "", "nm_per_rad3",
            "k3 of the spring torque E q_e + k3 q_e^3 (--spring cubic)", Group.STIFFNESS,
        ),
        Unknown.CATALOG_K1: UnknownInfo(
            "K1", "N·m/rad", "N*m/rad", "", "nm_per_rad",
            "catalog spring's stiffness below T1 (--spring catalog)", Group.STIFFNESS, fmt=".6g",
        ),
        Unknown.CATALOG_K2: UnknownInfo(
            "K2", "N·m/rad", "N*m/rad", "", "nm_per_rad",
            "catalog spring's stiffness between T1 and T2 (--spring catalog)", Group.STIFFNESS,
            fmt=".6g",
        ),
        Unknown.CATALOG_K3: UnknownInfo(
            "K3", "N·m/rad", "N*m/rad", "", "nm_per_rad",
            "catalog spring's stiffness above T2, the joint's stiffness (--spring catalog)",
            Group.STIFFNESS, fmt=".6g",
        ),
        Unknown.CATALOG_T1: UnknownInfo(
            "T1", "N·m", "N*m", "_nm", "nm",
            "spring torque at which K1 gives way to K2 (--spring catalog)", fmt=".4g",
        ),
        Unknown.CATALOG_T2: UnknownInfo(
            "T2", "N·m", "N*m", "_nm", "nm",
            "spring torque at which K2 gives way to K3 (--spring catalog)", fmt=".4g",
        ),
        Unknown.HYSTERESIS_TORQUE: UnknownInfo(
            "Fh", "N·m", "N*m", "_nm", "nm",
            "internal friction of the spring, Fh tanh(deflection rate / v_h) (--spring catalog)",
            fmt=".3g",
        ),
        Unknown.HYSTERESIS_LOSS: UnknownInfo(
            "loss", "arcmin", "arcmin", "_arcmin", "arcmin",
            "hysteresis loss, the loop's width at zero torque 2 Fh / K1 (--spring catalog)",
            fmt=".3g",
        ),
        Unknown.HYSTERESIS_VELOCITY: UnknownInfo(
            "v_h", "rad/s", "rad/s", "_rad_per_s", "rad_per_s",
            "deflection rate scale v_h of the internal friction (sigma null: chosen by the"
            " fit's residual)", fmt=".3g", table_std=False,
        ),
        Unknown.VISCOUS_FRICTION: UnknownInfo(
            "b", "N·m·s/rad", "N*m*s/rad", "", "nms_per_rad",
            "viscous friction of the motor", fmt=".3g", table_std=False,
        ),
        Unknown.COULOMB_FRICTION: UnknownInfo(
            "f", "N·m", "N*m", "", "nm",
            "Coulomb friction of the motor", fmt=".3g", table_std=False,
        ),
        Unknown.COULOMB_VELOCITY: UnknownInfo(
            "v_f", "rad/s", "rad/s", "_rad_per_s", "rad_per_s",
            "transition velocity of the Coulomb friction f tanh(velocity / v_f), 0: f sign"
            "(velocity) (sigma null: chosen by the fit's residual)", fmt=".3g", table_std=False,
        ),
        Unknown.ROTOR_INERTIA: UnknownInfo(
            "J", "kg·m²", "kg*m^2", "", "kgm2",
            "rotor inertia reflected to the link side (sigma null: from the robot file)",
        ),
        Unknown.SPRING_DAMPING: UnknownInfo(
            "d", "N·m·s/rad", "N*m*s/rad", "", "nms_per_rad",
            "damping of the joint in the joint torque sensor's reading", fmt=".3g",
        ),
        Unknown.DEFLECTION_OFFSET: UnknownInfo(
            "q_e offset", "mrad", "rad", "_rad", "rad",
            "measured deflection (link minus motor angle) minus the true one: the encoders'"
            " zero offset; motor side alone: includes any torque offset / E",
            display_scale=1e3, fmt=".4f",
        ),
        Unknown.TORQUE_DELAY: UnknownInfo(
            "delay", "ms", "s", "_s", "s",
            "the logged torque acts this much later", display_scale=1e3, fmt=".2f",
        ),
        Unknown.LINK_CLOCK_OFFSET: UnknownInfo(
            "link clock", "ms", "s", "_s", "s",
            "link stamps minus motor stamps of one instant", display_scale=1e3, fmt=".2f",
        ),
        Unknown.TORQUE_SCALE: UnknownInfo(
            "torque scale", "1", "1", "", "",
            "logged torque / acting torque (a torque-constant error)", fmt=".4f",
        ),
        Unknown.TORQUE_OFFSET: UnknownInfo(
            "torque offset", "N·m", "N*m", "_nm", "nm",
            "logged torque minus scale x acting torque", fmt=".3f",
        ),
    }
)  # fmt: skip


def header(unknown: Unknown) -> str:
    """Table header: label and display unit."""
    info = UNKNOWNS[unknown]
    return info.label if info.unit == "1" else f"{info.label} {info.unit}"


def cell(quantity: Quantity | None, unknown: Unknown) -> str:
    """Table cell: the value (× display scale) and its σ, or a dash."""
    if quantity is None:
        return "—"
    info = UNKNOWNS[unknown]
    value = quantity.value * info.display_scale
    std = None if quantity.std is None else quantity.std * info.display_scale
    fmt = info.fmt
    if fmt.endswith("f"):
        decimals = int(fmt[1:-1])
        if std is not None and std > 0:  # σ below the column's resolution: two digits of σ
            decimals = max(decimals, min(9, 1 - math.floor(math.log10(std))))
        fmt = f".{decimals}f"
        value = round(value, decimals) + 0.0  # no "-0.00"
    text = format(value, fmt)
    if info.table_std and std is not None:
        text += f" ± {std:{fmt}}" if info.display_scale != 1.0 else f" ± {std:.2g}"
    return text
