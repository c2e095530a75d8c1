"""Stability maps of matrix models and the study's max-Re step.

:func:`stability_map` evaluates max Re λ (region eigenvalues) over a grid of two
parameters (e.g. disc speed Ω × friction coefficient μ) in one batched call of any
evaluator (the reduced one for speed), and lists the unstable modes (Re λ > 0) with their
frequencies |Im λ|/2π in Hz; :func:`coefficient_map` is the map the study draws (the
first operating range × the friction coefficient over the range the applications span).
:func:`map_figure` draws a map (PNG bytes, matplotlib Agg as in :mod:`modelgen.report.figures`).
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from .evaluator import decisive_max_real  # noqa: F401  (defined beside max_real_of; used by the study)


#: verdicts of single eigenvalues (:func:`classify`)
STABLE, MARGINAL, FLUTTER, DIVERGENCE = "stable", "marginal", "flutter", "divergence"


def classify(lam: np.ndarray, tolerance) -> np.ndarray:
    """Verdict of each eigenvalue (object array of str): ``"marginal"`` when
    ``|Re λ| <= tolerance`` (the sign of Re λ is below the eigenvalue's accuracy: never
    unstable), else ``"divergence"`` for a real eigenvalue with Re λ > 0 (static, 0 Hz),
    ``"flutter"`` for a complex one with Re λ > 0, ``"stable"`` otherwise.
    ``tolerance``: scalar or (m,) absolute accuracy in 1/s."""
    lam = np.asarray(lam, dtype=complex).reshape(-1)
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), lam.shape)
    out = np.full(lam.shape, STABLE, dtype=object)
    marginal = np.abs(lam.real) <= tol
    positive = (lam.real > 0) & ~marginal
    out[positive & (lam.imag == 0)] = DIVERGENCE
    out[positive & (lam.imag != 0)] = FLUTTER
    out[marginal] = MARGINAL
    return out


def verdict(lam: np.ndarray, tolerance) -> str:
    """One set's verdict: ``"divergence"`` (a real eigenvalue with Re λ > 0 beyond its
    tolerance; with flutter too: ``"divergence and flutter"``), ``"flutter"``,
    ``"marginal"`` (no unstable mode, at least one marginal), ``"stable"``; ``"invalid"``
    for NaN eigenvalues."""
    lam = np.asarray(lam, dtype=complex).reshape(-1)
    if lam.size and np.isnan(lam.real).any():
        return "invalid"
    kinds = set(classify(lam, tolerance))
    if DIVERGENCE in kinds:
        return "divergence and flutter" if FLUTTER in kinds else DIVERGENCE
    for kind in (FLUTTER, MARGINAL):
        if kind in kinds:
            return kind
    return STABLE


@dataclass
class StabilityMap:
    """``names`` (x, y) of the two axes with ``x``, ``y`` values; ``max_real`` (len(x), len(y))
    in 1/s (-inf: no eigenvalue in the region, NaN: invalid set); ``unstable`` one record
    per unstable eigenvalue ``(x, y, re 1/s, freq Hz)`` (Re λ beyond ``tolerance``);
    ``region`` analysed; ``seconds``; ``tolerance`` (1/s): a set whose max Re is within it
    of 0 is marginal (:func:`classify`), not unstable."""

    names: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    max_real: np.ndarray
    unstable: np.ndarray
    region: tuple
    seconds: float = 0.0
    fixed: dict = field(default_factory=dict)
    tolerance: float = 0.0

    @property
    def stable_fraction(self) -> float:
        """Fraction of the valid grid that is not unstable (max Re < 0 or marginal)."""
        finite = ~np.isnan(self.max_real)
        values = self.max_real[finite]
        return float(np.mean((values < 0) | (np.abs(values) <= self.tolerance))) if finite.any() else float("nan")

    @property
    def marginal_fraction(self) -> float:
        """Fraction of the valid grid whose max Re is within ``tolerance`` of 0."""
        finite = ~np.isnan(self.max_real)
        return float(np.mean(np.abs(self.max_real[finite]) <= self.tolerance)) if finite.any() else float("nan")

    def unstable_frequencies(self) -> np.ndarray:
        """Distinct frequencies (Hz, rounded to 0.1 Hz) of the unstable modes over the map."""
        return np.unique(np.round(self.unstable[:, 3], 1)) if self.unstable.size else np.empty(0)


def stability_map(evaluator, grid: dict, region=None, params: dict | None = None) -> StabilityMap:
    """Max Re over the Cartesian grid of two parameters ``grid = {x_name: xs, y_name: ys}``;
    ``params``: other parameters (scalars). One batched evaluator call."""
    if not isinstance(grid, dict) or len(grid) != 2:
        raise UserError("grid must map exactly two parameter names to value lists", source="stability_map")
    (xn, xs), (yn, ys) = ((name, np.atleast_1d(np.asarray(values, dtype=float))) for name, values in grid.items())
    for name, values in ((xn, xs), (yn, ys)):
        if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)):
            raise UserError(f"grid[{name!r}] must be a non-empty list of finite numbers", source="stability_map")
    fixed = dict(params or {})
    for name in fixed:
        if name in grid:
            raise UserError(f"parameter {name!r} is both on the grid and fixed", source="stability_map")
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    region = region if region is not None else getattr(evaluator, "region", None)
    return _evaluate_map(evaluator, (xn, yn), xs, ys, {**fixed, xn: X.reshape(-1), yn: Y.reshape(-1)}, region,
                         fixed)


def _evaluate_map(evaluator, names, xs, ys, params, region, fixed, tolerance: float = 0.0) -> StabilityMap:
    """One batched evaluation of the (len(xs) * len(ys)) sets ``params`` (x-major)."""
    started = time.perf_counter()
    lam = evaluator.eigenvalues(params, region)
    seconds = time.perf_counter() - started
    from .evaluator import max_real_of

    X, Y = np.meshgrid(xs, ys, indexing="ij")
    records = []
    for i, values in enumerate(lam):
        hot = values[np.isfinite(values) & (values.real > max(tolerance, 0.0))]
        hot = hot[hot.imag >= 0]
        records += [(X.flat[i], Y.flat[i], v.real, abs(v.imag) / (2 * np.pi)) for v in hot]
    return StabilityMap(tuple(names), np.asarray(xs, dtype=float), np.asarray(ys, dtype=float),
                        max_real_of(lam).reshape(X.shape), np.array(records).reshape(-1, 4),
                        tuple(region) if region is not None else (), seconds, fixed, float(tolerance))


def coefficient_map(evaluator, P: np.ndarray, ranges: dict, points: int, region=None,
                    op=None, tolerance: float = 0.0) -> StabilityMap | None:
    """Max Re over the first ranged parameter (``ranges``: name -> (lo, hi), ``points``
    values; without a range a single column at the sets' value) × the operating friction
    coefficient over the range the study's sets ``P`` (n_params, N) span.

    When the law's coefficient is one of its parameters (Coulomb), the coefficient axis is
    ``points`` values of that parameter; otherwise (a coefficient moved by states or
    inputs) it is up to ``points`` of the study's own sets, ordered by their operating
    coefficient at their own operating parameters (axis "sets by operating mu"; at another
    x the law may settle at another coefficient), each evaluated as it is. Other
    parameters: those of the study set with the median operating coefficient. None when no
    set is valid. ``op``: the operating point of ``P`` when the caller has it;
    ``tolerance``: the marginal band of max Re (1/s, :class:`StabilityMap`).
    """
    system = evaluator.system
    names = list(evaluator.parameter_names)
    op = system.operating_point(P) if op is None else op
    valid = np.flatnonzero(op.valid)
    if not valid.size or points < 1:
        return None
    order = valid[np.argsort(op.mu[valid], kind="stable")]
    base = P[:, order[order.size // 2]]
    law = system.spec.law
    coefficient = system.spec.mechanics.coefficient
    direct = law.coefficient[0] == "name" and law.coefficient[1] in law.parameters
    if direct:
        name = law.coefficient[1]
        ys = np.linspace(op.mu[order[0]], op.mu[order[-1]], points if op.mu[order[-1]] > op.mu[order[0]] else 1)
        rows = np.repeat(base[:, None], ys.size, axis=1)
        rows[names.index(name)] = ys
    else:
        picks = order[np.unique(np.round(np.linspace(0, order.size - 1, points)).astype(int))]
        keep = np.concatenate([[True], np.diff(op.mu[picks]) > 1e-12 * np.abs(op.mu[picks[1:]])])
        rows, ys = P[:, picks[keep]], op.mu[picks[keep]]
    if ranges:
        xn = sorted(ranges)[0]
        lo, hi = ranges[xn]
        xs = np.linspace(lo, hi, points)
    else:
        xn, xs = "", np.array([0.0])
    grid = np.tile(rows, (1, xs.size))
    if xn:
        grid[names.index(xn)] = np.repeat(xs, ys.size)
    label = coefficient if direct else f"sets by operating {coefficient}"
    fixed = {n: float(base[names.index(n)]) for n in names if n != xn and (not direct or n != law.coefficient[1])}
    return _evaluate_map(evaluator, (xn, label), xs, ys, dict(zip(names, grid)), region, fixed, tolerance)


def map_figure(smap: StabilityMap, title: str = "") -> bytes:
    """Two panels: max Re over the grid with the stability boundary (Re = 0), and the
    unstable modes' frequencies over the first axis. PNG bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.5, 4.2), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax, bx = fig.subplots(1, 2)
    values = np.where(np.isneginf(smap.max_real), np.nan, smap.max_real)
    finite = values[np.isfinite(values)]
    fraction = f"stable at {100 * smap.stable_fraction:.0f} % of the grid"
    if smap.x.size == 1:  # one operating point: max Re along the coefficient axis
        ax.plot(smap.y, values[0], color="#1f3b73", lw=1.8, marker="o", ms=3)
        ax.axhline(0.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel(smap.names[1])
        ax.set_ylabel("max Re λ (1/s)")
        ax.set_title(title or f"max Re λ; {fraction}")
    else:
        if finite.size:
            lo, hi = min(finite.min(), -1e-12), max(finite.max(), 1e-12)
            mesh = ax.pcolormesh(smap.x, smap.y, values.T, shading="nearest", cmap="RdBu_r",
                                 norm=TwoSlopeNorm(0.0, lo, hi))
            fig.colorbar(mesh, ax=ax, label="max Re λ (1/s)")
            if lo < 0 < hi and min(values.shape) > 1:
                ax.contour(smap.x, smap.y, values.T, levels=[0.0], colors="k", linewidths=1.2)
        ax.set_xlabel(smap.names[0])
        ax.set_ylabel(smap.names[1])
        ax.set_title(title or f"max Re λ; {fraction}")
    along = 1 if smap.x.size == 1 else 0
    if smap.unstable.size:
        points = bx.scatter(smap.unstable[:, along], smap.unstable[:, 3] / 1e3, c=smap.unstable[:, 2], s=10,
                            cmap="viridis")
        fig.colorbar(points, ax=bx, label="growth rate Re λ (1/s)")
    else:
        bx.text(0.5, 0.5, "no unstable mode on the grid", ha="center", va="center", transform=bx.transAxes)
    bx.set_xlabel(smap.names[along])
    bx.set_ylabel("frequency of unstable modes (kHz)")
    bx.set_title("unstable modes (Re λ > 0)")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()
