"""The stability step of the uncertainty study for a matrix (FE) model.

The study (:mod:`modelgen.uq.study`) hands this step the friction-law parameters of every
usable application and band grid point, in model units; the step returns max Re λ per
set and keeps what the report needs. What enters a set:

* the **friction law** at that application and grid point: its parameters (aleatory from
  application to application, epistemic along the band); the law's coefficient enters the
  structure where the mechanics file's assembly uses it (for M0: ``mu/mu_ref`` scales the
  whole friction term, KR and the friction damping DR*Omega_ref/Omega; the file's
  ``[analysis] assumptions`` say what that assumes, and the report shows them beside the
  numbers; ``[analysis] sensitivity`` re-evaluates P(stable) at other values of an assumed
  parameter such as ``mu_ref``);
* the **operating parameters** of the mechanics: each one either fixed (its default, the
  composed file's ``[defaults]``, or ``modelgen run --set NAME=VALUE``) or an **aleatory
  range** (``[analysis] ranges`` in the mechanics file, or ``--range NAME=LO:HI``): every
  application is evaluated at its own value, drawn uniformly from the range (stratified:
  the applications take one value from each of n equal slices, in a seeded random
  order), shared by its whole band grid. P(stable) is then the probability that an
  application of the procedure at a speed from the range leaves the brake stable, and
  the bootstrap over applications covers the speed draws as well.

Evaluation (:class:`FEStudyOptions` ``solver``):

* ``"reduced"`` (default): one POD-reduced evaluator (:mod:`modelgen.fe.reduce`) built over
  the box the study needs: snapshots at the low end, the middle and the high end of every
  ranged parameter, crossed with the study's sets of smallest, middle and largest
  operating coefficient (evenly spaced in its value), then compressed
  (:meth:`~modelgen.fe.reduce.ReducedEvaluator.compressed`) over a finer such grid of
  sets. Its error is measured against full solves at held-back study sets (those nearest
  the stability boundary, and the one farthest from every snapshot):
  the relative eigenvalue error, both verdicts and the max-Re difference, and the number
  of sets whose reduced max Re lies closer to 0 than that difference (their verdict is
  not certain). All of it goes into ``summary.json`` and the report.
* ``"full"``: the full CEA per set, spread over the study's executor (processes or Dask).
  A set whose region cover stays incomplete fails its application, with the reason.

The report also gets a stability map (max Re over the first ranged parameter × the
operating coefficient, over the range the data span) and the unstable modes of the
nominal sets, grouped by frequency, with their growth rates.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..runtime.progress import Stages
from .cea import CEAOptions
from .model import is_matrix_model
from .evaluator import SparseEvaluator, max_real_of, resolve_region
from .stability import DIVERGENCE, FLUTTER, MARGINAL, classify, decisive_max_real, verdict
from .system import decoupled_note
from ..runtime.wording import count

SOLVERS = ("reduced", "full")
#: relative frequency gap that separates two unstable modes in the report's table
MODE_GAP = 0.02


@dataclass(frozen=True)
class FEStudyOptions:
    """How the study evaluates matrix models.

    ``values``: fixed parameter values (name -> float); ``ranges``: aleatory operating
    ranges (name -> (lo, hi)), added to the mechanics file's ``[analysis] ranges`` (and
    replacing them name by name); ``solver``: ``"reduced"`` or ``"full"``; ``tol`` /
    ``dimension``: the POD truncation (:func:`modelgen.fe.reduce.reduce`); ``checks``:
    held-back full solves that measure the reduced model's error; ``map_points``: points
    per axis of the stability map (0: no map); ``levels``: snapshot levels per axis
    (ranged parameters and the coefficient); ``compress``: points per axis of the
    second-level reduction (:meth:`~modelgen.fe.reduce.ReducedEvaluator.compressed`; None:
    17 for one axis (the coefficient), 5 for two, 3 for more, used when the study has at
    least 4 sets per compression set; 0: off); ``region``: None for the model file's;
    ``cea``: :class:`~modelgen.fe.cea.CEAOptions` of the full solves; ``sensitivity``: name
    -> alternative values of assumed mechanics parameters (None: the mechanics file's
    ``[analysis] sensitivity``; ``{}``: none), the nominal sets re-evaluated at each value
    (:meth:`FEStability.sensitivity`).
    """

    values: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)
    solver: str = "reduced"
    tol: float = 1e-5
    dimension: int | None = None
    checks: int = 3
    map_points: int = 25
    levels: int = 3
    compress: int | None = None
    region: tuple | None = None
    cea: CEAOptions | None = None
    sensitivity: dict | None = None

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise UserError(f"FE solver {self.solver!r}: choose from {', '.join(SOLVERS)}")
        for name, ok in (("checks", 0 <= self.checks <= 1000), ("map_points", 0 <= self.map_points <= 1000),
                         ("levels", 1 <= self.levels <= 9), ("tol", 0 < self.tol < 1),
                         ("compress", self.compress is None or 0 <= self.compress <= 100)):
            if not ok:
                raise UserError(f"FE study option {name}={getattr(self, name)!r} is out of range")


def operating_names(model) -> tuple[str, ...]:
    """Parameters the study may fix or range for ``model``: the mechanics' parameters."""
    return tuple(model.spec.mechanics.parameters)


