"""Which samples a default review recording keeps: an envelope everywhere, every sample
where a reviewer looks closely.

A 10-minute 7-joint log at 1 kHz is 4.2 M samples per series; sent whole the recording
was 894 MB, more than the viewer holds comfortably. Per series the recording keeps

- the **envelope**: in each of :data:`BINS` equal stretches of the log's time, the
  samples where each column of the series is lowest and highest (so a peak drawn at a
  pixel's width stays where it was, as min/max decimation of a plot does);
- **every sample** within :data:`EVENT_WINDOW_S` of an event (a gap, dropped or lost
  samples) and within :data:`RESIDUAL_WINDOW_S` of a large torque residual (over
  :data:`LARGE_RESIDUAL` times its RMS): where the fit is questioned, nothing is left out.

A log short enough that the envelope would keep most samples anyway
(:data:`FULL_BELOW`) is kept whole; ``hgobs identify --rrd-full`` keeps every sample of
any log. Pure NumPy: knows nothing of rerun.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgcli.signals import BoolArray, FloatArray, IntArray, covered

BINS = 4000  # envelope bins over the whole log: a wide screen's pixels, with room to zoom
FULL_BELOW = 4 * BINS  # samples: a shorter log is kept whole (16 s at 1 kHz; --rrd-full says it)
EVENT_WINDOW_S = 0.5  # every sample this close to an event's start or end [s]
LARGE_RESIDUAL = 4.0  # |residual| above this × its RMS is large
RESIDUAL_WINDOW_S = 0.1  # every sample this close to a large residual [s]
ROBOT_RATE_HZ = 50.0  # the robot's joint transforms: enough for a smooth animation


def described(kept_whole: bool) -> str:
    """What a recording's series hold, for its properties."""
    if kept_whole:
        return "every sample"
    return (
        f"each series' min/max envelope in {BINS} bins of the log's time, and every sample"
        f" within {EVENT_WINDOW_S:g} s of an event and {RESIDUAL_WINDOW_S:g} s of a torque"
        f" residual over {LARGE_RESIDUAL:g} times its RMS (--rrd-full keeps every sample)"
    )


def whole(samples: int) -> bool:
    """Whether a log of ``samples`` is kept whole by default."""
    return samples < FULL_BELOW


def near(stamps_ns: IntArray, at_ns: IntArray, window_s: float) -> BoolArray:
    """The samples within ``window_s`` [s] of any of the instants ``at_ns``."""
    reach = round(window_s * 1e9)
    starts = np.searchsorted(stamps_ns, at_ns - reach, side="left")
    stops = np.searchsorted(stamps_ns, at_ns + reach, side="right")
    return covered(stamps_ns.size, starts, stops)


def large_residual(stamps_ns: IntArray, residual: FloatArray | None) -> BoolArray:
    """The samples near a large residual (module docstring); none without a residual."""
    if residual is None:
        return np.zeros(stamps_ns.size, dtype=bool)
    finite = np.isfinite(residual)
    rms = float(np.sqrt(np.mean(residual[finite] ** 2))) if finite.any() else 0.0
    spikes = finite & (np.abs(np.where(finite, residual, 0.0)) > LARGE_RESIDUAL * rms)
    return near(stamps_ns, stamps_ns[spikes], RESIDUAL_WINDOW_S)


@dataclass(frozen=True)
class Bins:
    """The envelope's :data:`BINS` equal stretches of a log's time, laid out once for every
    series of the log (they share its stamps)."""

    starts: IntArray  # each non-empty bin's first row
    ordinal: IntArray  # (T,) each row's bin among the non-empty ones

    @classmethod
    def of(cls, stamps_ns: IntArray, bins: int = BINS) -> Bins:
        """The bins of ``stamps_ns`` (sorted)."""
        span = max(int(stamps_ns[-1] - stamps_ns[0]), 1)
        which = np.minimum((stamps_ns - stamps_ns[0]) * bins // span, bins - 1)
        first = np.r_[True, which[1:] != which[:-1]]
        return cls(np.flatnonzero(first), np.cumsum(first) - 1)

    def envelope(self, values: FloatArray) -> IntArray:
        """The rows of ``values`` (T,) or (T, k) at each column's least and greatest
        finite value in each bin (the first such row of a bin), in time order."""
        return np.flatnonzero(self._marked(values))

    def rows(self, values: FloatArray, full: BoolArray) -> IntArray:
        """The rows a series ``values`` (T, k) keeps: its envelope and the ``full`` rows."""
        return np.flatnonzero(self._marked(values) | full)

    def _marked(self, values: FloatArray) -> BoolArray:
        # (a mask, not np.unique of the rows: 0.3 s less on a 10-minute 7-joint log)
        column = values.reshape(values.shape[0], -1)
        marked = np.zeros(column.shape[0], dtype=bool)
        marked[self.starts] = True
        for k in range(column.shape[1]):
            x = column[:, k]
            finite = np.isfinite(x)
            whole = bool(finite.all())  # the common case: no fill, no filter
            for fill, reduce in ((np.inf, np.minimum), (-np.inf, np.maximum)):
                filled = x if whole else np.where(finite, x, fill)
                extreme = reduce.reduceat(filled, self.starts)
                hits = np.flatnonzero(filled == extreme[self.ordinal])
                if not whole:
                    hits = hits[finite[hits]]
                # the first hit of each bin (hits and their bins ascend: no sort needed)
                bins = self.ordinal[hits]
                marked[hits[np.r_[True, bins[1:] != bins[:-1]]]] = True
        return marked


def even(stamps_ns: IntArray, rate_hz: float, full: BoolArray) -> IntArray:
    """Rows about ``rate_hz`` apart in time, and the ``full`` rows."""
    step = round(1e9 / rate_hz)
    ticks = (stamps_ns - stamps_ns[0]) // step
    first = np.flatnonzero(np.r_[True, ticks[1:] != ticks[:-1]])
    return np.unique(np.concatenate([first, np.flatnonzero(full)]))
