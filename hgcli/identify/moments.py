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
1 kHz log: a fit of 9 columns takes 0.3 s from the samples, about 1 ms from a pool once its
statistics are there.

The result equals :func:`hgcli.identify.covariance.fit` on the same X and y up to
round-off: the coefficients come from the normal equations of the unit-scaled columns
(round-off grows with the condition number squared, against its first power for a QR;
the designs here stay below 1e4, the refusal limit is 1e6).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hgcli.identify.covariance import Fit, blocking, frequencies_for, sandwich
from hgcli.signals import FloatArray
from hgcli.util.threads import mapped

ColumnFn = Callable[[], FloatArray]  # makes one column (T,) again when needed
SPECTRUM_COLUMNS = 4  # new columns whose block spectra are formed together


class Pool:
    """Columns over the same rows and their sufficient statistics (module docstring).

    Columns are given as functions that make them (views of arrays kept elsewhere), so
    the pool stores no samples. Statistics are computed for the pairs of columns a fit
    uses, when it first uses them, and kept: a pool of 13 columns whose fits only ever
    combine 9 never computes the other pairs.
    """

    def __init__(self, rows: int, step_s: float, columns: Mapping[str, ColumnFn]) -> None:
        self.rows = rows
        self.step_s = step_s
        self.index: dict[str, int] = {}
        self._make: list[ColumnFn] = []
        self._gram = np.zeros((0, 0))
        self._sums = np.zeros(0)
        self._known = np.zeros((0, 0), dtype=bool)  # pairs whose Gram entry is computed
        # (K, block, blocks) -> (P_k (K, m, m), pairs computed (m, m))
        self._spectral: dict[tuple[int, int, int], tuple[FloatArray, FloatArray]] = {}
        self._last_key: tuple[int, int, int] | None = None  # the spectral key fits use
        self._kept: dict[int, FloatArray] | None = None  # columns made, while kept()
        self.add(columns)

    @contextlib.contextmanager
    def kept(self) -> Iterator[None]:
        """While open, each column is made once and kept (the joint's fits are running);
        afterwards only the statistics remain."""
        self._kept = {}
        try:
            yield
        finally:
            self._kept = None

    def _column(self, k: int) -> FloatArray:
        if self._kept is None:
            return np.asarray(self._make[k](), dtype=float)
        if k not in self._kept:
            self._kept[k] = np.ascontiguousarray(self._make[k](), dtype=float)
        return self._kept[k]

    @property
    def size(self) -> int:
        return len(self._make)

    def unit(self, name: str) -> FloatArray:
        """The pool vector that picks column ``name``."""
        out = np.zeros(self.size)
        out[self.index[name]] = 1.0
        return out

    def add(self, columns: Mapping[str, ColumnFn]) -> None:
        """Add columns (their statistics are computed when a fit first uses them)."""
        for name, make in columns.items():
            if name not in self.index:
                self.index[name] = len(self._make)
                self._make.append(make)
        m = self.size
        grow = m - self._gram.shape[0]
        if grow:
            self._gram = np.pad(self._gram, ((0, grow), (0, grow)))
            self._known = np.pad(self._known, ((0, grow), (0, grow)))
            self._sums = np.pad(self._sums, (0, grow), constant_values=np.nan)
            for key, (values, known) in self._spectral.items():
                self._spectral[key] = (
                    np.pad(values, ((0, 0), (0, grow), (0, grow))),
                    np.pad(known, ((0, grow), (0, grow))),
                )

    def _rows(self, which: Sequence[int]) -> FloatArray:
        """The columns ``which`` as contiguous rows, (len(which), T)."""
        return np.stack([self._column(k) for k in which])

    def _ensure(self, needed: Sequence[int], spectral: tuple[int, int, int] | None) -> None:
        """Compute the Gram entries, sums and (for the key) P_k of the pairs in ``needed``;
        without a key, P_k of the key the last fit used (a fit of these columns follows).

        Only the pairs not yet known are computed, and the Gram entries of pairs whose
        block sums are formed for P_k come from those sums (Σ_b of them and the rows
        past the last block): a new column costs one pass over its products with the
        others, not two."""
        spectral = spectral or self._last_key
        pick = np.ix_(needed, needed)
        gram_known = self._known[pick] & ~np.isnan(self._sums[list(needed)])[:, None]
        missing_spec = spectral is not None and (
            spectral not in self._spectral or not self._spectral[spectral][1][pick].all()
        )
        if gram_known.all() and not missing_spec:
            return
        z = self._rows(needed)
        if spectral is not None and missing_spec:
            frequencies, block, blocks = spectral
            m = self.size
            values, known = self._spectral.get(
                spectral,
                (np.zeros((frequencies, m, m), dtype=complex), np.zeros((m, m), dtype=bool)),
            )
            local = known[pick]
            fresh = [a for a in range(len(needed)) if not local[a].all()]  # new columns
            pairs = [(a, b) for a in fresh for b in range(len(needed))
                     if not local[a, b] and (b not in fresh or b >= a)]  # fmt: skip
            tail = z[:, blocks * block :]  # rows past the last whole block
            # A few first columns at a time: the block sums of all pairs at once are
            # (blocks × first × second) and the transforms (pairs × blocks), 1 GB at peak
            # on a 10-minute 7-joint log when a fit brought in many new columns together.
            groups = [set(fresh[start : start + SPECTRUM_COLUMNS])
                      for start in range(0, len(fresh), SPECTRUM_COLUMNS)]  # fmt: skip
            chunks = [[(a, b) for a, b in pairs if a in group] for group in groups]
            # (on worker threads, a group on each: the products and FFTs release the GIL;
            # a group's block sums are blocks × 4 × columns, held once per thread)
            spectra = mapped(lambda c: _block_spectrum(z, c, frequencies, block, blocks), chunks)
            done = [(pair, row, total)
                    for chunk, (spectrum, totals) in zip(chunks, spectra, strict=True)
                    for pair, row, total in zip(chunk, spectrum, totals, strict=True)]  # fmt: skip
            for (a, b), row, total in done:
                i, j = needed[a], needed[b]
                values[:, i, j] = values[:, j, i] = row  # z_i z_j = z_j z_i
                known[i, j] = known[j, i] = True
                if not gram_known[a, b]:
                    gram = total + float(tail[a] @ tail[b])
                    self._gram[i, j] = self._gram[j, i] = gram
                    self._known[i, j] = self._known[j, i] = True
                    gram_known[a, b] = gram_known[b, a] = True
            self._spectral[spectral] = (values, known)
        new = [a for a in range(len(needed)) if not gram_known[a].all()]
        if new:
            rows = [needed[a] for a in new]
            products = z[new] @ z.T  # (new, needed): the pairs with a new column only
            self._gram[np.ix_(rows, needed)] = products
            self._gram[np.ix_(needed, rows)] = products.T
            self._known[np.ix_(rows, needed)] = self._known[np.ix_(needed, rows)] = True
        unsummed = [a for a in range(len(needed)) if np.isnan(self._sums[needed[a]])]
        if unsummed:
            self._sums[[needed[a] for a in unsummed]] = z[unsummed].sum(axis=1)

    def finite(self, a: FloatArray, c: FloatArray) -> bool:
        """Whether the columns the design and target use are finite (no NaN or inf)."""
        a, c = self._padded(a, c)
        used = self._used(a, c)
        self._ensure(used, None)
        return bool(np.all(np.isfinite(self._gram[np.ix_(used, used)])))

    def column(self, weights: FloatArray) -> FloatArray:
        """Z w, the combination of columns ``weights`` (T,)."""
        out = np.zeros(self.rows)
        for k in np.flatnonzero(weights):
            out += weights[k] * self._column(int(k))
        return out

    def _padded(self, a: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
        """A design or target made before columns were added: zero weights for those."""
        if a.shape[0] < self.size:
            a = np.pad(a, ((0, self.size - a.shape[0]), (0, 0)))
        if c.shape[0] < self.size:
            c = np.pad(c, (0, self.size - c.shape[0]))
        return a, c

    def _used(self, a: FloatArray, c: FloatArray) -> list[int]:
        return [int(k) for k in np.flatnonzero(np.any(a != 0, axis=1) | (c != 0))]

    def _both_used(self, a: FloatArray, c: FloatArray, b: FloatArray | None) -> list[int]:
        """The columns the design, target and instruments (if any) use."""
        used = self._used(a, c)
        return used if b is None else sorted(set(used) | set(self._used(b, np.zeros_like(c))))

    def _scaled(
        self, a: FloatArray, c: FloatArray, used: list[int]
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The used part of the design and target, and XᵀX, Xᵀy of unit-scaled columns."""
        a, c = a[used], c[used]
        gram = self._gram[np.ix_(used, used)]
        xtx = a.T @ gram @ a
        xty = a.T @ gram @ c
        scale = np.sqrt(np.maximum(np.diag(xtx), 0.0))
        scale = np.where(scale > 0, scale, 1.0)
        return xtx / np.outer(scale, scale), xty / scale, scale, gram

    def solve(
        self, a: FloatArray, c: FloatArray, instruments: FloatArray | None = None
    ) -> FloatArray:
        """Coefficients of y = Z c on X = Z A (no covariance): least squares, or with
        ``instruments`` W = Z B the instrumental-variables estimate (:meth:`fit`)."""
        a, c = self._padded(a, c)
        b = None if instruments is None else self._padded(instruments, c)[0]
        used = self._both_used(a, c, b)
        self._ensure(used, None)
        gram_s, rhs_s, scale, gram = self._scaled(a, c, used)
        return np.asarray(_estimate(a / scale, b, c, used, gram, gram_s, rhs_s).coef_s / scale)

    def residual_ss(self, a: FloatArray, c: FloatArray) -> float:
        """The residual sum of squares of :meth:`solve`'s fit, from the Gram matrix."""
        a, c = self._padded(a, c)
        used = self._used(a, c)
        self._ensure(used, None)
        gram_s, rhs_s, scale, gram = self._scaled(a, c, used)
        weights = (c - (a / scale) @ (np.linalg.pinv(gram_s) @ rhs_s))[used]
        return max(float(weights @ gram @ weights), 0.0)

    def fit(
        self,
        a: FloatArray,
        c: FloatArray,
        residual: bool = False,
        frequencies: int = 0,
        instruments: FloatArray | None = None,
    ) -> Fit:
        """:func:`hgcli.identify.covariance.fit` of y = Z c on X = Z A from the statistics;
        with ``residual`` the residual samples are formed too (else ``Fit.residual`` is
        None). ``frequencies``: K, if more than the design's own (fits to be combined by
        :func:`~hgcli.identify.covariance.combined_std` must share it).

        With ``instruments`` B (m×p) the estimate is the instrumental-variables one,
        β̂ = (WᵀX)⁻¹ Wᵀy with W = Z B, its covariance (WᵀX)⁻¹ S_W (XᵀW)⁻¹ from the scores
        w_t e_t: a column that carries noise of the target's own (a noisy torque's rate)
        is then paired with one that does not, and neither its estimate nor its σ takes
        that noise for information (B = A: least squares)."""
        a, c = self._padded(a, c)
        b = None if instruments is None else self._padded(instruments, c)[0]
        frequencies = frequencies_for(self.rows, self.step_s, a.shape[1], frequencies)
        key = (frequencies, *blocking(self.rows, frequencies))
        used = self._both_used(a, c, b)
        self._last_key = key
        self._ensure(used, key)
        gram_s, rhs_s, scale, gram = self._scaled(a, c, used)
        eigen = np.linalg.eigvalsh(gram_s)
        condition = float(np.sqrt(eigen[-1] / eigen[0])) if eigen[0] > 0 else float("inf")
        a_s = a / scale
        found = _estimate(a_s, b, c, used, gram, gram_s, rhs_s)
        coef_s, b_s, bread, gram_inv = found.coef_s, found.b_s, found.bread, found.gram_inv
        weights = c - a_s @ coef_s  # the residual is Z @ weights
        samples = self.column(weights) if residual else None
        local = weights[used]
        ss = float(samples @ samples if samples is not None else local @ gram @ local)
        spectral = self._spectral[key][0][:, used][:, :, used]
        spectrum = np.einsum("mp,kmn,n->kp", b_s[used], spectral, local)
        mean = float(self._sums[used] @ c[used]) / self.rows
        target_ss = float(c[used] @ gram @ c[used]) - self.rows * mean**2
        return sandwich(coef_s, scale, gram_inv, spectrum, condition, max(ss, 0.0), self.rows,
                        target_ss, samples, bread)  # fmt: skip


@dataclass(frozen=True)
class _Estimate:
    """Coefficients of unit-scaled columns and what the covariance needs of them."""

    coef_s: FloatArray
    b_s: FloatArray  # the instruments, unit-scaled (X's own columns for least squares)
    bread: FloatArray  # (WᵀX)⁻¹
    gram_inv: FloatArray  # (WᵀX)⁻¹ WᵀW (XᵀW)⁻¹: (XᵀX)⁻¹ for least squares


def _estimate(
    a_s: FloatArray,
    b: FloatArray | None,
    c: FloatArray,
    used: list[int],
    gram: FloatArray,
    gram_s: FloatArray,
    rhs_s: FloatArray,
) -> _Estimate:
    """Least squares of the unit-scaled design ``a_s`` (its XᵀX ``gram_s``, Xᵀy ``rhs_s``),
    or with instruments ``b`` the instrumental-variables estimate (:meth:`Pool.fit`);
    ``gram`` the pool's Gram matrix of the ``used`` columns."""
    if b is None:
        gram_inv = np.asarray(np.linalg.pinv(gram_s), dtype=float)
        return _Estimate(gram_inv @ rhs_s, a_s, gram_inv, gram_inv)
    b_s = b / _norms(b[used], gram)
    bread = np.asarray(np.linalg.pinv(b_s[used].T @ gram @ a_s[used]), dtype=float)
    coef_s = bread @ (b_s[used].T @ gram @ c[used])
    return _Estimate(coef_s, b_s, bread, bread @ (b_s[used].T @ gram @ b_s[used]) @ bread.T)


def _norms(weights: FloatArray, gram: FloatArray) -> FloatArray:
    """‖Z w‖ of each column of ``weights`` (used rows of the pool, against its ``gram``);
    1 where a column is zero."""
    norms = np.sqrt(np.maximum(np.einsum("mp,mn,np->p", weights, gram, weights), 0.0))
    return np.where(norms > 0, norms, 1.0)


def _block_spectrum(
    rows: FloatArray, pairs: Sequence[tuple[int, int]], frequencies: int, block: int, blocks: int
) -> tuple[FloatArray, FloatArray]:
    """Σ_b e^{−iω_k b} Σ_{t∈b} z_i,t z_j,t at the ``frequencies`` lowest non-zero ω_k for
    each pair (i, j) of the columns ``rows`` (m, T), (pairs, K); and Σ_b Σ_{t∈b} z_i,t z_j,t,
    (pairs,), the Gram entries of the rows in whole blocks.

    Only the first ``blocks`` blocks enter, as in
    :func:`hgcli.identify.covariance.score_spectrum`. The block sums are one batched
    matrix product of the columns in some pair's first place against those in its second
    (measured on 10 minutes at 1 kHz: 23 ms for all pairs of 10 columns, a sixth of
    forming the products pair by pair), the transforms one FFT along contiguous rows.
    """
    whole = blocks * block
    grouped = rows[:, :whole].reshape(rows.shape[0], -1, block).transpose(1, 0, 2)  # (B, m, L)
    first = sorted({i for i, _ in pairs})
    second = sorted({j for _, j in pairs})
    sums = np.matmul(grouped[:, first], grouped[:, second].transpose(0, 2, 1))  # (B, |1|, |2|)
    left = np.array([first.index(i) for i, _ in pairs], dtype=np.intp)
    right = np.array([second.index(j) for _, j in pairs], dtype=np.intp)
    picked = np.ascontiguousarray(sums[:, left, right].T)  # (pairs, B)
    transform = np.fft.rfft(picked, axis=1)
    # the zero frequency is the sum over blocks: the Gram entries, at no extra cost
    return np.asarray(transform[:, 1 : frequencies + 1]), np.asarray(transform[:, 0].real)
