"""Discovery of an algebraic or slip-memory friction law: the coefficient of friction itself
regressed on a library of speed terms, some with a scanned nonlinear parameter.

The polynomial library of :mod:`.discovery` regresses each measured state's *rate*; it
cannot express a law whose coefficient is a function of the speed (Stribeck) or of an
unmeasured state (rate-and-state). Those are linear in their amplitudes once a nonlinear
parameter is fixed, which is how sparse-regression libraries handle them (a candidate
column per value of the parameter on a grid, the parameter chosen by the selection
criterion, like a library hyperparameter). The output equation

    mu(t) = c_0 + sum_j c_j g_j(t)

is regressed on the raw coefficient (decimated to at most :data:`MAX_ROWS` rows) with the
candidate terms, ``v`` the (smoothed) sliding speed:

* ``1`` (always in: the friction level), ``v`` (viscous), ``log(v)`` (direct effect);
* ``exp(-(v/v_c)^k)`` for k = 0.5, 1, 2 (a Stribeck fall), the characteristic speed
  ``v_c`` scanned on :data:`N_V_C` points;
* ``log(theta)`` with theta the ageing state ``theta' = 1 - v theta / L_c`` integrated
  exactly over the record (held speed per sample), the characteristic slip distance
  ``L_c`` scanned on :data:`N_L_C` points and the state's start ``theta(0) = q L_c / v(0)``
  profiled per application over :data:`Q_GRID` (an application starts wherever the
  previous one and the pause left it).

The names are the library's own (:data:`SPEED_SCALE`, :data:`SLIP_SCALE`; ``v`` stands for
the speed, named by the caller after the law's input): a law's own parameters are matched
onto these terms by structure (:func:`expected_terms`), not by name.

Supports: the constant plus at most two more terms, at most one of them scanned (16).
For each support and grid value every application gives the contiguous-block hold-out
error (the first term of eq. 21, here relative to the application's noise variance, from
the robust spread of raw second differences) and the coefficients. The scanned value is
*common* to the pool: the one of least pooled score (the mean log hold-out error).

Selection over the pool (:func:`select`): a support is admissible when each of its
non-constant coefficients has the same sign in at least ``sign_agreement`` of the
applications (a law's term has a physical sign; a term that absorbs noise or unmodelled
dynamics flips). Among admissible supports the rule of the rate library: the smallest
size whose best score is within ``tolerance`` of the best, then the least complexity (a
scanned term counts 2, others 1), then the lower score. The chosen structure is accepted
only when it explains the coefficient: the median over the pool of the *unexplained
share*, ``max(RSS_holdout/n - sigma^2, 0) / max(var(mu) - sigma^2, sigma^2)`` (the part
of the coefficient's variation beyond noise that the structure leaves on held-out data),
is at most ``max_unexplained``. Otherwise the data lie outside the library and discovery
says so.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

__all__ = ["CoefficientScan", "CoefficientStructure", "SLIP_SCALE", "SPEED", "SPEED_SCALE", "SUPPORTS", "TERMS",
           "expected_terms", "own_selection", "scan", "select", "support_name"]

#: most rows of one application the output equation is regressed on (decimated evenly)
MAX_ROWS = 800
#: the library's scanned parameters: the characteristic speed of a Stribeck fall and the
#: characteristic slip distance of the ageing state
SPEED_SCALE, SLIP_SCALE = "v_c", "L_c"
#: the placeholder of the speed's name in the terms (callers pass the law's input's name)
SPEED = "v"
#: points of the characteristic speed's grid per application: v_c from a fifth of the slowest
#: to five times the fastest speed of the application (a factor ~1.1 per step for a decade of speed)
N_V_C = 48
#: Stribeck exponents
K_GRID = (0.5, 1.0, 2.0)
#: points of the slip distance's grid per application: L_c from twice the largest slip of
#: one sample (below it theta is at its steady state L_c/v and log(theta) is log(v)) to ten
#: times the application's slip
N_L_C = 32
#: start of the ageing state, theta(0) = q * L_c / v(0)
Q_GRID = np.geomspace(1e-2, 1e2, 9)

FIXED = ("1", "{v}", "log({v})")
FAMILIES = tuple(f.replace("{scale}", SPEED_SCALE) for f in
                 ("exp(-({v}/{scale})**0.5)", "exp(-({v}/{scale}))", "exp(-({v}/{scale})**2)")) + ("log(theta)",)
TERMS = FIXED + FAMILIES


def _supports():
    out = []
    for r in range(0, 3):
        for extra in itertools.combinations((1, 2), r):
            out.append(((0,) + extra, None))
    for r in range(0, 2):
        for extra in itertools.combinations((1, 2), r):
            for f in range(len(FAMILIES)):
                out.append(((0,) + extra, f))
    return tuple(sorted(out, key=lambda s: (len(s[0]) + (s[1] is not None), s[1] is not None)))


#: every support: (fixed column indices, family index or None)
SUPPORTS = _supports()


def support_name(support, speed: str = SPEED) -> list[str]:
    """The support's term names with the speed's own name."""
    fixed, family = support
    names = [FIXED[i] for i in fixed] + ([FAMILIES[family]] if family is not None else [])
    return [n.format(v=speed) for n in names]


def _family_parameter(family: int) -> str:
    return SLIP_SCALE if FAMILIES[family] == "log(theta)" else SPEED_SCALE


def _complexity(support) -> float:
    fixed, family = support
    return (len(fixed) - 1) + (2.0 if family is not None else 0.0)


def _size(support) -> int:
    return len(support[0]) + (support[1] is not None)


@dataclass
class CoefficientScan:
    """One application, per support (index into :data:`SUPPORTS`), at the scanned value of
    least hold-out error: ``error`` (hold-out mean square over the noise variance),
    ``coef`` (list of coefficient arrays, data units), ``unexplained`` (share), ``value``
    (the scanned v_c or L_c, NaN without a scanned term), ``q`` (theta(0) v(0) / L_c, NaN
    without the state); ``sigma`` the noise level, ``n`` rows used, ``variation`` the
    speed's std / rms."""

    application: int
    error: np.ndarray
    coef: list
    unexplained: np.ndarray
    value: np.ndarray
    q: np.ndarray
    sigma: float
    n: int
    variation: float


