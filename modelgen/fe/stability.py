"""Stability maps of matrix models and the study's max-Re step.

:func:`stability_map` evaluates max Re λ (region eigenvalues) over a grid of two
parameters (e.g. disc speed Ω × friction coefficient μ) in one batched call of any
evaluator (the reduced one for speed), and lists the unstable modes (Re λ > 0) with their
frequencies |Im λ|/2π in Hz. :func:`map_figure` draws it (PNG bytes, matplotlib Agg as in
:mod:`modelgen.report.figures`). :func:`study_max_real` is the step the uncertainty study
needs: per-application coefficients and their bands in, max Re out.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError


@dataclass
class StabilityMap:
    """``names`` (x, y) of the two axes with ``x``, ``y`` values; ``max_real`` (len(x), len(y))
    in 1/s (-inf: no eigenvalue in the region, NaN: invalid set); ``unstable`` one record
    per unstable eigenvalue ``(x, y, re 1/s, freq Hz)``; ``region`` analysed; ``seconds``."""

    names: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    max_real: np.ndarray
    unstable: np.ndarray
    region: tuple
    seconds: float = 0.0
    fixed: dict = field(default_factory=dict)

    @property
    def stable_fraction(self) -> float:
        finite = ~np.isnan(self.max_real)
        return float(np.mean(self.max_real[finite] < 0)) if finite.any() else float("nan")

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
    started = time.perf_counter()
    region = region if region is not None else getattr(evaluator, "region", None)
    lam = evaluator.eigenvalues({**fixed, xn: X.reshape(-1), yn: Y.reshape(-1)}, region)
    seconds = time.perf_counter() - started
    from .evaluator import max_real_of

    records = []
    for i, values in enumerate(lam):
        hot = values[np.isfinite(values) & (values.real > 0)]
        hot = hot[hot.imag >= 0]
        records += [(X.flat[i], Y.flat[i], v.real, abs(v.imag) / (2 * np.pi)) for v in hot]
    return StabilityMap((xn, yn), xs, ys, max_real_of(lam).reshape(X.shape), np.array(records).reshape(-1, 4),
                        tuple(region) if region is not None else (), seconds, fixed)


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
    if finite.size:
        lo, hi = min(finite.min(), -1e-12), max(finite.max(), 1e-12)
        mesh = ax.pcolormesh(smap.x, smap.y, values.T, shading="nearest", cmap="RdBu_r",
                             norm=TwoSlopeNorm(0.0, lo, hi))
        fig.colorbar(mesh, ax=ax, label="max Re λ (1/s)")
        if lo < 0 < hi and min(values.shape) > 1:
            ax.contour(smap.x, smap.y, values.T, levels=[0.0], colors="k", linewidths=1.2)
    ax.set_xlabel(smap.names[0])
    ax.set_ylabel(smap.names[1])
    ax.set_title(title or f"max Re λ; stable at {100 * smap.stable_fraction:.0f} % of the grid")
    if smap.unstable.size:
        points = bx.scatter(smap.unstable[:, 0], smap.unstable[:, 3] / 1e3, c=smap.unstable[:, 1], s=10,
                            cmap="viridis")
        fig.colorbar(points, ax=bx, label=smap.names[1])
    else:
        bx.text(0.5, 0.5, "no unstable mode on the grid", ha="center", va="center", transform=bx.transAxes)
    bx.set_xlabel(smap.names[0])
    bx.set_ylabel("frequency of unstable modes (kHz)")
    bx.set_title("unstable modes (Re λ > 0)")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()


def study_max_real(evaluator, mu, band=None, *, coefficient: str = "mu", points: int = 5, params=None,
                   region=None) -> dict:
    """Max Re for per-application coefficients: the study's step for a matrix model.

    ``mu`` (N,): nominal coefficient per application; ``band``: None or ``(lo, hi)``,
    each (N,) (the epistemic band of each application); the band is sampled at ``points``
    evenly spaced values including both ends. ``coefficient``: the parameter that carries
    the friction coefficient (the Coulomb law's ``mu``); ``params``: further parameters
    (scalars or (N,) arrays, e.g. disc speed per application). Returns ``{"nominal",
    "min", "max"}``, each (N,): max Re at the nominal value and the smallest and largest
    over the band (nominal included). One batched evaluator call.
    """
    mu = np.atleast_1d(np.asarray(mu, dtype=float))
    if mu.ndim != 1:
        raise UserError("mu must be a 1-D array of coefficients", source="study_max_real")
    n = mu.size
    fixed = {name: np.broadcast_to(np.asarray(value, dtype=float), (n,)) for name, value in (params or {}).items()}
    if band is None:
        samples = mu[None, :]
    else:
        lo, hi = (np.broadcast_to(np.asarray(b, dtype=float), (n,)) for b in band)
        if np.any(lo > hi):
            raise UserError("band: lo > hi for some application", source="study_max_real")
        weights = np.linspace(0.0, 1.0, max(int(points), 2))[:, None]
        samples = np.vstack([mu[None, :], lo + weights * (hi - lo)])
    k = samples.shape[0]
    values = {name: np.tile(v, k) for name, v in fixed.items()}
    values[coefficient] = samples.reshape(-1)
    result = evaluator.max_real(values, region).reshape(k, n)
    return {"nominal": result[0], "min": np.nanmin(result, axis=0) if k > 1 else result[0],
            "max": np.nanmax(result, axis=0) if k > 1 else result[0]}
