"""The deflection zero offset: when it is applied, in one place for every relation.

Encoders not zeroed together make the measured deflection q_e,m = q − θ the true one
plus a constant c per joint [rad]. In every relation that uses q_e, E q_e,m = E q_e + E c:
a constant column carries E c. Each relation first fits with that column; the offset
is *applied* (the column kept, and q_e corrected by it before the nonlinear uses of
q_e: the pointwise inverses, the cubic spring, the review) only when it is both

- significant: ``OFFSET_SIGNIFICANCE`` = 5 σ from zero (not 3: on logs without an
  offset the motor side's constant was up to 4.0σ from zero even on ideal, noise-free
  logs, 48 intervals, mean z −0.66: it also holds the relation's own mean mismatch,
  which σ does not cover), and
- above the deflection's noise floor (its per-sample noise): an offset the encoders
  cannot resolve from their own quantization is not a zero offset anyone can correct.

Otherwise the relation is refitted without the column, as for the clock offset: a free
constant costs E the information in the mean deflection (a gravity-loaded joint's mean
deflection pins E), and on logs without an offset its estimate is the model's own mean
mismatch (seen at 5.8σ, 0.6 of the noise floor, on the shipped fixture). An offset that
small is below what the data resolve from that mismatch, yet on a stiff joint it still
moves E (3 µrad moved a 1500 N·m/rad joint's E by 0.1%): so where it is not applied,
E's σ is widened in quadrature by the difference between the fits with and without the
constant (:func:`pull`): beyond the 95 % band of what noise alone moves it by
(``SPREAD_SIGMAS`` = 2 σ of the difference, from both fits' scores: the two fits share
every sample, so most of a noisy log's difference is noise, and counting it widened the
1-link motor side's σ 1.7-fold, RMS z 0.59), and as a rectangular distribution of that
half-width (σ = half-width/√3): the offset lies anywhere between none and what the fit
with the constant says, and where there is none (every simulated log without offsets)
that fit's constant is the model's mean mismatch. Each relation takes the difference
of E as it reports it: the link side of its ε-extrapolated E with the hold error taken
out (:func:`hgcli.identify.link_side._spread`), since at ε alone the constant held the
relation's ε² error and made gravity-loaded joints' σ 5-20 times their error (3-link
arms, acceptance noise; before the link side's torque carried G's commutator, which
removed most of that error, but not the hold error's part). The offset is reported
with its σ either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hgcli.identify.covariance import beyond_noise
from hgcli.signals import FloatArray

OFFSET_SIGNIFICANCE = 5.0  # |c| / σ above which an offset is applied ...
# ... and above the deflection noise floor (hgcli.identify.regression.deflection_noise)
SPREAD_SIGMAS = 2.0  # E's move with the constant counts beyond this many σ of its noise


def pull(difference: float, noise_std: float) -> float:
    """The σ [E's unit] an unapplied offset adds to E: the ``difference`` of the fits with
    and without the constant beyond ``SPREAD_SIGMAS`` of its noise, over √3 (module
    docstring)."""
    return beyond_noise(difference, noise_std, SPREAD_SIGMAS) / math.sqrt(3.0)


def detected(value_rad: float, std_rad: float, floor_rad: float) -> bool:
    """Whether an estimated offset is applied (module docstring)."""
    return bool(abs(value_rad) > OFFSET_SIGNIFICANCE * std_rad and abs(value_rad) > floor_rad)


@dataclass(frozen=True)
class DeflectionOffsets:
    """Per joint: a first estimate of c [rad], its σ and the deflection noise floor."""

    value_rad: FloatArray
    std_rad: FloatArray
    floor_rad: FloatArray

    @staticmethod
    def none(floor_rad: FloatArray) -> DeflectionOffsets:
        """No first estimate (no motor torque): every relation tests its own."""
        zeros = np.zeros_like(floor_rad)
        return DeflectionOffsets(zeros, np.full_like(floor_rad, np.inf), floor_rad)

    @property
    def detected(self) -> NDArray[np.bool_]:
        values = zip(self.value_rad, self.std_rad, self.floor_rad, strict=True)
        return np.array([detected(v, s, f) for v, s, f in values], dtype=bool)

    @property
    def applied_rad(self) -> FloatArray:
        """What the signals are corrected by: the detected offsets, 0 elsewhere."""
        return np.where(self.detected, self.value_rad, 0.0)
