"""The comparison grid of the output-error fit: windows of samples, one node per window.

Output error compares, per window of about ``oe_step``, the mean of each raw output with the
law simulated to the window's node, driven by the window means of the raw inputs. On a
record whose inputs are smooth this is the regular grid of every ``stride``-th sample
(:func:`regular`; windows of ``stride`` samples centred on the nodes, truncated at the ends).

An input that jumps between two samples (a one-sample velocity step of a slide-hold-slide
test, the start or end of a hold) inside such a window is smeared: the window's input mean
mixes the two levels, the output's mean mixes the law's direct effect at both (``a ln v``
is not linear in ``v``), and the states integrate a ramp over two grid intervals instead of
the step. Measured on benchmarks/bench_slide_hold_slide.py (oe_step 0.1 s at 100 Hz):
rate-and-state ``a`` a third of a standard error low on every seed set; a ten times finer
grid removes it at five times the cost. :func:`comparison_grid` therefore splits the record
at every sample where an input jumps (:func:`jumps`: a sample-to-sample change far beyond
the input's local sample-to-sample variation) into segments, tiles each segment with
windows of close to ``stride`` samples (nodes at the windows' centres) and puts two nodes
without samples at the jump, at one time: the left one holds the inputs of the segment
before, the right one those of the segment after, so the simulation integrates the step
as a step (a zero-length interval between them). No window straddles a jump, and on a
record without jumps the grid is the regular one, unchanged. On a split grid the windows
after a jump hold the law's fastest transient, and each window's mean is compared with the
simulated outputs' mean over its samples (:func:`window_weights`, :data:`WINDOW_MEANS`).

An input that changes fast without jumping (the corners of a velocity ramp a few windows
long) is cut by the straight line between window means that drives the simulation: the law
sees the wrong speed where it excites its transient (rate-and-state on 0.3 s ramps, D_c
0.5 m: ``a`` 2-6 % off at a 0.1 s grid, benchmarks/bench_ramps.py). Where an input's moving
mean bends by more than :data:`FAST_CURVATURE` of its range over the grid's spacing
(:func:`fast`), widened by a stride on each side, the windows are ``stride // FINE``
samples wide. A smooth input and noise stay on the regular grid. On any grid but the
regular one each window's residual is weighted by the root of its samples over the stride
(:attr:`Grid.weights`): every window then has the noise of a regular one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Grid", "regular", "comparison_grid", "jumps", "fast", "resolving_stride", "step_relaxations", "stride_for",
           "window_weights"]

#: a sample-to-sample change of an input larger than this many times the median absolute
#: change among its :data:`JUMP_WINDOW` neighbours on each side is a jump: Gaussian noise
#: reaches it with probability ~1e-15 (the median of |Δ| is 0.67 of its standard deviation)
JUMP_FACTOR = 12.0
#: neighbours on each side of a change whose median absolute change is the input's local scale
JUMP_WINDOW = 20
#: a jump must also exceed this fraction of the input's range (1st to 99th percentile), so a
#: noise-free input's rounding steps or a slow ramp's equal increments are not jumps
JUMP_RANGE = 0.01
#: at most this fraction of the regular grid's windows get a jump's split; beyond, the
#: largest jumps relative to their threshold (an input that jumps everywhere is not a step
#: input, and its grid would be the sample grid)
MAX_JUMPS = 0.25
#: on a grid split at jumps, compare each window's mean with the mean of the simulated outputs
#: over the same samples (:func:`window_weights`) rather than with their value at the node.
#: Not on the regular grid: on velocity ramps (2 -> 4 m/s in 0.3 s, rate-and-state at D_c
#: 0.5 m, tests/lawdata.py "steps", coefficient noise 2.5e-6) it moved a from 4.8 % to 7.5 %
#: off at the 0.1 s grid and from 0.8 % to 1.6 % at 0.05 s -- the value at the node had
#: partly cancelled another error of that grid there, which this does not remove
WINDOW_MEANS = True
#: an input's change over the grid is fast where the second difference of its ``stride``-sample
#: moving mean at the grid's spacing exceeds this fraction of its range (1st to 99th
#: percentile) and :data:`JUMP_FACTOR` times its median over the record: a velocity ramp's
#: corners (a linear interpolation between the grid's nodes misses them), not a smooth cycle
#: (2 +- 1 m/s over 4 s at 0.1 s: 1.2 % of the range, and the median is of its order)
FAST_CURVATURE = 0.05
#: the longest grid interval, in the law's relaxation times (1 / the spectral radius of its
#: states' Jacobian at the fitted law along the record), before the fit is repeated on a finer
#: grid (:func:`resolving_stride`): one RK4 step of ``h |λ|`` = 1 misses ``exp(-1)`` by 2 % of
#: the transient, at 2.8 it is unstable (rate-and-state at D_c 0.05 m and 3 m/s on the 0.1 s
#: grid: 6); 0.1 s at D_c 0.5 m and 4 m/s is 0.8
MAX_STEP_RELAXATIONS = 1.0
#: windows of ``stride // FINE`` samples (at least 1) where an input changes fast, from a
#: stride before to a stride after (1: no refinement, the grid of before)
FINE = 5


@dataclass
class Grid:
    """Nodes of the comparison grid, in sample units.

    ``lo``, ``hi`` (n_nodes,): each node's window ``[lo, hi)`` (empty for the two nodes at a
    jump); ``time`` (n_nodes,): the node's time in samples (a window's centre, ``j - 0.5``
    for a jump between samples ``j - 1`` and ``j``); ``index``: the sample nearest the node
    (a split grid starts with an empty node at sample 0, where the initial state is);
    ``of_sample`` (n,): the node of each sample's window; ``uniform``: the regular grid (one
    step, :func:`regular`)."""

    lo: np.ndarray
    hi: np.ndarray
    time: np.ndarray
    n: int
    uniform: bool
    stride: int

    @property
    def size(self) -> int:
        return int(self.lo.size)

    @property
    def index(self) -> np.ndarray:
        return np.clip(np.floor(self.time + 0.5).astype(np.int64), 0, self.n - 1)

    @property
    def of_sample(self) -> np.ndarray:
        out = np.zeros(self.n, dtype=np.int64)
        full = np.flatnonzero(self.hi > self.lo)
        for k in full:                         # windows tile the samples: one pass per node
            out[self.lo[k]:self.hi[k]] = k
        return out

    def steps(self, dt: float):
        """The integration step: ``dt * stride`` on the regular grid, else (1, n_nodes - 1)
        per interval (0 between the two nodes at a jump)."""
        if self.uniform:
            return dt * self.stride
        return (np.diff(self.time) * dt)[None, :]

    def means(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Means of the finite samples of ``x`` (n,) over each node's window and how many
        samples each has (0: no sample; its mean is 0)."""
        finite = np.isfinite(x)
        csum = np.concatenate([[0.0], np.cumsum(np.where(finite, x, 0.0))])
        ccount = np.concatenate([[0], np.cumsum(finite)])
        count = ccount[self.hi] - ccount[self.lo]
        return np.where(count > 0, (csum[self.hi] - csum[self.lo]) / np.maximum(count, 1), 0.0), count


    def inputs(self, raw: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        """An input on the grid: the window means of its ``raw`` samples (n,), ``fallback``
        (n,) at the nearest sample where a window has none; the two nodes at a jump take the
        node before it (the left one) and the one after it (the right one)."""
        mean, count = self.means(raw)
        out = np.where(count > 0, mean, fallback[self.index])
        empty = np.flatnonzero(self.hi == self.lo)
        if empty.size and empty[0] == 0:          # the record's start: the first window's inputs
            out[0] = out[1]
            empty = empty[1:]
        left, right = empty[::2], empty[1::2]
        out[left] = out[left - 1]
        out[right] = out[right + 1]
        return out

    @property
    def weights(self) -> np.ndarray:
        """Per node, the weight of its window's residual: 1 on the regular grid, else the root
        of its samples over ``stride`` (a window mean of w samples has the noise of one sample
        over sqrt(w): weighted so, every window's residual has the noise level of a regular
        window's, which the noise meat of the covariance assumes, and a refined window counts
        for its samples only)."""
        if self.uniform:
            return np.ones(self.size)
        return np.sqrt((self.hi - self.lo) / float(self.stride))

    @property
    def n_fine(self) -> int:
        """Windows narrower than half the stride (refined where an input changes fast)."""
        width = self.hi - self.lo
        return int(np.count_nonzero((width > 0) & (2 * width < self.stride))) if not self.uniform else 0

    @property
    def n_jumps(self) -> int:
        """The jumps the grid is split at (two empty nodes each)."""
        return int(np.count_nonzero(self.hi[1:] == self.lo[1:]) // 2)


def regular(n: int, stride: int) -> Grid:
    """Every ``stride``-th sample, its window the ``stride`` samples centred on it (truncated
    at the ends)."""
    centres = np.arange(0, n, max(stride, 1))
    half = stride // 2 if stride > 1 else 0
    lo = np.clip(centres - half, 0, n)
    hi = np.clip(centres + max(stride, 1) - half, 0, n)
    return Grid(lo, hi, centres.astype(np.float64), n, True, max(stride, 1))


def jumps(raw: np.ndarray, limit: int) -> np.ndarray:
    """Samples ``j`` (sorted) at which any input of ``raw`` (n_u, n; finite) jumps from
    sample ``j - 1`` (module doc and :data:`JUMP_FACTOR`), at most ``limit`` of them."""
    from scipy.ndimage import median_filter

    n = raw.shape[-1]
    if n < 3 or not raw.size or limit < 1:
        return np.zeros(0, dtype=np.int64)
    score = np.zeros(n - 1)
    for x in raw:
        d = np.abs(np.diff(x))
        lo, hi = np.percentile(x, [1.0, 99.0])
        local = median_filter(d, size=2 * JUMP_WINDOW + 1, mode="nearest")
        threshold = np.maximum(JUMP_FACTOR * local, JUMP_RANGE * (hi - lo))
        with np.errstate(divide="ignore", invalid="ignore"):
            score = np.maximum(score, np.where((d > threshold) & (threshold > 0), d / threshold, 0.0))
    found = np.flatnonzero(score > 1.0)
    if found.size > limit:
        found = found[np.argsort(-score[found], kind="stable")[:limit]]
    return np.sort(found) + 1


def fast(raw: np.ndarray, stride: int) -> np.ndarray:
    """(n,) the samples where any input of ``raw`` (n_u, n; finite) changes fast over the grid
    of ``stride`` (:data:`FAST_CURVATURE`): its moving mean's second difference at the grid's
    spacing, placed at the middle of the three means, beyond the threshold."""
    from scipy.ndimage import uniform_filter1d

    n = raw.shape[-1]
    out = np.zeros(n, dtype=bool)
    if n < 3 * stride or stride < 2:
        return out
    for x in raw:
        lo, hi = np.percentile(x, [1.0, 99.0])
        m = uniform_filter1d(np.asarray(x, dtype=np.float64), stride, mode="nearest")
        d2 = np.abs(m[2 * stride:] - 2.0 * m[stride:-stride] + m[:-2 * stride])
        threshold = max(FAST_CURVATURE * (hi - lo), JUMP_FACTOR * float(np.median(d2)))
        if threshold > 0:
            out[stride:n - stride] |= d2 > threshold
    return out


def _runs_of(mask: np.ndarray, a: int, b: int, stride: int) -> list:
    """Samples ``[a, b)`` cut into runs ``(lo, hi, fine)`` of ``mask`` (fine) and not; a run
    not fine shorter than ``stride`` joins the fine ones about it."""
    seg = mask[a:b]
    if not seg.any():
        return [(a, b, False)]
    edges = np.flatnonzero(np.diff(seg.astype(np.int8))) + 1
    bounds = np.concatenate([[0], edges, [b - a]])
    runs = [[a + int(lo), a + int(hi), bool(seg[lo])] for lo, hi in zip(bounds[:-1], bounds[1:])]
    for r in runs:
        if not r[2] and r[1] - r[0] < stride:
            r[2] = True
    merged = [runs[0]]
    for r in runs[1:]:
        if r[2] == merged[-1][2]:
            merged[-1][1] = r[1]
        else:
            merged.append(r)
    return [tuple(r) for r in merged]


def _segment(a: int, b: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Windows ``[lo, hi)`` tiling samples ``[a, b)``: as many as ``stride`` fits (at least
    one), of equal width to a sample."""
    m = max(1, int(round((b - a) / stride)))
    edges = a + np.round(np.linspace(0.0, b - a, m + 1)).astype(np.int64)
    return edges[:-1], edges[1:]


def comparison_grid(raw: np.ndarray, stride: int, means: bool = False) -> Grid:
    """The grid of a record whose law inputs are ``raw`` (n_u, n; finite): the regular grid
    of ``stride`` when no input jumps or changes fast (or ``stride`` <= 1: every sample a
    node, linear between samples as measured), else the record split at its jumps (module
    doc) and refined to windows of ``stride // FINE`` samples where an input changes fast
    (:func:`fast`), from a stride before to a stride after. ``means``: never the regular grid
    for ``stride`` > 1 (the simulated outputs' window means are compared with the data's,
    :data:`WINDOW_MEANS`: where the law relaxes within a window, its value at the node is not
    the window's mean)."""
    n = raw.shape[-1]
    if stride <= 1:
        return regular(n, 1)
    at = jumps(raw, int(MAX_JUMPS * -(-n // stride)))
    quick = fast(raw, stride) if FINE > 1 else np.zeros(n, dtype=bool)
    if not at.size and not quick.any() and not means:
        return regular(n, stride)
    if quick.any():
        spread = np.convolve(quick.astype(np.int8), np.ones(2 * stride + 1, dtype=np.int8))
        quick = spread[stride:stride + n] > 0     # from a stride before to a stride after
    fine = max(1, stride // FINE)
    lo, hi, time = [0], [0], [0.0]               # the record's start, where its initial state is
    bounds = np.concatenate([[0], at, [n]])
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        if k:                                  # the jump into this segment: two empty nodes
            lo += [a, a]
            hi += [a, a]
            time += [a - 0.5, a - 0.5]
        for ra, rb, refined in _runs_of(quick, int(a), int(b), stride):
            wl, wh = _segment(ra, rb, fine if refined else stride)
            lo += list(wl)
            hi += list(wh)
            time += list(0.5 * (wl + wh - 1))
    return Grid(np.array(lo, dtype=np.int64), np.array(hi, dtype=np.int64), np.array(time, dtype=np.float64),
                n, False, stride)


def resolving_stride(law, p: np.ndarray, X: np.ndarray, U: np.ndarray, steps, stride: int) -> int:
    """The stride (samples, at most ``stride``) whose grid intervals are at most
    :data:`MAX_STEP_RELAXATIONS` of the law's relaxation time: ``law`` the casadi law
    (:class:`.casadi_law.CasadiLaw`), its states ``X`` (n_x, n_nodes) simulated at the
    parameters ``p`` along the grid inputs ``U``, ``steps`` the grid's intervals (s: one, or
    (1, n_nodes - 1)). ``stride`` when the grid resolves the law (or it has no state)."""
    if stride <= 1:
        return stride
    return stride_for(step_relaxations(law, p, X, U, steps), stride)


def stride_for(worst: float, stride: int) -> int:
    """The stride that brings a grid whose longest interval is ``worst`` relaxation times
    (:func:`step_relaxations`) at ``stride`` to :data:`MAX_STEP_RELAXATIONS`: at least 2
    (the inputs are window means of the raw samples), ``stride`` when it resolves the law."""
    if stride <= 1 or not worst > MAX_STEP_RELAXATIONS:
        return stride
    return max(2, int(np.floor(stride * MAX_STEP_RELAXATIONS / worst)))


def step_relaxations(law, p: np.ndarray, X: np.ndarray, U: np.ndarray, steps) -> float:
    """The longest grid interval in the law's relaxation times, ``max h·|λ|`` (``|λ|`` the
    spectral radius of the states' Jacobian at the larger of the interval's two ends; the
    arguments as :func:`resolving_stride`); 0 for a law without states or a grid of one node."""
    n_x = X.shape[0]
    if not n_x or X.shape[1] < 2:
        return 0.0
    jac = getattr(law, "_state_jacobian", None)
    if jac is None:
        import casadi as ca

        x, u, q = ca.SX.sym("x", n_x), ca.SX.sym("u", law.n_u), ca.SX.sym("p", law.n_p)
        jac = law._state_jacobian = ca.Function("state_jacobian", [x, u, q], [ca.jacobian(law.rate(x, u, q), x)])
    n = X.shape[1]
    with np.errstate(all="ignore"):
        J = np.asarray(jac.map(n)(X, U, p), dtype=np.float64).reshape(n_x, n, n_x).transpose(1, 0, 2)
        finite = np.all(np.isfinite(J), axis=(1, 2))
        if not finite.any():
            return 0.0
        radius = np.zeros(n)
        radius[finite] = np.max(np.abs(np.linalg.eigvals(J[finite])), axis=1)
    h = np.broadcast_to(np.asarray(steps, dtype=np.float64).ravel(), (n - 1,))
    return float(np.max(h * np.maximum(radius[:-1], radius[1:])))     # the step's larger rate


def _runs(usable: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per node: the first and last node of its run of consecutive ``usable`` nodes."""
    k = np.arange(usable.size)
    breaks = np.concatenate([[True], usable[1:] != usable[:-1]])
    run = np.cumsum(breaks) - 1
    starts = k[breaks]
    ends = np.concatenate([starts[1:] - 1, [usable.size - 1]])
    return starts[run], ends[run]


def window_weights(grid: Grid, usable: np.ndarray, stencil=(-2, -1, 0, 1, 2)) -> np.ndarray:
    """(len(stencil), n_nodes): weights of the nodes ``k + stencil[j]`` whose sum, applied to
    the simulated outputs, is their mean over node ``k``'s window of samples -- exact for an
    output quadratic in time through three neighbouring nodes (the window's mean of the
    Lagrange interpolant through nodes ``k - 1, k, k + 1``, or the three nearest ones at the
    end of a run). Only ``usable`` nodes (a window of samples, the law's outputs defined)
    enter, within runs of consecutive ones: no stencil reaches across a jump of the inputs,
    a hold or the record's ends. A node outside a run of three keeps its own value (weight 1).

    A window mean differs from the value at its centre by ``h'' (w^2 - 1) / 24`` (w samples):
    on the transient after a velocity step of rate-and-state friction (time constant
    ``D_c / v`` = 0.17 s against 0.1 s windows) that was 1.5 % of the transient in every
    window after a step, and a +0.1 standard error bias of ``a`` that no noise shows."""
    n = grid.size
    out = np.zeros((len(stencil), n))
    centre = stencil.index(0)
    out[centre] = 1.0
    first, last = _runs(usable)
    ok = usable & (last - first >= 2) & (grid.hi > grid.lo)
    k = np.flatnonzero(ok)
    if not k.size:
        return out
    m = np.clip(k, first[k] + 1, last[k] - 1)
    nodes = np.stack([m - 1, m, m + 1])                         # (3, len(k))
    tau = grid.time[nodes] - grid.time[k]                       # node times about node k's
    w = (grid.hi[k] - grid.lo[k]).astype(np.float64)
    m1 = 0.5 * (grid.lo[k] + grid.hi[k] - 1) - grid.time[k]     # window's mean time about node k
    m2 = (w * w - 1.0) / 12.0 + m1 * m1                         # and its mean square
    for i in range(3):
        o1, o2 = tau[(i + 1) % 3], tau[(i + 2) % 3]
        weight = (m2 - (o1 + o2) * m1 + o1 * o2) / ((tau[i] - o1) * (tau[i] - o2))
        out[nodes[i] - k + centre, k] = weight                 # the stencil holds k itself
    return out
