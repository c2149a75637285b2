"""``--spring catalog`` on simulated harmonic drives: K1/K2/K3, T1/T2 and the internal
friction against the simulator's truth; what the default (linear) run says of them."""

from __future__ import annotations

import json
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.cli.app import app
from hgcli.identify.pipeline import identify
from hgcli.identify.regression import NONLINEAR_SPRING
from hgcli.identify.result import JointEstimate
from hgcli.identify.settings import IdentifySettings, Method, Spring
from hgcli.identify.unknowns import Unknown
from hgcli.sim.presets import CatalogOptions, build_config
from hgcli.sim.simulate import SimConfig, SimRun, simulate

from .conftest import (
    COULOMB,
    NOISY_SENSORS,
    VISCOUS,
    arm_config,
    measured,
    planar_dynamics,
    simulated,
)

runner = CliRunner()
CATALOG = IdentifySettings(spring=Spring.CATALOG)
# T1 and T2 at the 20 % and 60 % quantiles of an 8-s log's spring torque, Fh 1.5 % of its
# peak (seed 0 of the linear arm): every segment is reached, in both directions.
DRIVES = {
    1: CatalogOptions("2.139", "4.029", hysteresis_nm="0.109"),
    2: CatalogOptions("4.361,0.9006", "16.05,4.08", hysteresis_nm="0.6087,0.1551"),
}
# The 2-link arm's internal friction passes zero over 10 mrad/s, not 1: the simulator's
# steps shrink with Fh / v_h on the light distal link (21 s a log at 1 mrad/s).
FAST_HYSTERESIS = 1e-2


def drive_config(links: int, seconds: float = 8.0) -> SimConfig:
    config = build_config(links, seconds, 1000.0, catalog=DRIVES[links])
    model = replace(config.model, viscous_friction=VISCOUS[:links],
                    coulomb_friction=COULOMB[:links])  # fmt: skip
    if links > 1:
        assert model.catalog is not None
        model = replace(model, catalog=replace(model.catalog, hysteresis_velocity=FAST_HYSTERESIS))
    return replace(config, model=model, sensors=NOISY_SENSORS)


@cache
def drive_run(links: int, seeds: tuple[int, ...], offsets: tuple[float, ...] = (),
              delay_s: float = 0.0) -> tuple[SimConfig, SimRun]:  # fmt: skip
    config = drive_config(links)
    config = replace(config, torque_delay_s=delay_s,
                     sensors=replace(config.sensors, motor_offset_rad=offsets))  # fmt: skip
    return config, simulate(config, list(seeds))


def truths(config: SimConfig, i: int) -> dict[Unknown, float]:
    model = config.model
    drive = model.catalog
    assert drive is not None
    offsets = config.sensors.motor_offset_rad
    return {
        Unknown.CATALOG_K1: drive.k1[i], Unknown.CATALOG_K2: drive.k2[i],
        Unknown.CATALOG_K3: model.stiffness[i], Unknown.STIFFNESS: model.stiffness[i],
        Unknown.CATALOG_T1: drive.t1_nm[i], Unknown.CATALOG_T2: drive.t2_nm[i],
        Unknown.HYSTERESIS_TORQUE: drive.hysteresis_nm[i],
        Unknown.TORQUE_DELAY: config.torque_delay_s,
        Unknown.DEFLECTION_OFFSET: -offsets[i] if offsets else 0.0,
        Unknown.VISCOUS_FRICTION: model.viscous_friction[i],
        Unknown.COULOMB_FRICTION: model.coulomb_friction[i],
    }  # fmt: skip


STIFFNESSES = (Unknown.CATALOG_K1, Unknown.CATALOG_K2, Unknown.CATALOG_K3)
NUISANCES = (Unknown.TORQUE_DELAY, Unknown.DEFLECTION_OFFSET, Unknown.VISCOUS_FRICTION,
             Unknown.COULOMB_FRICTION)  # fmt: skip


def z(estimate: JointEstimate, unknown: Unknown, truth: float) -> float:
    found = estimate.get(unknown)
    assert found is not None, (estimate.name, unknown)
    assert found.std, (estimate.name, unknown)
    return (found.value - truth) / found.std


