"""The catalog spring's regressors (hgcli.identify.catalog) against the simulator's law."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from hgcli.identify.catalog import (
    Corners,
    basis,
    catalog_torques,
    corner_steps,
    descend,
    reach,
    search_corners,
)
from hgcli.sim.spring import CatalogSpring, SegmentLaw

SPRING = CatalogSpring(k1=(550.0,), k2=(850.0,), t1_nm=(8.0,), t2_nm=(25.0,), hysteresis_nm=(0.0,))
LAW = SegmentLaw.of(SPRING, (1000.0,))
TRUE = Corners(*(float(c[0]) for c in LAW.corners_rad))
K = np.array([550.0, 850.0, 1000.0])


def test_the_basis_is_the_simulators_spring() -> None:
    # Two implementations, one for simulating and one for identifying, of one catalog.
    q = np.linspace(-3 * TRUE.phi2_rad, 3 * TRUE.phi2_rad, 4001)
    assert basis(q, TRUE) @ K == pytest.approx(LAW.elastic(q[:, None])[:, 0], abs=1e-12)


def test_the_corner_steps_are_the_springs_derivatives_in_its_corners() -> None:
    q = np.linspace(-3 * TRUE.phi2_rad, 3 * TRUE.phi2_rad, 4001)
    h = 1e-7
    for k, scale in ((0, K[0] - K[1]), (1, K[1] - K[2])):
        phis = [TRUE.phi1_rad, TRUE.phi2_rad]
        up, down = list(phis), list(phis)
        up[k] += h
        down[k] -= h
        numeric = (basis(q, Corners(*up)) @ K - basis(q, Corners(*down)) @ K) / (2 * h)
        away = np.abs(np.abs(q) - phis[k]) > 2 * h
        assert numeric[away] == pytest.approx(scale * corner_steps(q, TRUE)[away, k], abs=1e-6)


def _static_fit(seed: int) -> tuple[np.ndarray, np.ndarray, Corners]:
    """A sweep of deflections at several amplitudes and the spring's torque with 1 %
    white noise; the corners searched, then (K, c1, c2) and their covariance."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 3000)
    q = 3 * TRUE.phi2_rad * np.sin(2 * np.pi * 3 * t) * (0.3 + 0.7 * t) + 1e-5 * rng.normal(
        size=t.size
    )
    torque = LAW.elastic(q[:, None])[:, 0] + 0.01 * 25.0 * rng.normal(size=t.size)

    def residual(corners: Corners) -> float:
        x = basis(q, corners)
        return float(np.sum((torque - x @ np.linalg.lstsq(x, torque, rcond=None)[0]) ** 2))

    corners = search_corners(q, residual)
    x = np.column_stack([basis(q, corners), corner_steps(q, corners)])
    coef, *_ = np.linalg.lstsq(x, torque, rcond=None)
    sigma2 = np.sum((torque - x @ coef) ** 2) / (q.size - x.shape[1])
    return coef, sigma2 * np.linalg.inv(x.T @ x), corners


def test_the_corners_and_their_torques_are_found_with_a_calibrated_sigma() -> None:
    # 40 noisy sweeps: K1..K3 and T1, T2 (after the corners' Gauss-Newton step) within
    # 1 % and 2 %, and their σ calibrated: RMS z within 0.75-1.3 each.
    z: dict[str, list[float]] = {name: [] for name in ("K1", "K2", "K3", "T1", "T2")}
    for seed in range(40):
        coef, cov, corners = _static_fit(seed)
        torques = catalog_torques(corners, coef, cov)
        assert coef[:3] == pytest.approx(K, rel=0.01)
        assert (torques.t1_nm, torques.t2_nm) == pytest.approx((8.0, 25.0), rel=0.02)
        for k, name in enumerate(("K1", "K2", "K3")):
            z[name].append((coef[k] - K[k]) / np.sqrt(cov[k, k]))
        z["T1"].append((torques.t1_nm - 8.0) / torques.t1_std_nm)
        z["T2"].append((torques.t2_nm - 25.0) / torques.t2_std_nm)
    for name, values in z.items():
        rms = float(np.sqrt(np.mean(np.square(values))))
        assert 0.75 <= rms <= 1.3, (name, rms)


def test_reach_says_which_segments_the_log_covered() -> None:
    q = np.linspace(-TRUE.phi2_rad * 0.9, TRUE.phi2_rad * 0.9, 1001)  # never beyond T2
    below, between, above = reach(q, TRUE)
    assert above == 0.0
    assert below + between + above == pytest.approx(1.0)
    assert below > 0
    assert between > 0
    with pytest.raises(ValueError, match="0 < φ1 < φ2"):
        Corners(2e-3, 1e-3)


def test_a_search_ends_where_the_residual_is_resolved_no_finer_than_its_rounding() -> None:
    """A residual whose value jitters by 1 % of its minimum from one point to the next
    (a nearly noise-free log's normal equations): no simplex meets the values' precision,
    and the search still ends near the minimum, not at each run's iteration limit."""
    target = np.array([0.3, -0.2, 0.1])
    minimum = 2.6e-6
    evaluated: list[float] = []

    def residual(x: np.ndarray) -> float:
        jitter = (zlib.crc32(np.asarray(x).tobytes()) % 1000) / 1000  # the same at the same x
        value = minimum * (1.0 + 0.01 * jitter) + float(np.sum((x - target) ** 2))
        evaluated.append(value)
        return value

    x, best = descend(residual, np.zeros(3), np.full(3, 0.1), 1e-3, 10_000, 400)
    assert np.max(np.abs(x - target)) < 1e-3
    assert best < 1.02 * minimum
    assert len(evaluated) < 1000  # 4 runs to their limit of 400 iterations take ~6000
