"""The spring's characteristic measured without a spring model: torque against deflection.

The motor side's relation (paper (2a), every term through the same filter G; docs/math.md
§4) gives the spring's torque from everything but the spring:

    τ_s = J s²Gθ + b sGθ + f G sgn(θ̂̇) − G u(t − τ_d)    [N·m],

with the fitted J, b, f and delay. Binned by the deflection G q_e − c [rad] (c: the
fitted zero), separately where it grows (loading, sG q_e > 0) and where it shrinks
(unloading): a hysteresis loop shows as the gap between the branches, a harmonic drive's
segments as the slope changing along them, and the fitted law (without its internal
friction) is given at the same deflections to lay over them. Each bin's band is the
spread [N·m] of its samples' torque, not the σ of its mean: what a plot should show.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hgcli.identify.catalog import Corners, basis
from hgcli.identify.result import JointEstimate
from hgcli.identify.settings import Spring
from hgcli.identify.unknowns import Unknown
from hgcli.signals import BoolArray, FloatArray

CURVE_BINS = 24  # over the deflection's 1st to 99th percentile
CURVE_RANGE = (1.0, 99.0)
CURVE_MIN_SAMPLES = 10  # a branch's bin with fewer gets no value (None)


@dataclass(frozen=True)
class SpringCurve:
    """The binned torque–deflection characteristic of one joint (module docstring)."""

    deflection_rad: tuple[float, ...]  # bin centres [rad], about the fitted zero
    loading_nm: tuple[float | None, ...]  # mean torque where the deflection grows [N·m]
    loading_spread_nm: tuple[float | None, ...]  # its samples' standard deviation [N·m]
    unloading_nm: tuple[float | None, ...]  # ... where the deflection shrinks
    unloading_spread_nm: tuple[float | None, ...]
    fitted_nm: tuple[float, ...]  # the fitted spring law at the centres [N·m]
    samples: tuple[int, ...]  # per bin, both branches together


def measured_curve(
    deflection_rad: FloatArray,
    rate_rad_s: FloatArray,
    torque_nm: FloatArray,
    law: Callable[[FloatArray], FloatArray],
) -> SpringCurve | None:
    """The curve of samples (G q_e − c, sG q_e, τ_s), each (T,); ``law``: the fitted spring
    torque of a deflection [rad → N·m]. None where the deflection does not vary."""
    q, rate, tau = (np.asarray(v, dtype=float).ravel() for v in (deflection_rad, rate_rad_s,
                                                                   torque_nm))  # fmt: skip
    finite = np.isfinite(q) & np.isfinite(rate) & np.isfinite(tau)
    q, rate, tau = q[finite], rate[finite], tau[finite]
    if q.size < CURVE_MIN_SAMPLES:
        return None
    low, high = np.percentile(q, CURVE_RANGE)
    if not high > low:
        return None
    edges = np.linspace(low, high, CURVE_BINS + 1)
    inside = (q >= low) & (q <= high)
    which = np.clip(np.digitize(q[inside], edges) - 1, 0, CURVE_BINS - 1)
    tau, rate = tau[inside], rate[inside]
    centres = 0.5 * (edges[:-1] + edges[1:])

    def branch(keep: BoolArray) -> tuple[tuple[float | None, ...], tuple[float | None, ...]]:
        """Per bin the mean and standard deviation of the samples ``keep`` selects (one
        pass of sums, not a mask per bin)."""
        count = np.bincount(which[keep], minlength=CURVE_BINS)
        total = np.bincount(which[keep], tau[keep], minlength=CURVE_BINS)
        squares = np.bincount(which[keep], tau[keep] ** 2, minlength=CURVE_BINS)
        enough = count >= CURVE_MIN_SAMPLES
        mean = total / np.maximum(count, 1)
        spread = np.sqrt(np.maximum(squares / np.maximum(count, 1) - mean**2, 0.0))
        pick = list(zip(mean, spread, enough, strict=True))
        return (tuple(float(m) if e else None for m, _, e in pick),
                tuple(float(v) if e else None for _, v, e in pick))  # fmt: skip

    loading, loading_spread = branch(rate > 0)
    unloading, unloading_spread = branch(rate < 0)
    counts = np.bincount(which, minlength=CURVE_BINS)
    return SpringCurve(
        tuple(float(c) for c in centres), loading, loading_spread, unloading,
        unloading_spread, tuple(float(v) for v in law(centres)),
        tuple(int(c) for c in counts),
    )  # fmt: skip


def fitted_law(estimate: JointEstimate, spring: Spring) -> Callable[[FloatArray], FloatArray]:
    """The spring torque [N·m] of a deflection [rad] that ``estimate`` fitted with the law
    ``spring``, without its internal friction (zero where E was not identified)."""
    e = estimate.stiffness or 0.0
    if spring is Spring.CUBIC:
        k3 = estimate.value(Unknown.CUBIC_STIFFNESS) or 0.0
        return lambda q: np.asarray(e * q + k3 * q**3)
    if spring is Spring.CATALOG:
        k1, k2 = (estimate.value(u) for u in (Unknown.CATALOG_K1, Unknown.CATALOG_K2))
        t1, t2 = (estimate.value(u) for u in (Unknown.CATALOG_T1, Unknown.CATALOG_T2))
        if k1 and k2 and t1 and t2 and 0.0 < t1 < t2:
            corners = Corners(t1 / k1, t1 / k1 + (t2 - t1) / k2)
            stiffness = np.array([k1, k2, e])
            return lambda q: np.asarray(basis(q, corners) @ stiffness)
    return lambda q: np.asarray(e * q)
