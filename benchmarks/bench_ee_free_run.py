"""The free-run check tried for equation error's drag bias, and why it was not kept.

One Gauss-Newton step of the output-error cost from an ``ok`` equation-error estimate: the
fitted law simulated over the application from its first smoothed state on the measured
inputs (the initial state free beside the parameters), its sensitivities by forward
differences of one batched simulation. On white noise the step is output error's estimate
less equation error's, and per parameter

    H = step / sqrt(max(se_ee^2 - se_gn^2, 0) + max(se_hac^2 - se_gn^2, 0) + tau^2 se_ee^2)

is a Hausman statistic (``se_gn`` the step's white-noise standard error, ``se_hac`` the
same from its residual summed over 20 contiguous blocks, ``tau`` a floor for the accuracy
of the standard errors). Prints, per procedure, how many ``ok`` equation-error fits have
max |H| above 2.5 / 3 / 3.5 (with and without the block term) and the check's CPU per
application against the fit's (docs/identification.md, *Equation error on drags*).

    python benchmarks/bench_ee_free_run.py [--default] [--seeds 0,1,2] [--tau 0.3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: relative size of the forward-difference steps of the sensitivities
_STEP = 1e-6
#: contiguous blocks per output over which the step's residual variance is summed
BLOCKS = 20


def _inputs(est, signals) -> np.ndarray:
    """The measured inputs (n_inputs, n); a sample the sensor lost takes the smoothed value."""
    law = est.law
    out = np.array(est.inputs_, dtype=np.float64, copy=True)
    for i, name in enumerate(law.inputs):
        raw = np.asarray(signals.raw(law.column(name)), dtype=np.float64)
        out[i] = np.where(np.isfinite(raw), raw, out[i])
    return out


def free_run_step(est, signals) -> dict | None:
    """``{parameter: step in standard errors}`` of one output-error Gauss-Newton step from
    the ``ok`` equation-error estimate ``est`` (module doc), or None where it cannot be taken
    (a law that does not simulate, no finite standard error)."""
    from modelgen.lawsim.exponential import integrate

    law = est.law
    sim = law.simulator
    states = list(law.states)
    free = [k for k in law.library.parameters if k not in law.fixed and k in sim.params]
    if not free or getattr(est, "values_", None) is None:
        return None
    p0 = np.array([est.params_.get(k, np.nan) for k in sim.params], dtype=np.float64)
    x0 = np.array([est.values_[s][0] for s in states], dtype=np.float64)
    if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(x0))):
        return None
    u = _inputs(est, signals)
    K = len(free) + len(states)
    P, X0 = np.tile(p0, (K + 1, 1)), np.tile(x0, (K + 1, 1))
    h = np.empty(K)
    for i, k in enumerate(free):
        j = sim.params.index(k)
        h[i] = _STEP * max(abs(p0[j]), 1e-12)
        P[1 + i, j] += h[i]
    for i in range(len(states)):
        h[len(free) + i] = _STEP * max(abs(x0[i]), 1.0)
        X0[1 + len(free) + i, i] += h[len(free) + i]
    X = integrate(sim.unit, P, X0, np.broadcast_to(u, (K + 1, *u.shape)), signals.dt, diverged="nan")
    if not np.all(np.isfinite(X)):
        return None
    rows_a, rows_b = [], []
    observed = est.observed(signals)
    for i, s in enumerate(states):
        raw = np.asarray(signals.raw(law.column(s)), dtype=np.float64)
        seen = observed & np.isfinite(raw)
        noise = float(np.sqrt(np.mean((raw[seen] - est.values_[s][seen]) ** 2))) if seen.any() else 0.0
        if not noise > 0:
            continue
        sens = (X[1:, i, :] - X[0, i, :]) / h[:, None]           # (K, n)
        rows_a.append(sens[:, seen].T / noise)
        rows_b.append((raw[seen] - X[0, i, seen]) / noise)
    if not rows_a:
        return None
    A, b = np.vstack(rows_a), np.concatenate(rows_b)
    blocks = np.concatenate([np.minimum(np.arange(a.shape[0]) * BLOCKS // a.shape[0], BLOCKS - 1) + BLOCKS * i
                             for i, a in enumerate(rows_a)])
    scale = np.sqrt(np.sum(A * A, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    An = A / scale
    inverse = np.linalg.pinv(An.T @ An, rcond=1e-12, hermitian=True)
    delta = inverse @ (An.T @ b)
    # the step's own variance from its residual, in contiguous blocks (batch means): a slow
    # departure of the free run (a model error, coloured noise) widens it; white noise does not
    e = b - An @ delta
    g = np.zeros((BLOCKS * len(rows_a), An.shape[1]))
    np.add.at(g, blocks, An * e[:, None])
    sandwich = inverse @ (g.T @ g) @ inverse * (e.size / max(e.size - An.shape[1], 1))
    delta, cov = delta / scale, inverse / np.outer(scale, scale)
    sandwich = sandwich / np.outer(scale, scale)
    order = list(law.library.parameters)
    se = np.sqrt(np.diag(np.asarray(est.covariance_, dtype=np.float64)))
    out = {}
    for i, k in enumerate(free):
        e = se[order.index(k)]
        out[k] = float(delta[i] / e) if np.isfinite(e) and e > 0 else float("nan")
        out["gn_ratio_" + k] = float(np.sqrt(cov[i, i]) / e)
        out["hac_ratio_" + k] = float(np.sqrt(sandwich[i, i]) / e)
    return out


def statistic(st: dict, params, tau: float, blocks: bool = True) -> float:
    """max |H| over ``params`` (module doc) of one :func:`free_run_step` result."""
    out = 0.0
    for k in params:
        gn, hac = st["gn_ratio_" + k], st["hac_ratio_" + k]
        var = max(1 - gn ** 2, 0) + (max(hac ** 2 - gn ** 2, 0) if blocks else 0.0) + tau ** 2
        out = max(out, abs(st[k]) / np.sqrt(var))
    return out


def _applications(args):
    from modelgen.data import default_procedure, open_procedure

    if args.default:
        yield "default", open_procedure(default_procedure()).applications()
        return
    import independent_truth as it

    for seed in [int(s) for s in args.seeds.split(",")]:
        folder = Path(tempfile.mkdtemp())
        it.generate(seed, args.applications, folder / "rig.csv", replicates=0)
        yield f"independent seed {seed}", open_procedure(folder / "rig.csv").applications()


def main(argv=None) -> int:
    import modelgen
    from modelgen.identify.base import Signals
    from modelgen.identify.fit import estimate, prepare

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--default", action="store_true", help="the default study's procedure")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--applications", type=int, default=60)
    ap.add_argument("--tau", type=float, default=0.3)
    args = ap.parse_args(argv)
    law = prepare(modelgen.load_model("hoffmann_ostermeyer").law)
    for name, apps in _applications(args):
        stats, fit_cpu, check_cpu = [], 0.0, 0.0
        for app in apps:
            signals = Signals(app)
            t0 = time.process_time()
            est = estimate(app, law, {"strategy": "equation-error"}, signals)
            t1 = time.process_time()
            st = free_run_step(est, signals) if est.status_ == "ok" else None
            fit_cpu, check_cpu = fit_cpu + t1 - t0, check_cpu + time.process_time() - t1
            if st:
                stats.append(st)
        params = law.library.parameters
        for blocks in (True, False):
            h = [statistic(st, params, args.tau, blocks) for st in stats]
            print(f"{name}: {len(stats)} ok equation-error fits; max |H| (tau {args.tau:g}, "
                  f"{'with' if blocks else 'without'} the block term) above 2.5 / 3 / 3.5: "
                  + " / ".join(str(int(np.sum(np.array(h) > t))) for t in (2.5, 3.0, 3.5)))
        print(f"{name}: CPU of the fits {fit_cpu:.2f} s, of the check {check_cpu:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
