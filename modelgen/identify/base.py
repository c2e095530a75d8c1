"""What every estimator shares: options, the prepared law, an application's signals, the
result record and the estimator interface.

Estimators follow the scikit-learn / PySINDy convention: settings in ``__init__``,
``fit(application)`` returns the estimator, learned values carry a trailing underscore
(``params_``, ``covariance_``, ``status_``, ``reason_``, ``strategy_``, ``bands_``,
``diagnostics_``, ``trace_``, ``coefficient_stats_``), ``result()`` packs them into a
picklable :class:`ApplicationFit`. Everything here is plain, picklable data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ApplicationFailure
from .tvr import smooth, smooth_quadratic

STATUSES = ("ok", "non-identifiable", "inadmissible", "failed")


@dataclass(frozen=True)
class FitOptions:
    """Settings of one fit (all picklable numbers and names).

    alpha_mu, alpha_T: TVR weights (s^2, see :mod:`modelgen.identify.tvr`) for the
        coefficient-of-friction column and for every other measured state.
    tau_inputs: time scale (s) of the quadratic smoothing of the controlled inputs.
    trim: fraction of samples left out of the regression at each end (TVR boundary).
    rcond: singular values of a normalised library or Jacobian below ``rcond`` times the
        largest count as exactly degenerate (those parameters are not determined at all).
    max_rel_se: a parameter whose standard error exceeds this fraction of its value is
        reported as not identifiable.
    min_r2: a rate (equation error) or output (least squares) whose fit explains less than
        this fraction of the variance is reported as not determined by the data.
    refine: output error after equation error for laws with states (``--refine``); the
        output-error result is kept where it lowers the output-error cost.
    strategy: "auto" (from the law and the data) or a strategy name; the law file's
        ``[fit] strategy`` applies when this is "auto".
    oe_step: integration and comparison step of the output-error fit, s (the data are
        averaged over each step; 0: every sample).
    oe_initial: initial values of the measured states in the output-error fit: "free"
        (unknowns fitted with the parameters, started at the first averaged sample; the
        default — the smoothed first sample carries the TVR end effect) or "measured"
        (held at the TV-smoothed first sample).
    max_iter: Gauss–Newton iterations of the least-squares strategies.
    trace_points: samples kept in ``ApplicationFit.trace`` (0: no trace).
    tvr_tol: convergence tolerance of the TVR iterations.
    average_step: block length (s) data sampled faster are averaged over before any
        strategy sees them (``--average-step``; None: :data:`AVERAGE_STEP`, 0.01 s); a step
        at or below the sampling step analyses every sample. Positive and at most
        :data:`MAX_AVERAGE_STEP`, else a one-line error.
    slow_misfit: the least-squares fits' covariances count the procedure's slow misfit,
        estimated from its own fits (:mod:`.slow_misfit`; ``--no-slow-misfit``: the noise's
        alone).
    residual_diagnostics: the equation-error regressions' ``correlation_time_<state>``
        diagnostics (the residuals' integrated autocorrelation time, two FFTs per rate;
        nothing else reads them). The study's fit tasks turn them off: its records keep no
        diagnostics but the adequacy statistics (:func:`modelgen.uq.tasks.fit_chunk`).
    """

    alpha_mu: float = 0.003
    alpha_T: float = 0.003
    tau_inputs: float = 0.1
    trim: float = 0.0
    rcond: float = 1e-9
    max_rel_se: float = 1.0
    min_r2: float = 0.1
    refine: bool = False
    strategy: str = "auto"
    oe_step: float = 0.1
    oe_initial: str = "free"
    max_iter: int = 40
    trace_points: int = 500
    tvr_tol: float = 1e-3
    average_step: float | None = None
    slow_misfit: bool = True
    residual_diagnostics: bool = True

    def __post_init__(self):
        if self.average_step is not None:
            check_average_step(self.average_step, "fit option average_step")

    @classmethod
    def coerce(cls, options) -> FitOptions:
        return coerce_options(cls, options, "fit option")


def coerce_options(cls, options, kind: str):
    """``options`` as an instance of the dataclass ``cls``: None gives the defaults, an
    instance passes, a mapping is checked for unknown keys (a one-line error naming ``kind``)."""
    if options is None:
        return cls()
    if isinstance(options, cls):
        return options
    from modelgen.errors import UserError

    unknown = set(options) - set(cls.__dataclass_fields__)
    if unknown:
        raise UserError(f"unknown {kind} {sorted(unknown)[0]!r}")
    return cls(**options)


@dataclass
class PreparedLaw:
    """What a fit needs from a ``FrictionLaw``, derived once; picklable.

    ``law``: the law's :class:`~modelgen.lawsim.facts.LawFacts` (sympy-free; the symbolic
    law, from which casadi graphs are rebuilt per process, is loaded from it on first use)
    or the symbolic law itself; ``library``: the known-structure library when every rate is polynomial
    in states and inputs (else None, ``library_error`` says why); ``simulator``: the
    law simulator (laws with states).
    """

    name: str
    params: tuple[str, ...]
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    measured: dict[str, str]
    coefficient: str
    library: object | None
    simulator: object | None
    law: object = None
    outputs: dict = field(default_factory=dict)     # output -> measurement column
    bands: tuple = ()
    defaults: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    fixed: tuple = ()
    shared: tuple = ()
    bounds: dict = field(default_factory=dict)
    #: parameter -> declared sign (+1/-1, the law file's ``sign``): only these are fitted in logarithms
    signs: dict = field(default_factory=dict)
    strategy: str = "auto"
    initial_state: dict = field(default_factory=dict)
    library_error: str = ""
    source: str = ""
    ranges: dict = field(default_factory=dict)     # "coefficient" or measured state -> (lo, hi)
    #: parameters whose default the user stated (``--set``, :func:`with_values`): in the data's
    #: units, never mapped by the data's scale (:mod:`.data_scale`)
    stated: tuple = ()
    #: parameter -> ``q_data ** e`` of one application's nonlinear fit (:func:`.data_scale.to_data`;
    #: empty: not mapped), and that ``q_data``
    scales: dict = field(default_factory=dict)
    data_scale: float | None = None

    def checked_ranges(self) -> list[tuple[str, str, tuple[float, float]]]:
        """(what, column, (lo, hi)) of every measured value the fit checks: the coefficient
        (``[fit] ranges`` or the physical coefficient range, whichever column it comes from)
        and every measured state with a declared range."""
        from modelgen.symbolic.spec import COEFFICIENT_KEY, COEFFICIENT_RANGE

        out = [("the coefficient of friction", self.coefficient_column,
                tuple(self.ranges.get(COEFFICIENT_KEY, COEFFICIENT_RANGE)))]
        out += [(f"state {name!r}", self.outputs[name], tuple(self.ranges[name]))
                for name in self.measured_states if name in self.ranges]
        return out

    @property
    def measured_states(self) -> tuple[str, ...]:
        return tuple(s for s in self.states if s in self.outputs)

    @property
    def coefficient_column(self) -> str:
        """The measurement column the law's coefficient is compared with: ``[measured]
        coefficient``, else the column of the coefficient's own symbol, else ``mu``."""
        from modelgen.symbolic.spec import COEFFICIENT_KEY, DEFAULT_COEFFICIENT_COLUMN

        if COEFFICIENT_KEY in self.measured:
            return self.measured[COEFFICIENT_KEY]
        return self.measured.get(self.coefficient, DEFAULT_COEFFICIENT_COLUMN)

    @property
    def free(self) -> tuple[str, ...]:
        """Parameters fitted per application (neither fixed nor shared)."""
        return tuple(p for p in self.params if p not in self.fixed and p not in self.shared)

    def column(self, symbol: str) -> str:
        """The measurement column of a state, input or output."""
        return self.outputs.get(symbol) or self.measured.get(symbol, symbol)


