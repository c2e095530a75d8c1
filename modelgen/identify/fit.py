"""Per-application identification of any declared friction law, and the one fit driver.

Three strategies (estimators with one interface, :mod:`.base`), chosen per law from what
the law and the data allow (:func:`choose_strategy`) and reported per application:

* ``equation-error`` (:class:`~.equation_error.EquationError`): every state measured and
  every rate polynomial in states and inputs — TVR derivatives + known-structure
  regression; the fast path and the initial guess of the output-error fit;
* ``algebraic`` (:class:`~.least_squares.AlgebraicLeastSquares`): a law without states —
  nonlinear least squares of the measured coefficient against its expression of
  parameters and inputs (Coulomb: the mean of the smoothed coefficient);
* ``output-error`` (:class:`~.least_squares.OutputError`): a law with unmeasured states,
  with ``fixed`` or ``shared`` parameters, or with non-polynomial rates — or any law with
  states when ``refine`` is asked (started from the equation-error estimate, kept where it
  lowers the output-error cost).

An application is ``ok`` only when every fitted parameter is finite; otherwise
``non-identifiable`` or ``failed`` with the reason. Parameters declared ``shared`` in the
law's ``[fit]`` are fitted jointly over the procedure after the per-application pass
(:func:`fit_shared`).

:func:`fit_procedure` is the one driver (``modelgen fit`` and ``modelgen run`` both use
it): applications in fixed chunks over any executor with ``map(fn, items)``; every law is
fitted to every application of a chunk with the signals smoothed once per application;
``finish(model, estimator)`` (picklable), run where the fit ran, turns each fitted
estimator into the caller's record (the study refits the band grid there).
"""

from __future__ import annotations

import dataclasses
import traceback
from pathlib import Path

import numpy as np

from ..data.validate import NO_TEMPERATURE_COLUMN_NOTE, READER_COLUMNS
from ..errors import ApplicationFailure, UserError
from . import adequacy, admissible, slow_misfit
from .base import ApplicationFit, Estimator, FitOptions, PreparedLaw, Signals, failed, flag_bounds, prepare
from .equation_error import BatchRefit, EquationError
from .least_squares import AlgebraicLeastSquares, OutputError
from .shared import fit_shared
from .trend import TrendOutputError

__all__ = ["FitOptions", "PreparedLaw", "ApplicationFit", "BatchRefit", "Estimator", "prepare", "choose_strategy",
           "estimate",
           "fit_application", "fit_procedure", "parameter_rows", "STRATEGIES"]

STRATEGIES = {"equation-error": EquationError, "algebraic": AlgebraicLeastSquares, "output-error": OutputError,
              "output-error-trend": TrendOutputError}
#: the strategies that simulate the law (output error, with or without a level trend per output)
SIMULATING = ("output-error", "output-error-trend")


def choose_strategy(law: PreparedLaw, options: FitOptions) -> str:
    """The strategy for ``law``: the option, else the law file's ``[fit] strategy``, else by
    what the law allows. A request the law cannot meet is a one-line error."""
    requested = options.strategy if options.strategy != "auto" else law.strategy
    where = law.source or None
    if requested not in ("auto", *STRATEGIES):
        raise UserError(f"unknown fit strategy {requested!r} (choose from auto, {', '.join(STRATEGIES)})")
    unmeasured = [s for s in law.states if s not in law.measured_states]
    if requested == "algebraic" and law.states:
        raise UserError(f"key 'fit.strategy': law {law.name!r} has states; 'algebraic' fits laws without states",
                        source=where)
    if requested in ("equation-error", *SIMULATING) and not law.states:
        raise UserError(f"strategy {requested!r} (--strategy or [fit] strategy): law {law.name!r} has no states "
                        "(nothing to differentiate or simulate); it is fitted by 'algebraic' (or give auto)",
                        source=where)
    if requested == "equation-error":
        _require_equation_error(law, unmeasured, where)
        return requested
    if requested != "auto":
        return requested
    return _auto_strategy(law, unmeasured)


def _require_equation_error(law: PreparedLaw, unmeasured: list[str], where) -> None:
    """Refuse a requested equation-error fit the law cannot take (a state unmeasured, no
    library, a parameter fixed or shared)."""
    if unmeasured:
        raise UserError(f"key 'fit.strategy': equation error needs every state measured; "
                        f"{', '.join(unmeasured)} has no [measured] column", source=where)
    if law.library is None:
        raise UserError(f"key 'fit.strategy': equation error is not possible: {law.library_error}", source=where)
    held = [*law.fixed, *law.shared]
    if held:
        raise UserError(f"key 'fit.strategy': equation error fits every parameter per application, but "
                        f"{', '.join(held)} is [fit] fixed or shared; give output-error or auto", source=where)


