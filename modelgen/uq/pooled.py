"""Every application used: the study's partial pooling and P(stable | data) per application.

After the per-application fits of one model, :func:`pool_records` fits the procedure's
population of parameters (:mod:`modelgen.identify.population`) from every application
that determines at least one parameter — ``ok`` and ``non-identifiable`` alike, each with
its own covariance plus an accuracy floor of :data:`ACCURACY_FLOOR` of the component's
typical size — refits it on :data:`N_REPLICATES` resamples of the applications, and gives
every application its posterior under the fit and under each replicate. An application whose
estimator left parameters undetermined keeps its status and reason (flagged in every
output) and *borrows* them: its nominal parameters become its posterior median, so it
enters every CDF and probability instead of being dropped. Its model-error band is not
measured (the estimator simulates only complete fits), so its band grid is its nominal
point (counted, ``n_without_band``). Applications that determine every parameter keep
their own estimate as the nominal one (their posterior differs from it by the shrinkage).

An ``inadmissible`` application (its fit outside the law's admissible region, its refit
inside the bounds not usable either) is not dropped: it enters with the estimates its fit
gives inside the region — in coefficient space the rates none of its out-of-bounds
parameters enters, in parameter space the parameters inside the bounds — or with none,
borrows the rest, keeps its status and reason (extended with what it borrowed) and counts in
``n_inadmissible_borrowing``. A borrowing application whose posterior point lies outside the
bounds gets the point of its posterior restricted to them (:func:`_restricted_points`); one
whose whole posterior lies outside enters with none of its estimates. Its posterior draws
outside the region are not counted as stable or as squeal (:func:`stability_probabilities`).

:func:`stability_probabilities` then turns each application's posterior into
``P(stable | data of application i)`` by seeded draws through the model's evaluator under
every replicate (the posterior predictive), and P(stable) as the mean of those with the
standard deviation of the realised share given the data, the population's uncertainty
and the borrowing applications' common selection (:func:`selection_variance`) included
(``results.MODEL.pooling.p_stable``: ``expected``, ``sd``, ``sd_within``, ``sd_population``,
``sd_selection``, ``lo``, ``hi``), and
``misfit_note`` (:func:`misfit_note`): in words, when the fitted law leaves a systematic
misfit that the interval does not cover.
"""

from __future__ import annotations

import numpy as np

#: relative accuracy floor of every application's estimate (``with_accuracy_floor``):
#: chosen on seeds 0-9 of benchmarks/bench_pooling.py, reported on seeds 100-109
ACCURACY_FLOOR = 0.002
#: resamples of the applications for the population's own uncertainty
N_REPLICATES = 20
#: fewest posterior draws per application and population replicate
MIN_DRAWS_PER_REPLICATE = 50

METHOD = ("random-effects model of the per-application parameters (log where positive): population mean and "
          "covariance by EM (restricted maximum likelihood, the mean integrated out) on every application's estimate "
          "with its own covariance (an accuracy floor of "
          f"{100 * ACCURACY_FLOOR:g} % of each component's typical size added; undetermined parameters "
          "integrated out), refitted on resamples of the applications for its own uncertainty; each "
          "application's posterior = precision-weighted "
          "combination of its estimate and the population; P(stable | data) per application from draws of its "
          "posterior under every population replicate (posterior predictive)")


#: a population is only fitted when at least this many, and this share, of the entering
#: applications determine every parameter themselves: borrowing is for the exceptions, not
#: a way to use a law that most applications do not support
MIN_COMPLETE = 5
MIN_COMPLETE_SHARE = 0.5


def _enters(rec) -> bool:
    return rec.status in ("ok", "non-identifiable")


def _judged(rec) -> bool:
    """An application whose own fit lies outside the law's admissible region (``inadmissible``
    from its identification, not yet pooled): it enters with the estimates its fit gives
    inside the region (or none) and is judged at its posterior under the population."""
    return rec.status == "inadmissible" and not rec.borrowed


def _beyond(rec, names: tuple, bounds: dict | None) -> tuple:
    """The parameters of ``rec``'s fit that are determined (finite) and outside ``bounds``
    (name -> (lo, hi)): a non-identifiable fit's estimates the population does not use."""
    out = []
    for k in names:
        v = float(rec.params.get(k, np.nan))
        lo, hi = (bounds or {}).get(k, (-np.inf, np.inf))
        if np.isfinite(v) and not lo <= v <= hi:
            out.append(k)
    return tuple(out)


def _outside_bounds(rec, names: tuple, bounds: dict | None) -> tuple:
    """The parameters of ``rec``'s own fit that are not finite or outside ``bounds`` (name ->
    (lo, hi), the law's ``[admissible]`` bounds); every parameter when none is (the fit
    breaks a condition of the whole law, such as its steady coefficient's range, which no one
    parameter carries) or the law declares no bounds."""
    beyond = _beyond(rec, names, bounds)
    out = [k for k in names if k in beyond or not np.isfinite(float(rec.params.get(k, np.nan)))]
    return tuple(out) if out and bounds else tuple(names)


def _parameter_arrays(records, names, bounds=None):
    """Estimates (n, p), covariances (n, p, p), the applications (n,) that can enter and the
    inadmissible ones judged at their posterior (index -> the parameters they borrow): their
    estimates of the parameters outside the bounds are not used (NaN), nor a
    non-identifiable fit's estimates outside them (also listed, index -> those parameters)."""
    n, p = len(records), len(names)
    x = np.full((n, p), np.nan)
    C = np.full((n, p, p), np.nan)
    enter = np.zeros(n, dtype=bool)
    judged = {}
    for i, rec in enumerate(records):
        c = rec.covariance
        if _judged(rec):
            judged[i] = _outside_bounds(rec, names, bounds)
        elif rec.status == "non-identifiable" and (beyond := _beyond(rec, names, bounds)):
            judged[i] = beyond
        usable_cov = c is not None and np.shape(c) == (p, p)
        if usable_cov and (_enters(rec) or (i in judged and len(judged[i]) < p)):
            keep = np.array([i not in judged or k not in judged[i] for k in names])
            x[i] = np.where(keep, [rec.params.get(k, np.nan) for k in names], np.nan)
            C[i] = np.where(keep[:, None] & keep[None, :], c, np.nan)
            enter[i] = True
    return x, C, enter, judged


