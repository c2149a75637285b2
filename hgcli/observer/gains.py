"""Observer gains from Hurwitz polynomials (paper §3 eq. (5), §4 eq. (25)).

A chain of order n has gains ``k_1..k_n`` with characteristic polynomial

    p(λ) = λⁿ + k_1 λⁿ⁻¹ + ... + k_n,

which must be Hurwitz. With the high gain ε the observer's poles are the roots of
``p`` divided by ε. The default puts every root at -1 (all observer poles at
``-1/ε``): ``(k_1, k_2) = (2, 1)`` and ``(k_1, k_2, k_3) = (3, 3, 1)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hgcli.errors import UsageError


@dataclass(frozen=True)
class ChainGains:
    """Gains of one chain and the normalized poles (roots of p) they come from."""

    poles: tuple[complex, ...]
    gains: tuple[float, ...]

    @property
    def order(self) -> int:
        return len(self.gains)


def gains_from_poles(poles: Sequence[complex]) -> ChainGains:
    """Coefficients ``k_1..k_n`` of ``Π(λ - p_i)`` for normalized poles ``p_i``."""
    roots = np.asarray(poles, dtype=complex)
    if roots.size == 0:
        raise UsageError(None, "an observer chain needs at least one pole")
    if np.any(roots.real >= 0):
        raise UsageError(None, f"observer poles {list(poles)} are not all in the left half plane")
    coeffs = np.poly(roots)
    if np.max(np.abs(coeffs.imag)) > 1e-9 * np.max(np.abs(coeffs)):
        raise UsageError(None, f"observer poles {list(poles)} are not closed under conjugation")
    return ChainGains(tuple(complex(p) for p in roots), tuple(float(c) for c in coeffs.real[1:]))


def default_gains(order: int) -> ChainGains:
    """All normalized poles at -1 (observer poles at -1/ε)."""
    return gains_from_poles([-1.0] * order)
