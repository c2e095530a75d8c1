"""Executor tasks of the study and the friction law it prepares for them.

:func:`fit_chunk` identifies every model's friction law on one chunk of applications with
the one fit driver (:func:`modelgen.identify.fit.fit_applications`) and refits each law on
its band grid where the fit ran (:func:`band_record`); :func:`mc_chunk` evaluates one
chunk of Monte Carlo parameter sets. Both are pure functions of their (picklable) task,
so any executor gives the same results.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from . import fuzzy


@dataclass
class AppRecord:
    """Worker output for one (model, application); picklable, no model objects inside.

    ``params``: law parameters in tribometer units; ``grid_params`` (P, n_law): refits at
    the grid points of the band (the peak row holds the nominal fit); ``coulomb``:
    mean/min/max of the smoothed measured coefficient of friction; ``bands``: bias band
    (lo, hi) per band output relative to the fitted law, in the law's band order;
    ``trace``: downsampled bias series {"time" s, output: bias} for the bias figures, or
    None; ``strategy``: the identification strategy; ``covariance``: (n_law, n_law) or None
    (:class:`modelgen.identify.fit.ApplicationFit`); ``refitter``: the fit's refit data
    (small, picklable; None when the law is refitted by Gauss-Newton per point), for the
    global check of the alpha-cut extremes (:mod:`.checks`); ``posterior``: (median (n_law,),
    covariance (n_law, n_law)) under the procedure's population (:mod:`.pooled`), or None;
    ``borrowed``: the parameters a ``non-identifiable`` or ``inadmissible`` application
    takes from the population (empty when it determines all, or is not pooled).
    """

    model: str
    application: int
    status: str
    reason: str
    params: dict = field(default_factory=dict)
    grid_params: np.ndarray | None = None
    coulomb: dict = field(default_factory=dict)
    bands: dict = field(default_factory=dict)
    trace: dict | None = None
    strategy: str = ""
    covariance: np.ndarray | None = None
    refitter: object = None
    adequacy: dict = field(default_factory=dict)   # the fit's adequacy_* statistics (identify.adequacy), and
    #                                                the samples it left out where the law is not defined (n_undefined)
    posterior: tuple | None = None
    borrowed: tuple = ()
    likelihood: dict | None = None
    slow_misfit: dict | None = None   # the fit's share of the procedure's slow misfit (identify.slow_misfit),
    #                                   dropped once the study has pooled it

    @property
    def usable(self) -> bool:
        """The study uses the application: fitted, or its undetermined parameters borrowed."""
        return self.status == "ok" or bool(self.borrowed)


def law_of(model):
    """The model's friction law, for symbolic and matrix models alike: its sympy-free
    :class:`~modelgen.lawsim.facts.LawFacts` where the model keeps them (every attribute
    they do not hold is the :class:`~modelgen.symbolic.derive.FrictionLaw`'s, loaded on
    first use), else the ``FrictionLaw``."""
    facts = getattr(type(model), "facts", None)
    return model.facts if facts is not None else model.law


def prepared_law(workspace, model):
    """The friction law of ``model`` (a name, path or loaded model of ``workspace``) prepared
    for fitting (library, simulator), once per content of the model's files."""
    return workspace.kept(model, "prepared law", _prepare)


def _prepare(model):
    from ..identify.base import require_columns
    from ..identify.fit import prepare

    prepared = prepare(law_of(model))
    require_columns(prepared)
    return prepared


@functools.lru_cache(maxsize=16)
def _grid(dim: int, alphas: tuple) -> fuzzy.Grid:
    """The band grid of one dimension and set of levels, built once per process (it is only
    read): building it per record took about 40 % of :func:`band_record` outside the refits."""
    return fuzzy.Grid(dim, alphas)


