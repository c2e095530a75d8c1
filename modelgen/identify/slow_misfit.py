"""The slow misfit of a procedure's fits, estimated from the procedure itself.

A law fitted to one application misses what varies slowly within it — a friction level that
wanders (pad memory, a transfer film), a cycle, a sensor that drifts — and takes part of it
into its parameters. That part leaves no trace in the application's residual, but the rest
does, and the error is random from one application to the next with a size common to the
procedure, so the procedure's applications together show it. Per output the slow error is
modelled as ``Σ_q c_q P_q(s)``, ``P_q`` the Legendre polynomial of degree q = 1 …
:data:`DEGREE` over the application (s its time mapped onto [-1, 1]; degree 0 is the
application's level, which its parameters are), with coefficients of covariance ``v S``,
one variance ``v`` per output and procedure: ``S`` (:func:`stationary_shape`) that of a
stationary error of flat spectrum over 0.25 … 8 cycles per application, whose coefficients
are correlated (a cycle is a few degrees that move together and partly cancel in the
parameters); ``pool(..., spectrum="white")``, the fits' model before, takes ``S = I``
(independent degrees of one variance), which makes the parameters that see slow structure
(Ostermeyer's ε, T0; Stribeck's) conservative where the misfit is a cycle
(docs/identification.md, *A stationary slow misfit*). The residual's components on that
basis, ``u = Bᵀr``, have

    E[u uᵀ] = v G S G + σ² G,   G = Bᵀ(I − Π)B

(``B`` the basis in the residual's rows, weighted like them; Π the projector on the
Jacobian's column space: the part of the error the unknowns absorbed is missing from the
residual; σ² the noise's level at low frequency, from the residual's first differences).
Summed over the procedure's ``ok`` applications this is linear in ``v``: a least squares
over the Q² entries (:func:`pool`). A law with several outputs pools them together
(:func:`_joint_variances`): one output's slow error moves the unknowns the outputs share and
so leaves a trace in the others' residuals (the Ostermeyer coefficient's patch cycles in the
temperature's, through γ T_p), which per output would be counted again as theirs. Each
application's unknowns then move by ``D c``, ``D = H⁺JᵀB``, and their covariance gains ``v D S Dᵀ`` — the sandwich of
:func:`.covariance.sandwich` with the known meat ``v JᵀB S BᵀJ`` (:func:`.covariance.sensitivity`
gives ``D`` with its pseudo-inverse). A test: the estimate is kept where it exceeds
:data:`SIGNIFICANCE` standard errors of itself under noise alone, else 0 (``white``: a
shrinkage, the estimate less as many, floored at 0) — a procedure whose data carry no slow
misfit, or too few applications to tell it from the noise, keeps the noise's standard
errors.

A candidate the fits do not use, ``pool(..., ramp=True)``, gives the ramp (degree 1) a
variance of its own (:func:`ramp_variance`): right for rate-and-state on procedures of 24
applications, not on 6, and wrong where the slow misfit is not a ramp (Ostermeyer output
error, Stribeck; docs/identification.md, *The ramp's own variance*).

Per application (:func:`statistics`, where the fit ran: a (Q,)-vector, two (Q, Q) matrices
and the (k, Q) sensitivity per output) and per procedure (:func:`apply`, on the records,
once every fit is back). Least-squares strategies only (output error, algebraic least
squares: a residual in the outputs' units); equation error's residual is a derivative and
keeps its noise-only covariance (docs/identification.md, *Standard errors*).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.polynomial.legendre import legvander

from .covariance import sensitivity

__all__ = ["DEGREE", "SIGNIFICANCE", "statistics", "pool", "ramp_variance", "added_covariance", "apply", "KEY",
           "SPECTRA", "SPECTRUM", "stationary_shape"]

#: degrees of the slow basis (Legendre polynomials of degree 1 … DEGREE per output)
DEGREE = 10
#: an estimated variance within this many of its null standard errors of 0 is taken as 0
SIGNIFICANCE = 2.0
#: an application whose residual keeps less than this share of the ramp's squared norm tells
#: nothing of the ramp (the unknowns contain it): :func:`ramp_variance` skips it
ABSORBED = 1e-8
#: the diagnostics key of an application's statistics
KEY = "slow_misfit"
#: :func:`pool`'s models of the slow error's coefficients: ``stationary`` (the fits': a
#: stationary error of flat spectrum over :data:`STATIONARY_BAND`, its coefficients
#: correlated, :func:`stationary_shape`) and ``white`` (independent, one variance for every
#: degree: the fits' before)
SPECTRA = ("stationary", "white")
#: the fits' model (:func:`apply`)
SPECTRUM = "stationary"
#: the band of the ``stationary`` candidate, in cycles per application
STATIONARY_BAND = (0.25, 8.0)


def _legendre(times: np.ndarray, degree: int) -> np.ndarray:
    """(n, degree): Legendre polynomials of degree 1 … ``degree`` at ``times`` mapped onto [-1, 1]."""
    t = np.asarray(times, dtype=np.float64)
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    x = 2.0 * (t - t[0]) / span - 1.0 if span > 0 else np.zeros(t.size)
    return legvander(x, degree)[:, 1:]


def _low_frequency_level(x: np.ndarray) -> float:
    """The noise's spectral level at low frequency (its long-run variance) from a residual
    series ``x`` that also holds slow structure: from its first differences, which remove
    the slow part, robustly (median absolute deviation) — ``var(Δe) = 2σ²(1 − ρ)`` and
    ``corr(Δe_t, Δe_{t−1}) = −(1 − ρ)/2`` for AR(1) noise of correlation ρ, whose long-run
    variance is ``σ² (1 + ρ)/(1 − ρ)``."""
    d = np.diff(x)
    if d.size < 8:
        return float(np.mean(x * x)) if x.size else 0.0
    scale = 1.4826 * np.median(np.abs(d - np.median(d)))
    var_d = scale * scale
    a, b = d[:-1], d[1:]
    den = float(np.sqrt((a @ a) * (b @ b)))
    corr = float(a @ b / den) if den > 0 else -0.5
    rho = float(np.clip(1.0 + 2.0 * corr, -0.5, 0.9))
    return var_d / (2.0 * (1.0 - rho)) * (1.0 + rho) / (1.0 - rho)


def _layout(est):
    """(times (T,), weights W (p, T), outputs) of a least-squares fit's residual rows
    (sample-major, row ``t·p + o``), or None."""
    W = getattr(est, "W_", None)
    sol = getattr(est, "solution_", None)
    if W is None or sol is None or getattr(sol, "J", None) is None:
        return None
    grid = getattr(est, "grid_", None)
    times = np.asarray(grid.time, dtype=np.float64) if grid is not None else np.arange(W.shape[1], dtype=np.float64)
    outputs = list(est.law.outputs) if grid is not None else ["coefficient"]
    if len(outputs) != W.shape[0]:
        outputs = [f"output{o}" for o in range(W.shape[0])]
    return times, np.asarray(W, dtype=np.float64), outputs


def statistics(est, degree: int = DEGREE) -> dict | None:
    """One least-squares fit's share of the procedure's estimate: per output its residual's
    components on the slow basis ``u`` (p, Q), ``G`` (p, Q, Q), the basis' squared norms
    ``norm`` (p, Q) (``diag BᵀB``), the noise's low-frequency
    level ``noise`` (p,) and the parameters' sensitivity ``D`` (p, k, Q) in the parameters'
    units (``params``: their names, the fit's free parameters); with more than one output
    also the full ``cross`` (pQ, pQ) ``G`` and ``parts`` (p, pQ, pQ), output o's noise in
    every component, ``((I − Π)B)_oᵀ((I − Π)B)_o`` over output o's rows
    (:func:`_joint_variances`). None without a residual layout or a covariance."""
    layout = _layout(est)
    if layout is None or est.covariance_ is None or getattr(est, "transform_", None) is None:
        return None
    times, W, outputs = layout
    sol = est.solution_
    J = np.asarray(sol.J, dtype=np.float64)
    r = np.asarray(sol.r, dtype=np.float64)
    p, T = W.shape
    if r.size != p * T or T < 2 * degree + 2:
        return None
    P = _legendre(times, degree)
    B = np.zeros((r.size, p * degree))
    for o in range(p):
        B[o::p, o * degree:(o + 1) * degree] = W[o][:, None] * P
    D, G, kept = sensitivity(J, B, est.options.rcond, kept=True)
    names = list(est.transform_.names)
    k = len(names)
    factor = est.transform_.jacobian_factor(sol.theta[:k])
    D = D[:k] * factor[:, None]
    u = B.T @ r
    noise = np.empty(p)
    for o in range(p):
        seen = W[o] > 0
        noise[o] = _low_frequency_level(r[o::p][seen])
    blocks = [slice(o * degree, (o + 1) * degree) for o in range(p)]
    norm = np.einsum("mq,mq->q", B, B)
    out = {"outputs": outputs, "params": names, "degree": degree,
           "u": np.stack([u[b] for b in blocks]), "G": np.stack([G[b, b] for b in blocks]),
           "noise": noise, "D": np.stack([D[:, b] for b in blocks]), "norm": np.stack([norm[b] for b in blocks])}
    if p > 1:
        # what one output's slow error leaves in the other outputs' residual (the unknowns they
        # share move with it), and each output's noise in every output's components
        out["cross"] = G
        out["parts"] = np.stack([kept[o::p].T @ kept[o::p] for o in range(p)])
    return out


def pool(stats: list, significance: float = SIGNIFICANCE, ramp: bool = False, spectrum: str = SPECTRUM) -> dict:
    """The procedure's slow-error covariance per output, name -> (Q, Q) ``v S`` (``spectrum``
    ``stationary``, the fits': ``S`` of :func:`stationary_shape`) or (Q,) (``white``: one
    variance ``v`` for every degree, ``S = I``), from the :func:`statistics` of its
    applications (None entries skipped): the method of moments over every entry of the summed
    second moments,

        Σ_a (u uᵀ − σ² G) = v Σ_a G S G   (least squares over the Q² entries),

    kept where it exceeds ``significance`` times its standard error under noise alone (``u``
    Gaussian of covariance ``σ² G``: ``cov(u_i u_j, u_k u_l) = C_ik C_jl + C_il C_jk``), else
    0; ``white``: reduced by as many and floored at 0 (the fits' before). ``stationary``
    with several outputs (each fit's statistics carrying their cross terms): the outputs
    together, :func:`_joint_variances`.

    ``ramp`` (a candidate, not used by the fits: docs/identification.md, *The ramp's own
    variance*): the ramp (degree 1) gets its own variance (:func:`ramp_variance`), ``v`` is
    that of degrees 2 … Q (``white``, whatever ``spectrum``)."""
    if spectrum not in SPECTRA:
        raise ValueError(f"spectrum: {spectrum!r} is not one of {', '.join(SPECTRA)}")
    stats = [s for s in stats if s is not None]
    if not stats:
        return {}
    if not ramp and spectrum == "stationary" and _joint(stats):
        return _joint_variances(stats, significance)
    out = {}
    for o, name in enumerate(stats[0]["outputs"]):
        mine = [s for s in stats if len(s["outputs"]) > o and s["outputs"][o] == name]
        G = np.stack([s["G"][o] for s in mine])                    # (n, Q, Q)
        noise = np.array([s["noise"][o] for s in mine])
        u = np.stack([s["u"][o] for s in mine])
        v = _output_variance(u, G, noise, significance, ramp, spectrum, mine, o)
        if v is not None:
            out[name] = v
    return out


def _output_variance(u, G, noise, significance: float, ramp: bool, spectrum: str, mine: list, o: int):
    """One output's pooled variances (:func:`pool`): (Q,) per degree, or (Q, Q) for the
    ``stationary`` spectrum; None where the moments say nothing."""
    Q = u.shape[1]
    if not ramp and spectrum == "stationary":
        shape = stationary_shape(Q)
        v = _block_variance(u, G, noise, significance, shape)
        return None if v is None else v * shape
    if not ramp:
        v = _block_variance(u, G, noise, significance)
        return None if v is None else np.full(Q, v)
    v = _block_variance(u[:, 1:], G[:, 1:, 1:], noise, significance) if Q > 1 else 0.0
    norm = np.array([s["norm"][o][0] if "norm" in s else 0.0 for s in mine])
    tau = ramp_variance(u[:, 0], G[:, 0, 0], noise, significance, norm)
    if v is None and tau is None:
        return None
    return np.concatenate([[tau or 0.0], np.full(Q - 1, v or 0.0)])


def _joint(stats: list) -> bool:
    """Whether the outputs of a procedure's fits are pooled together (:func:`_joint_variances`):
    more than one output, the same in every fit, each with its cross terms."""
    outputs = stats[0]["outputs"]
    return len(outputs) > 1 and all("cross" in s and s["outputs"] == outputs for s in stats)


def _joint_variances(stats: list, significance: float) -> dict:
    """The stationary model's variances of a law with several outputs, together: output o's
    slow error ``B_o c_o`` moves the unknowns the outputs share, so it leaves a trace in every
    output's residual, ``u = Σ_o G_{·o} c_o + noise`` (``G_{·o}``: the columns of the full
    ``G = Bᵀ(I − Π)B`` of output o's degrees), and

        E[u uᵀ] = Σ_o v_o G_{·o} S G_{o·} + Σ_o σ_o² K_o,   K_o = ((I − Π)B)_oᵀ ((I − Π)B)_o

    (``((I − Π)B)_o`` the rows of output o: its noise in every output's components). Estimated
    over the applications by least squares over every entry of the (pQ, pQ) moments, each
    block of outputs (o, o') weighted by the inverse of its entries' mean variance under noise
    alone (outputs in different units count by what they tell, not by their size); an output
    whose estimate is within ``significance`` null standard errors of 0 gets 0 and the others
    are estimated again without it. Per output separately (:func:`_block_variance`), a slow
    error of one output that moves the unknowns is counted again as the other's: the
    Ostermeyer coefficient's patch cycles, seen in the temperature's residual through γ T_p,
    made ε and T0 conservative (docs/identification.md, *Outputs that share unknowns*)."""
    outputs = stats[0]["outputs"]
    p, Q = len(outputs), stats[0]["u"].shape[1]
    shape = stationary_shape(Q)
    blocks = [slice(o * Q, (o + 1) * Q) for o in range(p)]
    y = np.zeros((p * Q, p * Q))
    x = np.zeros((p, p * Q, p * Q))
    noise_cov = []
    for s in stats:
        u = s["u"].reshape(-1)
        C = np.einsum("o,oij->ij", s["noise"], s["parts"])
        y += np.outer(u, u) - C
        for o, b in enumerate(blocks):
            x[o] += s["cross"][:, b] @ shape @ s["cross"][b, :]
        noise_cov.append(C)
    weight = _block_weights(noise_cov, blocks)
    v = np.zeros(p)
    active = list(range(p))
    while active:
        est, se = _weighted_moments(y, x[active], weight, noise_cov)
        keep = est > significance * se
        if keep.all():
            v[active] = est
            break
        active = [o for o, k in zip(active, keep) if k]
    return {name: v[o] * shape for o, name in enumerate(outputs)}


def _block_weights(noise_cov: list, blocks: list) -> np.ndarray:
    """Per block of outputs, the inverse of the mean variance of its moment entries under
    noise alone (``Σ_a C_ii C_jj + C_ij²``), spread over the block's entries."""
    null = sum(np.outer(np.diag(C), np.diag(C)) + C * C for C in noise_cov)
    weight = np.zeros_like(null)
    for a in blocks:
        for b in blocks:
            mean = float(np.mean(null[a, b]))
            weight[a, b] = 1.0 / mean if mean > 0 else 0.0
    return weight


def _weighted_moments(y: np.ndarray, x: np.ndarray, weight: np.ndarray, noise_cov: list):
    """The weighted least squares of the moments ``y`` on the models ``x`` (n, N, N), and each
    estimate's standard error under noise alone (``v_i = ⟨M_i, y⟩``, ``var = Σ_a 2 tr(M_i C_a
    M_i C_a)``)."""
    root = np.sqrt(weight)
    X = np.stack([(xi * root).ravel() for xi in x], axis=1)
    A = np.linalg.pinv(X.T @ X)
    est = A @ (X.T @ (y * root).ravel())
    se = np.empty(len(x))
    for i in range(len(x)):
        M = np.einsum("j,jkl->kl", A[i], x) * weight
        se[i] = np.sqrt(max(sum(2.0 * _trace_of_square(M @ C) for C in noise_cov), 0.0))
    return est, se


def _trace_of_square(A: np.ndarray) -> float:
    """``tr(A A)`` as the sum of ``A ∘ Aᵀ`` (``A`` formed once)."""
    return float(np.sum(A * A.T))


def _block_variance(u: np.ndarray, G: np.ndarray, noise: np.ndarray, significance: float,
                    shape: np.ndarray | None = None) -> float | None:
    """One variance for the degrees of ``u`` (n, q), ``G`` (n, q, q) (their noise levels
    ``noise`` (n,)): the moments of :func:`pool`, shrunk; None where ``Σ G G`` is 0.
    ``shape`` (q, q): the coefficients' covariance is ``v shape`` (``Σ G shape G`` in place
    of ``Σ G G``) and the estimate is tested, not shrunk: kept where it exceeds
    ``significance`` null standard errors, else 0."""
    C = G * noise[:, None, None]
    y = np.einsum("ai,aj->ij", u, u) - C.sum(axis=0)
    x = np.einsum("aij,ajk->ik", G, G) if shape is None else np.einsum("aij,jk,akl->il", G, shape, G)
    # var(uᵀ x u) = 2 tr(x C x C) for Gaussian u of covariance C, x symmetric
    xC = np.einsum("ij,ajk->aik", x, C)
    null = 2.0 * float(np.einsum("aij,aji->", xC, xC))
    xx = float(np.sum(x * x))
    if not xx > 0:
        return None
    v = float(np.sum(x * y)) / xx
    se = np.sqrt(max(null, 0.0)) / xx
    if shape is not None:
        return v if v > significance * se else 0.0
    return max(v - significance * se, 0.0)


@lru_cache(maxsize=8)
def stationary_shape(degree: int = DEGREE, band: tuple = STATIONARY_BAND, frequencies: int = 8) -> np.ndarray:
    """(degree, degree): the covariance of the Legendre coefficients (degrees 1 … ``degree``, on
    s in [-1, 1]) of ``Σ_f a_f cos(π f s) + b_f sin(π f s)``, ``a_f, b_f`` independent of
    variance 1 / ``frequencies``, f at ``frequencies`` log-spaced points of ``band`` (cycles
    per application): a stationary error of flat spectrum per log frequency and unit variance,
    whose coefficients are correlated (a cycle is a few degrees that move together, partly
    cancelling in the parameters), the coefficients by least squares on 4001 points of s."""
    s = np.linspace(-1.0, 1.0, 4001)
    V = legvander(s, degree)
    out = np.zeros((degree, degree))
    for f in np.geomspace(band[0], band[1], frequencies):
        for wave in (np.cos(np.pi * f * s), np.sin(np.pi * f * s)):
            c = np.linalg.lstsq(V, wave, rcond=None)[0][1:]
            out += np.outer(c, c)
    out /= frequencies
    out.setflags(write=False)
    return out


def ramp_variance(u1: np.ndarray, g11: np.ndarray, noise: np.ndarray, significance: float = SIGNIFICANCE,
                  norm=None, iterations: int = 50) -> float | None:
    """The variance ``τ²`` of the ramp (degree 1) of one output over a procedure's applications,
    from what a linear trend fitted beside each application's law would see: its coefficient
    ``c_a = u_1 / G_11`` (one Gauss–Newton step of that fit from the law's solution, which the
    residual is orthogonal to; ``u1``, ``g11`` (n,) the applications' ``u_1`` and ``G_11``), of
    noise variance ``s_a² = σ_a² / G_11`` (``noise`` (n,) the σ²): ``c_a ~ N(0, τ² + s_a²)``,
    independent between applications. ``τ²`` is the root of that likelihood's score (a
    weighted mean of ``c_a² − s_a²``, weights ``1/(τ² + s̄_a²)²``, iterated from the plain
    mean, floored at 0; ``s̄_a²`` with the procedure's median noise level in place of the
    application's own, which would otherwise weight its own term: a low estimate, a large
    term, a large weight), kept where it exceeds ``significance`` times its standard error
    under ``τ² = 0`` (``sqrt(2 / Σ s̄_a⁻⁴)``), else 0: a test, not a shrinkage — an estimate
    less a fixed amount stays biased low however many applications there are. The ramp is
    what the parameters absorb most of (a rate-and-state fit keeps 0.1 % of its squared norm
    in the residual), so it cannot share one variance with the degrees the residual shows.
    What the higher degrees' error leaks into ``u_1`` (``Σ_{q>1} G_1q c_q``) is not removed.
    None without an application whose residual keeps more than :data:`ABSORBED` of the
    ramp's squared norm (``norm`` (n,), ``‖B_1‖²``; None: every positive ``G_11``)."""
    a = np.asarray(g11, dtype=np.float64)
    use = (a > 0) & (a > ABSORBED * (0.0 if norm is None else np.asarray(norm, dtype=np.float64)))
    if not np.any(use):
        return None
    a, u1, noise = a[use], np.asarray(u1, dtype=np.float64)[use], np.asarray(noise, dtype=np.float64)[use]
    x = (u1 / a) ** 2 - noise / a
    base = float(np.median(noise)) / a
    tau = max(float(np.mean(x)), 0.0)
    for _ in range(iterations):
        w = 1.0 / (tau + base) ** 2
        new = max(float(np.sum(w * x) / np.sum(w)), 0.0)
        if abs(new - tau) <= 1e-10 * (tau + float(np.median(base))):
            tau = new
            break
        tau = new
    null = np.sqrt(2.0 / float(np.sum(base ** -2.0)))
    return tau if tau > significance * null else 0.0


def added_covariance(stat: dict, variances: dict, params: list) -> np.ndarray:
    """``Σ_o D_o diag(v_o) D_oᵀ`` (n, n) in the order of ``params`` (the law's parameters;
    those the fit did not free are 0); a (Q, Q) ``v_o`` (``pool(..., spectrum="stationary")``)
    is the coefficients' covariance: ``D_o v_o D_oᵀ``."""
    n = len(params)
    out = np.zeros((n, n))
    idx = [params.index(name) for name in stat["params"]]
    for o, name in enumerate(stat["outputs"]):
        v = variances.get(name)
        if v is None:
            continue
        D = stat["D"][o]
        out[np.ix_(idx, idx)] += (D @ v if np.ndim(v) == 2 else D * v[None, :]) @ D.T
    return out


def apply(records: list, spectrum: str = SPECTRUM) -> dict:
    """Add each record's share of its procedure's slow misfit (:func:`pool` over the records
    that are ``ok`` and carry :func:`statistics`: ``diagnostics[KEY]`` of an
    ``ApplicationFit``, the attribute ``slow_misfit`` of the study's record) to its
    ``covariance`` (law parameters' order, as ``params``), in place, with its least-squares
    intervals ``estimate ± 1.96 se`` where it has ``intervals``; the statistics are then
    dropped from the record. ``spectrum``: :func:`pool`'s model of the slow error (the fits':
    :data:`SPECTRUM`). Returns the pooled variances (output -> (Q, Q), or (Q,) for ``white``)."""
    stats = [_take(rec) for rec in records]
    used = [s for s, rec in zip(stats, records) if s is not None and getattr(rec, "status", "") == "ok"]
    variances = pool(used, spectrum=spectrum)
    if not any(np.any(v > 0) for v in variances.values()):
        return variances
    for rec, s in zip(records, stats):
        if s is None or getattr(rec, "covariance", None) is None:
            continue
        extra = added_covariance(s, variances, list(rec.params))
        if not np.any(extra):
            continue
        rec.covariance = np.asarray(rec.covariance, dtype=np.float64) + extra
        if isinstance(getattr(rec, "intervals", None), dict):
            rec.intervals = _symmetric(rec, rec.covariance)
    return variances


def _take(rec):
    """A record's statistics, removed from it (None where it has none)."""
    diag = getattr(rec, "diagnostics", None)
    if isinstance(diag, dict) and KEY in diag:
        return diag.pop(KEY)
    found = getattr(rec, KEY, None)
    if found is not None:
        setattr(rec, KEY, None)
    return found


def _symmetric(rec, cov: np.ndarray) -> dict:
    """The least-squares intervals ``estimate ± 1.96 se`` with the widened covariance (a
    parameter not determined keeps its NaN interval, a fixed one its point)."""
    out = dict(rec.intervals)
    for j, name in enumerate(rec.params):
        value = rec.params[name]
        lo, hi = out.get(name, (np.nan, np.nan))
        if not np.isfinite(value) or not (np.isfinite(lo) and np.isfinite(hi)) or lo == hi:
            continue
        half = 1.959964 * float(np.sqrt(max(cov[j, j], 0.0)))
        out[name] = (value - half, value + half)
    return out
