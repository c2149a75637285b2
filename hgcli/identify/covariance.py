"""Least squares with an autocorrelation-consistent covariance (docs/math.md §4).

For ``y = X β + e`` the estimate ``β̂ = (XᵀX)⁻¹ Xᵀ y`` has covariance

    Cov(β̂) = (XᵀX)⁻¹ S (XᵀX)⁻¹,   S = 2π f_g(0),   g_t = x_t e_t,

where ``f_g(0)`` is the spectral density at zero frequency of the scores g (the
long-run covariance ``Σ_l E[g_t g_{t-l}ᵀ]``). Residuals of filtered signals are
correlated over many samples, so the textbook ``σ² (XᵀX)⁻¹`` (which assumes
white residuals) is far too small.

S is estimated from the periodogram of the scores averaged over the K lowest
non-zero Fourier frequencies (the Daniell estimator), with K covering a fixed
band (``BAND_HZ``): the scores' spectrum is flat there because the residual is
broadband up to the chain's bandwidth 1/ε ≫ 1 Hz. Each element of the estimate
then has about 2K degrees of freedom, so intervals use Student's t with 2K - p.
Measured on simulated logs this is calibrated where the Bartlett (Newey-West)
kernel with Andrews' bandwidth understates σ by 10-20% at ε ≥ 5 ms, because
the filtered residual's autocorrelation has long negative lobes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

from hgcli.signals import FloatArray

BAND_HZ = 1.0
MIN_FREQUENCIES = 8
FREQUENCIES_PER_COEFFICIENT = 3
# Scores are summed over blocks before their periodogram, this many blocks or more to a
# period of the band's highest frequency (20 ms blocks for the 1 Hz band of a long log):
# there the block sum's gain sinc(π/50) is 0.9993 (score_spectrum).
BLOCKS_PER_PERIOD = 50


@dataclass(frozen=True)
class Fit:
    """Result of :func:`fit`: coefficients, covariance and diagnostics."""

    coef: FloatArray
    cov: FloatArray  # autocorrelation-consistent
    cov_textbook: FloatArray  # σ² (XᵀX)⁻¹, for comparison only
    condition: float  # of the column-normalized X
    dof: int  # degrees of freedom of the covariance estimate
    residual_ss: float  # Σ e² of the residual [target unit²]
    rows: int
    target_ss: float  # Σ (y − ȳ)² of the target
    # Φ (K, p), complex: each coefficient's share of the block-summed scores' transform at
    # the K frequencies, in its unit, so Cov = Re(Φᴴ Φ) / K. Fits over the same rows and
    # blocks at the same K combine: the σ of a linear combination of their coefficients
    # is :func:`combined_std` (how the ε check and the offset spread tell noise from bias).
    influence: FloatArray
    residual: FloatArray | None = None  # the residual samples, where formed

    @property
    def frequencies(self) -> int:
        """K, the frequencies the covariance averages over."""
        return int(self.influence.shape[0])

    @property
    def std(self) -> FloatArray:
        return np.asarray(np.sqrt(np.maximum(np.diag(self.cov), 0.0)))

    @property
    def residual_rms(self) -> float:
        return float(np.sqrt(self.residual_ss / max(self.rows, 1)))

    @property
    def r_squared(self) -> float:
        """Share of the target's variance the fit explains."""
        return 1.0 - self.residual_ss / max(self.target_ss, 1e-300)

    def residual_correlation(self, lag: int) -> float:
        """Autocorrelation of the residual at ``lag`` rows: near 0 for (filtered) noise
        once ``lag`` outlasts the filter's memory, near 1 for a model error that follows
        the motion."""
        if self.residual is None:
            raise ValueError("the fit did not form its residual")
        r = self.residual - self.residual.mean()
        if lag <= 0 or lag >= r.size:
            return float("nan")
        return float(r[lag:] @ r[:-lag] / max(float(r @ r), 1e-300))

    def half_width(self, level: float = 0.95) -> FloatArray:
        """Half-width of the two-sided ``level`` confidence interval of each coefficient."""
        return np.asarray(t_quantile(0.5 + level / 2.0, self.dof) * self.std)