def prepare(law) -> PreparedLaw:
    """Derive the library and simulator of a ``FrictionLaw`` once (idempotent). Given the
    law's :class:`~modelgen.lawsim.facts.LawFacts` (:func:`modelgen.model.law_facts`), its
    library is the one built with them, and nothing here imports sympy."""
    from ..lawsim.facts import LawFacts
    from . import bands as _bands

    if isinstance(law, PreparedLaw):
        return law
    states = tuple(law.state_names)
    library, why = _library_of(law) if states else (None, "")
    if isinstance(law, LawFacts):
        outputs = dict(law.output_columns)
    else:
        outputs = {name: column for name, (column, _) in getattr(law, "outputs", {}).items()}
    fit = getattr(law, "fit", None)
    return PreparedLaw(
        name=law.name,
        params=tuple(law.parameter_names),
        states=states,
        inputs=tuple(law.input_names),
        measured=dict(law.measured),
        coefficient=law.coefficient_text if isinstance(law, LawFacts) else str(law.coefficient),
        library=library,
        simulator=_bands.simulator(law) if states else None,
        law=law,
        outputs=outputs,
        bands=tuple(getattr(law, "bands", ()) or outputs),
        defaults=dict(getattr(law, "defaults", {})),
        units=dict(getattr(law, "units", {})),
        fixed=tuple(fit.fixed) if fit else (),
        shared=tuple(fit.shared) if fit else (),
        bounds=dict(fit.bounds) if fit else {},
        signs=dict(getattr(law, "signs", {}) or {}),
        strategy=fit.strategy if fit else "auto",
        initial_state=dict(fit.initial_state) if fit else {},
        library_error=why,
        source=getattr(law, "source", ""),
        ranges=dict(getattr(fit, "ranges", {}) or {}),
    )