#: an estimate component more than this many times the median |estimate| of that component
#: over the entering applications is not an estimate at the procedure's scale (a regression
#: that broke down numerically: seen as 1e196 on a drag whose inputs do not vary); the
#: application's likelihood does not enter the population (it stays flagged, without posterior)
OFF_SCALE = 1e3


def _off_scale(x: np.ndarray, enter: np.ndarray) -> np.ndarray:
    """(n,) bool: entering applications with some component off the procedure's scale
    (:data:`OFF_SCALE`)."""
    with np.errstate(invalid="ignore"):
        med = np.array([np.median(np.abs(col[enter & np.isfinite(col)])) if np.any(enter & np.isfinite(col))
                        else np.inf for col in x.T])
        return enter & np.any(np.abs(x) > OFF_SCALE * med[None, :], axis=1)


def _rates_kept(library, K: int, rejected: tuple) -> tuple[np.ndarray, tuple]:
    """(K,) bool: the coefficients of the rates none of the ``rejected`` parameters enters,
    and the parameters that depend on a coefficient of another rate (those borrowed). A
    rate whose fit gives a parameter outside the region is rejected whole: its other
    coefficients come from the same broken regression. Without the library's map, nothing
    is kept."""
    names = tuple(getattr(library, "parameters", ()) or ())
    uses = library.depends_on() if names and hasattr(library, "depends_on") else {}
    if not uses or any(k not in uses for k in rejected):
        return np.zeros(K, dtype=bool), names
    bad = {j for k in rejected for j, _ in uses[k]}
    rate_of = np.repeat(np.arange(len(library.rates)), [rate.size for rate in library.rates])
    borrowed = tuple(k for k in names if any(j in bad for j, _ in uses[k]))
    return ~np.isin(rate_of, sorted(bad)), borrowed


def _coefficient_arrays(records, library=None, bounds=None):
    """Coefficient estimates (n, K), covariances (n, K, K), the applications (n,) that enter
    and the inadmissible ones judged at their posterior (index -> the parameters they
    borrow), from the equation-error likelihoods; None when some ``ok`` or non-identifiable
    fit has none. An inadmissible application enters with the coefficients of the rates its
    fit keeps inside the bounds (:func:`_rates_kept`), or none; so does a non-identifiable one
    whose determined parameters leave the bounds (listed too: index -> the parameters it
    borrows). An application whose estimate is off the procedure's scale
    (:func:`_off_scale`) does not enter."""
    entering = [r for r in records if _enters(r)]
    if not entering or any(r.likelihood is None or r.likelihood.get("space") != "coefficients" for r in entering):
        return None
    K = entering[0].likelihood["estimate"].size
    n = len(records)
    x = np.full((n, K), np.nan)
    C = np.full((n, K, K), np.nan)
    enter = np.zeros(n, dtype=bool)
    judged = {}
    names = tuple(getattr(library, "parameters", ()) or ())
    for i, rec in enumerate(records):
        lk = rec.likelihood
        fits = lk is not None and lk.get("space") == "coefficients" and np.size(lk.get("estimate")) == K
        if _enters(rec) and fits:
            beyond = _beyond(rec, names, bounds) if names and rec.status == "non-identifiable" else ()
            keep = np.ones(K, dtype=bool)
            if beyond:
                keep, judged[i] = _rates_kept(library, K, beyond)
        elif _judged(rec):
            keep, judged[i] = _rates_kept(library, K, _outside_bounds(rec, names, bounds)) if names \
                else (np.zeros(K, dtype=bool), ())
        else:
            continue
        if fits and keep.any():      # the rates that give a parameter outside the bounds are not used
            x[i] = np.where(keep, lk["estimate"], np.nan)
            C[i] = np.where(keep[:, None] & keep[None, :], lk["covariance"], np.nan)
            enter[i] = True
    return x, C, enter & ~_off_scale(x, enter), judged


def coefficient_map(library):
    """``(c (..., K)) -> parameters (..., p)`` of a known-structure library (tribometer units)."""
    sizes = [rate.size for rate in library.rates]
    split = np.cumsum(sizes)[:-1]
    return lambda c: library.to_parameters(np.split(np.asarray(c, dtype=np.float64), split, axis=-1))


def _mapped_covariance(to_params, mean, cov):
    """Parameter covariances (n, p, p) by the delta method (central differences of ``to_params``)."""
    n, K = mean.shape
    h = 1e-6 * np.maximum(np.abs(mean), 1e-300)                            # (n, K)
    stencil = np.concatenate([mean[:, None, :] + h[:, None, :] * np.eye(K)[None],
                              mean[:, None, :] - h[:, None, :] * np.eye(K)[None]], axis=1)
    vals = to_params(stencil)                                              # (n, 2K, p)
    J = np.transpose(vals[:, :K] - vals[:, K:], (0, 2, 1)) / (2 * h[:, None, :])   # (n, p, K)
    return np.einsum("npk,nkl,nql->npq", J, cov, J)


