"""The polymorphic-uncertainty stability study (paper sections 3.1-3.3) as one function.

Per friction model and application:

* aleatory part: the identified law parameters -> max Re(lambda) (nominal);
* epistemic part: the application's model-error band as a triangular fuzzy number with
  its peak at the fitted law, searched on a transformation-method grid (:mod:`.fuzzy`).
  Coulomb: the band is [min, max] of the measured COF around its mean (1-D).
  Laws with states (Ostermeyer): the band of the (mu, T_p) bias; every grid point is a
  refit of the law to the data shifted by (d_mu, d_T) (2-D; the paper's check is the four
  corners of the alpha = 0 cut).

Empirical CDFs over the applications give P(stable) = F(max Re = 0): the nominal value at
alpha = 1, and at alpha = 0 the interval from the bounding curves (the per-application
largest max Re gives the lower P, the smallest the upper P). A seeded bootstrap over the
applications gives the sampling interval of P(stable); ``mc > 0`` adds a Monte Carlo
estimate from a joint normal fitted to the (log-)parameters.

Application-level work (identification, refits) and Monte Carlo chunks go through an
:class:`~.executor.Executor` in fixed chunks, so results do not depend on where they ran.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import adequacy, bootstrap, cdf, fuzzy, longrun, sampling
from ..runtime.executor import Executor, chunks, iter_chunks
from ..runtime.progress import Stages
from ..runtime.wording import count
from ..fe.model import FEModel, is_matrix_model
from .addons import comparison_pair, run_addons
from ..workspace import Workspace
from .plan import StudyPlan, check_matrix_options, plan_study
from .streams import seed_words
from .tasks import AppRecord, failed_chunk, fit_chunk, law_of, mc_chunk, prepared_law

__all__ = ["StudyOptions", "ModelStudy", "StudyResult", "StudyPlan", "run_study", "run_plan", "plan_study",
           "check_matrix_options", "prepare_evaluator", "stability_step", "model_block_length", "model_series",
           "label_of"]

DEFAULT_MODELS = ("hoffmann_coulomb", "hoffmann_ostermeyer")
MC_CHUNK = 20000


@dataclass(frozen=True)
class StudyOptions:
    """Settings of one study. ``alphas``: fuzzy levels (0 and 1 always added);
    ``n_boot``: bootstrap resamples; ``mc``: Monte Carlo samples per model (0 = off);
    ``bootstrap_method``: resampling of the applications (:data:`.bootstrap.METHODS`);
    ``block_length``: applications per block (None: from the data, one per procedure);
    ``chunk_size``: applications per executor task; ``backend``: evaluator backend;
    ``example_application``: application shown in the bias figures (None = first usable);
    ``read_options``: how the reader prepares each application (a
    :class:`~modelgen.data.options.ReadOptions`, a mapping of its fields, or None);
    ``operating_point``: where each law is evaluated (:data:`.operating.CHOICES`);
    ``extremes_check``: the global check of the alpha-cut extremes (:mod:`.checks`);
    ``identification_draws``: draws per application propagating the parameter covariance
    to max Re (0 = off); ``sweeps``: the reference-value and time-scale sweeps
    (:mod:`.operating`); ``brake_frequency``: the squeal frequency (Hz) of the brake the
    model stands for, which places the law's physical time scale on the time-scale sweep
    (None: the squeal band 1-16 kHz)."""

    models: tuple[str, ...] = DEFAULT_MODELS
    alphas: tuple[float, ...] = fuzzy.DEFAULT_ALPHAS
    seed: int = 0
    n_boot: int = 2000
    ci_level: float = 0.95
    bootstrap_method: str = bootstrap.DEFAULT_METHOD
    mc: int = 0
    chunk_size: int = 16
    backend: str = "auto"
    example_application: int | None = None
    fit_options: dict | None = None
    read_options: object = None
    operating_point: str = "median"
    block_length: float | None = None
    extremes_check: bool = True
    identification_draws: int = 200
    sweeps: bool = True
    fe: object = None   # how matrix (FE) models are evaluated: a modelgen.fe.study.FEStudyOptions or None
    brake_frequency: float | None = None   # Hz: the squeal frequency of the brake the model stands for


@dataclass
class ModelStudy:
    """Per-model arrays over all applications (n,), in application order.

    ``values``: max Re (n, P) on the grid; ``nominal``, ``lower``, ``upper``: max Re of
    the fitted law and the smallest/largest over the alpha = 0 corners and the nominal;
    ``params_model``: law parameters in model units, name -> (n,).
    """

    name: str
    label: str
    law: str
    parameter_names: tuple[str, ...]
    units: dict
    records: list[AppRecord]
    grid: fuzzy.Grid
    values: np.ndarray
    nominal: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    params_model: dict
    summary: dict = field(default_factory=dict)
    source: str = ""
    bands: tuple = ()                 # the law's band outputs, in order
    law_states: int | None = None     # number of friction-law states
    law_inputs: int = 0               # number of friction-law inputs (contact quantities)
    output_units: dict = field(default_factory=dict)  # band output -> unit
    scale: np.ndarray | None = None   # (n,) tribometer -> model scale factor per application
    columns: dict = field(default_factory=dict)       # extra applications.csv column -> (n,)
    figures: dict = field(default_factory=dict)       # add-on figure data by kind (report)
    fe: object = None                 # matrix models: the FE stability step (map, modes, reduced model)
    model: object = None              # the loaded model (the study's workspace)
    evaluator: object = None          # symbolic models: its evaluator for the study's backend (None: matrix)
    prepared: object = None           # its friction law prepared for fitting (:func:`.tasks.prepared_law`)
    brakings: np.ndarray | None = None  # (n,) bool: the application was loaded (:func:`.adequacy.brakings`)

    def band_names(self) -> tuple:
        if self.bands:
            return tuple(self.bands)
        return tuple(next((r.bands for r in self.records if r.bands), {}))

    def n_law_states(self) -> int:
        return self.law_states if self.law_states is not None else max(self.grid.dim - 1, 0)


@dataclass
class StudyResult:
    """Everything the outputs need: ``summary`` (the summary.json dict), per-model
    studies, the per-application mean COF (n,), the bias example and the procedure."""

    summary: dict
    models: dict[str, ModelStudy]
    mean_cof: np.ndarray
    example: dict
    application_ids: np.ndarray
    reader: dict = field(default_factory=dict)   # application id -> the reader's decisions


def label_of(model) -> str:
    """Display label: the friction law's name, capitalised (e.g. "Coulomb")."""
    name = getattr(law_of(model), "name", model.name)
    return str(name).replace("_", " ").title()


def _model_units(law, params: dict, s) -> dict:
    """Law parameters name -> (N,) from tribometer to model units (scale factor ``s``,
    scalar or (N,)), as the law file's ``[similarity]`` declares."""
    from ..data import scaling

    return scaling.to_model_units(params, 1.0 if s is None else s, law)