def check_options(models: dict, options: FEStudyOptions) -> None:
    """Every fixed or ranged name is a mechanics parameter of a matrix model of the study
    (one line naming it otherwise), before any work."""
    matrix = {name: m for name, m in models.items() if is_matrix_model(m)}
    if not matrix and options != FEStudyOptions(values=options.values, ranges=options.ranges):
        raise UserError("--fe-solver, --fe-checks and --fe-map apply to matrix (FE) models; --models names none")
    for option, names in (("--set", options.values), ("--range", options.ranges)):
        for pname in names:
            if not matrix:
                raise UserError(f"{option} {pname}: applies to matrix (FE) models; --models names none")
            if not any(pname in operating_names(m) for m in matrix.values()):
                if option == "--set":
                    _refuse_inadmissible(matrix, pname, names[pname])
                known = sorted({p for m in matrix.values() for p in operating_names(m)})
                raise UserError(f"{option} {pname}: not a mechanics parameter of any matrix model of the study "
                                f"(they have: {', '.join(known)})")
    both = sorted(set(options.values) & set(options.ranges))
    if both:
        raise UserError(f"--set and --range both give {both[0]!r}: fix it or range it")
    for name, m in matrix.items():
        if options.region is None and m.region is None:
            raise UserError(f"matrix model {name!r} declares no [analysis] region: the study does not know which "
                            "eigenvalues decide stability", source=str(m.spec.mechanics.path))


def _refuse_inadmissible(matrix: dict, pname: str, value: float) -> None:
    """A law parameter given with ``--set`` outside its law's admissible region is refused
    for that (one line), before it is refused for not being a mechanics parameter."""
    from ..identify import admissible

    for m in matrix.values():
        admissible.refuse_given(m.law, {pname: value}, "--set")


#: coefficients of friction tried by :func:`check_operating` (the reader's physical range)
_TRIED_COEFFICIENTS = np.linspace(0.0, 2.0, 201)


def check_operating(model, options: FEStudyOptions) -> None:
    """Refuse, before any work, operating parameters (fixed, defaults, or every one of 9
    points per range and their combinations) at which no application could be evaluated:
    the mechanics' validity conditions fail for every coefficient of friction in [0, 2], or
    the validity holds but the QEP cannot be solved at any of them in (0, 2] (a NaN or infinite
    assembly coefficient, an overflowing term, an unconnected DOF:
    :meth:`~modelgen.fe.system.MatrixSystem.problems`). One line naming the reason and the values."""
    step = FEStability(model, options)
    step.sensitivity_values()
    system = model.system
    axes = {k: np.linspace(lo, hi, 9) for k, (lo, hi) in sorted(step.ranges.items())}
    points = [{**step.fixed, **point} for point in _product(axes)]
    names = list(step.full.parameter_names)
    P = step.full.parameter_array({k: np.repeat([float(pt.get(k, model.parameters[k])) for pt in points],
                                                _TRIED_COEFFICIENTS.size)
                                   for k in names if k in model.parameters})
    mu = np.tile(_TRIED_COEFFICIENTS, len(points))
    conditions = system.scalars.validity(P[system.mech_rows], mu)
    holds = np.logical_and.reduce([ok for _, ok in conditions]) if conditions else np.ones(mu.size, dtype=bool)
    given = {**step.fixed, **{k: f"{lo:g}:{hi:g}" for k, (lo, hi) in step.ranges.items()}}
    at = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in sorted(given.items()))
    source = str(model.spec.mechanics.path)
    if not holds.any():
        reasons = [why for why, ok in conditions if not ok.any()] or [conditions[0][0]]
        raise UserError(f"model {model.name!r}: at {at or 'the default parameters'} the mechanics' validity fails for "
                        f"every coefficient of friction in [0, 2] ({reasons[0]}): no application can be evaluated",
                        source=source)
    sliding = holds & (mu > 0)  # without friction (mu = 0) a friction term vanishes and cannot overflow
    where = np.flatnonzero(sliding)
    problems = np.full(mu.size, "", dtype=object)
    problems[where] = system.problems(P[system.mech_rows][:, where], mu[where])
    per_point = (sliding & (problems == "")).reshape(len(points), -1).any(axis=1)
    broken = np.flatnonzero(~per_point & sliding.reshape(len(points), -1).any(axis=1))
    if broken.size:
        first = int(broken[0]) * _TRIED_COEFFICIENTS.size
        why = problems[first + int(np.flatnonzero(problems[first:first + _TRIED_COEFFICIENTS.size] != "")[0])]
        point = ", ".join(f"{k}={points[int(broken[0])][k]:g}" for k in sorted(step.ranges))
        raise UserError(f"model {model.name!r}: at {at or 'the default parameters'}"
                        f"{f' (the range point {point})' if step.ranges else ''}, for every coefficient of friction "
                        f"in (0, 2]: {why}", source=source)