def _population_posteriors(x, C, enter, pooled, labels, log, known=None, executor=None, borrow=None, seed=0):
    """The population of the ``pooled`` components (accuracy floor added to every entering
    application's covariance), its replicates on resamples of the applications, and every
    application's posterior under each: (population, replicates, posteriors, (mean (n, d),
    cov (n, d, d)) in the pooled space's natural units, [(mean, cov)] per replicate).
    ``known``: a population of the pooled components taken as given (no fit, no replicates).
    ``borrow`` (n,) bool: applications that get the population itself as their posterior
    where their own data determine no component (None: none). ``seed``: the replicates'
    resamples (int or tuple of ints, :func:`~modelgen.identify.population.replicate_populations`)."""
    from ..identify.population import (estimate_information, fit_population, posteriors_from, replicate_populations,
                                       with_accuracy_floor)
    from ..runtime.executor import map_or_here

    j = np.flatnonzero(pooled)
    n = x.shape[0]
    xj = np.where(enter[:, None], x[:, j], np.nan)
    Cj = np.where(enter[:, None, None], C[:, j][:, :, j], np.nan)
    Cj[enter] = with_accuracy_floor(xj[enter], Cj[enter], ACCURACY_FLOOR)
    if known is not None:
        if tuple(known.names) != tuple(labels[k] for k in j):
            raise ValueError(f"the given population describes {', '.join(known.names)}, the pooled components are "
                             f"{', '.join(labels[k] for k in j)}")
        pop, replicas = known, []
    else:
        pop = fit_population(xj[enter], Cj[enter], [labels[k] for k in j], None if log is None else log[j])
        replicas = replicate_populations(xj[enter], Cj[enter], pop, N_REPLICATES, seed=seed, executor=executor)

    borrow = np.zeros(n, dtype=bool) if borrow is None else np.asarray(borrow, dtype=bool)

    def full(point, pcov):
        mean = np.where(enter[:, None], x, np.nan)
        mean[:, j] = point
        cov = np.zeros(C.shape)
        cov[np.ix_(np.arange(n), j, j)] = pcov
        return mean, cov

    # what the estimates say (their information in the pooled space) depends on the population
    # only through its log components, the same for the replicates: computed once, not per
    # replicate (default study: the 20 replicates' posteriors took 0.15-0.17 s CPU, 0.04 s now)
    info = estimate_information(xj, Cj, pop.log)
    post = posteriors_from(pop, info, borrow_all=borrow)
    own = full(*post.natural(pop.log))                    # in the pooled space
    tasks = [(r, info if np.array_equal(r.log, pop.log) else estimate_information(xj, Cj, r.log), borrow)
             for r in replicas]
    natural = map_or_here(executor, _natural_posteriors, tasks)
    return pop, replicas, post, own, [full(*pair) for pair in natural]


def _natural_posteriors(task: tuple) -> tuple:
    """Every application's posterior (mean, cov) in natural units under one population
    replicate, from the estimates' information (an executor task: the same numbers
    wherever it runs)."""
    from ..identify.population import posteriors_from
    from ..runtime.blas import blas_threads

    population, info, borrow = task
    with blas_threads(1):
        return posteriors_from(population, info, borrow_all=borrow).natural(population.log)


def _pooling_space(records: list, names: tuple, library, bounds: dict | None = None):
    """The space the population is fitted in and its arrays: (space, x (n, d), C (n, d, d),
    enter (n,) bool, labels, log mask or None, judged: index -> parameters borrowed of every
    inadmissible application judged at its posterior).  Coefficient space when a ``library``
    is given and every ``ok`` or non-identifiable fit carries its coefficient likelihood,
    parameter space else. ``bounds``: the law's admissible bounds (name -> (lo, hi))."""
    coefficients = _coefficient_arrays(records, library, bounds) if library is not None else None
    if coefficients is not None:
        x, C, enter, judged = coefficients
        return ("coefficients", x, C, enter, [f"c{k}" for k in range(x.shape[1])], np.zeros(x.shape[1], dtype=bool),
                judged)
    x, C, enter, judged = _parameter_arrays(records, names, bounds)
    return "parameters", x, C, enter & ~_off_scale(x, enter), list(names), None, judged


def _too_few_complete(records: list, n_entering: int) -> str | None:
    """Why the population is not determined (too few of the ``n_entering`` applications —
    those with an estimate, and the inadmissible ones — determine every parameter), or None
    when enough do."""
    n_ok = sum(r.status == "ok" for r in records)
    if n_ok >= max(MIN_COMPLETE, MIN_COMPLETE_SHARE * n_entering):
        return None
    return (f"population not determined: only {n_ok} of {n_entering} applications determine "
            f"every parameter (need >= {MIN_COMPLETE} and >= {MIN_COMPLETE_SHARE:.0%}); most applications "
            "do not determine the law, nothing is borrowed")


