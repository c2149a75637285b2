"""Identification accuracy against simulation ground truth, and calibration of σ."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hgcli.errors import BadSamplesError
from hgcli.identify.pipeline import identify
from hgcli.identify.regression import filtered_terms, naive_terms, regress
from hgcli.identify.settings import ExcitationLimits, IdentifySettings, Method, ObserverSettings
from hgcli.identify.unknowns import Unknown
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.gains import default_gains
from hgcli.observer.modes import Hold
from hgcli.sim.presets import build_config
from hgcli.sim.simulate import simulate

from .conftest import arm_config, measured, simulated


def _relative_errors(
    links: int, noisy: bool, method: Method, rotor_inertia: bool = True
) -> np.ndarray:
    config = arm_config(links, noisy)
    signals = measured(simulated(links, noisy))
    inertia = config.model.rotor_inertia if rotor_inertia else (None,) * links
    result = identify([signals], inertia, IdentifySettings())
    estimates = result.estimates[method]
    assert all(e.identified for e in estimates), [e.warnings for e in estimates]
    truth = config.model.stiffness
    return np.array([e.stiffness / t - 1.0 for e, t in zip(estimates, truth, strict=True)])


@pytest.mark.parametrize("links", [1, 2, 3])
def test_regression_within_0p1_percent_noise_free(links: int) -> None:
    assert np.max(np.abs(_relative_errors(links, noisy=False, method=Method.REGRESSION))) < 1e-3


@pytest.mark.parametrize("links", [1, 2, 3])
def test_paper_within_2_percent_noise_free(links: int) -> None:
    assert np.max(np.abs(_relative_errors(links, noisy=False, method=Method.PAPER))) < 0.02


@pytest.mark.parametrize("links", [1, 2, 3])
def test_noise_free_sigma_covers_what_limits_the_estimate(links: int) -> None:
    # No noise: the error is what the hold mismatch (regression) or the pairing with
    # raw signals (paper) leaves, and σ must say so: |z| ≤ 4, not 10 to 20.
    config = arm_config(links, noisy=False)
    result = identify([measured(simulated(links, False))], config.model.rotor_inertia,
                      IdentifySettings())  # fmt: skip
    for method in (Method.REGRESSION, Method.PAPER):
        for e, truth in zip(result.estimates[method], config.model.stiffness, strict=True):
            assert e.stiffness is not None
            assert e.stiffness_std is not None
            assert abs(e.stiffness - truth) <= 4.0 * e.stiffness_std, (method, e.name)


@pytest.mark.parametrize("links", [1, 2, 3])
def test_regression_within_1_percent_with_encoders_torque_noise_and_friction(links: int) -> None:
    assert np.max(np.abs(_relative_errors(links, noisy=True, method=Method.REGRESSION))) < 0.01


def test_regression_identifies_rotor_inertia_when_the_robot_file_leaves_it_out() -> None:
    config = arm_config(2, noisy=True)
    signals = measured(simulated(2, True))
    result = identify([signals], (None, None), IdentifySettings())
    model = config.model
    for e, e_true, j_true in zip(result.joints, model.stiffness, model.rotor_inertia, strict=True):
        assert e.stiffness == pytest.approx(e_true, rel=0.01)
        assert e.value(Unknown.ROTOR_INERTIA) == pytest.approx(j_true, rel=0.01)
        assert e.std(Unknown.ROTOR_INERTIA) is not None
        assert e.std(Unknown.ROTOR_INERTIA) > 0
    # The paper method needs J: it says so instead of guessing.
    assert not any(e.identified for e in result.estimates[Method.PAPER])


def test_friction_estimates_are_close_to_the_truth() -> None:
    config = arm_config(2, noisy=True)
    result = identify(
        [measured(simulated(2, True))], config.model.rotor_inertia, IdentifySettings()
    )
    model = config.model
    for e, b, f in zip(result.joints, model.viscous_friction, model.coulomb_friction, strict=True):
        assert e.value(Unknown.VISCOUS_FRICTION) == pytest.approx(b, rel=0.05)
        assert e.value(Unknown.COULOMB_FRICTION) == pytest.approx(f, rel=0.05)


def test_naive_regression_is_biased_and_consistent_filtering_is_not() -> None:
    # docs/math.md §4: observer derivatives paired with raw u and q_e are biased by the
    # chain's lag and attenuation at practical ε; the consistent relation is not.
    config = arm_config(1, noisy=True)
    signals = measured(simulated(1, True))
    limits = ExcitationLimits()
    truth = config.model.stiffness[0]
    for eps, least_bias in ((0.01, 0.02), (0.02, 0.05)):  # ε [s], naive bias at least
        chain = Chain(default_gains(3), eps, signals.step_s, realization=Realization.FILTER)
        trim = math.ceil(chain.boundary_layer_s() / signals.step_s)
        noise = np.array([1e-6])
        args = (signals.names, config.model.rotor_inertia, noise, limits, signals.step_s)
        naive = regress(naive_terms(signals, chain, trim), *args)[0]
        consistent = regress(filtered_terms(signals, chain, Hold.ZOH, trim), *args)[0]
        assert naive.stiffness is not None
        assert consistent.stiffness is not None
        assert consistent.stiffness_std is not None
        assert abs(naive.stiffness / truth - 1.0) > least_bias
        # Consistent: within the acceptance 1%, and within 3σ of its own uncertainty.
        assert abs(consistent.stiffness / truth - 1.0) < 0.01
        assert abs(consistent.stiffness - truth) < 3.0 * consistent.stiffness_std


def test_stiffness_std_is_calibrated_over_many_noisy_seeds() -> None:
    # 60 seeds x 2 joints = 120 intervals, held and sampled torques alternating. A
    # calibrated σ has normalized errors of RMS 1 (0.75-1.3 allows for 120 of them and for
    # what the ε check adds) and a 95% interval that covers the truth 90-99% of the time;
    # the textbook least-squares σ does not come close.
    config = arm_config(2, noisy=True, duration_s=6.0)
    seeds = tuple(range(100, 160))
    runs = (simulated(2, True, seeds[::2], 6.0),
            simulate(replace(config, torque_sampled=True), list(seeds[1::2])))  # fmt: skip
    z, covered, textbook_covered = [], 0, 0
    for run in runs:
        for b in range(run.link_rad.shape[0]):
            result = identify([measured(run, b)], config.model.rotor_inertia, IdentifySettings())
            for e, truth in zip(result.joints, config.model.stiffness, strict=True):
                assert e.stiffness_ci95 is not None
                assert e.stiffness_std is not None
                assert e.stiffness_std_textbook is not None
                low, high = e.stiffness_ci95
                covered += low <= truth <= high
                textbook_covered += abs(e.stiffness - truth) <= 1.96 * e.stiffness_std_textbook
                z.append((e.stiffness - truth) / e.stiffness_std)
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.75 <= rms <= 1.3, rms
    assert 0.90 <= covered / len(z) <= 0.99
    assert textbook_covered / len(z) < 0.7


@pytest.mark.parametrize("links", [2, 3])
def test_the_joint_solution_is_calibrated_with_a_urdf(links: int, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """12 noisy logs with a URDF (held and sampled torques alternating; 24 and 36
    intervals): the default method, which pools the motor and link sides, has RMS z in
    0.75-1.3 and its 95 % interval covers the truth at least 90 % of the time. (Before the
    offset allowance was taken of E as reported, it was 0.74 and 0.62 here.)"""
    from .conftest import planar_dynamics

    config = arm_config(links, noisy=True, duration_s=6.0)
    seeds = tuple(range(300, 312))
    runs = (simulated(links, True, seeds[::2], 6.0),
            simulate(replace(config, torque_sampled=True), list(seeds[1::2])))  # fmt: skip
    dynamics = planar_dynamics(tmp_path, links)
    z, covered = [], 0
    for run in runs:
        for b in range(run.link_rad.shape[0]):
            result = identify([measured(run, b)], config.model.rotor_inertia,
                              IdentifySettings(), dynamics=dynamics)  # fmt: skip
            assert result.method is Method.JOINT
            for e, truth in zip(result.joints, config.model.stiffness, strict=True):
                assert e.stiffness is not None
                assert e.stiffness_std is not None
                assert e.stiffness_ci95 is not None
                covered += e.stiffness_ci95[0] <= truth <= e.stiffness_ci95[1]
                z.append((e.stiffness - truth) / e.stiffness_std)
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.75 <= rms <= 1.3, rms
    assert covered / len(z) >= 0.90


@pytest.mark.parametrize("links", [1, 2, 3])
def test_noise_free_pooled_sigma_and_nuisances_are_calibrated(links: int, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Noise-free logs with a URDF (4 held, 4 sampled torques): every error is the
    discretization's. The motor side errs one way and the link side the other, so the
    pooled E's error is their weighted difference, and so must its σ be: RMS z in
    0.75-1.3 (it was 0.44 and 0.65 on 1 and 2 links with their σ pooled in quadrature).
    Every nuisance within 3σ of the truth (on 3 links the motor side's clock column took
    up the discretization error as a "significant" −0.34 µs, which left b 4.7σ off). The
    torque offset o = E (c_motor − c_link) calibrated too: the two c err oppositely, so
    their checks' readings enter its σ with their signs (in quadrature: RMS z 1.31 and
    1.22 on 1 and 2 links)."""
    from .conftest import planar_dynamics

    config = arm_config(links, noisy=False, duration_s=6.0)
    seeds = tuple(range(400, 408))
    runs = (simulated(links, False, seeds[::2], 6.0),
            simulate(replace(config, torque_sampled=True), list(seeds[1::2])))  # fmt: skip
    dynamics = planar_dynamics(tmp_path, links)
    model = config.model
    z, z_offset = [], []
    for run in runs:
        for b in range(run.link_rad.shape[0]):
            result = identify([measured(run, b)], model.rotor_inertia, IdentifySettings(),
                              dynamics=dynamics)  # fmt: skip
            for i, e in enumerate(result.joints):
                assert e.stiffness is not None
                assert e.stiffness_std is not None
                z.append((e.stiffness - model.stiffness[i]) / e.stiffness_std)
                truths = {Unknown.TORQUE_DELAY: 0.0, Unknown.LINK_CLOCK_OFFSET: 0.0,
                          Unknown.DEFLECTION_OFFSET: 0.0, Unknown.TORQUE_OFFSET: 0.0,
                          Unknown.TORQUE_SCALE: 1.0,
                          Unknown.VISCOUS_FRICTION: model.viscous_friction[i],
                          Unknown.COULOMB_FRICTION: model.coulomb_friction[i]}  # fmt: skip
                for unknown, truth in truths.items():
                    found = e.get(unknown)
                    if found is not None and found.std:
                        assert abs(found.value - truth) <= 3.0 * found.std, (e.name, unknown)
                offset = e.get(Unknown.TORQUE_OFFSET)
                assert offset is not None
                assert offset.std
                z_offset.append(offset.value / offset.std)
    for values in (z, z_offset):
        rms = float(np.sqrt(np.mean(np.square(values))))
        assert 0.75 <= rms <= 1.3, (rms, values is z)


