"""Whether the logged torque was held between samples or sampled, from the log itself.

A digital drive holds its torque *command* until the next one (zero-order hold, ZOH);
a *measurement* — a drive's measured current, a joint torque sensor — is a sample of a
continuous torque, best taken as linear between samples (first-order hold, FOH). Over
the band the observer passes, the two differ by half a sample of delay and by the
amplitude factor sinc(ωh/2), 1 − (ωh)²/24: 0.3 % at the chain's bandwidth at ε = 4h,
below what torque noise lets a fit see (measured on 15-s 2-link logs with 1 % torque
noise: the motor-side residual RMS of the two fits differs by 0.1 %, in either
direction, whichever the truth). What the log does show is the delay: fitted as if held,
a sampled torque acts h/2 *before* it is logged, which no drive's command can do.

So, with the torque fitted as held, the delay of the joints together (their estimates
weighted by 1/σ²) decides: below −h/4 — nearer the −h/2 of a sample without delay than
the 0 of a command without one — the torque is taken as sampled and fitted again with
FOH; otherwise as held. The decision is *clear* when that delay is 3σ from −h/4. What no
log can tell apart: a sampled torque logged more than h/4 late reads as a held one with
h/2 less delay.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from hgcli.identify.result import JointEstimate
from hgcli.identify.unknowns import Unknown
from hgcli.observer.modes import Hold

DECISION_SIGMAS = 3.0


@dataclass(frozen=True)
class HoldDecision:
    """The hold the torque is filtered with, and one line on why."""

    hold: Hold
    basis: str  # says "not clear at this noise" where the delay is within 3σ of −h/4


def decided(held: Sequence[JointEstimate], step_s: float) -> HoldDecision:
    """The hold from the motor-side estimates ``held`` fitted with a zero-order hold."""
    delays = [(q.value, q.std) for e in held
              if (q := e.get(Unknown.TORQUE_DELAY)) is not None and q.std
              and math.isfinite(q.value) and math.isfinite(q.std)]  # fmt: skip
    if not delays:
        return HoldDecision(Hold.ZOH, "held (no joint's delay was estimated to test it)")
    weights = [1.0 / s**2 for _, s in delays]
    delay = sum(w * d for w, (d, _) in zip(weights, delays, strict=True)) / sum(weights)
    std = 1.0 / math.sqrt(sum(weights))
    clear = abs(delay + step_s / 4) > DECISION_SIGMAS * std
    how = "from the log" if clear else "from the log, not clear at this noise"
    shown = f"{delay * 1e3:+.3f} ± {std * 1e3:.3f} ms"
    if delay < -step_s / 4:
        why = f"{how}: taken as held it would act {shown} after its stamp, before it is logged"
        return HoldDecision(Hold.FOH, f"sampled ({why})")
    sample = f"a sample would show {-step_s / 2 * 1e3:.3f} ms"
    return HoldDecision(Hold.ZOH, f"held ({how}: it acts {shown} after its stamp; {sample})")
