"""Automatic choice of the high gain ε from the data (docs/math.md §4, "ε from the data").

For a chain of order n on a signal with measurement noise δ [rad] and an n-th
derivative bounded by Φ̄, the error of the k-th derivative estimate is about

    e_k(ε) ≈ ε^(n-k) Φ̄ + δ / ε^k,

minimal at ``ε* = (k δ / ((n-k) Φ̄))^(1/n)``. The immersion (paper §4) needs the
second derivative of a third-order chain (n = 3, k = 2): ``ε* = (2 δ / Φ̄)^(1/3)``.

- δ is estimated from the log: the fourth difference of a smooth signal sampled
  fast is tiny, so ``Δ⁴y`` is dominated by noise, whose variance it multiplies by
  C(8, 4) = 70. This overestimates δ only for signals with little noise, where ε
  then lands on the lower bound anyway.
- Φ̄ is the 99th percentile of ``|y'''|`` from a pilot pass of the chain at a
  moderate ε.
- ε is the largest ε* over the given signals (every joint shares one ε so the
  filters are the same for all), clamped to ``[4 h, 20 ms]``. Below about 4 h
  the chain passes enough of the sample-rate content of the hold between samples
  that exact discretization of differently held signals (zero-order-held torque,
  linearly interpolated angles) is no longer consistent: the regression is
  biased by 1e-4 at ε = 2 h and by less than 2e-5 at 4 h (measured on noise-free
  simulated logs). Above 20 ms the chain would filter away the joint resonances
  that carry most of the information about E.

What the hold mismatch leaves at the chosen ε is not bounded here but measured on each
log: every relation is fitted at 2ε too, and the move of E, beyond its noise, is part
of E's σ (:class:`hgcli.identify.result.EpsilonCheck`, docs/identification.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.observer.chain import Chain, Realization
from hgcli.observer.gains import ChainGains
from hgcli.signals import FloatArray

EPSILON_MAX_S = 0.02
EPSILON_MIN_STEPS = 4.0
PILOT_EPSILON_STEPS = 10.0


@dataclass(frozen=True)
class EpsilonChoice:
    """The chosen ε [s] and the quantities the rule used (per signal column)."""

    epsilon_s: float
    noise_rad: tuple[float, ...]  # δ per signal
    bound: tuple[float, ...]  # Φ̄ per signal [rad/s³]
    unclamped_s: tuple[float, ...]  # ε* per signal


def noise_level(y: FloatArray) -> FloatArray:
    """Noise σ per column of ``y`` (T, N) from its fourth difference."""
    d4 = np.diff(y, n=4, axis=0)
    return np.asarray(np.sqrt(np.mean(d4**2, axis=0) / 70.0))


def choose_epsilon(y: FloatArray, step_s: float, gains: ChainGains) -> EpsilonChoice:
    """ε [s] for a third-order chain differentiating the columns of ``y`` twice."""
    order, k = gains.order, gains.order - 1
    low = EPSILON_MIN_STEPS * step_s
    pilot = Chain(gains, PILOT_EPSILON_STEPS * step_s, step_s, realization=Realization.FILTER)
    top = pilot(y)[-1]  # the (n-1)-th derivative, filtered
    nth = np.gradient(top, step_s, axis=0)
    bound = np.percentile(np.abs(nth), 99.0, axis=0)
    scale = np.max(np.abs(y), axis=0)
    delta = np.maximum(noise_level(y), 1e-15 * np.maximum(scale, 1.0))
    with np.errstate(divide="ignore"):
        best = (k * delta / ((order - k) * bound)) ** (1.0 / order)
    best = np.where(np.isfinite(best), best, low)
    epsilon = float(np.clip(best.max(), low, max(EPSILON_MAX_S, low)))
    return EpsilonChoice(
        epsilon, tuple(map(float, delta)), tuple(map(float, bound)), tuple(map(float, best))
    )
