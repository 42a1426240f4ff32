"""The Sobol' sums a study keeps of a streamed Saltelli design (``[sampling.sobol] streamed``).

:class:`SaltelliSums` is a ``consume`` for :func:`~impmob_uq.runner.streaming.run_stream`: fed
the chunks in order, it keeps, in a few accumulators
(:class:`~impmob_uq.stats.sobol.SaltelliAccumulator`), what the study's Sobol' tables need (the
indices of every rms channel and band mean square, second order where asked, the prefixes of the
convergence table) and nothing of size N.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, ShapeError
from ..stats.sobol import DEFAULT_SEED, SaltelliAccumulator

__all__ = ["SaltelliSums", "FirstOrderOfSecond", "first_order_sums"]


class FirstOrderOfSecond(SaltelliAccumulator):
    """S1 and ST of a second-order Saltelli design without the S2 sums (those grow as k^2 per
    output column: 1,770 pairs for 60 parameters, too many for band mean squares).

    The A, AB_j and B rows of each block go to a first-order accumulator; the BA_j rows enter
    only the global mean and variance (SALib normalises with all rows of the design), added to
    the same sums with the same shift. So S1, ST and their bootstrap half-widths equal those of
    ``sobol_indices_vectorized(Y, problem, calc_second_order=True)`` to rounding
    (tests/test_sobol_study_streamed.py)."""

    def __init__(self, problem, n_base: int, n_outputs: int, **options) -> None:
        super().__init__(problem, n_base, n_outputs, calc_second_order=False, **options)
        k = self.k
        self.full_step = 2 * k + 2
        self._rows_ab = np.r_[0:k + 1, 2 * k + 1]  # A, AB_1 .. AB_k, B of a second-order block
        self._rows_ba = np.arange(k + 1, 2 * k + 1)

    def add(self, Y) -> None:
        """Feed the outputs ``(n_blocks * (2k + 2), C)`` of the next whole second-order blocks."""
        Y = np.asarray(Y, dtype=float)
        if Y.ndim == 1 and self.C == 1:
            Y = Y[:, None]
        if Y.ndim != 2 or Y.shape[1] != self.C or Y.shape[0] % self.full_step:
            raise ShapeError(f"Y: shape {Y.shape}; expected (a multiple of {self.full_step} rows = whole "
                             f"second-order Saltelli blocks, {self.C} output columns)")
        if not np.all(np.isfinite(Y)):
            bad = self.next_block * self.full_step + np.flatnonzero(~np.isfinite(Y).all(axis=1))
            raise InputError(f"Y: rows {bad[:10].tolist()} contain NaN or inf; expected finite model outputs "
                             "(a failed sample cannot enter the Sobol' sums)")
        nb = Y.shape[0] // self.full_step
        blocks = Y.reshape(nb, self.full_step, self.C)
        super().add(blocks[:, self._rows_ab].reshape(-1, self.C))
        if nb:
            ba = blocks[:, self._rows_ba].reshape(-1, self.C) - self._shift
            s = self._s
            s["n"] += ba.shape[0]
            s["y"] += ba.sum(axis=0)
            s["yy"] += (ba ** 2).sum(axis=0)


def first_order_sums(problem, n_base: int, n_outputs: int, *, calc_second_order: bool, **options):
    """An accumulator of S1 and ST only, for a design with (``calc_second_order``) or without the
    BA rows; ``.full_step`` is the rows per block of the design either way."""
    if calc_second_order:
        return FirstOrderOfSecond(problem, n_base, n_outputs, **options)
    acc = SaltelliAccumulator(problem, n_base, n_outputs, calc_second_order=False, **options)
    acc.full_step = acc.step
    return acc


class SaltelliSums:
    """What a study keeps of one streamed Saltelli design, fed one chunk at a time in design
    order (a ``consume`` of :func:`~impmob_uq.runner.streaming.run_stream`).

    Attributes (accumulators)
    -------------------------
    rms : S1 and ST of every rms column (``n_channels``)
    second_order : S1, ST and S2 of the columns ``second_order_columns`` (second-order designs
        only; None otherwise)
    bands : S1 and ST of every band mean square (``band_shape = (n_bands, n_band_channels)``,
        flattened band-major as ``ChunkResult.band_ms``), or None
    prefix : dict n -> S1 and ST of the ``convergence_columns`` on the first n base blocks, for
        each n of ``convergence_sizes`` below ``n_base`` (SALib's Saltelli design for n is the
        first n blocks of the design for N: the convergence table's re-estimates)

    A chunk with a failed sample stops the sums; ``failures`` lists every failed row (the run
    goes on, so that all of them are named). ``bootstrap``, ``conf_level``, ``num_resamples``,
    ``seed``: as :class:`~impmob_uq.stats.sobol.SaltelliAccumulator`.
    """

    def __init__(self, problem, n_base: int, *, calc_second_order: bool, n_channels: int,
                 second_order_columns=(), band_shape=None, convergence_columns=(), convergence_sizes=(),
                 bootstrap: bool = True, conf_level: float = 0.95, num_resamples: int = 100,
                 seed: int | None = None) -> None:
        opts = {"conf_level": conf_level, "num_resamples": num_resamples,
                "seed": DEFAULT_SEED if seed is None else seed, "bootstrap": bootstrap}
        second = bool(calc_second_order)
        self.n_base, self.second = int(n_base), second
        self.rms = first_order_sums(problem, n_base, n_channels, calc_second_order=second, **opts)
        self.step = self.rms.full_step
        self.second_order_columns = np.asarray(second_order_columns, dtype=int)
        self.second_order = None
        if second and self.second_order_columns.size:
            self.second_order = SaltelliAccumulator(problem, n_base, int(self.second_order_columns.size),
                                                    calc_second_order=True, **opts)
        self.band_shape = None if band_shape is None else tuple(int(x) for x in band_shape)
        self.bands = None
        if self.band_shape is not None:
            self.bands = first_order_sums(problem, n_base, int(np.prod(self.band_shape)),
                                          calc_second_order=second, **opts)
        self.convergence_columns = np.asarray(convergence_columns, dtype=int)
        self.prefix = {}
        if self.convergence_columns.size:
            for n in sorted({int(x) for x in convergence_sizes if int(x) < self.n_base}):
                self.prefix[n] = first_order_sums(problem, n, int(self.convergence_columns.size),
                                                  calc_second_order=second, **opts)
        self.failures: list = []

    def __call__(self, res) -> None:
        """Add one chunk (:class:`~impmob_uq.runner.store.ChunkResult`: whole base blocks)."""
        if res.failures:
            self.failures.extend(res.failures)
        if self.failures:
            return
        Y = np.asarray(res.rms, dtype=float)
        self.rms.add(Y)
        if self.second_order is not None:
            self.second_order.add(Y[:, self.second_order_columns])
        if self.bands is not None:
            if res.band_ms is None:
                raise InputError("Saltelli sums: a chunk without band mean squares; expected a run context "
                                 "whose reduction has bands")
            self.bands.add(np.asarray(res.band_ms, dtype=float).reshape(Y.shape[0], -1))
        nb = Y.shape[0] // self.step
        for n, acc in self.prefix.items():
            take = min(nb, n - acc.next_block)
            if take > 0:
                acc.add(Y[:take * self.step, self.convergence_columns])

    @property
    def complete(self) -> bool:
        """Every base block added and no failed sample."""
        return not self.failures and self.rms.complete

    def nbytes(self) -> int:
        """Memory of the sums [bytes] (the bootstrap sums dominate)."""
        accs = [self.rms, self.second_order, self.bands, *self.prefix.values()]
        total = 0
        for a in accs:
            if a is None:
                continue
            total += sum(v.nbytes for v in a._s.values() if isinstance(v, np.ndarray))
            total += sum(getattr(a, name).nbytes for name in ("_M", "_W") if hasattr(a, name))
        return int(total)

    @staticmethod
    def estimate_bytes(k: int, n_base: int, *, calc_second_order: bool, n_channels: int, n_second_order: int,
                       n_band_values: int, n_convergence: int, convergence_sizes=(), bootstrap: bool = True,
                       num_resamples: int = 100) -> int:
        """Memory of the sums before they exist [bytes] (for the preflight)."""
        R = num_resamples if bootstrap else 0
        first = 4 + 3 * k
        full = first + (1 + 2 * k + k * (k - 1) // 2 if calc_second_order else 0)

        def one(n, c, terms):
            return 8 * (c * terms * (R + 1) + (n * R if R else 0))

        total = one(n_base, n_channels, first)
        if n_band_values:
            total += one(n_base, n_band_values, first)
        if calc_second_order and n_second_order:
            total += one(n_base, n_second_order, full)
        for n in convergence_sizes:
            if n < n_base and n_convergence:
                total += one(n, n_convergence, first)
        return int(total)
