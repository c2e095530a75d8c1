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

The per-cell numbers are :class:`Cell`; :func:`calibrate` runs one cell, ``
benchmarks/bench_fit_calibration.py`` prints the table.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .base import Signals, prepare
from .equation_error import EquationError
from .fit import output_error_start
from .least_squares import AlgebraicLeastSquares, OutputError

__all__ = ["Generator", "Cell", "calibrate", "robust_sd", "applications", "TWIN_NOISE", "SENSOR_NOISE"]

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

    def z(self, against: str = "target") -> np.ndarray:
        ref = self.target if against == "target" else self.truth
        with np.errstate(divide="ignore", invalid="ignore"):
            return (self.estimate - ref) / self.se

    def median_error(self) -> np.ndarray:
        """Median |relative error| against the generator's truth (k,)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.nanmedian(np.abs(self.estimate / self.truth - 1.0), axis=0)

    def sd_z(self, against: str = "target") -> np.ndarray:
        return np.array([robust_sd(col) for col in self.z(against).T])

    def coverage(self, against: str = "target") -> np.ndarray:
        """Share of 95 % intervals covering, over the applications whose z is finite (a
        missing target is no miss: :meth:`n_finite` says how many there are)."""
        z = self.z(against)
        finite = np.isfinite(z)
        with np.errstate(invalid="ignore"):
            return np.sum((np.abs(z) <= 1.959964) & finite, axis=0) / np.sum(finite, axis=0)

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
    return OutputError(law, start=start).fit(app, signals)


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
    return OutputError(law, start=start, weights=getattr(noisy, "w_", None)).fit(still, signals)


def _se(est, names) -> np.ndarray:
    cov = est.covariance_
    if cov is None:
        return np.full(len(names), np.nan)
    idx = [est.law.params.index(n) for n in names]
    return np.sqrt(np.abs(np.diag(np.asarray(cov)[np.ix_(idx, idx)])))


def calibrate(law, strategy: str, generator: Generator, seeds, progress=None, twin: bool = True) -> Cell:
    """Fit every application of the procedures of ``seeds`` and (``twin``) of their
    noise-free twins (without: the target is NaN)."""
    law = prepare(law)
    names = tuple(p for p in law.params if p not in law.fixed and p not in law.shared)
    rows = {"estimate": [], "se": [], "truth": [], "target": []}
    flagged = []
    n_fits = 0
    seeds = list(seeds)
    for seed in seeds:
        noisy = generator.generate(seed)
        quiet = applications(generator.generate(seed, TWIN_NOISE)) if twin else [None] * noisy.n_applications
        for i, (app, still) in enumerate(zip(applications(noisy), quiet)):
            n_fits += 1
            est = _fit(app, law, strategy)
            if est.status_ != "ok":
                flagged.extend(_reported_z(est, names, [float(np.asarray(noisy.params[n])[i]) for n in names]))
                continue
            target = [np.nan] * len(names)
            if still is not None:
                ref = _twin_fit(still, law, strategy, est)
                target = [ref.params_[n] if ref.status_ == "ok" else np.nan for n in names]
            rows["estimate"].append([est.params_[n] for n in names])
            rows["se"].append(_se(est, names))
            rows["truth"].append([float(np.asarray(noisy.params[n])[i]) for n in names])
            rows["target"].append(target)
        if progress:
            progress(seed)
    arrays = {k: np.array(v, dtype=np.float64).reshape(-1, len(names)) for k, v in rows.items()}
    return Cell(law.name, strategy, generator.name, names, arrays["estimate"], arrays["se"], arrays["truth"],
                arrays["target"], n_fits, len(seeds), np.array(flagged, dtype=np.float64))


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
    rows = {"estimate": [], "se": [], "truth": [], "target": []}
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
        rows["truth"].append([float(np.median(np.asarray(noisy.params[n]))) for n in names])
        rows["target"].append([ref[0].params[n] if ref else np.nan for n in names])
        if progress:
            progress(seed)
    arrays = {k: np.array(v, dtype=np.float64).reshape(-1, len(names)) for k, v in rows.items()}
    return Cell(law.name, "shared (joint output error)", generator.name, names, arrays["estimate"], arrays["se"],
                arrays["truth"], arrays["target"], n_fits, len(seeds))


def with_shared(law, names) -> object:
    """The prepared law with ``names`` declared shared (the calibration of the joint path)."""
    return dataclasses.replace(prepare(law), shared=tuple(names))