class _EvaluatorStep:
    """The stability step of a symbolic model: max Re from its generated evaluator."""

    def __init__(self, evaluator, backend: str, law=None):
        self.evaluator, self.backend, self.law = evaluator, backend, law
        #: application id -> its nominal set's round-off bound (1/s), for the applications whose
        #: nominal set is marginal (max Re within round-off of 0: counted stable, said so)
        self.marginal: dict[int, float] = {}

    def _outside(self, params: dict) -> np.ndarray:
        """Per set: why its law parameters (model units) have the wrong sign for the law's
        admissible bounds, "" where they do not (no law given: "")."""
        from ..identify import admissible

        n = len(next(iter(params.values())))
        if self.law is None or not admissible.declared(self.law):
            return np.full(n, "", dtype=object)
        return np.asarray(admissible.outside(self.law, params, signs_only=True), dtype=object)

    def max_real(self, params: dict, applications=None, nominal=None) -> np.ndarray:
        """max Re (N,) for law parameters name -> (N,) at default mechanics; NaN where invalid
        or outside the law's admissible signs (never evaluated as a brake)."""
        n = len(next(iter(params.values())))
        if n == 0:
            return np.empty(0)
        raw = np.asarray(self.evaluator.max_real(params, neutral=False), dtype=np.float64).reshape(n)
        values, hit, bound = self.evaluator.settle_marginal(params, raw)   # counted stable, as max_real does
        values = values.copy()
        if applications is not None and hit.size:
            at = np.ones(n, dtype=bool) if nominal is None else np.asarray(nominal, dtype=bool).reshape(n)
            self.marginal.update({int(applications[i]): float(b) for i, b in zip(hit, bound) if at[i]})
        values[self._outside(params) != ""] = np.nan
        return values

    def marginal_summary(self, records=None) -> dict | None:
        """``results.MODEL.marginal``: how many applications' nominal sets are marginal, the rule
        and a sentence; None when there are none. ``records``: the study's applications
        (:class:`~.tasks.AppRecord`); only those it still uses count (one marked inadmissible
        after its max Re, such as a steady coefficient outside [0, 2], is not counted stable);
        None: every one evaluated."""
        from ..evaluator import NEUTRAL_ULPS
        from ..runtime.wording import count, plural

        used = None if records is None else {r.application for r in records if r.usable}
        ids = sorted(a for a in self.marginal if used is None or a in used)
        if not ids:
            return None
        k = len(ids)
        return {"applications": k, "ids": ids,
                "rule": f"|max Re| <= {NEUTRAL_ULPS:g} eps ||A||_F (A balanced): no mode grows; counted stable "
                        "(enters as minus the bound)",
                "sentence": (f"{count(k, 'application')} counted stable {plural(k, 'is')} only "
                             "marginally stable: the least damped eigenvalue lies on the imaginary axis within "
                             "round-off (an undamped structure below its flutter boundary, or a rigid-body mode at "
                             "0), so no mode grows, but the verdict rests on damping the model does not have")}

    def marginal_entry(self, records) -> dict:
        """``{"marginal": marginal_summary(records)}`` for the model's summary, ``{}`` when none
        of the applications the study still uses is marginal."""
        summary = self.marginal_summary(records)
        return {} if summary is None else {"marginal": summary}

    def reasons(self, params: dict, applications=None) -> np.ndarray:
        _, reason = self.evaluator.validity(params)
        reason = np.asarray(reason, dtype=object).copy()
        outside = self._outside(params)
        reason[outside != ""] = [f"outside the law's admissible region ({why})" for why in outside[outside != ""]]
        return reason

    def describe(self) -> str:
        return str(getattr(self.evaluator, "backend", self.backend))


@functools.singledispatch
def stability_step(model, evaluator, opts: StudyOptions, executor: Executor, stages: Stages):
    """The step that evaluates max Re for a loaded ``model``: a symbolic model's generated
    ``evaluator`` (its ``state_matrix`` gives the law's own block); a matrix (FE) model
    registers its own (:func:`_fe_stability_step`)."""
    return _EvaluatorStep(evaluator, opts.backend, law_of(model))


@stability_step.register
def _fe_stability_step(model: FEModel, evaluator, opts: StudyOptions, executor: Executor, stages: Stages):
    """The FE step (:mod:`modelgen.fe.study`: operating ranges, reduced model and its
    measured error, stability map)."""
    from ..fe.study import FEStability

    return FEStability(model, opts.fe, seed=opts.seed, executor=executor, log=stages.log, stage=stages.stage)


@functools.singledispatch
def prepare_evaluator(model, workspace: Workspace, backend: str):
    """A symbolic model's evaluator, built before the study needs it (compile errors surface
    in the ``models`` stage)."""
    return workspace.evaluator(model, backend)


@prepare_evaluator.register
def _(model: FEModel, workspace: Workspace, backend: str) -> None:
    """None: a matrix model's evaluators are built per set by its FE step."""


def _analyse(model, records: list[AppRecord], opts: StudyOptions, s, step) -> ModelStudy:
    """Max Re on every band grid point of every usable application (one batched call of the
    model's stability ``step``), the nominal and bounding curves; an application whose fitted
    law has no valid equilibrium is marked failed with the step's reason. ``s``: the scale
    factor, None (law without inputs), a number or one per application (n,)."""
    law = law_of(model)
    names = tuple(law.parameter_names)
    grid = fuzzy.Grid(len(law.bands), opts.alphas)
    n, P = len(records), len(grid)
    scale = np.broadcast_to(np.asarray(1.0 if s is None else s, dtype=np.float64), (n,)).copy()
    _mark_without_scale(records, scale)
    _mark_outside_region(law, records, names)
    ok = np.array([r.usable for r in records], dtype=bool)
    idx = np.flatnonzero(ok)
    raw = _grid_parameters(records, idx, P, names)
    flat = {k: raw[idx].reshape(-1, len(names))[:, j] for j, k in enumerate(names)}
    model_flat = _model_units(law, flat, np.repeat(scale[idx], P))
    ids = np.array([r.application for r in records], dtype=np.int64)
    values = _grid_max_real(model_flat, ids, idx, grid, step)
    nominal = _mark_invalid_steady_states(law, records, values, raw, scale, ids, ok, grid.peak, names, step)
    nominal = _mark_unphysical_coefficients(model, records, nominal, values, model_flat, idx, grid.peak, step)
    nominal = _mark_unstable_laws(law, records, nominal, values, raw, scale, grid.peak, names, step)
    lower, upper = _bounding_curves(grid, values, nominal)
    params_model = _nominal_model_parameters(model_flat, names, idx, P, grid.peak, nominal)
    units = {k: model.parameter_info[k].unit for k in names if k in model.parameter_info}
    return ModelStudy(model.name, label_of(model), law.name, names, units, records, grid, values,
                      nominal, lower, upper, params_model, bands=tuple(law.bands), law_states=len(law.state_names),
                      law_inputs=len(law.input_names),
                      output_units={k: law.units.get(k, "") for k in law.bands}, scale=scale,
                      fe=step if hasattr(step, "summary") else None, model=model,
                      evaluator=getattr(step, "evaluator", None))


def _mark_outside_region(law, records: list[AppRecord], names: tuple[str, ...]) -> None:
    """A usable application whose nominal law parameters (fitted, borrowed or sampled) lie
    outside the law's declared admissible region (bounds, conditions) is ``inadmissible``
    with the reason, never evaluated as a brake (in place)."""
    from ..identify import admissible

    idx = [i for i, r in enumerate(records) if r.usable]
    if not idx or not admissible.declared(law):
        return
    params = {k: np.array([float(records[i].params.get(k, np.nan)) for i in idx]) for k in names}
    for i, why in zip(idx, admissible.outside(law, params)):
        if why:
            r = records[i]
            source = " with the values it borrowed from the population (partial pooling)" if r.borrowed else ""
            earlier = f"; {r.reason}" if r.borrowed and r.reason else ""
            r.status, r.borrowed = "inadmissible", ()
            r.reason = f"outside the law's admissible region ({why}){source}: not evaluated as a brake{earlier}"


