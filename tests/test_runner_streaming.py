"""Streamed runs (runner/streaming.py): the design made per chunk, outputs consumed in chunk
order, Sobol' sums accumulated per chunk. Oracles: the in-memory path (run_design + the
vectorized estimator) to 1e-12, and an uninterrupted run bit for bit after a resume."""

import numpy as np
import pytest

from impmob_uq.errors import InputError
from impmob_uq.paper_data import metop_like_system
from impmob_uq.runner import (
    ArraySource,
    ChunkStore,
    FunctionContext,
    Reduction,
    RunContext,
    run_design,
    run_sobol_streamed,
    run_stream,
)
from impmob_uq.stats.sobol import sobol_indices, sobol_indices_vectorized
from impmob_uq.uq.apply import bind
from impmob_uq.uq.distributions import LogNormal, LogUniform, Uniform
from impmob_uq.uq.parameters import ParameterSpace, UncertainParameter
from impmob_uq.uq.sampling import make_design, saltelli_stream


def model(x):
    """Two outputs with interactions; a module-level function for the worker processes."""
    return np.stack([np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0]),
                     x[:, 0] * x[:, 1] + x[:, 3]], axis=1)


def _space(k=4):
    return ParameterSpace([UncertainParameter(f"x{i}", Uniform(-np.pi, np.pi), target="t", mode="value",
                                              bounds=(-np.inf, np.inf)) for i in range(k)])


def _fn_ctx():
    return FunctionContext(model, ("y0", "y1"))


def test_streamed_sobol_equals_the_in_memory_path():
    # the same rows (SALib's design) through the runner, the same estimator: to 1e-12; S2 as SALib
    space = _space()
    s = saltelli_stream(space, 64, seed=3, calc_second_order=True)
    res, run = run_sobol_streamed(_fn_ctx(), s, blocks_per_chunk=5, progress=False, seed=17)
    assert run.complete and run.n_chunks == 13 and run.n_chunks_computed == 13 and not run.failures
    d = make_design(space, "saltelli", 64, seed=3, calc_second_order=True)
    Y = run_design(_fn_ctx(), d.values, chunk_size=100, progress=False).rms
    problem = space.to_salib_problem()
    ref = sobol_indices_vectorized(Y, problem, calc_second_order=True, seed=17)
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_allclose(getattr(res, key), getattr(ref, key), rtol=0, atol=1e-12)
    df = sobol_indices(Y[:, 0], problem, calc_second_order=True, seed=17)
    np.testing.assert_allclose(res.S2[:, :, 0], df[[f"S2_x{i}" for i in range(4)]].to_numpy(), rtol=0, atol=1e-12)


def test_consume_sees_the_rows_in_order():
    values = make_design(_space(), "lhs", 50, seed=1).values
    seen = []
    run = run_stream(_fn_ctx(), ArraySource(values), consume=lambda r: seen.append((r.start, r.rms)),
                     chunk_size=7, progress=False)
    assert [a for a, _ in seen] == list(range(0, 50, 7)) and run.complete
    np.testing.assert_array_equal(np.concatenate([y for _, y in seen]), model(values))


