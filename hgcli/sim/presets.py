"""Default arms and the parsing of ``hgobs simulate`` options into a SimConfig."""

from __future__ import annotations

from dataclasses import dataclass, replace

from hgcli.errors import UsageError
from hgcli.sim.elastic import ElasticArm
from hgcli.sim.excitation import MultiSine
from hgcli.sim.planar import PlanarArm
from hgcli.sim.simulate import Sensors, SimConfig
from hgcli.sim.spring import DEFAULT_HYSTERESIS_VELOCITY, CatalogSpring

# Per joint, proximal first: a 7-link arm's worth of plausible values.
DEFAULT_LINK_MASS_KG = (3.0, 2.0, 1.5, 1.0, 0.8, 0.5, 0.3)
DEFAULT_LINK_LENGTH_M = (0.5, 0.4, 0.3, 0.25, 0.2, 0.15, 0.1)
DEFAULT_ROTOR_INERTIA = (0.8, 0.3, 0.1, 0.05, 0.03, 0.02, 0.01)  # kg·m², link side
DEFAULT_STIFFNESS = (900.0, 500.0, 300.0, 200.0, 120.0, 80.0, 50.0)  # N·m/rad
# A catalog spring's lower segments as fractions of K3, near a datasheet's (a size-32
# strain-wave gear's K1, K2 = 6.7e4, 1.1e5 for K3 = 1.2e5 N·m/rad: 0.56, 0.92).
DEFAULT_CATALOG_FRACTIONS = (0.55, 0.85)


@dataclass(frozen=True)
class CatalogOptions:
    """``hgobs simulate``'s catalog-spring options as given (comma-separated text)."""

    t1_nm: str | None = None  # required: the corners depend on the torques the arm sees
    t2_nm: str | None = None
    k1: str | None = None  # default DEFAULT_CATALOG_FRACTIONS[0] × stiffness
    k2: str | None = None
    hysteresis_nm: str | None = None  # default 0
    hysteresis_velocity: float = DEFAULT_HYSTERESIS_VELOCITY  # v_h [rad/s], every joint


def catalog_spring(options: CatalogOptions, stiffness: tuple[float, ...]) -> CatalogSpring:
    """The catalog spring the options describe, K3 = ``stiffness`` [N·m/rad]."""
    n = len(stiffness)
    if options.t1_nm is None or options.t2_nm is None:
        raise UsageError(None, "--spring catalog needs --catalog-t1 and --catalog-t2 [N·m]")
    low, middle = (tuple(f * k for k in stiffness) for f in DEFAULT_CATALOG_FRACTIONS)
    return CatalogSpring(  # checked by the ElasticArm it goes into (build_config)
        k1=parse_values(options.k1, n, low, "catalog-k1"),
        k2=parse_values(options.k2, n, middle, "catalog-k2"),
        t1_nm=parse_values(options.t1_nm, n, (), "catalog-t1"),
        t2_nm=parse_values(options.t2_nm, n, (), "catalog-t2"),
        hysteresis_nm=parse_values(options.hysteresis_nm, n, (0.0,) * n, "hysteresis"),
        hysteresis_velocity=options.hysteresis_velocity,
    )


def parse_values(
    text: str | None, n: int, default: tuple[float, ...], option: str
) -> tuple[float, ...]:
    """``"1,2,3"`` → (1.0, 2.0, 3.0); one value is repeated for every joint."""
    if text is None:
        return default[:n]
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(None, f"--{option} takes comma-separated numbers, not {text!r}") from None
    if len(values) == 1:
        values = values * n
    if len(values) != n:
        raise UsageError(None, f"--{option} has {len(values)} values for {n} joints")
    return values


def build_config(
    links: int,
    duration_s: float,
    rate_hz: float,
    stiffness: str | None = None,
    rotor_inertia: str | None = None,
    link_mass: str | None = None,
    link_length: str | None = None,
    viscous: str | None = None,
    coulomb: str | None = None,
    link_cpr: int = 0,
    motor_cpr: int = 0,
    torque_noise: float = 0.0,
    amplitude: float = 0.5,
    cubic_stiffness: str | None = None,
    catalog: CatalogOptions | None = None,
) -> SimConfig:
    """A SimConfig from command-line values (lists as comma-separated text)."""
    if not 1 <= links <= 7:
        raise UsageError(None, f"--links must be 1 to 7, not {links}")
    if not duration_s > 1.0:
        raise UsageError(None, f"--duration must be more than 1 s, not {duration_s}")
    if not 50.0 <= rate_hz <= 20000.0:
        raise UsageError(None, f"--rate must be 50 to 20000 Hz, not {rate_hz}")
    if torque_noise < 0 or link_cpr < 0 or motor_cpr < 0:
        raise UsageError(None, "noise levels and encoder counts must not be negative")
    zeros = (0.0,) * links
    try:
        model = ElasticArm(
            arm=PlanarArm(
                parse_values(link_mass, links, DEFAULT_LINK_MASS_KG, "link-mass"),
                parse_values(link_length, links, DEFAULT_LINK_LENGTH_M, "link-length"),
            ),
            rotor_inertia=parse_values(
                rotor_inertia, links, DEFAULT_ROTOR_INERTIA, "rotor-inertia"
            ),
            stiffness=parse_values(stiffness, links, DEFAULT_STIFFNESS, "stiffness"),
            viscous_friction=parse_values(viscous, links, zeros, "viscous"),
            coulomb_friction=parse_values(coulomb, links, zeros, "coulomb"),
            cubic_stiffness=parse_values(cubic_stiffness, links, zeros, "cubic-stiffness"),
        )
        if catalog is not None:
            model = replace(model, catalog=catalog_spring(catalog, model.stiffness))
    except ValueError as err:
        raise UsageError(None, str(err)) from None
    return SimConfig(
        model=model,
        sample_rate_hz=rate_hz,
        duration_s=duration_s,
        excitation=replace(MultiSine(), amplitude_rad=amplitude),
        sensors=Sensors(link_cpr or None, motor_cpr or None, torque_noise),
    )
