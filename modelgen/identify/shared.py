"""Parameters shared by every application of a procedure, fitted jointly.

A law's ``[fit] shared = [...]`` names parameters with one value for the whole procedure
(e.g. a characteristic slip distance of the pad material), while the others stay
per application. After the per-application pass (every parameter free), the joint
least-squares problem over all usable applications

    min over (θ_shared, θ_1 … θ_n)  Σ_i ½ ‖r_i(θ_shared, θ_i)‖²

is solved by the one Levenberg–Marquardt loop of :mod:`.gauss_newton`, its damped step
taken with the block-arrow structure eliminated by the Schur complement: per application
the local normal equations are factorised, the shared step solves the reduced system, the
local steps follow. Start: each application's solution of the per-application pass
(local parameters, free initial states) with the shared entries at their median — the
estimators of that pass are reused, nothing is refitted. The covariance of the shared
parameters is the sandwich of :mod:`.covariance` — the one of every per-application fit,
from the noise of each application's own outputs — with the local unknowns profiled out
(:func:`shared_covariance`). Every application reports the shared values (column
``shared`` in the diagnostics); applications that were not usable in the
per-application pass keep their status.
"""

from __future__ import annotations

import numpy as np

from . import gauss_newton
from .base import flag_bounds
from .covariance import sandwich


def fit_shared(law, ests: list, max_iter: int = 20) -> None:
    """Joint fit of ``law.shared`` over the applications' fitted estimators ``ests`` (the
    per-application pass, one per application, in place): the joint pass starts from each
    usable application's own solution (its local unknowns, free initial states included)
    with the shared entries at their median, and writes its result into those estimators.

    The estimators hold the residual functions of the applications, which are not
    picklable: the joint pass runs in the process that fitted them (the driver,
    :func:`modelgen.identify.fit.fit_procedure`, fits a law with shared parameters in one
    task)."""
    usable = {i: e for i, e in enumerate(ests) if e.status_ == "ok"}
    if not usable:
        return
    if law.coefficient in law.shared and not law.inputs and not law.states:
        _shared_constant(usable, law)
        return
    usable = {i: e for i, e in usable.items() if getattr(e, "solution_", None) is not None
              and hasattr(e, "transform_")}
    if not usable:
        return
    names = usable[next(iter(usable))].transform_.names
    shared_idx = [names.index(p) for p in law.shared]
    thetas = {i: e.solution_.theta.copy() for i, e in usable.items()}
    maps = _common_coordinates(usable, shared_idx)
    shared = np.median(np.array([(thetas[i][shared_idx] - b) / a for i, (a, b) in maps.items()]), axis=0)
    for i, (a, b) in maps.items():
        thetas[i][shared_idx] = a * shared + b

    thetas, parts = _JointProblem(usable, shared_idx, thetas, maps).solve(shared, max_iter)
    common = in_common(parts, shared_idx, maps)
    cov_shared = _records(usable, thetas, parts, common, shared_idx, law, maps)
    _inputs_not_resolved(usable, common, shared_idx, law, cov_shared)


def _inputs_not_resolved(ests: dict, parts: dict, shared_idx: list, law, cov_shared: np.ndarray) -> None:
    """The joint estimate's check that the sampling resolves the inputs (the per-application
    one, :meth:`.least_squares.OutputError._inputs_not_resolved`, for the shared parameters):
    every application's fitted law at the joint values driven by the inputs' other
    reconstructions between the samples (:func:`.input_resolution.residual_changes`), the
    stacked residual changes mapped to the shared parameters (the local unknowns profiled
    out, :func:`.input_resolution.shared_shift`) and measured in their joint standard errors.
    Each application's own check does not see this: its bias is a fraction of its own
    standard error, but the applications' biases add while the joint standard error falls
    with their number. Diagnostic ``input_shift_se_shared`` (the largest shift). Above
    :data:`.input_resolution.INPUT_SHIFT_SE` the shared values are not the data's: every
    ``ok`` application of the joint fit ``non-identifiable``, its fitted parameters NaN, with
    the reason naming the shared parameter."""
    from . import input_resolution
    from .least_squares import FLAG_UNRESOLVED

    checked = {i: e for i, e in ests.items() if getattr(e, "check_inputs", False) and hasattr(e, "casadi_")}
    if not FLAG_UNRESOLVED or not checked:
        return
    changes = {i: input_resolution.residual_changes(e) for i, e in checked.items()}
    se = np.sqrt(np.abs(np.diag(cov_shared)))
    shifts = input_resolution.shared_shift({i: parts[i] for i in checked}, changes, shared_idx, se)
    if shifts is None:
        return
    kind, worst, size = input_resolution.largest(shifts)
    for est in ests.values():
        est.diagnostics_["input_shift_se_shared"] = size
    if not size > input_resolution.INPUT_SHIFT_SE:
        return
    note = ("joint fit of the shared parameters: "
            + input_resolution.reason(kind, f"the shared {law.shared[worst]}", size,
                                      f"of its joint standard errors (> {input_resolution.INPUT_SHIFT_SE:g}) over the "
                                      f"{len(checked)} applications", "the shared value and its standard error do"))
    for est in ests.values():
        if est.status_ != "ok":
            continue
        est._blank_fitted()
        est.status_ = "non-identifiable"
        est.reason_ = note