def _grid_parameters(records: list[AppRecord], idx: np.ndarray, P: int, names: tuple[str, ...]) -> np.ndarray:
    """The law's parameters (law units) on every grid point of every usable application,
    (n, P, k); NaN for the others. An application that borrows from the population has no
    band: its nominal point everywhere."""
    raw = np.full((len(records), P, len(names)), np.nan)
    for i in idx:
        rec = records[i]
        raw[i] = rec.grid_params if rec.grid_params is not None else [rec.params[k] for k in names]
    return raw


def _grid_max_real(model_flat: dict, ids: np.ndarray, idx: np.ndarray, grid, step) -> np.ndarray:
    """Max Re (n, P) of the usable applications' grid points in one batched call of the
    stability ``step``; NaN for the others."""
    P = len(grid)
    values = np.full((ids.size, P), np.nan)
    if idx.size:
        peak = np.tile(np.arange(P) == grid.peak, idx.size)
        values[idx] = step.max_real(model_flat, np.repeat(ids[idx], P), peak).reshape(idx.size, P)
    return values


def _mark_invalid_steady_states(law, records, values, raw, scale, ids, ok, peak, names, step) -> np.ndarray:
    """A usable application whose nominal max Re is not finite has no valid equilibrium:
    marked failed with the step's reason, its row of ``values`` set to NaN (in place).
    Returns the nominal max Re (the peak column of ``values`` before that masking)."""
    nominal = values[:, peak].copy()
    invalid = ok & ~np.isfinite(nominal)
    if not invalid.any():
        return nominal
    peak_params = {k: raw[invalid][:, peak, j] for j, k in enumerate(names)}
    peak_model = _model_units(law, peak_params, scale[invalid])
    reasons = step.reasons(peak_model, ids[invalid])
    for i, why in zip(np.flatnonzero(invalid), reasons):
        records[i].status, records[i].borrowed = "failed", ()
        # the model's own reason first: it is the kind the one-line summary counts
        records[i].reason = f"{why} (invalid steady state)" if why else "max Re not finite"
    values[invalid] = np.nan
    return nominal