@pytest.mark.parametrize("n_jobs", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_resume_after_a_kill_gives_the_same_bits(tmp_path, n_jobs):
    # a run stopped after 3 of 13 chunks (as a kill leaves the store: whole chunks only), then
    # resumed: 3 chunks read back, 10 computed, the indices identical to an uninterrupted run
    s = saltelli_stream(_space(), 64, seed=3, calc_second_order=True)
    full, _ = run_sobol_streamed(_fn_ctx(), s, blocks_per_chunk=5, progress=False)
    store = ChunkStore(tmp_path / "chunks")
    none, part = run_sobol_streamed(_fn_ctx(), s, blocks_per_chunk=5, progress=False, store=store, max_chunks=3)
    assert none is None and not part.complete and part.n_chunks_computed == 3
    assert len(list((tmp_path / "chunks").glob("chunk_*.npz"))) == 3
    res, run = run_sobol_streamed(_fn_ctx(), s, blocks_per_chunk=5, progress=False, store=store, resume=True,
                                  n_jobs=n_jobs)
    assert run.complete and run.n_chunks_read == 3 and run.n_chunks_computed == 10
    for key in ("S1", "S1_conf", "ST", "ST_conf", "S2", "S2_conf"):
        np.testing.assert_array_equal(getattr(res, key), getattr(full, key))


def test_resume_refuses_another_chunking_or_design(tmp_path):
    s = saltelli_stream(_space(), 16, seed=3)
    store = ChunkStore(tmp_path / "chunks")
    run_sobol_streamed(_fn_ctx(), s, blocks_per_chunk=4, progress=False, store=store, max_chunks=1)
    with pytest.raises(InputError, match="chunk_size"):
        run_sobol_streamed(_fn_ctx(), s, blocks_per_chunk=2, progress=False, store=store, resume=True)
    with pytest.raises(InputError, match="fingerprint"):
        run_sobol_streamed(_fn_ctx(), saltelli_stream(_space(), 16, seed=4), blocks_per_chunk=4,
                           progress=False, store=store, resume=True)


def test_bad_settings_are_refused():
    s = saltelli_stream(_space(), 16, seed=3)
    with pytest.raises(InputError, match="blocks_per_chunk"):
        run_sobol_streamed(_fn_ctx(), s, blocks_per_chunk=0, progress=False)
    with pytest.raises(InputError, match="outputs"):
        run_stream(_fn_ctx(), s, outputs=[5], progress=False)
    with pytest.raises(InputError, match="max_chunks"):
        run_stream(_fn_ctx(), s, max_chunks=-1, progress=False)


@pytest.mark.slow
def test_coupled_solver_streamed_equals_run_design():
    # the MetOp-size model with 6 parameters: the streamed rms of the interface accelerations
    # equal run_design's bit for bit (the same rows, the same per-sample reduction), so the
    # indices equal the in-memory estimator's to 1e-12
    system = metop_like_system()
    u = system.units[0]
    ps = [UncertainParameter("f1", LogNormal.from_cov(1.0, 0.1), target="t", mode="factor"),
          UncertainParameter("Q1", LogUniform(10, 50), target="t", mode="value"),
          UncertainParameter("m1", Uniform(0.85, 1.15), target="t", mode="factor"),
          UncertainParameter("c1", LogNormal.from_cov(1.0, 0.05), target="t", mode="factor"),
          UncertainParameter("c2", LogNormal.from_cov(1.0, 0.05), target="t", mode="factor"),
          UncertainParameter("z", LogNormal.from_cov(1.0, 0.2), target="t", mode="factor")]
    targets = [(f"unit:{u.name}.frequency[1]", "factor"), (f"unit:{u.name}.q[1]", "value"),
               (f"unit:{u.name}.mass[1]", "factor"), ("carrier.frequency[2]", "factor"),
               ("carrier.frequency[3]", "factor"), ("carrier.damping[*]", "factor")]
    space = ParameterSpace(ps)
    bindings = bind(system, space.names, [t for t, _ in targets], [m for _, m in targets])
    f = np.geomspace(20.0, 2000.0, 200)
    ctx = RunContext(system, bindings, f, Reduction(include_free=False, include_modal=False))
    outs = ctx.channels.indices(quantity="accel")
    s = saltelli_stream(space, 8, seed=2, calc_second_order=True)
    res, run = run_sobol_streamed(ctx, s, outputs=outs, blocks_per_chunk=3, batch_size=10, progress=False)
    d = make_design(space, "saltelli", 8, seed=2, calc_second_order=True)
    r = run_design(ctx, d.values, chunk_size=10, progress=False)
    ref = sobol_indices_vectorized(r.rms[:, outs], space.to_salib_problem(), calc_second_order=True)
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_allclose(getattr(res, key), getattr(ref, key), rtol=0, atol=1e-12)
    assert run.seconds["solve"] > 0 and set(run.seconds) >= {"design", "solve", "reduce"}