def test_no_excitation_gives_a_warning_and_no_number() -> None:
    # The arm holds still against gravity: one static deflection per joint, which a
    # torque offset would fake as well as a spring does.
    base = build_config(2, 4.0, 1000.0)
    config = replace(base, excitation=replace(base.excitation, amplitude_rad=0.0))
    run = simulate(config, [0])
    result = identify([measured(run)], config.model.rotor_inertia, IdentifySettings())
    assert set(result.estimates) == {Method.REGRESSION, Method.PAPER}  # no URDF given
    for estimates in result.estimates.values():
        for e in estimates:
            assert e.stiffness is None
            assert e.stiffness_std is None
            assert e.warnings
            assert "excitation" in e.warnings[0]


def test_nan_samples_are_refused_with_their_time_range() -> None:
    signals = measured(simulated(1, False))
    torque = signals.torque_nm.copy()
    torque[2000:2003] = np.nan
    with pytest.raises(BadSamplesError, match=r"3 non-finite motor torque samples .*t = 2\.000 s"):
        identify([replace(signals, torque_nm=torque)], (0.8,), IdentifySettings())


def test_explicit_epsilon_and_forward_pass_are_used() -> None:
    from hgcli.observer.modes import Passes

    config = arm_config(1, noisy=False)
    settings = IdentifySettings(observer=ObserverSettings(epsilon_s=0.006, passes=Passes.FORWARD))
    result = identify([measured(simulated(1, False))], config.model.rotor_inertia, settings)
    assert result.observer.epsilon_s == 0.006
    assert not result.observer.epsilon_auto
    assert result.observer.passes is Passes.FORWARD
    # Consistent filtering does not need zero phase: the causal chain is accurate too.
    assert result.joints[0].stiffness == pytest.approx(config.model.stiffness[0], rel=1e-3)
