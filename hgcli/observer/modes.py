"""How an observer runs and how it takes a sampled signal: choices a user makes.

Pure Python (no NumPy), so ``hgobs --help`` offers them at no cost.
"""

from __future__ import annotations

from enum import Enum


class Hold(Enum):
    """How a sampled signal is taken to vary between samples."""

    ZOH = "zoh"  # constant until the next sample (a digital drive's torque command)
    FOH = "foh"  # linear between samples (a smooth, sampled measurement)


class Passes(Enum):
    """Causal (the paper's) or forward-backward (offline, zero-phase) estimation."""

    FORWARD = "forward"
    FORWARD_BACKWARD = "forward-backward"