def _library_of(law) -> tuple:
    """``(known-structure library or None, why not)`` of a law with states."""
    from modelgen.errors import UserError

    from ..lawsim.facts import LawFacts
    from . import library as _library

    if isinstance(law, LawFacts):
        if law.library is None and law.library_error is None:   # built once, then kept with the facts
            from ..model import store_facts

            law.library, law.library_error = _library_of(law.symbolic)
            if law.library is not None:
                law.library.compile_parameter_map()
            store_facts(law)
        return law.library, law.library_error or ""
    try:
        return _library.known_structure(law), ""
    except UserError as exc:
        return None, str(exc)


#: the columns of the measurement reader a law's ``[measured]`` may name (docs/data.md)
MEASURED_COLUMNS = ("time", "mu", "temperature", "normal_force", "velocity")


def require_columns(law) -> None:
    """A one-line :class:`~modelgen.errors.UserError` naming the law file and its
    ``[measured]`` key when a column the fit reads (an input's, a measured state's, the
    coefficient's) is not one of the reader's signals (:data:`MEASURED_COLUMNS`): raised
    before any fit, where each application's fit used to fail on its own with a message
    naming neither (``modelgen run``: "worker failed" for every application)."""
    from modelgen.errors import UserError
    from modelgen.symbolic.spec import COEFFICIENT_KEY

    law = prepare(law)
    used = [(f"measured.{name}", name, law.column(name), f"input {name!r}") for name in law.inputs]
    used += [(f"measured.{name}", name, column, f"measured state {name!r}") for name, column in law.outputs.items()
             if name in law.states]
    named = law.coefficient.isidentifier()
    key = law.coefficient if named and COEFFICIENT_KEY not in law.measured else COEFFICIENT_KEY
    used.append((f"measured.{key}", law.coefficient, law.coefficient_column,
                 f"coefficient {law.coefficient!r}" if named else "coefficient of friction"))
    readers = ", ".join(MEASURED_COLUMNS)
    for key, name, column, what in used:
        if column in MEASURED_COLUMNS:
            continue
        if key.split(".", 1)[1] in law.measured:
            why = f"column {column!r} is not a column of the measurement reader ({readers}); the {what} is read from it"
        else:
            why = (f"the {what} has no column: [measured] does not map it, and {name!r} is not a "
                   f"column of the measurement reader ({readers})")
        raise UserError(f"key {key!r}: {why} (a file column of another name is mapped to a reader column "
                        f"by --columns or a reading profile)", source=law.source or None)


def with_values(law: PreparedLaw, values: dict, option: str = "--set") -> PreparedLaw:
    """``law`` with the defaults of some parameters replaced by ``values`` ({name: value}, in
    the law's units): the value a ``[fit] fixed`` parameter is held at (a reference speed at
    the record's scale) or the start of a fitted one. A name the law does not have, a value
    that is not finite, breaks the parameter's declared sign or lies outside its ``[fit]
    bounds`` is a one-line ``UserError`` naming ``option``."""
    import math
    from dataclasses import replace

    from modelgen.errors import UserError

    law = prepare(law)
    for name, value in values.items():
        if name not in law.params:
            raise UserError(f"{option}: {name!r} is not a parameter of law {law.name!r} "
                            f"(parameters: {', '.join(law.params)})")
        value = float(value)
        if not math.isfinite(value):
            raise UserError(f"{option}: {name}={value!r} is not finite")
        sign = law.signs.get(name)
        if sign is not None and value * sign <= 0:
            raise UserError(f"{option}: {name}={value:g} breaks the law's declared sign "
                            f"({'positive' if sign > 0 else 'negative'})")
        lo, hi = law.bounds.get(name, (-math.inf, math.inf))
        if not lo <= value <= hi:
            raise UserError(f"{option}: {name}={value:g} is outside the law's [fit] bounds [{lo:g}, {hi:g}]")
    return replace(law, defaults={**law.defaults, **{k: float(v) for k, v in values.items()}},
                   stated=tuple(dict.fromkeys([*law.stated, *values])))


