"""High-gain observer chains, discretized exactly and run as linear filters.

Paper §3 eq. (5) and §4 eq. (25): a chain of order n on a measured signal y,

    ξ̂̇_j = ξ̂_{j+1} + (k_j / ε^j) (y - ξ̂_1),   j = 1..n-1
    ξ̂̇_n =            (k_n / ε^n) (y - ξ̂_1),

contains no model term, so it is a linear time-invariant system ``ẋ = A x + B y``.
``ξ̂_{j+1}`` estimates the j-th derivative of y. Its transfer function is

    ξ̂_n = s^{n-1} G(s) y,   G(s) = k_n / (εⁿ sⁿ + k_1 εⁿ⁻¹ sⁿ⁻¹ + ... + k_n),

a low-pass of unit DC gain (docs/math.md §4). The *filter bank* realizes ``s^j G(s)``
for j = 0..n-1 (the controllable canonical form of the same G): passing every
signal of a linear relation through it keeps the relation exact, which is what
consistent regression needs.

Discretization (docs/math.md §4, "exact discretization"): with step h and the input
held between samples (zero-order hold, or first-order hold = linear interpolation),

    x[k+1] = Φ x[k] + Γ0 w[k] + Γ1 w[k+1],   Φ = e^{A h},

where Γ0, Γ1 come from one matrix exponential (Van Loan). This is exact for the
held input and stable for every h, unlike forward Euler. The recursion runs as an
IIR filter (``scipy.signal.lfilter``) over whole arrays, vectorized over joints.

Offline, the chain can also run over the time-reversed log (the backward pass);
the j-th derivative changes sign with time. Averaging forward and backward passes
cancels the phase lag (docs/math.md §4, "non-causal smoothing").
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from enum import Enum

import numpy as np

from hgcli.observer.gains import ChainGains
from hgcli.observer.modes import Hold, Passes
from hgcli.signals import FloatArray


class Realization(Enum):
    """Which states a chain outputs."""

    OBSERVER = "observer"  # the paper's ξ̂_1..ξ̂_n (estimates of y, ẏ, ÿ, ...)
    FILTER = "filter"  # s^j G(s) y for j = 0..n-1 (consistent filter bank)


def continuous_matrices(
    gains: ChainGains, epsilon_s: float, realization: Realization
) -> tuple[FloatArray, FloatArray]:
    """``(A, B)`` of the chain; its eigenvalues are the normalized poles / ε."""
    n = gains.order
    scaled = np.array([k / epsilon_s ** (j + 1) for j, k in enumerate(gains.gains)])
    a = np.eye(n, k=1)
    b = np.zeros((n, 1))
    if realization is Realization.OBSERVER:
        a[:, 0] -= scaled
        b[:, 0] = scaled
    else:
        # z⁽ⁿ⁾ = (k_n/εⁿ)(y - z) - Σ_{m=1}^{n-1} (k_{n-m}/ε^{n-m}) z⁽ᵐ⁾
        a[n - 1, :] = -scaled[::-1]
        b[n - 1, 0] = scaled[-1]
    return a, b


def discretize(
    a: FloatArray, b: FloatArray, step_s: float, hold: Hold, reverse: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(Φ, Γ0, Γ1)`` of ``x[k+1] = Φ x[k] + Γ0 w[k] + Γ1 w[k+1]``.

    ``reverse`` is for a pass over a time-reversed zero-order-held signal: in
    reversed order the value held over an interval is the *later* sample.
    """
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = a * step_s
    big[:n, n : n + m] = b * step_s
    big[n : n + m, n + m :] = np.eye(m)
    from scipy import linalg  # here, not at the top: robot files import Hold (inspect)

    expo = linalg.expm(big)
    phi, gamma_a, gamma_b = expo[:n, :n], expo[:n, n : n + m], expo[:n, n + m :]
    if hold is Hold.FOH:
        return phi, gamma_a - gamma_b, gamma_b
    zero = np.zeros_like(gamma_a)
    return (phi, zero, gamma_a) if reverse else (phi, gamma_a, zero)