def _common_coordinates(ests: dict, shared_idx: list) -> dict:
    """Application -> ``(a, b)`` (each (k_shared,)) with the application's own coordinates of
    the shared parameters ``θ_i = a x + b`` in the joint ones ``x``. Each application's fit
    works in its parameters over its own data's scale (:mod:`.data_scale`: ``log(|p| / k_i)``
    or ``p / k_i``); ``x`` is over the first application's ``K``: ``b = log(K / k_i)`` for a
    parameter fitted in logarithms, ``a = K / k_i`` for one fitted as it is (1 and 0 where
    nothing is mapped)."""
    first = ests[next(iter(ests))].transform_
    out = {}
    for i, est in ests.items():
        t = est.transform_
        ratio = first.scale[shared_idx] / t.scale[shared_idx]
        logged = t.signs[shared_idx] != 0
        a = np.where(logged, 1.0, ratio)
        b = np.where(logged & (ratio != 1.0), np.log(ratio), 0.0)
        out[i] = (a, b)
    return out


class _JointProblem:
    """The joint least-squares problem over the applications ``ests`` (application ->
    fitted estimator): one vector ``x = (θ_shared, local unknowns of each application)``
    for :func:`.gauss_newton.solve`, its residual kept in blocks and its damped step by the
    Schur complement."""

    def __init__(self, ests: dict, shared_idx: list, thetas: dict, maps: dict):
        self.ests, self.shared_idx, self.sizes = ests, shared_idx, {i: thetas[i].size for i in ests}
        self.order = list(ests)
        self.locals = {i: [c for c in range(thetas[i].size) if c not in shared_idx] for i in self.order}
        self.start = thetas
        self.maps = maps

    def unpack(self, x: np.ndarray) -> dict:
        """Application -> its full unknown vector θ_i from the joint ``x``."""
        k = len(self.shared_idx)
        out, pos = {}, k
        for i in self.order:
            theta = np.empty(self.sizes[i])
            a, b = self.maps[i]
            theta[self.shared_idx] = a * x[:k] + b
            theta[self.locals[i]] = x[pos:pos + len(self.locals[i])]
            pos += len(self.locals[i])
            out[i] = theta
        return out

    def residual(self, x: np.ndarray):
        parts = {i: self.ests[i]._residual(theta) for i, theta in self.unpack(x).items()}
        return np.concatenate([r for r, _ in parts.values()]), _Blocks(parts)

    def step(self, r, blocks, lam) -> np.ndarray:
        steps = _schur_step(in_common(blocks.parts, self.shared_idx, self.maps), self.shared_idx, lam)
        return np.concatenate([steps[self.order[0]][self.shared_idx]] + [steps[i][self.locals[i]] for i in self.order])

    def solve(self, shared: np.ndarray, max_iter: int) -> tuple[dict, dict]:
        """(application -> θ_i, application -> (r_i, J_i)) at the joint solution from the
        per-application estimates with the shared entries set to ``shared``."""
        x0 = np.concatenate([shared] + [self.start[i][self.locals[i]] for i in self.order])
        solution = gauss_newton.solve(self.residual, x0, max_iter=max_iter, step=self.step)
        return self.unpack(solution.theta), solution.J.parts


class _Blocks:
    """The joint problem's Jacobian kept as its blocks: application -> (r_i, J_i)."""

    def __init__(self, parts: dict):
        self.parts = parts

    def finite(self) -> bool:
        return all(np.all(np.isfinite(J)) for _, J in self.parts.values())


def in_common(parts: dict, shared_idx: list, maps: dict) -> dict:
    """``parts`` (application -> (r, J)) with the shared columns of each J in the joint
    coordinates (``dr/dx = a dr/dθ_i``, :func:`_common_coordinates`); as they are where every
    ``a`` is 1."""
    if all(np.all(maps[i][0] == 1.0) for i in parts):
        return parts
    out = {}
    for i, (r, J) in parts.items():
        J = np.array(J, dtype=np.float64)
        J[:, shared_idx] = J[:, shared_idx] * maps[i][0]
        out[i] = (r, J)
    return out