def _weights(values: np.ndarray) -> np.ndarray | None:
    """TVR fidelity weights (n,): zero on missing (NaN/inf) samples; None when none is missing."""
    finite = np.isfinite(values)
    return None if finite.all() else finite.astype(np.float64)


class Signals:
    """One application's measured signals with cached smoothing (shared by every law fitted
    to it, so the coefficient column is smoothed once).

    ``time`` (n,) s; ``dt`` s; ``raw(column)`` (n,) float64. Missing samples (NaN: dropouts,
    spikes, missing rows, marked by the reader) get TVR fidelity weight zero (the
    regulariser bridges them); :meth:`observed` says which samples of a set of columns are
    present, and every regression, mean and band uses only those.
    """

    def __init__(self, app, average_step: float | None = None):
        step = AVERAGE_STEP if average_step is None else average_step
        k = _block(app, step)
        self.averaged = k                       # raw samples per sample analysed (1: as sampled)
        self.app = app if k == 1 else _Averaged(app, k)
        self.id = int(app.id)
        self.time = np.asarray(self.app.time, dtype=np.float64)
        self.n = self.time.size
        self.dt = _dt(app) * k
        self._cache: dict = {}
        self._siblings: list = [self]

    @staticmethod
    def together(apps, average_step: float | None = None) -> list[Signals]:
        """The :class:`Signals` of several applications (one fit task's) that smooth together:
        the first request of a column's smoothing smooths that column of every one of them
        at once (:func:`.tvr.smooth_many`, the same numbers as alone), and the quadratic
        smoothing of an input with one factorisation for all of the same length and step."""
        out = [Signals(app, average_step) for app in apps]
        usable = [sig for sig in out if getattr(sig.app, "status", "ok") == "ok"]
        for sig in usable:
            sig._siblings = usable
        return out

    def raw(self, column: str) -> np.ndarray:
        from modelgen.errors import UserError

        if not hasattr(self.app, column):
            raise UserError(f"column {column!r} named in the law's [measured] is not a measured signal")
        return np.asarray(getattr(self.app, column), dtype=np.float64)

    def tvr(self, column: str, alpha: float, tol: float):
        """``(smoothed (n,), derivative (n,), TVRInfo)`` of a column (cached)."""
        key = ("tvr", column, alpha, tol)
        if key not in self._cache:
            raw = self.raw(column)
            if len(self._siblings) > 1:
                self._smooth_together(key, column, alpha, tol)
            else:
                try:
                    self._cache[key] = smooth(raw, self.dt, alpha, return_info=True, tol=tol, weights=_weights(raw))
                except np.linalg.LinAlgError as exc:
                    self._cache[key] = exc
        found = self._cache[key]
        if isinstance(found, np.linalg.LinAlgError):
            raise ApplicationFailure(f"the TV smoothing of {column!r} is numerically singular at the sampling step "
                                     f"{self.dt:.3g} s with the weight {alpha:g} s^2 (is the time column in seconds? "
                                     "else lower --alpha-mu / --alpha-T)") from None
        if isinstance(found, BaseException):
            raise found
        return found

    def _smooth_together(self, key, column: str, alpha: float, tol: float) -> None:
        """TV smoothing of ``column`` for this application and every sibling that has the
        column and has not smoothed it yet, in lockstep (:func:`.tvr.smooth_many`); each
        result, or the exception :func:`.tvr.smooth` raises for it, into its cache."""
        from .tvr import smooth_many

        todo = [sig for sig in self._siblings if key not in sig._cache and hasattr(sig.app, column)]
        if self not in todo:
            todo.append(self)
        jobs = []
        for sig in todo:
            raw = sig.raw(column)
            jobs.append((raw, sig.dt, alpha, {"return_info": True, "tol": tol, "weights": _weights(raw)}))
        for sig, result in zip(todo, smooth_many(jobs)):
            sig._cache[key] = result

    def quadratic(self, column: str, tau: float) -> np.ndarray:
        key = ("quadratic", column, tau)
        if key not in self._cache:
            raw = self.raw(column)
            self._cache[key] = smooth_quadratic(raw, self.dt, tau, weights=_weights(raw))
        return self._cache[key]

    def observed(self, columns) -> np.ndarray:
        """bool (n,): samples present (finite) in every one of ``columns``."""
        out = np.ones(self.n, dtype=bool)
        for column in columns:
            out &= np.isfinite(self.raw(column))
        return out

    @property
    def reader(self) -> dict:
        """The reader's decisions about the application (trimmed, bridged, offsets, ...)."""
        return dict(getattr(self.app, "decisions", None) or {})


