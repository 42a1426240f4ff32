"""The sample runner: the coupled solver over a sample design, in chunks, on any backend.

* :mod:`~impmob_uq.runner.executor` -- :func:`run_design`, :func:`evaluate_chunk`, the workers and
  the loky/Dask dispatch;
* :mod:`~impmob_uq.runner.reduction` -- what a worker is given (:class:`RunContext`,
  :class:`FunctionContext`) and what it keeps of each sample (:class:`Reduction`);
* :mod:`~impmob_uq.runner.streaming` -- :func:`run_stream`, :func:`run_sobol_streamed`: designs
  made per chunk and outputs consumed per chunk (a million-row Sobol' study in bounded memory);
* :mod:`~impmob_uq.runner.store` -- the durable :class:`ChunkStore` and canonical fingerprints;
* :mod:`~impmob_uq.runner.preflight` -- memory, disk and backend checks made before a run starts
  (:func:`estimate_resources`, :func:`check_resources`, :func:`check_backend`).
"""

from ..progress import Progress
from .executor import BACKENDS, RunResult, evaluate_chunk, run_design
from .preflight import (
    BackendInfo,
    ResourceEstimate,
    available_disk_bytes,
    available_memory_bytes,
    check_backend,
    check_resources,
    estimate_resources,
    estimate_run,
)
from .reduction import FunctionContext, Reduction, RunContext, reduce_psd, spectral_weights
from .store import ChunkResult, ChunkStore, fingerprint
from .streaming import ArraySource, StreamRunResult, evaluate_rows, run_sobol_streamed, run_stream

__all__ = [
    "BACKENDS", "RunResult", "evaluate_chunk", "run_design", "Progress",
    "BackendInfo", "ResourceEstimate", "available_disk_bytes", "available_memory_bytes", "check_backend",
    "check_resources", "estimate_resources", "estimate_run",
    "FunctionContext", "Reduction", "RunContext", "reduce_psd", "spectral_weights",
    "ChunkResult", "ChunkStore", "fingerprint",
    "ArraySource", "StreamRunResult", "evaluate_rows", "run_sobol_streamed", "run_stream",
]
