"""The full model: the joint motor+link solution, torque scale and
offset, the nonlinear spring; through the real ``hgobs`` command where it matters."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hgcli.app.workflow import identify_log
from hgcli.cli.app import app
from hgcli.identify.joint import MIN_SCALE_ERROR
from hgcli.identify.pipeline import identify
from hgcli.identify.settings import IdentifySettings, Method, Spring
from hgcli.identify.unknowns import Unknown
from hgcli.robot.file import load_robot
from hgcli.sim.simulate import simulate

from .conftest import arm_config, estimated, measured, planar_dynamics

runner = CliRunner()


def test_torque_scale_and_offset_are_found_and_the_sides_disagree(tmp_path: Path) -> None:
    """The logged torque is 0.85 of the acting one plus 0.4 N·m: E within 1% (default)."""
    sim = runner.invoke(
        app,
        ["simulate", str(tmp_path), "--links", "2", "--duration", "6",
         "--link-cpr", "524288", "--motor-cpr", "1048576", "--torque-noise", "0.003",
         "--viscous", "0.5,0.3", "--coulomb", "0.4,0.2", "--seed", "4",
         "--torque-scale", "0.85", "--torque-offset", "0.4"],
    )  # fmt: skip
    assert sim.exit_code == 0, sim.stderr
    out = tmp_path / "result.json"
    result = runner.invoke(
        app,
        ["identify", str(tmp_path / "log.mcap"), "--robot", str(tmp_path / "robot.toml"),
         "--out", str(out)],
    )  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert "torque scale" in result.stdout
    document = json.loads(out.read_text())
    assert document["method"] == "joint"
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["sensors"]["torque_scale"] == 0.85
    for joint, true in zip(document["joints"], truth["joints"], strict=True):
        assert abs(joint["stiffness"] - true["stiffness"]) < 0.01 * true["stiffness"]
        assert abs(joint["torque_scale"] - 0.85) < 3 * joint["torque_scale_std"]
        assert abs(joint["torque_offset_nm"] - 0.4) < 3 * joint["torque_offset_std_nm"]
        assert joint["side_disagreement_sigma"] > 10
        assert abs(joint["viscous_friction"] - true["viscous_friction"]) < 0.05
        assert abs(joint["rotor_inertia"] - true["rotor_inertia"]) < 0.01 * true["rotor_inertia"]
        motor_only = joint["methods"]["regression"]["stiffness"]
        assert abs(motor_only - true["stiffness"]) > 0.05 * true["stiffness"]
        assert any("disagree" in w for w in joint["warnings"])
        assert joint["sides_agree"] is False
    assert "the motor side disagrees with the trusted link side" in result.stderr
    assert "the logged torque is scaled" in result.stderr
    # The review's predicted torque is in logged units, s·û + o: its residual keeps no
    # share of the prediction (with s taken as 1 it would keep −15%; the unfiltered
    # observer estimates the review shows leave +0.7% on logs without a scale error)
    # and no offset.
    from hgcli.review.series import build

    settings = IdentifySettings()
    report = identify_log(tmp_path / "log.mcap", load_robot(tmp_path / "robot.toml"), settings)
    for series in build(report).joints:
        assert series.residual_nm is not None
        inner = slice(500, -500)  # the observer's start-up transients
        assert series.predicted_torque_nm is not None
        residual, predicted = series.residual_nm[inner], series.predicted_torque_nm[inner]
        assert abs(np.polyfit(predicted, residual, 1)[0]) < 0.02
        assert abs(np.mean(residual)) < 0.01


def test_the_sides_agree_on_a_log_without_torque_errors(planar2_files) -> None:  # type: ignore[no-untyped-def]
    report = identify_log(planar2_files.log, load_robot(planar2_files.robot), IdentifySettings())
    truth = json.loads(planar2_files.truth.read_text())
    assert report.result.method is Method.JOINT
    for joint, true in zip(report.result.joints, truth["joints"], strict=True):
        scale, _ = estimated(joint, Unknown.TORQUE_SCALE)
        offset, offset_std = estimated(joint, Unknown.TORQUE_OFFSET)
        assert abs(scale - 1.0) < MIN_SCALE_ERROR
        assert abs(offset) < 3 * offset_std
        assert not any("disagree" in w for w in joint.warnings)
        assert joint.sides_agree is True
        assert joint.stiffness is not None
        assert joint.stiffness_std is not None
        assert abs(joint.stiffness - true["stiffness"]) < 4 * joint.stiffness_std
        # Pooling both sides makes the noise part of σ at least as small as either side's
        # σ, but for the scale S where they differ beyond their σ (which cannot then all
        # be right). The ε checks' errors are pooled with their sign, as the mean pools
        # them: where both sides err the same way, pooling does not shrink them.
        assert joint.stiffness_pooling_scale >= 1.0
        noise = np.sqrt(joint.stiffness_std**2 - joint.stiffness_systematic**2)
        for method in (Method.REGRESSION, Method.LINK):
            alone = next(e for e in report.result.estimates[method] if e.name == joint.name)
            assert alone.stiffness_std is not None
            assert noise <= joint.stiffness_pooling_scale * alone.stiffness_std


# A spring 41% stiffer (tangent, k1 + 3 k3 q_e²) at the largest deflection of this run.
CUBIC = (8.0e4, 2.1e5)  # k3 [N·m/rad³]


def test_cubic_spring_is_fitted_and_the_linear_fit_warns(tmp_path: Path) -> None:
    config = arm_config(2, noisy=True)
    config = replace(config, model=replace(config.model, cubic_stiffness=CUBIC))
    run = simulate(config, [1])
    k1, k3 = np.array(config.model.stiffness), np.array(CUBIC)
    largest = np.abs(run.link_rad[0] - run.motor_rad[0]).max(axis=0)
    assert np.all(3 * k3 * largest**2 / k1 >= 0.40)  # the premise: 40% stiffer
    dynamics = planar_dynamics(tmp_path, 2)
    cubic = identify([measured(run)], config.model.rotor_inertia,
                     IdentifySettings(spring=Spring.CUBIC), dynamics=dynamics)  # fmt: skip
    for method in (Method.JOINT, Method.REGRESSION, Method.LINK):
        for estimate, true_k1, true_k3 in zip(cubic.estimates[method], k1, k3, strict=True):
            assert estimate.stiffness is not None
            assert abs(estimate.stiffness - true_k1) < 0.02 * true_k1
            assert estimate.value(Unknown.CUBIC_STIFFNESS) is not None
            assert estimate.std(Unknown.CUBIC_STIFFNESS) is not None
            assert abs(estimate.value(Unknown.CUBIC_STIFFNESS) - true_k3) < 0.05 * true_k3
            assert abs(estimate.value(Unknown.CUBIC_STIFFNESS) - true_k3) < 4 * estimate.std(
                Unknown.CUBIC_STIFFNESS
            )
            assert not any("nonlinear" in w for w in estimate.warnings)
    linear = identify([measured(run)], config.model.rotor_inertia, IdentifySettings(),
                      dynamics=dynamics)  # fmt: skip
    for estimate in linear.joints:
        assert any("nonlinear spring" in w and "--spring cubic" in w for w in estimate.warnings)
        assert estimate.value(Unknown.CUBIC_STIFFNESS) is None


def test_linear_springs_raise_no_nonlinearity_warning(planar2_files) -> None:  # type: ignore[no-untyped-def]
    report = identify_log(planar2_files.log, load_robot(planar2_files.robot), IdentifySettings())
    assert not any("nonlinear" in w for w in report.warnings)


def test_joint_solution_trusts_sides_by_their_evidence() -> None:
    from hgcli.identify.joint import MotorSide, combine
    from hgcli.identify.result import Evidence, Excitation, JointEstimate, Relation
    from hgcli.identify.unknowns import Quantity

    excitation = Excitation.of(np.linspace(-0.01, 0.01, 100), 1e-6)

    def known(method: Method, e: float, std: float, j: float | None = 0.1) -> JointEstimate:
        return JointEstimate.stiffness_only("j", method, e, std, 2 * std, j, 0.0, 1.0,
                                            excitation, dof=20)  # fmt: skip

    def refused(method: Method) -> JointEstimate:
        return JointEstimate.refused("j", method, excitation, "too little excitation", 0.1)

    def free_j(estimate: JointEstimate, j: float) -> JointEstimate:
        return estimate.updated({Unknown.ROTOR_INERTIA: Quantity(j, 1e-4)})

    def solve(anchored: JointEstimate, scaled: JointEstimate, link: JointEstimate) -> JointEstimate:
        (solution,) = combine([MotorSide(anchored, scaled)], {Relation.LINK: (link,)})
        assert solution.method is Method.JOINT
        return solution

    motor, link = known(Method.REGRESSION, 900.0, 1.0), known(Method.LINK, 901.0, 1.0)
    alone = solve(motor, motor, refused(Method.LINK))
    assert (alone.stiffness, alone.trusted) == (900.0, "motor")
    assert any("the link side gives no number" in w for w in alone.warnings)
    nothing = refused(Method.REGRESSION)
    neither = solve(nothing, nothing, refused(Method.LINK))
    assert neither.stiffness is None
    assert neither.trusted == "none"
    assert neither.quantities == {Unknown.ROTOR_INERTIA: Quantity(0.1)}  # only what was given
    pooled = solve(motor, motor, link)
    assert (pooled.sides_agree, pooled.trusted) == (True, "both")
    assert pooled.stiffness == 900.5  # equal σ: the mean
    assert pooled.stiffness_std == pytest.approx(1.0 / np.sqrt(2.0), rel=1e-12)
    # The motor side's E is 0.9 of the link side's. Its J fitted freely is 0.9 of the
    # robot file's too: the torque is scaled, the link side is trusted.
    low = known(Method.REGRESSION, 810.0, 0.1)
    exact_link = known(Method.LINK, 900.0, 0.1)
    scaled_torque = solve(motor, free_j(low, 0.09), exact_link)
    assert (scaled_torque.sides_agree, scaled_torque.trusted) == (False, "link")
    assert scaled_torque.stiffness == 900.0
    assert scaled_torque.value(Unknown.TORQUE_SCALE) == pytest.approx(0.9)
    assert scaled_torque.value(Unknown.ROTOR_INERTIA) == pytest.approx(0.1)  # 0.09 / 0.9
    # ... its J is the robot file's: the torque is right and the URDF is suspect.
    wrong_urdf = solve(low, free_j(low, 0.1), exact_link)
    assert (wrong_urdf.trusted, wrong_urdf.stiffness) == ("motor", 810.0)
    assert any("suspect the URDF" in w for w in wrong_urdf.warnings)
    # ... and with no J in the robot file nothing tells the two apart: no number.
    no_j = known(Method.REGRESSION, 810.0, 0.1, j=None)
    undecided = solve(no_j, free_j(no_j, 0.09), exact_link)
    assert undecided.stiffness is None
    assert undecided.trusted == "none"
    assert undecided.trust_reason is not None
    assert "add rotor_inertia" in undecided.trust_reason
    # A side whose own model leaves a structured residual is ruled out, whatever the rest.
    poor = replace(exact_link, evidence=Evidence(misfit=0.3, residual_correlation=0.95))
    ruled_out = solve(low, free_j(low, 0.09), poor)
    assert (ruled_out.trusted, ruled_out.stiffness) == ("motor", 810.0)
    assert any("does not fit its signal" in w and "URDF" in w for w in ruled_out.warnings)