#: Step (s) the identification works on: data sampled faster are averaged over consecutive
#: blocks of ``floor(AVERAGE_STEP / dt)`` samples first (:class:`Signals`). Block means keep
#: every sample's information about what varies slower than a block (the least-squares cost
#: of a signal constant within a block is the cost of its block means, weighted by the block
#: length, plus a constant), and the estimator resolves nothing faster: the TV weights
#: (0.003 s^2, a time scale of sqrt(0.003) = 0.055 s), the inputs' smoothing (0.1 s) and the
#: output-error grid (0.1 s) are all at least five steps. Without it the smoothers'
#: discretisation, the noise estimates (raw minus smoothed, its lag-1 autocorrelation) and
#: the HAC bandwidths are per sample, and their meaning drifted with the rate: at 20 kHz
#: the smoothing-bias check rejected stops that pass at 1 kHz. 100 Hz data are unchanged.
AVERAGE_STEP = 0.01
#: the longest block a user may ask for (``--average-step``), s: the inputs' smoothing and
#: the output-error grid work at 0.1 s, so a longer block averages away what they resolve
MAX_AVERAGE_STEP = 0.1


def check_average_step(value, where: str) -> float:
    """``value`` as the block length of :class:`Signals` (s): finite, positive and at most
    :data:`MAX_AVERAGE_STEP`; else a one-line :class:`~modelgen.errors.UserError` naming ``where``."""
    import math

    from modelgen.errors import UserError

    try:
        step = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{where}: {value!r} is not a number of seconds") from None
    if not (math.isfinite(step) and 0.0 < step <= MAX_AVERAGE_STEP):
        raise UserError(f"{where}: {value!r} s is outside (0, {MAX_AVERAGE_STEP:g}] s (the block the data are "
                        f"averaged over; default {AVERAGE_STEP:g} s, a step at or below the sampling step "
                        "analyses every sample)")
    return step


def _block(app, step: float) -> int:
    """Samples per block of :class:`Signals`' averaging (1: none) for an application."""
    if not step > 0 or getattr(app, "status", "ok") != "ok":
        return 1
    dt = _dt(app)
    n = np.asarray(app.time).size
    if not (np.isfinite(dt) and dt > 0):
        return 1
    k = int(np.floor(step / dt * (1.0 + 1e-9)))
    return k if k > 1 and n // k >= 8 else 1


class _Averaged:
    """An application seen through block means of ``k`` samples: every (n,) array attribute
    is averaged over consecutive blocks (the mean of the block's finite samples; NaN where
    none is), the last ``n mod k`` samples (less than one block) left out; ``rate_hz``
    divided by ``k``; every other attribute as the application's."""

    def __init__(self, app, k: int):
        self._app, self._k = app, k
        self._n = np.asarray(app.time).size
        self._cache: dict = {}

    @property
    def rate_hz(self) -> float:
        return float(self._app.rate_hz) / self._k if getattr(self._app, "rate_hz", None) else float("nan")

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        if name in self._cache:
            return self._cache[name]
        value = getattr(self._app, name)
        if isinstance(value, np.ndarray) and value.ndim == 1 and value.size == self._n and value.dtype.kind in "fiu":
            m = self._n // self._k
            blocks = np.asarray(value[:m * self._k], dtype=np.float64).reshape(m, self._k)
            finite = np.isfinite(blocks)
            count = finite.sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                value = np.where(count > 0, np.where(finite, blocks, 0.0).sum(axis=1) / count, np.nan)
            self._cache[name] = value
        return value