def check_accuracy(estimate: JointEstimate, truth: dict[Unknown, float]) -> None:
    """K1..K3 within 2 %, T1/T2 within 10 %, Fh within 20 %, and E is K3."""
    assert estimate.identified, estimate.warnings
    shares = {Unknown.CATALOG_K1: 0.02, Unknown.CATALOG_K2: 0.02, Unknown.CATALOG_K3: 0.02,
              Unknown.CATALOG_T1: 0.10, Unknown.CATALOG_T2: 0.10,
              Unknown.HYSTERESIS_TORQUE: 0.20}  # fmt: skip
    for unknown, share in shares.items():
        value = estimate.value(unknown)
        assert value is not None, (estimate.name, unknown)
        assert abs(value - truth[unknown]) < share * truth[unknown], (estimate.name, unknown)
    assert estimate.stiffness == estimate.value(Unknown.CATALOG_K3)


def check_drive(
    estimate: JointEstimate, truth: dict[Unknown, float], nuisances: tuple[Unknown, ...] = NUISANCES
) -> list[float]:
    """The acceptance on one joint (K1..K3 and ``nuisances`` each within 3σ besides
    :func:`check_accuracy`); returns the z of K1..K3."""
    check_accuracy(estimate, truth)
    for unknown in STIFFNESSES:
        assert abs(z(estimate, unknown, truth[unknown])) < 3.0, (estimate.name, unknown)
    for unknown in nuisances:
        assert abs(z(estimate, unknown, truth[unknown])) < 3.0, (estimate.name, unknown)
    return [z(estimate, u, truth[u]) for u in STIFFNESSES]


def test_a_one_link_drive_is_identified_and_its_sigma_calibrated(tmp_path: Path) -> None:
    """Eight noisy 8-s logs with the URDF: every catalog number within the acceptance on
    the motor side and on the link side, and the z of K1..K3 together with RMS 0.75-1.3
    on each. Not the motor side's deflection zero: its σ is too small there (RMS z 1.66
    over these logs; open, docs/harmonic-drives.md); the link side's is the joint's."""
    seeds = tuple(range(100, 108))
    config, run = drive_run(1, seeds)
    dynamics = planar_dynamics(tmp_path, 1)
    zs: dict[Method, list[float]] = {Method.REGRESSION: [], Method.LINK: []}
    others = tuple(u for u in NUISANCES if u is not Unknown.DEFLECTION_OFFSET)
    for b in range(len(seeds)):
        result = identify([measured(run, b)], config.model.rotor_inertia, CATALOG,
                          dynamics=dynamics)  # fmt: skip
        truth = truths(config, 0)
        zs[Method.REGRESSION] += check_drive(result.estimates[Method.REGRESSION][0], truth, others)
        zs[Method.LINK] += check_drive(result.estimates[Method.LINK][0], truth,
                                       (Unknown.DEFLECTION_OFFSET,))  # fmt: skip
    for method, found in zs.items():
        rms = float(np.sqrt(np.mean(np.square(found))))
        assert 0.75 <= rms <= 1.3, (method, found)


def test_two_links_with_encoder_offsets_and_a_delay() -> None:
    """Encoders not zeroed together (−2 and +1 mrad) and a 2 ms torque delay beside the
    drive's shape: the zero is the spring's own, and neither passes for the other."""
    config, run = drive_run(2, (7,), offsets=(0.002, -0.001), delay_s=0.002)
    result = identify([measured(run)], config.model.rotor_inertia, CATALOG)
    assert result.method is Method.REGRESSION
    for i, estimate in enumerate(result.estimates[Method.REGRESSION]):
        check_drive(estimate, truths(config, i))