def _auto_strategy(law: PreparedLaw, unmeasured: list[str]) -> str:
    """The strategy ``auto`` picks: algebraic without states, equation error where every state
    is measured with a library and nothing fixed or shared, else output error."""
    if not law.states:
        return "algebraic"
    if unmeasured or law.library is None or law.fixed or law.shared:
        return "output-error"
    return "equation-error"


def output_error_start(base: EquationError) -> dict:
    """Output error's start from an equation-error fit: its finite parameters, those it
    rejected only as biased by the regressors' noise (``biased_start_``) and, for the
    parameters it did not report (not determined, not separable, smoothing), its regression's
    own values where they are finite and of the declared sign. A start is no result: a value
    the data determine badly is still nearer than the law file's default, which can lie
    orders of magnitude away and lead output error into another minimum (Ostermeyer,
    temperature noise 1.5 K: epsilon started at its default 10 where the data say 0.04, T0
    stepped to 0, epsilon 11x its truth; from the regression's values the fit is ok)."""
    start = {k: v for k, v in base.params_.items() if np.isfinite(v)}
    start = {**start, **getattr(base, "biased_start_", {})}
    refit = getattr(base, "_refitter", None)
    missing = [k for k in base.law.params if k not in start and k not in base.law.fixed]
    if missing and refit is not None and getattr(refit, "blocked", None):
        values = dataclasses.replace(refit, blocked=())(np.zeros((1, len(refit.state_of_band))))[0]
        signs = getattr(base.law, "signs", {}) or {}
        for k, v in zip(refit.library.parameters, values):
            if k in missing and np.isfinite(v) and (not signs.get(k) or v * signs[k] > 0):
                start[k] = float(v)
    return start


def _refined(app, law, options, signals, base: EquationError) -> Estimator:
    """Output error started from the equation-error estimate; kept where it fits better."""
    oe = OutputError(law, options, start=output_error_start(base)).fit(app, signals)
    if base.status_ != "ok":
        return oe if oe.status_ == "ok" else base
    base_cost = oe.cost_at(base.params_) if hasattr(oe, "_function") else float("inf")
    cost = oe.solution_.cost if getattr(oe, "solution_", None) is not None else float("inf")
    base.diagnostics_.update({"equation_error_cost": base_cost, "output_error_cost": cost})
    oe.diagnostics_.update({"equation_error_cost": base_cost, "output_error_cost": cost})
    if oe.status_ == "ok" and cost < base_cost:
        oe.diagnostics_["refined"] = True
        return oe
    return base


def _bias_limited(est: Estimator, law: PreparedLaw, opts: FitOptions) -> bool:
    """Equation error (chosen by ``auto``) rejected parameters because the TV smoothing's own
    bias (a curved state, a corner of a rate) does not settle under its correction
    (``unsettled_``; its reason ends "or use output error"): output error, which neither
    smooths nor differentiates, is then tried from that estimate and kept where it is ``ok``
    (:func:`_refined`). Measured on drags of a procedure the Ostermeyer law generated
    (``benchmarks/independent_truth.py``): equation error left 2 of 3 drags
    non-identifiable, output error fits every one with calibrated standard errors; with the
    correction's remaining error read as the whole tail of its iteration
    (:func:`.equation_error.remaining_smoothing_error`) the drags whose correction contracts
    slowly come here too (7 and 10 more on seeds 0-2 and 10-12, ``bench_ee_drags.py``). A
    requested ``--strategy equation-error`` is kept as asked; a rejection for the
    regressors' noise (errors in variables) is not retried."""
    return (est.status_ == "non-identifiable" and bool(getattr(est, "unsettled_", ()))
            and opts.strategy == "auto" and law.strategy == "auto")


def estimate(app, law, options=None, signals: Signals | None = None) -> Estimator:
    """The fitted estimator of one application (the strategy of :func:`choose_strategy`)."""
    prepared = prepare(law)
    opts = FitOptions.coerce(options)
    signals = signals if signals is not None else Signals(app, opts.average_step)
    est = _fitted(app, prepared, opts, signals)
    return _checked(est, app, prepared, opts, signals, _steady_checks(prepared, [(est, signals)])[0])


