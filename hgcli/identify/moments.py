"""Sufficient statistics of least squares over a pool of columns: refits in O(columns²).

A pool holds columns z_1..z_m over the same T rows, samples h apart. A fit names a
design X = Z A and a target y = Z c (A: m×p, c: m) by linear maps of the pool, so

    XᵀX = Aᵀ (ZᵀZ) A,   Xᵀy = Aᵀ (ZᵀZ) c,

and the scores g_t = x_t e_t of the long-run covariance (:mod:`hgcli.identify.covariance`),
block-summed and transformed at its K lowest Fourier frequencies ω_k, are linear in the
columns' block cross-products:

    F_k = Aᵀ P_k (c − A β̂),   P_k = Σ_b e^{−iω_k b} Σ_{t ∈ block b} z_t z_tᵀ,

so S = Re Σ_k F_k F_kᴴ / K. The pool keeps ZᵀZ, the column sums and P_k (per K and
block length); a refit with other columns, another target or another torque delay is
then O(K m²) instead of O(T m²). The residual Z (c − A β̂) itself is formed only for a
fit that reports it (its autocorrelation needs the samples). Measured on a 10-minute
1 kHz log: a fit of 9 columns takes 0.3 s from the samples, under 1 ms from a pool.

The result equals :func:`hgcli.identify.covariance.fit` on the same X and y up to
round-off: the coefficients come from the normal equations of the unit-scaled columns
(round-off grows with the condition number squared, against its first power for a QR;
the designs here stay below 1e4, the refusal limit is 1e6).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from hgcli.identify.covariance import BLOCK_S, Fit, frequencies_for
from hgcli.signals import FloatArray

ColumnFn = Callable[[], FloatArray]  # makes one column (T,) again when needed


class Pool:
    """Columns over the same rows and their sufficient statistics (module docstring).

    Columns are given as functions that make them (views of arrays kept elsewhere), so
    the pool stores no samples; columns added later get their cross-products with the
    ones already there.
    """

    def __init__(self, rows: int, step_s: float, columns: Mapping[str, ColumnFn]) -> None:
        self.rows = rows
        self.step_s = step_s
        self.index: dict[str, int] = {}
        self._make: list[ColumnFn] = []
        self.gram = np.zeros((0, 0))
        self.sums = np.zeros(0)
        self._spectral: dict[tuple[int, int], FloatArray] = {}  # (K, block) -> (K, m, m)
        self.add(columns)

    @property
    def size(self) -> int:
        return len(self._make)

    def unit(self, name: str) -> FloatArray:
        """The pool vector that picks column ``name``."""
        out = np.zeros(self.size)
        out[self.index[name]] = 1.0
        return out

    def has(self, name: str) -> bool:
        return name in self.index

    def _stack(self, which: range) -> FloatArray:
        return np.column_stack([self._make[k]() for k in which])

    def add(self, columns: Mapping[str, ColumnFn]) -> None:
        """Add columns: their cross-products with every column, for every cached K."""
        fresh = [n for n in columns if n not in self.index]
        if not fresh:
            return
        old, m = self.size, self.size + len(fresh)
        for name in fresh:
            self.index[name] = len(self._make)
            self._make.append(columns[name])
        everything = self._stack(range(m))
        new = everything[:, old:]
        gram = np.zeros((m, m))
        gram[:old, :old] = self.gram
        cross = everything.T @ new
        gram[:, old:] = cross
        gram[old:, :] = cross.T
        self.gram = gram
        self.sums = np.concatenate([self.sums, new.sum(axis=0)])
        for (k, block), stored in list(self._spectral.items()):
            full = np.zeros((k, m, m), dtype=complex)
            full[:, :old, :old] = stored
            part = _block_spectrum(everything, new, k, block)  # (K, m, new)
            full[:, :, old:] = part
            full[:, old:, :] = part.transpose(0, 2, 1)  # z_a z_b = z_b z_a
            self._spectral[(k, block)] = full

    def spectral(self, frequencies: int, block: int) -> FloatArray:
        """P_k of the module docstring, (K, m, m)."""
        key = (frequencies, block)
        if key not in self._spectral:
            everything = self._stack(range(self.size))
            self._spectral[key] = _block_spectrum(everything, everything, frequencies, block)
        return self._spectral[key]

    @property
    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.gram)))

    def column(self, weights: FloatArray) -> FloatArray:
        """Z w, the combination of columns ``weights`` (T,)."""
        out = np.zeros(self.rows)
        for k in np.flatnonzero(weights):
            out += weights[k] * self._make[k]()
        return out

    def solve(self, a: FloatArray, c: FloatArray) -> FloatArray:
        """Plain least-squares coefficients of y = Z c on X = Z A (no covariance)."""
        a, c = self._padded(a, c)
        gram_s, rhs_s, scale = self._scaled(a, c)
        return np.asarray(np.linalg.pinv(gram_s) @ rhs_s / scale)

    def _padded(self, a: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
        """A design made before columns were added: zero weights for those."""
        extra = self.size - a.shape[0]
        if extra == 0:
            return a, c
        return np.pad(a, ((0, extra), (0, 0))), np.pad(c, (0, extra))

    def _scaled(self, a: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        xtx = a.T @ self.gram @ a
        xty = a.T @ self.gram @ c
        scale = np.sqrt(np.maximum(np.diag(xtx), 0.0))
        scale = np.where(scale > 0, scale, 1.0)
        return xtx / np.outer(scale, scale), xty / scale, scale

    def fit(self, a: FloatArray, c: FloatArray, residual: bool = False) -> Fit:
        """:func:`hgcli.identify.covariance.fit` of y = Z c on X = Z A from the statistics;
        with ``residual`` the residual samples are formed too (else ``Fit.residual`` is
        None)."""
        a, c = self._padded(a, c)
        gram_s, rhs_s, scale = self._scaled(a, c)
        p = a.shape[1]
        eigen = np.linalg.eigvalsh(gram_s)
        condition = float(np.sqrt(eigen[-1] / eigen[0])) if eigen[0] > 0 else float("inf")
        gram_inv = np.linalg.pinv(gram_s)
        coef_s = gram_inv @ rhs_s
        a_s = a / scale
        weights = c - a_s @ coef_s  # the residual is Z @ weights
        samples = self.column(weights) if residual else None
        ss = float(samples @ samples if samples is not None else weights @ self.gram @ weights)
        frequencies = frequencies_for(self.rows, self.step_s, p)
        block = max(1, min(int(BLOCK_S / self.step_s), self.rows // (4 * frequencies)))
        spectrum = np.einsum("mp,kmn,n->kp", a_s, self.spectral(frequencies, block), weights)
        meat = np.real(spectrum.T @ np.conj(spectrum)) / frequencies
        mean = float(self.sums @ c) / self.rows
        target_ss = float(c @ self.gram @ c) - self.rows * mean**2
        unscale = np.outer(1.0 / scale, 1.0 / scale)
        textbook = gram_inv * max(ss, 0.0) / max(self.rows - p, 1)
        return Fit(
            coef=coef_s / scale,
            cov=gram_inv @ meat @ gram_inv * unscale,
            cov_textbook=textbook * unscale,
            condition=condition,
            dof=max(2 * frequencies - p, 1),
            residual_ss=max(ss, 0.0),
            rows=self.rows,
            target_ss=target_ss,
            residual=samples,
        )


def _block_spectrum(
    left: FloatArray, right: FloatArray, frequencies: int, block: int
) -> FloatArray:
    """Σ_b e^{−iω_k b} Σ_{t∈b} l_t r_tᵀ at the ``frequencies`` lowest non-zero ω_k, (K, m, q).

    The last ``T % block`` rows are left out, as in
    :func:`hgcli.identify.covariance.long_run_covariance`. The block sums are one batched
    matrix product, their transforms one FFT over the blocks (measured on 10 minutes at
    1 kHz, 9 × 9 columns: 75 ms; a loop over columns took 0.4 s).
    """
    whole = left.shape[0] // block * block
    lb = left[:whole].reshape(-1, block, left.shape[1])
    rb = right[:whole].reshape(-1, block, right.shape[1])
    products = np.matmul(lb.transpose(0, 2, 1), rb)  # (blocks, m, q)
    spectrum = np.fft.rfft(products.reshape(products.shape[0], -1), axis=0)[1 : frequencies + 1]
    return np.asarray(spectrum.reshape(frequencies, left.shape[1], right.shape[1]))