def _schur_step(parts, shared_idx, lam) -> dict:
    """Per application the damped step (shared and local entries) of the block-arrow normal
    equations, the local blocks eliminated by the Schur complement; raises
    :class:`numpy.linalg.LinAlgError` where a block or the reduced system is singular."""
    k = len(shared_idx)
    S = np.zeros((k, k))
    g = np.zeros(k)
    local = {}
    for i, (r, J) in parts.items():
        others = [c for c in range(J.shape[1]) if c not in shared_idx]
        Js, Jl = J[:, shared_idx], J[:, others]
        Hll = Jl.T @ Jl
        Hll = Hll + lam * np.diag(np.maximum(np.diag(Hll), 1e-12))
        Hsl = Js.T @ Jl
        gl, gs = Jl.T @ r, Js.T @ r
        inv_l = np.linalg.solve(Hll, np.column_stack([Hsl.T, gl]))
        Hss = Js.T @ Js
        S += Hss + lam * np.diag(np.maximum(np.diag(Hss), 1e-12)) - Hsl @ inv_l[:, :k]
        g += gs - Hsl @ inv_l[:, k]
        local[i] = (inv_l, others)
    ds = np.linalg.solve(S, -g)
    steps = {}
    for i, (inv_l, others) in local.items():
        dl = -inv_l[:, -1] - inv_l[:, :k] @ ds
        step = np.zeros(parts[i][1].shape[1])
        step[shared_idx] = ds
        step[others] = dl
        steps[i] = step
    return steps


def shared_covariance(ests: dict, parts: dict, shared_idx: list, rcond: float = 1e-9) -> np.ndarray:
    """Covariance (k, k) of the shared unknowns at the joint solution: the sandwich of
    :func:`.covariance.sandwich` — the one of every per-application fit — with the local
    unknowns profiled out.

    ``parts``: application -> (r (m_i,), J (m_i, n_i)) at the solution; per application the
    shared columns are projected off the local ones, ``J̃ = J_s − J_l (J_lᵀJ_l)⁺ J_lᵀ J_s``,
    and the rows of all applications stacked: the bread is ``Σ J̃ᵀJ̃``, the meat the sum over
    the (independent) applications of the covariance of each one's score ``J̃ᵀ e`` from the
    noise of its own outputs (``ests[i]._noise_layout``: output error, a robust level per
    output, white or VAR(1)-prewhitened) or, without a noise layout, the Newey–West
    estimate of its scores, each with the degrees of freedom its local unknowns take."""
    rows, residuals, blocks, pos = [], [], [], 0
    for i, (r, J) in parts.items():
        Js = J[:, shared_idx]
        others = [c for c in range(J.shape[1]) if c not in shared_idx]
        Jl = J[:, others]
        rows.append(Js - Jl @ (np.linalg.pinv(Jl.T @ Jl) @ (Jl.T @ Js)))
        residuals.append(r)
        blocks.append({"rows": slice(pos, pos + r.size), "time_index": ests[i]._time_index(r),
                       "noise": ests[i]._noise_layout(r), "n_local": len(others)})
        pos += r.size
    cov, _, _, _ = sandwich(np.vstack(rows), np.concatenate(residuals), rcond=rcond, blocks=blocks)
    return cov


def _records(ests, thetas, parts, common, shared_idx, law, maps) -> np.ndarray:
    """The joint solution written into each application's estimator (parameters, bands,
    diagnostics ``shared`` and ``se_shared_<p>``) -> ``cov_shared``, of the joint coordinates
    (:func:`_common_coordinates`), each application's own ones ``a`` times theirs; ``common``:
    ``parts`` in those coordinates (:func:`in_common`)."""
    cov_shared = shared_covariance(ests, common, shared_idx, ests[next(iter(ests))].options.rcond)
    first = next(iter(ests))
    index = [law.params.index(p) for p in law.shared]
    # one value for every application: each one's own coordinates can round it differently
    common = ests[first].transform_.full(thetas[first][:len(ests[first].transform_.names)])[index]
    for i, est in ests.items():
        theta = thetas[i]
        est.solution_ = gauss_newton.Solution(theta, *parts[i], 0.5 * float(parts[i][0] @ parts[i][0]), 0, True,
                                              "joint fit of shared parameters")
        p = est.transform_.full(theta[:len(est.transform_.names)])
        p[index] = common
        est.params_ = dict(zip(law.params, p.tolist()))
        est.bands_ = {}
        if hasattr(est, "_finish"):
            est._finish(est.signals_)
        elif hasattr(est, "_band"):
            est.fitted_ = est._curve(p)
            est._band(est.signals_.tvr(est.coefficient_column(), est.options.alpha_mu, est.options.tvr_tol)[0],
                      est.fitted_, law.bands[0], est.signals_)
        a = maps[i][0]
        factor = est.transform_.jacobian_factor(theta[:len(est.transform_.names)])[shared_idx] * a
        est.diagnostics_["shared"] = ", ".join(law.shared)
        for j, name in enumerate(law.shared):
            est.diagnostics_[f"se_shared_{name}"] = float(np.sqrt(abs(cov_shared[j, j])) * abs(factor[j]))
        if est.status_ == "ok":
            _joint_covariance(est, theta, parts[i], shared_idx, cov_shared * a[:, None] * a[None, :])
    return cov_shared