def _fitted(app, prepared: PreparedLaw, opts: FitOptions, signals: Signals) -> Estimator:
    """:func:`estimate` up to the admissibility check, which :func:`_checked` makes."""
    strategy = choose_strategy(prepared, opts)
    if strategy in SIMULATING and _equation_error_possible(prepared):
        start = output_error_start(EquationError(prepared, opts).fit(app, signals))
        est = STRATEGIES[strategy](prepared, opts, start=start).fit(app, signals)
    else:
        est = STRATEGIES[strategy](prepared, opts).fit(app, signals)
    usable = getattr(app, "status", "ok") == "ok"
    if strategy == "equation-error" and opts.refine and est.status_ != "failed" and usable:
        est = _refined(app, prepared, opts, signals, est)
    elif strategy == "equation-error" and usable and _bias_limited(est, prepared, opts):
        est = _refined(app, prepared, opts, signals, est)
    if strategy == "equation-error" and usable and _outside_bounds(prepared, est.params_):
        est = _bounded(app, prepared, opts, signals, est)
    _require_finite(est)
    flag_bounds(est)
    return est


def _checked(est: Estimator, app, prepared: PreparedLaw, opts: FitOptions, signals: Signals,
             check: _Check | None) -> Estimator:
    """:func:`estimate` after :func:`_fitted`: the admissibility check of an ``ok`` fit
    (``check``: what it reads, :func:`_steady_checks`) and the adequacy statistics."""
    if est.status_ == "ok":
        est = _require_admissible(est, app, prepared, opts, signals, check)
    _note_outside(est, prepared)
    _adequacy(est, prepared, signals)
    return est


def _note_outside(est: Estimator, law: PreparedLaw) -> None:
    """A ``non-identifiable`` fit whose determined parameters leave the law's admissible
    bounds says which (its status is about what it does not determine; the pooling does not
    use those estimates, :mod:`modelgen.uq.pooled`)."""
    beyond = admissible.beyond_bounds(law.law, est.params_) if est.status_ == "non-identifiable" else []
    if beyond:
        est.reason_ = (f"{est.reason_}; " if est.reason_ else "") + \
            f"outside the law's admissible region: {', '.join(beyond)} (not used in the population)"


def _adequacy(est: Estimator, law: PreparedLaw, signals: Signals) -> None:
    """The adequacy statistics of the fitted law's simulated trace (:mod:`.adequacy`)."""
    if est.status_ in ("ok", "inadmissible") and est.trace_ is not None:
        raw = {name: signals.raw(column) for name, column in law.outputs.items()}
        est.diagnostics_.update(adequacy.statistics(est.trace_, raw, signals.time))


def _operating_inputs(law: PreparedLaw, signals: Signals) -> dict:
    """The application's operating point: the mean of each measured input over its samples."""
    out = {}
    for name in law.inputs:
        raw = signals.raw(law.column(name))
        out[name] = float(np.nanmean(raw)) if np.isfinite(raw).any() else float("nan")
    return out


def _state_hint(law: PreparedLaw, signals: Signals) -> dict:
    """Mean measured value of each measured state (a start for the law's steady state)."""
    out = {}
    for name in law.measured_states:
        raw = signals.raw(law.column(name))
        if np.isfinite(raw).any():
            out[name] = float(np.nanmean(raw))
    return out


@dataclasses.dataclass
class _Check:
    """What the admissibility check of one fit reads of its application (:func:`_check_of`):
    the mean inputs, the measured states' means (a start for the steady state), the input
    points visited, and the fit's steady coefficients there (None: computed in the check)."""

    inputs: dict
    hint: dict
    visited: dict
    steady: np.ndarray | None = None


def _check_of(law: PreparedLaw, signals: Signals) -> _Check:
    return _Check(_operating_inputs(law, signals), _state_hint(law, signals), _visited_inputs(law, signals))


def _steady_checks(law: PreparedLaw, fits: list) -> list:
    """The :class:`_Check` of each of several fits of one law (``fits``: ``(estimator,
    signals)``), the steady coefficients of every ``ok`` fit at the inputs its application
    visited computed together (:func:`.admissible.steady_coefficients_many`: the same
    numbers as one by one, where the Python around the Newton iteration of one application's
    twenty points cost more than its arithmetic, 3-5 % of the default study's fits); None
    for a fit that is not ``ok`` (it is not checked)."""
    checks = [_check_of(law, signals) if est.status_ == "ok" else None for est, signals in fits]
    jobs, where = [], []
    for i, ((est, _), check) in enumerate(zip(fits, checks)):
        points = admissible.steady_points(check.visited) if check is not None else None
        if points is not None:
            jobs.append((est.params_, points, check.hint))
            where.append(i)
    if len(jobs) > 1:
        values = admissible.steady_coefficients_many(law.law, jobs)
        for i, mu in zip(where, values or ()):
            checks[i].steady = mu
    return checks