def _outside_range(law: PreparedLaw, signals: Signals) -> str:
    """The first measured value outside its range (:meth:`PreparedLaw.checked_ranges`), as a
    reason naming the column, the value and its time; "" when all are inside."""
    for what, column, (lo, hi) in law.checked_ranges():
        values = signals.raw(column)
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(np.isfinite(values) & ((values < lo) | (values > hi)))
        if bad.size:
            k = int(bad[0])
            return (f"column {column!r} holds {what}, but {values[k]:.6g} at t = {signals.time[k]:.6g} s "
                    f"({bad.size} of {values.size} samples) is outside its range [{lo:g}, {hi:g}] "
                    f"(map the right column in [measured], or declare [fit] ranges)")
    return ""


def _dt(app) -> float:
    rate = getattr(app, "rate_hz", None)
    if rate and np.isfinite(rate) and rate > 0:
        return 1.0 / float(rate)
    steps = np.diff(np.asarray(app.time, dtype=np.float64))
    return float(np.median(steps)) if steps.size else float("nan")   # one sample: no step (a failed application)


def downsample(n: int, points: int) -> np.ndarray:
    """``min(points, n)`` sample indices spread evenly over ``0 .. n - 1``, ascending and
    distinct. The rounded grid is non-decreasing, so its repeats are neighbours: they are
    dropped without the sort of ``np.unique`` (the same indices; ``np.unique`` here was 1 %
    of a warm study's main process, py-spy)."""
    idx = np.linspace(0, n - 1, min(points, n)).round().astype(int)
    if idx.size < 2:
        return idx
    keep = np.empty(idx.size, dtype=bool)
    keep[0] = True
    np.not_equal(idx[1:], idx[:-1], out=keep[1:])
    return idx[keep]


@dataclass
class ApplicationFit:
    """Result of fitting one application (picklable).

    application: id; law: law name; status: "ok" | "non-identifiable" | "inadmissible"
    (finite parameters outside the law file's ``[admissible]`` region) | "failed";
    reason: why not ok ("" if ok); strategy: "equation-error" | "algebraic" |
    "output-error" (or "" when nothing was fitted); params: law parameter -> value
    (tribometer units, NaN when not determined); covariance: (n_params, n_params) in the
    order of ``params`` and their units — the delta-method covariance of equation error or
    the Gauss–Newton covariance of the least-squares strategies (of the estimate actually
    returned, so with ``refine`` that of output error where it was kept) — NaN rows and
    columns for parameters not determined, zeros for ``fixed`` ones; None when no
    regression was made (a constant coefficient, a failed application); diagnostics:
    numbers about the fit;
    bands: output -> (min, max) of the bias measured(smoothed) − fitted law, in the law's
    band order; coulomb: mean/min/max of the smoothed coefficient-of-friction column;
    trace: {"time" (T,), "measured": {output: (T,)}, "simulated": {output: (T,)}}
    downsampled, or None; likelihood: the estimator's Gaussian likelihood in the space
    where it is linear (equation error: ``{"space": "coefficients", "estimate" (K,),
    "covariance" (K, K)}`` of the rates' library coefficients, kept for non-identifiable
    applications too) or None — what partial pooling (:mod:`.population`) combines;
    intervals: parameter -> (lo, hi), its 95 % interval (:mod:`.intervals`: equation error's
    profile of the coefficients' likelihood, Fieller's interval for a ratio; the least-squares
    strategies' on the scale they fit), NaN when the parameter is not determined,
    ``(-inf, inf)`` when the interval is unbounded.
    """

    application: int
    law: str
    status: str
    reason: str
    params: dict
    diagnostics: dict = field(default_factory=dict)
    bands: dict = field(default_factory=dict)
    coulomb: dict = field(default_factory=dict)
    trace: dict | None = None
    strategy: str = ""
    covariance: np.ndarray | None = field(default=None, repr=False)
    _refitter: object = field(default=None, repr=False)
    likelihood: dict | None = field(default=None, repr=False)
    intervals: dict = field(default_factory=dict)

    def corners(self) -> np.ndarray:
        """The paper's envelope shifts (2**d, d): every combination of band ends."""
        ends = [self.bands[k] for k in self.bands]
        grids = np.meshgrid(*ends, indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=-1).astype(np.float64)

    def refit(self, shifts) -> np.ndarray:
        """Parameters refitted to the data shifted by constants.

        shifts: (K, d) rows added to the measured (smoothed) band outputs, in band order.
        Returns (K, n_params) in the order of ``params``. Available when the fit's refit
        data travel with it (equation error, constant coefficients); otherwise refit
        through the estimator (:meth:`Estimator.refit`).
        """
        shifts = np.atleast_2d(np.asarray(shifts, dtype=np.float64))
        if self._refitter is None:
            return np.full((shifts.shape[0], len(self.params)), np.nan)
        return self._refitter(shifts)


