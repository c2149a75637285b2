"""The shapes friction laws take of a velocity, and the velocity they take it of.

The Coulomb friction's sgn(θ̇) or tanh(θ̇ / v) (the motor's, :mod:`hgcli.identify.regression`)
and the catalog spring's internal friction Fh tanh(q̇_e / v_h) (:mod:`hgcli.identify.catalog`)
are nonlinearities taken before filtering, so they need the velocity without the filter's
smoothing (:func:`unsmoothed_velocity`).
"""

from __future__ import annotations

import numpy as np

from hgcli.observer.chain import Chain
from hgcli.signals import FloatArray


def coulomb_law(velocity: FloatArray, transition_rad_s: float | FloatArray) -> FloatArray:
    """The Coulomb friction's shape: sgn(θ̇), or tanh(θ̇ / v) with a transition velocity
    v > 0 [rad/s] (real friction, and most simulators', passes zero smoothly); ``v`` one,
    or one per column of ``velocity``."""
    v = np.asarray(transition_rad_s, dtype=float)
    smooth = np.tanh(velocity / np.where(v > 0, v, 1.0))
    return np.asarray(np.where(v > 0, smooth, np.sign(velocity)))


def unsmoothed_velocity(motor: FloatArray, chain: Chain) -> FloatArray:
    """The motor velocity [rad/s] with the filter's smoothing removed to order ε², for
    the sign of the Coulomb friction.

    The filter bank's gain is |G(jω)|² ≈ 1 − c ε² ω² (c from the chain's gains), so its
    velocity reads v + c ε² v̈: a zero crossing moves by c ε² v̈ / v̇, and a sign taken
    from it puts the friction's step there, an error that grows as ε² (the 1-link
    delay erred −0.020, −0.032, −0.051, −0.116 ms at ε = 3, 4, 6, 8 ms). The relation
    itself stays linear in the filtered terms; only the sign, a nonlinearity taken
    before filtering, needs the unsmoothed velocity. v̈ is the acceleration's
    derivative by central differences (it is smooth after the filter).
    """
    k = chain.gains.gains
    c = (k[-2] / k[-1]) ** 2 - (2.0 * k[-3] / k[-1] if len(k) > 2 else 0.0)
    jerk = np.gradient(motor[2], chain.step_s, axis=0)
    return np.asarray(motor[1] - c * chain.epsilon_s**2 * jerk)