def _ageing_log_theta(slip: np.ndarray, dt: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(log P, S)`` per L_c of ``grid`` at the samples of ``slip`` (cumulative sliding
    distance) with steps ``dt``: theta(t_n) = theta0 exp(-S_n) + exp(log P_n), the exact
    solution of theta' = 1 - v theta / L_c with the speed constant over each step."""
    x = np.diff(slip)[None, :] / grid[:, None]                          # (m, n-1) slip per step / L_c
    S = np.concatenate([np.zeros((grid.size, 1)), np.cumsum(x, axis=1)], axis=1)
    with np.errstate(divide="ignore"):
        factor = np.where(x > 1e-12, -np.expm1(-x) / np.maximum(x, 1e-300), 1.0 - 0.5 * x)
        log_b = np.log(dt)[None, :] + np.log(factor)
    lse = np.logaddexp.accumulate(log_b + S[:, 1:], axis=1) - S[:, 1:]
    log_p = np.concatenate([np.full((grid.size, 1), -np.inf), lse], axis=1)
    return log_p, S


def _noise_sigma(mu: np.ndarray) -> float:
    """Robust noise level of a raw series from its second differences (white noise: var 6 sigma^2)."""
    d2 = mu[2:] - 2.0 * mu[1:-1] + mu[:-2]
    d2 = d2[np.isfinite(d2)]
    if d2.size < 10:
        return float("nan")
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def scan(app_id: int, time: np.ndarray, speed: np.ndarray, mu: np.ndarray, n_blocks: int = 5) -> CoefficientScan:
    """:class:`CoefficientScan` of one application: ``speed`` smoothed (every sample),
    ``mu`` raw (NaN where not observed), ``time`` (s)."""
    time = np.asarray(time, dtype=np.float64)
    v = np.asarray(speed, dtype=np.float64)
    mu = np.asarray(mu, dtype=np.float64)
    vmax = float(np.nanmax(np.abs(v))) if v.size else 0.0
    v = np.maximum(np.nan_to_num(v, nan=0.0), 1e-6 * vmax if vmax > 0 else 1e-12)
    sigma = _noise_sigma(mu)
    observed = np.flatnonzero(np.isfinite(mu))
    stride = max(1, -(-observed.size // MAX_ROWS))
    rows = observed[::stride]
    y = mu[rows]
    vr = v[rows]
    rms = float(np.sqrt(np.mean(vr * vr))) if vr.size else 0.0
    variation = float(np.std(vr)) / rms if rms > 0 else 0.0
    X = np.column_stack([np.ones(rows.size), vr, np.log(vr)])
    v_c = np.geomspace(0.2 * float(vr.min()), 5.0 * float(vr.max()), N_V_C)
    dt = np.diff(time)
    dt = np.where(np.isfinite(dt) & (dt > 0), dt, 0.0)
    slip = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
    step = float(np.max(np.diff(slip))) if dt.size else 0.0
    l_c = np.geomspace(max(2.0 * step, 1e-4 * slip[-1], 1e-300), max(10.0 * slip[-1], 4.0 * step, 1e-300), N_L_C)
    at = np.concatenate([[0], rows]) if rows.size and rows[0] != 0 else rows
    ageing = _Ageing(slip[at], np.maximum(np.diff(time[at]), 0.0), float(v[0]), at.size != rows.size)
    stribeck = [(lambda vals, k=k: _stribeck(vr, vals, k)) for k in K_GRID]
    # interleaved folds (every n_blocks-th row): contiguous blocks would extrapolate a term
    # that is active in one part of the record only (a Stribeck fall at the end of a stop
    # from a high speed) and score the law's own term worse than a constant
    blocks = [np.arange(j, rows.size, n_blocks) for j in range(min(n_blocks, rows.size))]
    noise = sigma * sigma if np.isfinite(sigma) and sigma > 0 else float(np.var(y)) * 1e-6 + 1e-30
    var_y = float(np.var(y))

    def fit(fixed, Z):
        return _fit_support(X[:, fixed], Z, y, blocks, noise, var_y)

    m = len(SUPPORTS)
    error, unexplained, value, qs, coef = np.empty(m), np.empty(m), np.full(m, np.nan), np.full(m, np.nan), []
    for s, (fixed, family) in enumerate(SUPPORTS):
        if family is None:
            e, c, u, _ = fit(fixed, None)
            error[s], unexplained[s] = e[0], u[0]
            coef.append(c[0])
            continue
        if FAMILIES[family] == "log(theta)":
            (e, c, u), value[s], qs[s] = ageing.profile(lambda Z, f=fixed: fit(f, Z), l_c)
        else:
            (e, c, u), value[s] = _profile_1d(lambda vals, f=fixed, fam=family: fit(f, stribeck[fam](vals)), v_c)
        error[s], unexplained[s] = e, u
        coef.append(c)
    return CoefficientScan(int(app_id), error, coef, unexplained, value, qs, sigma, int(rows.size), variation)


#: refinement of a scanned parameter: rounds of points between the neighbours of the best
REFINE_ROUNDS, REFINE_POINTS = 2, 9


def _stribeck(v: np.ndarray, v_c: np.ndarray, k: float) -> np.ndarray:
    with np.errstate(over="ignore", under="ignore"):
        return np.exp(-(v[None, :] / np.asarray(v_c)[:, None]) ** k)


def _bracket(grid: np.ndarray, i: int) -> tuple[float, float]:
    return float(grid[max(i - 1, 0)]), float(grid[min(i + 1, grid.size - 1)])


def _profile_1d(fit, grid: np.ndarray):
    """Least residual over ``grid`` (log-spaced), refined between the best point's
    neighbours: ((hold-out error, coefficients, unexplained share), value)."""
    best = None
    for r in range(REFINE_ROUNDS + 1):
        e, c, u, rss = fit(grid)
        i = int(np.argmin(rss))
        if best is None or rss[i] <= best[0]:
            best = (rss[i], (e[i], c[i], u[i]), float(grid[i]))
        if r < REFINE_ROUNDS:
            lo, hi = _bracket(grid, i)
            grid = np.geomspace(lo, hi, REFINE_POINTS)
    return best[1], best[2]


class _Ageing:
    """The ageing state's log(theta) at the used rows for any (L_c, q) (theta(0) = q L_c / v(0))."""

    def __init__(self, slip, dt, v0: float, drop_first: bool):
        self.slip, self.dt, self.v0, self.drop = slip, dt, v0, drop_first
        self._grid = None

    def columns(self, l_c: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(len(l_c) * len(q), rows), L_c-major."""
        log_p, S = _ageing_log_theta(self.slip, self.dt, np.asarray(l_c, dtype=np.float64))
        if self.drop:
            log_p, S = log_p[:, 1:], S[:, 1:]
        theta0 = np.log(np.asarray(q)[None, :] * np.asarray(l_c)[:, None] / self.v0)
        return np.logaddexp(theta0[:, :, None] - S[:, None, :], log_p[:, None, :]).reshape(-1, S.shape[1])

    def profile(self, fit, l_c: np.ndarray):
        """Least residual over the grid of (L_c, q), then L_c, q and L_c refined in turn:
        ((hold-out error, coefficients, unexplained share), L_c, q)."""
        if self._grid is None:                        # the grid's columns are shared by the supports
            self._grid = self.columns(l_c, Q_GRID)
        e, c, u, rss = fit(self._grid)
        i = int(np.argmin(rss))
        best = (rss[i], (e[i], c[i], u[i]), float(l_c[i // Q_GRID.size]), float(Q_GRID[i % Q_GRID.size]))
        d_lo, d_hi = _bracket(l_c, i // Q_GRID.size)
        q_lo, q_hi = _bracket(Q_GRID, i % Q_GRID.size)
        for what in ("l_c", "q", "l_c"):
            if what == "l_c":
                grid = np.geomspace(d_lo, d_hi, REFINE_POINTS)
                e, c, u, rss = fit(self.columns(grid, np.array([best[3]])))
            else:
                grid = np.geomspace(q_lo, q_hi, REFINE_POINTS)
                e, c, u, rss = fit(self.columns(np.array([best[2]]), grid))
            j = int(np.argmin(rss))
            if rss[j] <= best[0]:
                best = (rss[j], (e[j], c[j], u[j]), float(grid[j]) if what == "l_c" else best[2],
                        float(grid[j]) if what == "q" else best[3])
            if what == "l_c":
                d_lo, d_hi = _bracket(grid, j)
            else:
                q_lo, q_hi = _bracket(grid, j)
        return best[1], best[2], best[3]


def _fit_support(A: np.ndarray, Z: np.ndarray | None, y: np.ndarray, blocks, noise: float, var_y: float):
    """Least squares of ``y`` on ``[A, z]`` for each row ``z`` of ``Z`` (g, rows), or on ``A``
    alone: the hold-out error over the noise variance, the coefficients, the unexplained
    share and the residual sum of squares on all rows (one value per design)."""
    a_scale = np.sqrt(np.mean(A * A, axis=0))
    a_scale = np.where(a_scale > 0, a_scale, 1.0)
    An = A / a_scale
    if Z is None:
        Zn, z_scale = np.zeros((1, 0)), np.ones((1, 0))
    else:
        z_scale = np.sqrt(np.mean(Z * Z, axis=1))
        z_scale = np.where(z_scale > 0, z_scale, 1.0)[:, None]
        Zn = Z / z_scale
    g = 1 if Z is None else Z.shape[0]
    p0 = A.shape[1]
    p = p0 + (Z is not None)

    def normal(b):
        G = np.empty((g, p, p))
        h = np.empty((g, p))
        G[:, :p0, :p0] = An[b].T @ An[b]
        h[:, :p0] = An[b].T @ y[b]
        if Z is not None:
            AZ = An[b].T @ Zn[:, b].T                                     # (p0, g)
            G[:, :p0, p0] = AZ.T
            G[:, p0, :p0] = AZ.T
            G[:, p0, p0] = np.einsum("gr,gr->g", Zn[:, b], Zn[:, b])
            h[:, p0] = Zn[:, b] @ y[b]
        return G, h, float(y[b] @ y[b]), b.size

    parts = [normal(b) for b in blocks]
    G = sum(P[0] for P in parts)
    h = sum(P[1] for P in parts)
    yy = sum(P[2] for P in parts)
    ridge = 1e-10 * np.trace(G, axis1=1, axis2=2)[:, None, None] / p * np.eye(p)[None]
    held, n_held = np.zeros(g), 0
    for Gi, hi, yyi, ni in parts:
        xi = np.linalg.solve(G - Gi + ridge, (h - hi)[..., None])[..., 0]
        held += np.maximum(yyi - 2.0 * np.einsum("gp,gp->g", xi, hi) + np.einsum("gp,gpq,gq->g", xi, Gi, xi), 0.0)
        n_held += ni
    xi = np.linalg.solve(G + ridge, h[..., None])[..., 0]
    rss = np.maximum(yy - 2.0 * np.einsum("gp,gp->g", xi, h) + np.einsum("gp,gpq,gq->g", xi, G, xi), 0.0)
    mse = held / max(n_held, 1)
    err = np.maximum(mse / noise, 1e-12)
    unexplained = np.maximum(mse - noise, 0.0) / max(var_y - noise, noise)
    scale = np.concatenate([np.broadcast_to(a_scale, (g, p0)), z_scale.reshape(g, -1)], axis=1)
    return err, xi / scale, unexplained, rss


@dataclass
class CoefficientStructure:
    """The structure selected over a pool of applications.

    ``support``: index into :data:`SUPPORTS` or None (outside the library); ``terms``:
    names (None outside; ``best_terms`` then names the best candidate); ``parameter``:
    (name, median over the pool, lower and upper quartile) of the scanned parameter
    (``v_c`` or ``L_c``; profiled per application) or None; ``score``: pooled mean log
    hold-out error over noise; ``sign_agreement`` per non-constant term; ``unexplained``:
    median unexplained share; ``n_applications``; ``frequency``: share of bootstrap
    resamples of the applications giving the same verdict and structure; ``candidates``:
    one row per support; ``reason``: why outside the library; ``coefficients``: mean over
    the pool per term; ``per_application``: {application: (terms or None, scanned value)}
    of the applications' own selections; ``pooled``: False where too few applications (or
    pooling off) left no pooled verdict.
    """

    support: int | None
    terms: list | None
    parameter: tuple | None
    score: float
    sign_agreement: dict
    unexplained: float
    n_applications: int
    frequency: float = float("nan")
    candidates: list = field(default_factory=list)
    reason: str = ""
    coefficients: dict = field(default_factory=dict)
    per_application: dict = field(default_factory=dict)
    best_terms: list | None = None
    pooled: bool = True

    @property
    def found(self) -> bool:
        return self.support is not None

    def law(self, speed: str = SPEED) -> str:
        """The structure as a law the user can read, with the scanned value."""
        if self.support is None:
            return "outside the library"
        parts = []
        for name in self.terms:
            c = self.coefficients.get(name, math.nan)
            text = name
            if self.parameter is not None and f"/{SPEED_SCALE})" in name:
                text = name.replace(f"/{SPEED_SCALE})", f"/{self.parameter[1]:.3g})")
            elif self.parameter is not None and name == "log(theta)":
                text = f"log(theta) [theta' = 1 - {speed}*theta/{self.parameter[1]:.3g}]"
            parts.append(f"{c:.4g}" if name == "1" else f"{c:.4g}*{text}")
        return "mu = " + " + ".join(parts)


def _choose(F, agree, complexity, sign_agreement, tolerance):
    """Support index by the module rule from pooled scores ``F`` (per support) and sign
    agreements ``agree``, or None when nothing is admissible."""
    ok = agree >= sign_agreement
    if not ok.any():
        return None
    sizes = np.array([_size(sup) for sup in SUPPORTS])
    top = float(F[ok].min())
    limit = top + math.log1p(tolerance)
    size = int(sizes[ok & (F <= limit)].min())
    near = np.flatnonzero(ok & (F <= limit) & (sizes == size))
    return int(min(near, key=lambda s: (complexity[s], F[s])))


def _pooled(E, signs, V, w, max_spread):
    """(F, admissibility measure) per support from log errors ``E`` (apps, supports),
    coefficient signs ``signs`` (list per support of (apps, terms - 1)) and scanned values
    ``V`` (apps, supports) with weights ``w``: the measure is the sign agreement, set to
    -1 where the scanned value's quartile ratio exceeds ``max_spread``."""
    n = w.sum()
    F = w @ E / n
    agree = np.ones(len(SUPPORTS))
    for s, sg in enumerate(signs):
        if sg.shape[1]:
            pos = w @ sg / n
            agree[s] = float(np.min(np.maximum(pos, 1.0 - pos)))
        if SUPPORTS[s][1] is not None and _spread(V[:, s], w) > max_spread:
            agree[s] = -1.0
    return F, agree


def _spread(values: np.ndarray, w: np.ndarray) -> float:
    """Upper over lower quartile of positive values with weights ``w`` (inf when undefined)."""
    keep = (w > 0) & np.isfinite(values) & (values > 0)
    if not keep.any():
        return math.inf
    x, ww = values[keep], w[keep]
    return float(_weighted_quantile(x, ww, 0.75) / _weighted_quantile(x, ww, 0.25))


def select(scans, sign_agreement: float = 0.9, tolerance: float = 0.1, max_unexplained: float = 0.2,
           n_bootstrap: int = 50, seed: int = 0, speed: str = SPEED, max_spread: float = 2.0) -> CoefficientStructure:
    """The pooled structure of a list of :class:`CoefficientScan` (module doc)."""
    complexity = np.array([_complexity(s) for s in SUPPORTS])
    n = len(scans)
    per_app = {sc.application: _own(sc, complexity, tolerance, max_unexplained, speed) for sc in scans}
    if n == 0:
        return CoefficientStructure(None, None, None, math.nan, {}, math.nan, 0, reason="no application to pool")
    pool = _Pool(scans, complexity, sign_agreement, tolerance, max_unexplained, max_spread)
    ones = np.ones(n)
    F, agree = pool.pooled(ones)
    chosen = pool.choose(F, agree)
    verdict = pool.verdict(chosen, ones)
    freq = pool.frequency(chosen, verdict, n_bootstrap, seed)
    candidates = _candidates(pool, F, agree, chosen, speed)
    if chosen is None:
        return CoefficientStructure(None, None, None, math.nan, {}, math.nan, n, freq, candidates,
                                    f"no support has coefficients of one sign in >= {sign_agreement:.0%} of the "
                                    f"{n} applications and a scanned parameter that agrees across them (quartile "
                                    f"ratio <= {max_spread:g})", per_application=per_app)
    structure = _structure(pool, chosen, float(F[chosen]), verdict[1], freq, candidates, speed)
    structure.per_application = per_app
    if not verdict[0]:
        _refuse(structure, max_unexplained)
    return structure


class _Pool:
    """The scans of a pool as arrays (log errors ``E``, unexplained shares ``U``, coefficient
    signs ``signs`` per support, scanned values ``V``) and the selection rules on them."""

    def __init__(self, scans, complexity, sign_agreement, tolerance, max_unexplained, max_spread):
        n = len(scans)
        self.scans, self.complexity = scans, complexity
        self.sign_agreement, self.tolerance = sign_agreement, tolerance
        self.max_unexplained, self.max_spread = max_unexplained, max_spread
        self.E = np.log(np.array([sc.error for sc in scans]))
        self.U = np.array([sc.unexplained for sc in scans])
        self.signs = [np.array([sc.coef[s][1:] > 0 for sc in scans], dtype=np.float64).reshape(n, -1)
                      for s in range(len(SUPPORTS))]
        self.V = np.array([sc.value for sc in scans])

    def pooled(self, w):
        return _pooled(self.E, self.signs, self.V, w, self.max_spread)

    def choose(self, F, agree):
        return _choose(F, agree, self.complexity, self.sign_agreement, self.tolerance)

    def verdict(self, chosen, w):
        return _verdict(self.U, chosen, w, self.max_unexplained)

    def frequency(self, chosen, verdict, n_bootstrap: int, seed: int) -> float:
        """Share of ``n_bootstrap`` Poisson resamples of the applications giving the same
        verdict (and, when adequate, the same support); NaN without resamples."""
        if not n_bootstrap:
            return math.nan
        same = 0
        rngs = [np.random.default_rng([seed, sc.application & 0xFFFFFFFF]) for sc in self.scans]
        W = np.array([r.poisson(1.0, n_bootstrap) for r in rngs], dtype=np.float64).T    # (B, apps)
        for w in W:
            if w.sum() == 0:
                continue
            cb = self.choose(*self.pooled(w))
            vb = self.verdict(cb, w)
            same += (vb[0] == verdict[0]) and (not verdict[0] or cb == chosen)
        return same / n_bootstrap


def _candidates(pool: _Pool, F, agree, chosen, speed: str) -> list[dict]:
    """One row per support: its terms, scanned parameter, pooled score and rules."""
    ones = np.ones(len(pool.scans))
    rows = []
    for s, sup in enumerate(SUPPORTS):
        scanned = sup[1] is not None
        rows.append({"terms": " + ".join(support_name(sup, speed)),
                     "scanned": _family_parameter(sup[1]) if scanned else "",
                     "scanned_median": float(np.median(pool.V[:, s])) if scanned else math.nan,
                     "scanned_spread": _spread(pool.V[:, s], ones) if scanned else math.nan,
                     "score": float(F[s]), "sign_agreement": float(max(agree[s], 0.0)),
                     "unexplained": float(np.median(pool.U[:, s])),
                     "admissible": bool(agree[s] >= pool.sign_agreement), "chosen": s == chosen})
    return rows


def _structure(pool: _Pool, chosen: int, score: float, unexplained: float, freq: float, candidates,
               speed: str) -> CoefficientStructure:
    """The :class:`CoefficientStructure` of the chosen support over the pool."""
    sup = SUPPORTS[chosen]
    names = support_name(sup, speed)
    parameter = None
    if sup[1] is not None:
        parameter = (_family_parameter(sup[1]), *(float(x) for x in np.percentile(pool.V[:, chosen], [50, 25, 75])))
    mean = np.mean([sc.coef[chosen] for sc in pool.scans], axis=0)
    positive = np.mean(pool.signs[chosen], axis=0)
    agreement = {t: float(max(positive[i], 1.0 - positive[i])) for i, t in enumerate(names[1:])}
    return CoefficientStructure(chosen, names, parameter, score, agreement, unexplained, len(pool.scans), freq,
                                candidates, coefficients=dict(zip(names, (float(x) for x in mean))))


def _refuse(structure: CoefficientStructure, max_unexplained: float) -> None:
    """Mark an inadequate best candidate as outside the library, naming it."""
    names = structure.terms
    structure.reason = (f"the best candidate, mu ~ {' + '.join(names)}, leaves {structure.unexplained:.0%} of the "
                        f"coefficient's variation beyond noise unexplained (median over {structure.n_applications} "
                        f"applications; accepted <= {max_unexplained:.0%})")
    structure.support, structure.terms, structure.best_terms = None, None, names


def _verdict(U, chosen, w, max_unexplained):
    """(adequate, weighted median unexplained share) of the chosen support."""
    if chosen is None:
        return False, math.nan
    keep = w > 0
    med = float(_weighted_quantile(U[keep, chosen], w[keep], 0.5))
    return med <= max_unexplained, med


def _weighted_quantile(x, w, q: float):
    """The weighted ``q`` quantile of ``x`` (weights ``w``): the first sorted value whose
    cumulative weight reaches ``q`` of the total."""
    order = np.argsort(x)
    cw = np.cumsum(w[order])
    return x[order][min(int(np.searchsorted(cw, q * cw[-1])), x.size - 1)]


def own_selection(sc: CoefficientScan, tolerance: float = 0.1, max_unexplained: float = 0.2, speed: str = SPEED):
    """(terms or None, scanned value or NaN) of one application's own selection: the size
    rule on its own scores, no sign rule; None when it leaves more than ``max_unexplained``."""
    return _own(sc, np.array([_complexity(s) for s in SUPPORTS]), tolerance, max_unexplained, speed)


def _own(sc: CoefficientScan, complexity, tolerance, max_unexplained, speed):
    chosen = _choose(np.log(sc.error), np.ones(len(SUPPORTS)), complexity, 0.0, tolerance)
    if chosen is None or sc.unexplained[chosen] > max_unexplained:
        return None, math.nan
    return support_name(SUPPORTS[chosen], speed), float(sc.value[chosen])


def expected_terms(law, speed: str) -> list[str] | None:
    """The law's coefficient as terms of this library (names as :func:`support_name`, the
    speed the law's input ``speed``), or None when the coefficient is a state (a rate law) or
    has a term the library lacks. Matched by structure: the law's own names of the
    characteristic speed or slip distance do not matter."""
    expr = law.coefficient
    state_names = {s.name for s in law.states}
    if expr.is_Symbol and expr.name in state_names:
        return None
    rates = {s.name: law.rates[i] for i, s in enumerate(law.states)}
    v = next((s for s in law.inputs if s.name == speed), None)
    positive = {s: sp.Symbol(s.name, positive=True) for s in expr.free_symbols}
    e = sp.expand(sp.expand_log(expr.xreplace(positive), force=True)).xreplace({p: s for s, p in positive.items()})
    found = set()
    for term in sp.Add.make_args(e):
        dep = [s for s in term.free_symbols if s == v or s.name in state_names]
        if not dep:
            found.add("1")
            continue
        _, f = term.as_independent(*dep, as_Add=False)
        name = _classify(f, v, state_names, rates, speed)
        if name is None:
            return None
        found.add(name)
    if "1" not in found:
        return None
    order = list(support_name(((0, 1, 2), None), speed)) + [support_name(((), i), speed)[0]
                                                           for i in range(len(FAMILIES))]
    return [t for t in order if t in found]


def _classify(f, v, state_names, rates, speed):
    if v is not None and f == v:
        return support_name(((1,), None), speed)[0]
    if isinstance(f, sp.log) and v is not None and f.args[0] == v:
        return support_name(((2,), None), speed)[0]
    if isinstance(f, sp.exp) and v is not None:
        coef, dep = f.args[0].as_independent(v, as_Add=False)
        base, k = dep.as_base_exp()
        if base == v and coef.could_extract_minus_sign() and float(k) in K_GRID:
            return support_name(((), K_GRID.index(float(k))), speed)[0]
        return None
    if isinstance(f, sp.log) and f.args[0].is_Symbol and f.args[0].name in state_names:
        rate = rates.get(f.args[0].name)
        theta = f.args[0]
        if rate is not None and v is not None:
            r = sp.expand(rate)
            rest = sp.expand(r - 1)
            coef, dep = rest.as_independent(v, theta, as_Add=False)
            if sp.simplify(dep - v * theta) == 0 and coef.could_extract_minus_sign():
                return "log(theta)"
    return None
