"""The review recording's decimation (hgcli.review.decimate) on arrays with known extremes."""

from __future__ import annotations

import numpy as np

from hgcli.review import decimate


def test_the_envelope_keeps_each_bins_extremes_of_each_column_and_nothing_twice() -> None:
    rng = np.random.default_rng(0)
    stamps = np.arange(100_000, dtype=np.int64) * 1_000_000  # 100 s at 1 kHz
    values = rng.normal(size=(stamps.size, 2))
    values[12_345, 0], values[67_890, 1] = 50.0, -50.0  # one spike in each column
    values[500:900, 1] = np.nan  # a stretch without data
    rows = decimate.Bins.of(stamps, bins=1000).envelope(values)
    assert np.array_equal(rows, np.unique(rows))  # sorted, once each
    assert {12_345, 67_890} <= set(rows.tolist())
    assert rows.size <= 1000 * (1 + 2 * 2)  # each bin's first row, and a min and a max each
    which = stamps * 1000 // (stamps[-1] - stamps[0])
    for b in (0, 7, 500, 999):
        inside = np.flatnonzero(np.minimum(which, 999) == b)
        for k in range(2):
            column = values[inside, k]
            if np.isfinite(column).any():
                for pick in (np.nanargmin, np.nanargmax):
                    assert inside[pick(column)] in rows, (b, k)


def test_windows_about_instants_and_large_residuals() -> None:
    stamps = np.arange(10_000, dtype=np.int64) * 1_000_000  # 10 s
    near = decimate.near(stamps, np.array([2_000_000_000]), 0.1)
    assert np.flatnonzero(near).tolist() == list(range(1900, 2101))
    residual = np.zeros(stamps.size)
    residual[::2] = 1.0
    residual[7_000] = 40.0
    spikes = decimate.large_residual(stamps, residual)
    assert np.flatnonzero(spikes).tolist() == list(range(6900, 7101))
    assert not decimate.large_residual(stamps, None).any()
    even = decimate.even(stamps, 50.0, near)
    assert set(range(1900, 2101)) <= set(even.tolist())
    assert np.all(np.diff(stamps[np.setdiff1d(even, np.flatnonzero(near))]) >= 20_000_000)