def combined_std(terms: Sequence[tuple[Fit, float]], coefficient: int | FloatArray = 0) -> float:
    """σ of Σ w β̂[coefficient] over ``terms`` (fit, w): fits of the same rows, blocked
    alike and at the same K, so their scores' transforms add frequency by frequency;
    ``coefficient`` an index, or weights of a combination of the coefficients."""
    first = terms[0][0]
    total = np.zeros(first.frequencies, dtype=complex)
    for fitted, weight in terms:
        if fitted.frequencies != first.frequencies:
            raise ValueError("fits to combine need their influence at the same frequencies")
        if isinstance(coefficient, int):
            total += weight * fitted.influence[:, coefficient]
        else:
            total += weight * (fitted.influence @ coefficient)
    return float(np.sqrt(np.sum(np.abs(total) ** 2) / max(first.frequencies, 1)))


def at_one_k(fits: Sequence[Fit], again: Callable[[int], Sequence[Fit]]) -> Sequence[Fit]:
    """``fits`` at one K, as :func:`combined_std` needs them: themselves where they share
    it (K depends on the coefficients only for short logs), else ``again`` (the fits made
    again at a given K) at the largest."""
    k = max(f.frequencies for f in fits)
    return fits if all(f.frequencies == k for f in fits) else again(k)


def beyond_noise(difference: float, noise_std: float, sigmas: float = 1.0) -> float:
    """The part of a difference between two estimates that its noise does not explain:
    √max(0, d² − (k σ_d)²). With k = 1 its square estimates the bias² without bias
    (E[d²] = bias² + σ_d²), cut at 0; under noise alone E[d² − σ_d²]⁺ is 0.48 σ_d². With
    k = 2, what lies beyond the 95 % band of the noise: 0.08 σ_d² under noise alone."""
    return math.sqrt(max(difference**2 - (sigmas * noise_std) ** 2, 0.0))


def t_quantile(probability: float, dof: float) -> float:
    """Student's t quantile (``scipy.stats.t.ppf``, from scipy.special: importing
    scipy.stats costs 1.1 s, a third of a one-minute log's identification)."""
    return float(special.stdtrit(dof, probability))


