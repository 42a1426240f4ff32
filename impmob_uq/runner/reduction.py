"""What a worker is given (a run context) and what it keeps of each sample (the reduction).

* :class:`Reduction` says what each chunk keeps of the per-sample PSDs: the rms of every channel,
  optionally band mean squares and the PSDs themselves (float32).
* :class:`RunContext` is the coupled system, the parameter bindings, the frequency grid and the
  reduction, sent once to each worker; :class:`FunctionContext` runs a plain function
  ``outputs = function(values)`` through the same runner (test functions with known indices).
* :func:`reduce_psd` turns a chunk's PSDs into those outputs with precomputed trapezoid weights
  and numpy's sequential sums along frequency, so that a sample's numbers never depend on the
  other samples of its chunk (hence identical results for every chunking, backend and n_jobs);
  with ``quadrature = "peak"`` it adds the peak corrections of
  :func:`impmob_uq.physics.spectral.peak_corrections` (per sample and channel as well).
  With ``refine_points = E > 0`` the rms is each sample's on the union of the grid and E points
  of its own (:mod:`impmob_uq.physics.refine`, solved by the executor's ``_solve_rows``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..model import CoupledSystem
from ..physics.refine import check_refine_points
from ..physics.spectral import QUADRATURES, band_weights, corrected_mean_square, peak_corrections, trapezoid_weights
from ..solver import Channels, build_channels
from ..uq.apply import Binding
from .store import fingerprint as _fingerprint

__all__ = ["Reduction", "RunContext", "FunctionContext", "reduce_psd", "spectral_weights"]


@dataclass(frozen=True)
class Reduction:
    """What each chunk keeps of the per-sample PSDs.

    Parameters
    ----------
    keep_psd : bool
        Keep the PSDs of the ``psd_channels`` (float32) for percentile envelopes.
    band_edges_hz : tuple of (lower, upper) pairs [Hz] or None
        Bands for band mean squares (e.g. one-third octaves), computed on ``band_quantities``
        channels.
    include_modal, include_free : bool
        Compute the modal-mass and bare-carrier channels.
    psd_quantities, band_quantities : tuples of quantity names (accel, force, modal, free_accel)
    quadrature : {"trapezoid", "peak"}
        Rule of the rms and band mean squares (:func:`impmob_uq.physics.spectral.mean_square`).
        Not compared (``==``) and hashed into :meth:`RunContext.fingerprint` only when not the
        trapezoid rule, so that the fingerprints of trapezoid runs are those from before it existed.
    refine_points : int
        E >= 0: each sample's rms on the union of the grid and E points of its own
        (:func:`impmob_uq.physics.refine.refine`, by ``quadrature``); 0 (default) is off. Band
        mean squares and kept PSDs stay on the grid. Like ``quadrature``: not compared, and
        hashed into the fingerprint only when not 0.
    """

    keep_psd: bool = False
    band_edges_hz: tuple[tuple[float, float], ...] | None = None
    include_modal: bool = True
    include_free: bool = True
    psd_quantities: tuple[str, ...] = ("accel", "force", "modal", "free_accel")
    band_quantities: tuple[str, ...] = ("accel", "force")
    quadrature: str = field(default="trapezoid", compare=False)
    refine_points: int = field(default=0, compare=False)

    def __post_init__(self):
        if self.quadrature not in QUADRATURES:
            from ..errors import InputError

            raise InputError(f"Reduction.quadrature: {self.quadrature!r}; expected one of {list(QUADRATURES)}")
        object.__setattr__(self, "refine_points", check_refine_points(self.refine_points))


@dataclass(frozen=True)
class RunContext:
    """Everything a worker needs, sent once per task batch and prepared once per worker."""

    system: CoupledSystem
    bindings: tuple[Binding, ...]
    f_hz: np.ndarray
    reduction: Reduction = field(default_factory=Reduction)

    @cached_property
    def channels(self) -> Channels:
        """The output channels (built once per context; a worker reuses them for every chunk)."""
        return build_channels(self.system, self.reduction.include_free, self.reduction.include_modal)

    @property
    def n_params(self) -> int:
        return len(self.bindings)

    def channel_subset(self, quantities) -> np.ndarray:
        """Column indices of the channels whose quantity is in ``quantities``."""
        cache = self.__dict__.setdefault("_subsets", {})  # not a field: no effect on ==, hash, fingerprint
        key = tuple(quantities)
        if key not in cache:
            cache[key] = np.flatnonzero(self.channels.table["quantity"].isin(list(key)).to_numpy())
        return cache[key].copy()

    def fingerprint(self) -> str:
        """Stable hash of the model, parameter bindings, grid and reduction (not of pickles,
        whose bytes can change with the libraries loaded)."""
        extra = () if self.reduction.quadrature == "trapezoid" else (f"quadrature:{self.reduction.quadrature}",)
        if getattr(self.reduction, "refine_points", 0):
            extra += (f"refine_points:{self.reduction.refine_points}",)
        return _fingerprint(self.system, self.bindings, self.reduction, np.asarray(self.f_hz, float), *extra)


@dataclass(frozen=True)
class FunctionContext:
    """A runner context for a plain model function ``outputs = function(values)``.

    ``function`` maps sample rows ``(n, n_params)`` to scalar outputs ``(n, n_outputs)``; it must be
    importable (a module-level function) for the parallel backends. Used to run the same
    sampler -> runner -> analysis pipeline on test functions with known indices (Ishigami).
    """

    function: object
    output_names: tuple[str, ...]
    f_hz: np.ndarray = field(default_factory=lambda: np.array([1.0, 2.0]))
    reduction: Reduction = field(default_factory=lambda: Reduction(include_modal=False, include_free=False))
    bindings: tuple = ()

    @property
    def channels(self) -> Channels:
        import pandas as pd

        t = pd.DataFrame({"channel": list(self.output_names), "unit": "", "quantity": "output",
                          "item": list(self.output_names), "psd_unit": "", "rms_unit": ""})
        return Channels(t)

    @property
    def n_params(self) -> int | None:
        """Any number of columns: the function decides."""
        return None

    def channel_subset(self, quantities) -> np.ndarray:
        return np.arange(len(self.output_names))

    def fingerprint(self) -> str:
        import hashlib

        fn = self.function
        return hashlib.sha256(f"{fn.__module__}.{fn.__qualname__}:{self.output_names}".encode()).hexdigest()


# ----------------------------------------------------------------------------- weights
_WEIGHTS: dict = {}


def spectral_weights(f, edges):
    """Trapezoid weights (n_freq,) of the rms and (n_freq, n_bands) of the band mean squares
    (None without bands), from :mod:`impmob_uq.physics.spectral`, so that both reductions are
    weighted sums with the trapezoid rule's numbers. Cached for the last few grids."""
    key = (np.asarray(f).tobytes(), None if edges is None else np.asarray(edges).tobytes())
    w = _WEIGHTS.get(key)
    if w is None:
        wr = trapezoid_weights(f)
        wb = None if edges is None else np.ascontiguousarray(band_weights(f, edges).T)
        if len(_WEIGHTS) > 8:
            _WEIGHTS.clear()
        w = _WEIGHTS[key] = (wr, wb)
    return w


