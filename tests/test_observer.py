"""Observer chains: designed poles, convergence, exact discretization."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import integrate, signal

from hgcli.errors import UsageError
from hgcli.observer.chain import Chain, DiscreteChain, Realization, continuous_matrices
from hgcli.observer.epsilon import EPSILON_MIN_STEPS, choose_epsilon
from hgcli.observer.gains import default_gains, gains_from_poles
from hgcli.observer.modes import Hold, Passes

H = 1e-3


def test_default_gains_put_every_pole_at_minus_one_over_epsilon() -> None:
    # (λ + 1)² = λ² + 2λ + 1 and (λ + 1)³ = λ³ + 3λ² + 3λ + 1 (docs/math.md §3).
    assert default_gains(2).gains == (2.0, 1.0)
    assert default_gains(3).gains == (3.0, 3.0, 1.0)


@pytest.mark.parametrize("realization", list(Realization))
@pytest.mark.parametrize(
    "poles", [(-1.0, -1.0), (-1.0, -2.0, -3.0), (-1 + 1j, -1 - 1j, -2.0), (-0.5, -1.5)]
)
def test_designed_poles_match(poles: tuple[complex, ...], realization: Realization) -> None:
    gains = gains_from_poles(poles)
    eps = 0.004
    a, _ = continuous_matrices(gains, eps, realization)
    assert np.sort_complex(np.linalg.eigvals(a) * eps) == pytest.approx(
        np.sort_complex(poles), abs=1e-6
    )
    # Exact discretization maps each pole p/ε to exp(p h / ε).
    chain = DiscreteChain.design(gains, eps, H, Hold.FOH, realization)
    expected = np.sort_complex(np.exp(np.asarray(poles) * H / eps))
    assert np.sort_complex(np.roots(chain.denominator)) == pytest.approx(expected, abs=1e-5)


@pytest.mark.parametrize("poles", [(1.0, -1.0), (0.0, -1.0), (-1 + 1j, -2.0)])
def test_bad_poles_are_refused(poles: tuple[complex, ...]) -> None:
    with pytest.raises(UsageError):
        gains_from_poles(poles)


def _analytic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # y = sin(2π 1.3 t) + 0.3 cos(2π 4 t) and its exact first two derivatives.
    w1, w2 = 2 * np.pi * 1.3, 2 * np.pi * 4.0
    y = np.sin(w1 * t) + 0.3 * np.cos(w2 * t)
    dy = w1 * np.cos(w1 * t) - 0.3 * w2 * np.sin(w2 * t)
    ddy = -(w1**2) * np.sin(w1 * t) - 0.3 * w2**2 * np.cos(w2 * t)
    return y, dy, ddy


@pytest.mark.parametrize("passes", list(Passes))
@pytest.mark.parametrize("order", [2, 3])
def test_estimates_converge_as_epsilon_shrinks(passes: Passes, order: int) -> None:
    t = np.arange(0.0, 4.0, H)
    y, dy, ddy = _analytic(t)
    inner = slice(1000, -1000)
    errors = []
    for eps in (0.02, 0.01, 0.005, 0.0025):
        est = Chain(default_gains(order), eps, H, passes=passes)(y[:, None])[:, :, 0]
        truth = [y, dy, ddy][order - 1]
        errors.append(np.max(np.abs(est[order - 1][inner] - truth[inner])))
    assert all(b < 0.8 * a for a, b in itertools.pairwise(errors))
    # Error O(ε) at least (paper eq. (21)): halving ε at least nearly halves it.
    rate = np.log2(errors[-2] / errors[-1])
    assert rate > 0.8
    scale = np.max(np.abs([y, dy, ddy][order - 1]))
    # The causal pass lags by about (order) ω ε; the zero-phase pass does not.
    assert errors[-1] < (0.03 if passes is Passes.FORWARD_BACKWARD else 0.2) * scale


def test_forward_backward_removes_lag() -> None:
    t = np.arange(0.0, 4.0, H)
    y, dy, _ = _analytic(t)
    inner = slice(1000, -1000)
    err = {}
    for passes in Passes:
        est = Chain(default_gains(2), 0.01, H, passes=passes)(y[:, None])[1, :, 0]
        err[passes] = np.max(np.abs(est[inner] - dy[inner]))
    assert err[Passes.FORWARD_BACKWARD] < 0.5 * err[Passes.FORWARD]


@pytest.mark.parametrize("hold", list(Hold))
@pytest.mark.parametrize("realization", list(Realization))
def test_discrete_chain_agrees_with_solve_ivp(hold: Hold, realization: Realization) -> None:
    # The chain driven by the held (interpolated) samples, integrated by solve_ivp with
    # tight tolerances, equals the exactly discretized recursion at the samples.
    gains, eps = default_gains(3), 0.003
    t = np.arange(0.0, 0.3, H)
    rng = np.random.default_rng(0)
    y = np.sin(2 * np.pi * 3 * t) + 0.01 * rng.standard_normal(t.size)
    a, b = continuous_matrices(gains, eps, realization)

    def held(tt: float) -> float:
        k = min(int(np.floor(tt / H + 1e-12)), t.size - 2)
        if hold is Hold.ZOH:
            return float(y[k])
        frac = (tt - t[k]) / H
        return float(y[k] + frac * (y[k + 1] - y[k]))

    x0 = np.zeros(3)
    x0[0] = y[0]
    sol = integrate.solve_ivp(
        lambda tt, x: a @ x + b[:, 0] * held(tt), (0.0, t[-1]), x0, t_eval=t,
        rtol=1e-11, atol=1e-13, max_step=H / 4,
    )  # fmt: skip
    est = Chain(gains, eps, H, hold, Passes.FORWARD, realization)(y[:, None])[:, :, 0]
    scale = np.max(np.abs(sol.y), axis=1, keepdims=True)
    assert np.max(np.abs(est - sol.y) / scale) < 1e-7


def test_exact_discretization_is_stable_where_euler_is_not() -> None:
    # ε = h / 2: forward Euler's poles 1 - h/ε·(...) leave the unit circle.
    gains, eps = default_gains(3), H / 2
    a, _b = continuous_matrices(gains, eps, Realization.OBSERVER)
    assert np.max(np.abs(np.linalg.eigvals(np.eye(3) + H * a))) > 1.0
    t = np.arange(0.0, 1.0, H)
    est = Chain(gains, eps, H, passes=Passes.FORWARD)(np.sin(t)[:, None])
    assert np.all(np.isfinite(est))
    assert np.max(np.abs(est[0, :, 0] - np.sin(t))) < 1e-2


def test_filter_bank_is_the_observer_top_state() -> None:
    # The observer's top state and the filter bank's last output are both s^{n-1} G(s) y.
    t = np.arange(0.0, 2.0, H)
    y = np.sin(2 * np.pi * 2 * t)[:, None]
    obs = Chain(
        default_gains(3), 0.005, H, realization=Realization.OBSERVER, passes=Passes.FORWARD
    )(y)
    bank = Chain(default_gains(3), 0.005, H, realization=Realization.FILTER, passes=Passes.FORWARD)(
        y
    )
    # Relative to the signal's peak (about 680 here): near a zero crossing the two
    # realizations' round-off (a few 1e-9 on this CPU) is all that is left.
    assert np.max(np.abs(obs[2] - bank[2])) < 1e-9 * np.max(np.abs(bank[2]))


def test_lfilter_matches_scipy_lsim_on_the_filter_bank() -> None:
    gains, eps = default_gains(3), 0.004
    a, b = continuous_matrices(gains, eps, Realization.FILTER)
    t = np.arange(0.0, 0.5, H)
    u = np.cos(2 * np.pi * 5 * t)
    _, yout, _ = signal.lsim(
        (a, b, np.eye(3), np.zeros((3, 1))), u, t, X0=[u[0], 0, 0], interp=True
    )
    est = Chain(gains, eps, H, Hold.FOH, Passes.FORWARD, Realization.FILTER)(u[:, None])[:, :, 0]
    assert pytest.approx(yout, rel=1e-6, abs=1e-6 * np.max(np.abs(yout))) == est.T


def test_automatic_epsilon_follows_the_noise() -> None:
    # Clean signal: the lower bound. More noise: a larger ε, growing like δ^(1/3).
    t = np.arange(0.0, 5.0, H)
    y, _, _ = _analytic(t)
    gains = default_gains(3)
    clean = choose_epsilon(y[:, None], H, gains).epsilon_s
    assert clean == pytest.approx(EPSILON_MIN_STEPS * H)
    rng = np.random.default_rng(1)
    chosen = []
    for delta in (1e-3, 1e-2):
        noisy = y + delta * rng.standard_normal(t.size)
        choice = choose_epsilon(noisy[:, None], H, gains)
        assert choice.noise_rad[0] == pytest.approx(delta, rel=0.1)
        chosen.append(choice.epsilon_s)
    assert chosen[0] > clean
    assert chosen[1] > chosen[0]
    assert chosen[1] / chosen[0] == pytest.approx(10 ** (1 / 3), rel=0.15)
