"""Whether the sampling resolves a simulated law's inputs: the check of an output-error fit.

Output error drives the law with its inputs linear between the comparison grid's nodes
(:data:`.casadi_law.INPUT_HOLD`). The samples do not say how an input went between them;
where it bends within an interval faster than the law's states follow, the straight line is
not the input that drove the measured outputs, the fitted parameters absorb the difference
and their standard errors (which know only the outputs' noise) do not cover it. Measured on a
peer's spring-slider (rsfmodel's ageing case: a load-point step 1 -> 10, the slider speed 1
-> 6.0 -> 29.1 -> 13.9 in 3 s, ``D_c / v`` 0.3-1 s, 41 samples of 1 s, noise 1e-4):
a and b 10-20 % off at z of +10 to +13, ``ok``.

The check (:func:`input_shift`) is the same for every law with states: the fitted law is
simulated again on a grid of :data:`SUBDIVIDE` sub-intervals per interval with the inputs
(a) as the fit has them (linear between the nodes, a jump a step between its two nodes at
the half sample, :mod:`.grid`), (b) the monotone piecewise cubic through the same nodes
(Fritsch–Carlson, :func:`monotone_cubic`: as plausible a reconstruction, equal to the line
where the input is linear and apart from it by the input's curvature within an interval,
``h² u'' / 8``, the line's own error) and (c) each jump a linear ramp over its sample
interval (the data's input convention, where the fit has a step: the tail law of
tests/test_unmeasured_steady_edge.py, whose rate is steep in the speed while the speed
passes the state, was ``ok`` at a 10 standard errors off for that alone). Each difference of
the predictions, compared as the fit compares its residual (the window means, the outputs'
weights), is mapped to the parameters by the fit's Jacobian (one Gauss–Newton step,
``δ = J⁺ Δr``) and measured in the fit's standard errors, or in the smaller ones of the fit
with the other reconstruction where that explains part of the misfit (:func:`explained_misfit`:
a misfit the inputs' path makes inflates the fit's own). Where it exceeds
:data:`INPUT_SHIFT_SE` for some parameter the inputs' path between the samples decides the
estimate by more than its standard error says, and the fit is not ``ok``
(:meth:`.least_squares.OutputError._inputs_not_resolved`). Steps, holds and ramps sampled
at their corners have no cubic difference; a law whose rate is smooth in the input over a
jump has ramp and step agree to the path's second order.
"""

from __future__ import annotations

import numpy as np

__all__ = ["monotone_cubic", "refined_inputs", "residual_changes", "input_shift", "explained_misfit", "shared_shift",
           "largest", "reason", "SUBDIVIDE", "INPUT_SHIFT_SE", "RECONSTRUCTIONS"]

#: sub-intervals per grid interval on which the two reconstructions are compared
SUBDIVIDE = 4
#: the largest shift of a parameter, in its standard errors, that the inputs' reconstruction
#: between the nodes may cause before the fit is not ``ok``. Measured (rate-and-state,
#: ``benchmarks/peer_rsf.py`` cases, noise 1e-4, 8 seeds): the peer's 1 s record 3.1-5.4 (z of
#: a, b +7.7 to +16); the same at 0.5 s 3.0-3.4 (|z| up to 5.8), at 0.25 s 1.6-1.7 (|z| up to
#: 4.5); the 201-sample 1 Hz record 1.15-1.46 (|z| up to 8); sampled at 0.01 s 0.4-0.8 (|z| <=
#: 2.4). A bias of one standard error leaves a 95 % interval 83 % coverage
INPUT_SHIFT_SE = 1.0
#: the reconstructions compared with the fit's, as the reason names them
RECONSTRUCTIONS = {"cubic": "with the inputs' monotone cubic between samples instead of the straight line",
                   "ramp": "with each jump of an input a ramp over its sample interval instead of a step"}