def reduce_psd(ctx, psd: np.ndarray, mean_square: np.ndarray | None = None):
    """Reduce PSDs ``(n, n_freq, n_channels)`` of one chunk to ``(rms, band_ms, kept_psd)``.

    ``mean_square`` (n, n_channels): the trapezoid sums ``np.sum(psd * w_rms[:, None], axis=-2)``
    when the solver already added them (``solve(..., mean_square_weights=w_rms)``, the same bits);
    with ``ctx.reduction.refine_points > 0``: the refined mean squares of the executor's
    ``_solve_rows`` (the rule already applied: used as they are).

    rms ``(n, n_channels)`` float64 [unit]; band mean squares ``(n, n_bands, n_band_channels)``
    float32 [unit^2] or None; the kept PSDs ``(n, n_freq, n_psd_channels)`` float32 or None.
    The trapezoid rule by default; ``ctx.reduction.quadrature = "peak"`` adds the peak
    corrections to the same weighted sums.
    """
    red = ctx.reduction
    n = psd.shape[0]
    w_rms, w_band = spectral_weights(np.asarray(ctx.f_hz, float), red.band_edges_hz)
    # reductions along the frequency axis with numpy's sequential (not BLAS) summation, so that a
    # sample's numbers never depend on the other samples of its chunk
    peak = getattr(red, "quadrature", "trapezoid") == "peak"
    ms = np.sum(psd * w_rms[:, None], axis=-2) if mean_square is None else mean_square
    refined = bool(getattr(red, "refine_points", 0)) and mean_square is not None
    if peak and not refined:
        ms = corrected_mean_square(ms, peak_corrections(ctx.f_hz, psd, axis=-2)[0])
    rms = np.sqrt(ms)
    band = None
    if red.band_edges_hz is not None:
        sel = ctx.channel_subset(red.band_quantities)
        ps = psd[..., sel]
        extra = peak_corrections(ctx.f_hz, ps, red.band_edges_hz, axis=-2)[1] if peak else None
        band = np.empty((n, w_band.shape[1], len(sel)), dtype=np.float32)
        for b in range(w_band.shape[1]):
            nz = np.flatnonzero(w_band[:, b])
            if nz.size == 0:
                band[:, b] = 0.0
                continue
            i0, i1 = nz[0], nz[-1] + 1
            value = np.sum(ps[:, i0:i1] * w_band[i0:i1, b][:, None], axis=-2)
            band[:, b] = value if extra is None else corrected_mean_square(value, extra[:, b])
    kept = psd[..., ctx.channel_subset(red.psd_quantities)].astype(np.float32) if red.keep_psd else None
    return rms, band, kept