def stratified(n: int, lo: float, hi: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` values uniform on ``[lo, hi]``, one in each of n equal slices, in random order."""
    return lo + (hi - lo) * (rng.permutation(n) + rng.random(n)) / max(n, 1)


class FEStability:
    """The study's stability step for one matrix model (see module doc)."""

    def __init__(self, model, options: FEStudyOptions | None = None, seed: int = 0, executor=None, log=None,
                 stage=None):
        """``log(message)`` reports steps; ``stage(name, total=n)`` (as
        :meth:`modelgen.runtime.progress.Stages.stage`) times the long batched evaluation and
        shows its progress over the ``n`` sets."""
        self.model = model
        self.options = options or FEStudyOptions()
        self.seed = int(seed)
        self.executor = executor
        self.log = log or (lambda message: None)
        self.stage = stage or Stages(quiet=True).stage
        names = operating_names(model)
        self.fixed = {k: float(v) for k, v in self.options.values.items() if k in names}
        ranges = {k: v for k, v in model.spec.mechanics.ranges.items() if k not in self.fixed}
        ranges.update({k: v for k, v in self.options.ranges.items() if k in names})
        self.ranges = {k: (float(lo), float(hi)) for k, (lo, hi) in ranges.items()}
        self.region = resolve_region(self.options.region, model.region)
        self.full = SparseEvaluator(model, self.options.cea)
        self.coefficient = model.spec.mechanics.coefficient
        self.assigned: dict[str, dict[int, float]] = {}
        self.failed: dict[int, str] = {}
        self.reduced = None
        self.report: dict = {}
        self.map = None

    def describe(self) -> str:
        return "reduced" if self.options.solver == "reduced" else "sparse"

    # ------------------------------------------------------------------ operating values

    def _assign(self, applications: np.ndarray) -> dict[str, np.ndarray]:
        """Ranged values per set: each application its stratified draw (module doc)."""
        ids = list(dict.fromkeys(int(a) for a in applications))
        out = {}
        for k, (name, (lo, hi)) in enumerate(sorted(self.ranges.items())):
            if name not in self.assigned:
                rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0xFE57, k]))
                self.assigned[name] = dict(zip(ids, stratified(len(ids), lo, hi, rng)))
            values = self.assigned[name]
            missing = [i for i in ids if i not in values]
            if missing:  # applications met for the first time later: draws of their own
                rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0xFE57, k, len(values)]))
                values.update(zip(missing, rng.uniform(lo, hi, len(missing))))
            out[name] = np.array([values[int(a)] for a in applications])
        return out

    def _params(self, params: dict, applications: np.ndarray) -> dict:
        n = len(applications)
        out = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
        out.update({k: np.full(n, v) for k, v in self.fixed.items()})
        out.update(self._assign(applications))
        return out

    def columns(self) -> list[str]:
        """Extra applications.csv columns: the ranged parameters' values per application."""
        return sorted(self.assigned)

    def row(self, application: int) -> dict:
        return {name: values.get(int(application)) for name, values in self.assigned.items()}

    # ------------------------------------------------------------------ the step

    def reasons(self, params: dict, applications: np.ndarray) -> np.ndarray:
        """Why each set is not usable (str (N,), "" where it is)."""
        full = self._params(params, applications)
        _, reason = self.full.validity(full)
        reason = np.asarray(reason, dtype=object)
        for i, app in enumerate(applications):
            if int(app) in self.failed:
                reason[i] = self.failed[int(app)]
        return reason

    def max_real(self, params: dict, applications: np.ndarray, nominal: np.ndarray | None = None) -> np.ndarray:
        """Max Re (N,) of the sets ``params`` (law parameters in model units, name -> (N,));
        ``applications`` (N,) the application id of each set; ``nominal`` (N,) bool marks the
        fitted-law set of each application (its eigenvalues give the unstable modes)."""
        applications = np.asarray(applications)
        n = applications.size
        if n == 0:
            return np.empty(0)
        started = time.perf_counter()
        full = self._params(params, applications)
        self._applications = applications
        P = self.full.parameter_array(full)
        op = self.model.system.operating_point(P)
        self.log(f"{self.model.name}: {count(n, 'set')} ({self.options.solver} solver)")
        lam, exact, exact_tol = self._eigenvalues(P, full, op, applications)
        if self.reduced is not None:
            self.report["reduced"]["check"] = self._check(P, max_real_of(lam), op, exact)
        tolerance = exact_tol if exact_tol is not None else [self._reduced_tolerance()] * n
        values = np.array([decisive_max_real(lam_i, tol_i) for lam_i, tol_i in zip(lam, tolerance)])
        verdicts = [verdict(lam_i, tol_i) for lam_i, tol_i in zip(lam, tolerance)]
        verdicts = self._without_failed(values, verdicts, applications)
        nominal = np.zeros(n, dtype=bool) if nominal is None else np.asarray(nominal, dtype=bool)
        self._report_modes(lam, tolerance, applications, nominal, verdicts, exact_tol is not None)
        if exact is None and self.reduced is not None:
            self._certify(full, lam, values, nominal, self._reduced_tolerance())
        self.report["sets"] = int(n)
        self.report["seconds"] = {"evaluation": time.perf_counter() - started}
        sensitivity = self.sensitivity(full, values, nominal, op)
        if sensitivity:
            self.report["sensitivity"] = sensitivity
        if self.options.map_points and self.reduced is not None:
            self._stability_map(P, op, self._reduced_tolerance())
        return values

    def _eigenvalues(self, P: np.ndarray, full: dict, op, applications: np.ndarray):
        """Eigenvalues of every set -> (lam [(m_i,)], the full solves' eigenvalues or None,
        their tolerances or None): full solves with the full solver, the reduced model's
        eigenvalues otherwise (built when a set is valid and the solver or the map needs it),
        NaN when neither exists."""
        n = applications.size
        exact, exact_tol = self._full_solves(P, applications) if self.options.solver == "full" else (None, None)
        if op.valid.any() and (exact is None or self.options.map_points):
            self._build_reduced(P, op)
        if exact is not None:
            return exact, exact, exact_tol
        if self.reduced is None:
            return [np.array([np.nan + 1j * np.nan])] * n, exact, exact_tol
        at = time.perf_counter()
        with self.stage(f"{self.model.name}: reduced eigenvalues (d = {self.reduced.d})", total=n,
                        unit="set") as advance:
            lam = self.reduced.eigenvalues(full, self.region, progress=advance)
        seconds = time.perf_counter() - at
        self.report["reduced"]["seconds"]["sets"] = seconds
        self.report["reduced"]["seconds_per_set"] = seconds / n
        self.report["reduced"]["extrapolated"] = sum(1 for why in self.reduced.extrapolated if why)
        self.report["reduced"]["continuation"] = {
            **self.reduced.tracked,
            "method": "the band's eigenvalues from a neighbouring set's eigenbasis, certified per set by Gershgorin "
                      "discs of the rest (modelgen.fe.continuation); LAPACK for the sets not accepted"}
        return lam, exact, exact_tol

    def _without_failed(self, values: np.ndarray, verdicts: list, applications: np.ndarray) -> list:
        """Max Re NaN (in place) and verdict "invalid" of the sets of failed applications."""
        if not self.failed:
            return verdicts
        failed = np.isin(applications.astype(np.int64), list(self.failed))
        values[failed] = np.nan
        return ["invalid" if bad else v for v, bad in zip(verdicts, failed)]

    def _report_modes(self, lam: list, tolerance: list, applications: np.ndarray, nominal: np.ndarray,
                      verdicts: list, per_eigenvalue: bool) -> None:
        """Report the unstable and marginal modes of the nominal sets, the verdict counts and
        the marginal rule (``per_eigenvalue``: the tolerances are the full solves' own)."""
        picked = np.flatnonzero(nominal)
        self.report["unstable_modes"] = unstable_modes([lam[i] for i in picked], applications[nominal],
                                                       [tolerance[i] for i in picked])
        self.report["marginal_modes"] = unstable_modes([lam[i] for i in picked], applications[nominal],
                                                       [tolerance[i] for i in picked], marginal=True)
        self.report["verdicts"] = {kind: int(sum(v == kind for v in verdicts))
                                   for kind in ("stable", "marginal", "flutter", "divergence",
                                                "divergence and flutter", "invalid")}
        self.report["marginal"] = {
            "tolerance": ("per eigenvalue: 10 κ(λ) η of the full solve (condition number times backward error), "
                          "computed for the eigenvalues that decide the verdict (the others by their sign)"
                          if per_eigenvalue else
                          f"{tolerance[0]:.3g} 1/s: the larger of the reduced model's measured max-Re error at the "
                          "held-back sets and the full solves' own eigenvalue accuracy there"),
            "rule": "|Re λ| <= tolerance: marginal (sign unknown), counted apart and never unstable; it enters max Re "
                    "as -tolerance"}

    def _full_solves(self, P: np.ndarray, applications: np.ndarray) -> list[np.ndarray]:
        started = time.perf_counter()
        self.log(f"{self.model.name}: {P.shape[1]} full solves")
        results = self.full.solve_sets(P, self.region, executor=self.executor)
        self._check_tolerances = [float(np.max(np.nan_to_num(r.tolerances, nan=0.0), initial=0.0)) for r in results]
        incomplete = 0
        for r, app in zip(results, applications):
            if r.method != "invalid" and not r.complete:
                incomplete += 1
                self.failed.setdefault(int(app), f"CEA: {r.reason} (coverage {100 * r.coverage:.1f} %)")
        self.report["full_solves"] = {"n": len(results), "incomplete": incomplete,
                                      "seconds": time.perf_counter() - started,
                                      "factorizations": int(sum(r.factorizations for r in results)),
                                      "solves": int(sum(r.solves for r in results))}
        if any(r.method == "arnoldi" for r in results):
            self.report["full_solves"]["search_bound"] = (
                f"the shifts searched Re λ < {self.region[1]:g} only: an eigenvalue farther right that no trusted disc "
                f"reaches is not found, so a stable or marginal verdict holds for Re λ < {self.region[1]:g}")
        return [r.eigenvalues for r in results], [r.tolerances for r in results]

    def _certify(self, full: dict, lam: list, values: np.ndarray, nominal: np.ndarray, tolerance: float) -> None:
        """The error indicator on the full model (:meth:`ReducedEvaluator.error_indicators`) of the
        reduced max Re of every nominal set (all sets when none is marked): recorded under
        ``fe.reduced.indicator`` with the sets whose sign it does not settle (indicator >= |max Re|)
        and those beyond the stated tolerance; a line in the log when some sign is not settled."""
        picked = np.flatnonzero(nominal) if nominal.any() else np.arange(values.size)
        picked = picked[np.isfinite(values[picked])]
        started = time.perf_counter()
        errors = self.reduced.error_indicators({k: np.asarray(v)[picked] for k, v in full.items()},
                                               [lam[i] for i in picked]) if picked.size else np.empty(0)
        unsettled = int(np.sum(~(errors < np.abs(values[picked]))))
        self.report["reduced"]["indicator"] = {
            "sets": int(picked.size), "sign_not_certified": unsettled,
            "beyond_tolerance": int(np.sum(~(errors <= tolerance))), "tolerance": tolerance,
            "max": float(np.max(errors)) if errors.size else None,
            "median": float(np.median(errors)) if errors.size else None,
            "seconds": time.perf_counter() - started,
            "rule": "first-order error indicator of each nominal set's reduced max Re on the full model (residual of "
                    "the lifted eigenpair times its condition; not a proof): a sign is certified when it is below "
                    "|max Re|; beyond_tolerance counts the sets whose indicator exceeds the stated tolerance"}
        if unsettled:
            self.log(f"{self.model.name}: {unsettled} of {picked.size} nominal sets: the reduced max Re's sign is not "
                     f"certified (error indicator on the full model >= |max Re|); solve them with --fe-solver full")

    def _reduced_tolerance(self) -> float:
        """Accuracy (1/s) of the reduced model's real parts: its measured max-Re error at the
        held-back sets, or the full solves' eigenvalue accuracy there if larger (0 unmeasured)."""
        check = (self.report.get("reduced") or {}).get("check") or {}
        error = check.get("max_real_error_max", 0.0)
        own = check.get("tolerance_full", 0.0)
        values = [v for v in (error, own) if v is not None and np.isfinite(v)]
        return float(max(values, default=0.0))

    # ------------------------------------------------------------------ reduced model

    def _build_reduced(self, P: np.ndarray, op) -> None:
        """The reduced evaluator over the box the study's sets ``P`` need (module doc)."""
        valid = np.flatnonzero(op.valid)
        snapshots = self._snapshot_points(P, op.mu, valid)
        self.log(f"{self.model.name}: reduced model from {len(snapshots)} full solves")
        started = time.perf_counter()
        self.reduced = self.model.reduced(snapshots, self.region, tol=self.options.tol,
                                          dimension=self.options.dimension, options=self.options.cea,
                                          executor=self.executor)
        first = {"dimension": self.reduced.d, "error_estimate": self.reduced.basis.error_estimate,
                 "snapshot_vectors": self.reduced.basis.vectors}
        points = self._compression_points(P, op, valid)
        if points:
            self.log(f"{self.model.name}: compressing the reduced model (d = {self.reduced.d}) over "
                     f"{count(len(points), 'set')}")
            self.reduced = self.reduced.compressed(points, self.options.tol)
        self.reduced.warn = False  # the study counts its sets beyond the snapshots ("extrapolated")
        basis = self.reduced.basis
        shown = set(self.model.law.parameter_names) | set(self.ranges)
        self.report["reduced"] = {
            "purpose": "every set of the study" if self.options.solver == "reduced" else "the stability map only",
            "dimension": self.reduced.d,
            "snapshots": [_plain({k: v for k, v in p.items() if k in shown}) for p in basis.points],
            "first_level": first, "compression_points": len(points),
            "snapshot_vectors": first["snapshot_vectors"], "error_estimate": basis.error_estimate,
            "energy_error": basis.energy_error, "tol": self.options.tol,
            "seconds": {"reduction": time.perf_counter() - started, **basis.seconds},
            "coefficient_range": [float(op.mu[valid].min()), float(op.mu[valid].max())],
            "ranges": {k: list(v) for k, v in self.ranges.items()},
        }

    def _compression_points(self, P: np.ndarray, op, valid: np.ndarray) -> list[dict]:
        """Sets of the second-level reduction (``compress`` per axis), or [] when it is off
        or would cost more than it saves (fewer than 4 study sets per point)."""
        per_axis = self.options.compress
        if per_axis is None:
            per_axis = {1: 17, 2: 5}.get(1 + len(self.ranges), 3)
        if per_axis < 2 or self.options.solver != "reduced":
            return []
        points = self._snapshot_points(P, op.mu, valid, per_axis)
        return points if P.shape[1] >= 4 * len(points) else []

    def _snapshot_points(self, P: np.ndarray, mu0: np.ndarray, valid: np.ndarray, levels: int | None = None) -> list:
        """Snapshot parameter sets: ``levels`` of the study's sets, those whose operating
        coefficient lies nearest to ``levels`` evenly spaced values from the smallest to the
        largest (both ends included), each at ``levels`` values of every ranged parameter
        (the ends of its values over the usable sets, and evenly between)."""
        levels = levels or self.options.levels
        coefficient = mu0[valid]
        targets = np.linspace(coefficient.min(), coefficient.max(), levels) if levels > 1 else \
            np.array([np.median(coefficient)])
        picks = valid[np.unique(np.abs(coefficient[None, :] - targets[:, None]).argmin(axis=1))]
        picks = picks[np.argsort(mu0[picks], kind="stable")]
        distinct = [picks[0]] + [j for a, j in zip(picks, picks[1:]) if abs(mu0[j] - mu0[a]) > 1e-9 * abs(mu0[a])]
        names = list(self.full.parameter_names)
        axes = {}
        for k in sorted(self.ranges):  # over the values of the usable sets (a range may reach invalid ones)
            lo, hi = P[names.index(k), valid].min(), P[names.index(k), valid].max()
            axes[k] = np.linspace(lo, hi, levels) if levels > 1 else np.array([0.5 * (lo + hi)])
        points = []
        for j in distinct:
            base = dict(zip(names, P[:, j]))
            for combo in _product(axes):
                points.append({**base, **combo})
        return points

    def _check(self, P: np.ndarray, values: np.ndarray, op, exact) -> dict:
        """The reduced model against full solves at held-back study sets (module doc);
        ``exact``: the study's own full solves when it ran them (no new solves then)."""
        from .reduce import compare

        k = self.options.checks
        if not k:
            return {"points": [], "note": "no held-back full solves (checks = 0): the reduced model's error is "
                                          "not measured"}
        valid = np.flatnonzero(op.valid)
        finite = valid[np.isfinite(values[valid])]
        names = list(self.full.parameter_names)
        chosen = self._held_back(P, values, op.mu, finite, names, k)
        points = {name: P[row, chosen] for row, name in enumerate(names)}
        oracle = _Solved(self.full, self.executor) if exact is None else \
            _Known([exact[j] for j in chosen], [self._check_tolerances[j] for j in chosen])
        self.log(f"{self.model.name}: reduced model checked at {len(chosen)} held-back sets")
        started = time.perf_counter()
        results = compare(self.reduced, oracle, points, self.region)
        seconds = time.perf_counter() - started
        return {**self._check_summary(P, op.mu, names, chosen, results, np.abs(values[finite]), oracle),
                "seconds": seconds,
                "selection": "held-back study sets (no snapshot): those nearest the stability boundary and the one "
                             "farthest from every snapshot"}

    def _held_back(self, P: np.ndarray, values: np.ndarray, mu0: np.ndarray, finite: np.ndarray, names: list,
                   k: int) -> list[int]:
        """Up to ``k`` distinct study sets that are no snapshot: those nearest the stability
        boundary (smallest |max Re| among the ``finite`` ones) and the one farthest from every
        snapshot."""
        snapshots = self.reduced.basis.points
        snapshot_P = self.full.parameter_array({key: [p[key] for p in snapshots] for key in snapshots[0]})
        snapshot_mu = self.model.system.operating_point(snapshot_P).mu
        far = _farthest_from(P, finite, snapshot_P, snapshot_mu, names, self.ranges, mu0)
        by_boundary = finite[np.argsort(np.abs(values[finite]), kind="stable")]
        chosen: list[int] = []
        for j in list(by_boundary[:max(k - 1, 1)]) + ([far] if far is not None else []) + list(by_boundary):
            if len(chosen) >= k:
                break
            if all(not np.allclose(P[:, j], P[:, i]) for i in chosen) and \
                    not np.any(np.all(np.isclose(snapshot_P, P[:, j:j + 1]), axis=0)):
                chosen.append(int(j))
        return chosen

    def _check_summary(self, P: np.ndarray, mu0: np.ndarray, names: list, chosen: list, results: list,
                       distance: np.ndarray, oracle) -> dict:
        """The check's entries from the comparisons ``results`` at the ``chosen`` sets;
        ``distance`` = |max Re| of the finite study sets (those nearer the boundary than the
        worst max-Re error are counted)."""
        diff = [abs(c["max_real_full"] - c["max_real_reduced"]) for c in results
                if np.isfinite(c["max_real_full"]) and np.isfinite(c["max_real_reduced"])]
        worst_re = float(max(diff)) if diff else float("nan")
        shown = [n for n in names if n == self.coefficient or n in self.ranges]
        return {
            "points": [{**_plain({n: P[names.index(n), j] for n in shown}), "operating_coefficient": float(mu0[j]),
                        **c} for j, c in zip(chosen, results)],
            "error_max": float(max(c["error"] for c in results)) if results else float("nan"),
            "max_real_error_max": worst_re,
            "verdicts_agree": all(c["stable_full"] == c["stable_reduced"] for c in results),
            "missing": int(sum(c["missing"] for c in results)), "extra": int(sum(c["extra"] for c in results)),
            "near_boundary": int(np.sum(distance < worst_re)) if diff else 0,
            "tolerance_full": float(max(oracle.tolerances, default=0.0)),
        }

    # ------------------------------------------------------------------ sensitivity

    def sensitivity_values(self) -> dict[str, tuple[float, ...]]:
        """Assumed parameters and their alternative values (options, else the mechanics file's)."""
        chosen = self.options.sensitivity
        if chosen is None:
            chosen = self.model.spec.mechanics.sensitivity
        names = operating_names(self.model)
        out = {}
        for name, values in chosen.items():
            if name not in names:
                raise UserError(f"sensitivity {name!r}: not a mechanics parameter of {self.model.name!r} "
                                f"(they have: {', '.join(names)})")
            out[name] = tuple(float(v) for v in values)
        return out

    def sensitivity(self, full: dict, values: np.ndarray, nominal: np.ndarray, op) -> list[dict]:
        """P(stable) of the nominal sets (each application's fitted law) with one assumed
        parameter at each alternative value, the others as in the study; one entry per
        value, the study's own value first. Evaluated like the study (reduced or full
        solves); with the reduced model, a full solve at the re-evaluated set nearest the
        stability boundary measures its error there (the basis was built at the study's
        value: another value of a parameter the coefficient enters moves the modes)."""
        chosen = self.sensitivity_values()
        rows = np.flatnonzero(nominal)
        if not chosen or not rows.size or (self.options.solver == "reduced" and self.reduced is None):
            return []
        started = time.perf_counter()
        out, checks = [], []
        for name, alternatives in chosen.items():
            base = full[name][rows] if name in full else np.full(rows.size, float(self.model.parameters[name]))
            here = values[rows]
            ok = np.isfinite(here)
            entry = {"parameter": name, "value": _single(base), "study": True,
                     "p_stable": float(np.mean(here[ok] < 0)) if ok.any() else float("nan"),
                     "applications": int(ok.sum()), "unstable": int(np.sum(here[ok] > 0))}
            out.append(entry)
            for value in alternatives:
                params = {k: np.asarray(v)[rows] for k, v in full.items()}
                params[name] = np.full(rows.size, value)
                lam = self._evaluate(params)
                top = max_real_of(lam)
                beyond = sum(1 for why in self.reduced.extrapolated if why) if self.options.solver == "reduced" \
                    else 0
                if self.failed:
                    top[np.isin(self._applications[rows].astype(np.int64), list(self.failed))] = np.nan
                ok = np.isfinite(top)
                record = {"parameter": name, "value": value, "study": False,
                          "p_stable": float(np.mean(top[ok] < 0)) if ok.any() else float("nan"),
                          "applications": int(ok.sum()), "unstable": int(np.sum(top[ok] > 0)),
                          "invalid": int(np.sum(~ok)), "extrapolated": beyond}
                if self.options.solver == "reduced" and ok.any() and self.options.checks:
                    checks.append((record, params, top, ok))
                out.append(record)
        self._sensitivity_checks(checks)
        self.report.setdefault("seconds", {})["sensitivity"] = time.perf_counter() - started
        return out

    def _evaluate(self, params: dict) -> list[np.ndarray]:
        if self.options.solver == "full":
            return self.full.eigenvalues(params, self.region, executor=self.executor)
        return self.reduced.eigenvalues(params, self.region)

    def _sensitivity_checks(self, checks: list) -> None:
        """Per ``(record, params, top, ok)``: one full solve at the set whose reduced max Re
        is nearest 0, all of them in one call (solved side by side), into ``record["check"]``.
        The check compares max Re only, so its solves skip the condition numbers (the same
        eigenvalues; on M0 two sparse LUs and their inverse iterations per solve, a fifth of it)."""
        if not checks:
            return
        picked = [int(np.flatnonzero(ok)[np.argmin(np.abs(top[ok]))]) for _, _, top, ok in checks]
        P = np.concatenate([self.full.parameter_array({k: np.asarray(v)[j:j + 1] for k, v in params.items()})
                            for (_, params, _, _), j in zip(checks, picked)], axis=1)
        exact = max_real_of([r.eigenvalues for r in self.full.solve_sets(P, self.region, executor=self.executor,
                                                                          accuracy=False)])
        mu0 = self.model.system.operating_point(P).mu
        for (record, _, top, _), j, e, mu in zip(checks, picked, exact, mu0):
            record["check"] = {"max_real_full": float(e), "max_real_reduced": float(top[j]),
                               "stable_full": bool(e < 0), "stable_reduced": bool(top[j] < 0),
                               "verdicts_agree": bool((e < 0) == (top[j] < 0)), "operating_coefficient": float(mu)}

    # ------------------------------------------------------------------ map

    def _stability_map(self, P: np.ndarray, op, tolerance: float = 0.0) -> None:
        from .stability import coefficient_map

        started = time.perf_counter()
        self.log(f"{self.model.name}: stability map, {self.options.map_points} points per axis")
        self.map = coefficient_map(self.reduced, P, self.ranges, self.options.map_points, self.region, op,
                                   tolerance)
        if self.map is not None:
            self.report["stability_map"] = {
                "axes": [name for name in self.map.names if name],
                "points": [k for k, name in zip(self.map.max_real.shape, self.map.names) if name],
                "x_range": [float(self.map.x.min()), float(self.map.x.max())],
                "y_range": [float(self.map.y.min()), float(self.map.y.max())],
                "stable_fraction": self.map.stable_fraction, "marginal_fraction": self.map.marginal_fraction,
                "tolerance": self.map.tolerance, "evaluator": "reduced",
                "seconds": time.perf_counter() - started}

    def summary(self) -> dict:
        """The ``results.MODEL.fe`` entry of summary.json."""
        mech = self.model.spec.mechanics
        return {
            "solver": self.options.solver, "region": list(self.region), "dimension": self.model.system.n,
            "coefficient": {"name": self.coefficient, "enters": coefficient_terms(mech),
                            "assumptions": list(mech.assumptions)},
            "operating": {**{k: {"kind": "default", "value": float(self.model.parameters[k])}
                             for k in operating_names(self.model)
                             if k not in self.fixed and k not in self.ranges and k in self.model.parameters},
                          **{k: {"kind": "fixed", "value": v} for k, v in self.fixed.items()},
                          **{k: {"kind": "range", "lo": lo, "hi": hi,
                                 "distribution": "uniform, stratified over the applications (seeded); one value "
                                                 "per application, shared by its band grid",
                                 "unit": self.model.parameter_info[k].unit}
                             for k, (lo, hi) in self.ranges.items()}},
            "failed_applications": len(self.failed),
            # DOFs with mass decoupled from the rest (constraint rows left in?), at the default parameters
            "notes": list(self.model.system.notes),      # matrix files read otherwise than their standard
            "decoupled": (decoupled_note(self.model.system.decoupled, self.full.matrices({}))
                          if len(self.model.system.decoupled) else None),
            "similarity": ("a law with inputs is mapped from the tribometer with the scale factor of the model's "
                           "operating point at its default parameters, the law mapped by that factor (a fixed "
                           "point); each application is then evaluated at its own operating parameters, where the "
                           "law's inputs (the [contact] values) follow them"
                           if self.ranges and self.model.law.inputs else None),
            **self.report,
        }


class _Known:
    """Eigenvalues already solved, answered as an evaluator would (``tolerances``: the
    largest eigenvalue accuracy of each set)."""

    def __init__(self, eigenvalues, tolerances):
        self.known = eigenvalues
        self.tolerances = tolerances

    def eigenvalues(self, params, region):
        return self.known


class _Solved:
    """The full evaluator as :func:`modelgen.fe.reduce.compare` calls it, spread over an
    executor; keeps the largest eigenvalue accuracy of each set in ``tolerances``."""

    def __init__(self, full: SparseEvaluator, executor):
        self.full, self.executor = full, executor
        self.tolerances: list[float] = []

    def eigenvalues(self, params, region):
        P = self.full.parameter_array(params)
        results = self.full.solve_sets(P, resolve_region(region, self.full.region), executor=self.executor)
        self.tolerances = [float(np.max(np.nan_to_num(r.tolerances, nan=0.0), initial=0.0)) for r in results
                           if r.method != "invalid"]     # NaN: an accuracy not computed
        return [r.eigenvalues for r in results]


def _product(axes: dict) -> list[dict]:
    import itertools

    names = list(axes)
    return [dict(zip(names, combo)) for combo in itertools.product(*(axes[k] for k in names))] or [{}]


def _farthest_from(P, candidates, snapshot_P, snapshot_mu, names, ranges, mu0) -> int | None:
    """The candidate set farthest from every snapshot, in the ranged parameters (each
    scaled to its range) and the operating coefficient (scaled to the candidates' spread)."""
    if not candidates.size:
        return None
    rows = [(names.index(k), lo, hi) for k, (lo, hi) in ranges.items()]
    span = max(float(np.ptp(mu0[candidates])), 1e-300)

    def coordinates(X, mu):
        return np.column_stack([(X[r] - lo) / (hi - lo) for r, lo, hi in rows] + [mu / span])

    here, there = coordinates(P[:, candidates], mu0[candidates]), coordinates(snapshot_P, snapshot_mu)
    distance = np.nanmin(np.linalg.norm(here[:, None, :] - there[None, :, :], axis=2), axis=1)
    return int(candidates[int(np.argmax(distance))])


def _single(values: np.ndarray):
    """One value when every entry is the same, else [min, max]."""
    values = np.asarray(values, dtype=float)
    return float(values[0]) if np.all(values == values[0]) else [float(values.min()), float(values.max())]


def _plain(point: dict) -> dict:
    return {str(k): float(v) for k, v in point.items()}


def coefficient_terms(mech) -> list[str]:
    """The assembly terms the friction coefficient enters, with the definitions written out
    (``"K: (mu/mu_ref)*KR"`` also for ``kappa*KR`` with ``kappa = "mu/mu_ref"``)."""
    import sympy

    from ..symbolic import expressions

    out = []
    definitions = {name: expressions.names_in(q.tree) for name, q in mech.definitions.items()}

    def uses(names: set) -> bool:
        pending, seen = set(names), set()
        while pending:
            name = pending.pop()
            if name == mech.coefficient:
                return True
            if name not in seen and name in definitions:
                pending |= definitions[name]
            seen.add(name)
        return False

    def symbolic(tree):
        return expressions.to_sympy(tree, {n: sympy.Symbol(n) for n in expressions.names_in(tree)})

    # definitions written out (latest first: each uses only earlier ones), so that the
    # terms show how the coefficient enters, not a shorthand's name
    expansions = [(sympy.Symbol(name), symbolic(q.tree)) for name, q in reversed(mech.definitions.items())]
    for key in ("M", "D", "K"):
        for matrix, tree in mech.assembly[key].terms.items():
            if uses(expressions.names_in(tree)):
                value = symbolic(tree)
                for symbol, expansion in expansions:
                    value = value.subs(symbol, expansion)
                out.append(f"{key}: ({sympy.sstr(value)})*{matrix}")
    return out


def unstable_modes(eigenvalues: list[np.ndarray], applications, tolerances=None, marginal: bool = False) -> list[dict]:
    """Unstable eigenvalues (Re > 0 beyond their tolerance, Im >= 0; ``marginal``: those
    with ``|Re λ| <= tolerance`` instead) of the given sets grouped into modes by frequency
    (a gap of more than :data:`MODE_GAP` relative starts a new mode; real eigenvalues, 0 Hz,
    form their own group): per mode its ``kind`` (``"divergence"``: real eigenvalues, a
    static instability; ``"flutter"``; ``"marginal"``), the number of applications, the
    frequency (Hz) and the growth rate Re λ (1/s). ``tolerances``: per set a scalar or one
    value per eigenvalue (None: 0)."""
    records = []
    tolerances = [0.0] * len(eigenvalues) if tolerances is None else tolerances
    for lam, app, tol in zip(eigenvalues, applications, tolerances):
        lam = np.asarray(lam, dtype=complex).reshape(-1)
        tol = np.broadcast_to(np.asarray(tol, dtype=float), lam.shape)
        kinds = classify(np.where(np.isfinite(lam), lam, -np.inf), tol)
        wanted = (kinds == MARGINAL) if marginal else np.isin(kinds, (FLUTTER, DIVERGENCE))
        hot = lam[np.isfinite(lam) & wanted & (lam.imag >= 0)]
        records += [(v.imag != 0, abs(v.imag) / (2 * np.pi), v.real, int(app)) for v in hot]
    if not records:
        return []
    records.sort()
    complex_ = np.array([r[0] for r in records])
    freq = np.array([r[1] for r in records])
    cuts = np.flatnonzero((np.diff(freq) > MODE_GAP * np.maximum(freq[1:], 1.0)) | np.diff(complex_)) + 1
    out = []
    for group in np.split(np.arange(len(records)), cuts):
        f = freq[group]
        growth = np.array([records[i][2] for i in group])
        kind = MARGINAL if marginal else (FLUTTER if complex_[group[0]] else DIVERGENCE)
        out.append({"kind": kind,
                    "frequency_hz": {"min": float(f.min()), "median": float(np.median(f)), "max": float(f.max())},
                    "growth_rate": {"min": float(growth.min()), "median": float(np.median(growth)),
                                    "max": float(growth.max())},
                    "applications": len({records[i][3] for i in group})})
    return out
