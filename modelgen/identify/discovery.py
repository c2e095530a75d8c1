"""Discovery of a law's structure from data: the paper's data-driven path (eq. 21).

Every state's TVR derivative is regressed on a *full* polynomial library — every monomial
of total degree <= ``degree`` in the law's states and input features (two states and one
feature: 20 terms at degree 3). The features are the law's definitions that use only
inputs (e.g. the load-speed product ``r = F_n*v_r``; absolute values dropped under the
sliding assumption), or the inputs themselves when the law defines none. The coefficient
of friction is smoothed less than for the fit (TVR weight :data:`DISCOVERY_ALPHA_MU` =
0.001 s^2 instead of 0.003 s^2): discovery compares many candidate shapes of its
derivative, and stronger smoothing flattens the differences.

Two selections, both reported per application:

* **per application** (:func:`discover`; the paper's eq. 21 on one record): best subsets
  of up to four terms scored by the relative hold-out error on contiguous blocks
  (:class:`~.sparse.SubsetRegression`; the smallest support within 10 % of the best
  score, of those the one of least total degree);
* **pooled over the procedure** (:func:`discover_procedure`, the default): the support is
  selected once for all applications whose inputs vary (:class:`~.pooling.PooledSelection`:
  the same rule on the mean log hold-out error, restricted to supports whose coefficients
  agree across applications), each application keeping its own coefficients, with a
  standard error and ``z = |coefficient| / standard error`` per term and application,
  and a bootstrap inclusion frequency per term for the procedure. One application cannot
  tell the law's terms from terms that absorb dynamics the law does not contain; many
  applications with scattered parameters can (docs/identification.md, *Discovery*).

When no pooled rate of the coefficient is a law of it (none is consistent, the one found
does not contain the coefficient itself, or the law has no measured state), the
coefficient itself is tried as a law of the speed (:mod:`.coefficient_library`: Stribeck
falls and the rate-and-state ageing state with their nonlinear parameter scanned), pooled
over the applications whose speed varies; :meth:`ProcedureDiscovery.discovered` says which
structure was found, or that the data lie outside both libraries.

An application's inputs *vary* when every input feature's standard deviation over the
application is at least ``min_variation`` (20 %) of its RMS: stop brakings and steps do,
a drag at a held set point does not (its feature columns are collinear with the constant
term, any coefficient split fits). The terms found are compared with the law's own
structure (the known-structure library mapped onto the same variables).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import sympy as sp

from ..errors import UserError
from ..runtime.blas import blas_threads
from . import coefficient_library as _coefficients
from . import library as _library
from .base import FitOptions, Signals, coerce_options, prepare
from .gauss_newton import correlation_time
from .pooling import PooledSelection, PooledStructure
from .sparse import SparseRegression, SubsetRegression, scan_supports, scan_targets

__all__ = ["Discovery", "DiscoveryOptions", "DiscoverySetup", "ProcedureDiscovery", "RateScan", "coefficient_rows",
           "discover", "discover_procedure", "discovery_rows", "features_of", "prepare_discovery", "scan_application",
           "structure_rows"]

#: TVR weight (s^2) of the coefficient column when no options are given
DISCOVERY_ALPHA_MU = 0.001
POOLS = ("excited", "all", "none")


@dataclass(frozen=True)
class DiscoveryOptions:
    """Settings of discovery (all picklable numbers and names).

    degree: total degree of the library; max_terms: largest support scanned; n_blocks:
    contiguous hold-out blocks; tolerance: an extra term must lower the (pooled) hold-out
    error by more than this fraction; pool: "excited" (applications whose inputs vary),
    "all" or "none" (per application only); min_variation: the smallest standard deviation
    over RMS of every input feature for an application to count as excited; consistency:
    the smallest |mean| / standard deviation across the pool of every coefficient of an
    admissible support; n_bootstrap, seed: resamples of the pool for the inclusion
    frequencies; min_pool: fewer pooled applications than this report per-application terms;
    coefficient_library: when the coefficient has no pooled rate structure (or is not a
    measured state), try it as an algebraic / slip-memory law of the speed
    (:mod:`.coefficient_library`); sign_agreement: the smallest share of pooled
    applications in which each of that structure's terms has one sign; max_spread: the
    largest upper / lower quartile over the pool of its scanned parameter; max_unexplained: the
    largest median share of the coefficient's variation beyond noise that it may leave
    unexplained (else: outside the library).
    """

    degree: int = 3
    max_terms: int = 4
    n_blocks: int = 5
    tolerance: float = 0.1
    pool: str = "excited"
    min_variation: float = 0.2
    consistency: float = 3.0
    n_bootstrap: int = 50
    seed: int = 0
    min_pool: int = 5
    coefficient_library: bool = True
    sign_agreement: float = 0.9
    max_unexplained: float = 0.2
    max_spread: float = 2.0

    def __post_init__(self):
        from modelgen.errors import UserError

        if self.pool not in POOLS:
            raise UserError(f"discovery pool must be one of {', '.join(POOLS)}, got {self.pool!r}")
        checks = {"degree": (1, 6), "max_terms": (1, 6), "n_blocks": (2, 100), "n_bootstrap": (0, 10_000),
                  "min_pool": (3, 10**9)}
        for name, (lo, hi) in checks.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
                raise UserError(f"discovery option {name} must be an integer in [{lo}, {hi}], got {value!r}")
        if not isinstance(self.coefficient_library, bool):
            raise UserError(f"discovery option coefficient_library must be true or false, got "
                            f"{self.coefficient_library!r}")
        for name in ("tolerance", "min_variation", "consistency", "sign_agreement", "max_unexplained"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0:
                raise UserError(f"discovery option {name} must be a finite number >= 0, got {value!r}")
        if self.sign_agreement > 1:
            raise UserError(f"discovery option sign_agreement must be in [0, 1], got {self.sign_agreement!r}")
        if isinstance(self.max_spread, bool) or not isinstance(self.max_spread, (int, float)) or \
                not self.max_spread >= 1:
            raise UserError(f"discovery option max_spread must be a number >= 1, got {self.max_spread!r}")

    @classmethod
    def coerce(cls, options) -> DiscoveryOptions:
        return coerce_options(cls, options, "discovery option")


def features_of(law) -> tuple[list[str], list]:
    """Input features of a ``FrictionLaw``: (names, sympy expressions in the inputs)."""
    inputs = set(law.inputs)
    pos = {s: sp.Symbol(s.name, positive=True) for s in law.inputs}
    back = {v: k for k, v in pos.items()}
    names, exprs = [], []
    for name, expr in law.definitions.items():
        if expr.free_symbols and expr.free_symbols <= inputs:
            names.append(name)
            exprs.append(sp.simplify(expr.xreplace(pos)).xreplace(back))
    if not names:
        names = [s.name for s in law.inputs]
        exprs = list(law.inputs)
    return names, exprs


def _expected_support(law, prepared, names: list[str], exprs: list) -> list[set] | None:
    """The law's own terms per rate as monomial names over (states, features), or None
    when a known term is not a monomial of the features."""
    lib = prepared.library
    if lib is None:
        return None
    n_states = len(lib.states)
    feats = []
    for expr in exprs:
        try:
            poly = sp.Poly(expr, *law.inputs)
        except sp.PolynomialError:
            return None
        if len(poly.terms()) != 1:
            return None
        feats.append(np.array(poly.terms()[0][0]))
    variables = tuple(lib.states) + tuple(names)
    out = []
    for rate in lib.rates:
        terms = set()
        for e in rate.exponents:
            state_part, input_part = list(e[:n_states]), np.array(e[n_states:])
            mapped = _as_features(input_part, feats)
            if mapped is None:
                return None
            terms.add(_library.term_name(variables, tuple(state_part) + tuple(mapped)))
        out.append(terms)
    return out


def _as_features(input_part: np.ndarray, feats: list) -> list[int] | None:
    if not input_part.any():
        return [0] * len(feats)
    for i, f in enumerate(feats):
        nz = f != 0
        if not nz.any() or np.any(input_part[~nz] != 0):
            continue
        k = input_part[nz] / f[nz]
        if np.allclose(k, k[0]) and k[0] == int(k[0]) and k[0] > 0:
            out = [0] * len(feats)
            out[i] = int(k[0])
            return out
    return None


@dataclass
class Discovery:
    """Result for one application.

    ``terms`` per state: the names reported (the pooled structure where one was selected,
    ``source[state] == "pooled"``, else this application's own selection); ``coefficients``
    per state (name -> value, data units) and ``z`` (name -> |coefficient| / standard
    error) on those terms; ``own_terms`` / ``own_coefficients``: this application's own
    selection; ``expected`` per state: the law's terms (or None); ``matches_law`` and
    ``own_matches_law`` (bool or None); ``condition_number`` per state (of the reported
    terms' normalised columns); ``variation``: the smallest standard deviation over RMS of
    the input features; ``excited`` (variation >= the option), ``in_pool``.
    """

    application: int
    status: str
    reason: str = ""
    terms: dict = field(default_factory=dict)
    coefficients: dict = field(default_factory=dict)
    expected: dict | None = None
    matches_law: bool | None = None
    condition_number: dict = field(default_factory=dict)
    n_candidates: int = 0
    own_terms: dict = field(default_factory=dict)
    own_coefficients: dict = field(default_factory=dict)
    own_matches_law: bool | None = None
    z: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    variation: float = float("nan")
    excited: bool = False
    in_pool: bool = False
    law_terms: list | None = None
    law_value: float = float("nan")
    law_matches: bool | None = None
    law_unexplained: float = float("nan")
    law_in_pool: bool = False


@dataclass
class DiscoverySetup:
    """What discovery needs from a law, derived once (picklable): the prepared law, the
    input features (names, sympy expressions), the polynomial library, the law's own terms
    per state (or None) and the total degree of every library term."""

    prepared: object
    names: list
    exprs: list
    library: object
    expected: dict | None
    complexity: np.ndarray

    @property
    def states(self) -> tuple:
        return self.prepared.states


def prepare_discovery(law, degree: int = 3) -> DiscoverySetup:
    """:class:`DiscoverySetup` of a ``FrictionLaw`` (or prepared law) for a library of ``degree``."""
    prepared = prepare(law)
    names, exprs = features_of(prepared.law)
    lib = _library.polynomial(states=prepared.states, power=tuple(names), degree=degree)
    expected = _expected_support(prepared.law, prepared, names, exprs)
    complexity = np.array([sum(e) for e in lib.rates[0].exponents], dtype=np.float64) if lib.rates else np.zeros(0)
    return DiscoverySetup(prepared, names, exprs, lib,
                  dict(zip(prepared.states, (sorted(e) for e in expected))) if expected is not None else None,
                  complexity)


_FEATURE_FUNCTIONS: dict = {}


def _feature_values(setup: DiscoverySetup, inputs: dict, n: int) -> dict:
    symbols = list(setup.prepared.law.inputs)
    out = {}
    for name, expr in zip(setup.names, setup.exprs):
        key = (tuple(s.name for s in symbols), str(expr))
        fn = _FEATURE_FUNCTIONS.get(key)
        if fn is None:
            fn = _FEATURE_FUNCTIONS[key] = sp.lambdify(symbols, expr, modules="numpy")
        values = np.asarray(fn(*(inputs[s.name] for s in symbols)), dtype=np.float64)
        out[name] = np.broadcast_to(values, (n,))
    return out


@dataclass
class RateScan:
    """One rate of one application: the :class:`~.sparse.SupportScan` (for pooling; its
    per-support arrays are dropped once pooled) and the correlation time (samples) of the
    residual of the application's own selection, which inflates the standard errors."""

    scan: object
    correlation_time: float


def _not_scannable(app, prepared) -> Discovery | None:
    """The failed :class:`Discovery` of an application that cannot be scanned (it failed in
    reading, or the law has a state that is not measured / no state), else None."""
    if getattr(app, "status", "ok") != "ok":
        return Discovery(int(app.id), "failed", getattr(app, "reason", "") or "failed in reading")
    missing = [s for s in prepared.states if s not in prepared.measured_states]
    if not prepared.states or missing:
        return Discovery(int(app.id), "failed", "discovery needs every state measured"
                         + (f" ({', '.join(missing)} is not)" if missing else " (the law has no states)"))
    return None


def _regression_signals(setup: DiscoverySetup, signals: Signals, options: FitOptions):
    """The smoothed states and input features by name, the TVR derivatives of the states
    and the rows where every column the regression uses is observed: (values, derivs, rows)."""
    prepared = setup.prepared
    coefficient_column = prepared.coefficient_column
    values, derivs = {}, {}
    for state in prepared.states:
        column = prepared.column(state)
        alpha = options.alpha_mu if column == coefficient_column else options.alpha_T
        values[state], derivs[state], _ = signals.tvr(column, alpha, options.tvr_tol)
    symbolic = prepared.law
    inputs = {s.name: signals.quadratic(prepared.column(s.name), options.tau_inputs) for s in symbolic.inputs}
    values.update(_feature_values(setup, inputs, signals.n))
    columns = {prepared.column(s) for s in prepared.states} | {prepared.column(s.name) for s in symbolic.inputs}
    return values, derivs, signals.observed(columns)


def _feature_variation(setup: DiscoverySetup, values: dict, rows: np.ndarray) -> float:
    """The smallest relative variation (std / rms) of the input features over ``rows`` (NaN
    without features): how well the application excites the library."""
    variation = []
    for name in setup.names:
        f = values[name][rows]
        rms = float(np.sqrt(np.mean(f * f)))
        variation.append(float(np.std(f)) / rms if rms > 0 else 0.0)
    return min(variation) if variation else float("nan")


def _select(reg, Theta: np.ndarray, y: np.ndarray, setup: DiscoverySetup, settings: DiscoveryOptions,
            keep_scans: bool, scan=None):
    """Fit the regression ``reg`` of one rate and return the scan of its supports (the
    subset regression's own scan, else a separate scan when ``keep_scans``, else None);
    ``scan``: that scan where already computed (:func:`_joint_scans`)."""
    if isinstance(reg, SubsetRegression):
        reg.fit(Theta, y, complexity=setup.complexity, scan=scan)
        return reg.scan_
    reg.fit(Theta, y)
    if not keep_scans:
        return None
    return scan if scan is not None else scan_supports(Theta, y, settings.max_terms, settings.n_blocks)


def _joint_scans(lib, matrices: list, derivs: dict, rows: np.ndarray, states, reg, settings: DiscoveryOptions,
                 keep_scans: bool) -> dict:
    """{state: SupportScan} of every rate at once where the rates share one library
    (:func:`~.sparse.scan_targets`: the Gram matrices and their factors formed once; the same
    numbers as a scan per rate), every column is finite and a scan is wanted; else {}."""
    wanted = isinstance(reg, SubsetRegression) or keep_scans
    if not wanted or len(states) < 2 or any(r.exponents != lib.rates[0].exponents for r in lib.rates[1:]):
        return {}
    if isinstance(reg, SubsetRegression) and (reg.max_terms, reg.n_blocks) != (settings.max_terms, settings.n_blocks):
        return {}
    Theta = matrices[0]
    ys = [derivs[state][rows] for state in states]
    if not np.all(np.isfinite(Theta)) or not all(np.all(np.isfinite(y)) for y in ys):
        return {}
    return dict(zip(states, scan_targets(Theta, ys, settings.max_terms, settings.n_blocks)))


def _record_own_selection(result: Discovery, state: str, names: list, reg) -> None:
    """Write the fitted regression's terms, coefficients and condition number of ``state``
    into ``result``'s own selection."""
    result.own_terms[state] = [t for t, on in zip(names, reg.support_) if on]
    result.own_coefficients[state] = {t: float(c) for t, c, on in zip(names, reg.coef_, reg.support_) if on}
    result.condition_number[state] = float(reg.condition_number_)


def _adopt_own_selection(result: Discovery, states) -> None:
    """Make the application's own selection its result (``source == "application"``) and
    compare it with the law's terms when they are known."""
    result.terms = {s: list(t) for s, t in result.own_terms.items()}
    result.coefficients = {s: dict(c) for s, c in result.own_coefficients.items()}
    result.source = {s: "application" for s in states}
    if result.expected is not None:
        result.own_matches_law = all(set(result.own_terms[s]) == set(result.expected[s]) for s in states)
        result.matches_law = result.own_matches_law


def scan_application(app, setup: DiscoverySetup, options=None, settings=None, signals: Signals | None = None,
                     regression=None, keep_scans: bool = True):
    """Own selection of every rate of one application -> (:class:`Discovery`, {state:
    :class:`RateScan`}); the scans of every support feed :class:`~.pooling.PooledSelection`."""
    options = FitOptions.coerce(options if options is not None else {"alpha_mu": DISCOVERY_ALPHA_MU})
    settings = DiscoveryOptions.coerce(settings)
    prepared = setup.prepared
    failed = _not_scannable(app, prepared)
    if failed is not None:
        return failed, {}
    values, derivs, rows = _regression_signals(setup, signals or Signals(app, options.average_step), options)
    lib = setup.library
    result = Discovery(int(app.id), "ok", n_candidates=lib.rates[0].size, expected=setup.expected)
    if np.count_nonzero(rows) < max(20, 4 * settings.n_blocks):
        result.status, result.reason = "failed", f"only {int(np.count_nonzero(rows))} usable samples (need >= 20)"
        return result, {}
    result.variation = _feature_variation(setup, values, rows)
    result.excited = bool(result.variation >= settings.min_variation)
    reg = regression or SubsetRegression(settings.max_terms, settings.n_blocks, settings.tolerance)
    data = {}
    matrices = _library_matrices(lib, values, rows, len(prepared.states))
    joint = _joint_scans(lib, matrices, derivs, rows, prepared.states, reg, settings, keep_scans)
    for j, state in enumerate(prepared.states):
        Theta = matrices[j]
        y = derivs[state][rows]
        if not np.all(np.isfinite(Theta)) or not np.all(np.isfinite(y)):
            result.status, result.reason = "failed", f"non-finite library or derivative of {state}"
            return result, {}
        scan = _select(reg, Theta, y, setup, settings, keep_scans, joint.get(state))
        _record_own_selection(result, state, lib.term_names(j), reg)
        tau = correlation_time(y - Theta @ np.asarray(reg.coef_))
        data[state] = RateScan(scan if keep_scans else _compact(scan), tau)
    _adopt_own_selection(result, prepared.states)
    return result, data


def _library_matrices(lib, values: dict, rows: np.ndarray, n_rates: int) -> list:
    """The library matrix of each of the first ``n_rates`` rates at ``rows``, evaluated once per
    distinct set of terms (rates of the same terms share one matrix: the joint scan and each
    rate's own selection read the same)."""
    by_terms = {}
    for j in range(n_rates):
        terms = lib.rates[j].exponents
        if terms not in by_terms:
            by_terms[terms] = lib.evaluate(values, j)[rows]
    return [by_terms[lib.rates[j].exponents] for j in range(n_rates)]


def _compact(scan):
    """The scan without its per-support arrays (what the per-application refit needs)."""
    if scan is None:
        return None
    return type(scan)((), [], [], scan.gram, scan.moment, scan.energy, scan.scale, scan.target_scale, scan.n)


def discover(app, law, degree: int = 3, options=None, signals: Signals | None = None,
             regression: SparseRegression | SubsetRegression | None = None) -> Discovery:
    """Full-library sparse regression of every state rate of one application (its own
    selection, ``source == "application"``)."""
    setup = law if isinstance(law, DiscoverySetup) else prepare_discovery(law, degree)
    opts = FitOptions.coerce(options if options is not None else {"alpha_mu": DISCOVERY_ALPHA_MU})
    settings = DiscoveryOptions(degree=degree)
    return scan_application(app, setup, opts, settings, signals, regression, keep_scans=False)[0]


@dataclass
class ProcedureDiscovery:
    """Discovery over a procedure: ``applications`` (one :class:`Discovery` each, in order),
    ``structure`` per state (:class:`~.pooling.PooledStructure`, or None without pooling),
    ``term_names`` per state, ``expected`` (the law's terms per state, or None),
    ``settings``, ``notes`` (why a state has no pooled structure); ``coefficient``: the
    :class:`~.coefficient_library.CoefficientStructure` of the coefficient as a law of the
    speed (None when the rate library found the coefficient's rate, or the pass did not
    run), ``coefficient_expected``: the law's coefficient in that library's terms (or
    None), ``coefficient_state``: the state that is the coefficient (or None), ``speed``:
    the speed input's name."""

    applications: list
    structure: dict
    term_names: dict
    expected: dict | None
    settings: DiscoveryOptions
    notes: dict = field(default_factory=dict)
    coefficient: object = None
    coefficient_expected: list | None = None
    coefficient_state: str | None = None
    speed: str = ""
    coefficient_scans: list = field(default_factory=list, repr=False)
    _exponents: list = field(default_factory=list, repr=False)

    def rate_law(self) -> list[str] | None:
        """The pooled rate structure of the coefficient when it is a law of it: its terms,
        or None when there is none or it does not depend on the coefficient itself (a rate
        without the coefficient in it has no relaxation: the coefficient would drift
        without bound, which no friction law does; the coefficient library is tried)."""
        state = self.coefficient_state
        terms = self.found(state) if state is not None else None
        if terms is None:
            return None
        j = list(self.term_names).index(state)
        lib_names = self.term_names[state]
        exponents = self._exponents[j] if self._exponents else None
        if exponents is None:
            return terms
        if not any(exponents[lib_names.index(t)][j] > 0 for t in terms):
            return None
        return terms

    def discovered(self) -> tuple[str, object]:
        """The coefficient's discovered structure: ``("rate", terms of its rate)`` when the
        rate library found one (:meth:`rate_law`), ``("coefficient", terms)`` when the
        coefficient library did, ``("not pooled", reason)`` when too few applications vary
        (or pooling is off), else ``("outside", reason)``."""
        state = self.coefficient_state
        if self.rate_law() is not None:
            return "rate", self.rate_law()
        if self.coefficient is not None and self.coefficient.found:
            return "coefficient", list(self.coefficient.terms)
        reason = self.coefficient.reason if self.coefficient is not None else self.notes.get(state or "", "")
        if self.coefficient is not None and not self.coefficient.pooled:
            return "not pooled", reason
        return "outside", reason or "no structure of the library describes the coefficient"

    @property
    def law_matches(self) -> bool | None:
        """Whether the discovered structure of the coefficient is the law's (None when the
        law's structure is not expressible in either library)."""
        kind, terms = self.discovered()
        if kind == "rate":
            if self.expected is None:
                return None
            return set(terms) == set(self.expected[self.coefficient_state])
        if kind == "not pooled":
            return None
        if self.coefficient_expected is None:
            return None if self.expected is None else False
        return kind == "coefficient" and set(terms) == set(self.coefficient_expected)

    def __iter__(self):
        return iter(self.applications)

    def __len__(self):
        return len(self.applications)

    def found(self, state: str) -> list[str] | None:
        """Names of the pooled structure's terms of ``state`` (None without one)."""
        s = self.structure.get(state)
        if s is None or not s.support:
            return None
        return [self.term_names[state][i] for i in s.support]

    @property
    def matches_law(self) -> bool | None:
        if self.expected is None or any(self.found(s) is None for s in self.expected):
            return None
        return all(set(self.found(s)) == set(self.expected[s]) for s in self.expected)


def _chunk(task) -> list:
    """Scan a chunk of applications (BLAS at one thread: module :mod:`~modelgen.runtime.blas`)."""
    with blas_threads(1):
        return _scan_chunk(*task)


def _scan_chunk(setup, apps, options, settings) -> list:
    out = []
    for app in apps:
        try:
            d, data = scan_application(app, setup, options, settings)
        except UserError:
            raise
        except Exception as exc:  # one bad application must not stop the procedure
            d, data = Discovery(int(app.id), "failed", f"discovery raised {type(exc).__name__}: {exc}"), {}
        pooled = _in_pool(d, settings)
        out.append((d, {s: r if pooled else RateScan(_compact(r.scan), r.correlation_time)
                        for s, r in data.items()}))
    return out


def _in_pool(d: Discovery, settings: DiscoveryOptions) -> bool:
    if d.status != "ok" or settings.pool == "none":
        return False
    return settings.pool == "all" or d.excited


class _Collector:
    """Pools the scans of the pool members as the applications' results arrive."""

    def __init__(self, setup: DiscoverySetup, settings: DiscoveryOptions):
        k = setup.library.rates[0].size if setup.library.rates else 0
        self.settings = settings
        self.pools = {s: PooledSelection(k, settings.max_terms, settings.consistency, settings.tolerance,
                                         settings.n_bootstrap, settings.seed) for s in setup.states}
        self.found, self.refit = [], []

    def absorb(self, part) -> None:
        for d, data in part:
            if _in_pool(d, self.settings):
                d.in_pool = True
                for state, r in data.items():
                    self.pools[state].add(r.scan, d.application)
                data = {s: RateScan(_compact(r.scan), r.correlation_time) for s, r in data.items()}
            self.found.append(d)
            self.refit.append(data)

    def structures(self, complexity) -> tuple[dict, dict]:
        settings, structure, notes = self.settings, {}, {}
        if settings.pool == "none":
            return structure, notes
        for state, pool in self.pools.items():
            if pool.n_applications < settings.min_pool:
                notes[state] = (f"{pool.n_applications} pooled applications (need >= {settings.min_pool}); "
                                "per-application terms reported")
                continue
            chosen = structure[state] = pool.select(complexity)
            if not chosen.support:
                notes[state] = (f"no support of up to {settings.max_terms} terms has coefficients that agree "
                                f"across the {pool.n_applications} pooled applications (consistency >= "
                                f"{settings.consistency:g}): the data's {state}' is not a sparse polynomial of "
                                f"degree <= {settings.degree} in the library's variables (outside the library, "
                                "or not excited); per-application terms reported")
        return structure, notes


def discover_procedure(procedure, law, degree: int = 3, options=None, settings=None, executor=None,
                       chunk_size: int = 16, progress=None) -> ProcedureDiscovery:
    """Discovery for every application of a procedure (or a list), pooled (module doc).

    ``options``: :class:`~.base.FitOptions` for the smoothing (default: TVR weight
    :data:`DISCOVERY_ALPHA_MU` for the coefficient); ``settings``: :class:`DiscoveryOptions`
    (``degree`` overrides its degree); ``executor``: anything with ``map(fn, items)``
    (chunks of ``chunk_size`` applications; the scans are pooled here as they arrive);
    ``progress(k)`` is called as ``k`` more applications are scanned. BLAS is held at one
    thread (the library's matrices are n x 20: a multi-threaded BLAS costs many times the
    work on a busy machine); parallelism is across applications, by the executor.
    """
    with blas_threads(1):
        return _discover_procedure(procedure, law, degree, options, settings, executor, chunk_size, progress)


def _discover_procedure(procedure, law, degree, options, settings, executor, chunk_size, progress):
    base = {} if settings is None else {f.name: getattr(DiscoveryOptions.coerce(settings), f.name)
                                        for f in fields(DiscoveryOptions)}
    settings = DiscoveryOptions(**{**base, "degree": degree})
    opts = FitOptions.coerce(options if options is not None else {"alpha_mu": DISCOVERY_ALPHA_MU})
    setup = prepare_discovery(law, settings.degree)
    apps = list(procedure.applications() if hasattr(procedure, "applications") else procedure)
    collect = _Collector(setup, settings)
    if executor is None:
        for app in apps:
            collect.absorb(_chunk((setup, [app], opts, settings)))
            if progress:
                progress(1)
    else:
        from ..runtime.executor import chunks

        tasks = [(setup, part, opts, settings) for part in chunks(apps, chunk_size)]
        step = max(1, 4 * int(getattr(executor, "workers", 1) or 1))
        for i in range(0, len(tasks), step):              # rounds bound the scans held at once
            for task, part in zip(tasks[i:i + step], executor.map(_chunk, tasks[i:i + step])):
                collect.absorb(part)
                if progress:
                    progress(len(task[1]))
    structure, notes = collect.structures(setup.complexity)
    names = {s: setup.library.term_names(j) for j, s in enumerate(setup.states)}
    result = ProcedureDiscovery(collect.found, structure, names, setup.expected, settings, notes)
    for d, data in zip(collect.found, collect.refit):
        _report_structure(d, data, result)
    _coefficient_pass(result, setup, apps, opts, settings, executor, chunk_size, progress)
    return result


def _speed_input(prepared) -> str | None:
    """The law's input measured as the sliding speed, or None."""
    return next((s.name for s in prepared.law.inputs if prepared.column(s.name) == "velocity"), None)


def _while_sliding(signals, speed_column: str, smoothed: np.ndarray, coefficient_column: str) -> np.ndarray:
    """The raw coefficient, NaN where the measured speed is at rest — at or below 0, or within
    :data:`.least_squares.NOISE_BAND` robust noise levels of it (a hold of a slide-hold-slide
    test): the library's ``log(v)`` is not defined there and the coefficient measured in a hold
    is static friction, so those samples are no rows of the regressions; the ageing term still
    integrates through them (:func:`.coefficient_library.scan` heals it over the hold's time)."""
    from .least_squares import input_noise_band

    raw = signals.raw(speed_column)
    band = float(input_noise_band(raw[None, :], smoothed[None, :])[0, 0])
    mu = signals.raw(coefficient_column).copy()
    mu[np.isfinite(raw) & ~(raw - band > 0)] = np.nan
    return mu


def _coefficient_chunk(task) -> list:
    """The coefficient library's scan of a chunk of applications (BLAS at one thread)."""
    with blas_threads(1):
        return _coefficient_scan_chunk(*task)


def _coefficient_scan_chunk(speed_column, coefficient_column, tau, apps, n_blocks) -> list:
    out = []
    for app in apps:
        if getattr(app, "status", "ok") != "ok":
            out.append(None)
            continue
        try:
            signals = Signals(app)
            v = signals.quadratic(speed_column, tau)
            mu = _while_sliding(signals, speed_column, v, coefficient_column)
            out.append(_coefficients.scan(int(app.id), signals.time, v, mu, n_blocks))
        except UserError:
            raise
        except Exception as exc:               # one bad application must not stop the procedure
            out.append((int(app.id), f"coefficient library raised {type(exc).__name__}: {exc}"))
    return out


def _coefficient_pass(result: ProcedureDiscovery, setup: DiscoverySetup, apps, opts, settings: DiscoveryOptions,
                      executor, chunk_size: int, progress) -> None:
    """The coefficient library (module :mod:`.coefficient_library`) when the coefficient's
    rate has no pooled structure that is a law of it (:meth:`ProcedureDiscovery.rate_law`):
    scan every application, pool, and write the verdict into ``result`` and its applications."""
    speed = _coefficient_setup(result, setup)
    if not settings.coefficient_library or speed is None or result.rate_law() is not None:
        return
    prepared = setup.prepared
    task = (prepared.column(speed), prepared.coefficient_column, opts.tau_inputs)
    scans = _note_failures(result, _coefficient_scans(task, apps, settings.n_blocks, executor, chunk_size))
    pool = _coefficient_pool(scans, settings)
    structure = _coefficients.select(pool, settings.sign_agreement, settings.tolerance, settings.max_unexplained,
                                     settings.n_bootstrap, settings.seed, speed, settings.max_spread)
    if len(pool) < settings.min_pool:
        _not_pooled(structure, len(pool), settings)
    _record_coefficient(result, scans, {sc.application for sc in pool}, structure, settings, speed)


def _coefficient_setup(result: ProcedureDiscovery, setup: DiscoverySetup) -> str | None:
    """Write the coefficient's state, the rate library's exponents, the speed's name and the
    law's terms in the coefficient library into ``result``; return the speed's name (or None)."""
    prepared = setup.prepared
    coefficient = prepared.law.coefficient
    is_state = coefficient.is_Symbol and coefficient.name in prepared.states
    result.coefficient_state = coefficient.name if is_state else None
    result._exponents = [r.exponents for r in setup.library.rates]
    speed = _speed_input(prepared)
    result.speed = speed or ""
    if speed is not None:
        result.coefficient_expected = _coefficients.expected_terms(prepared.law, speed)
    return speed


def _coefficient_scans(task, apps, n_blocks: int, executor, chunk_size: int) -> list:
    """:func:`_coefficient_chunk` over every application (in chunks on ``executor`` if given)."""
    if executor is None:
        return [x for app in apps for x in _coefficient_chunk(task + ([app], n_blocks))]
    from ..runtime.executor import chunks

    parts = executor.map(_coefficient_chunk, [task + (part, n_blocks) for part in chunks(apps, chunk_size)])
    return [x for part in parts for x in part]


def _note_failures(result: ProcedureDiscovery, scans) -> list:
    """Add each failed scan's message to its application's reason; return the scans."""
    for failed in (x for x in scans if isinstance(x, tuple)):
        d = next((d for d in result.applications if d.application == failed[0]), None)
        if d is not None:
            d.reason = "; ".join(r for r in (d.reason, failed[1]) if r)
    return [sc for sc in scans if sc is not None and not isinstance(sc, tuple)]


def _coefficient_pool(scans, settings: DiscoveryOptions) -> list:
    """The scans pooled by ``settings.pool`` (none, all, or those whose speed varies)."""
    if settings.pool == "none":
        return []
    return [sc for sc in scans if settings.pool == "all" or sc.variation >= settings.min_variation]


def _not_pooled(structure, n_pool: int, settings: DiscoveryOptions) -> None:
    """Too few applications to pool: no pooled verdict, per-application selections only."""
    structure.support, structure.terms, structure.pooled = None, None, False
    structure.reason = ("pooling is off; per-application selections only" if settings.pool == "none" else
                        f"{n_pool} applications with varying speed (need >= {settings.min_pool}) for the "
                        "coefficient library; per-application selections only")


def _record_coefficient(result: ProcedureDiscovery, scans, pooled_ids: set, structure, settings, speed) -> None:
    """Each application's own coefficient-library selection and the pooled verdict."""
    by_id = {d.application: d for d in result.applications}
    for sc in scans:
        d = by_id.get(sc.application)
        if d is None:
            continue
        if d.status == "failed" and d.reason.startswith("discovery needs every state measured"):
            d.status, d.reason = "ok", "state rates not scanned: " + d.reason[len("discovery "):]
        terms, value = _coefficients.own_selection(sc, settings.tolerance, settings.max_unexplained, speed)
        d.law_terms, d.law_value, d.law_in_pool = terms, value, sc.application in pooled_ids
        if structure.support is not None:
            d.law_unexplained = float(sc.unexplained[structure.support])
        if result.coefficient_expected is not None:
            d.law_matches = terms is not None and set(terms) == set(result.coefficient_expected)
    result.coefficient = structure
    result.coefficient_scans = scans


def _report_structure(d: Discovery, data: dict, found: ProcedureDiscovery) -> None:
    """Terms, coefficients, z and condition of the pooled structure in one application."""
    if d.status != "ok":
        return
    for state, r in data.items():
        chosen = found.structure.get(state)
        if chosen is None or not chosen.support or r.scan is None:
            continue
        support = np.array(chosen.support)
        coef, Gs = r.scan.refit(support)
        xi_n = coef * r.scan.scale[support] / r.scan.target_scale
        rss = max(r.scan.energy - float(xi_n @ r.scan.moment[support]), 0.0)
        dof = max(r.scan.n - support.size, 1)
        cov = rss / dof * r.correlation_time * np.linalg.inv(Gs)
        se = np.sqrt(np.maximum(np.diag(cov), 0.0)) * r.scan.target_scale / r.scan.scale[support]
        names = [found.term_names[state][i] for i in support]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(se > 0, np.abs(coef) / se, np.inf)
        d.terms[state] = names
        d.coefficients[state] = {t: float(c) for t, c in zip(names, coef)}
        d.z[state] = {t: float(v) for t, v in zip(names, z)}
        d.source[state] = "pooled"
        evals = np.linalg.eigvalsh(Gs)
        d.condition_number[state] = float(np.sqrt(evals[-1] / evals[0])) if evals[0] > 0 else float("inf")
    if d.expected is not None:
        d.matches_law = all(set(d.terms.get(s, ())) == set(d.expected[s]) for s in d.expected)


def discovery_rows(found) -> list[dict]:
    """Flat rows (one per application) for ``discovery.csv``: terms reported per state
    rate and where they come from, the application's own terms, coefficients and z."""
    apps = found.applications if isinstance(found, ProcedureDiscovery) else list(found)
    rows = []
    for d in apps:
        row = {"application": d.application, "status": d.status, "reason": d.reason,
               "n_candidates": d.n_candidates, "variation": d.variation, "excited": d.excited,
               "in_pool": d.in_pool, "matches_law": d.matches_law, "own_matches_law": d.own_matches_law}
        for state in d.terms:
            row[f"terms_{state}"] = " + ".join(d.terms[state]) if d.terms[state] else "(none)"
            row[f"source_{state}"] = d.source.get(state, "")
            row[f"expected_{state}"] = " + ".join(d.expected[state]) if d.expected else ""
            own = d.own_terms.get(state, [])
            row[f"own_terms_{state}"] = " + ".join(own) if own else "(none)"
            row[f"condition_{state}"] = d.condition_number.get(state, np.nan)
        for state, coefs in d.coefficients.items():
            for term, value in coefs.items():
                row[f"coef_{state}[{term}]"] = value
                row[f"z_{state}[{term}]"] = d.z.get(state, {}).get(term, np.nan)
        if d.law_in_pool or d.law_terms is not None or d.law_matches is not None:
            row["coefficient_terms"] = " + ".join(d.law_terms) if d.law_terms else "outside the library"
            row["coefficient_scanned"] = d.law_value
            row["coefficient_in_pool"] = d.law_in_pool
            row["coefficient_unexplained"] = d.law_unexplained
            row["coefficient_matches_law"] = d.law_matches
        rows.append(row)
    names = list(dict.fromkeys(k for r in rows for k in r))
    return [{k: r.get(k, "") for k in names} for r in rows]


def coefficient_rows(found: ProcedureDiscovery) -> list[dict]:
    """Rows for ``discovery_coefficient.csv``: one per candidate structure of the
    coefficient library (terms, scanned parameter and its median over the pool, pooled
    score, sign agreement, median unexplained share, admissible, chosen); empty when the
    coefficient library did not run."""
    st = found.coefficient
    if st is None:
        return []
    return [{**c, "n_applications": st.n_applications, "verdict": st.law(found.speed or "v")}
            for c in st.candidates]


def structure_rows(found: ProcedureDiscovery) -> list[dict]:
    """Rows for ``discovery_terms.csv``: per state and library term, whether the pooled
    structure has it, its bootstrap inclusion frequency, and for the structure's terms
    the consistency, mean coefficient and coefficient of variation over the pool."""
    rows = []
    for state, names in found.term_names.items():
        chosen: PooledStructure | None = found.structure.get(state)
        law = set(found.expected[state]) if found.expected else set()
        for i, term in enumerate(names):
            row = {"state": state, "term": term, "in_structure": False, "law_term": term in law,
                   "inclusion": np.nan, "consistency": np.nan, "mean_coefficient": np.nan, "cv": np.nan,
                   "n_applications": chosen.n_applications if chosen else 0,
                   "structure_frequency": chosen.frequency if chosen else np.nan,
                   "note": found.notes.get(state, "")}
            if chosen is not None:
                row["inclusion"] = float(chosen.inclusion[i])
                if i in chosen.support:
                    j = chosen.support.index(i)
                    row.update(in_structure=True, consistency=float(chosen.consistency[j]),
                               mean_coefficient=float(chosen.mean[j]), cv=float(chosen.cv[j]))
            rows.append(row)
    return rows