def _pooled_components(x: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The components (d,) bool that at least two applications determine (finite value,
    positive finite variance)."""
    var = np.einsum("kii->ki", C)
    with np.errstate(invalid="ignore"):
        return np.sum(np.isfinite(x) & np.isfinite(var) & (var > 0), axis=0) >= 2


def _stacked_replicates(rep: list):
    """Per-replicate posteriors [(mean (n, d), cov (n, d, d))] stacked per application:
    (mean (n, B, d), cov (n, B, d, d)), or (None, None) without replicates."""
    if not rep:
        return None, None
    return np.stack([m for m, _ in rep], axis=1), np.stack([c for _, c in rep], axis=1)


def _in_parameters(space: str, library, mean: np.ndarray, cov: np.ndarray):
    """Posterior points (n, p) and covariances (n, p, p) in tribometer units from those in
    the pooling ``space``."""
    if space != "coefficients":
        return mean, cov
    to_params = coefficient_map(library)
    with np.errstate(all="ignore"):
        point = np.where(np.isfinite(mean), mean, 0.0)
        return to_params(point), _mapped_covariance(to_params, point, cov)


def _borrow(rec, names: tuple, theta: np.ndarray, own_data: bool = True, unused: tuple = ()) -> None:
    """Give a non-identifiable application its posterior point ``theta`` (p,) as parameters,
    recording what it borrowed from the population and that it has no model-error band.
    ``own_data`` False: none of its estimates entered (none determined, or off the
    procedure's scale): it borrows every parameter, its posterior is the population.
    ``unused``: parameters it determined outside the admissible bounds (borrowed too)."""
    missing = tuple(k for k in names if not own_data or k in unused or not np.isfinite(rec.params.get(k, np.nan)))
    rec.borrowed = missing or ("none",)
    rec.params = {k: float(v) for k, v in zip(names, theta)}
    rec.grid_params = None
    what = (f"{', '.join(missing) or 'the fit'} from the procedure's population (partial pooling)" if own_data else
            "every parameter from the procedure's population (partial pooling: its own data determine none, "
            "its posterior is the population)")
    rec.reason = (f"{rec.reason}; " if rec.reason else "") + f"{what}, no model-error band"


def _admit(rec, names: tuple, theta: np.ndarray, rejected: tuple, own_data: bool) -> None:
    """Give an application whose own fit is outside the law's admissible region its
    posterior point ``theta`` (p,) as parameters: it keeps its status (``inadmissible``) and
    reason, borrows the ``rejected`` parameters (its estimates of them, outside the region,
    were not used; every parameter where ``own_data`` is False) and has no model-error band."""
    borrowed = tuple(rejected) if own_data and rejected else tuple(names)
    rec.borrowed = borrowed
    rec.params = {k: float(v) for k, v in zip(names, theta)}
    rec.grid_params = None
    what = (f"its own estimates of {', '.join(borrowed)} not used, taken from the procedure's population"
            if own_data else "none of its own estimates used, every parameter from the procedure's population "
            "(its posterior is the population)")
    rec.reason = ((f"{rec.reason}; " if rec.reason else "") + "enters P(stable) at its posterior under the "
                  f"procedure's population (partial pooling: {what}; posterior draws outside the admissible "
                  "region not counted), no model-error band")


def _attach_posteriors(records: list, names: tuple, eligible: np.ndarray, space: str, own, params, replicates,
                       own_data=None, judged=None) -> tuple[int, int]:
    """Set ``posterior`` on every ``eligible`` application whose posterior is finite and let
    the non-identifiable ones borrow, and the inadmissible ones ``judged`` (index ->
    parameters rejected; for a non-identifiable one, those it borrows as well as the ones it
    does not determine) enter at their posterior (:func:`_admit`); ``own`` = (mean, cov) in
    ``space``, ``params`` = (theta, theta_cov) in tribometer units, ``replicates`` = (mean,
    cov) per replicate or (None, None); ``own_data`` (n,) bool: some estimate of the
    application entered its posterior (None: all). Returns the numbers of non-identifiable
    and of inadmissible applications that borrowed."""
    (full, full_cov), (theta, theta_cov), (rep_mean, rep_cov) = own, params, replicates
    judged = judged or {}
    n_borrowing = n_admitted = 0
    for i, rec in enumerate(records):
        if not eligible[i] or not np.all(np.isfinite(theta[i])) or not np.all(np.isfinite(theta_cov[i])):
            continue
        rec.posterior = {"space": space, "mean": full[i], "cov": full_cov[i], "params": theta[i],
                         "params_cov": theta_cov[i]}
        if rep_mean is not None and np.all(np.isfinite(rep_mean[i])) and np.all(np.isfinite(rep_cov[i])):
            rec.posterior["replicates"] = {"mean": rep_mean[i], "cov": rep_cov[i]}
        if rec.status == "non-identifiable":
            _borrow(rec, names, theta[i], True if own_data is None else bool(own_data[i]), judged.get(i, ()))
            n_borrowing += 1
        elif i in judged:
            _admit(rec, names, theta[i], judged[i], True if own_data is None else bool(own_data[i]))
            n_admitted += 1
    return n_borrowing, n_admitted


#: draws of a borrowing application's posterior that place its point inside the admissible
#: bounds where its posterior point lies outside them (:func:`_restricted_points`)
REGION_DRAWS = 4000


def _restricted_points(theta: np.ndarray, own, library, names: tuple, bounds: dict | None, which: np.ndarray,
                       applications) -> tuple[dict, np.ndarray]:
    """Where the posterior point (n, p) of a borrowing application (``which`` (n,) bool)
    lies outside the law's admissible ``bounds`` (its own likelihood pulls a borrowed
    direction across a bound, e.g. beta < 0): the point of its posterior restricted to the
    bounds, the median per parameter of its :data:`REGION_DRAWS` posterior draws (coefficient
    space, seeded by the application's id) that lie inside (a box: each median is inside).
    Replaces those rows of ``theta`` in place; returns (index -> share of the draws inside,
    the indices (k,) of the applications without a draw inside, their points unchanged).
    Coefficient space only (``library`` None: nothing restricted): in parameter space the
    positive parameters are pooled in logarithms, so a posterior point stays inside a bound
    at 0."""
    if not bounds or library is None:
        return {}, np.zeros(0, dtype=np.int64)
    lo = np.array([bounds.get(k, (-np.inf, np.inf))[0] for k in names])
    hi = np.array([bounds.get(k, (-np.inf, np.inf))[1] for k in names])
    mean, cov = own
    to_params = coefficient_map(library)
    out, none = {}, []
    with np.errstate(invalid="ignore"):
        outside = which & np.all(np.isfinite(theta), axis=1) & np.any((theta < lo) | (theta > hi), axis=1)
    for i in np.flatnonzero(outside):
        w, V = np.linalg.eigh(0.5 * (cov[i] + cov[i].T))
        rng = np.random.default_rng([0xAD, int(applications[i])])
        c = mean[i] + (rng.standard_normal((REGION_DRAWS, w.size)) * np.sqrt(np.maximum(w, 0.0))) @ V.T
        with np.errstate(all="ignore"):
            x = to_params(c)
        inside = np.all(np.isfinite(x) & (x >= lo) & (x <= hi), axis=1)
        if inside.any():
            theta[i] = np.median(x[inside], axis=0)
            out[int(i)] = float(inside.mean())
        else:
            none.append(int(i))
    return out, np.array(none, dtype=np.int64)


def _posteriors_inside(records: list, names: tuple, space: str, arrays: tuple, borrow: np.ndarray, fit: dict,
                       library, bounds: dict | None) -> dict | None:
    """The population and every posterior (:func:`_population_posteriors`), the points in
    tribometer units with those of borrowing applications restricted to the admissible
    ``bounds`` (:func:`_restricted_points`). A borrowing application whose own likelihood
    puts its whole posterior outside the bounds (no draw inside) enters with none of its
    estimates (the population refitted without them): its posterior is the population.
    ``arrays`` = (x, C, enter); ``fit``: the keywords of :func:`_population_posteriors`
    besides them. None where the population's likelihood is not finite."""
    x, C, enter = arrays
    stuck = np.zeros(len(records), dtype=bool)
    for _ in range(2):
        pop, replicas, post, own, rep = _population_posteriors(x, C, enter, borrow=borrow, **fit)
        if not (np.isfinite(pop.log_likelihood) and post.usable.any()):
            return None
        theta, theta_cov = _in_parameters(space, library, *own)
        restricted, none = _restricted_points(theta, own, library if space == "coefficients" else None, names,
                                              bounds, borrow, [r.application for r in records])
        if not none.size or stuck.any():
            break
        stuck[none] = True
        x, C, enter = np.where(stuck[:, None], np.nan, x), np.where(stuck[:, None, None], np.nan, C), enter & ~stuck
    for i in np.flatnonzero(stuck):
        records[i].reason = ((f"{records[i].reason}; " if records[i].reason else "")
                             + f"its own likelihood puts its whole posterior outside the admissible bounds (no draw "
                             f"of {REGION_DRAWS} inside): none of its estimates used")
    return {"pop": pop, "replicas": replicas, "post": post, "own": own, "rep": rep, "point": theta,
            "point_cov": theta_cov, "restricted": restricted, "enter": enter}


def _population_centre(records: list, names: tuple, theta: np.ndarray) -> dict | None:
    """The population's median per parameter (geometric where every posterior point is
    positive) and the spread of the log points, over the applications with a posterior;
    None when none has one."""
    usable = np.array([r.posterior is not None for r in records])
    if not usable.any():
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.log(theta[usable])
    positive = np.all(theta[usable] > 0, axis=0)
    centre = np.where(positive, np.exp(np.nanmedian(np.where(positive, logs, 0.0), axis=0)),
                      np.nanmedian(theta[usable], axis=0))
    return {"median": {k: float(v) for k, v in zip(names, centre)},
            "sd_log": {k: float(np.nanstd(logs[:, m])) for m, k in enumerate(names) if positive[m]}}


def _flag_off_scale(records: list, enter: np.ndarray) -> None:
    """Say on every application that could enter but does not (its estimate off the
    procedure's scale) why it has no posterior."""
    for rec, e in zip(records, enter):
        if _enters(rec) and not e and (rec.covariance is not None or rec.likelihood is not None):
            rec.reason = (f"{rec.reason}; " if rec.reason else "") + (
                f"not pooled: its estimate is off the procedure's scale (more than {OFF_SCALE:g} times the median)")


def _say_left_out(records: list, why: str, status: str = "non-identifiable") -> int:
    """Say on every application of ``status`` that borrows nothing that it is left out of
    every statistic over applications, and why; returns their number."""
    n = 0
    for rec in records:
        if rec.status == status and not rec.borrowed:
            rec.reason = (f"{rec.reason}; " if rec.reason else "") + f"left out of P(stable): {why}"
            n += 1
    return n


def pool_records(records: list, names: tuple, library=None, population=None, executor=None,
                 bounds: dict | None = None, seed=0) -> dict:
    """:func:`_pool_records`; every non-identifiable application it could not give a
    posterior says so in its reason (``n_left_out``), every inadmissible one too
    (``n_inadmissible_left_out``)."""
    inadmissible = sum(_judged(r) for r in records)
    entry = _pool_records(records, names, library, population, executor, bounds, seed)
    why = ("its posterior under the population is not finite" if entry.get("available")
           else f"nothing borrowed ({entry.get('reason')})")
    left = _say_left_out(records, why)
    if left or "n_left_out" in entry:
        entry["n_left_out"] = left
    if inadmissible:
        entry["n_inadmissible"] = int(inadmissible)
        entry["n_inadmissible_left_out"] = _say_left_out(records, why, "inadmissible")
    return entry


def _pool_records(records: list, names: tuple, library=None, population=None, executor=None,
                  bounds: dict | None = None, seed=0) -> dict:
    """Fit the population of one model's applications and attach every posterior.

    ``records``: the model's :class:`~.tasks.AppRecord` list, modified in place:
    ``posterior`` = {"space": "coefficients" | "parameters", "mean" (d,), "cov" (d, d) in
    that space, "params" (p,), "params_cov" (p, p) in tribometer units, "replicates":
    {"mean" (B, d), "cov" (B, d, d)} its posterior under each population replicate}; for an application
    that borrows, ``borrowed`` = the parameters it did not determine, ``params`` = its
    posterior point, its reason extended. ``library``: the law's known-structure library;
    when every usable fit carries its coefficient likelihood (equation error), the
    population is fitted in coefficient space, where the likelihood is exactly Gaussian and
    a direction one application does not determine has zero information instead of a
    parameter flagged NaN. ``population``: a :class:`~modelgen.identify.population.Population`
    of the pooled components (names ``c0..`` in coefficient space, the parameter names
    otherwise) taken as known instead of fitted, without replicates — e.g. the generator's
    own population in ``benchmarks/bench_pooling.py --oracle``. ``executor``: where the
    population's replicates are refitted (one task each; None: here; the same numbers).
    ``seed``: the stream of the replicates' resamples of the applications (int or tuple of
    ints; the study passes its per-model stream, :func:`.streams.seed_words`). Returns
    ``results.MODEL.pooling`` without the probabilities."""
    names = tuple(names)
    n_nonid = sum(r.status == "non-identifiable" for r in records)
    base = {"n_non_identifiable": int(n_nonid), "method": METHOD}
    space, x, C, enter, labels, log, judged = _pooling_space(records, names, library, bounds)
    if not enter.any():
        return {"available": False, "reason": "no application's fit gives a parameter covariance", **base}
    judged_mask = np.isin(np.arange(len(records)), list(judged))
    reason = _too_few_complete(records, int((enter | judged_mask).sum()))
    if reason is not None:
        return {"available": False, **base, "reason": reason}
    pooled = _pooled_components(x, C)
    if not pooled.any():
        return {"available": False, "reason": "fewer than two applications determine any parameter", **base}
    _flag_off_scale(records, enter)
    # a non-identifiable application whose own estimates determine nothing (all rejected, or
    # off the procedure's scale) gets the population itself: used, never dropped (docs/study.md)
    borrow = np.array([r.status == "non-identifiable" for r in records]) | judged_mask
    fit = {"pooled": pooled, "labels": labels, "log": log, "known": population, "executor": executor,
           "seed": seed}
    try:
        got = _posteriors_inside(records, names, space, (x, C, enter), borrow, fit, library, bounds)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return {"available": False, "reason": f"population not estimable: {exc}", **base}
    if got is None:
        return {"available": False, "reason": "population not estimable: its likelihood is not finite", **base}
    pop, replicas, post, theta, restricted = got["pop"], got["replicas"], got["post"], got["point"], got["restricted"]
    n_borrowing, n_admitted = _attach_posteriors(records, names, (got["enter"] | borrow) & post.usable, space,
                                                 got["own"], (theta, got["point_cov"]), _stacked_replicates(got["rep"]),
                                                 post.observed.any(axis=1), judged)
    _say_restricted(records, restricted)
    entry = {
        "available": True, **base, "space": space,
        "n_applications": int(pop.n_applications), "n_complete": int(pop.n_complete),
        "n_borrowing": int(n_borrowing), "n_without_band": int(n_borrowing + n_admitted),
        "n_inadmissible_borrowing": int(n_admitted), "n_restricted": len(restricted),
        "n_left_out": int(sum(r.status == "non-identifiable" and not r.borrowed for r in records)),
        "iterations": int(pop.iterations), "converged": bool(pop.converged),
        "log_likelihood": float(pop.log_likelihood),
        "accuracy_floor": ACCURACY_FLOOR, "n_population_replicates": len(replicas),
    }
    entry.update(_fit_notes(pop, replicas, population is not None))
    centre = _population_centre(records, names, theta)
    if centre is not None:
        entry["population"] = centre
    return entry


def _say_restricted(records: list, restricted: dict) -> None:
    """Extend the reason of every application whose point was restricted to the admissible
    bounds (index -> share of its draws inside, :func:`_restricted_points`)."""
    for i, share in restricted.items():
        if records[i].posterior is not None:
            records[i].reason += (f"; its posterior point lies outside the admissible bounds: the median of its "
                                  f"posterior draws inside them ({100 * share:.0f} % of {REGION_DRAWS})")


def _fit_notes(pop, replicas: list, known: bool) -> dict:
    """The pooling entry's notes on how the population was reached: the direct maximisation
    where the EM stopped unconverged, unconverged replicates, a population given (not fitted)."""
    out = {}
    if pop.method != "EM":          # the EM stopped unconverged: how the maximum was reached
        out["convergence"] = pop.method
    unconverged = sum(not r.converged for r in replicas)
    if unconverged:
        out["n_replicates_unconverged"] = int(unconverged)
    if known:                       # given, not fitted: say so beside the method
        out["population_known"] = True
    return out


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.diag(cov))
    return cov / np.outer(d, d)


def posterior_arrays(ms) -> tuple[np.ndarray, np.ndarray]:
    """Posterior parameter points (n, p) and covariances (n, p, p) in tribometer units, NaN
    where an application has none or is not usable in the study."""
    n, p = len(ms.records), len(ms.parameter_names)
    mean = np.full((n, p), np.nan)
    cov = np.full((n, p, p), np.nan)
    for i, rec in enumerate(ms.records):
        if rec.posterior is not None and np.isfinite(ms.nominal[i]):
            mean[i], cov[i] = rec.posterior["params"], rec.posterior["params_cov"]
    return mean, cov


def draws_per_replicate(n_draws: int, n_replicates: int) -> int:
    """Posterior draws per application and population replicate: ``n_draws`` spread over
    the replicates, at least :data:`MIN_DRAWS_PER_REPLICATE`."""
    return max(MIN_DRAWS_PER_REPLICATE, int(np.ceil(int(n_draws) / max(int(n_replicates), 1))))


#: applications whose posterior draws are held at once (memory: about rows x B x k x p doubles)
DRAW_BLOCK = 128


class _PosteriorDraws:
    """Seeded posterior draws of the parameters in tribometer units, in blocks of
    applications: ``k`` draws of each application's posterior under each of ``B``
    population replicates (B = 1, the fitted population, when the pooling has no
    replicates). ``has`` (n,) bool: the applications with a posterior; ``blocks()`` yields
    ``(indices (a,), X (a, B, k, p), outside (a, B, k))``, ``outside`` marking draws that
    leave the sign pattern of the population. The numbers do not depend on the block size
    (one random stream, consumed in application order)."""

    def __init__(self, ms, n_draws: int, seed, library):
        self.seed, self.library = seed, library
        self.has = np.array([r.posterior is not None and np.isfinite(v) for r, v in zip(ms.records, ms.nominal)])
        self.recs = [r for r, h in zip(ms.records, self.has) if h]
        self.B = min((len(r.posterior["replicates"]["mean"]) if "replicates" in r.posterior else 1)
                     for r in self.recs) if self.recs else 1
        self.k = draws_per_replicate(n_draws, self.B) if self.B > 1 else max(int(n_draws), 1)
        self.p = len(ms.parameter_names)
        if self.recs:
            points = np.array([r.posterior["params"] for r in self.recs])
            self.sign = np.sign(np.median(points, axis=0))

    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        if self.B > 1:
            mean = np.concatenate([r.posterior["replicates"]["mean"][:self.B] for r in self.recs])   # (m B, d)
            cov = np.concatenate([r.posterior["replicates"]["cov"][:self.B] for r in self.recs])
        else:
            mean = np.array([r.posterior["mean"] for r in self.recs])
            cov = np.array([r.posterior["cov"] for r in self.recs])
        return mean, cov

    def blocks(self, rows: int = DRAW_BLOCK):
        from . import propagation

        if not self.recs:
            return
        mean, cov = self._moments()
        coefficients = self.recs[0].posterior["space"] == "coefficients"
        log_mask = None if coefficients else np.all(mean > 0, axis=0)
        where = np.flatnonzero(self.has)
        for start, x in propagation.draw_blocks(mean, cov, self.k, self.seed, log_mask, rows=rows * self.B):
            if coefficients:
                with np.errstate(all="ignore"):
                    x = coefficient_map(self.library)(x)
            a = x.shape[0] // self.B
            X = x.reshape(a, self.B, self.k, self.p)
            with np.errstate(invalid="ignore"):
                outside = np.any(~np.isfinite(X) | (np.sign(X) != self.sign) & (self.sign != 0), axis=3)
            first = start // self.B
            yield where[first:first + a], X, outside


#: median over the applications of an output's systematic residual share
#: (``adequacy_structured``, :mod:`modelgen.identify.adequacy`) above which the interval of
#: P(stable | data) carries a note that it does not cover the misfit: fits of the law to data
#: it generated give 0.026-0.029 (the smoothing; benchmarks/bench_pooling.py, model-error
#: process off, seeds 0-9), with the process on 0.50-0.58 (seeds 0-5)
MISFIT_NOTE = 0.1


def misfit_note(adequacy: dict | None) -> str:
    """The note on P(stable | data) when the fitted law leaves a systematic misfit (the
    largest median ``structured`` share over the outputs above :data:`MISFIT_NOTE`), or "".

    What it says is measured by ``benchmarks/bench_fit_calibration.py`` (the truth as
    measured, ``--decompose``, seeds 1000-1019 and 2000-2019): a friction level constant
    within an application is the law with other parameters (folded in to 0.02 standard
    errors for rate-and-state, 0.2 for Ostermeyer), while the part of the model error that
    varies within an application (the pad memory's ramp and cycles, the sensors' drifts)
    moves them by a median of up to 1.7 (rate-and-state output error), 2.1 (Ostermeyer) and
    5.5 (Stribeck) standard errors that the fits' intervals do not contain."""
    median = ((adequacy or {}).get("median") or {}).get("structured") or {}
    worst = {k: float(v) for k, v in median.items() if v is not None and np.isfinite(v) and v > MISFIT_NOTE}
    if not worst:
        return ""
    name, share = max(worst.items(), key=lambda kv: kv[1])
    return (f"the fitted law leaves a systematic misfit in {name} (median {100 * share:.0f} % of the residual is "
            "not noise): each application's parameters are its effective law (its own friction level, such as a "
            "pad-memory offset, folded in; not material constants), and the interval does not cover what the "
            "misfit that varies within an application does to them")


def selection_variance(p: np.ndarray, groups: np.ndarray) -> float:
    """The variance (times n², n = ``p.size``) that the borrowing applications' selection
    adds to the share of stable applications: within each group of borrowing applications
    (``groups`` (n,): a label per application, "" for one that borrows nothing) their
    outcomes counted as fully correlated, ``Σ_g [(Σ_{i∈g} σ_i)² − Σ_{i∈g} σ_i²]`` with
    ``σ_i = √(p_i (1 − p_i))`` — the variance of the group's count of stable applications
    when one common error moves all of them, beyond the independent outcomes'.

    Why: an application borrows because its own data left a parameter undetermined
    (non-identifiable) or outside the law's region (inadmissible); it is selected by its
    data, not a random draw of the population its borrowed parameters come from, and what
    selects it selects the others of its group alike. The exchangeable population cannot
    say in which direction (measured on benchmarks/bench_pooling.py with the model-error
    process on: both groups more stable in P(stable | data) than in the truth as measured,
    z +2.4 and +2.5 over 4 seeds of 120 applications, while the identified applications
    are calibrated, z +0.1); their correlation is taken as 1, the bound (not chosen on
    seeds), since none of it can be estimated from the data."""
    p = np.asarray(p, dtype=np.float64)
    groups = np.asarray(groups, dtype=object)
    sigma = np.sqrt(np.clip(p * (1.0 - p), 0.0, None))
    total = 0.0
    for g in set(groups.tolist()) - {""}:
        m = (groups == g) & np.isfinite(sigma)
        total += float(np.sum(sigma[m]) ** 2 - np.sum(sigma[m] ** 2))
    return total


def _borrowing_groups(records: list) -> np.ndarray:
    """(n,) object: the group of every borrowing application (its status: non-identifiable,
    inadmissible), "" for one that borrows nothing."""
    return np.array([r.status if r.borrowed and r.status in ("non-identifiable", "inadmissible") else ""
                     for r in records], dtype=object)


def stability_probabilities(ms, s: np.ndarray, seed, n_draws: int) -> tuple[dict, dict]:
    """``P(stable | data)`` per application from seeded draws of its posterior under every
    population replicate (the posterior predictive: the population's own uncertainty
    integrated out) and their mean over the usable applications with its standard
    deviation (:func:`~modelgen.identify.population.share_given_data`); draws whose
    parameters leave the sign pattern of the population (a rate that no longer relaxes)
    are left out and counted.

    Returns (entries added to ``results.MODEL.pooling``, applications.csv columns)."""
    from ..identify.population import share_given_data
    from .checks import _max_real_model_units, _unit_factors

    usable = np.isfinite(ms.nominal)
    library = getattr(ms.prepared, "library", None)
    draws = _PosteriorDraws(ms, n_draws, seed, library)
    has = draws.has
    if not has.any():
        return {}, {}
    n, B, k = len(ms.records), draws.B, draws.k
    factors = _unit_factors(ms, np.where(np.isfinite(s), s, 1.0))
    max_real = _max_real_model_units(ms)
    p_ib = np.full((n, B), np.nan)
    n_outside = n_invalid = 0
    for idx, X, outside in draws.blocks():
        keep = ~outside
        values = np.full(outside.shape, np.nan)
        if keep.any():
            values[keep] = max_real((X * factors[idx][:, None, None, :])[keep])
        finite = np.isfinite(values)
        with np.errstate(invalid="ignore"):
            p_ib[idx] = np.where(finite.sum(axis=2) > 0,
                                 np.sum(finite & (values < 0), axis=2) / finite.sum(axis=2), np.nan)
        n_outside += int(outside.sum())
        n_invalid += int(np.sum(keep & ~finite))
    # an application without a posterior (no covariance) keeps its 0/1 verdict
    fixed = (ms.nominal < 0).astype(np.float64)
    none = ~np.isfinite(p_ib).any(axis=1)
    p_ib[none] = fixed[none, None]
    share = share_given_data(p_ib[usable], draws=k) if usable.any() else None
    verdict = np.full(n, np.nan)
    if share is not None:
        verdict[usable] = share["p"]
    borrowed = np.array([bool(r.borrowed) for r in ms.records])
    nan = float("nan")
    selection = (np.sqrt(selection_variance(share["p"], _borrowing_groups(ms.records)[usable])) / usable.sum()
                 if share else nan)
    sd = float(np.sqrt(share["sd"] ** 2 + selection ** 2)) if share else nan
    entry = {"p_stable": {
        "expected": share["expected"] if share else nan,
        # sd of the realised share of stable applications given every application's data:
        # each application's own uncertainty, the population's, and the borrowing
        # applications' common selection (module doc, selection_variance)
        "sd": sd,
        "sd_within": share["sd_within"] if share else nan,
        "sd_population": share["sd_population"] if share else nan,
        "sd_selection": selection,
        "lo": max(0.0, share["expected"] - 1.96 * sd) if share else nan,
        "hi": min(1.0, share["expected"] + 1.96 * sd) if share else nan,
        "level": 0.95,
        "nominal": float(np.mean(ms.nominal[usable] < 0)) if usable.any() else nan,
        "borrowing_expected": float(np.nanmean(verdict[usable & borrowed])) if (usable & borrowed).any() else None,
        "n_applications": int(usable.sum()), "n_with_posterior": int((has & usable).sum()),
        "n_draws": int(B * k), "n_population_replicates": int(B), "n_draws_outside": n_outside,
        "n_invalid_draws": n_invalid, "misfit_note": misfit_note(ms.summary.get("adequacy")),
        "method": "mean over the usable applications of P(stable | data of the application): the share of "
                  f"stable draws of its posterior, {k} under each of {B} population replicates (applications "
                  "without a covariance: their 0/1 verdict); sd = sqrt(E_b[sum_i p_ib (1 - p_ib)] / n^2 + "
                  "Var_b(mean_i p_ib) + sum_g [(sum_{i in g} s_i)^2 - sum_{i in g} s_i^2] / n^2), s_i = "
                  "sqrt(p_i (1 - p_i)), g the groups of borrowing applications (non-identifiable, inadmissible: "
                  "selected by their own data, their outcomes counted as fully correlated), lo/hi = expected "
                  "-+ 1.96 sd"}}
    columns = {"p_stable_given_data": verdict, "borrowed": borrowed_column(ms.records)}
    return entry, columns


def borrowed_column(records: list) -> np.ndarray:
    """applications.csv column ``borrowed``: per application the parameters it takes from the
    procedure's population (comma-separated; empty for one that borrows nothing)."""
    return np.array([",".join(r.borrowed) for r in records], dtype=object)