@dataclass(frozen=True)
class DiscreteChain:
    """Transfer functions ``num[j](z) / den(z)`` from y to each output j."""

    numerators: FloatArray  # (outputs, n+1)
    denominator: FloatArray  # (n+1,)
    rest: FloatArray  # (outputs, n): each filter's state at rest for a unit input (lfilter_zi)

    @classmethod
    def design(
        cls,
        gains: ChainGains,
        epsilon_s: float,
        step_s: float,
        hold: Hold,
        realization: Realization,
        reverse: bool = False,
    ) -> DiscreteChain:
        """The discrete chain (remembered: every signal of a log is filtered by the same
        few designs, and each costs a matrix exponential and ``ss2tf``)."""
        return _design(gains, epsilon_s, step_s, hold, realization, reverse)

    def run(self, y: FloatArray, output: int | None = None, count: int | None = None) -> FloatArray:
        """Outputs ``(outputs, T, ...)`` for ``y`` of shape ``(T, ...)``, starting at rest;
        with ``count``, the first ``count`` outputs only.

        With ``output`` given, only that output, shaped like ``y``.
        """
        from scipy import signal

        total = self.numerators.shape[0] if count is None else count
        chosen = range(total) if output is None else [output]
        out = np.empty((len(chosen), *y.shape))
        for i, j in enumerate(chosen):
            num = self.numerators[j]
            zi = self.rest[j].reshape(-1, *([1] * (y.ndim - 1))) * y[:1]
            out[i], _ = signal.lfilter(num, self.denominator, y, axis=0, zi=zi)
        return out if output is None else out[0]


@dataclass(frozen=True)
class Chain:
    """One chain design: gains, ε [s], sample step [s], hold, passes, realization."""

    gains: ChainGains
    epsilon_s: float
    step_s: float
    hold: Hold = Hold.FOH
    passes: Passes = Passes.FORWARD_BACKWARD
    realization: Realization = Realization.OBSERVER

    def __call__(self, y: FloatArray, count: int | None = None) -> FloatArray:
        """Estimates ``(n, T, ...)``: output j is the j-th derivative (or ``s^j G y``);
        with ``count``, outputs 0 to ``count`` − 1 only (each costs two IIR passes)."""
        design = (self.gains, self.epsilon_s, self.step_s, self.hold, self.realization)
        forward = DiscreteChain.design(*design).run(y, count=count)
        if self.passes is Passes.FORWARD:
            return forward
        if self.realization is Realization.FILTER:
            # Cascade, as filtfilt: s^j G(s) G(-s), zero phase, gain |G(jω)|². The
            # forward outputs are smooth, hence first-order hold backward.
            smoother = DiscreteChain.design(*design[:3], Hold.FOH, Realization.FILTER)
            backward = smoother.run(np.flip(forward, axis=1).swapaxes(0, 1), output=0)
            return np.asarray(np.flip(backward.swapaxes(0, 1), axis=1))
        # Observer: average the chain run forward and over the reversed log; the
        # j-th derivative changes sign with time, so ξ̂_{j+1} gets (-1)^j.
        reverse = DiscreteChain.design(*design, reverse=True)
        backward = np.flip(reverse.run(np.flip(y, axis=0), count=count), axis=1)
        signs = np.array([(-1.0) ** j for j in range(forward.shape[0])])
        return np.asarray(0.5 * (forward + signs.reshape(-1, *([1] * y.ndim)) * backward))

    def boundary_layer_s(self) -> float:
        """Length [s] of the start-up transient to leave out (paper eq. (21)).

        The slowest error mode decays like ``tⁿ⁻¹ e^{-|p| t / ε}``; after 15 ε / |p|
        per order it is below 1e-4 of its start for the default poles.
        """
        slowest = min(abs(p.real) for p in self.gains.poles)
        return 5.0 * self.gains.order * self.epsilon_s / slowest


@functools.lru_cache(maxsize=64)
def _design(
    gains: ChainGains,
    epsilon_s: float,
    step_s: float,
    hold: Hold,
    realization: Realization,
    reverse: bool,
) -> DiscreteChain:
    a, b = continuous_matrices(gains, epsilon_s, realization)
    phi, gamma0, gamma1 = discretize(a, b, step_s, hold, reverse)
    # State x̃[k] = x[k] - Γ1 w[k] gives a standard realization (Φ, ΦΓ1 + Γ0, I, Γ1).
    n = a.shape[0]
    from scipy import signal

    num, den = signal.ss2tf(phi, phi @ gamma1 + gamma0, np.eye(n), gamma1)
    numerators = np.atleast_2d(num)
    rest = np.array([signal.lfilter_zi(b, den) for b in numerators])
    return DiscreteChain(numerators, np.asarray(den), rest)