def _require_admissible(est: Estimator, app, law: PreparedLaw, options: FitOptions, signals: Signals,
                        check: _Check) -> Estimator:
    """``ok`` only inside the law file's ``[admissible]`` region and with what every friction
    law must meet (:func:`.admissible.unphysical`: the fitted coefficient within its range
    along the application and at the steady state at the mean inputs), declared or not. An
    equation-error fit outside is refitted by output error from a start inside the bounds
    (which keeps one-signed parameters on their side); a fit that stays outside is
    ``inadmissible`` with what it breaks."""
    inputs, hint, visited = check.inputs, check.hint, check.visited
    broken = _broken(est, law, inputs, hint, visited, check.steady)
    if not broken:
        return est
    if est.strategy_ == "equation-error" and law.states:
        start = {k: v for k, v in admissible.project(law.law, est.params_).items() if np.isfinite(v)}
        oe = OutputError(law, options, start=start).fit(app, signals)
        _require_finite(oe)
        again = _broken(oe, law, inputs, hint, visited) if oe.status_ == "ok" else None
        if again == []:
            oe.diagnostics_["admissible_refit"] = ("equation error gave " + "; ".join(broken)
                                                   + ": refitted by output error inside the admissible region")
            return oe
        reason = _outside_reason(law) + "; ".join(broken)
        refit = "; refitted inside its bounds by output error: " if admissible.table(law.law) \
            else "; refitted by output error: "
        if again:
            reason += refit + "; ".join(again)
        elif oe.status_ != "ok":
            reason += refit + (oe.reason_ or oe.status_)
        est.status_, est.reason_ = "inadmissible", reason
        return est
    est.status_ = "inadmissible"
    est.reason_ = _outside_reason(law) + "; ".join(broken)
    return est


def _broken(est: Estimator, law: PreparedLaw, inputs: dict, hint: dict, visited: dict,
            steady: np.ndarray | None = None) -> list[str]:
    """What the fitted ``est`` breaks: the declared region (relax at the mean ``inputs``),
    then every friction law's checks on its coefficient (along its simulated trace and at
    the steady state at the ``visited`` inputs; ``steady``: its values there, computed
    already)."""
    along = _fitted_coefficient(est, law)
    broken = admissible.violations(law.law, est.params_, inputs, hint, skip=law.fixed) \
        if admissible.table(law.law) else []
    return broken + admissible.unphysical(law.law, est.params_, visited, hint, along, steady=steady)


#: windows of an application over which its inputs are averaged for the steady-coefficient check
VISITED_WINDOWS = 16
#: the quantiles of each input at whose samples the steady coefficient is checked too
VISITED_QUANTILES = (0.01, 0.99)


def _visited_inputs(law: PreparedLaw, signals: Signals) -> dict:
    """Input points the application visited (name -> (K,)): first its mean inputs, then the
    mean of each input over each of :data:`VISITED_WINDOWS` consecutive windows of its
    samples, then the samples (every input as measured there) where one input is at a
    quantile of :data:`VISITED_QUANTILES` — the inputs the fit saw at their ends."""
    raws = {name: np.asarray(signals.raw(law.column(name)), dtype=np.float64) for name in law.inputs}
    out = {}
    for name, raw in raws.items():
        seen = np.isfinite(raw)
        if not raw.size:
            out[name] = np.array([np.nan])
            continue
        starts = np.unique(np.linspace(0, raw.size, VISITED_WINDOWS + 1).astype(np.int64)[:-1])
        sums = np.add.reduceat(np.where(seen, raw, 0.0), starts)
        counts = np.add.reduceat(seen.astype(np.float64), starts)
        with np.errstate(all="ignore"):
            means = np.where(counts > 0, sums / counts, np.nan)
            mean = float(sums.sum() / counts.sum()) if counts.sum() else np.nan
        out[name] = np.concatenate([[mean], means])
    rows = np.flatnonzero(np.all([np.isfinite(r) for r in raws.values()], axis=0)) if raws else np.array([], int)
    if rows.size:
        picks = []
        ranks = [int(q * (rows.size - 1)) for q in VISITED_QUANTILES]
        for raw in raws.values():
            picks += [rows[i] for i in _stable_order_statistics(raw[rows], ranks)]
        out = {name: np.concatenate([out[name], raws[name][picks]]) for name in out}
    return out


def _stable_order_statistics(x: np.ndarray, ranks: list[int]) -> list[int]:
    """The indices ``np.argsort(x, kind="stable")[ranks]`` without sorting ``x`` (n,):
    the value of each rank by partition, then among the samples equal to it the one whose
    place in index order is the rank less the count of smaller samples."""
    values = np.partition(x, ranks)[ranks]
    out = []
    for rank, value in zip(ranks, values):
        out.append(int(np.flatnonzero(x == value)[rank - int(np.count_nonzero(x < value))]))
    return out