def failed(app_id, prepared: PreparedLaw, reason: str, diagnostics=None, strategy: str = "") -> ApplicationFit:
    return ApplicationFit(int(app_id), prepared.name, "failed", reason,
                          {p: float("nan") for p in prepared.params}, diagnostics or {}, strategy=strategy)


def _too_few(present: int, signals: Signals, application) -> str:
    """Why an application of ``present`` (< 20) analysed samples is not fitted. Where the
    samples are block means (:data:`AVERAGE_STEP`) the reason says so, and where the loaded
    phase lasts less than a second (a time column in minutes or hours read as seconds) it
    says that first: "only 13 samples" of a record of 800 named neither."""
    k = signals.averaged
    if k == 1:
        return f"only {present} samples (need >= 20)"
    n = np.asarray(application.time).size
    span = signals.n * signals.dt
    blocks = (f"{present} block means of {k} samples ({k * _dt(application):.3g} s, --average-step; "
              f"{n} samples at {k / signals.dt:.4g} Hz over {span:.3g} s; need >= 20)")
    if span < 1.0:
        return (f"loaded phase of {span:.3g} s only (is the time column in seconds? a column in minutes or hours is "
                f"read through a reading profile with the time unit \"min\" or \"h\"): {blocks}")
    return f"only {blocks}"


class Estimator:
    """Base of the identification strategies (see module doc)."""

    strategy = ""

    def __init__(self, law, options=None):
        self.law = prepare(law)
        self.options = FitOptions.coerce(options)

    def fit(self, application, signals: Signals | None = None) -> Estimator:  # pragma: no cover - interface
        raise NotImplementedError

    def refit(self, shifts) -> np.ndarray:
        """(K, n_params) parameters refitted to data shifted by ``shifts`` (K, d)."""
        return self.result().refit(shifts)

    def _start(self, application, signals) -> Signals | None:
        """Reset learned values; None (and a failed result) when the application cannot be fitted."""
        self.signals_ = signals if signals is not None else Signals(application, self.options.average_step)
        self.params_ = {p: float("nan") for p in self.law.params}
        self.covariance_ = None
        self.status_, self.reason_, self.strategy_ = "failed", "", self.strategy
        self.bands_, self.trace_, self.coefficient_stats_ = {}, None, {}
        self.diagnostics_ = self.signals_.reader
        self._refitter = None
        self.likelihood_ = None
        self.intervals_ = None
        if getattr(application, "status", "ok") != "ok":
            self.reason_ = getattr(application, "reason", "") or "failed in reading"
            self.strategy_ = ""
            return None
        present = int(np.count_nonzero(np.isfinite(self.signals_.raw(self.coefficient_column()))))
        if present < 20:
            self.reason_ = _too_few(present, self.signals_, application)
            return None
        outside = _outside_range(self.law, self.signals_)
        if outside:
            self.reason_ = outside
            return None
        return self.signals_

    def observed(self, signals: Signals) -> np.ndarray:
        """bool (n,): samples present in every column the law uses (outputs and inputs)."""
        columns = {self.coefficient_column(), *self.law.outputs.values(),
                   *(self.law.column(name) for name in self.law.inputs)}
        return signals.observed(columns)

    def _coefficient_statistics(self, signals: Signals):
        """Smoothed coefficient-of-friction column (n,), its derivative, and mean/min/max."""
        column = self.coefficient_column()
        mu_s, dmu, info = signals.tvr(column, self.options.alpha_mu, self.options.tvr_tol)
        seen = mu_s[np.isfinite(signals.raw(column))]
        self.coefficient_stats_ = {"mu_mean": float(seen.mean()), "mu_min": float(seen.min()),
                                   "mu_max": float(seen.max())}
        k = getattr(signals, "averaged", 1)
        self.diagnostics_.update({"n_samples": signals.n * k, "rate_hz": k / signals.dt,
                                  "tvr_iterations_mu": info.iterations})
        if k > 1:
            self.diagnostics_["averaged_samples"] = k
        return mu_s, dmu

    def coefficient_column(self) -> str:
        """The measurement column the law's coefficient is compared with."""
        return self.law.coefficient_column

    def result(self) -> ApplicationFit:
        return ApplicationFit(self.signals_.id, self.law.name, self.status_, self.reason_, dict(self.params_),
                              dict(self.diagnostics_), dict(self.bands_), dict(self.coefficient_stats_),
                              self.trace_, self.strategy_, self.covariance_, self._refitter,
                              getattr(self, "likelihood_", None), self.intervals())

    def intervals(self) -> dict:
        """The 95 % interval (lo, hi) of every parameter (:mod:`.intervals`): the strategy's
        own (equation error: the profile in coefficient space), else from the covariance."""
        from .intervals import finalise, from_estimator

        own = getattr(self, "intervals_", None)
        return finalise(self.params_, own if own is not None else from_estimator(self))


