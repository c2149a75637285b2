"""Sufficient statistics: a fit from a pool equals the fit from the samples."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from hgcli.identify.covariance import blocking, fit, frequencies_for, score_spectrum
from hgcli.identify.moments import Pool
from hgcli.identify.offset import DeflectionOffsets, detected
from hgcli.identify.regression import (
    FitOptions,
    JointPool,
    MotorSideSource,
    MotorSideTerms,
    _shifted,
    coulomb_transition,
    deflection_noise,
    filtered_terms,
    fit_motor_side,
    preliminary_offset,
    regress,
)
from hgcli.identify.settings import ExcitationLimits
from hgcli.identify.unknowns import UNKNOWNS
from hgcli.observer.chain import Chain, Realization
from hgcli.observer.gains import default_gains
from hgcli.observer.modes import Hold

from .conftest import arm_config, measured, simulated

STEP_S = 1e-3


def _columns(rows: int, count: int, seed: int) -> np.ndarray:
    """Smooth, correlated columns (as filtered regressors are) and a constant."""
    rng = np.random.default_rng(seed)
    smooth = [signal.lfilter([0.05], [1, -0.95], rng.standard_normal(rows)) for _ in range(count)]
    return np.column_stack([*smooth, np.ones(rows)])


def _assert_same(pooled, direct) -> None:
    np.testing.assert_allclose(pooled.coef, direct.coef, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pooled.cov, direct.cov, rtol=1e-7, atol=1e-14)
    np.testing.assert_allclose(pooled.cov_textbook, direct.cov_textbook, rtol=1e-6)
    assert pooled.dof == direct.dof
    assert pooled.condition == pytest.approx(direct.condition, rel=1e-6)
    assert pooled.r_squared == pytest.approx(direct.r_squared, rel=1e-9)
    assert pooled.residual_rms == pytest.approx(direct.residual_rms, rel=1e-9)


@pytest.mark.parametrize("rows", [3_000, 20_000, 20_007])
def test_pool_fit_equals_the_fit_of_the_samples(rows: int) -> None:
    z = _columns(rows, 5, seed=rows)
    noise = signal.lfilter([0.1], [1, -0.9], np.random.default_rng(1).standard_normal(rows))
    z = np.column_stack([z, z @ np.array([2.0, 0.5, 0.0, 0.1, 0.0, 0.3]) + 0.01 * noise])
    pool = Pool(rows, STEP_S, {f"z{k}": (lambda k=k: z[:, k]) for k in range(z.shape[1])})
    a = np.zeros((7, 3))
    a[0, 0], a[1, 1], a[5, 2] = 1.0, -1.0, 1.0
    c = np.zeros(7)
    c[6] = 1.0
    pooled = pool.fit(a, c, residual=True)
    _assert_same(pooled, fit(z @ a, z @ c, STEP_S))
    np.testing.assert_allclose(pooled.residual, z @ c - z @ a @ pooled.coef, atol=1e-12)
    np.testing.assert_allclose(pool.solve(a, c), pooled.coef, rtol=1e-9)


def test_columns_added_after_a_fit_keep_every_statistic_right() -> None:
    """Cross-products of a later column, with the spectra already cached, as if it had
    been there from the start; a design made before it still fits."""
    rows = 12_000
    z = _columns(rows, 4, seed=3)
    late = np.sin(np.arange(rows) * 0.01) + 0.1 * z[:, 0]
    pool = Pool(rows, STEP_S, {f"z{k}": (lambda k=k: z[:, k]) for k in range(z.shape[1])})
    a = np.eye(5)[:, :3]
    c = np.eye(5)[:, 3]
    early = pool.fit(a, c)  # caches the spectrum of the first five columns
    pool.add({"late": lambda: late})
    everything = np.column_stack([z, late])
    _assert_same(pool.fit(a, c), fit(z @ a, z @ c, STEP_S))
    _assert_same(early, fit(z @ a, z @ c, STEP_S))
    a2 = np.zeros((6, 3))
    a2[0, 0], a2[5, 1], a2[4, 2] = 1.0, 1.0, 1.0
    c2 = np.eye(6)[:, 3] - 0.5 * np.eye(6)[:, 5]
    _assert_same(pool.fit(a2, c2), fit(everything @ a2, everything @ c2, STEP_S))


def test_an_instrumented_fit_equals_the_one_of_the_samples_and_drops_the_noise() -> None:
    """A regressor that carries noise of the target's own (as the delay's −sG u does):
    least squares takes the shared noise for signal, the instrumental-variables fit with
    an instrument free of it does not; the pool's IV estimate and covariance are those of
    (WᵀX)⁻¹ Wᵀy and (WᵀX)⁻¹ S_W (XᵀW)⁻¹ from the samples."""
    rows = 20_000
    z = _columns(rows, 3, seed=5)
    rng = np.random.default_rng(6)
    shared = signal.lfilter([0.2], [1, -0.8], rng.standard_normal(rows))
    signal_part = z[:, 0]
    noisy = signal_part + shared  # the regressor: signal plus the noise the target carries
    instrument = signal_part + 0.3 * z[:, 2]  # correlated with the signal, not the noise
    target = 2.0 * signal_part + 0.5 * z[:, 1] + 0.5 * shared
    columns = np.column_stack([noisy, z[:, 1], instrument, target])
    pool = Pool(rows, STEP_S, {f"c{k}": (lambda k=k: columns[:, k]) for k in range(4)})
    a = np.zeros((4, 2))
    a[0, 0], a[1, 1] = 1.0, 1.0
    b = np.zeros((4, 2))
    b[2, 0], b[1, 1] = 1.0, 1.0
    c = np.eye(4)[:, 3]
    plain, instrumented = pool.fit(a, c), pool.fit(a, c, instruments=b)
    # least squares reads 2 + 0.5 var(shared) / var(noisy) on the noisy column, far off
    assert abs(plain.coef[0] - 2.0) > 10 * plain.std[0]
    assert abs(instrumented.coef[0] - 2.0) < 3 * instrumented.std[0]
    x, w, y = columns @ a, columns @ b, columns @ c
    coef = np.linalg.solve(w.T @ x, w.T @ y)
    np.testing.assert_allclose(instrumented.coef, coef, rtol=1e-9)
    frequencies = frequencies_for(rows, STEP_S, 2)
    scores = score_spectrum(w * (y - x @ coef)[:, None], frequencies,
                            *blocking(rows, frequencies))  # fmt: skip
    bread = np.linalg.inv(w.T @ x)
    cov = bread @ (np.real(scores.T @ np.conj(scores)) / frequencies) @ bread.T
    np.testing.assert_allclose(instrumented.cov, cov, rtol=1e-7)
    np.testing.assert_allclose(pool.solve(a, c, b), coef, rtol=1e-9)
    _assert_same(pool.fit(a, c, instruments=a), plain)  # W = X: least squares


@pytest.mark.parametrize("delay_s", [0.0, 0.0004, 0.0013, -0.0007, 0.003, 0.05])
def test_a_fractional_delay_is_exact_for_a_cubic(delay_s: float) -> None:
    # The shifts' four-point blend (regression.fractional_shifts) is cubic interpolation:
    # a cubic in t comes out delayed exactly, away from the held ends.
    t = np.arange(1_000) * STEP_S
    cubic = 0.3 + 2.0 * t - 5.0 * t**2 + 4.0 * t**3
    delayed = _shifted(cubic, delay_s, STEP_S)
    inner = slice(abs(math.floor(delay_s / STEP_S)) + 2, -abs(math.floor(delay_s / STEP_S)) - 3)
    expected = 0.3 + 2.0 * (t - delay_s) - 5.0 * (t - delay_s) ** 2 + 4.0 * (t - delay_s) ** 3
    np.testing.assert_allclose(delayed[inner], expected[inner], rtol=0, atol=1e-11)


def test_the_motor_side_joint_by_joint_equals_the_fit_of_all_joints_at_once() -> None:
    """fit_motor_side (one joint's terms at a time, its offset corrected where detected)
    gives the estimates regress gives on every joint's terms together, corrected alike."""
    config = arm_config(2, noisy=True)
    signals = measured(simulated(2, True))
    signals = replace(signals, motor_rad=signals.motor_rad + np.array([0.002, 0.0]))
    chain = Chain(default_gains(3), 0.004, signals.step_s, realization=Realization.FILTER)
    trim = math.ceil(chain.boundary_layer_s() / signals.step_s)
    noise = deflection_noise(signals)
    inertia = config.model.rotor_inertia
    options = [FitOptions(), FitOptions(constant=True), FitOptions(free_inertia=True)]
    args = (signals.names, inertia, noise, ExcitationLimits(), signals.step_s, options)
    source = MotorSideSource((signals,), chain, Hold.ZOH, trim)
    per_joint = fit_motor_side(source, *args, correlation_lag=80)
    assert per_joint.offsets.detected.tolist() == [True, False]
    # All at once: each joint's friction law as fit_motor_side chose it, the first
    # estimate of each joint's offset, then every joint corrected.
    transitions = [coulomb_transition(source, i, source.joint(i), j)[0]
                   for i, j in enumerate(inertia)]  # fmt: skip
    assert all(v > 0 for v in transitions)  # the simulator's friction is tanh(θ̇ / 0.01)
    whole = filtered_terms(signals, chain, Hold.ZOH, trim, transitions)
    first = [
        preliminary_offset(JointPool(whole, i, signals.step_s), j) for i, j in enumerate(inertia)
    ]
    offsets = DeflectionOffsets(*(np.array(v) for v in zip(*first, strict=True)), noise)
    np.testing.assert_allclose(offsets.value_rad, per_joint.offsets.value_rad, rtol=1e-9)
    assert all(
        detected(v, s, f) == d
        for v, s, f, d in zip(
            offsets.value_rad, offsets.std_rad, noise, per_joint.offsets.detected, strict=True
        )
    )
    corrected = filtered_terms(
        signals.deflection_corrected(offsets.applied_rad), chain, Hold.ZOH, trim, transitions
    )
    assert isinstance(corrected, MotorSideTerms)
    together = [
        regress(corrected, *args[:-1], options=o, offsets=offsets, correlation_lag=80)
        for o in options
    ]
    for a_set, b_set in zip(per_joint.estimates, together, strict=True):
        for a, b in zip(a_set, b_set, strict=True):
            assert a.identified
            assert b.identified
            for unknown in UNKNOWNS:
                qa, qb = a.get(unknown), b.get(unknown)
                assert (qa is None) == (qb is None), unknown
                if qa is not None and qb is not None:
                    assert qa.value == pytest.approx(qb.value, rel=1e-7, abs=1e-12), unknown
                    if qa.std is not None and qb.std is not None:
                        assert qa.std == pytest.approx(qb.std, rel=1e-6), unknown


def test_shifts_in_time_stay_within_each_segment() -> None:
    """A clock shift or a torque lag of stacked segments equals each segment's own: no
    sample of one segment is carried into the next across the gap between them."""
    from hgcli.identify.regression import TERM_ARRAYS, _each_segment, _lagged

    rng = np.random.default_rng(3)

    def part(rows: int) -> MotorSideTerms:
        t = np.arange(rows)[:, None] * 1e-3
        arrays = {name: np.sin(t * (k + 1) * 7.0) + rng.uniform(-5, 5)
                  for k, name in enumerate(TERM_ARRAYS)}  # fmt: skip
        return MotorSideTerms(**arrays)

    parts = [part(400), part(300)]
    stacked = MotorSideTerms.concatenate(parts)
    assert stacked.lengths == (400, 300)
    shifted = stacked.clock_shifted(0.0015, 1e-3)
    alone = MotorSideTerms.concatenate([p.clock_shifted(0.0015, 1e-3) for p in parts])
    for name in TERM_ARRAYS:
        assert np.array_equal(getattr(shifted, name), getattr(alone, name)), name
    # The torque delay's whole-sample lags (the pool's columns torque@m) alike.
    lagged = _each_segment(stacked.torque[:, 0], stacked.segment_lengths(), lambda v: _lagged(v, 3))
    pieces = [_lagged(p.torque[:, 0], 3) for p in parts]
    assert np.array_equal(lagged, np.concatenate(pieces))