def _fitted_coefficient(est: Estimator, law: PreparedLaw):
    """The fitted coefficient along the application (the trace's simulated coefficient
    output), or None without a trace. Where the fit left samples out because the law's
    output is not defined there (``n_undefined``: a hold's ``log(v_r)``), the trace is not
    finite exactly there (a fit whose law is not finite elsewhere has failed), and those
    samples are not judged."""
    trace = est.trace_ or {}
    simulated = trace.get("simulated") or {}
    from ..lawsim.facts import output_texts

    for name, text in output_texts(law.law).items():
        if name in simulated and text == law.coefficient:
            values = np.asarray(simulated[name], dtype=np.float64)
            return values[np.isfinite(values)] if est.diagnostics_.get("n_undefined") else values
    return None


def _outside_reason(law: PreparedLaw) -> str:
    if admissible.table(law.law):
        return "outside the law's admissible region: "
    return ("the law file declares no [admissible] region, and the fit breaks what every friction law "
            "must meet: ")


def _outside_bounds(law: PreparedLaw, params: dict) -> list[str]:
    """Parameters whose finite estimate lies outside their ``[fit] bounds``."""
    return [p for p, (lo, hi) in law.bounds.items() if np.isfinite(params.get(p, np.nan))
            and not lo <= params[p] <= hi]


def _bounded(app, law, options, signals, base: Estimator) -> Estimator:
    """Equation error does not take bounds: where its estimate leaves them, output error (which
    does) from the estimate clipped into them; the application fails if that fails too."""
    start = {p: float(np.clip(v, *law.bounds[p])) if p in law.bounds else v
             for p, v in base.params_.items() if np.isfinite(v)}
    est = OutputError(law, options, start=start).fit(app, signals)
    outside = _outside_bounds(law, base.params_)
    note = f"equation error gave {', '.join(outside)} outside [fit] bounds"
    est.diagnostics_["bounded_refit"] = note
    if est.status_ != "ok":
        est.reason_ = f"{note}; the bounded output-error refit: {est.reason_}"
    return est


def _equation_error_possible(law: PreparedLaw) -> bool:
    """Every state measured and a known-structure library: equation error gives the start."""
    return bool(law.states) and law.library is not None and set(law.measured_states) == set(law.states)


def _require_finite(est: Estimator) -> None:
    """``ok`` only with every fitted parameter finite (a last guard on every strategy)."""
    if est.status_ != "ok":
        return
    fitted = [p for p in est.law.params if p not in est.law.fixed]
    missing = [p for p in fitted if not np.isfinite(est.params_.get(p, np.nan))]
    if missing:
        est.status_ = "non-identifiable"
        est.reason_ = f"{', '.join(missing)} not determined (no finite estimate)"


def fit_application(app, law, options=None, signals: Signals | None = None) -> ApplicationFit:
    """Fit one application (an ``Application`` of :mod:`modelgen.data`) -> :class:`ApplicationFit`.

    ``law``: a ``FrictionLaw`` or a :class:`PreparedLaw` (prepare once when fitting many);
    ``options``: :class:`FitOptions`, a mapping of its fields, or ``None``.
    """
    return estimate(app, law, options, signals).result()


def _exception_record(law: PreparedLaw, app_id: int, exc: Exception) -> ApplicationFit:
    if isinstance(exc, ApplicationFailure):          # a reason in words: it is the whole reason
        return failed(app_id, law, str(exc))
    last = traceback.extract_tb(exc.__traceback__)[-1]
    return failed(app_id, law, f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})")


def _result(model: str, est: Estimator):
    return est.result()


def fit_applications(apps, laws: dict, options=None, finish=None) -> list[dict]:
    """Fit every law to every application: one dict model -> record per application.

    ``laws``: model (or law) name -> :class:`PreparedLaw`; ``finish(model, estimator)``
    makes the record (default: the :class:`ApplicationFit`). A law that raises on one
    application gives a failed record with the exception; user errors (a bad law file)
    propagate.

    Every array of one application is small (thousands of samples, a few columns): BLAS runs
    on one thread here, where a multi-threaded BLAS spends more on waking its threads than
    on the work (several times the single-thread time on a busy machine); parallelism is
    across applications, by the executor.
    """
    from ..runtime.blas import blas_threads

    opts = FitOptions.coerce(options)
    finish = finish or _result
    with blas_threads(1):
        return _fit_each(apps, laws, opts, finish)