def test_joint_torque_sensors_give_the_catalog_with_and_without_motor_torque() -> None:
    """The sensors' relation searches its own shape: beside the motor side's (the joint
    solution reports the motor side's, the sensors' its check), and alone (no motor
    torque: the sensors' numbers are the headline)."""
    config, run = drive_run(1, (104,))
    signals = replace(measured(run), spring_nm=run.measured_spring_torque_nm[0])
    truth = truths(config, 0)
    for torque in (True, False):
        logged = signals if torque else replace(signals, torque_nm=None)
        result = identify([logged], config.model.rotor_inertia, CATALOG)
        assert result.method is Method.JOINT
        sensors = result.estimates[Method.SPRING][0]
        check_drive(sensors, truth, (Unknown.DEFLECTION_OFFSET,))
        headline = result.joints[0]
        assert headline.trusted == ("motor+spring" if torque else "spring")
        reported = result.estimates[Method.REGRESSION][0] if torque else sensors
        for unknown in (*STIFFNESSES, Unknown.CATALOG_T1, Unknown.CATALOG_T2):
            assert headline.get(unknown) == reported.get(unknown), unknown
    scale = headline.get(Unknown.TORQUE_SCALE)
    assert scale is None  # (no motor torque: no scale to read)


def test_the_link_side_gives_the_catalog_from_the_urdf(tmp_path: Path) -> None:
    """With a URDF the link side searches its own shape on the URDF's spring torque, an
    independent reading of the drive beside the motor side's; the joint solution trusts
    both where their K1, K2, K3 agree, reports the motor side's catalog and reads the
    torque scale from their K3 (the link side's calibration: the test above). The paper's
    full model holds a linear spring: refused."""
    config, run = drive_run(1, (104,))
    result = identify([measured(run)], config.model.rotor_inertia, CATALOG,
                      dynamics=planar_dynamics(tmp_path, 1))  # fmt: skip
    assert result.method is Method.JOINT
    truth = truths(config, 0)
    check_accuracy(result.estimates[Method.LINK][0], truth)
    motor = result.estimates[Method.REGRESSION][0]
    check_drive(motor, truth)
    headline = result.joints[0]
    assert headline.trusted == "both"
    for unknown in (*STIFFNESSES, Unknown.CATALOG_T1, Unknown.CATALOG_T2,
                    Unknown.HYSTERESIS_TORQUE, Unknown.TORQUE_DELAY):  # fmt: skip
        assert headline.get(unknown) == motor.get(unknown), unknown
    assert abs(z(headline, Unknown.TORQUE_SCALE, 1.0)) < 3.0
    (full,) = result.estimates[Method.PAPER_FULL]
    assert not full.identified
    assert any("holds a linear spring" in w for w in full.warnings)


@pytest.mark.parametrize("scale", [0.9, 1.08])
def test_a_scaled_torque_is_told_by_the_rotor_inertia_not_taken_for_the_spring(
    tmp_path: Path, scale: float
) -> None:
    """The logged torque 0.9 or 1.08 times the acting one, a URDF and J: the motor side's
    K1..K3 are off by the scale, its J-free fit's s_J says the torque is to blame, and the
    joint solution reports the link side's catalog with the torque scale within 3σ.
    Without J nothing tells a torque-constant error from a wrong URDF: no number, and the
    reason names rotor_inertia."""
    config, run = drive_run(1, (104,))
    signals = measured(run)
    assert signals.torque_nm is not None
    logged = replace(signals, torque_nm=scale * signals.torque_nm)
    dynamics = planar_dynamics(tmp_path, 1)
    result = identify([logged], config.model.rotor_inertia, CATALOG, dynamics=dynamics)
    headline, link = result.joints[0], result.estimates[Method.LINK][0]
    assert headline.trusted == "link"
    assert "logged torque is scaled" in headline.trust_reason
    check_accuracy(headline, truths(config, 0))
    for unknown in (*STIFFNESSES, Unknown.CATALOG_T1, Unknown.CATALOG_T2):
        assert headline.get(unknown) == link.get(unknown), unknown
    assert abs(z(headline, Unknown.TORQUE_SCALE, scale)) < 3.0
    unknown_j = identify([logged], (None,), CATALOG, dynamics=dynamics).joints[0]
    assert not unknown_j.identified
    assert "rotor_inertia" in unknown_j.trust_reason
    assert unknown_j.get(Unknown.CATALOG_K1) is None