def _joint_covariance(est, theta: np.ndarray, part: tuple, shared_idx: list, cov_shared: np.ndarray) -> None:
    """The application's covariance at the joint solution, and its status from it by the
    per-application rules (``max_rel_se``, degenerate directions): the sandwich of the
    application's own residuals and Jacobian there, every unknown free (what its data alone
    say at the joint values), and for the shared parameters the joint standard error
    (``se_shared_<p>``) judged against ``max_rel_se`` too. Without this the table kept the
    per-application pass's standard errors (at other values) beside the joint values, and a
    shared value with a standard error above its own was ``ok``.

    The locals' covariance with the shared unknowns held (plus their propagated
    uncertainty) was tried and is not calibrated: rate-and-state velocity steps, 4 seeds of
    20 applications, RMS z of mu_0 1.8-2.6 (this sandwich: 0.5-1.2)."""
    from .least_squares import _embed

    r, J = part
    law, k = est.law, len(est.transform_.names)
    cov_theta, condition, degenerate = gauss_newton.covariance(J, r, est.options.rcond, time_index=est._time_index(r),
                                                               noise=est._noise_layout(r))
    factor = est.transform_.jacobian_factor(theta[:k])
    with np.errstate(over="ignore", invalid="ignore"):
        cov = cov_theta[:k, :k] * factor[:, None] * factor[None, :]
        errors = np.sqrt(np.abs(np.diag(cov)))
        for j, c in enumerate(shared_idx):
            errors[c] = np.sqrt(abs(cov_shared[j, j])) * abs(factor[c])
    free = list(est.transform_.names)
    values = dict(est.params_)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = errors / np.abs([values[n] for n in free])
    blocked, reasons = est._unidentified(free, {i for i in degenerate if i < k and i not in shared_idx}, rel,
                                         condition)
    for j in blocked:
        values[free[j]] = float("nan")
    est.params_ = values
    est.covariance_ = _embed(cov, [law.params.index(n) for n in free], len(law.params),
                             [law.params.index(free[j]) for j in blocked])
    if blocked:
        est.status_ = "non-identifiable"
        est.reason_ = "joint fit of the shared parameters: " + "; ".join(reasons)


def _shared_constant(ests: dict, law) -> None:
    """A bare-parameter coefficient (Coulomb) shared by the procedure: the least-squares value
    over every observed sample of the usable applications (their means weighted by their
    sample counts), clipped into the bounds; its standard error is the spread of the
    application means over the root of their number (applications as replicates)."""
    from .least_squares import ConstantRefit, constant_estimate

    name = law.coefficient
    means = np.array([e.coefficient_stats_["mu_mean"] for e in ests.values()])
    counts = np.array([e.diagnostics_.get("n_samples", 1) - e.diagnostics_.get("n_missing", 0)
                       for e in ests.values()], dtype=np.float64)
    value = constant_estimate(law, float(np.average(means, weights=np.maximum(counts, 1.0))))
    se = float(np.std(means, ddof=1) / np.sqrt(means.size)) if means.size > 1 else float("nan")
    index = law.params.index(name)
    for est in ests.values():
        stats = est.coefficient_stats_
        est.params_ = {**est.params_, name: value}
        output = next(iter(est.bands_), law.bands[0] if law.bands else name)
        band = (stats["mu_min"] - value, stats["mu_max"] - value)
        est.bands_ = {output: band}
        est._refitter = ConstantRefit(index, len(law.params), value, value, value, band, fixed=True)
        est.diagnostics_["shared"] = name
        est.diagnostics_[f"se_shared_{name}"] = se
        est.diagnostics_.pop("at_bound", None)
        flag_bounds(est)