def _fit_each(apps, laws: dict, opts: FitOptions, finish) -> list[dict]:
    """Every law fitted to every application, a group of applications (:func:`_groups`) at a
    time: their signals smooth together, then every fit up to its admissibility check
    (:func:`_fitted`), the checks of each law's fits together (:func:`_steady_checks`), and
    each fit completed and finished, in order (the same records as one by one)."""
    out = []
    prepared = {}          # name -> the prepared law, once the first application can be fitted with it
    for pairs in _groups(apps, opts.average_step):
        fitted = [{name: _first_stage(app, name, law, prepared, opts, signals) for name, law in laws.items()}
                  for app, signals in pairs]
        checks = {}
        for name in laws:
            mine = [(i, row[name]) for i, row in enumerate(fitted) if isinstance(row[name], Estimator)]
            found = _steady_checks(prepared[name], [(est, pairs[i][1]) for i, est in mine]) if mine else []
            checks.update({(i, name): check for (i, _), check in zip(mine, found)})
        for i, ((app, signals), row_fits) in enumerate(zip(pairs, fitted)):
            row = {}
            for name, law in laws.items():
                stage = row_fits[name]
                if not isinstance(stage, Estimator):     # the record of a fit that could not start or raised
                    row[name] = _finished_failure(finish, name, law, opts, stage)
                    continue
                try:
                    row[name] = finish(name, _with_slow_statistics(
                        _checked(stage, app, prepared[name], opts, signals, checks.get((i, name))), opts))
                except UserError:
                    raise
                except Exception as exc:  # one bad application must not stop the procedure
                    record = _exception_record(law, int(app.id), exc)
                    row[name] = _finished_failure(finish, name, law, opts, record)
            out.append(row)
    return out


def _with_slow_statistics(est: Estimator, opts: FitOptions) -> Estimator:
    """``est`` with its share of the procedure's slow-misfit estimate in its diagnostics
    (:func:`.slow_misfit.statistics`; an ``ok`` least-squares fit, ``slow_misfit`` on), which
    :func:`fit_procedure` and the study pool over the procedure (:func:`.slow_misfit.apply`)."""
    if opts.slow_misfit and est.status_ == "ok" and isinstance(est, (OutputError, AlgebraicLeastSquares)):
        stat = slow_misfit.statistics(est)
        if stat is not None:
            est.diagnostics_[slow_misfit.KEY] = stat
    return est


def _finished_failure(finish, name: str, law, opts: FitOptions, record):
    """A failed application's row entry: its ``record``, or ``finish`` run on it as on any fit."""
    return finish(name, _FailedEstimator(law, opts, record)) if finish is not _result else record


def _first_stage(app, name: str, law, prepared: dict, opts: FitOptions, signals: Signals):
    """One application's fit of ``law`` up to its admissibility check: the estimator of
    :func:`_fitted`, or the failed record (a column the law reads is absent, or the fit
    raised). ``prepared``: name -> prepared law, where the law is prepared once (as
    :func:`estimate` does, only for an application it is fitted to)."""
    lacking = _absent_columns(app, law)
    if lacking:
        return failed(int(app.id), law, lacking, diagnostics=signals.reader)
    try:
        if name not in prepared:
            prepared[name] = prepare(law)
        return _fitted(app, prepared[name], opts, signals)
    except UserError:
        raise
    except Exception as exc:  # one bad application must not stop the procedure
        return _exception_record(law, int(app.id), exc)


#: applications whose signals smooth together (:meth:`Signals.together`) when fitted in
#: this process: a fit task's chunk (16), or this many of a stream of applications
TOGETHER = 16


def _groups(apps, average_step: float | None = None):
    """Lists of ``(application, Signals)`` pairs, in order, of up to :data:`TOGETHER`
    consecutive applications whose signals smooth together (the same numbers as alone);
    ``apps`` may be a stream (read :data:`TOGETHER` at a time)."""
    from itertools import islice

    it = iter(apps)
    while True:
        group = list(islice(it, TOGETHER))
        if not group:
            return
        yield list(zip(group, Signals.together(group, average_step)))


def _absent_columns(app, law: PreparedLaw) -> str:
    """Why ``law`` cannot be fitted to ``app`` when the data do not hold a column it reads
    (a reading profile that does not map it), else ""."""
    absent = set(getattr(app, "absent", ()) or ())
    needed = set(law.measured.values()) | set(law.outputs.values())
    lacking = sorted(needed & absent)
    if not lacking:
        return ""
    notes = (getattr(app, "decisions", None) or {}).get("reader_notes") or ""
    if lacking == ["temperature"] and NO_TEMPERATURE_COLUMN_NOTE in notes:
        return ("the law reads temperature, which the file does not hold: it has no temperature column (map the "
                "file's temperature column with --columns temperature=NAME, or fit a law that does not read it)")
    return (f"the law reads {', '.join(lacking)}, which the data do not hold for this application "
            f"(no value in its loaded phase, not a column of the file or not mapped by the reading profile)")