def _bounding_curves(grid, values: np.ndarray, nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper max Re curves: the alpha = 0 corner envelope joined with the
    nominal curve; NaN where the nominal is not finite."""
    corner_lo, corner_hi = grid.corner_envelope(values)
    with np.errstate(invalid="ignore"):
        lower = np.fmin(corner_lo[0], nominal)
        upper = np.fmax(corner_hi[0], nominal)
    lower[~np.isfinite(nominal)] = np.nan
    upper[~np.isfinite(nominal)] = np.nan
    return lower, upper


def _nominal_model_parameters(model_flat: dict, names: tuple[str, ...], idx: np.ndarray, P: int, peak: int,
                              nominal: np.ndarray) -> dict:
    """Each application's nominal (peak) parameters in model units, (n,) per name; NaN where
    the nominal max Re is not finite."""
    params_model = {k: np.full(nominal.size, np.nan) for k in names}
    peak_model_all = {k: model_flat[k].reshape(idx.size, P)[:, peak] for k in names} if idx.size else {}
    for k in names:
        if idx.size:
            params_model[k][idx] = peak_model_all[k]
        params_model[k][~np.isfinite(nominal)] = np.nan
    return params_model


def _mark_unphysical_coefficients(model, records, nominal, values, model_flat, idx, peak, step) -> np.ndarray:
    """An application whose fitted law (nominal parameters, in model units) gives a steady
    coefficient of friction at the model's operating point that is not finite or outside the
    law's coefficient range (``[fit] ranges coefficient``, else [0, 2]) is ``inadmissible``
    with the value, never evaluated as a brake: its max Re is left out (NaN). Every law
    (with or without states; a bare-parameter coefficient outside the range never gets here,
    :func:`_mark_outside_region`), on stability steps with an equation model's evaluator
    (matrix models evaluate the law at its own contact values). Returns the nominal max Re
    with those applications NaN."""
    from ..symbolic.spec import COEFFICIENT_KEY, COEFFICIENT_RANGE
    from .operating import coefficient_at_operating_point

    law = law_of(model)              # its facts: the warm path imports no sympy
    evaluator = getattr(step, "evaluator", None)
    check = np.flatnonzero(np.isfinite(nominal))
    if not check.size or not hasattr(evaluator, "equilibrium"):
        return nominal
    # the nominal (peak) grid point of each checked application, already in model units
    rows = np.searchsorted(idx, check) * (values.shape[1]) + peak
    params = {k: np.asarray(v)[rows] for k, v in model_flat.items()}
    with np.errstate(all="ignore"):
        mu0 = coefficient_at_operating_point(model, params, evaluator)
    if mu0 is None:          # no operating point for the law's inputs: the study refuses that earlier
        return nominal
    lo, hi = (float(v) for v in law.fit.ranges.get(COEFFICIENT_KEY, COEFFICIENT_RANGE))  # admissible.coefficient_range
    bad = ~(np.isfinite(mu0) & (mu0 >= lo) & (mu0 <= hi))
    for i, value, m in zip(check[bad], mu0[bad], nominal[check[bad]]):
        records[i].status, records[i].borrowed = "inadmissible", ()
        records[i].reason = (f"the fitted law's steady coefficient of friction at the model's operating point is "
                             f"{value:.4g}, outside [{lo:g}, {hi:g}] (max Re {m:+.3g} 1/s): not evaluated as a brake")
    return _left_out(nominal, values, check[bad])


def _mark_unstable_laws(law, records, nominal, values, raw, scale, peak, names, step) -> np.ndarray:
    """An application whose fitted law is itself unstable at the model's operating point
    (an eigenvalue of the law's own block of the state matrix, d(rates)/d(states), with a
    non-negative real part) is ``inadmissible``, never counted as brake squeal: its max Re
    is left out (NaN). Laws without states, and stability steps without a state matrix
    (matrix models), are not checked here (their fits are checked at the tribometer's
    operating point). Returns the nominal max Re with those applications NaN."""
    n_law = len(law.state_names)
    _mark_law_growth(law, records, nominal, values, raw, scale, peak, names, step)
    check = np.flatnonzero(np.isfinite(nominal))
    state_matrix = getattr(getattr(step, "evaluator", None), "state_matrix", None)
    if not n_law or not check.size or state_matrix is None:
        return nominal
    params = _model_units(law, {k: raw[check][:, peak, j] for j, k in enumerate(names)}, scale[check])
    with np.errstate(all="ignore"):
        A = np.asarray(state_matrix(params), dtype=np.float64)
    block = A[:, -n_law:, -n_law:]
    finite = np.all(np.isfinite(block), axis=(1, 2))
    lam = np.full(check.size, np.nan)
    if finite.any():
        lam[finite] = np.linalg.eigvals(block[finite]).real.max(axis=1)
    unstable = finite & ~(lam < 0)
    for i, value, m in zip(check[unstable], lam[unstable], nominal[check[unstable]]):
        records[i].status = "inadmissible"
        records[i].reason = (f"the fitted law itself is unstable at the model's operating point (its own dynamics "
                             f"grow at {value:+.3g} 1/s; max Re {m:+.3g} 1/s): not brake squeal")
    return _left_out(nominal, values, check[unstable])


def _mark_law_growth(law, records, nominal, values, raw, scale, peak, names, step) -> None:
    """Applications the evaluator itself left out (NaN) because their steady state is one
    where the fitted law's own dynamics grow (:data:`modelgen.evaluator.LAW_GROWS`, and
    ``LAW_GROWS_CLOSED`` for a closed form's branch) are ``inadmissible`` with that reason, as
    :func:`_mark_unstable_laws` marks those it finds: reported, never brake squeal, never a
    silent gap."""
    validity = getattr(getattr(step, "evaluator", None), "validity", None)
    rows = np.flatnonzero(~np.isfinite(nominal))
    rows = rows[[records[i].usable for i in rows]] if rows.size else rows
    if not law.state_names or validity is None or not rows.size:
        return
    params = _model_units(law, {k: raw[rows][:, peak, j] for j, k in enumerate(names)}, scale[rows])
    _, reasons = validity(params)
    for i, text in zip(rows, reasons):
        if str(text).startswith(LAW_GROWTH_PREFIX):
            records[i].status = "inadmissible"
            records[i].reason = (f"the fitted law itself is unstable at the model's operating point ({text}): "
                                 "not brake squeal")
            values[i] = np.nan


#: how :data:`modelgen.evaluator.LAW_GROWS` and ``LAW_GROWS_CLOSED`` begin
LAW_GROWTH_PREFIX = "steady state where the friction law's own dynamics grow"


def _left_out(nominal: np.ndarray, values: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The nominal max Re with ``rows`` NaN (a copy); their grid values NaN in place."""
    out = nominal.copy()
    out[rows] = np.nan
    values[rows] = np.nan
    return out


def _mark_without_scale(records: list[AppRecord], scale: np.ndarray) -> None:
    """An application without a finite positive scale factor (``--operating-point
    per-application`` and a mean load-speed level that is not positive) cannot be mapped."""
    for rec, value in zip(records, scale):
        if rec.usable and not (np.isfinite(value) and value > 0):
            rec.status, rec.borrowed = "failed", ()
            rec.reason = "no scale factor: the application's mean matched quantity is not positive"


def _summarise(ms: ModelStudy, opts: StudyOptions, block: tuple[float, str] | None = None,
               design: np.ndarray | None = None, sequence=None) -> dict:
    """The summary.json entry of one model: P(stable) nominal/min/max, the fuzzy alpha-cuts
    with the corner check, the bootstrap intervals, moments of max Re, band widths.
    ``block``: the model's block length and the series that set it
    (:func:`model_block_length`); None chooses it from this model's curves alone. ``design``
    (n, k): the applications' design covariates for the sequence model (:func:`.longrun.design_features`);
    ``sequence``: its pending sequence model (:func:`.longrun.long_run_soon`: its restricted
    likelihoods in a worker where the executor had one to spare, computed here where the
    worker failed), or None (computed by :func:`.sampling.interval`)."""
    valid = np.isfinite(ms.nominal)
    g = ms.grid
    fuzzy_entry = _fuzzy_summary(g, ms.values[valid])
    boot = bootstrap.bootstrap_p_stable(
        {"nominal": ms.nominal, "min": ms.upper, "max": ms.lower},
        n_boot=opts.n_boot, seed=opts.seed, level=opts.ci_level, method=opts.bootstrap_method,
        block_length=None if block is None else block[0])
    meta = boot.pop("_meta")
    band = _band_widths(ms, valid)
    strategies = _count(r.strategy for r in ms.records if r.strategy)
    n_fail = int(np.sum(~valid))
    reasons = _count(r.reason for r, v in zip(ms.records, valid) if not v)
    from ..data.reasons import reason_applications
    fit = _steady_ambiguity(ms, adequacy.verdict(ms.records, valid, ms.label,
                                                 bool(ms.n_law_states() or ms.law_inputs), ms.brakings))
    ambiguous = steady_alternatives(ms)
    ambiguity = steady_ambiguity(ms) if ambiguous else ""
    return {
        "label": ms.label,
        "friction_law": ms.law,
        **({"steady_state": {"unique": False, "roots": ambiguous, "used": 0, "sentence": ambiguity}}
           if ambiguity else {}),
        "adequacy": fit,
        "friction_law_states": ms.n_law_states(),
        "bands": list(ms.band_names()),
        "strategies": strategies,
        "p_stable": _p_stable_summary(ms, fit),
        "n_applications": int(valid.sum()),
        "n_failed": n_fail,
        "failure_reasons": reasons,
        "failure_applications": reason_applications(((r.reason, r.application) for r, v in zip(ms.records, valid)
                                                     if not v), by_kind=False),
        "alpha_levels": [float(a) for a in g.alphas],
        "fuzzy": fuzzy_entry,
        "bootstrap": _bootstrap_summary(boot, meta, block),
        "sampling": sampling.interval(ms.nominal, boot["nominal"], meta, opts.ci_level, opts.seed, design,
                                      None if sequence is None else sequence.result()),
        "max_real": {"nominal": cdf.moments(ms.nominal), "min": cdf.moments(ms.lower),
                     "max": cdf.moments(ms.upper)},
        "band": band,
        "monte_carlo": None,
    }


def _fuzzy_summary(g, values: np.ndarray) -> dict:
    """The fuzzy alpha-cuts of P(stable) from the usable applications' grid ``values``, and
    the check that no interior grid point is more extreme than the corners."""
    lo, hi = g.envelope(values)
    p_lo, p_hi = fuzzy.p_stable_cuts(lo, hi)
    interior = fuzzy.interior_more_extreme(g, values)
    return {"alpha": [float(a) for a in g.alphas], "lower": [float(x) for x in p_lo],
            "upper": [float(x) for x in p_hi],
            "interior_more_extreme": [int(c) for c in interior],
            "corners_are_extremes": bool(np.all(interior == 0)),
            "points_per_application": len(g), "band_dimensions": g.dim}


def _band_widths(ms: ModelStudy, valid: np.ndarray) -> dict:
    """Mean and median width of each output's band over the usable applications (NaN when
    none has that band)."""
    band = {}
    for output in ms.band_names():
        widths = [r.bands[output][1] - r.bands[output][0] for r, v in zip(ms.records, valid)
                  if v and output in r.bands]
        band[f"{output}_width_mean"] = float(np.mean(widths)) if widths else float("nan")
        band[f"{output}_width_median"] = float(np.median(widths)) if widths else float("nan")
    return band


def _count(keys) -> dict:
    """How often each key occurs, in order of first occurrence."""
    counts: dict = {}
    for key in keys:
        counts[key] = counts.get(key, 0) + 1
    return counts


def steady_alternatives(ms: ModelStudy) -> list:
    """The relaxing steady states of the model's law at the operating point, from its
    sympy-free facts (:attr:`modelgen.lawsim.facts.LawFacts.steady_alternatives`); [] for a
    model without them (a matrix model)."""
    facts = getattr(ms.model, "facts", None)
    return list(getattr(facts, "steady_alternatives", None) or [])


def steady_ambiguity(ms: ModelStudy) -> str:
    """The sentence of a law with several relaxing steady states at the operating point
    (:func:`modelgen.lawsim.roots.steady_ambiguity`), "" when unique."""
    from ..lawsim.roots import steady_ambiguity as sentence

    return sentence(steady_alternatives(ms))


def _steady_ambiguity(ms: ModelStudy, fit: dict) -> dict:
    """``fit`` (the adequacy verdict) with P(stable) not determined and the sentence first
    when the law's relaxing steady state at the operating point is not unique."""
    text = steady_ambiguity(ms)
    if not text:
        return fit
    sentence = f"{ms.label}: {text}." + (f" {fit['sentence']}" if fit.get("sentence") else "")
    return {**fit, "p_stable_determined": False, "sentence": sentence}


def _p_stable_summary(ms: ModelStudy, fit: dict) -> dict:
    """P(stable) of the nominal, min and max curves, and whether the fit adequacy lets it be
    read as determined."""
    determined = fit["p_stable_determined"]
    return {"nominal": cdf.p_stable(ms.nominal), "min": cdf.p_stable(ms.upper),
            "max": cdf.p_stable(ms.lower), "determined": determined,
            "method": "alpha = 1: fitted law; alpha = 0: corners of the band (and the fitted law)"
                      + ("" if determined else "; NOT DETERMINED: " + fit["sentence"])}


def _bootstrap_summary(boot: dict, meta: dict, block: tuple[float, str] | None) -> dict:
    """The bootstrap entry: the intervals of ``boot`` with the resampling's level, method,
    block length (and the series that set it) and lag-1 autocorrelations."""
    return {"level": meta["level"], "n_boot": meta["n_boot"], **boot,
            "method": meta["method"], "block_length": meta["block_length"],
            "lag1_autocorrelation": meta["lag1_autocorrelation"]["nominal"],
            "lag1_autocorrelation_indicator": meta["lag1_autocorrelation_indicator"]["nominal"],
            "block_length_from": (block[1] if block is not None else "this model's curves") or None}


def model_series(ms: ModelStudy) -> dict:
    """The per-application series of one model the block length is chosen from: the max Re
    of its three curves and their stability indicators (usable applications), and the
    measured COF summaries of its own applications (mean, min, max of the smoothed
    coefficient), in procedure order. Nothing of another model enters, so a model's interval
    does not depend on which other models run."""
    out = {}
    valid = np.isfinite(ms.nominal) & np.isfinite(ms.lower) & np.isfinite(ms.upper)
    for curve, x in (("nominal", ms.nominal), ("min", ms.upper), ("max", ms.lower)):
        out[f"max Re ({curve})"] = x[valid]
        out[f"stable ({curve})"] = (x[valid] < 0.0).astype(np.float64)
    for key in ("mu_mean", "mu_min", "mu_max"):
        out[f"measured {key}"] = np.array([np.nan if rec.coulomb.get(key) is None else rec.coulomb[key]
                                           for rec in ms.records], dtype=np.float64)
    return out


def model_block_length(ms: ModelStudy, opts: StudyOptions) -> tuple[float, str]:
    """The block length of one model's bootstrap (:func:`.bootstrap.procedure_block_length` of
    :func:`model_series`), or the user's ``--block-length``."""
    if opts.block_length is not None:
        return float(opts.block_length), "--block-length"
    return bootstrap.procedure_block_length(opts.bootstrap_method, model_series(ms))


def _monte_carlo(ms: ModelStudy, opts: StudyOptions, executor: Executor, stages: Stages, description) -> dict:
    """P(stable) from ``opts.mc`` parameter sets drawn from a joint normal fitted to the
    usable applications' parameters (model units; logarithms where all are positive); the
    executor's workers evaluate them in the workspace they build from ``description``. Chunk
    ``k`` draws from the stream of the study's seed, the model's own content and ``k``
    (:mod:`.streams`): no other model in the study changes them."""
    valid = np.isfinite(ms.nominal)
    if int(valid.sum()) < 2 or ms.summary.get("p_stable", {}).get("determined", True) is False:
        return {"n": int(opts.mc), "n_valid": 0, "p_stable": None, "std_error": None, "available": False,
                "reason": (f"{int(valid.sum())} usable application(s): no joint distribution to draw from"
                           if int(valid.sum()) < 2 else "P(stable) is not determined (a minority of usable "
                           "applications): neither is a distribution fitted to them")}
    X = np.column_stack([ms.params_model[k][valid] for k in ms.parameter_names])
    log_mask = np.all(X > 0.0, axis=0)
    Z = X.copy()
    Z[:, log_mask] = np.log(Z[:, log_mask])
    mean = Z.mean(axis=0)
    cov = np.atleast_2d(np.cov(Z, rowvar=False)) if Z.shape[0] > 1 else np.zeros((Z.shape[1],) * 2)
    sizes = [MC_CHUNK] * (opts.mc // MC_CHUNK) + ([opts.mc % MC_CHUNK] if opts.mc % MC_CHUNK else [])
    tasks = [(description, ms.source or ms.name, opts.backend, ms.parameter_names, mean, cov, log_mask, size,
              seed_words(opts.seed, 0x3C, ms.model, k)) for k, size in enumerate(sizes)]
    with stages.stage(f"monte carlo {ms.label}", total=len(tasks)) as advance:
        parts = executor.map(mc_chunk, tasks, progress=advance)
    v = np.concatenate(parts) if parts else np.empty(0)
    x = cdf.finite(v)
    p = cdf.p_stable(x)
    level = ms.summary.get("sampling", {}).get("level", 0.95)   # the level of the sampling interval
    lo, hi = sampling.binomial_interval(p, float(x.size), level)
    return {"n": int(opts.mc), "n_valid": int(x.size), "p_stable": p,
            "std_error": math.sqrt(p * (1 - p) / x.size) if x.size else float("nan"),
            "lo": lo, "hi": hi, "level": level,   # exact (Clopper-Pearson): not 0 wide where all agree
            "max_real": cdf.moments(x),
            "distribution": "joint normal of the parameters in model units (log where all positive)",
            "log_parameters": [k for k, m in zip(ms.parameter_names, log_mask) if m]}


# ----------------------------------------------------------------------------- driver
def _versions() -> dict:
    """Versions of Python and the packages the study rests on: an imported module's own
    ``__version__``, else the installed distribution's metadata (importing matplotlib, dask
    and distributed only to read their versions cost the study's process 0.3-0.6 s)."""
    import importlib.metadata
    import platform
    import sys

    out = {"python": platform.python_version()}
    for mod in ("modelgen", "numpy", "scipy", "sympy", "matplotlib", "dask", "distributed"):
        try:
            loaded = sys.modules.get(mod)
            out[mod] = loaded.__version__ if loaded is not None else importlib.metadata.version(mod)
        except Exception:  # a missing optional package is recorded, not fatal
            out[mod] = "not installed"
    return out


def _comparison(summaries: dict, decomposition: dict | None = None, pair: tuple | None = None) -> dict | None:
    """``comparison``: a law without states against the law with the most states, chosen by
    :func:`.addons.comparison_pair` (never by the order of ``--models``), the add-ons'
    ``pair`` (the decomposition's) preferred."""
    plain, rich = comparison_pair({k: s["friction_law_states"] for k, s in summaries.items()},
                                  lambda p, r: pair is not None and (p, r) == tuple(pair))
    if plain is None or rich is None:
        return None
    a, b = summaries[plain], summaries[rich]
    if not (a["p_stable"].get("determined", True) and b["p_stable"].get("determined", True)):
        return None   # a P(stable) that is not determined is compared with nothing
    wa = a["p_stable"]["max"] - a["p_stable"]["min"]
    wb = b["p_stable"]["max"] - b["p_stable"]["min"]
    ci = b["sampling"]
    ratio = wa / wb if wb > 0 else float("inf")
    sentence = (
        f"Replacing the {a['label']} law by the {b['label']} law {_band_change(wa, wb, ratio)}; at the model's "
        f"one operating point the nominal value moves from {100 * a['p_stable']['nominal']:.1f} % "
        f"to {100 * b['p_stable']['nominal']:.1f} %."
    )
    parts = _decomposition_sentence(decomposition, a["label"], b["label"])
    if parts:
        sentence += " " + parts
    sentence += (
        f" With {b['n_applications']} applications the sampling uncertainty alone is {100 * ci['lo']:.1f} … "
        f"{100 * ci['hi']:.1f} % ({100 * ci['level']:.0f} % interval, {ci['from']})"
        + (", wider than the model-error interval: more applications, not a better law, would sharpen "
           "this estimate further." if (ci["hi"] - ci["lo"]) > wb else ".")
    )
    out = {"models": [plain, rich], "band_width": {plain: wa, rich: wb},
           "ratio": ratio, "sentence": sentence}
    if decomposition is not None:
        out["decomposition"] = decomposition
    return out


def _band_change(wa: float, wb: float, ratio: float) -> str:
    """How the model-error interval's width changes from ``wa`` to ``wb`` (probabilities), in
    words and in percentage points written as every card of the report writes a width (one
    decimal): "narrows ... from 75.5 to 10.4 percentage points (a factor 7.3)", "widens ...",
    or "leaves ... at" when the two agree to that decimal."""
    a, b = f"{100 * wa:.1f}", f"{100 * wb:.1f}"
    if a == b:
        return f"leaves the model-error interval of P(stable) at {a} percentage points"
    verb = "narrows" if wb < wa else "widens"
    factor = ratio if wb < wa else (wb / wa if wa > 0 else float("inf"))
    return (f"{verb} the model-error interval of P(stable) from {a} to {b} percentage points"
            + (f" (a factor {factor:.1f})" if math.isfinite(factor) else ""))


def _decomposition_sentence(decomposition: dict | None, plain_label: str, rich_label: str) -> str:
    from .decomposition import sentence

    return sentence(decomposition, plain_label, rich_label) if decomposition else ""


def _most_detailed(summaries: dict) -> str:
    """The model whose friction law has the most states; of several, the name that sorts
    first (never the order of ``--models``)."""
    return max(sorted(summaries), key=lambda k: summaries[k]["friction_law_states"])


def _headline(summaries: dict, decomposition: dict | None = None) -> str:
    """One sentence for the reader: the result of the most detailed friction model (and, when
    a constant law is beside it, which part of the difference is the definition of mu); of
    several with as many states, the name that sorts first (not the order of ``--models``)."""
    name = _most_detailed(summaries)
    r = summaries[name]
    p, ci = r["p_stable"], r["sampling"]
    warning = " ".join(s["adequacy"]["sentence"] for s in summaries.values()
                       if s.get("adequacy", {}).get("sentence"))
    if not p.get("determined", True):
        return warning or (f"With the {r['label']} friction law P(stable) is not determined "
                           f"({count(r['n_applications'], 'usable application')}).")
    stable = f"{100 * p['nominal']:.1f}"
    text = (f"With the {r['label']} friction law, {stable} % of the procedure's "
            f"{r['n_applications']} usable applications give a stable brake model "
            f"({100 - float(stable):.1f} % a self-excited, potentially squealing one) at the model's one "
            f"operating point.")   # the two shares as printed add up to 100.0
    if decomposition and decomposition.get("available"):
        d = decomposition
        plain = summaries.get(d["models"][0], {}).get("label", d["models"][0])
        ci_d = d["intervals"]

        def part(key):
            return f"{d[key]:+.1f} [{ci_d[key]['lo']:+.1f}, {ci_d[key]['hi']:+.1f}]"

        text += (f" Against the {plain} law ({100 * d['p_stable']['plain_at_own_mu']:.1f} % on the same "
                 f"applications) the difference of {d['total']:+.1f} percentage points is {d['mu_definition']:+.1f} "
                 f"from the definition of μ — {part('steady_state_mu')} from the law's steady state μ₀ at each "
                 f"application's own level instead of the mean measured COF and {part('similarity_extrapolation')} "
                 f"from the similarity extrapolation to the model's operating point — and "
                 f"{part('friction_dynamics')} from the friction dynamics ({100 * ci_d['level']:.0f} % "
                 f"block-bootstrap intervals).")
    text += (f" The law's model error alone, all else fixed, spans {100 * p['min']:.1f} % to "
             f"{100 * p['max']:.1f} %; the finite, serially correlated sequence of applications gives a "
             f"{100 * ci['level']:.0f} % confidence interval of "
             f"{100 * ci['lo']:.1f} … {100 * ci['hi']:.1f} % ({ci['from']}; {ci['why']}).")
    return (warning + " " + text).strip() if warning else text


def _operating_point(choice: str, scales: dict) -> dict:
    """summary.json ``operating_point``: the choice and what it means for every rescaled law."""
    meaning = {"median": "every application's law mapped with one factor s from the procedure's median "
                         "load-speed level to the model's operating point",
               "per-application": "every application's law mapped with its own factor s_i from its own mean "
                                  "load-speed level to the model's operating point",
               "model": "the identified parameters used as they are (s = 1), the law's steady state at the "
                        "model's own operating point"}
    return {"choice": choice, "meaning": meaning[choice],
            "models": {n: e.get("description", "") for n, e in scales.items()},
            "assumption": "the brake model is evaluated at one operating point (steady sliding at its default "
                          "mechanics); the tribometer -> model similarity is the law file's declaration, not a "
                          "result of the paper; time is not scaled (see time_scale_sweep)"}


def _headline_sweep(summaries: dict) -> dict | None:
    """The time-scale sweep of the most detailed friction model (``results.MODEL.time_scale_sweep``;
    of several, the name that sorts first)."""
    name = _most_detailed(summaries)
    sweep = summaries[name].get("time_scale_sweep")
    return {"model": name, **sweep} if sweep else None


def run_study(data: str | Path | None = None, columns: dict | None = None,
              options: StudyOptions = StudyOptions(), executor: Executor | None = None,
              stages: Stages | None = None, workspace: Workspace | None = None) -> StudyResult:
    """Run the whole study; ``data`` None uses the built-in synthetic procedure.

    Resolves ``options`` as the command does (:func:`~modelgen.uq.plan.plan_study`: the
    models loaded into ``workspace``, None: a new :class:`~modelgen.workspace.Workspace` of
    ``options.models``, and checked) and runs that plan (:func:`run_plan`).
    Returns a :class:`StudyResult`; nothing is written (see :mod:`modelgen.report.write`).
    """
    plan = plan_study(options, workspace)
    return run_plan(plan, data, columns, executor, stages)


def run_plan(plan: StudyPlan, data: str | Path | None = None, columns: dict | None = None,
             executor: Executor | None = None, stages: Stages | None = None) -> StudyResult:
    """Run the study of a resolved ``plan`` (:func:`~modelgen.uq.plan.plan_study`):
    models (evaluators, prepared laws) -> data (procedure, similarity) -> identify (one fit
    driver over the executor) -> analyse (max Re on every band grid) -> summarise (CDFs,
    fuzzy cuts, bootstrap) -> add-ons, Monte Carlo, the bias example and the summary."""
    stages = stages or Stages(quiet=True)
    executor = executor or Executor()
    models = plan.loaded()
    with stages.stage("models"):      # code generation and compile errors surface here
        plan.workspace.start_builds(plan.options.backend)   # every library at once, in the background
        evaluators = {n: prepare_evaluator(m, plan.workspace, plan.options.backend) for n, m in models.items()}
    with _small_blas(models):
        return _run(data, columns, plan, evaluators, executor, stages)


def _small_blas(models: dict):
    """One BLAS thread for a study of symbolic models: its arrays are small (one application,
    a few thousand parameter sets), where waking BLAS threads costs more than the work —
    several times the single-thread time on a busy machine. Matrix (FE) models keep the
    BLAS default (large factorisations)."""
    from ..runtime.blas import blas_threads

    return blas_threads(None if any(is_matrix_model(m) for m in models.values()) else 1)


def _run(data, columns, plan: StudyPlan, evaluators: dict, executor: Executor, stages: Stages):
    """The study's stages after the models' (``evaluators``: name -> the model's evaluator,
    None for a matrix model)."""
    options = plan.options
    models = plan.loaded()
    laws = {n: prepared_law(plan.workspace, m) for n, m in models.items()}
    # where the fits run in other processes, they start on the applications as the file is read
    # (the workers fit the first chunks while this process reads on); not with a law of shared
    # parameters, whose joint value needs every application first
    soon = executor.spreads and not any(laws[n].shared for n in options.models)
    path, procedure, apps, pending = _load_data(data, columns, options, stages, (laws, executor) if soon else None)
    by_model = _identify(apps, laws, options, executor, stages, pending)
    sims = _operating_points(apps, models, evaluators, by_model, options.operating_point, stages)
    scales = {n: sim.entry for n, sim in sims.items()}
    design = longrun.design_features([a.normal_force for a in apps], [a.velocity for a in apps],
                                     [a.time for a in apps])
    apps = _without_samples(apps)
    with stages.stage("pooling"):
        pooling = _pool(by_model, laws, models, options.seed, executor)
    steps = {n: stability_step(models[n], evaluators[n], options, executor, stages) for n in options.models}
    with stages.stage("stability"):
        studies = {n: _analyse(models[n], by_model[n], options, sims[n].s if n in sims else None, steps[n])
                   for n in options.models}
        _attach_context(studies, plan, laws, apps)
        _require_usable(studies, path)       # before any figure of them is drawn
        stages.publish("studies", studies)   # figures that need only these are drawn meanwhile
    with stages.stage("statistics"):
        # each model's sequence model: its restricted likelihoods in a worker where one is
        # spare, while this process summarises (the scores it needs scipy.special for, here)
        sequences = {n: longrun.long_run_soon(ms.nominal, level=options.ci_level, seed=options.seed, design=design,
                                              submit=executor.submit) for n, ms in studies.items()}
        summaries = {n: _summarise(ms, options, model_block_length(ms, options), design, sequences[n])
                     for n, ms in studies.items()}
        for n, ms in studies.items():
            _attach_summary(ms, summaries[n], {"pooling": pooling, "similarity": scales}, n, steps[n])
    added = run_addons(studies, sims, options, stages)
    if options.mc > 0:
        for ms in studies.values():
            ms.summary["monte_carlo"] = _monte_carlo(ms, options, executor, stages, plan.workspace.description)
    with stages.stage("bias example"):
        example = _example(apps, studies, options)
    summary = _summary(summaries, path, data is None, procedure, apps, scales, models, options, executor, stages,
                       added["decomposition"], steps, added["pair"])
    reader = {a.id: a.decisions() for a in procedure.index}
    return StudyResult(summary, studies, _mean_cof(apps, by_model), example,
                       np.array([int(a.id) for a in apps], dtype=np.int64), reader)


def _attach_context(studies: dict, plan: StudyPlan, laws: dict, apps) -> None:
    """Each model study's source, prepared law and the procedure's brakings (the applications
    that were loaded, :func:`.adequacy.brakings`, from the reader's force plateaus)."""
    brakings = adequacy.brakings([a.decisions.get("force_plateau_n") for a in apps])
    for n, ms in studies.items():
        ms.source, ms.prepared, ms.brakings = plan.models[n].source, laws[n], brakings


def _attach_summary(ms: ModelStudy, summary: dict, entries: dict, name: str, step) -> None:
    """``ms.summary``: the model's ``summary`` (:func:`_summarise`) with its entry of each of
    ``entries`` (key -> {model name -> entry}: its pooling, its similarity) where it has one,
    and the FE study's summary or the marginal sets' entry of its stability ``step``."""
    ms.summary = summary
    summary.update({key: by_model[name] for key, by_model in entries.items() if name in by_model})
    if ms.fe is not None:
        summary["fe"] = ms.fe.summary()
    elif getattr(step, "marginal", None):
        summary.update(step.marginal_entry(ms.records))


def _without_samples(apps) -> list:
    """The applications without their sample arrays (id, status, reason and the reader's
    record kept): nothing after the identification reads the samples, and they are most of
    the study's memory (92 MB for the default procedure)."""
    from dataclasses import replace

    empty = np.zeros(0)
    out = [replace(a, time=empty, mu=empty, temperature=empty, normal_force=empty, velocity=empty) for a in apps]
    apps.clear()
    _trim_heap()
    return out


def _trim_heap() -> None:
    """Give freed heap memory back to the system (glibc keeps the many small sample arrays'
    memory otherwise); nothing elsewhere."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _load_data(data, columns, options: StudyOptions, stages: Stages, fits=None):
    """Open the procedure and stream its applications; ``fits``: ``(laws, executor)`` to start
    the fits on (``Executor.map_soon``, each chunk of applications as soon as it is read), or
    None -> ``(path, procedure, apps, the fits' :class:`~modelgen.runtime.executor.Mapped` or
    None)``."""
    from ..data import Procedure, default_procedure, open_procedure

    with stages.stage("data"):
        if isinstance(data, Procedure):          # opened already (a reading profile, several files)
            path, procedure = Path(data.path), data
        else:
            path = Path(data) if data is not None else default_procedure()
            procedure = open_procedure(path, columns, options.read_options)
        procedure.require_usable()
        apps: list = []
        if fits is None:
            apps.extend(procedure.applications())
            pending = None
        else:
            laws = {n: fits[0][n] for n in options.models}
            pending = fits[1].map_soon(fit_chunk, ((laws, part, tuple(options.alphas), options.fit_options)
                                                   for part in iter_chunks(procedure.applications(),
                                                                           options.chunk_size, into=apps)),
                                       on_error=failed_chunk)
    return path, procedure, apps, pending


def _operating_points(apps, models: dict, evaluators: dict, by_model: dict, choice: str, stages: Stages) -> dict:
    """Each law's similarity (:func:`.operating.similarity`: the tribometer -> model scale
    factors of its matched quantity under the operating-point ``choice``) for the models whose law needs one, computed
    with the identified laws (``by_model``: the fits' records), so in the data's own units."""
    from .operating import similarity

    with stages.stage("operating point"):
        return {n: similarity(apps, m, evaluators[n], choice, by_model[n])
                for n, m in models.items() if _needs_scaling(law_of(m))}


def _needs_scaling(law) -> bool:
    from ..data import scaling

    return scaling.needs_similarity(law)


def _identify(apps, prepared: dict, options: StudyOptions, executor: Executor,
              stages: Stages, pending=None) -> dict[str, list[AppRecord]]:
    """Per-application fits and band-grid refits of every model (one driver, chunks over
    the executor) with its ``prepared`` law (name -> :func:`.tasks.prepared_law`); laws with
    shared parameters get them from a joint fit first. ``pending``: the fits started while
    the data were read (:func:`_load_data`), else None (started here)."""
    if pending is None:
        laws = {n: _with_shared_values(prepared[n], apps, options) for n in options.models}
        tasks = [(laws, part, tuple(options.alphas), options.fit_options)
                 for part in chunks(apps, options.chunk_size)]
        pending = executor.map_soon(fit_chunk, tasks, on_error=failed_chunk)
    if executor.spreads:          # this process waits for the fits: the statistics' scipy.special meanwhile
        longrun.import_special_soon()
    with stages.stage("identification", total=-(-len(apps) // max(int(options.chunk_size), 1))) as advance:
        parts = pending.result(progress=advance)
    by_model: dict[str, list[AppRecord]] = {n: [] for n in options.models}
    for part in parts:
        for rec in part:
            by_model[rec.model].append(rec)
    from ..identify import slow_misfit

    for records in by_model.values():      # each procedure's slow misfit, from its own fits
        slow_misfit.apply(records)
    return by_model


#: the constant naming the per-model stream of the population replicates' resamples
POPULATION_STREAM = 0x90


def _pool(by_model: dict, laws: dict, models: dict, seed: int, executor: Executor | None = None) -> dict:
    """``results.MODEL.pooling`` of every model: the procedure's population and each
    application's posterior (:mod:`.pooled`); applications that do not determine some
    parameters borrow them instead of being dropped, and those whose fit lies outside the
    law's admissible region are judged at their posterior (the estimates outside its bounds
    not used). The population's replicates resample the applications from the model's own
    stream of the study's ``seed`` (:func:`.streams.seed_words`, :data:`POPULATION_STREAM`),
    and are refitted
    over ``executor`` (its workers are idle once the fits are done; profile of a warm study:
    the replicates were most of the 0.7 s the pooling took in this process)."""
    from ..identify import admissible
    from .pooled import pool_records

    return {n: pool_records(records, tuple(laws[n].params), getattr(laws[n], "library", None), executor=executor,
                            bounds=admissible.bounds(laws[n].law),
                            seed=seed_words(seed, POPULATION_STREAM, models[n]))
            for n, records in by_model.items()}


def _with_shared_values(law, apps, options: StudyOptions):
    """A law whose shared parameters are held at their joint estimate over the procedure
    (the per-application fits and refits then treat them as constants)."""
    if not law.shared:
        return law
    from ..identify.fit import fit_procedure

    fits = fit_procedure(apps, law, options=options.fit_options)
    values = {}
    for name in law.shared:
        found = [f.params[name] for f in fits if f.status == "ok" and np.isfinite(f.params.get(name, np.nan))]
        if not found:
            from ..errors import UserError

            raise UserError(f"shared parameter {name!r} of law {law.name!r}: no application gives an estimate",
                            source=law.source or None)
        values[name] = float(found[0])
    return replace(law, fixed=tuple(law.fixed) + tuple(law.shared), shared=(),
                   defaults={**law.defaults, **values})


def _require_usable(studies: dict, path) -> None:
    """Stop (one line) when no model has a usable application; a model without any is
    reported as not determined beside the others."""
    from ..data.reasons import no_usable

    if any(np.isfinite(ms.nominal).any() for ms in studies.values()):
        return
    n, ms = next(iter(studies.items()))
    outside = sum(r.status == "inadmissible" for r in ms.records)
    suffix = (f"; {outside} fitted outside the law's admissible region: the {ms.label} law does not describe "
              "these data" if outside else "")
    others = [name for name in studies if name != n]
    if others:
        suffix += f"; no model has one ({', '.join(others)}: none usable either)"
    raise no_usable(len(ms.records), [r.reason for r in ms.records], source=str(path), prefix=f"{n}: ",
                    suffix=suffix)


def _mean_cof(apps, by_model: dict) -> np.ndarray:
    """Mean smoothed COF per application (the first model that has it)."""
    mean_cof = np.full(len(apps), np.nan)
    for i, recs in enumerate(zip(*by_model.values())):
        for rec in recs:
            if rec.coulomb.get("mu_mean") is not None:
                mean_cof[i] = rec.coulomb["mu_mean"]
                break
    return mean_cof


def _summary(summaries, path, synthetic, procedure, apps, scales, models, options, executor, stages,
             decomposition, steps, pair=None) -> dict:
    """The summary.json dict (``scaling``: the similarity of the model whose name sorts first
    among those with one; ``pair``: the add-ons' comparison pair)."""
    first = scales[min(scales)] if scales else None
    comparison = _comparison(summaries, decomposition, pair)
    return {
        "results": summaries,
        "headline": _headline(summaries, decomposition),
        "comparison": comparison,
        "operating_point": _operating_point(options.operating_point, scales),
        "time_scale_sweep": _headline_sweep(summaries),
        "data": {"path": str(path), "name": path.name, "sha256": procedure.sha256,
                 "synthetic": synthetic,
                 "n_applications": len(apps),
                 "n_failed_upstream": int(sum(getattr(a, "status", "ok") != "ok" for a in apps)),
                 "info": procedure.info()},
        "scaling": first,
        "provenance": {
            "models": {n: {"files": [str(Path(f).name) for f in m.spec.files], "sha256": m.spec.hash}
                       for n, m in models.items()},
            "versions": _versions(),
            "seed": int(options.seed),
            "options": {"alphas": [float(a) for a in fuzzy.check_alphas(options.alphas)],
                        "n_boot": options.n_boot, "ci_level": options.ci_level,
                        "bootstrap_method": options.bootstrap_method, "block_length": options.block_length,
                        "mc": options.mc,
                        "operating_point": options.operating_point, "extremes_check": options.extremes_check,
                        "identification_draws": options.identification_draws, "sweeps": options.sweeps,
                        "chunk_size": options.chunk_size, "backend": options.backend,
                        "fit": dict(options.fit_options or {})},
            "evaluators": {n: steps[n].describe() for n in options.models},
            "executor": executor.describe(),
            "timings": stages.timings,
            "cpu_timings": stages.cpu,
        },
    }


def _example(apps, studies: dict[str, ModelStudy], opts: StudyOptions) -> dict:
    """Bias series of one application for every model (Figs. 9, 13, 16).

    The application is ``opts.example_application`` or the first one usable by all models.
    Returns {"application", "time" (T,) s from the start, "biases": model -> {signal -> (T,)},
    "times": model -> its own (T_m,) time axis} (laws fitted on another grid, e.g. output
    error on averaged windows, keep traces of another length).
    """
    ids = [int(a.id) for a in apps]
    if opts.example_application is not None and int(opts.example_application) in ids:
        pick = ids.index(int(opts.example_application))
    else:
        usable = [i for i in range(len(ids)) if all(np.isfinite(ms.nominal[i]) for ms in studies.values())]
        if not usable:
            return {}
        pick = usable[0]
    biases, times = {}, {}
    for name, ms in studies.items():
        trace = ms.records[pick].trace
        if trace is not None and np.isfinite(ms.nominal[pick]):
            times[name] = np.asarray(trace["time"], dtype=np.float64)
            biases[name] = {k: np.asarray(v, dtype=np.float64) for k, v in trace.items() if k != "time"}
    if not times:
        return {}
    start = min(t[0] for t in times.values())
    times = {k: t - start for k, t in times.items()}
    return {"application": ids[pick], "time": next(iter(times.values())), "times": times, "biases": biases}