def flag_bounds(est: Estimator) -> None:
    """Diagnostics ``at_bound``, and the one rule for every strategy with ``[fit] bounds``
    (output error, algebraic least squares, the trend fit, equation error's bounded refit, a
    bare coefficient clipped into its bounds, the shared fit): an estimate on a bound's end,
    or within its own standard error of it, is not a value the data determine — the fit is
    the constrained optimum there (the data alone would go further), no interval symmetric
    about it holds, and the other parameters are conditional on it. Such a fit is not
    ``ok``: every fitted parameter is NaN (``at_bound`` keeps where it stopped), the fit
    ``non-identifiable`` with the reason (:func:`bound_reason`), and where the study pools
    the application borrows its parameters from the procedure's population — as a parameter
    whose interval is unbounded (:mod:`.intervals`). A fit already ``inadmissible`` or
    ``failed`` keeps its status; ``at_bound`` is noted."""
    hits = bound_hits(est)
    if not hits:
        return
    est.diagnostics_["at_bound"] = "; ".join(f"{p}={end:g} ({label} bound)" if v == end else
                                             f"{p}={v:g} (within 1 se of the {label} bound {end:g})"
                                             for p, end, label, v in hits)
    if est.status_ not in ("ok", "non-identifiable"):
        return
    fitted = [p for p in est.law.params if p not in est.law.fixed]
    est.params_ = {**est.params_, **{p: float("nan") for p in fitted}}
    if est.covariance_ is not None:
        cov = np.array(est.covariance_, dtype=np.float64)
        index = [est.law.params.index(p) for p in fitted]
        cov[index, :] = np.nan
        cov[:, index] = np.nan
        est.covariance_ = cov
    reason = bound_reason(hits)
    est.reason_ = f"{est.reason_}; {reason}" if est.status_ == "non-identifiable" and est.reason_ else reason
    est.status_ = "non-identifiable"


def bound_hits(est: Estimator) -> list[tuple]:
    """The fitted parameters on (or within one standard error of) an end of their ``[fit]
    bounds``: (name, end, "lower"/"upper", value) each (value = end when on it); the standard error from the
    estimator's covariance (a shared parameter's ``se_shared_<p>``), 0 where it has none."""
    cov = est.covariance_
    hits = []
    for p, (lo, hi) in est.law.bounds.items():
        v = est.params_.get(p, np.nan)
        if p in est.law.fixed or not np.isfinite(v):
            continue
        i = est.law.params.index(p)
        se = float(est.diagnostics_.get(f"se_shared_{p}", np.sqrt(abs(cov[i, i])) if cov is not None else 0.0))
        se = se if np.isfinite(se) else 0.0
        for end, label in ((lo, "lower"), (hi, "upper")):
            on = abs(v - end) <= 1e-9 * max(1.0, abs(end))
            if np.isfinite(end) and (on or abs(v - end) <= se):
                hits.append((p, float(end), label, float(end) if on else float(v)))
                break
    return hits


def bound_reason(hits: list[tuple]) -> str:
    """The sentence of :func:`flag_bounds`."""
    parts = [f"{p} = {v:.4g} on its {label} [fit] bound {end:g}" if v == end else
             f"{p} = {v:.4g} within one standard error of its {label} [fit] bound {end:g}" for p, end, label, v in hits]
    return (f"{', '.join(parts)}: a boundary solution, not a value the data determine (the data alone would go "
            "further; the other parameters are conditional on it and no interval about it holds): check the "
            "data's units and sampling, or widen the bound")