class _FailedEstimator(Estimator):
    """An estimator standing for a fit that raised (so ``finish`` sees one interface)."""

    def __init__(self, law, options, record: ApplicationFit):
        super().__init__(law, options)
        self._record = record
        self.status_, self.reason_, self.params_ = record.status, record.reason, record.params
        self.strategy_ = ""

    def result(self) -> ApplicationFit:
        return self._record

    def refit(self, shifts):
        return np.full((np.atleast_2d(shifts).shape[0], len(self.law.params)), np.nan)


def _chunk(task: tuple) -> list[dict]:
    laws, apps, options, finish = task
    return fit_applications(apps, laws, options, finish)


def _estimator(model: str, est: Estimator) -> Estimator:
    return est


def _joint(task: tuple) -> list[ApplicationFit]:
    """One law with shared parameters over all applications (one task: the joint pass needs
    every application's fitted estimator, whose residual functions stay in the process that
    built them): the per-application pass, then the joint fit from its solutions
    (:func:`fit_shared`) -> one record per application."""
    from ..runtime.blas import blas_threads

    name, law, apps, options = task
    with blas_threads(1):
        ests = [row[name] for row in _fit_each(apps, {name: law}, options, _estimator)]
        fit_shared(law, ests)
        for i, (app, est) in enumerate(zip(apps, ests)):
            if "shared" in est.diagnostics_ and est.status_ == "ok":
                est.diagnostics_.pop("at_bound", None)
                _require_finite(est)
                flag_bounds(est)
                # the joint values are judged like any fit's
                ests[i] = est = _checked(est, app, law, options, est.signals_, _check_of(law, est.signals_))
        return [est.result() for est in ests]