def _edge_slope(h0: np.ndarray, h1: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """The end slope of the monotone cubic: the three-point estimate, kept of the sign of the
    first secant and within three times it where the secants change sign."""
    m = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    m = np.where(np.sign(m) != np.sign(d0), 0.0, m)
    return np.where((np.sign(d0) != np.sign(d1)) & (np.abs(m) > 3.0 * np.abs(d0)), 3.0 * d0, m)


def monotone_cubic(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Slopes (n,) of the monotone piecewise cubic Hermite interpolant of ``y`` (n,) at the
    increasing ``t`` (n,) (Fritsch & Carlson 1980, the slopes of scipy's ``PchipInterpolator``):
    0 at a local extremum or flat secant, else the weighted harmonic mean of the secants."""
    n = t.size
    if n < 2:
        return np.zeros(n)
    h = np.diff(t)
    d = np.diff(y) / h
    if n == 2:
        return np.array([d[0], d[0]])
    w1, w2 = 2.0 * h[1:] + h[:-1], h[1:] + 2.0 * h[:-1]
    same = (np.sign(d[:-1]) * np.sign(d[1:])) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        inner = np.where(same, (w1 + w2) / (w1 / d[:-1] + w2 / d[1:]), 0.0)
    first = _edge_slope(h[0], h[1], d[0], d[1])
    last = _edge_slope(h[-1], h[-2], d[-1], d[-2])
    return np.concatenate([[first], inner, [last]])


def _segments(steps: np.ndarray) -> list:
    """Runs ``(a, b)`` of nodes joined by intervals of positive length (an input jump is a
    zero-length interval between two nodes: no reconstruction reaches across it)."""
    cuts = np.flatnonzero(steps <= 0.0)
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts, [steps.size]])
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def _refined_times(steps: np.ndarray, m: int, half: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The refined grid: per interval of positive length ``m`` equal sub-intervals and, next to
    a jump (an interval of length 0), the points ``half`` before and after it (where a ramp
    over the jump's sample interval starts and ends). -> (times (N,), interval of each point
    (N,; -1 the first node), node (n,): each node's index on it)."""
    t = np.concatenate([[0.0], np.cumsum(steps)])
    jump = steps <= 0.0
    times, of, node = [0.0], [-1], [0]
    for k, h in enumerate(steps):
        if h > 0.0:
            inner = list(t[k] + h * np.arange(1, m) / m)
            if k + 1 < steps.size and jump[k + 1] and h > half:
                inner.append(t[k + 1] - half)
            if k > 0 and jump[k - 1] and h > half:
                inner.append(t[k] + half)
            inner = sorted(x for x in set(inner) if t[k] < x < t[k + 1])
            times += inner
            of += [k] * len(inner)
        times.append(t[k + 1])
        of.append(k)
        node.append(len(times) - 1)
    return np.array(times), np.array(of), np.array(node)


def refined_inputs(steps: np.ndarray, U: np.ndarray, m: int = SUBDIVIDE, dt: float = 0.0):
    """The inputs ``U`` (n_u, n) on the refined grid (:func:`_refined_times`) of the grid
    intervals ``steps`` (n - 1,), s: ``(sub_steps (N - 1,), linear, cubic, ramp, node)``, each
    input (n_u, N) linear between the nodes (the fit's convention; a jump a step between its
    two nodes), the monotone cubic within each run of nodes between jumps, and linear with
    each jump a linear ramp over the sample interval ``dt`` about it (from its left node's
    value ``dt / 2`` before to its right node's ``dt / 2`` after); ``node`` (n,) the index of
    each original node on the refined grid."""
    tf, of, node = _refined_times(steps, m, 0.5 * dt)
    t = tf[node]
    k = np.maximum(of, 0)
    h = np.where(of >= 0, steps[k], 1.0)
    f = np.where((of >= 0) & (h > 0), (tf - t[k]) / np.where(h > 0, h, 1.0), 0.0)
    f[node] = 0.0
    linear = np.empty((U.shape[0], tf.size))
    cubic = np.empty_like(linear)
    slopes = np.zeros_like(U, dtype=np.float64)
    for a, b in _segments(steps):
        if b > a:
            slopes[:, a:b + 1] = [monotone_cubic(t[a:b + 1], u[a:b + 1]) for u in U]
    y0, y1 = U[:, k], U[:, np.minimum(k + 1, U.shape[1] - 1)]
    d0, d1 = slopes[:, k], slopes[:, np.minimum(k + 1, U.shape[1] - 1)]
    linear[:] = y0 + (y1 - y0) * f
    cubic[:] = ((2 * f ** 3 - 3 * f ** 2 + 1) * y0 + (f ** 3 - 2 * f ** 2 + f) * h * d0
                + (-2 * f ** 3 + 3 * f ** 2) * y1 + (f ** 3 - f ** 2) * h * d1)
    linear[:, node] = cubic[:, node] = U
    ramp = linear.copy()
    for j in np.flatnonzero(steps <= 0.0):
        lo, hi = U[:, j], U[:, j + 1]
        if dt <= 0.0 or np.array_equal(lo, hi):
            continue
        near = np.abs(tf - t[j]) <= 0.5 * dt
        within = near & (np.arange(tf.size) > node[max(j - 1, 0)]) & (np.arange(tf.size) < node[min(j + 2, t.size - 1)])
        level = lo[:, None] + (hi - lo)[:, None] * ((tf[within] - t[j]) / dt + 0.5)
        ramp[:, within] = level
    return np.diff(tf), linear, cubic, ramp, node


def residual_changes(est) -> dict | None:
    """Per reconstruction of the inputs between the nodes (``"cubic"``, ``"ramp"``; module
    doc) the change ``Δr`` of the residual vector of the output-error fit ``est`` at its
    solution (the window means, the outputs' weights, as the fit compares) when the fitted law
    is driven by that reconstruction instead of the fit's own. None where no reconstruction
    differs from the fit's or none is finite."""
    import casadi as ca

    n = est.nodes_.size
    U = np.asarray(est.u_, dtype=np.float64)
    if not U.size or n < 3:
        return None
    steps = np.broadcast_to(np.asarray(est.dt_, dtype=np.float64).ravel(), (n - 1,))
    dt = float(est.signals_.dt) if getattr(est, "signals_", None) is not None else 0.0
    sub, linear, cubic, ramp, node = refined_inputs(steps, U, dt=dt)
    scale = np.maximum(np.max(np.abs(U), axis=1, keepdims=True), 1e-300)
    others = {name: u for name, u in (("cubic", cubic), ("ramp", ramp)) if np.any(np.abs(u - linear) > 1e-12 * scale)}
    if not others:
        return None
    p = est.transform_.full(est.solution_.theta[:len(est.transform_.names)])
    simulate = est.casadi_.simulate_function(sub.size + 1, True, max(1, -(-est.substeps // SUBDIVIDE)))

    def outputs(u):
        with np.errstate(all="ignore"):
            return np.asarray(simulate(p, est._z0(), est.xm_, u, sub[None, :])[1], dtype=np.float64)[:, node]

    base = outputs(linear)
    out = {}
    for name, u in others.items():
        with np.errstate(invalid="ignore"):     # not finite in both (an output not defined there)
            dH = outputs(u) - base
        dH = np.where(np.isfinite(dH), dH, 0.0)
        if est.G_:
            A, M = est.G_
            dH = np.asarray(ca.mtimes(ca.DM(np.where(np.asarray(M.full()) != 0, dH, 0.0)), A).full())
        dr = (est.W_ * dH).ravel(order="F")
        if np.all(np.isfinite(dr)):
            out[name] = dr
    return out or None


def input_shift(est, se: np.ndarray) -> dict | None:
    """Per reconstruction of the inputs between the nodes (``"cubic"``: the monotone cubic;
    ``"ramp"``: each jump a ramp over its sample interval), the Gauss–Newton shift ``J⁺ Δr``
    of each fitted parameter in standard errors ``se`` (k, solver coordinates) of an
    output-error fit ``est`` against the fit's own (linear, a jump a step; module doc). None
    where no reconstruction differs from the fit's (no input bends between nodes or jumps)."""
    changes = residual_changes(est)
    J = np.asarray(est.solution_.J, dtype=np.float64)
    if changes is None or not np.all(np.isfinite(J)):
        return None
    k = se.size
    r = np.asarray(est.solution_.r, dtype=np.float64)
    out = {}
    for name, dr in changes.items():
        step, tight = np.linalg.lstsq(J, dr, rcond=None)[0], 1.0
        if r.shape == dr.shape and np.all(np.isfinite(r)):
            tight = explained_misfit(J, r, dr)
        with np.errstate(divide="ignore", invalid="ignore"):
            out[name] = np.abs(step[:k]) / se * tight
    return out or None


def explained_misfit(J: np.ndarray, r: np.ndarray, dr: np.ndarray) -> float:
    """``sqrt(cost / cost')`` where the other reconstruction explains part of the fit's misfit,
    else 1: ``cost = ½‖r‖²`` the fit's, ``cost' = ½‖(I − J J⁺)(r + Δr)‖²`` after one
    Gauss–Newton step with the residual changed by ``Δr``. The standard errors scale as the
    root of the residual's size; where the reconstruction explains the misfit the fit with it
    has smaller ones, and the shift must be within those too (both reconstructions are as
    plausible). The tail law of tests/test_unmeasured_steady_edge.py, application 2 at noise
    1e-4: the state sticks on the law's flat tail after each speed jump, so the jump's path
    within its sample leaves an offset for seconds; cost 59.8 (the others 0.07-0.31), with
    the ramp 4.7 (one step): the shift 0.85 of the inflated standard errors is 3.0 of these."""
    rr = r + dr
    with np.errstate(all="ignore"):
        after = float(rr @ rr - rr @ (J @ np.linalg.lstsq(J, rr, rcond=None)[0]))
        before = float(r @ r)
    if not (np.isfinite(after) and np.isfinite(before)) or after <= 0.0 or after >= before:
        return 1.0
    return float(np.sqrt(before / after))


def shared_shift(parts: dict, changes: dict, shared_idx: list, se: np.ndarray) -> dict | None:
    """The joint fit's counterpart of :func:`input_shift`: per reconstruction, the shift of the
    shared parameters (k_s,) in their joint standard errors ``se`` from the applications'
    stacked residual changes. ``parts``: application -> (r_i, J_i) at the joint solution
    (shared columns in the joint coordinates); ``changes``: application -> the dict of
    :func:`residual_changes` (None: no change). The Gauss–Newton step of the block-arrow
    problem, the local unknowns profiled out: ``δ_s = (Σ J̃_iᵀJ̃_i)⁻¹ Σ J̃_iᵀ Δr_i`` with
    ``J̃_i = J_s − J_l J_l⁺ J_s`` — the shift of every application's bias added, against a
    standard error that falls with their number."""
    names = sorted({name for c in changes.values() if c for name in c})
    if not names:
        return None
    k = len(shared_idx)
    S = np.zeros((k, k))
    g = {name: np.zeros(k) for name in names}
    for i, (_, J) in parts.items():
        J = np.asarray(J, dtype=np.float64)
        others = [c for c in range(J.shape[1]) if c not in shared_idx]
        Js, Jl = J[:, shared_idx], J[:, others]
        Jt = Js - Jl @ (np.linalg.pinv(Jl) @ Js) if others else Js
        S += Jt.T @ Jt
        for name in names:
            dr = (changes.get(i) or {}).get(name)
            if dr is not None:
                g[name] += Jt.T @ dr
    with np.errstate(divide="ignore", invalid="ignore"):
        return {name: np.abs(np.linalg.lstsq(S, g[name], rcond=None)[0]) / se for name in names}


def largest(shifts: dict) -> tuple[str, int, float]:
    """``(reconstruction, parameter index, shift)`` of the largest shift of :func:`input_shift`
    or :func:`shared_shift` (a NaN shift, a standard error of 0, counts as the largest)."""
    kind, shift = max(shifts.items(), key=lambda item: float(np.max(np.nan_to_num(item[1], nan=np.inf))))
    worst = int(np.argmax(np.nan_to_num(shift, nan=np.inf)))
    return kind, worst, float(shift[worst])


def reason(kind: str, parameter: str, size: float, measured: str, what: str) -> str:
    """The reason of a fit the check does not let be ``ok``: the reconstruction ``kind`` moves
    ``parameter`` by ``size`` ``measured`` (the standard errors it is measured in), so ``what``
    (the values it concerns) not hold."""
    return (f"inputs not resolved by the sampling: {RECONSTRUCTIONS[kind]} the fitted law moves {parameter} by "
            f"{size:.3g} {measured}: the law responds within a sampling interval to how the inputs go between the "
            f"samples, which the samples do not show, so {what} not hold; sample faster")