def frequencies_for(samples: int, step_s: float, coefficients: int = 1, at_least: int = 0) -> int:
    """How many Fourier frequencies S is averaged over: those covering ``BAND_HZ``, and
    at least ``FREQUENCIES_PER_COEFFICIENT`` per coefficient (and ``at_least``: fits to
    be combined by :func:`combined_std` share one K), at most a quarter of the samples.

    The p×p matrix S is estimated from 2K real degrees of freedom; with K near p it is
    nearly singular in some direction and the σ's tails are heavy (measured on 8-s
    logs, 5 coefficients, 80 intervals: K = 8 gave a largest |z| of 5.4, K = 15 of
    3.6, RMS z 1.27 and 1.17). The scores' spectrum stays flat well beyond 1 Hz (the
    residual is broadband up to 1/ε), so widening the band for short logs is safe.
    """
    k = round(BAND_HZ * samples * step_s)
    k = max(k, MIN_FREQUENCIES, FREQUENCIES_PER_COEFFICIENT * coefficients, at_least)
    return int(min(k, samples // 4))


FFT_RADICES = (2, 3, 5, 7, 11)  # pocketfft's fast factors
FAST_LENGTH_FROM = 8192  # shorter transforms are fast whatever their factors


def fast_length(n: int) -> int:
    """The largest length ≤ ``n`` whose prime factors are all in FFT_RADICES.

    A block count with a large prime factor makes the FFT 8x slower (measured: 59 881 =
    233 × 257 blocks took 2.2 ms per series, 60 000 took 0.26 ms); the 11-smooth numbers
    near 60 000 are under 0.5% apart, so at most that share of the scores is left out.
    Below FAST_LENGTH_FROM, ``n`` itself (short logs keep every score).
    """
    if n < FAST_LENGTH_FROM:
        return n
    for m in range(n, 0, -1):
        rest = m
        for radix in FFT_RADICES:
            while rest % radix == 0:
                rest //= radix
        if rest == 1:
            return m
    return n


def blocking(rows: int, frequencies: int) -> tuple[int, int]:
    """(block length [rows], blocks) of :func:`score_spectrum` for ``rows`` scores at the
    ``frequencies`` lowest: :data:`BLOCKS_PER_PERIOD` blocks or more to a period of the
    highest (whose period is ``rows / frequencies`` rows), a fast FFT length of them."""
    block = max(1, rows // (BLOCKS_PER_PERIOD * frequencies))
    return block, fast_length(rows // block)


def score_spectrum(
    scores: FloatArray, frequencies: int, block: int = 1, blocks: int | None = None
) -> FloatArray:
    """The scores' transform at the ``frequencies`` lowest non-zero frequencies, (K, p)
    complex: S of the module docstring is Re(ΦᴴΦ)/K of it, the mean periodogram.

    Only the lowest frequencies are needed, so the scores are first summed over blocks of
    ``block`` consecutive samples (:func:`blocking`): at frequency ω the block sum is the
    samples' DFT times a common phase and sinc(ωL/2), above 0.9993 up to the highest
    frequency for blocks of 1/50 of its period (20 ms for 1 Hz; of a score's broadband
    part, aliasing returns what the sinc takes). The FFT then runs on 1/block of the
    rows (measured: a 10-minute 1 kHz fit went from 0.1-0.75 s, depending on how the
    length factors, to 0.01 s at 10 ms blocks; the block products of the pools'
    statistics, :mod:`hgcli.identify.moments`, took 2.4 times as long at 10 ms as at 20).
    Only the first ``blocks`` blocks enter (default: every whole block; :func:`blocking`
    leaves out the few that make the FFT length slow).
    """
    count = scores.shape[0] // block if blocks is None else blocks
    scores = scores[: count * block]
    if block > 1:
        scores = scores.reshape(-1, block, scores.shape[1]).sum(axis=1)
    return np.asarray(np.fft.rfft(scores, axis=0)[1 : frequencies + 1])


def sandwich(
    coef_s: FloatArray,
    scale: FloatArray,
    gram_inv: FloatArray,
    spectrum: FloatArray,
    condition: float,
    residual_ss: float,
    rows: int,
    target_ss: float,
    residual: FloatArray | None = None,
    bread: FloatArray | None = None,
) -> Fit:
    """The :class:`Fit` of unit-scaled columns (``coef_s``, (XᵀX)⁻¹ ``gram_inv`` and the
    scores' transform ``spectrum`` (K, p) of X / ``scale``, :func:`score_spectrum`):
    coefficients, both covariances and the influence back in their units.

    An instrumental-variables fit (:meth:`hgcli.identify.moments.Pool.fit`) gives its
    ``bread`` (WᵀX)⁻¹ (W the instruments) and the scores of W; ``gram_inv`` is then
    (WᵀX)⁻¹ WᵀW (XᵀW)⁻¹, the textbook covariance's shape."""
    p, frequencies = coef_s.size, spectrum.shape[0]
    bread = gram_inv if bread is None else bread
    meat = np.real(spectrum.T @ np.conj(spectrum)) / frequencies
    unscale = np.outer(1.0 / scale, 1.0 / scale)
    textbook = gram_inv * residual_ss / max(rows - p, 1)
    return Fit(
        coef=coef_s / scale,
        cov=bread @ meat @ bread.T * unscale,
        cov_textbook=textbook * unscale,
        condition=condition,
        dof=max(2 * frequencies - p, 1),
        residual_ss=residual_ss,
        rows=rows,
        target_ss=target_ss,
        residual=residual,
        influence=spectrum @ bread.T / scale,
    )


def fit(x: FloatArray, y: FloatArray, step_s: float, frequencies: int = 0) -> Fit:
    """Least squares of ``y`` on the columns of ``x`` (samples ``step_s`` apart); the
    covariance over at least ``frequencies`` frequencies (fits to combine share K)."""
    scale = np.sqrt(np.sum(x**2, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    xs = x / scale
    coef_s, *_ = np.linalg.lstsq(xs, y, rcond=None)
    residual = y - xs @ coef_s
    singular = np.linalg.svd(xs, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    gram_inv = np.linalg.pinv(xs.T @ xs)
    frequencies = frequencies_for(x.shape[0], step_s, x.shape[1], frequencies)
    block, blocks = blocking(x.shape[0], frequencies)
    spectrum = score_spectrum(xs * residual[:, None], frequencies, block, blocks)
    centred = y - y.mean()
    return sandwich(np.asarray(coef_s, dtype=float), scale, gram_inv, spectrum, condition,
                    float(residual @ residual), x.shape[0], float(centred @ centred),
                    residual)  # fmt: skip