def fit_procedure(procedure, law, executor=None, options=None, chunk_size: int = 16, finish=None,
                  progress=None):
    """Fit every application of a ``Procedure`` (or a list of applications), in id order.

    ``law``: one law (``FrictionLaw`` or :class:`PreparedLaw`) -> list of
    :class:`ApplicationFit`; or a mapping name -> law -> list of dicts name -> record.
    ``executor``: anything with ``map(fn, items)`` returning results in order
    (:mod:`modelgen.runtime.executor`); ``None`` runs in this process. Tasks are chunks of
    ``chunk_size`` consecutive applications; the prepared laws travel with each task.
    A law that declares parameters ``shared`` is one task over all applications: its
    per-application pass, then the joint fit of the shared parameters started from that
    pass's solutions (:func:`fit_shared`), where its estimators are.
    """
    single = not isinstance(law, dict)
    laws = {"law": prepare(law)} if single else {k: prepare(v) for k, v in law.items()}
    opts = FitOptions.coerce(options)
    for prepared in laws.values():
        choose_strategy(prepared, opts)   # a strategy a law cannot meet: one line, before any work
    if finish is not None and any(v.shared for v in laws.values()):
        raise UserError("shared parameters are fitted after the per-application pass; "
                        "this driver call cannot refit them (no record hook)")
    apps = procedure.applications() if hasattr(procedure, "applications") else procedure
    each = {k: v for k, v in laws.items() if not v.shared}
    if len(each) < len(laws):
        apps = list(apps)          # read twice: by the chunks and by the joint tasks
    rows = _fit_chunks(apps, each, opts, finish, executor, chunk_size, progress) if each else [{} for _ in apps]
    if len(each) < len(laws):
        rows = _fit_joint(apps, laws, rows, opts, executor, -(-len(apps) // chunk_size) if not each else 0,
                          progress)
    for name in each:
        slow_misfit.apply([row[name] for row in rows])
    return [row["law"] for row in rows] if single else rows


def _fit_joint(apps, laws: dict, rows: list[dict], opts: FitOptions, executor, chunks: int, progress) -> list[dict]:
    """The laws with shared parameters, one task each (:func:`_joint`), added to the rows of
    the others in the order of ``laws``; ``chunks``: what the tasks together advance the
    progress by (the bar counts chunks of applications)."""
    joint = [name for name, law in laws.items() if law.shared]
    tasks = [(name, laws[name], apps, opts) for name in joint]
    results = _map(executor, _joint, tasks, _weighted(progress, chunks, len(tasks)))
    for name, fits in zip(joint, results):
        for row, fit in zip(rows, fits):
            row[name] = fit
    return [{name: row[name] for name in laws} for row in rows]


def _fit_chunks(apps, laws: dict, opts: FitOptions, finish, executor, chunk_size: int, progress) -> list[dict]:
    """The per-application pass of ``laws`` in chunks over ``executor`` (None: here)."""
    if executor is None:
        return fit_applications(apps, laws, opts, finish)
    from ..runtime.executor import iter_chunks

    # each chunk handed over as soon as it is read: the workers fit while this process reads on
    tasks = ((laws, part, opts, finish) for part in iter_chunks(apps, chunk_size))
    kwargs = {"progress": progress} if progress is not None else {}
    return [row for part in executor.map(_chunk, tasks, **kwargs) for row in part]


def _map(executor, fn, tasks: list, progress) -> list:
    if executor is None:
        return [fn(task) for task in tasks]
    kwargs = {"progress": progress} if progress is not None else {}
    return executor.map(fn, tasks, **kwargs)


def _weighted(progress, total: int, n_tasks: int):
    """``progress`` advanced by ``total`` over ``n_tasks`` results (None: no progress)."""
    if progress is None or not total:
        return None
    done = [0]

    def advance(n: int) -> None:
        step = total * (done[0] + n) // n_tasks - total * done[0] // n_tasks
        done[0] += n
        progress(step)
    return advance


#: equation error's smoothing correction per parameter (standard errors left after its second
#: step, and that iteration's contraction per step): columns of ``parameters.csv`` where a fit has them
SMOOTHING_COLUMNS = ("smoothing_residual_", "smoothing_contraction_")
#: the diagnostics of the samples a fit left out because the law's output is not defined there
UNDEFINED_COLUMNS = ("n_undefined", "undefined_s", "undefined", "n_at_rest")


_FLAG_COLUMNS = ("at_bound", "unbounded", "unbounded_reason")
#: columns of ``parameters.csv`` that are not a parameter's (besides the diagnostics and the reader's)
_FIXED_COLUMNS = ("mu_mean", "mu_min", "mu_max", *_FLAG_COLUMNS, "condition_number", "n_samples", "rate_hz",
                  "n_missing")


def parameter_rows(fits: list[ApplicationFit]) -> list[dict]:
    """Flat table rows (one per application) for ``parameters.csv``."""
    bands = list(dict.fromkeys(k for f in fits for k in f.bands))
    rmse = list(dict.fromkeys(k for f in fits for k in f.diagnostics
                              if k.startswith(("rmse_sim_", "r2_", "se_shared_", adequacy.PREFIX, *SMOOTHING_COLUMNS))))
    # samples left out where the law's output is not defined (a hold): columns when any fit has them
    rmse += [k for k in UNDEFINED_COLUMNS if any(k in f.diagnostics for f in fits)]
    # samples per block mean where the data were averaged (--average-step): a column when any fit was
    rmse += [k for k in ("averaged_samples",) if any(k in f.diagnostics for f in fits)]
    rows = [_parameter_row(f, bands, rmse) for f in fits]
    names = list(dict.fromkeys(k for r in rows for k in r))
    return [{k: r.get(k, np.nan) for k in names} for r in rows]


def _parameter_row(f: ApplicationFit, bands: list[str], columns: list[str]) -> dict:
    """One application's row of ``parameters.csv``: estimates, standard errors, intervals,
    the smoothed COF, the bands' bias, flags, ``columns`` of the diagnostics, the reader's."""
    row = {"application": f.application, "law": f.law, "status": f.status, "strategy": f.strategy,
           "reason": f.reason}
    taken = {*row, *_FIXED_COLUMNS, *columns, *READER_COLUMNS,
             *(f"{b}_bias_{e}" for b in bands for e in ("min", "max"))}
    # a parameter named like a column of the table (``status``, ``mu_mean``) is written as
    # ``parameter_<name>``: one key of the row would otherwise hold both, the later one winning
    row.update({(f"parameter_{k}" if k in taken else k): v for k, v in f.params.items()})
    if f.covariance is not None:
        for name, var in zip(f.params, np.diag(np.asarray(f.covariance))):
            row[f"se_{name}"] = float(np.sqrt(var)) if var >= 0 else float("nan")
    for name, (lo, hi) in f.intervals.items():
        row[f"lo_{name}"], row[f"hi_{name}"] = lo, hi
    row.update({k: f.coulomb.get(k, np.nan) for k in ("mu_mean", "mu_min", "mu_max")})
    for name in bands:
        lo, hi = f.bands.get(name, (np.nan, np.nan))
        row[f"{name}_bias_min"], row[f"{name}_bias_max"] = lo, hi
    row.update({k: f.diagnostics.get(k, "") for k in _FLAG_COLUMNS})
    for k in ("condition_number", *columns, "n_samples", "rate_hz", "n_missing"):
        row[k] = f.diagnostics.get(k, np.nan)
    row.update({k: f.diagnostics.get(k) for k in READER_COLUMNS})
    return row

