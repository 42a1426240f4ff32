"""Study file -> settings: ``[study]``, ``[sampling]``, ``[run]``, ``[outputs]``, ``[levels]``.

Frozen dataclasses, one per section; the keys, units and defaults are documented in
``docs/study_file.md``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from .config_reader import Table

__all__ = ["StudyInfo", "StudyIdentity", "read_info", "STUDY_KINDS", "DesignSettings", "RunSettings",
           "ToleranceRequest", "OutputSettings", "LevelSettings", "read_sampling", "read_run", "read_outputs",
           "read_levels"]

CHANNELS = ("accel", "force", "modal", "free_accel")
BANDS = ("third_octave", "sixth_octave", "octave", "none")
BACKENDS = ("loky", "dask")
TOLERANCE_KINDS = ("normal", "assumed_spread", "distribution_free", "prediction")
EXCEEDANCE_SPECS = ("qualification", "acceptance", "blanket", "generic")
STATISTIC_METHODS = ("normal", "assumed_spread", "distribution_free", "percentile")
GENERIC_LEVELS = ("gevs", "none")
MC_METHODS = ("monte_carlo", "lhs", "sobol_qmc")
DEFAULT_PERCENTILES = (50.0, 84.0, 95.0, 97.7, 99.0)
_STAT_RE = re.compile(r"^P(\d+(?:\.\d+)?)(?:/(\d+(?:\.\d+)?))?$")


#: study kinds: ``uq`` (the uncertainty study), ``two_dof`` (paper Sec. II), ``metop_panel_fe`` and
#: its synonym ``fe_validation`` (impedance/mobility against CalculiX, paper Sec. IV)
STUDY_KINDS = ("uq", "two_dof", "metop_panel_fe", "fe_validation")
#: characters a study name may not hold (it names the results folder)
_BAD_NAME_RE = re.compile(r"[/\\\x00-\x1f]|^\.")


def _is_power_of_two(n: int) -> bool:
    return n >= 1 and n & (n - 1) == 0


# --------------------------------------------------------------------------- study
@dataclass(frozen=True)
class StudyInfo:
    """``[study]``: name [-] (names the results folder), kind and free description."""

    name: str
    kind: str = "uq"
    description: str = ""


class StudyIdentity:
    """What every study object says about itself (mixed into each kind's frozen dataclass).

    Subclasses have the fields ``path`` (the study file, or None for a study given as a dict or
    TOML text), ``text`` (its TOML text), ``sha256`` and ``info`` (:class:`StudyInfo`).
    """

    @property
    def name(self) -> str:
        """Study name: the results folder is ``<results_root>/<name>``."""
        return self.info.name

    @property
    def kind(self) -> str:
        """``[study] kind``."""
        return self.info.kind

    @property
    def file_name(self) -> str:
        """The study file's name, or ``"<python>"`` for a study given as a dict or TOML text."""
        return self.path.name if self.path is not None else "<python>"


def read_info(root: Table, default_name: str | None, kind: str) -> StudyInfo | None:
    """``[study]`` (name defaults to the file's stem; a dict or TOML text must give one)."""
    t = root.table("study", ("name", "kind", "description"), default=None)
    if t is None:
        if default_name is None:
            root.add("study", "missing; expected [study] with a name (a study given as a dict or TOML text "
                     "has no file name to take it from)")
            return None
        return StudyInfo(default_name, kind)
    if default_name is None and not t.has("name"):
        t.add("name", "missing; expected a name (a study given as a dict or TOML text has no file name to take "
              "it from)")
    name = t.string("name", default_name)
    if name is not None and _BAD_NAME_RE.search(name):
        t.add("name", f"{name!r} cannot name a results folder; expected no '/', '\\', control characters "
              "or leading '.'")
        name = None
    desc = t.string("description", "", nonempty=False)
    if None in (name, desc):
        return None
    return StudyInfo(name, kind, desc)


# --------------------------------------------------------------------------- sampling
@dataclass(frozen=True)
class DesignSettings:
    """One sample design of ``[sampling.<name>]``.

    Attributes
    ----------
    name : {"monte_carlo", "sobol", "morris"}
        What the design is for: envelopes and statistics, Sobol' indices, Morris screening.
    method : str
        :func:`impmob_uq.uq.sampling.make_design` method (``lhs``, ``saltelli``, ``morris``, ...).
    n : int
        Points (Monte Carlo), base sample N (Sobol', a power of two) or trajectories (Morris).
    seed : int
        Seed of this design.
    options : dict
        Method options passed to ``make_design``.
    adaptive : dict
        Adaptive Sobol' design (``target_width``, ``top``, ``max_n_base``); empty if fixed.
    replicates : int
        Independently scrambled designs of the same size (randomized-QMC intervals, Sobol'
        only); 1 = the study's design alone with bootstrap intervals.
    streamed : bool
        Sobol' only: the design is made chunk by chunk and the indices come from sums
        accumulated chunk by chunk (:mod:`impmob_uq.study.sobol_streamed`); no per-sample table.
    blocks_per_chunk : int
        Streamed Sobol' design: whole Saltelli base blocks per chunk (one task, one stored file).
    """

    name: str
    method: str
    n: int
    seed: int
    options: dict = field(default_factory=dict)
    adaptive: dict = field(default_factory=dict)
    replicates: int = 1
    streamed: bool = False
    blocks_per_chunk: int = 16

    def expected_rows(self, space) -> int:
        """Model runs the design needs [-]."""
        from ..uq.sampling import expected_rows

        return expected_rows(space, self.method, self.n, **self.options)

    def make(self, space):
        """The :class:`~impmob_uq.uq.sampling.SampleDesign` over ``space``."""
        from ..uq.sampling import make_design

        return make_design(space, self.method, self.n, self.seed, **self.options)


def read_sampling(root: Table) -> tuple[int | None, dict[str, DesignSettings]]:
    t = root.table("sampling", ("seed", "monte_carlo", "sobol", "morris"))
    if t is None:
        return None, {}
    seed = t.integer("seed", ge=0)
    designs = {}
    mc = t.table("monte_carlo", ("method", "n", "seed", "scramble", "optimization"), default=None)
    if mc is not None:
        method = mc.string("method", "lhs", choices=MC_METHODS)
        n = mc.integer("n", ge=2)
        s = mc.integer("seed", seed, ge=0)
        opts, opts_ok = {}, True
        if method == "lhs":
            sc = mc.boolean("scramble", True)
            opt = mc.string("optimization", "none", choices=("none", "random-cd", "lloyd"))
            opts_ok = sc is not None and opt is not None
            opts = {"scramble": sc, "optimization": None if opt == "none" else opt}
        else:
            for k in ("scramble", "optimization"):
                if mc.has(k):
                    mc.add(k, f"only used with method 'lhs', not {method!r}")
        if method == "sobol_qmc" and n is not None and not _is_power_of_two(n):
            mc.add("n", f"{n} is not a power of two; expected a power of two for method 'sobol_qmc' "
                   f"(e.g. {2 ** (n.bit_length() - 1)} or {2 ** n.bit_length()})")
            n = None
        if None not in (method, n, s) and opts_ok:
            designs["monte_carlo"] = DesignSettings("monte_carlo", method, n, s, opts)
    sb = t.table("sobol", ("n_base", "second_order", "seed", "target_width", "max_n_base", "top", "interval",
                           "replicates", "streamed", "blocks_per_chunk"), default=None)
    if sb is not None:
        n = sb.integer("n_base", ge=2)
        second = sb.boolean("second_order", False)
        s = sb.integer("seed", None if seed is None else seed + 1, ge=0)
        width = sb.number("target_width", None, gt=0, le=2)
        top = sb.integer("top", 3, ge=1)
        n_max = sb.integer("max_n_base", None, ge=2)
        interval = sb.string("interval", "replicates", choices=("replicates", "bootstrap"))
        reps = sb.integer("replicates", 8, ge=3)
        if interval == "bootstrap" and sb.has("replicates"):
            sb.add("replicates", "only used with interval = 'replicates', not 'bootstrap'")
        streamed = sb.boolean("streamed", False)
        blocks = sb.integer("blocks_per_chunk", 16, ge=1)
        if streamed is False and sb.has("blocks_per_chunk"):
            sb.add("blocks_per_chunk", "only used with streamed = true")
        if streamed and width is not None:
            sb.add("streamed", "true cannot be combined with target_width (the adaptive design doubles N and "
                   "re-estimates the indices on the whole sample, which the streamed sums cannot); expected "
                   "streamed = false, or no target_width / max_n_base / top")
            streamed = None
        if n is not None and not _is_power_of_two(n):
            sb.add("n_base", f"{n} is not a power of two; expected a power of two such as "
                   f"{2 ** (n.bit_length() - 1)} or {2 ** n.bit_length()} (Saltelli/Sobol' sequence balance)")
            n = None
        if n_max is not None and (not _is_power_of_two(n_max) or (n is not None and n_max < n)):
            sb.add("max_n_base", f"{n_max}; expected a power of two >= n_base")
            n_max = None
        adaptive = {}
        if width is not None:
            adaptive = {"target_width": width, "top": top, "max_n_base": n_max or (None if n is None else 8 * n)}
        elif sb.has("max_n_base") or sb.has("top"):
            sb.add("target_width", "needed when max_n_base or top is given (the adaptive Sobol' design)")
        if None not in (n, second, s, interval, reps, streamed, blocks):
            designs["sobol"] = DesignSettings("sobol", "saltelli", n, s, {"calc_second_order": second}, adaptive,
                                              reps if interval == "replicates" else 1, streamed, blocks)
    mo = t.table("morris", ("trajectories", "levels", "optimal_trajectories", "seed"), default=None)
    if mo is not None:
        n = mo.integer("trajectories", ge=2)
        levels = mo.integer("levels", 4, ge=2)
        opt = mo.integer("optimal_trajectories", None, ge=2)
        s = mo.integer("seed", None if seed is None else seed + 2, ge=0)
        if levels is not None and levels % 2:
            mo.add("levels", f"{levels} is odd; expected an even number of grid levels (e.g. 4 or 6)")
            levels = None
        if opt is not None and n is not None and opt >= n:
            mo.add("optimal_trajectories", f"{opt} is not below trajectories = {n}; expected fewer")
            opt = None
        if None not in (n, levels, s) and not (mo.has("optimal_trajectories") and opt is None):
            designs["morris"] = DesignSettings("morris", "morris", n, s,
                                               {"num_levels": levels, "optimal_trajectories": opt})
    if mc is None and sb is None and mo is None:
        t.add(None, "no design; give at least one of [sampling.monte_carlo], [sampling.sobol], [sampling.morris]")
    return seed, designs


# --------------------------------------------------------------------------- run
@dataclass(frozen=True)
class RunSettings:
    """``[run]``: how samples are evaluated.

    Attributes
    ----------
    n_jobs : int
        Worker processes (-1 = all cores).
    backend : {"loky", "dask"}
    scheduler_address : str or None
        Dask scheduler (``"tcp://host:8786"``); None starts a local cluster.
    chunk_size : int
        Samples solved per batched call.
    """

    n_jobs: int = 1
    backend: str = "loky"
    scheduler_address: str | None = None
    chunk_size: int = 256


def read_run(root: Table) -> RunSettings | None:
    t = root.table("run", ("n_jobs", "backend", "scheduler_address", "chunk_size"), default=None)
    if t is None:
        return RunSettings()
    n_jobs = t.integer("n_jobs", 1, ge=-1)
    if n_jobs == 0:
        t.add("n_jobs", "0 workers; expected a positive count or -1 for all cores")
        n_jobs = None
    backend = t.string("backend", "loky", choices=BACKENDS)
    addr = t.string("scheduler_address", None)
    if addr is not None and backend == "loky":
        t.add("scheduler_address", "only used with backend = 'dask'")
        addr = None
    chunk = t.integer("chunk_size", 256, ge=1)
    if None in (n_jobs, backend, chunk):
        return None
    return RunSettings(n_jobs, backend, addr, chunk)


# --------------------------------------------------------------------------- outputs
@dataclass(frozen=True)
class ToleranceRequest:
    """One statistical limit to report (``[[outputs.tolerance]]``).

    Attributes
    ----------
    kind : {"normal", "assumed_spread", "distribution_free", "prediction"}
    beta : float [-]
        Population fraction covered (unused by ``prediction``).
    gamma : float [-]
        Confidence.
    sigma_db : float or None [dB]
        Assumed spread (``assumed_spread`` only).
    """

    kind: str
    beta: float
    gamma: float
    sigma_db: float | None = None

    @property
    def label(self) -> str:
        if self.kind == "prediction":
            return f"prediction {100 * self.gamma:g}"
        return f"P{100 * self.beta:g}/{100 * self.gamma:g} {self.kind}"


DEFAULT_TOLERANCE = (ToleranceRequest("normal", 0.95, 0.50), ToleranceRequest("normal", 0.99, 0.90))


@dataclass(frozen=True)
class OutputSettings:
    """``[outputs]``: which channels and statistics to produce.

    Attributes
    ----------
    channels : tuple of str
        Response quantities: ``accel``, ``force``, ``modal``, ``free_accel``.
    percentiles : tuple of float [%]
        Percentile envelopes, e.g. (50, 84, 95, 97.7, 99).
    keep_psd : bool
        Store every sample's PSDs (large) besides the summaries.
    bands : str
        Band levels: ``third_octave``, ``sixth_octave``, ``octave`` or ``none``.
    tolerance : tuple of ToleranceRequest
    exceedance : tuple of str
        Specs whose exceedance probability is reported: ``qualification``, ``acceptance``,
        ``blanket``, ``generic``.
    exceedance_confidence : float [-]
        Confidence of the Clopper-Pearson interval of the exceedance probabilities.
    """

    channels: tuple[str, ...] = ("accel", "force", "modal")
    percentiles: tuple[float, ...] = DEFAULT_PERCENTILES
    keep_psd: bool = False
    bands: str = "third_octave"
    tolerance: tuple[ToleranceRequest, ...] = DEFAULT_TOLERANCE
    exceedance: tuple[str, ...] = EXCEEDANCE_SPECS
    exceedance_confidence: float = 0.95

    @property
    def percentile_fractions(self) -> tuple[float, ...]:
        """Percentiles as fractions [-] (what :mod:`impmob_uq.stats` takes)."""
        return tuple(p / 100.0 for p in self.percentiles)


def read_outputs(root: Table) -> OutputSettings | None:
    t = root.table("outputs", ("channels", "percentiles", "keep_psd", "bands", "tolerance", "exceedance",
                               "exceedance_confidence"), default=None)
    if t is None:
        return OutputSettings()
    d = OutputSettings()
    channels = t.string_list("channels", list(d.channels), choices=CHANNELS)
    pct = t.number_list("percentiles", list(d.percentiles), gt=0, lt=100, increasing=True)
    keep = t.boolean("keep_psd", d.keep_psd)
    bands = t.string("bands", d.bands, choices=BANDS)
    exc = t.string_list("exceedance", list(d.exceedance), choices=EXCEEDANCE_SPECS, min_length=0)
    conf = t.number("exceedance_confidence", d.exceedance_confidence, gt=0, lt=1)
    tol, ok = [], True
    if t.has("tolerance"):
        for tt in t.tables("tolerance", ("kind", "beta", "gamma", "sigma_db")):
            kind = tt.string("kind", choices=TOLERANCE_KINDS)
            beta = tt.number("beta", 0.95, gt=0, lt=1)
            gamma = tt.number("gamma", 0.95 if kind == "prediction" else 0.50, gt=0, lt=1)
            sigma = tt.number("sigma_db", 3.0 if kind == "assumed_spread" else None, unit="dB", gt=0)
            if kind not in (None, "assumed_spread") and tt.has("sigma_db"):
                tt.add("sigma_db", f"only used with kind 'assumed_spread', not {kind!r}")
            if kind == "prediction" and tt.has("beta"):
                tt.add("beta", "not used by kind 'prediction' (a prediction limit has a confidence only)")
            if None in (kind, beta, gamma):
                ok = False
                continue
            tol.append(ToleranceRequest(kind, beta, gamma, sigma))
    else:
        tol = list(d.tolerance)
    if None in (channels, pct, keep, bands, exc, conf) or not ok:
        return None
    return OutputSettings(tuple(channels), tuple(pct), keep, bands, tuple(tol), tuple(exc), conf)


# --------------------------------------------------------------------------- levels
@dataclass(frozen=True)
class LevelSettings:
    """``[levels]``: from statistics to test levels.

    Attributes
    ----------
    statistic : str
        Maximum expected level, ``"P95/50"`` (beta/gamma in %) or ``"P95"`` (a percentile).
    beta, gamma : float [-]
        Parsed from ``statistic`` (gamma None for a plain percentile).
    statistic_method : str
        How the statistic is computed: ``normal`` (tolerance limit on log PSD),
        ``assumed_spread``, ``distribution_free`` or ``percentile``.
    margin_db : float [dB]
        Qualification = maximum expected level + margin.
    max_breakpoints : int
    min_slope_db_oct, max_slope_db_oct : float [dB/oct]
    smoothing_octave : float or None [oct]
        Max-hold band width before enveloping (None: none).
    blanket_factor_db : tuple of float [dB]
        Blanket factors on the enveloped bare-carrier level to compare with.
    generic_spec : str or None
        ``"gevs"`` (GEVS component qualification) or None.
    force_limits : bool
    modal : bool
        Also derive levels for the equipment modal masses.
    trade_table : bool
        Also envelope every unit's statistic for each breakpoint count x slope limit of
        ``trade_breakpoints`` x ``trade_slopes_db_oct`` (``levels/trade_<unit>.csv``; about 1 s
        per envelope).
    trade_breakpoints : tuple of int
    trade_slopes_db_oct : tuple of float [dB/oct]
        Symmetric slope limits of the trade table.
    load_factors : bool
        Write the design load factors (``levels/load_factors.csv``).
    mass_acceleration_curve : tuple of (mass_kg, load_factor_g) or None
        JPL-style mass-acceleration curve to compare the load factors with.
    """

    statistic: str = "P95/50"
    beta: float = 0.95
    gamma: float | None = 0.50
    statistic_method: str = "normal"
    margin_db: float = 3.0
    max_breakpoints: int = 8
    min_slope_db_oct: float = -25.0
    max_slope_db_oct: float = 25.0
    smoothing_octave: float | None = 1.0 / 6.0
    blanket_factor_db: tuple[float, ...] = (3.0, 6.0)
    generic_spec: str | None = "gevs"
    force_limits: bool = True
    modal: bool = False
    trade_table: bool = False
    trade_breakpoints: tuple[int, ...] = (4, 6, 8, 12, 20, 30)
    trade_slopes_db_oct: tuple[float, ...] = (12.0, 25.0, 48.0, 100.0)
    load_factors: bool = True
    mass_acceleration_curve: tuple[tuple[float, float], ...] | None = None


def read_levels(root: Table) -> LevelSettings | None:
    t = root.table("levels", ("statistic", "statistic_method", "margin_db", "max_breakpoints",
                              "min_slope_db_oct", "max_slope_db_oct", "smoothing_octave", "blanket_factor_db",
                              "generic_spec", "force_limits", "modal", "trade_table", "trade_breakpoints",
                              "trade_slopes_db_oct", "load_factors", "mass_acceleration_curve"), default=None)
    if t is None:
        return LevelSettings()
    d = LevelSettings()
    stat = t.string("statistic", d.statistic)
    beta, gamma = d.beta, d.gamma
    if stat is not None:
        m = _STAT_RE.match(stat.strip())
        if not m or not 0 < float(m.group(1)) < 100 or (m.group(2) and not 0 < float(m.group(2)) < 100):
            t.add("statistic", f"{stat!r} does not parse; expected 'P<beta>/<gamma>' in % such as 'P95/50' or "
                  "'P99/90', or a percentile 'P95'")
            stat = None
        else:
            beta = float(m.group(1)) / 100.0
            gamma = float(m.group(2)) / 100.0 if m.group(2) else None
    method = t.string("statistic_method", d.statistic_method if gamma is not None else "percentile",
                      choices=STATISTIC_METHODS)
    if method == "percentile" and gamma is not None and t.has("statistic_method"):
        t.add("statistic_method", f"'percentile' takes a statistic without confidence ('P{100 * beta:g}'), "
              f"not {stat!r}")
        method = None
    if method not in (None, "percentile") and gamma is None and stat is not None:
        t.add("statistic", f"{stat!r} has no confidence; method {method!r} needs 'P<beta>/<gamma>' (e.g. "
              f"'P{100 * beta:g}/50')")
        method = None
    margin = t.number("margin_db", d.margin_db, unit="dB", ge=0)
    nbp = t.integer("max_breakpoints", d.max_breakpoints, ge=2, le=100)
    smin = t.number("min_slope_db_oct", d.min_slope_db_oct, unit="dB/oct", lt=0)
    smax = t.number("max_slope_db_oct", d.max_slope_db_oct, unit="dB/oct", gt=0)
    smooth = t.number("smoothing_octave", d.smoothing_octave, ge=0, le=1)
    blanket = t.number_list("blanket_factor_db", list(d.blanket_factor_db), unit="dB", ge=0, min_length=0)
    generic = t.string("generic_spec", "gevs", choices=GENERIC_LEVELS)
    force = t.boolean("force_limits", d.force_limits)
    modal = t.boolean("modal", d.modal)
    trade = t.boolean("trade_table", d.trade_table)
    counts = t.number_list("trade_breakpoints", list(d.trade_breakpoints), ge=2, le=100, increasing=True)
    if counts is not None and any(c != int(c) for c in counts):
        t.add("trade_breakpoints", f"{counts} holds a non-integer; expected breakpoint counts (integers 2-100)")
        counts = None
    slopes = t.number_list("trade_slopes_db_oct", list(d.trade_slopes_db_oct), unit="dB/oct", gt=0, increasing=True)
    lf = t.boolean("load_factors", d.load_factors)
    mac = t.number_rows("mass_acceleration_curve", None, columns=("mass_kg", "load_factor_g"), units=("kg", "g"),
                        gt=0)
    if mac is not None and any(b[0] <= a[0] for a, b in zip(mac, mac[1:])):
        t.add("mass_acceleration_curve", "masses are not strictly increasing; expected rows [mass_kg, load_factor_g] "
              "by increasing mass")
        mac = False
    if None in (stat, method, margin, nbp, smin, smax, smooth, blanket, generic, force, modal, trade, counts, slopes,
                lf) or mac is False:
        return None
    return LevelSettings(stat, beta, gamma, method, margin, nbp, smin, smax, smooth or None, tuple(blanket),
                         None if generic == "none" else generic, force, modal, trade, tuple(int(c) for c in counts),
                         tuple(slopes), lf, None if mac is None else tuple(tuple(r) for r in mac))