def test_a_linear_spring_fitted_as_a_catalog_has_one_stiffness(tmp_path: Path) -> None:
    """K1 = K2 = K3 within σ, and corners between equal stiffnesses are not placed: on
    the motor side and on the link side."""
    config = arm_config(1, True)
    run = simulated(1, True, (3,))
    result = identify([measured(run)], config.model.rotor_inertia, CATALOG,
                      dynamics=planar_dynamics(tmp_path, 1))  # fmt: skip
    k3 = config.model.stiffness[0]
    for method in (Method.REGRESSION, Method.LINK):
        estimate = result.estimates[method][0]
        for unknown in STIFFNESSES:
            assert abs(z(estimate, unknown, k3)) < 3.0, (method, unknown)
        assert estimate.get(Unknown.CATALOG_T1) is None
        assert estimate.get(Unknown.CATALOG_T2) is None
        (said,) = [w for w in estimate.warnings if w.startswith("catalog spring:")]
        assert "T1 and T2 not identified" in said
        assert "spring torque stayed within ±" in said


def test_the_default_run_names_the_catalog_and_reports_no_misfit_nuisance() -> None:
    """A linear fit of a drive's spring: the warning names --spring catalog, and the delay,
    clock, offset and torque scale the misfit makes up are not reported."""
    config, run = drive_run(1, (100,))
    result = identify([measured(run)], config.model.rotor_inertia, IdentifySettings())
    for estimate in (result.joints[0], result.estimates[Method.REGRESSION][0]):
        said = [w for w in estimate.warnings if w.startswith(NONLINEAR_SPRING)]
        assert len(said) == 1, estimate.warnings
        assert "--spring catalog" in said[0]
        assert "internal friction" in said[0]
        for unknown in (Unknown.TORQUE_DELAY, Unknown.LINK_CLOCK_OFFSET,
                        Unknown.DEFLECTION_OFFSET, Unknown.TORQUE_SCALE):  # fmt: skip
            assert estimate.get(unknown) is None, (estimate.method, unknown)
        assert not any("logged torque is scaled" in w for w in estimate.warnings)
    assert "no joint's delay" in result.observer.torque_hold_basis


@pytest.fixture(scope="module")
def drive_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("drive") / "arm"
    options = DRIVES[1]
    made = runner.invoke(app, [
        "simulate", str(folder), "--links", "1", "--duration", "8", "--spring", "catalog",
        "--catalog-t1", str(options.t1_nm), "--catalog-t2", str(options.t2_nm),
        "--hysteresis", str(options.hysteresis_nm), "--link-cpr", str(2**19),
        "--motor-cpr", str(2**20), "--torque-noise", "0.003",
    ])  # fmt: skip
    assert made.exit_code == 0, made.stderr
    return folder


def test_the_json_holds_the_catalog_and_the_measured_curve(
    drive_files: Path, tmp_path: Path
) -> None:
    out = tmp_path / "result.json"
    done = runner.invoke(app, ["identify", str(drive_files / "log.mcap"), "--robot",
                               str(drive_files / "robot.toml"), "--spring", "catalog",
                               "--out", str(out)])  # fmt: skip
    assert done.exit_code == 0, done.stderr
    joint = json.loads(out.read_text())["joints"][0]
    truth = json.loads((drive_files / "truth.json").read_text())["joints"][0]
    assert joint["spring_model"] == "catalog"
    for key in ("catalog_k1", "catalog_k2", "catalog_k3", "catalog_t1_nm", "catalog_t2_nm",
                "hysteresis_torque_nm", "hysteresis_loss_arcmin"):  # fmt: skip
        std_key = key.replace("_nm", "_std_nm").replace("_arcmin", "_std_arcmin")
        std_key = std_key if std_key != key else f"{key}_std"
        assert joint[std_key] > 0, key
        assert abs(joint[key] - truth[key]) < 0.2 * truth[key], key
    assert joint["stiffness"] == joint["catalog_k3"]
    curve = joint["spring_curve"]
    assert len(curve["deflection_rad"]) == len(curve["fitted_nm"]) == len(curve["samples"])
    # The loop: where the deflection grows the torque is 2 Fh above where it shrinks.
    pairs = zip(curve["loading_nm"], curve["unloading_nm"], strict=True)
    gaps = [up - down for up, down in pairs if up is not None and down is not None]
    assert len(gaps) >= 10
    assert (
        abs(np.median(gaps) - 2 * truth["hysteresis_torque_nm"])
        < 0.5 * truth["hysteresis_torque_nm"]
    )
    # The fitted law runs between the branches.
    for up, down, fitted in zip(curve["loading_nm"], curve["unloading_nm"], curve["fitted_nm"],
                                strict=True):  # fmt: skip
        if up is not None and down is not None:
            assert down - 0.2 < fitted < up + 0.2


