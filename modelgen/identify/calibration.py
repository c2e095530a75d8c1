"""Simulation-based calibration of the reported standard errors.

For a law, a strategy and a generator (a procedure of the built-in generator with the law
file as the truth and per-application true parameters), fit every application of
several independently generated procedures and compare each estimate with the truth in
units of its own standard error, ``z = (estimate − truth) / se``. Calibrated standard
errors give z with a robust standard deviation near 1 and 95 % intervals
``estimate ± 1.96 se`` that cover the truth in 95 % of the applications.

Two truths are compared:

* ``truth``: the parameters the generator drew for the application;
* ``target``: the parameters the same law and strategy give on the application's
  *noise-free twin* — the same procedure generated with every white sensor noise scaled
  by :data:`TWIN_NOISE` (parameters, states, model-error process and sensor drifts
  identical), fitted with the noisy fit's output weights (output error started from the
  noisy estimate, equation error without the smoothing check, :func:`_twin_fit`). This is
  the pseudo-true value
  the estimate scatters around when the generator contains what the law does not (the
  model-error process, a drifting sensor offset): a standard error describes the random
  measurement error of one application; an offset that is constant within it cannot be
  told from a parameter, so it moves the target, not the scatter. Without model error and
  drift the two truths agree to the twin's noise.
* ``measured`` (*the truth as measured*): the application's *effective* law, the
  generator's parameters with the application's constant part of what the law does not
  contain folded in (``effective`` of :func:`calibrate`: a law's rule, which names its
  parameters and so lives with the benchmark, ``benchmarks/bench_fit_calibration.py``
  ``EFFECTIVE_LAWS``). The model-error process multiplies the law's
  coefficient by ``1 + patch`` and the COF and temperature sensors add slow drifts; a
  constant factor ``1 + m`` and offset ``d`` on the coefficient, and an offset ``c`` on
  the temperature, are for the shipped laws (up to the approximations the rules name) the
  same law with other parameters. That is the friction
  of that application as its data show it, which no fit can tell from the parameters; what
  remains between it and ``target`` is the part that varies within the application (the
  patch ramp and cycles, the drifts' slopes) and what the law cannot absorb.

Against the truth as measured, what varies within the application (the patch ramp and
cycle, the sensors' drifts within it) is an error of the estimate: random from
application to application, absorbed into the parameters, invisible in the residual.
``calibrate(..., process=True)`` also gives the standard errors that contain it, from the
generator's own description of the process (:func:`within_error_process`,
:func:`model_error_covariance`; equation error through
:func:`.noise.equation_error_meat`).

The per-cell numbers are :class:`Cell`; :func:`calibrate` runs one cell, ``
benchmarks/bench_fit_calibration.py`` prints the table.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import slow_misfit
from .base import Signals, prepare
from .equation_error import EquationError
from .fit import output_error_start
from .least_squares import AlgebraicLeastSquares, OutputError

__all__ = ["Generator", "Cell", "calibrate", "robust_sd", "applications", "application_levels", "application_means",
           "within_variant", "slow_misfit_covariance", "extra_covariance", "model_error_columns",
           "within_error_process", "walk_increment_variance",
           "model_error_covariance", "TWIN_NOISE", "SENSOR_NOISE"]

#: factor on every white sensor noise of the noise-free twin
TWIN_NOISE = 1e-3
#: the white-noise settings of ``[noise]`` (the drifts are kept in the twin)
SENSOR_NOISE = {"mu": 0.0025, "temperature": 0.3, "normal_force": 0.003, "velocity": 0.002}


@dataclass(frozen=True)
class Generator:
    """A generated procedure: law file, schedule, true parameters and what breaks the law.

    ``parameters``: name -> (nominal, scatter of ln) per application; ``noise``: ``[noise]``
    settings (others at the generator's defaults); ``model_error``: the patch process;
    ``applications``: per procedure; ``duration``: mean loaded s per application (None:
    the schedule's).
    """

    name: str
    law_file: str
    schedule: str
    parameters: dict
    noise: dict = field(default_factory=dict)
    model_error: bool = False
    applications: int = 6
    duration: float | None = None

    def procedure_text(self, noise_factor: float = 1.0) -> str:
        noise = {**SENSOR_NOISE, **self.noise}
        noise = {k: (v * noise_factor if k in SENSOR_NOISE else v) for k, v in noise.items()}
        lines = ["[procedure]", 'name = "calibration"', f'law = "{self.law_file}"', f'schedule = "{self.schedule}"',
                 "[parameters]"]
        lines += [f"{k} = {{ nominal = {v!r}, scatter = {s!r} }}" for k, (v, s) in self.parameters.items()]
        lines += ["[noise]"] + [f"{k} = {v!r}" for k, v in noise.items()]
        return "\n".join(lines) + "\n"

    def generate(self, seed: int, noise_factor: float = 1.0):
        from modelgen.data import synth

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "calibration.toml"
            path.write_text(self.procedure_text(noise_factor))
            return synth.generate(self.applications, seed=seed, procedure=path, duration=self.duration,
                                  model_error_on=self.model_error)


def applications(proc) -> list:
    """The generated procedure's measured columns as applications (ids from 1)."""
    from modelgen.data import Application

    m = proc.measured
    return [Application(id=i + 1, time=np.asarray(m["time"][i]), mu=np.asarray(m["mu"][i], dtype=np.float64),
                        temperature=np.asarray(m["temperature"][i]), normal_force=np.asarray(m["normal_force"][i]),
                        velocity=np.asarray(m["velocity"][i]), rate_hz=float(proc.plan.rate))
            for i in range(proc.n_applications)]


def application_levels(proc, twin) -> dict:
    """Per application (0-based arrays): ``m`` the constant factor of the model-error process
    on the coefficient (the least-squares ``m`` of ``mu_law (1 + patch) ~ mu_law (1 + m)``:
    ``Σ mu_law² patch / Σ mu_law²``), ``d`` the mean COF sensor offset and ``c`` the mean
    temperature sensor offset (both from the noise-free twin ``twin``: its measured minus its
    true columns, sensor noise × :data:`TWIN_NOISE`; the drifts have their own random stream,
    so they are the noisy procedure's), and ``m_within`` the standard deviation of the patch
    within the application (what no constant folds in)."""
    n = proc.n_applications
    out = {k: np.zeros(n) for k in ("m", "d", "c", "m_within")}
    for i in range(n):
        law_mu = np.asarray(proc.truth["mu_law"][i], dtype=np.float64)
        patch = np.asarray(proc.truth["patch"][i], dtype=np.float64)
        out["m"][i] = np.sum(law_mu ** 2 * patch) / np.sum(law_mu ** 2)
        out["m_within"][i] = np.std(patch)
        out["d"][i] = np.mean(np.asarray(twin.measured["mu"][i]) - np.asarray(twin.truth["mu"][i]))
        out["c"][i] = np.mean(np.asarray(twin.measured["temperature"][i]) - np.asarray(twin.truth["temperature"][i]))
    return out


def robust_sd(z: np.ndarray) -> float:
    """1.4826 × median absolute deviation from the median (the SD for normal z)."""
    z = np.asarray(z, dtype=np.float64)
    z = z[np.isfinite(z)]
    return float(1.4826 * np.median(np.abs(z - np.median(z)))) if z.size else float("nan")


def robust_sd_tolerance(n: int, k: float = 3.0) -> float:
    """``k`` standard errors of :func:`robust_sd` for ``n`` normal z (its asymptotic relative
    standard error is 1.166/√n: the MAD's efficiency is 37 %)."""
    return k * 1.166 / math.sqrt(max(n, 1))


def coverage_tolerance(n: int, level: float = 0.95, k: float = 3.0) -> float:
    """``k`` binomial standard errors of an interval's coverage over ``n`` applications."""
    return k * math.sqrt(level * (1.0 - level) / max(n, 1))


@dataclass
class Cell:
    """Calibration of one law × strategy × generator.

    ``names``: the free parameters; ``estimate``, ``se``, ``truth``, ``target``: (n, k)
    over the ok applications of every procedure; ``n_fits``: applications fitted;
    ``n_procedures``.
    """

    law: str
    strategy: str
    generator: str
    names: tuple
    estimate: np.ndarray
    se: np.ndarray
    truth: np.ndarray
    target: np.ndarray
    n_fits: int
    n_procedures: int
    #: z against the truth of the parameters that applications *not* ok still report (finite
    #: value and standard error; partial pooling keeps them): (n_values,), pooled over parameters
    flagged_z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: the truth as measured (``effective`` of :func:`calibrate`), (n, k); NaN without a rule or
    #: there is no twin
    measured: np.ndarray | None = None
    #: per ok application: its constant factor m, COF offset d, temperature offset c and the
    #: patch's standard deviation within it, (n, 4)
    levels: np.ndarray | None = None
    #: ``decompose``: per variant of the twin (:data:`WITHIN_VARIANTS`), |fit − measured| / se, (n, k)
    gaps: dict = field(default_factory=dict)
    #: ``slow_basis``: the standard errors with the residual's slow structure as an error
    #: (:func:`slow_misfit_covariance`), (n, k)
    se_slow: np.ndarray | None = None
    #: the fits' reported 95 % intervals (``ApplicationFit.intervals``, :mod:`.intervals`), (n, k)
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    #: ``process``: the standard errors with the generator's within-application error
    #: (:func:`model_error_covariance`), (n, k)
    se_process: np.ndarray | None = None
    #: the standard errors the fit driver reports: each fit's covariance with its procedure's
    #: slow misfit, estimated from the procedure's own fits (:mod:`.slow_misfit`), (n, k)
    se_estimated: np.ndarray | None = None
    #: ``ramp``: the same with the ramp's own variance (a candidate, ``slow_misfit.pool(...,
    #: ramp=True)``), (n, k)
    se_ramp: np.ndarray | None = None

    def reference(self, against: str = "target") -> np.ndarray:
        if against == "measured":
            return self.measured if self.measured is not None else np.full_like(self.truth, np.nan)
        return self.target if against == "target" else self.truth

    def z(self, against: str = "target", slow: bool = False, process: bool = False,
          estimated: bool = False, ramp: bool = False) -> np.ndarray:
        ref = self.reference(against)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (self.estimate - ref) / self.chosen_se(slow, process, estimated, ramp)

    def chosen_se(self, slow: bool = False, process: bool = False, estimated: bool = False,
                  ramp: bool = False) -> np.ndarray:
        """The standard errors a flag names (none: the fits' own)."""
        for flag, se in ((slow, self.se_slow), (process, self.se_process), (estimated, self.se_estimated),
                         (ramp, self.se_ramp)):
            if flag:
                return se
        return self.se

    def median_error(self, against: str = "truth") -> np.ndarray:
        """Median |relative error| against the generator's truth (or ``against``) (k,)."""
        ref = self.reference(against)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.nanmedian(np.abs(self.estimate / ref - 1.0), axis=0)

    def gap(self, a: str = "target", b: str = "measured") -> np.ndarray:
        """Median |a − b| in standard errors of the estimate, per parameter (k,): how far
        the pseudo-true value lies from the truth as measured (what varies within an
        application and what the effective law does not absorb)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            g = np.abs(self.reference(a) - self.reference(b)) / self.se
        return np.array([np.nanmedian(col) if np.any(np.isfinite(col)) else np.nan for col in g.T])

    def sd_z(self, against: str = "target", slow: bool = False, process: bool = False,
             estimated: bool = False, ramp: bool = False) -> np.ndarray:
        return np.array([robust_sd(col) for col in self.z(against, slow, process, estimated, ramp).T])

    def coverage(self, against: str = "target", slow: bool = False, symmetric: bool = False,
                 process: bool = False, estimated: bool = False, ramp: bool = False) -> np.ndarray:
        """Share of 95 % intervals covering, over the applications whose z is finite (a
        missing target is no miss: :meth:`n_finite` says how many there are): the fits'
        reported intervals (:attr:`lo`, :attr:`hi`; a NaN interval is a miss), or
        ``estimate ± 1.96 se`` (``symmetric``, ``slow``, ``process``, ``estimated``, ``ramp``, or a
        cell without intervals)."""
        z = self.z(against, slow, process, estimated, ramp)
        finite = np.isfinite(z)
        with np.errstate(invalid="ignore"):
            if symmetric or slow or process or estimated or ramp or self.lo is None:
                inside = np.abs(z) <= 1.959964
            else:
                ref = self.reference(against)
                inside = (self.lo <= ref) & (ref <= self.hi)
            return np.sum(inside & finite, axis=0) / np.sum(finite, axis=0)

    def n_finite(self, against: str = "target") -> int:
        """Applications whose z is finite for every parameter."""
        return int(np.count_nonzero(np.all(np.isfinite(self.z(against)), axis=1)))

    @property
    def n(self) -> int:
        return int(self.estimate.shape[0])


def _fit(app, law, strategy: str, signals=None):
    """The estimator of ``strategy`` (output error started from equation error where that is
    possible, as :func:`.fit.estimate` does)."""
    signals = signals or Signals(app)
    if strategy == "equation-error":
        return EquationError(law).fit(app, signals)
    if strategy == "algebraic":
        return AlgebraicLeastSquares(law).fit(app, signals)
    start = None
    if law.library is not None and set(law.measured_states) == set(law.states):
        start = output_error_start(EquationError(law).fit(app, signals))
    return _output_error(law, strategy, start).fit(app, signals)


#: strategy prefix of output error with a level trend of degree N per output
#: (``output-error-trendN``, or per output ``output-error-trendmu=6,T_p=1``:
#: :class:`.trend.TrendOutputError`); a suffix ``+offset`` adds the constant (a sensor
#: offset) of every output with a trend, ``+offset=mu`` (``:``-separated outputs, each with a
#: trend) only those outputs'
TREND = "output-error-trend"


def _trend_degrees(text: str):
    if "=" not in text:
        return int(text)
    return {k: int(v) for k, v in (part.split("=") for part in text.split(","))}


def _output_error(law, strategy: str, start, weights=None):
    if strategy.startswith(TREND):
        from .trend import TrendOutputError

        text, sep, offsets = strategy[len(TREND):].partition("+offset")
        constant = () if not sep else (True if not offsets else offsets.lstrip("=").split(":"))
        return TrendOutputError(law, start=start, weights=weights, degree=_trend_degrees(text), constant=constant)
    return OutputError(law, start=start, weights=weights)


class _TwinEquationError(EquationError):
    """Equation error on a noise-free twin: the same regression, without the smoothing
    check. That check rejects a fit whose ``raw - smoothed`` residual is structured; on a
    twin without sensor noise it is nothing but the smoothing's own bias, structured by
    construction, so every twin would be rejected and the target lost. The twin's estimate
    (that bias included) is the pseudo-true value the noisy estimate scatters around."""

    def _smoothing_residual(self, signals, values, observed, raw, blocked, reasons):
        return blocked, reasons


def _twin_fit(still, law, strategy: str, noisy):
    """The same strategy on the noise-free twin ``still`` of the application ``noisy`` was
    fitted on: equation error without the smoothing check (:class:`_TwinEquationError`);
    output error with the noisy fit's output weights, started from its estimate (the
    pseudo-true minimum next to it: an equation-error start on the twin is rejected, and the
    law's defaults can lead to another local minimum, as far from the truth as 3 orders of
    magnitude in the Ostermeyer alpha); algebraic least squares as it is."""
    signals = Signals(still)
    if strategy == "equation-error":
        return _TwinEquationError(law).fit(still, signals)
    if strategy == "algebraic":
        return AlgebraicLeastSquares(law).fit(still, signals)
    start = {k: v for k, v in noisy.params_.items() if np.isfinite(v)}
    est = _output_error(law, strategy, start, getattr(noisy, "w_", None))
    est.check_inputs = False        # the twin's estimate is the noisy fit's target, not a result
    return est.fit(still, signals)


def _se(est, names) -> np.ndarray:
    cov = est.covariance_
    if cov is None:
        return np.full(len(names), np.nan)
    idx = [est.law.params.index(n) for n in names]
    return np.sqrt(np.abs(np.diag(np.asarray(cov)[np.ix_(idx, idx)])))


def calibrate(law, strategy: str, generator: Generator, seeds, progress=None, twin: bool = True,
              decompose: bool = False, slow_basis: int = 0, effective=None, measured_fit: bool = False,
              process: bool = False, ramp: bool = False, spectrum: str = slow_misfit.SPECTRUM) -> Cell:
    """Fit every application of the procedures of ``seeds`` and (``twin``) of their
    noise-free twins (without: the target and the truth as measured are NaN).

    ``effective(law_name, truth, m, d, c, means)``: the truth as measured — the law's
    parameters with a constant factor ``1 + m`` and offset ``d`` on its coefficient and an
    offset ``c`` on the temperature folded in (name -> value), None for a law without a
    rule; ``means``: :func:`application_means`. Without it the truth as measured is NaN.

    ``measured_fit``: the truth as measured is the law's output-error fit to the twin with
    every part at its constant level (:func:`_measured_fit`), started from the rule's
    values — exact where the rule folds to first order only.

    ``decompose``: also fit the twin's variants of :data:`WITHIN_VARIANTS` (how far each
    part of the within-application variation moves the fit from the truth as measured);
    ``slow_basis`` > 0: also the standard errors of :func:`slow_misfit_covariance` with
    that many Legendre polynomials (output error only); ``process``: also the standard errors
    with the generator's within-application error (:func:`model_error_covariance`, output
    error only); ``ramp``: also the product's standard errors with the ramp's own variance
    (a candidate: ``slow_misfit.pool(..., ramp=True)``); ``spectrum``: the product's slow
    misfit model (``slow_misfit.pool(..., spectrum=...)``; default the fits')."""
    law = prepare(law)
    names = tuple(p for p in law.params if p not in law.fixed and p not in law.shared)
    rows = {k: [] for k in _ROWS}
    gaps = {k: [] for k in WITHIN_VARIANTS} if decompose and twin else {}
    flagged = []
    n_fits = 0
    seeds = list(seeds)
    for seed in seeds:
        noisy = generator.generate(seed)
        twin_proc = generator.generate(seed, TWIN_NOISE) if twin else None
        quiet = applications(twin_proc) if twin else [None] * noisy.n_applications
        context = (noisy, twin_proc, application_levels(noisy, twin_proc) if twin else None)
        mine = []
        for i, (app, still) in enumerate(zip(applications(noisy), quiet)):
            n_fits += 1
            est = _fit(app, law, strategy)
            if est.status_ != "ok":
                flagged.extend(_reported_z(est, names, [float(np.asarray(noisy.params[n])[i]) for n in names]))
                continue
            mine.append((est.covariance_, slow_misfit.statistics(est)))
            _append(rows, gaps, *_application_row(est, law, strategy, names, context, i, still, slow_basis,
                                                  list(gaps), effective, measured_fit, process))
        rows["se_estimated"].extend(_estimated_se(mine, law, names, spectrum=spectrum))
        nan = [[np.nan] * len(names)] * len(mine)
        rows["se_ramp"].extend(_estimated_se(mine, law, names, ramp=True) if ramp else nan)
        if progress:
            progress(seed)
    arrays = _arrays(rows, len(names), {"se_slow": slow_basis, "se_process": process, "se_ramp": ramp})
    return Cell(law.name, strategy, generator.name, names, arrays["estimate"], arrays["se"], arrays["truth"],
                arrays["target"], n_fits, len(seeds), np.array(flagged, dtype=np.float64), arrays["measured"],
                arrays["levels"], {k: np.array(v, dtype=np.float64).reshape(-1, len(names)) for k, v in gaps.items()},
                arrays["se_slow"], arrays["lo"], arrays["hi"], arrays["se_process"], arrays["se_estimated"],
                arrays["se_ramp"])


def _estimated_se(fits: list, law, names, ramp: bool = False, spectrum: str = slow_misfit.SPECTRUM) -> list:
    """The standard errors of ``names`` the fit driver reports for one procedure's ``ok`` fits
    ``(covariance, slow-misfit statistics)``: each covariance with the procedure's estimated
    slow misfit added (:func:`.slow_misfit.pool`, :func:`.slow_misfit.added_covariance`;
    equation error, without statistics, keeps its own); ``ramp``: the pool's candidate with
    the ramp's own variance; ``spectrum``: :func:`.slow_misfit.pool`'s."""
    variances = slow_misfit.pool([s for _, s in fits], ramp=ramp, spectrum=spectrum)
    idx = [law.params.index(n) for n in names]
    out = []
    for cov, stat in fits:
        cov = np.asarray(cov, dtype=np.float64)
        if stat is not None and variances:
            cov = cov + slow_misfit.added_covariance(stat, variances, list(law.params))
        out.append(np.sqrt(np.abs(np.diag(cov)[idx])).tolist())
    return out


def _arrays(rows: dict, k: int, optional: dict) -> dict:
    """The rows of :func:`calibrate` as arrays (n, k) (``levels`` (n, 4)); the ``optional``
    ones (name -> asked for) None where not asked for."""
    out = {name: np.array(v, dtype=np.float64).reshape(-1, 4 if name == "levels" else k) for name, v in rows.items()}
    return {name: (None if not optional.get(name, True) else v) for name, v in out.items()}


_ROWS = ("estimate", "se", "truth", "target", "measured", "levels", "se_slow", "lo", "hi", "se_process",
         "se_estimated", "se_ramp")


def _append(rows: dict, gaps: dict, row: dict, gap: dict) -> None:
    for k, v in row.items():
        rows[k].append(v)
    for k, v in gap.items():
        gaps[k].append(v)


def _application_row(est, law, strategy, names, context, i, still, slow_basis, variants,
                     effective, measured_fit=False, process=False) -> tuple[dict, dict]:
    """One ok application's row of :func:`calibrate` (``_ROWS``) and its ``variants``' gaps;
    ``context``: (noisy procedure, twin procedure or None, application levels or None)."""
    noisy, twin_proc, levels = context
    nan = [np.nan] * len(names)
    target = nan
    if still is not None:
        ref = _twin_fit(still, law, strategy, est)
        target = [ref.params_[n] if ref.status_ == "ok" else np.nan for n in names]
    truth = {n: float(np.asarray(v)[i]) for n, v in noisy.params.items()}
    se = _se(est, names)
    measured = _measured_row(effective, law.name, truth, levels, i, noisy, names)
    if measured_fit and still is not None and levels is not None and np.all(np.isfinite(measured)):
        measured = _measured_fit(law, names, measured, within_variant("constant", still, twin_proc, levels, i), est)
    limits = est.intervals()
    row = {"estimate": [est.params_[n] for n in names], "se": se, "truth": [truth[n] for n in names],
           "lo": [limits[n][0] for n in names], "hi": [limits[n][1] for n in names],
           "target": target, "measured": measured,
           "levels": [levels[k][i] for k in ("m", "d", "c", "m_within")] if levels else [np.nan] * 4,
           "se_slow": _slow_se(est, names, slow_basis) if slow_basis else nan,
           "se_process": _process_se(est, names, noisy, i) if process else nan}
    gaps = {}
    for variant in variants:
        ref = _twin_fit(within_variant(variant, still, twin_proc, levels, i), law, strategy, est)
        fitted = np.array([ref.params_[n] if ref.status_ == "ok" else np.nan for n in names])
        with np.errstate(divide="ignore", invalid="ignore"):
            gaps[variant] = np.abs(fitted - np.array(measured)) / se
    return row, gaps


#: variants of an application's noise-free twin, each keeping one part of what the law does
#: not contain as it varies within the application and the rest at its constant level (m,
#: d, c of :func:`application_levels`); a fit of each against the truth as measured says
#: what that part does to the parameters
WITHIN_VARIANTS = {
    "constant": "patch, COF offset and temperature offset at their constant levels (the effective law's exactness)",
    "patch": "the patch process as generated (its ramp between the memory levels and its cycles)",
    "cof drift": "the COF sensor drift as generated (its slope within the application)",
    "temperature drift": "the temperature sensor drift as generated (its slope within the application)",
}


def within_variant(variant: str, still, twin, levels, i: int):
    """The twin application ``still`` (of procedure ``twin``)
    with its COF and temperature rebuilt from the truth: every part at its constant level
    except the one ``variant`` names (:data:`WITHIN_VARIANTS`), without sensor noise (the
    drifts as the twin's measured minus true columns, its noise × :data:`TWIN_NOISE` in them)."""
    law_mu = np.asarray(twin.truth["mu_law"][i], dtype=np.float64)
    true_mu = np.asarray(twin.truth["mu"][i], dtype=np.float64)
    true_t = np.asarray(twin.truth["temperature"][i], dtype=np.float64)
    cof = np.asarray(twin.measured["mu"][i]) - true_mu                               # drift + twin noise
    temp = np.asarray(twin.measured["temperature"][i]) - true_t
    m, d, c = levels["m"][i], levels["d"][i], levels["c"][i]
    mu = (true_mu if variant == "patch" else law_mu * (1.0 + m)) + (cof if variant == "cof drift" else d)
    temperature = true_t + (temp if variant == "temperature drift" else c)
    return dataclasses.replace(still, mu=mu, temperature=temperature)


def extra_covariance(est, B: np.ndarray, variances) -> np.ndarray:
    """The covariance (of the fit's unknowns, its transformed parameters first) that an
    error ``B c`` in the fit's residual rows adds, ``c`` independent coefficients of
    ``variances`` (q,): the sandwich of :func:`.covariance.sandwich` with the meat
    ``JᵀB diag(variances) BᵀJ`` (the same pseudo-inverse as the fit's own covariance).
    ``B`` (m, q): the error's columns, weighted like the residual rows."""
    from .covariance import sandwich

    sol = est.solution_
    J = np.asarray(sol.J, dtype=np.float64)
    JB = J.T @ np.asarray(B, dtype=np.float64)
    meat = (JB * np.asarray(variances, dtype=np.float64)[None, :]) @ JB.T
    return sandwich(J, np.asarray(sol.r, dtype=np.float64), rcond=est.options.rcond, meat=meat)[0]


def slow_misfit_covariance(est, basis: int) -> np.ndarray | None:
    """Candidate (not used by the fits): the covariance of an output-error fit's free
    unknowns (its transformed parameters) with the residual's *slow* structure counted as a
    random error — per output, ``basis`` Legendre polynomials of degree 1 … ``basis`` over
    the application with independent coefficients of one variance ``s²``, estimated by the
    method of moments from the residual's components on them, which the fit's own Jacobian
    has not absorbed (``u = Bᵀr``, ``E uᵀu = σ² tr G + s² tr G²``, ``G = Bᵀ(I − P)B``, σ²
    the white level from the residual's first differences). Adds ``s² H⁺ JᵀB BᵀJ H⁺`` to the
    fit's covariance (:func:`extra_covariance`). None where the fit has no residual layout."""
    from .trend import trend_basis

    sol = getattr(est, "solution_", None)
    present = getattr(est, "present_", None)
    if sol is None or present is None:
        return None
    J, r = np.asarray(sol.J, dtype=np.float64), np.asarray(sol.r, dtype=np.float64)
    n_out = len(est.law.outputs)
    P = trend_basis(r.size // n_out, basis) * present[:, None]
    Hp = np.linalg.pinv(J.T @ J)
    columns, variances = [], []
    for o in range(n_out):
        B = np.zeros((r.size, basis))
        B[o::n_out] = P
        G = B.T @ (B - J @ (Hp @ (J.T @ B)))
        u = B.T @ r
        diff = np.diff(r[o::n_out][present])
        white = (1.4826 * np.median(np.abs(diff - np.median(diff)))) ** 2 / 2.0
        columns.append(B)
        variances.append(np.full(basis, max(0.0, (u @ u - white * np.trace(G)) / np.trace(G @ G))))
    return extra_covariance(est, np.hstack(columns), np.concatenate(variances))


#: period nodes over which the patch cycle's covariance is averaged (its period is uniform
#: between ``cycle_period_min`` and ``cycle_period_max``)
CYCLE_PERIODS = 16


def _weighted_centre(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``x`` less its ``w``-weighted mean (the part a constant level does not fold in)."""
    return x - (w @ x) / max(float(np.sum(w)), 1e-300)


@functools.lru_cache(maxsize=32)
def walk_increment_variance(nodes: int, draws: int = 100_000) -> np.ndarray:
    """``E[ξ_j² / S²]`` (nodes − 1,) for the generator's COF drift: a random walk of
    ``nodes`` values ``w = cumsum(ξ)``, ξ standard normal, scaled to the standard deviation
    ``S`` over its values (``modelgen.data.synth``), so its j-th increment has variance
    ``mu_drift² E[ξ_j²/S²]`` — above ``mu_drift² / E[S²]`` = ``6N/(N² − 1)`` (the scaling
    divides by a small S as often as by a large one: N = 7, 1.20–1.31 against 0.875), the
    first and last increments most. A Monte Carlo of that construction (seeded, ``draws``;
    relative standard error about 0.4 %)."""
    rng = np.random.default_rng(nodes)
    xi = rng.standard_normal((draws, nodes))
    s2 = np.cumsum(xi, axis=1).var(axis=1)
    return np.mean(xi[:, 1:] ** 2 / s2[:, None], axis=0)


def within_error_process(proc, i: int, samples: np.ndarray, mu: np.ndarray, count=None) -> dict:
    """The generator's *within-application* error of application ``i`` (0-based) of procedure
    ``proc`` on its samples ``samples`` (sample indices, may be fractional: a grid's nodes),
    as ``column -> (values (len(samples), q), variances (q,))``: the measured column
    ``"mu"`` or ``"temperature"`` carries ``values @ c``, c independent of those variances.
    ``mu``: the coefficient at the samples (the error is relative to it); ``count``: each
    sample's weight in the application's means (a grid node's window size; None: 1).

    What the truth as measured (:func:`application_levels`) does not fold in, each centred
    on the level that is folded in:

    * the patch memory's ramp ``μ (m₁ − m₀) (s − s̄)``, s the fraction of the application,
      s̄ its μ²-weighted mean; ``m₁ − m₀`` the increment of the AR(1) memory, variance
      ``2 σ² (1 − ρ)``;
    * the patch cycle ``μ a sin(2π t/P + φ)``, φ uniform, P uniform over
      [``cycle_period_min``, ``cycle_period_max``] (averaged over :data:`CYCLE_PERIODS`
      nodes), ``a = cycle_amplitude · U(0.5, 1.5) · (mean power / patch_power)^exponent``:
      a sine and a cosine column per period node, each of variance ``E a² / 2 / nodes``;
    * the COF sensor's random walk within the application: its slope over the procedure's
      node spacing, increment variance ``mu_drift²`` times :func:`walk_increment_variance`
      (the walk of N = n + 1 nodes is scaled to that standard deviation), centred on the
      mean offset;
    * the temperature sensor's drift ``temperature_drift · t / total time`` within the
      application: *systematic*, one column of variance 1 — its known size counted as an
      error of either sign."""
    spec, plan = proc.spec, proc.plan
    samples = np.asarray(samples, dtype=np.float64)
    count = np.ones(samples.size) if count is None else np.asarray(count, dtype=np.float64)
    t_rel = samples * plan.dt                                    # s from the application's start
    t_abs = float(np.asarray(proc.measured["time"][i])[0]) + t_rel
    total = float(plan.t_start[-1] + plan.n_samples[-1] * plan.dt)
    me, noise = spec.model_error, spec.noise
    cols, variances = [], []
    if proc.model_error:
        w = count * mu * mu
        cols.append(mu * _weighted_centre(samples / plan.n_samples[i], w))
        variances.append(2.0 * me.memory_sigma ** 2 * (1.0 - me.memory_correlation))
        power = float(np.asarray(proc.per_application["mean_power"])[i])
        a2 = me.cycle_amplitude ** 2 * 13.0 / 12.0 * (power / me.patch_power) ** (2.0 * me.patch_power_exponent)
        for period in np.linspace(me.cycle_period_min, me.cycle_period_max, CYCLE_PERIODS):
            for f in (np.sin, np.cos):
                cols.append(mu * _weighted_centre(f(2.0 * np.pi * t_rel / period), w))
                variances.append(a2 / 2.0 / CYCLE_PERIODS)
    cols.append(_weighted_centre(t_abs * plan.n / total, count))
    variances.append(noise.mu_drift ** 2 * walk_increment_variance(plan.n + 1)[min(i, plan.n - 1)])
    temperature = _weighted_centre(noise.temperature_drift * t_abs / total, count)
    return {"mu": (np.stack(cols, axis=1), np.asarray(variances)),
            "temperature": (temperature[:, None], np.ones(1))}


def model_error_columns(est, proc, i: int):
    """The generator's within-application error (:func:`within_error_process`) in the
    residual rows of the least-squares fit ``est`` (output error, algebraic least squares)
    of application ``i`` (0-based) of procedure ``proc``, as columns ``B`` (m, q) with
    independent coefficients of ``variances`` (q,) (:func:`extra_covariance`), or None (no
    residual layout). μ is the fit's target (output error: the window means of the
    measured COF on the grid's nodes; algebraic: the measured COF at every sample); every
    column is weighted like the residual rows (``W_``)."""
    if getattr(est, "solution_", None) is None or getattr(est, "W_", None) is None:
        return None
    m = est.solution_.r.size
    grid = getattr(est, "grid_", None)
    if grid is None:                    # algebraic least squares: the coefficient at every sample
        where, samples, count, y = {"mu": 0}, np.arange(est.W_.shape[1]), est.W_[0] > 0, np.atleast_2d(est.y_)
    else:
        where = {est.law.column(name): o for o, name in enumerate(est.law.outputs)}
        samples, count, y = grid.time, np.maximum(grid.hi - grid.lo, 0), est.y_
    if "mu" not in where and "temperature" not in where:
        return None
    mu = y[where["mu"]] if "mu" in where else np.ones(samples.size)
    process = within_error_process(proc, i, samples, mu, count)
    cols, variances = [], []
    for column, o in where.items():
        if column not in process:
            continue
        values, v = process[column]
        B = np.zeros((m, values.shape[1]))
        B[o::est.W_.shape[0]] = est.W_[o][:, None] * values
        cols.append(B)
        variances.append(v)
    return np.hstack(cols), np.concatenate(variances)


def model_error_covariance(est, proc, i: int) -> np.ndarray | None:
    """The covariance of the least-squares fit's unknowns (transformed parameters first) with
    the generator's within-application error counted (:func:`model_error_columns`): the
    fit's own sandwich (:func:`.covariance.sandwich`, its noise meat) on the residual
    *cleaned* of that error's component — the part of ``r`` on the columns the Jacobian has
    not absorbed, which the noise meat would otherwise take for coloured sensor noise
    (the patch cycle shows in the Ostermeyer residual) — plus the covariance the error adds
    (:func:`extra_covariance`). None without a residual layout."""
    from .covariance import sandwich

    columns = model_error_columns(est, proc, i)
    if columns is None:
        return None
    B, variances = columns
    sol = est.solution_
    J, r = np.asarray(sol.J, dtype=np.float64), np.asarray(sol.r, dtype=np.float64)
    Q, _ = np.linalg.qr(J)
    left = B - Q @ (Q.T @ B)                                # the columns J has not absorbed
    c, *_ = np.linalg.lstsq(left, r, rcond=None)
    clean = r - left @ c
    noise = est._noise_layout(clean)
    cov = sandwich(J, clean, est._time_index(clean), est.options.rcond, noise=noise)[0]
    return cov + extra_covariance(est, B, variances)


def _equation_error_process_se(est, names, proc, i: int) -> list:
    """Standard errors of ``names`` of the equation-error fit ``est`` with the generator's
    within-application error (:func:`within_error_process` on the application's samples, μ
    the measured COF) in its meat: the same fit again with ``model_error`` set
    (:func:`.noise.equation_error_meat`). NaN where the samples are not the generator's."""
    signals = est.signals_
    mu = signals.raw("mu")
    if mu.size != proc.plan.n_samples[i]:
        return [np.nan] * len(names)
    process = within_error_process(proc, i, np.arange(mu.size), mu)
    law = est.law
    again = EquationError(law)
    again.model_error = {v: process[law.column(v)] for v in law.library.variables if law.column(v) in process}
    return _se(again.fit(signals.app, signals), names)


def _process_se(est, names, proc, i: int) -> list:
    """Standard errors of ``names`` with the generator's within-application error: from
    :func:`model_error_covariance` for output error and algebraic least squares,
    :func:`_equation_error_process_se` for equation error."""
    if est.covariance_ is None:
        return [np.nan] * len(names)
    if isinstance(est, EquationError):
        return _equation_error_process_se(est, names, proc, i)
    cov = model_error_covariance(est, proc, i)
    if cov is None:
        return [np.nan] * len(names)
    free = list(est.transform_.names)
    k = len(free)
    factor = est.transform_.jacobian_factor(est.solution_.theta[:k])
    cov = cov[:k, :k] * factor[:, None] * factor[None, :]
    return [float(np.sqrt(abs(cov[free.index(n), free.index(n)]))) for n in names]


def _extra_se(est, names, extra) -> list:
    """Standard errors of ``names`` with the covariance ``extra`` of the fit's unknowns
    (:func:`extra_covariance`) added (NaN without)."""
    if extra is None or est.covariance_ is None:
        return [np.nan] * len(names)
    free = list(est.transform_.names)
    k = len(free)
    factor = est.transform_.jacobian_factor(est.solution_.theta[:k])
    extra = extra[:k, :k] * factor[:, None] * factor[None, :]
    cov = np.asarray(est.covariance_)
    out = []
    for n in names:
        i, j = est.law.params.index(n), free.index(n)
        out.append(float(np.sqrt(abs(cov[i, i]) + extra[j, j])))
    return out


def _slow_se(est, names, basis: int) -> list:
    """Standard errors of ``names`` with :func:`slow_misfit_covariance` added (NaN without)."""
    return _extra_se(est, names, slow_misfit_covariance(est, basis) if est.covariance_ is not None else None)


def application_means(proc, i: int) -> dict:
    """Application ``i``'s (0-based) mean true coefficient ``mu_mean`` (the patch in it) and
    mean true temperature ``T_mean``: where a rule folds an offset in to first order."""
    return {"mu_mean": float(np.mean(np.asarray(proc.truth["mu"][i]))),
            "T_mean": float(np.mean(np.asarray(proc.truth["temperature"][i])))}


def _measured_fit(law, names, rule: list, constant, noisy) -> list:
    """The truth as measured by fit: plain output error (the noisy fit's output weights) on
    ``constant`` — the noise-free twin with the model error and the sensor offsets at their
    constant levels (:func:`within_variant` ``"constant"``), a deterministic function of the
    generator's parameters and the application's constant levels — started from the
    ``rule``'s values of ``names``: the law that describes the application's friction as
    its sensors show it best, where a rule (the Ostermeyer COF offset) folds only to first
    order. NaN where that fit is not ok."""
    start = {**{n: v for n, v in noisy.params_.items() if np.isfinite(v)}, **dict(zip(names, rule))}
    ref = OutputError(law, start=start, weights=getattr(noisy, "w_", None))
    ref.check_inputs = False        # a noise-free twin: its estimate is a target, not a result
    ref = ref.fit(constant, Signals(constant))
    return [ref.params_[n] if ref.status_ == "ok" else np.nan for n in names]


def _measured_row(effective, law_name, truth, levels, i, proc, names) -> list:
    """The truth as measured of application ``i`` for ``names`` (NaN without twin or rule)."""
    if levels is None or effective is None:
        return [np.nan] * len(names)
    p = effective(law_name, truth, levels["m"][i], levels["d"][i], levels["c"][i], application_means(proc, i))
    return [np.nan] * len(names) if p is None else [p[n] for n in names]


def _reported_z(est, names, truth) -> list:
    """z against the truth of the parameters a fit that is not ok still reports."""
    se = _se(est, names)
    value = np.array([est.params_.get(n, np.nan) for n in names], dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (value - np.asarray(truth)) / se
    return z[np.isfinite(z)].tolist()


def calibrate_shared(law, generator: Generator, seeds, progress=None) -> Cell:
    """Calibration of the shared parameters' standard errors (``se_shared_<p>``): one joint
    fit per procedure; the truth is the generator's value (no scatter), the target the joint
    fit of the noise-free twin."""
    from .fit import fit_procedure

    law = prepare(law)
    names = tuple(law.shared)
    rows = {"estimate": [], "se": [], "truth": [], "target": [], "lo": [], "hi": []}
    seeds = list(seeds)
    n_fits = 0
    for seed in seeds:
        noisy, twin = generator.generate(seed), generator.generate(seed, TWIN_NOISE)
        fits = fit_procedure(applications(noisy), law)
        quiet = fit_procedure(applications(twin), law)
        n_fits += len(fits)
        joint = [f for f in fits if f.status == "ok" and "shared" in f.diagnostics]
        ref = [f for f in quiet if f.status == "ok" and "shared" in f.diagnostics]
        if not joint:
            continue
        rows["estimate"].append([joint[0].params[n] for n in names])
        rows["se"].append([joint[0].diagnostics[f"se_shared_{n}"] for n in names])
        rows["lo"].append([joint[0].intervals[n][0] for n in names])
        rows["hi"].append([joint[0].intervals[n][1] for n in names])
        rows["truth"].append([float(np.median(np.asarray(noisy.params[n]))) for n in names])
        rows["target"].append([ref[0].params[n] if ref else np.nan for n in names])
        if progress:
            progress(seed)
    arrays = {k: np.array(v, dtype=np.float64).reshape(-1, len(names)) for k, v in rows.items()}
    return Cell(law.name, "shared (joint output error)", generator.name, names, arrays["estimate"], arrays["se"],
                arrays["truth"], arrays["target"], n_fits, len(seeds), lo=arrays["lo"], hi=arrays["hi"])


def with_shared(law, names) -> object:
    """The prepared law with ``names`` declared shared (the calibration of the joint path)."""
    return dataclasses.replace(prepare(law), shared=tuple(names))
