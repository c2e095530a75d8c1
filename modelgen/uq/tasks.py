"""Executor tasks of the study and the per-process caches they use.

:func:`fit_chunk` fits the friction laws to one chunk of applications and refits them on
the band grid; :func:`mc_chunk` evaluates one chunk of Monte Carlo parameter sets. Both
are pure functions of their (picklable) task, so any executor gives the same results.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import registry
from . import fuzzy


@dataclass
class AppRecord:
    """Worker output for one (model, application); picklable, no model objects inside.

    ``params``: law parameters in tribometer units; ``grid_params`` (P, n_law): refits at
    the grid points of the band (the peak row holds the nominal fit) or None for laws
    without states; ``coulomb``: mean/min/max of the smoothed measured COF; ``bands``:
    bias band (lo, hi) per signal relative to the fitted law; ``trace``: downsampled bias
    series {"time" s, "mu", "T_p" °C} for the bias figures, or None.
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


def law_of(model):
    """The model's friction law (symbolic)."""
    return model.symbolic.friction_law


_PREPARED: dict = {}


def prepared_law(name: str):
    """The model's friction law prepared for fitting (library, simulator), once per process."""
    if name not in _PREPARED:
        from ..identify.fit import prepare

        _PREPARED[name] = prepare(law_of(registry.model(name)))
    return _PREPARED[name]


def _coulomb_record(name: str, law, fit) -> AppRecord:
    """Coulomb path from a fit's smoothed-COF statistics: the constant COF is the mean."""
    rec = AppRecord(name, int(fit.application), "ok", "")
    c = fit.coulomb
    if not c or not all(np.isfinite([c.get("mu_mean"), c.get("mu_min"), c.get("mu_max")])):
        rec.status, rec.reason = "failed", fit.reason or "no usable COF samples"
        return rec
    rec.coulomb = dict(c)
    rec.params = {str(law.params[0]): c["mu_mean"]}
    rec.bands = {"mu": (c["mu_min"] - c["mu_mean"], c["mu_max"] - c["mu_mean"])}
    if fit.trace is not None:
        rec.trace = {"time": fit.trace["time"], "mu": fit.trace["mu"] - c["mu_mean"]}
    return rec


def _law_record(name: str, law, fit, grid: fuzzy.Grid) -> AppRecord:
    """Law with states: nominal parameters and refits at every grid point of the band."""
    rec = AppRecord(name, int(fit.application), fit.status, fit.reason, coulomb=dict(fit.coulomb))
    rec.params = {k: float(v) for k, v in fit.params.items()}
    if fit.status != "ok":
        rec.reason = rec.reason or "identification failed"
        return rec
    rec.bands = {"mu": tuple(map(float, fit.mu_band)), "T_p": tuple(map(float, fit.T_band))}
    lo = np.minimum([rec.bands["mu"][0], rec.bands["T_p"][0]], 0.0)
    hi = np.maximum([rec.bands["mu"][1], rec.bands["T_p"][1]], 0.0)
    shifts = grid.shifts(lo, hi)
    names = [str(p) for p in law.params]
    order = [list(fit.params).index(k) for k in names]
    others = np.arange(len(grid)) != grid.peak
    out = np.empty((len(grid), len(names)))
    out[grid.peak] = [rec.params[k] for k in names]
    out[others] = np.asarray(fit.refit(shifts[others]), dtype=np.float64)[:, order]
    rec.grid_params = out
    if fit.trace is not None:
        t = fit.trace
        rec.trace = {"time": t["time"], "mu": t["mu"] - t["mu_sim"]}
        if "T" in t:
            rec.trace["T_p"] = t["T"] - t["T_sim"]
    return rec


def _failure(name: str, app_id: int, exc: Exception) -> AppRecord:
    last = traceback.extract_tb(exc.__traceback__)[-1]
    return AppRecord(name, int(app_id), "failed",
                     f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})")


def fit_chunk(task: tuple) -> list[AppRecord]:
    """Executor task: fit every model to every application of one chunk.

    ``task = (laws, applications, alphas, fit_options)`` with ``laws`` model name ->
    prepared friction law (:func:`modelgen.identify.fit.prepare`; small, picklable, so a
    worker needs no symbolic work). Laws with states are
    fitted per application; the Coulomb path takes the smoothed-COF statistics of the
    same fit (identical to fitting the Coulomb law, without smoothing twice). An
    application failed upstream, or whose fit fails or raises, becomes a record with its
    status and reason.
    """
    from ..identify.fit import fit_application

    laws, apps, alphas, fit_options = task
    model_names = list(laws)
    grid = fuzzy.Grid(2, alphas)
    stateful = [n for n in model_names if laws[n].states]
    out = []
    for app in apps:
        fits, errors = {}, {}
        for name in stateful or model_names[:1]:
            try:
                fits[name] = fit_application(app, laws[name], fit_options)
            except Exception as exc:  # one bad application must not stop the study
                errors[name] = exc
        for name in model_names:
            if name in stateful:
                if name in errors:
                    out.append(_failure(name, app.id, errors[name]))
                else:
                    out.append(_law_record(name, laws[name], fits[name], grid))
                continue
            source = next(iter(fits.values()), None)
            if getattr(app, "status", "ok") != "ok":
                out.append(AppRecord(name, int(app.id), "failed", app.reason or "failed upstream"))
            elif source is None:
                out.append(_failure(name, app.id, next(iter(errors.values()))))
            else:
                out.append(_coulomb_record(name, laws[name], source))
    return out


def failed_chunk(task: tuple, exc: BaseException) -> list[AppRecord]:
    """Records for a :func:`fit_chunk` task whose worker failed: every application of the
    chunk, for every model, with the reason (the executor's ``on_error``)."""
    from .executor import describe_failure

    laws, apps, _, _ = task
    reason = f"worker failed: {describe_failure(exc)}"
    return [AppRecord(name, int(app.id), "failed", reason) for app in apps for name in laws]


def mc_chunk(task: tuple) -> np.ndarray:
    """Executor task: max Re (n,) of ``n`` parameter sets drawn from a fitted joint normal.

    ``task = (model_name, backend, names, mean, cov, log_mask, n, seed_words)``; sets are
    drawn in the transformed space (log where ``log_mask``) and mapped back (model units).
    """
    model_name, backend, names, mean, cov, log_mask, n, seed_words = task
    rng = np.random.default_rng(np.random.SeedSequence(list(seed_words)))
    z = rng.multivariate_normal(mean, cov, size=int(n), method="cholesky")
    z[:, log_mask] = np.exp(z[:, log_mask])
    ev = registry.evaluator(model_name, backend)
    return np.asarray(ev.max_real({k: z[:, j] for j, k in enumerate(names)}), dtype=np.float64)