def test_simulate_takes_the_internal_frictions_rate_scale(tmp_path: Path) -> None:
    command = ["simulate", str(tmp_path / "arm"), "--links", "1", "--duration", "2",
               "--spring", "catalog", "--catalog-t1", "2", "--catalog-t2", "4",
               "--hysteresis", "0.1", "--hysteresis-velocity", "0.03"]  # fmt: skip
    made = runner.invoke(app, command)
    assert made.exit_code == 0, made.stderr
    truth = json.loads((tmp_path / "arm" / "truth.json").read_text())["joints"][0]
    assert truth["hysteresis_velocity_rad_per_s"] == 0.03


@pytest.mark.parametrize("seed", [1, 2])
def test_a_clock_offset_is_told_from_the_catalog_springs_shape(tmp_path: Path, seed: int) -> None:
    """The link topic's clock 1 ms ahead on a harmonic drive, no URDF (the motor side
    alone): it moves the spring torque by K(q_e) δ q̇, which a linear spring's clock
    column (the deflection rate) cannot hold where K changes along the segments; the
    clock, b and K1..K3 come out within 3σ (with that column the clock read −1.4 … −2.1
    ms, b −0.28 for 0.5 at 24σ, K2 14σ off). And no clock where there is none."""
    from hgcli.app.workflow import identify_log
    from hgcli.robot.file import load_robot
    from hgcli.sim.output import write_simulation

    config = drive_config(1)
    truth = truths(config, 0)
    for offset in (0.001, 0.0):
        files = write_simulation(tmp_path / f"{offset}", config, seed, "planar1",
                                 clock_offset_s=offset)  # fmt: skip
        robot = replace(load_robot(files.robot), urdf=None)  # the motor side alone
        report = identify_log(files.log, robot, CATALOG)
        (estimate,) = report.result.joints
        assert estimate.method is Method.REGRESSION
        for unknown, value in ((Unknown.LINK_CLOCK_OFFSET, offset),
                               (Unknown.VISCOUS_FRICTION, truth[Unknown.VISCOUS_FRICTION]),
                               (Unknown.CATALOG_K1, truth[Unknown.CATALOG_K1]),
                               (Unknown.CATALOG_K2, truth[Unknown.CATALOG_K2]),
                               (Unknown.CATALOG_K3, truth[Unknown.CATALOG_K3])):  # fmt: skip
            found = estimate.get(unknown)
            assert found is not None
            assert found.std is not None
            assert abs(found.value - value) < 3 * found.std, (offset, unknown, found)


def test_an_internal_friction_a_third_of_the_rate_wide_is_found() -> None:
    """v_h = 10 mrad/s on a 1-link drive, a third of its RMS deflection rate: on the motor
    side v_h within 20 %, Fh and the delay (none) within 3σ (a v_h grid ending at a tenth
    of that rate fitted 3.1 mrad/s, Fh 13 % low and a 0.10 ms delay at 4σ)."""
    config = drive_config(1)
    assert config.model.catalog is not None
    drive = replace(config.model.catalog, hysteresis_velocity=FAST_HYSTERESIS)
    config = replace(config, model=replace(config.model, catalog=drive))
    run = simulate(config, [1, 2])
    for b in range(2):
        result = identify([measured(run, b)], config.model.rotor_inertia, CATALOG)
        (estimate,) = result.estimates[Method.REGRESSION]
        velocity = estimate.value(Unknown.HYSTERESIS_VELOCITY)
        assert velocity is not None
        assert abs(velocity / FAST_HYSTERESIS - 1.0) < 0.2
        for unknown, value in ((Unknown.HYSTERESIS_TORQUE, drive.hysteresis_nm[0]),
                               (Unknown.TORQUE_DELAY, 0.0)):  # fmt: skip
            found = estimate.get(unknown)
            assert found is not None
            assert found.std is not None
            assert abs(found.value - value) < 3 * found.std, (unknown, found)