def band_record(model: str, estimator, alphas) -> AppRecord:
    """The study's record of one fitted law: nominal parameters and the refits at every
    point of the transformation-method grid over its bands (:class:`~.fuzzy.Grid`)."""
    fit = estimator.result()
    rec = AppRecord(model, int(fit.application), fit.status, fit.reason, coulomb=dict(fit.coulomb),
                    strategy=fit.strategy, covariance=fit.covariance, likelihood=fit.likelihood,
                    slow_misfit=fit.diagnostics.pop("slow_misfit", None))
    rec.params = {k: float(v) for k, v in fit.params.items()}
    rec.adequacy = {k: float(v) for k, v in fit.diagnostics.items()
                    if k.startswith("adequacy_") or k in ("n_undefined", "undefined_s", "n_at_rest")}
    if fit.status != "ok":
        rec.reason = rec.reason or "identification failed"
        return rec
    names = list(fit.bands)
    rec.bands = {k: tuple(map(float, fit.bands[k])) for k in names}
    grid = _grid(len(names), tuple(float(a) for a in alphas))
    lo = np.minimum([rec.bands[k][0] for k in names], 0.0)
    hi = np.maximum([rec.bands[k][1] for k in names], 0.0)
    shifts = grid.shifts(lo, hi)
    law_names = list(fit.params)
    others = np.arange(len(grid)) != grid.peak
    out = np.empty((len(grid), len(law_names)))
    out[grid.peak] = [rec.params[k] for k in law_names]
    out[others] = np.asarray(estimator.refit(shifts[others]), dtype=np.float64)
    rec.grid_params = out
    rec.refitter = getattr(fit, "_refitter", None)
    if fit.trace is not None:
        t = fit.trace
        rec.trace = {"time": t["time"], **{k: t["measured"][k] - t["simulated"][k] for k in names}}
    return rec


def warm_worker() -> bool:
    """A worker process's start-up before its first fit (:meth:`~modelgen.runtime.executor.Executor.warm`):
    the modules the study's fit tasks unpickle and call (the models' derivations and
    compiled evaluators are not touched: on a cold cache this process builds them)."""
    from ..lawsim import exponential  # noqa: F401  (the one integrator of friction laws)
    from ..lawsim import facts  # noqa: F401  (the prepared laws' facts)
    from ..identify import fit  # noqa: F401  (the fit driver the tasks call)

    return True


def fit_chunk(task: tuple) -> list[AppRecord]:
    """Executor task: fit every model to every application of one chunk.

    ``task = (laws, applications, alphas, fit_options)`` with ``laws`` model name ->
    prepared friction law (:func:`modelgen.identify.fit.prepare`; small, picklable, so a
    worker needs no symbolic work). An application failed upstream, or whose fit fails or
    raises, becomes a record with its status and reason. The records keep no diagnostic but
    the adequacy statistics, so the fits skip the residual diagnostics
    (``FitOptions.residual_diagnostics``; the same records).
    """
    from ..identify.base import FitOptions
    from ..identify.fit import fit_applications

    laws, apps, alphas, fit_options = task
    finish = functools.partial(_finish, alphas=tuple(alphas))
    options = dataclasses.replace(FitOptions.coerce(fit_options), residual_diagnostics=False)
    rows = fit_applications(apps, laws, options, finish)
    return [row[name] for row in rows for name in laws]


def _finish(model: str, estimator, alphas) -> AppRecord:
    return band_record(model, estimator, alphas)


def failed_chunk(task: tuple, exc: BaseException) -> list[AppRecord]:
    """Records for a :func:`fit_chunk` task whose worker failed: every application of the
    chunk, for every model, with the reason (the executor's ``on_error``). A
    :class:`~modelgen.errors.UserError` (the fits let a bad law file propagate) is raised
    again: it is the input's fault, not the worker's."""
    from ..errors import ExecutionError, UserError
    from ..runtime.executor import describe_failure

    if isinstance(exc, UserError) and not isinstance(exc, ExecutionError):
        raise exc       # a bad input (a law file, a column): one line and exit 2, not a failed record per application
    laws, apps, _, _ = task
    reason = f"worker failed: {describe_failure(exc)}"
    return [AppRecord(name, int(app.id), "failed", reason) for app in apps for name in laws]


def mc_chunk(task: tuple) -> np.ndarray:
    """Executor task: max Re (n,) of ``n`` parameter sets drawn from a fitted joint normal.

    ``task = (description, model, backend, names, mean, cov, log_mask, n, seed_words)`` with the
    study's :class:`~modelgen.workspace.Description` (the worker's own workspace is built
    from it once) and the model's source; sets are drawn in the transformed space (log
    where ``log_mask``) and mapped back (model units).
    """
    from ..workspace import in_worker

    description, model, backend, names, mean, cov, log_mask, n, seed_words = task
    rng = np.random.default_rng(np.random.SeedSequence(list(seed_words)))
    try:
        np.linalg.cholesky(cov)
        method = "cholesky"
    except np.linalg.LinAlgError:   # singular: fewer applications than parameters, a parameter held fixed
        method = "eigh"
    z = rng.multivariate_normal(mean, cov, size=int(n), method=method)
    z[:, log_mask] = np.exp(z[:, log_mask])
    ev = in_worker(description).evaluator(model, backend)
    return np.asarray(ev.max_real({k: z[:, j] for j, k in enumerate(names)}), dtype=np.float64)
