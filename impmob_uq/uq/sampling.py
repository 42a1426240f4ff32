"""Sample designs over a :class:`~impmob_uq.uq.parameters.ParameterSpace`.

Every design is drawn on the unit hypercube, then mapped to physical values
by the space (Gaussian copula if any, then each marginal ``ppf``). It is
generated once, up front, from an integer seed: the same call gives the same
array whatever happens later (number of workers, chunking, restarts), and
:meth:`SampleDesign.fingerprint` lets a runner detect a changed design.

Methods (``n`` means different things, as in SALib):

``"monte_carlo"``
    ``n`` independent uniform points from ``numpy.random.default_rng(seed)``.
``"lhs"``
    ``n`` Latin-hypercube points (:class:`scipy.stats.qmc.LatinHypercube`):
    each column has exactly one point in each of the ``n`` strata
    ``[i/n, (i+1)/n)``. Options ``scramble`` (default True: random position
    inside the stratum; False: stratum centres) and ``optimization``
    (None, ``"random-cd"`` or ``"lloyd"``). With a copula the stratification
    holds for ``unit`` but not exactly for the correlated values.
``"sobol_qmc"``
    ``n`` scrambled Sobol' points (:class:`scipy.stats.qmc.Sobol`); a
    warning is issued when ``n`` is not a power of two (the balance
    properties of the sequence need it; the first ``n`` points of the next
    power of two are returned).
``"saltelli"``
    Saltelli's cross-sampling for Sobol' indices,
    :func:`SALib.sample.sobol.sample` with scrambling and ``skip_values=0``
    (SALib's recommendation is to scramble rather than skip). ``n`` is the
    base sample ``N`` and must be a power of two. Rows ``N (D + 2)``, or
    ``N (2 D + 2)`` with ``calc_second_order=True`` (default False), where
    ``D`` is the number of parameters, or of groups when the space has groups.
``"morris"``
    Morris trajectories, :func:`SALib.sample.morris.sample`; ``n`` is the
    number of trajectories, options ``num_levels`` (even, default 4),
    ``optimal_trajectories`` (None or an int in [2, n)) and
    ``local_optimization`` (default True). Rows ``(D + 1) n`` (or
    ``(D + 1) optimal_trajectories``). SALib's grid ``i/(p-1)`` includes 0 and
    1, which an unbounded marginal maps to infinity; the grid is therefore
    moved to the centres of ``p`` equiprobable strata,
    ``u = (i + 1/2)/p``, and ``unit`` holds these points. Passing ``unit`` to
    :func:`SALib.analyze.morris.analyze` is valid (it reads only the direction
    of each step); its elementary effects are then scaled by the same factor
    ``(p - 1)/p`` for every parameter, which leaves rankings unchanged.

Replicated designs (randomized QMC)
    :func:`make_replicated_designs` draws R independent scramblings of the same scrambled
    design (``saltelli`` or ``sobol_qmc``, same ``n``): replicate 0 is exactly
    ``make_design(..., seed)``, replicate r >= 1 uses the seed :func:`replicate_seed` (seed, r)
    (from :class:`numpy.random.SeedSequence`, so replicates are independent streams). Their
    spread gives honest error bars for QMC estimates (:mod:`impmob_uq.stats.sobol`); they cost
    R times the model runs of one design.

Saltelli and Morris designs refuse a correlated space (see
:mod:`impmob_uq.uq.parameters`).
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import qmc

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.uq.parameters import ParameterSpace

__all__ = ["METHODS", "SampleDesign", "make_design", "expected_rows", "make_replicated_designs", "replicate_seed",
           "SaltelliStream", "SaltelliRows", "saltelli_stream"]

#: sample-design methods understood by :func:`make_design`
METHODS = ("monte_carlo", "lhs", "sobol_qmc", "saltelli", "morris")

_OPTIONS = {
    "monte_carlo": {},
    "lhs": {"scramble": True, "optimization": None},
    "sobol_qmc": {},
    "saltelli": {"calc_second_order": False},
    "morris": {"num_levels": 4, "optimal_trajectories": None, "local_optimization": True},
}

_HEADER = "# impmob_uq sample design"


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)  # a copy, so the caller's array stays writeable
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SampleDesign:
    """A generated design: unit-hypercube points and the physical values.

    Parameters
    ----------
    names : tuple of str
        Parameter names, the column order of ``unit`` and ``values``.
    unit : numpy.ndarray, shape (n, k)
        Independent points of the unit hypercube [-] (before any copula).
    values : numpy.ndarray, shape (n, k)
        Values of the sampled quantities (factor [-], value [unit of the
        target] or offset [dB]).
    method : str
        One of :data:`METHODS`.
    seed : int
        Seed the design was generated from.
    n_base : int, optional
        Saltelli base sample ``N`` (Morris: number of trajectories).
    calc_second_order : bool, optional
        Saltelli designs: whether the rows for second-order indices are present.
    options : dict
        Other method options used (e.g. ``num_levels`` for Morris).

    Notes
    -----
    Arrays are stored as read-only copies.
    """

    names: tuple[str, ...]
    unit: np.ndarray
    values: np.ndarray
    method: str
    seed: int
    n_base: int | None = None
    calc_second_order: bool | None = None
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        names = tuple(self.names)
        if len(set(names)) != len(names) or not all(isinstance(n, str) and n for n in names):
            raise InputError(f"sample design: field 'names' = {names!r}; expected unique non-empty strings")
        if self.method not in METHODS:
            raise InputError(f"sample design: field 'method' = {self.method!r}; expected one of {list(METHODS)}")
        unit, values = _readonly(self.unit), _readonly(self.values)
        k = len(names)
        for label, a in (("unit", unit), ("values", values)):
            if a.ndim != 2 or a.shape[1] != k:
                raise ShapeError(f"sample design: field '{label}' has shape {a.shape}; expected (n, {k})")
        if unit.shape != values.shape:
            raise ShapeError(
                f"sample design: 'unit' shape {unit.shape} differs from 'values' shape {values.shape}"
            )
        if not np.all((unit >= 0.0) & (unit <= 1.0)):
            raise InputError("sample design: field 'unit' has values outside [0, 1]; expected unit-hypercube points")
        if not np.all(np.isfinite(values)):
            raise InputError("sample design: field 'values' has NaN or infinite entries; expected finite values")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "unit", unit)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "seed", _check_seed(self.seed))
        object.__setattr__(self, "options", dict(self.options))

    @property
    def n_samples(self) -> int:
        """Number of rows (model runs)."""
        return self.values.shape[0]

    @property
    def dimension(self) -> int:
        """Number of parameters k."""
        return self.values.shape[1]

    def to_frame(self) -> pd.DataFrame:
        """Values as a DataFrame: one column per parameter, index ``sample``."""
        frame = pd.DataFrame(self.values, columns=list(self.names))
        frame.index.name = "sample"
        return frame

    def _meta(self) -> dict:
        return {
            "method": self.method,
            "seed": self.seed,
            "shape": list(self.values.shape),
            "names": list(self.names),
            "n_base": self.n_base,
            "calc_second_order": self.calc_second_order,
            "options": self.options,
        }

    def fingerprint(self) -> str:
        """SHA-256 hex digest of the method, seed, shape, names, options and values.

        Stable across processes and platforms (values hashed as little-endian
        float64), so a runner can tell whether a stored design changed.
        """
        h = hashlib.sha256()
        h.update(json.dumps(self._meta(), sort_keys=True).encode())
        h.update(b"\0")
        h.update(np.ascontiguousarray(self.values, dtype="<f8").tobytes())
        return h.hexdigest()

    def to_csv(self, path) -> Path:
        """Write the design to ``path``.

        The file starts with ``#`` comment lines holding the metadata as JSON
        and the fingerprint, then one row per sample: ``sample``, one column
        per parameter name (values), then ``u:<name>`` columns (unit points).
        Floats are written with 17 significant digits so that
        :meth:`from_csv` gives back identical arrays.

        Returns
        -------
        pathlib.Path
            The path written.
        """
        path = Path(path)
        path.write_text(self.to_csv_text(), newline="")
        return path

    def to_csv_text(self) -> str:
        """The text :meth:`to_csv` writes.

        The rows are formatted here, ``"%.17g"`` per value as pandas' ``to_csv`` with that
        ``float_format`` does, character for character (a test checks it), in less than half its
        time (a Sobol' design of the main study, 1.2 million values: 0.65 s, 1.53 s by pandas);
        a design with a non-finite value goes through pandas."""
        frame = self.to_frame()
        unit = pd.DataFrame(self.unit, columns=[f"u:{n}" for n in self.names], index=frame.index)
        table = pd.concat([frame, unit], axis=1)
        lines = [_HEADER, f"# meta: {json.dumps(self._meta(), sort_keys=True)}",
                 f"# fingerprint: {self.fingerprint()}"]
        head = "\n".join(lines) + "\n"
        values = table.to_numpy(dtype=float)
        if not np.isfinite(values).all():
            return head + table.to_csv(float_format="%.17g", lineterminator="\n")
        body = [f"{i}," + ",".join(["%.17g" % v for v in row]) for i, row in enumerate(values.tolist())]
        return head + table.iloc[:0].to_csv(lineterminator="\n") + "\n".join(body) + ("\n" if body else "")

    @classmethod
    def from_csv(cls, path) -> "SampleDesign":
        """Read a design written by :meth:`to_csv`, checking its fingerprint.

        Raises
        ------
        InputError
            Missing file, not a design file, or a fingerprint that does not
            match the data (the file was edited: remove the fingerprint line
            to accept the edit deliberately).
        """
        path = Path(path)
        if not path.is_file():
            raise InputError(f"sample design file {str(path)!r} does not exist")
        meta, stored, skip = None, None, 0
        with path.open() as fh:
            for line in fh:
                if not line.startswith("#"):
                    break
                skip += 1
                if line.startswith("# meta: "):
                    meta = json.loads(line[len("# meta: "):])
                elif line.startswith("# fingerprint: "):
                    stored = line[len("# fingerprint: "):].strip()
        if meta is None:
            raise InputError(f"sample design file {str(path)!r}: no '# meta:' header; expected a file written by SampleDesign.to_csv")
        # read as text and convert with exact (correctly rounded) parsing, so that the
        # 17-digit floats round-trip bit for bit whatever pandas' parser defaults are
        frame = pd.read_csv(path, skiprows=skip, index_col="sample", dtype=str)
        names = list(meta["names"])
        ucols = [f"u:{n}" for n in names]
        missing = [c for c in names + ucols if c not in frame.columns]
        if missing:
            raise InputError(f"sample design file {str(path)!r}: missing columns {missing}")
        design = cls(
            names=tuple(names),
            unit=frame[ucols].to_numpy(dtype=str).astype(float),
            values=frame[names].to_numpy(dtype=str).astype(float),
            method=meta["method"],
            seed=meta["seed"],
            n_base=meta.get("n_base"),
            calc_second_order=meta.get("calc_second_order"),
            options=meta.get("options") or {},
        )
        if stored is not None and stored != design.fingerprint():
            raise InputError(
                f"sample design file {str(path)!r}: fingerprint {stored[:12]}... does not match the "
                f"data ({design.fingerprint()[:12]}...); expected an unedited design file"
            )
        return design


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InputError(f"sample design: field 'seed' = {seed!r}; expected a non-negative integer")
    return int(seed)


def _check_n(method: str, n) -> int:
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise InputError(f"design {method!r}: field 'n' = {n!r}; expected a positive integer")
    return int(n)


def _is_power_of_two(n: int) -> bool:
    return n >= 1 and n & (n - 1) == 0


def _options(method: str, opts: dict) -> dict:
    allowed = _OPTIONS[method]
    unknown = sorted(set(opts) - set(allowed))
    if unknown:
        raise InputError(
            f"design {method!r}: unknown option(s) {unknown}; expected options among {sorted(allowed)}"
        )
    return {**allowed, **opts}


def expected_rows(space: ParameterSpace, method: str, n: int, **opts) -> int:
    """Number of rows (model runs) :func:`make_design` will produce.

    Parameters
    ----------
    space : ParameterSpace
    method : str
        One of :data:`METHODS`.
    n : int
        As in :func:`make_design`.
    **opts
        Method options (``calc_second_order``, ``optimal_trajectories``).
    """
    if method not in METHODS:
        raise InputError(f"design: field 'method' = {method!r}; expected one of {list(METHODS)}")
    n = _check_n(method, n)
    o = _options(method, opts)
    d = space.n_groups
    if method == "saltelli":
        return n * (2 * d + 2 if o["calc_second_order"] else d + 2)
    if method == "morris":
        return (d + 1) * (o["optimal_trajectories"] or n)
    return n


def make_design(space: ParameterSpace, method: str, n: int, seed: int, **opts) -> SampleDesign:
    """Generate a sample design.

    Parameters
    ----------
    space : ParameterSpace
        Parameters to sample (their order is the column order).
    method : {"monte_carlo", "lhs", "sobol_qmc", "saltelli", "morris"}
        Design type; see the module docstring.
    n : int
        Number of points (``monte_carlo``, ``lhs``, ``sobol_qmc``), base
        sample ``N`` (``saltelli``, a power of two) or number of trajectories
        (``morris``).
    seed : int
        Non-negative integer seed; the design depends on nothing else.
    **opts
        Method options: ``lhs``: ``scramble``, ``optimization``;
        ``saltelli``: ``calc_second_order``; ``morris``: ``num_levels``,
        ``optimal_trajectories``, ``local_optimization``.

    Returns
    -------
    SampleDesign

    Raises
    ------
    InputError
        Unknown method or option, bad ``n`` or ``seed``, Saltelli ``N`` not a
        power of two (the message lists the nearest powers), a correlated
        space for ``saltelli``/``morris``.

    Warns
    -----
    UserWarning
        ``sobol_qmc`` with ``n`` not a power of two.
    """
    if not isinstance(space, ParameterSpace):
        raise InputError(f"design: field 'space' = {space!r}; expected a ParameterSpace")
    if method not in METHODS:
        raise InputError(f"design: field 'method' = {method!r}; expected one of {list(METHODS)}")
    n = _check_n(method, n)
    seed = _check_seed(seed)
    o = _options(method, opts)
    k = space.dimension
    n_base = None
    second = None

    if method == "monte_carlo":
        unit = np.random.default_rng(seed).random((n, k))
    elif method == "lhs":
        sampler = qmc.LatinHypercube(d=k, scramble=bool(o["scramble"]),
                                     optimization=o["optimization"], rng=seed)
        unit = sampler.random(n)
    elif method == "sobol_qmc":
        m = math.ceil(math.log2(n))
        if not _is_power_of_two(n):
            warnings.warn(
                f"design 'sobol_qmc': n = {n} is not a power of two; the Sobol' sequence is balanced "
                f"only for powers of two (nearest: {2 ** (m - 1)} or {2 ** m}); using its first {n} points",
                UserWarning,
                stacklevel=2,
            )
        unit = qmc.Sobol(d=k, scramble=True, rng=seed).random_base2(m)[:n]
    elif method == "saltelli":
        unit, n_base, second = _saltelli(space, n, seed, o)
    else:  # morris
        unit, n_base = _morris(space, n, seed, o)

    options = {key: val for key, val in o.items() if key != "calc_second_order"}
    return SampleDesign(
        names=space.names,
        unit=unit,
        values=space.transform(unit),
        method=method,
        seed=seed,
        n_base=n_base,
        calc_second_order=second,
        options=options,
    )


def replicate_seed(seed: int, replicate: int) -> int:
    """Seed of replicate ``replicate`` of a replicated design: ``seed`` itself for replicate 0,
    else a 32-bit integer drawn by ``numpy.random.SeedSequence([seed, replicate])``."""
    seed = _check_seed(seed)
    if isinstance(replicate, bool) or not isinstance(replicate, numbers.Integral) or replicate < 0:
        raise InputError(f"replicated design: field 'replicate' = {replicate!r}; expected a non-negative integer")
    if replicate == 0:
        return seed
    return int(np.random.SeedSequence([seed, int(replicate)]).generate_state(1)[0])


def make_replicated_designs(space: ParameterSpace, method: str, n: int, seed: int, replicates: int,
                            **opts) -> tuple:
    """R independently scrambled designs of the same method and size (randomized QMC).

    Parameters
    ----------
    space, method, n, seed, **opts
        As in :func:`make_design`; ``method`` must be a scrambled QMC design (``saltelli`` or
        ``sobol_qmc``).
    replicates : int
        Number R >= 1 of designs; replicate 0 is ``make_design(space, method, n, seed, **opts)``.

    Returns
    -------
    tuple of SampleDesign
        R designs, seeds ``replicate_seed(seed, r)``.
    """
    if method not in ("saltelli", "sobol_qmc"):
        raise InputError(
            f"replicated design: field 'method' = {method!r}; expected a scrambled QMC design "
            "('saltelli' or 'sobol_qmc')"
        )
    if isinstance(replicates, bool) or not isinstance(replicates, numbers.Integral) or replicates < 1:
        raise InputError(f"replicated design: field 'replicates' = {replicates!r}; expected a positive integer")
    return tuple(make_design(space, method, n, replicate_seed(seed, r), **opts) for r in range(int(replicates)))


def _saltelli(space: ParameterSpace, n: int, seed: int, o: dict):
    from SALib.sample import sobol as salib_sobol

    space.require_independent("saltelli")
    if not _is_power_of_two(n):
        lower = 2 ** math.floor(math.log2(n))
        raise InputError(
            f"design 'saltelli': field 'n' (base sample N) = {n}; expected a power of two, "
            f"e.g. {lower} or {2 * lower}"
        )
    second = bool(o["calc_second_order"])
    unit = salib_sobol.sample(
        space.to_salib_problem(), n, calc_second_order=second, scramble=True, skip_values=0, seed=seed
    )
    return unit, n, second


def _morris(space: ParameterSpace, n: int, seed: int, o: dict):
    from SALib.sample import morris as salib_morris

    space.require_independent("morris")
    p = o["num_levels"]
    if isinstance(p, bool) or not isinstance(p, numbers.Integral) or p < 2 or p % 2:
        raise InputError(f"design 'morris': option 'num_levels' = {p!r}; expected an even integer >= 2")
    t = o["optimal_trajectories"]
    if t is not None and (isinstance(t, bool) or not isinstance(t, numbers.Integral) or not 2 <= t < n):
        raise InputError(
            f"design 'morris': option 'optimal_trajectories' = {t!r}; expected None or an integer "
            f"in [2, n) with n = {n}"
        )
    if n < 2:
        raise InputError(f"design 'morris': field 'n' (trajectories) = {n}; expected at least 2")
    grid = salib_morris.sample(
        space.to_salib_problem(), n, num_levels=int(p), optimal_trajectories=t,
        local_optimization=bool(o["local_optimization"]), seed=seed,
    )
    unit = (np.rint(grid * (p - 1)) + 0.5) / p
    return unit, n


# ----------------------------------------------------------------------------- streamed Saltelli design
@dataclass(frozen=True, eq=False)
class SaltelliStream:
    """A Saltelli design made block by block, never held whole (a million-row Sobol' study).

    Rows ``[a, b)`` of :meth:`values` equal ``make_design(space, "saltelli", n, seed,
    calc_second_order=...).values[a:b]`` bit for bit (tested), but only the ``N x 2D`` base
    sequence is kept (SALib's ``qmc.Sobol(d=2D, scramble=True, seed).random(N)``, 8 MB for
    N = 8192, D = 60) with its physical values (mapped once by the space's marginals, another
    8 MB); a block's ``2D + 2`` (or ``D + 2``) rows are mixed from them on request, as SALib
    writes them (A, the AB_j, the BA_j with second order, B). Each entry of a row is an entry of
    A or B, and an independent space maps entries one by one, so the mixed values are the mapped
    rows. SALib's own sampler loops in Python over every entry and returns the whole array; this
    makes the rows of a chunk in a few vectorized operations, with no ``ppf`` call per chunk.

    Build it with :func:`saltelli_stream` (same checks as :func:`make_design`).
    """

    space: ParameterSpace
    n_base: int
    seed: int
    calc_second_order: bool
    base: np.ndarray  # (N, 2D) unit points: columns :D are A, D: are B
    base_values: np.ndarray  # (N, 2D) their physical values (the marginals' ppf, once)
    switch: np.ndarray  # (Dg, D) bool: the columns that group g takes from the other matrix

    @property
    def n_groups(self) -> int:
        return self.switch.shape[0]

    @property
    def step(self) -> int:
        """Rows per base block: ``2 Dg + 2`` with second order, else ``Dg + 2``."""
        return (2 if self.calc_second_order else 1) * self.n_groups + 2

    @property
    def n_samples(self) -> int:
        return self.n_base * self.step

    @property
    def names(self) -> tuple[str, ...]:
        return self.space.names

    def unit_rows(self, start: int, stop: int) -> np.ndarray:
        """Unit-hypercube rows ``start .. stop`` (any row range, in SALib's order)."""
        return self.rows(start, stop).unit()

    def values(self, start: int, stop: int) -> np.ndarray:
        """Physical values of rows ``start .. stop`` (the space's marginal ``ppf``, row by row)."""
        return self.rows(start, stop).values()

    def rows(self, start: int, stop: int) -> "SaltelliRows":
        """A small picklable task for rows ``start .. stop``: the base rows of their blocks only
        (what a worker needs to write them; the whole base sequence never travels)."""
        start, stop = int(start), int(stop)
        if not 0 <= start <= stop <= self.n_samples:
            raise InputError(f"Saltelli stream: rows {start}..{stop}; expected 0 <= start <= stop <= {self.n_samples}")
        s = self.step
        b0, b1 = start // s, -(-stop // s)
        return SaltelliRows(self.switch, self.calc_second_order, np.array(self.base[b0:b1]),
                            np.array(self.base_values[b0:b1]),
                            start - b0 * s, stop - start)

    def fingerprint(self) -> str:
        """SHA-256 of the method, seed, size, names and the base sequence (which fixes every row)."""
        h = hashlib.sha256()
        meta = {"method": "saltelli_stream", "seed": self.seed, "n_base": self.n_base,
                "calc_second_order": self.calc_second_order, "names": list(self.names),
                "groups": None if self.space.group_of is None else list(self.space.group_of)}
        h.update(json.dumps(meta, sort_keys=True).encode())
        h.update(b"\0")
        h.update(np.ascontiguousarray(self.base, dtype="<f8").tobytes())
        # the marginals map the unit rows to the values
        h.update(repr([(p.name, repr(p.distribution)) for p in self.space.parameters]).encode())
        return h.hexdigest()


@dataclass(frozen=True, eq=False)
class SaltelliRows:
    """Rows ``offset .. offset + n`` of the Saltelli blocks whose base rows are ``base`` (unit
    points) and ``base_values`` (their physical values)."""

    switch: np.ndarray
    calc_second_order: bool
    base: np.ndarray  # (n_blocks, 2D)
    base_values: np.ndarray  # (n_blocks, 2D)
    offset: int
    n: int

    def _mix(self, base: np.ndarray) -> np.ndarray:
        D = base.shape[1] // 2
        g = self.switch.shape[0]
        s = (2 if self.calc_second_order else 1) * g + 2
        A, B = base[:, :D], base[:, D:]
        out = np.empty((base.shape[0], s, D))
        out[:, 0] = A
        for k in range(g):
            out[:, 1 + k] = np.where(self.switch[k], B, A)
            if self.calc_second_order:
                out[:, 1 + g + k] = np.where(self.switch[k], A, B)
        out[:, s - 1] = B
        return out.reshape(-1, D)[self.offset:self.offset + self.n]

    def unit(self) -> np.ndarray:
        return self._mix(self.base)

    def values(self) -> np.ndarray:
        return self._mix(self.base_values)


def saltelli_stream(space: ParameterSpace, n: int, seed: int, *, calc_second_order: bool = False) -> SaltelliStream:
    """The streamed twin of ``make_design(space, "saltelli", n, seed, calc_second_order=...)``.

    Raises
    ------
    InputError
        As :func:`make_design` for ``saltelli``: bad ``n`` (a power of two) or ``seed``, a
        correlated space.
    """
    if not isinstance(space, ParameterSpace):
        raise InputError(f"design: field 'space' = {space!r}; expected a ParameterSpace")
    n = _check_n("saltelli", n)
    seed = _check_seed(seed)
    space.require_independent("saltelli")
    if not _is_power_of_two(n):
        lower = 2 ** math.floor(math.log2(n))
        raise InputError(
            f"design 'saltelli': field 'n' (base sample N) = {n}; expected a power of two, "
            f"e.g. {lower} or {2 * lower}"
        )
    D = space.dimension
    # the base sequence exactly as SALib.sample.sobol.sample draws it (scramble=True, skip_values=0)
    base = qmc.Sobol(d=2 * D, scramble=True, seed=seed).random(n)  # seed=, as SALib (rng= draws differently)
    groups = space.group_of
    if groups is None:
        switch = np.eye(D, dtype=bool)
    else:
        names = list(pd.unique(np.asarray(groups)))
        switch = np.array([[groups[j] == g for j in range(D)] for g in names], dtype=bool)
    # every row of the design takes each column from A or from B, and the marginals map each
    # entry on its own (an independent space), so the values of A and B are computed once here
    # and a chunk's rows are mixed from them: no ppf call per chunk (about 1 ms each)
    base_values = np.concatenate([space.transform(base[:, :D]), space.transform(base[:, D:])], axis=1)
    base.setflags(write=False)
    base_values.setflags(write=False)
    return SaltelliStream(space, n, seed, bool(calc_second_order), base, base_values, switch)
