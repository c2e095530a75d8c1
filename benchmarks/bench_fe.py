"""M0 disc brake (4669 DOF): the acceptance items of the FE issue, each PASS or FAIL.

Measures, on this machine and in this run (the load average is printed at the start and
the end; times are medians of --repeat runs where timed):

1. full solve at Omega = 4 pi, region -50 < Re < 1000, 0 < Im < 40000: time (<= 7 s);
   every eigenvalue with Re > 0, listed, and its largest relative change under other
   shifts (k = 16 and 32 eigenvalues per shift, other start vectors; <= 1e-8);
2. POD reduction from 3 speed snapshots (Omega = 2 pi, 5 pi, 8 pi): reduction time
   (<= 20 s); relative eigenvalue error (max over region eigenvalues, relative to the
   largest modulus) at three held-back speeds (3 pi, 4 pi, 7 pi; <= 1e-6); the same
   stability verdict; the speed-up per point of the batched reduced model over the full
   solve (>= 50x). The reduction is the POD of the snapshots' eigenvectors followed by a
   second-level POD of that model's own region eigenvectors at 7 speeds (no full solves,
   included in the reduction time), which keeps the error and shrinks d;
3. a 50 x 50 (Omega, mu) stability map (Omega in [2 pi, 8 pi], mu in [0.2, 0.6]) within
   2 minutes from scratch: the map's reduced model reuses the 3 speed snapshots of item 2
   and adds 2 full solves across the coefficient (Omega = 5 pi, mu = 0.2 and 0.6); a
   second-level reduction over a 5 x 5 grid of that model's own eigenvectors and a
   truncation to --map-dimension make each point cheap; the batched reduced eigenvalues
   run in two threads (BLAS at one thread each). "From scratch" adds item 2's reduction
   time. The map model is checked against full solves at three points off the grid; the
   previous pipeline (6 fresh snapshots keeping region eigenvectors, d = 100) is timed and
   checked in the same run as the baseline;
4. P(stable) of M0 for the default friction procedure (``modelgen run`` with the Coulomb
   law on the built-in synthetic procedure, 461 applications; Omega fixed at its default
   4 pi): the coefficient mu scales the whole friction term (KR and the friction damping
   DR*Omega_ref/Omega) by mu/mu_ref with mu_ref = 0.4, the coefficient the matrices are
   ASSUMED to be built with (the source does not state it); the M0 file's sensitivity
   re-evaluates P(stable) at mu_ref = 0.3 and 0.5. PASS when the study's reduced model agrees with the held-back full
   solves on every verdict.

Published for comparison (Graebner et al., ZAMM 2016, Table 2; MATLAB, 4-core i7): full
7.1 s per Omega; POD (5 snapshots, d = 75) 17.3 s to reduce, 0.07 s per Omega, relative
error <~ 1e-6. Needs the M0 matrices (see modelgen/fe/m0.py). Usage::

    python benchmarks/bench_fe.py [--repeat 3] [--map 50] [--map-dimension 100] [--out DIR] [--skip-study]
                                  [--study-range] [--no-baseline] [--study-reference]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import tempfile
import time

import numpy as np
from timing import load_average, timed

import modelgen
from modelgen.fe import m0
from modelgen.fe.cea import CEAOptions
from modelgen.fe.reduce import compare
from modelgen.fe.stability import map_figure, stability_map

PI = np.pi
REGION = (-50.0, 1000.0, 0.0, 40000.0)
PUBLISHED = {"full": 7.1, "reduce": 17.3, "per_point": 0.07}
TARGETS = {"full": 7.0, "change": 1e-8, "reduce": 20.0, "error": 1e-6, "speedup": 50.0, "map": 120.0}


class Solved:
    """Full-solve eigenvalues computed once, answered as an evaluator would (for compare)."""

    def __init__(self, eigenvalues):
        self.known = eigenvalues

    def eigenvalues(self, params, region):
        return self.known


# ---------------------------------------------------------------------------- previous implementation
# The continuation's Riccati iteration and small-block steps as they were before every set of a
# group stopped at its own convergence (every set stepped as often as the group's slowest one):
# kept here as the reference the benchmark times the continuation against.

def previous_decouple(B, nt, allowed, region):
    """``modelgen.fe.continuation._decouple`` before the per-set stop (same returns, with the
    steps summed over the sets)."""
    from modelgen.fe import continuation as fc

    re_lo, _, im_lo, im_hi = region
    n = B.shape[0]
    BTT, BTU, BUT, BUU = B[:, :nt, :nt], B[:, :nt, nt:], B[:, nt:, :nt], B[:, nt:, nt:]
    t, u = np.arange(nt), np.arange(B.shape[1] - nt)
    FTT, FUU = BTT.copy(), BUU.copy()
    FTT[:, t, t] = 0
    FUU[:, u, u] = 0
    G = 1 / (BUU[:, u, u][:, :, None] - BTT[:, t, t][:, None, :])
    Y = -BUT * G
    reach = np.abs(BTU).sum(axis=2).max(axis=1)
    converged = np.zeros(n, dtype=bool)
    iterations = 0
    while iterations < fc.MAX_ITERATIONS and not converged.all():
        right = BTU @ Y
        right += FTT
        new = Y @ right
        new -= FUU @ Y
        new -= BUT
        new *= G
        step = np.abs(new - Y).reshape(n, -1).max(axis=1)
        Y = new
        iterations += 1
        converged = (step <= fc.Y_TOL) | (step * reach <= allowed)
    W = BUU - Y @ BTU
    w = W[:, u, u]
    size = np.abs(W)
    ok = np.zeros(n, dtype=bool)
    for radius in (size.sum(axis=2) - np.abs(w), size.sum(axis=1) - np.abs(w)):
        outside = (w.real + radius < re_lo) | (w.imag + radius < im_lo) | (w.imag - radius > im_hi)
        ok |= np.all(outside, axis=1)
    ok &= converged
    if not ok.any():
        return ok, None, iterations, n * iterations
    return ok, previous_small_eigenvalues(BTT[ok] + BTU[ok] @ Y[ok]), iterations, n * iterations


def previous_small_eigenvalues(S):
    """``modelgen.fe.continuation._small_eigenvalues`` before a block that is done stopped stepping."""
    from modelgen.fe import continuation as fc

    n, k, _ = S.shape
    out = np.empty((n, k), dtype=complex)
    if not n:
        return out
    i = np.arange(k)
    eye = np.eye(k)
    scale = np.abs(S).reshape(n, -1).max(axis=1)
    done = np.zeros(n, dtype=bool)
    T = S
    with np.errstate(all="ignore"):
        for step in range(fc.SMALL_STEPS + 1):
            d = T[:, i, i]
            Z = T / (d[:, None, :] - d[:, :, None])
            Z[:, i, i] = 0
            if step:
                done = fc._diagonal_is_eigenvalues(T, Z, scale)
                if done.all() or step == fc.SMALL_STEPS:
                    break
            Z += eye
            try:
                T = np.linalg.solve(Z, T @ Z)
            except np.linalg.LinAlgError:
                break
    out[done] = T[done][:, i, i]
    if not done.all():
        out[~done] = np.linalg.eigvals(S[~done])
    return out


class previous_continuation:
    """A context running the continuation with :func:`previous_decouple` (the code of ``main``
    before the per-set stop)."""

    def __enter__(self):
        from modelgen.fe import continuation as fc

        self.saved = fc._decouple
        fc._decouple = previous_decouple
        return self

    def __exit__(self, *exc):
        from modelgen.fe import continuation as fc

        fc._decouple = self.saved
        return False


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def full_solve(model, repeat: int) -> dict:
    full = model.evaluator()
    at = {"Omega": 4 * PI}
    times, result = [], None
    for _ in range(repeat):
        t, result = timed(lambda: full.solve(at, REGION)[0])
        times.append(t)
    runs = ", ".join(f"{x:.2f}" for x in times)
    print(f"\nfull solve, Omega = 4 pi: {statistics.median(times):.2f} s (runs {runs}); "
          f"{len(result.shifts)} shifts, {result.solves} solves, {result.eigenvalues.size} eigenvalues in the region, "
          f"coverage {100 * result.coverage:.1f} % ({'complete' if result.complete else 'INCOMPLETE'}), max residual "
          f"{result.residuals.max():.1e}, rejected {result.rejected}")
    variants = [model.evaluator(options=CEAOptions(per_shift=k, seed=seed)).solve(at, REGION)[0]
                for k, seed in ((16, 1), (32, 2))]
    unstable = result.eigenvalues[result.eigenvalues.real > 0]
    print("eigenvalues with Re > 0 (1/s, rad/s, Hz) and their largest relative change under other shifts:")
    worst = 0.0
    for lam in unstable:
        change = max(np.abs(v.eigenvalues - lam).min() / abs(lam) for v in variants)
        worst = max(worst, change)
        print(f"  {lam.real:12.6f} {lam.imag:+14.6f}j  f = {lam.imag / (2 * PI):9.2f} Hz  change {change:.1e}")
    print(f"  shifts: k = 24: {len(result.shifts)}, k = 16: {len(variants[0].shifts)}, k = 32: "
          f"{len(variants[1].shifts)}; worst relative change {worst:.1e}")
    complete = result.complete and all(v.complete for v in variants)
    return {"time": statistics.median(times), "unstable": unstable, "worst": worst, "complete": complete,
            "evaluator": full}


OFF_GRID_SEED = 21


def off_grid(n: int, seed: int) -> np.ndarray:
    """``n`` speeds drawn uniformly from [2 pi, 8 pi] (a fixed seed): not the compression's
    training speeds (2 pi, 3 pi, ..., 8 pi), so that nothing is timed at a point the model
    was built at."""
    return np.random.default_rng(seed).uniform(2 * PI, 8 * PI, n)


def per_point_times(reduced, repeat: int, batch: int = 40) -> dict:
    """Median wall and process CPU seconds of one set per call (each call another off-grid
    speed) and per set of a batch of ``batch`` off-grid speeds, for the evaluator as it is and
    for the previous implementation (``hqr = False``: ``numpy.linalg.eigvals``, LAPACK's
    ``dgeev``), interleaved in the same run (the order alternated); the largest max-Re
    difference between them and whether one point per call equals the same point in the batch."""
    calls = max(3 * repeat, 9)
    singles = off_grid(calls, OFF_GRID_SEED)
    points = {"Omega": off_grid(batch, OFF_GRID_SEED + 1)}
    variants = {"now": True, "reference": False}
    runs = {name: {"one": [], "batched": [], "one_cpu": [], "batched_cpu": []} for name in variants}
    results, alone = {}, {name: [] for name in variants}

    def clocked(fn):  # wall and process CPU seconds (the CPU time is what a loaded machine leaves alone)
        wall, cpu = time.perf_counter(), time.process_time()
        out = fn()
        return time.perf_counter() - wall, time.process_time() - cpu, out

    reduced.eigenvalues({"Omega": singles[0]}, REGION)  # warm
    for k, omega in enumerate(singles):  # interleaved: both see the same load
        for name in (("now", "reference") if k % 2 == 0 else ("reference", "now")):
            reduced.hqr = variants[name]
            wall, cpu, one = clocked(lambda omega=omega: reduced.eigenvalues({"Omega": omega}, REGION))
            runs[name]["one"].append(wall)
            runs[name]["one_cpu"].append(cpu)
            alone[name].append(one[0])
            if k < max(repeat, 3):
                wall, cpu, results[name] = clocked(lambda: reduced.eigenvalues(points, REGION))
                runs[name]["batched"].append(wall / batch)
                runs[name]["batched_cpu"].append(cpu / batch)
    reduced.hqr = True
    in_batch = reduced.eigenvalues({"Omega": singles}, REGION)
    out = {name: {key: statistics.median(values) for key, values in r.items()} for name, r in runs.items()}
    out["runs"] = runs
    pairs = list(zip(results["now"], results["reference"])) + list(zip(alone["now"], alone["reference"]))
    out["max_re"] = max(abs(float(a.real.max()) - float(b.real.max())) for a, b in pairs if a.size and b.size)
    out["counts"] = all(a.size == b.size for a, b in pairs)
    out["agree"] = max(float(np.abs(np.sort_complex(a) - np.sort_complex(b)).max() / np.abs(b).max())
                       for a, b in pairs if b.size)
    out["alone"] = all(np.array_equal(a, b) for a, b in zip(alone["now"], in_batch))
    out["omega"] = (float(singles.min()), float(singles.max()))
    return out


def speed_reduction(model, full, repeat: int, compress_tol: float = 1e-5) -> dict:
    def build():
        first = model.reduced({"Omega": [2 * PI, 5 * PI, 8 * PI]}, REGION)
        return first, first.compressed({"Omega": np.linspace(2 * PI, 8 * PI, 7)}, tol=compress_tol)

    t_reduce, (first, reduced) = timed(build)
    basis = first.basis
    print(f"\nPOD from 3 speed snapshots: {t_reduce:.2f} s (snapshots {basis.seconds['snapshots']:.2f} s, "
          f"SVD {basis.seconds['svd']:.2f} s, projection {basis.seconds['projection']:.2f} s, second-level POD over "
          f"7 speeds {reduced.basis.seconds['compression']:.2f} s); {basis.vectors} snapshot vectors, d = {first.d} "
          f"(error estimate sigma_d+1/sigma_1 = {basis.error_estimate:.1e}), compressed to d = {reduced.d}")
    held = {"Omega": np.array([3 * PI, 4 * PI, 7 * PI])}
    oracle = Solved(full.eigenvalues(held, REGION))
    checks = compare(reduced, oracle, held, REGION)
    for c, omega, plain in zip(checks, held["Omega"], compare(first, oracle, held, REGION)):
        print(f"  held-back Omega = {omega / PI:.0f} pi: relative error {c['error']:.1e} (before the second level "
              f"{plain['error']:.1e}), {c['n_full']} eigenvalues (missing {c['missing']}, extra {c['extra']}), stable "
              f"full/reduced {c['stable_full']}/{c['stable_reduced']}, max Re {c['max_real_full']:.4f} / "
              f"{c['max_real_reduced']:.4f}")
    points = {"Omega": off_grid(40, OFF_GRID_SEED + 1)}
    per_point = statistics.median(timed(lambda: reduced.eigenvalues(points, REGION))[0]
                                  for _ in range(repeat)) / 40
    plain_point = statistics.median(timed(lambda: first.eigenvalues(points, REGION))[0]
                                    for _ in range(repeat)) / 40
    print(f"  reduced time per point {1e3 * per_point:.1f} ms (d = {reduced.d}; {1e3 * plain_point:.1f} ms at "
          f"d = {first.d}; batch of 40 off-grid speeds, {reduced.threads} threads)")
    times = per_point_times(reduced, repeat)
    now, ref = times["now"], times["reference"]
    runs = {name: ", ".join(f"{1e3 * x:.1f}" for x in times["runs"][name]["one_cpu"]) for name in ("now", "reference")}
    print(f"  off-grid points (Omega uniform in [2 pi, 8 pi], seeds {OFF_GRID_SEED} and {OFF_GRID_SEED + 1}; d = "
          f"{reduced.d}, {reduced.size} states, second level tol {compress_tol:g}), now against the previous "
          f"implementation (dgeev), interleaved, load {load_average()}:\n"
          f"    one point per call: wall {1e3 * now['one']:.2f} ms (previous {1e3 * ref['one']:.2f} ms, ratio "
          f"{ref['one'] / now['one']:.2f}); CPU {1e3 * now['one_cpu']:.2f} ms (runs {runs['now']}) against "
          f"{1e3 * ref['one_cpu']:.2f} ms (runs {runs['reference']}), ratio {ref['one_cpu'] / now['one_cpu']:.2f}\n"
          f"    batched, 40 points, {reduced.threads} threads: wall {1e3 * now['batched']:.2f} ms per point (previous "
          f"{1e3 * ref['batched']:.2f} ms, ratio {ref['batched'] / now['batched']:.2f}); CPU "
          f"{1e3 * now['batched_cpu']:.2f} ms per point against {1e3 * ref['batched_cpu']:.2f} ms, ratio "
          f"{ref['batched_cpu'] / now['batched_cpu']:.2f}\n"
          f"    eigenvalues {'the same count' if times['counts'] else 'DIFFERENT COUNTS'}, within "
          f"{times['agree']:.1e} of the largest modulus and max Re within {times['max_re']:.1e} 1/s of the previous "
          f"implementation's; one point per call {'bitwise equal to' if times['alone'] else 'DIFFERENT from'} the "
          f"same point in a batch")
    return {"time": t_reduce, "reduced": reduced, "first": first, "error": max(c["error"] for c in checks),
            "same": all(c["stable_full"] == c["stable_reduced"] and not c["missing"] for c in checks),
            "per_point": per_point, "times": times}


def dynamic_law_sets(repeat: int, n_sets: int = 2000) -> dict:
    """Per-set cost of the reduced model of the shipped example with Ostermeyer's dynamic law
    (pad on a strip, 220 DOF, law states bordered): ``n_sets`` sets over Omega and the law's
    beta, now, with the previous implementation (:func:`previous_decouple`: every set of a
    group stepping as often as its slowest) and with LAPACK for every set
    (``continuation = False``), interleaved in the same run; wall and process CPU time."""
    import modelgen
    from modelgen.fe.example import write_example

    paths = write_example(tempfile.mkdtemp(prefix="bench_fe_law_"))
    model = modelgen.load_model(paths["ostermeyer"])
    first = model.reduced({"Omega": [40.0, 60.0, 80.0], "beta": [1500.0, 2500.0]})
    X, Y = np.meshgrid(np.linspace(40.0, 80.0, 5), np.linspace(1500.0, 2500.0, 5), indexing="ij")
    reduced = first.compressed({"Omega": X.reshape(-1), "beta": Y.reshape(-1)})  # as the study: 5 per axis
    held = {"Omega": np.array([47.0, 63.0, 77.0]), "beta": np.array([1610.0, 2270.0, 1930.0])}
    checks = compare(reduced, model.evaluator(), held)
    print(f"\ndynamic-law model: first level d = {first.d}, compressed over 5 x 5 sets to d = {reduced.d}; against "
          f"full solves at 3 held-back sets: relative error {max(c['error'] for c in checks):.1e}, missing "
          f"{sum(c['missing'] for c in checks)}, extra {sum(c['extra'] for c in checks)}, verdicts "
          f"{'agree' if all(c['stable_full'] == c['stable_reduced'] for c in checks) else 'DIFFER'}")
    rng = np.random.default_rng(0)
    sets = {"Omega": rng.uniform(40.0, 80.0, n_sets), "beta": rng.uniform(1500.0, 2500.0, n_sets)}
    variants = {"now": {}, "previous": {"previous": True}, "reference": {"continuation": False}}
    runs = {name: [] for name in variants}
    cpu = {name: [] for name in variants}
    results, accepted = {}, 0
    for _ in range(repeat):  # interleaved: all see the same load
        for name, settings in variants.items():  # previous: main's continuation (previous_decouple); reference: LAPACK
            reduced.continuation = settings.get("continuation", True)
            with previous_continuation() if settings.get("previous") else contextlib.nullcontext():
                started = time.process_time()
                t, results[name] = timed(lambda: reduced.eigenvalues(sets))
                cpu[name].append((time.process_time() - started) / n_sets)
            runs[name].append(t / n_sets)
            if name == "now":
                accepted = reduced.tracked["accepted"]
    reduced.continuation = True
    out = {name: statistics.median(values) for name, values in runs.items()}
    same = all(x.size == y.size for x, y in zip(results["now"], results["reference"]))
    agree = max(float(np.abs(x - y).max() / np.abs(y).max()) for x, y in zip(results["now"], results["reference"])
                if y.size)
    max_re = {name: max(abs(float(x.real.max()) - float(y.real.max())) for x, y in
                        zip(results["now"], results[name]) if y.size) for name in ("previous", "reference")}
    listed = {name: ", ".join(f"{1e3 * x:.2f}" for x in runs[name]) for name in variants}
    out_cpu = {name: statistics.median(values) for name, values in cpu.items()}
    print(f"  CPU time per set (two threads): now {1e3 * out_cpu['now']:.3f} ms, previous "
          f"{1e3 * out_cpu['previous']:.3f} ms (ratio {out_cpu['previous'] / out_cpu['now']:.2f}), LAPACK "
          f"{1e3 * out_cpu['reference']:.3f} ms (ratio {out_cpu['reference'] / out_cpu['now']:.2f})")
    print(f"dynamic law (Ostermeyer, example pad on strip, n = {model.system.n}, reduced d = {reduced.d}, "
          f"{reduced.size} first-order states): {1e3 * out['now']:.3f} ms per set over {n_sets} sets ({accepted} by "
          f"the continuation; runs {listed['now']}); previous implementation {1e3 * out['previous']:.3f} ms (runs "
          f"{listed['previous']}), ratio {out['previous'] / out['now']:.2f}; LAPACK for every set "
          f"{1e3 * out['reference']:.3f} ms (runs {listed['reference']}), ratio {out['reference'] / out['now']:.2f}; "
          f"{'same counts, ' if same else 'COUNTS DIFFER, '}eigenvalues agree with LAPACK's to {agree:.1e} relative; "
          f"max Re to {max_re['reference']:.1e} 1/s of LAPACK's, {max_re['previous']:.1e} of the previous")
    return {**out, "agree": agree, "d": reduced.d}


def dask_shifts(n_disc: int = 100000, n_pad: int = 1000, batch: int = 2, band=(-27.0, -25.0, 4990.0, 4996.0)) -> dict:
    """The example writer at 2 (n_disc + n_pad) DOF (202 000 by default) on a local Dask
    cluster: the same CEA (rounds of ``batch`` shifts, so the same shifts and eigenvalues) with
    1 worker and with ``batch`` workers (one thread each); the speed-up per worker."""
    from dask.distributed import LocalCluster

    import modelgen
    from modelgen.fe.cea import CEAOptions
    from modelgen.fe.example import write_example
    from modelgen.runtime.executor import make_executor

    paths = write_example(tempfile.mkdtemp(prefix="bench_fe_dask_"), n_disc=n_disc, n_pad=n_pad)
    model = modelgen.load_model(paths["coulomb"])
    options = CEAOptions(batch=batch, max_per_shift=400)
    out = {}
    for workers in (1, batch):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with make_executor(scheduler=cluster.scheduler_address) as executor:
                t, r = timed(lambda: model.evaluator(options=options).solve({}, band, executor=executor)[0])
        out[workers] = (t, r)
        print(f"  {model.system.n} DOF, band {band}, {workers} Dask worker(s): {t:.1f} s, {r.eigenvalues.size} "
              f"eigenvalues, {'complete' if r.complete else 'INCOMPLETE'}, {len(r.shifts)} shifts in rounds of "
              f"{batch}, {r.solves} solves")
    (t1, r1), (tb, rb) = out[1], out[batch]
    same = np.array_equal(r1.eigenvalues, rb.eigenvalues)
    print(f"\nDask: speed-up {t1 / tb:.2f} with {batch} workers ({t1 / tb / batch:.2f} per worker); eigenvalues "
          f"{'bitwise equal' if same else 'DIFFERENT'}")
    return {"speedup": t1 / tb, "workers": batch, "same": same, "complete": rb.complete, "n": model.system.n}


def strip_band(seconds_budget: float = 600.0) -> dict:
    """The example writer at 40 400 DOF (n_disc = 20000, n_pad = 200): the number of
    eigenvalues below 800 Hz by inertia (Sylvester: negative pivots of the symmetric
    K - w^2 M, friction and gyroscopic terms left out) and the CEA of a sub-band
    (-30 < Re < 0, 4950 < Im < 5026.5 rad/s) with the density-driven shifts."""
    import scipy.sparse.linalg as sla

    import modelgen
    from modelgen.fe.cea import CEAOptions
    from modelgen.fe.example import matrices, write_example

    mats = matrices(20000, 200)
    K = (mats["K0"] + 60.0 ** 2 * mats["KG"]).tocsc()

    def below(w):
        lu = sla.splu((K - w * w * mats["M"]).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
        return int((lu.U.diagonal() < 0).sum())

    counts = {hz: below(2 * PI * hz) for hz in (400, 800)}
    paths = write_example(tempfile.mkdtemp(prefix="bench_fe_strip_"), n_disc=20000, n_pad=200)
    model = modelgen.load_model(paths["coulomb"])
    band = (-30.0, 0.0, 4950.0, 5026.5)
    t, r = timed(lambda: model.evaluator(options=CEAOptions(max_per_shift=400)).solve({}, band)[0])
    print(f"\n40 400-DOF strip: {counts[400]} eigenvalues below 400 Hz, {counts[800]} below 800 Hz (inertia of "
          f"K - w^2 M); sub-band {band}: {r.eigenvalues.size} eigenvalues in {t:.1f} s, "
          f"{'complete' if r.complete else 'INCOMPLETE'} (coverage {100 * r.coverage:.1f} %), {len(r.shifts)} shifts, "
          f"{r.factorizations} factorizations, {r.solves} solves")
    return {"counts": counts, "time": t, "complete": r.complete, "n": r.eigenvalues.size}


def stability_map_of(model, full, reduced, n: int, dimension: int, out: str | None) -> dict:
    grid = {"Omega": np.linspace(2 * PI, 8 * PI, n), "mu": np.linspace(0.2, 0.6, n)}

    def build():
        wide = model.reduced({"Omega": [5 * PI], "mu": [0.2, 0.6]}, REGION, reuse=reduced)
        X, Y = np.meshgrid(np.linspace(2 * PI, 8 * PI, 5), np.linspace(0.2, 0.6, 5), indexing="ij")
        compact = wide.compressed({"Omega": X.reshape(-1), "mu": Y.reshape(-1)}, tol=1e-5)
        return wide, compact, compact.with_dimension(min(dimension, compact.d))

    t_build, (wide, compact, map_model) = timed(build)
    t_map, smap = timed(lambda: stability_map(map_model, grid, REGION))
    print(f"\n{n} x {n} (Omega, mu) map: reduced model from the 3 speed snapshots (reused) + 2 full solves across mu "
          f"(d = {wide.d}), compressed over 5 x 5 sets (d = {compact.d}), truncated to d = {map_model.d}: "
          f"{t_build:.2f} s (new snapshots {wide.basis.seconds['snapshots']:.2f} s, compression "
          f"{compact.basis.seconds['compression']:.2f} s); map {t_map:.2f} s ({1e3 * t_map / n ** 2:.1f} ms per point, "
          f"{map_model.threads} threads); stable at {100 * smap.stable_fraction:.1f} % of the grid; unstable modes at "
          f"{', '.join(f'{f:.0f}' for f in np.unique(np.round(smap.unstable_frequencies(), -2)))} Hz (to 100 Hz)")
    check = {"Omega": np.array([2.7 * PI, 4.4 * PI, 6.9 * PI]), "mu": np.array([0.27, 0.51, 0.33])}
    worst = 0.0
    for c in compare(map_model, full, check, REGION):
        worst = max(worst, c["error"])
        print(f"  map model vs full off the grid: relative error {c['error']:.1e}, missing {c['missing']}, extra "
              f"{c['extra']}, stable full/reduced {c['stable_full']}/{c['stable_reduced']}, max Re "
              f"{c['max_real_full']:.3f} / {c['max_real_reduced']:.3f}")
    if out:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, "m0_stability_map.png"), "wb") as handle:
            handle.write(map_figure(smap, "M0: max Re λ over disc speed and friction coefficient"))
    return {"build": t_build, "map": t_map, "error": worst, "check": check}


def baseline_map(model, full, n: int, dimension: int, check: dict) -> dict:
    """The previous map pipeline, timed in the same run: 3 x 2 fresh snapshots with their
    region eigenvectors only, truncated to ``dimension``."""
    grid = {"Omega": np.linspace(2 * PI, 8 * PI, n), "mu": np.linspace(0.2, 0.6, n)}
    t_build, old = timed(lambda: model.reduced({"Omega": [2 * PI, 5 * PI, 8 * PI], "mu": [0.2, 0.6]}, REGION,
                                               keep="region", dimension=dimension))
    t_map, _ = timed(lambda: stability_map(old, grid, REGION))
    worst = max(c["error"] for c in compare(old, full, check, REGION))
    print(f"baseline (previous pipeline: 6 fresh snapshots, region vectors, d = {old.d}): model {t_build:.2f} s, "
          f"map {t_map:.2f} s, total {t_build + t_map:.2f} s; error off the grid {worst:.1e}")
    return {"total": t_build + t_map, "error": worst}


def default_study(path, ranges: dict | None = None) -> dict:
    from modelgen.fe.study import FEStudyOptions
    from modelgen.runtime import logs
    from modelgen.runtime.progress import Stages
    from modelgen.uq.study import StudyOptions, run_study

    logs.configure()   # the stage lines on stderr
    stages = Stages()
    fe = FEStudyOptions(ranges=ranges or {})
    t, result = timed(lambda: run_study(None, options=StudyOptions(models=(str(path),), fe=fe), stages=stages))
    name, = result.models
    r = result.summary["results"][name]
    fe = r["fe"]
    red = fe["reduced"]
    check = red["check"]
    p = r["p_stable"]
    where = "Omega = 4 pi" if not ranges else ", ".join(f"{k} in [{lo:.4g}, {hi:.4g}] (aleatory)"
                                                         for k, (lo, hi) in ranges.items())
    print(f"\ndefault procedure, Coulomb law, {where}: {r['n_applications']} applications ({r['n_failed']} "
          f"excluded), {fe['sets']} sets in {t:.1f} s; reduced model from {len(red['snapshots'])} full solves "
          f"(d = {red['first_level']['dimension']}), compressed over {red['compression_points']} sets to "
          f"d = {red['dimension']}, {1e3 * red['seconds_per_set']:.1f} ms per set")
    lo, hi = red["coefficient_range"]
    enters = ", ".join(fe["coefficient"]["enters"])
    print(f"  operating coefficient of the sets {lo:.3f} … {hi:.3f}; enters as {enters}; "
          f"assumptions: {' '.join(fe['coefficient']['assumptions'])}")
    for c in check["points"]:
        print(f"  held-back set mu = {c['mu']:.4f}: relative error {c['error']:.1e}, max Re full/reduced "
              f"{c['max_real_full']:.4f} / {c['max_real_reduced']:.4f}, stable "
              f"{c['stable_full']}/{c['stable_reduced']}")
    print(f"  P(stable) = {p['nominal']:.4f} [{p['min']:.4f}, {p['max']:.4f}] (alpha = 0); {check['near_boundary']} "
          f"sets closer to max Re = 0 than the measured max-Re error {check['max_real_error_max']:.2g} 1/s")
    modes = sorted(fe["unstable_modes"], key=lambda m: -m["applications"])[:6]
    print("  unstable modes (most applications first): " + "; ".join(
        f"{m['frequency_hz']['median']:.0f} Hz in {m['applications']} (growth median {m['growth_rate']['median']:.3g}"
        " 1/s)" for m in modes))
    for entry in fe.get("sensitivity", []):
        c = entry.get("check")
        print(f"  sensitivity {entry['parameter']} = {entry['value']}{' (the study)' if entry['study'] else ''}: "
              f"P(stable) nominal {entry['p_stable']:.4f}, {entry['unstable']} of {entry['applications']} unstable"
              + (f"; check at mu0 = {c['operating_coefficient']:.4f}: max Re full/reduced {c['max_real_full']:.5f} / "
                 f"{c['max_real_reduced']:.5f}" if c else ""))
    return {"p": p, "check": check, "time": t, "sensitivity": fe.get("sensitivity", [])}


def study_against_reference(path, repeat: int) -> dict:
    """The default-procedure M0 study (item 4) as it is, with the previous continuation
    (:func:`previous_decouple`) and with LAPACK's every eigenvalue of every reduced set
    (``ReducedEvaluator.continuation = False``), interleaved so all see the same load (the order
    rotated); medians of ``repeat`` of wall and process CPU time; every number compared."""
    from modelgen.fe.reduce import ReducedEvaluator
    from modelgen.fe.study import FEStudyOptions
    from modelgen.runtime.progress import Stages
    from modelgen.uq.study import StudyOptions, run_study

    def run(variant: str):
        ReducedEvaluator.continuation = variant != "reference"
        try:
            with previous_continuation() if variant == "previous" else contextlib.nullcontext():
                started = time.process_time()
                t, result = timed(lambda: run_study(None, options=StudyOptions(models=(str(path),),
                                                                                fe=FEStudyOptions()),
                                                    stages=Stages(quiet=True)))
                return t, time.process_time() - started, result
        finally:
            ReducedEvaluator.continuation = True

    names = ("now", "previous", "reference")
    times, cpu, results = {key: [] for key in names}, {key: [] for key in names}, {}
    for k in range(repeat):
        for name in names[k % 3:] + names[:k % 3]:  # interleaved, the order rotated
            t, c, results[name] = run(name)
            times[name].append(t)
            cpu[name].append(c)
            print(f"  study ({name}): {t:.1f} s, CPU {c:.1f} s (load {load_average()})", flush=True)
    (name,) = results["now"].models
    now, ref = (results[key].summary["results"][name] for key in ("now", "reference"))
    a, b = results["now"].models[name].values, results["reference"].models[name].values
    ok = np.isfinite(b)
    same_finite = bool(np.array_equal(np.isfinite(a), ok))
    worst = float(np.max(np.abs(a[ok] - b[ok]))) if ok.any() else 0.0
    fe_now, fe_ref = now["fe"], ref["fe"]
    tol = fe_ref["reduced"]["check"]["max_real_error_max"]
    same = (now["p_stable"] == ref["p_stable"] and fe_now["verdicts"] == fe_ref["verdicts"] and same_finite
            and fe_now["reduced"]["dimension"] == fe_ref["reduced"]["dimension"]
            and [e["p_stable"] for e in fe_now.get("sensitivity", [])] ==
            [e["p_stable"] for e in fe_ref.get("sensitivity", [])])
    med = {key: statistics.median(v) for key, v in times.items()}
    med_cpu = {key: statistics.median(v) for key, v in cpu.items()}
    listed = {key: ", ".join(f"{x:.1f}" for x in v) for key, v in times.items()}
    print(f"M0 study, default procedure: {med['now']:.1f} s now (runs {listed['now']}), {med['previous']:.1f} s "
          f"with the previous continuation (runs {listed['previous']}, ratio {med['previous'] / med['now']:.2f}), "
          f"{med['reference']:.1f} s with LAPACK for every set (runs {listed['reference']}, ratio "
          f"{med['reference'] / med['now']:.2f}); CPU {med_cpu['now']:.1f} s, {med_cpu['previous']:.1f} s (ratio "
          f"{med_cpu['previous'] / med_cpu['now']:.2f}), {med_cpu['reference']:.1f} s (ratio "
          f"{med_cpu['reference'] / med_cpu['now']:.2f})")
    p_vals = results["previous"].models[name].values
    both = np.isfinite(p_vals) & ok
    print(f"  max Re of the grid sets against the previous continuation: largest difference "
          f"{float(np.max(np.abs(a[both] - p_vals[both]))) if both.any() else 0.0:.1e} 1/s; P(stable) "
          f"{results['previous'].summary['results'][name]['p_stable']['nominal']:.4f}")
    print(f"  P(stable) {now['p_stable']['nominal']:.4f} [{now['p_stable']['min']:.4f}, {now['p_stable']['max']:.4f}] "
          f"(reference {ref['p_stable']['nominal']:.4f}); verdicts {fe_now['verdicts']}; d = "
          f"{fe_now['reduced']['dimension']} (reference {fe_ref['reduced']['dimension']}); max Re of the "
          f"{a.size} grid sets: largest difference {worst:.1e} 1/s (the reduced model's measured max-Re error "
          f"{tol:.1e}); {'same P(stable), verdicts and sensitivity' if same else 'NUMBERS DIFFER'}")
    tracked = fe_now["reduced"].get("continuation", {})
    nominal = np.abs(results["now"].models[name].nominal - results["reference"].models[name].nominal)
    print(f"  continuation: {tracked.get('accepted')} of {tracked.get('sets')} study sets accepted; max Re of the "
          f"nominal sets: largest difference {float(np.nanmax(nominal)):.1e} 1/s")
    print(f"  stage seconds now: {fe_now['reduced']['seconds']}, sensitivity {fe_now['seconds'].get('sensitivity')}")
    print(f"  stage seconds reference: {fe_ref['reduced']['seconds']}, sensitivity "
          f"{fe_ref['seconds'].get('sensitivity')}")
    return {"time": med["now"], "reference": med["reference"], "previous": med["previous"], "same": same,
            "worst": worst, "tolerance": tol}


def core_rows(args, a, b, c, base) -> list:
    """The acceptance rows of items 1-3 and the reduced points: (passed, text)."""
    speedup = a["time"] / b["per_point"]
    scratch = b["time"] + c["build"] + c["map"] if c is not None else None
    rows = [
        (a["time"] <= TARGETS["full"] and a["complete"],
         f"full solve at Omega = 4 pi in -50 < Re < 1000, 0 < Im < 40000: {a['time']:.2f} s (<= 7 s; published "
         f"{PUBLISHED['full']} s)"),
        (a["worst"] <= TARGETS["change"] and a["unstable"].size > 0,
         f"{a['unstable'].size} eigenvalues with Re > 0 (listed above), stable to {a['worst']:.1e} relative under a "
         f"change of shifts (<= 1e-8)"),
        (b["time"] <= TARGETS["reduce"],
         f"reduction from 3 speed snapshots: {b['time']:.2f} s (<= 20 s; published 17.3 s with 5 snapshots)"),
        (b["error"] <= TARGETS["error"],
         f"relative eigenvalue error at 3 held-back speeds: {b['error']:.1e} (<= 1e-6)"),
        (b["same"], "same stability verdict (and no eigenvalue missing) at the held-back speeds"),
        (speedup >= TARGETS["speedup"],
         f"speed-up per point: {speedup:.0f}x ({1e3 * b['per_point']:.1f} ms vs {a['time']:.2f} s; >= 50x)"),
    ]
    if c is not None:
        rows.append((scratch <= TARGETS["map"],
                     f"{args.map} x {args.map} (Omega, mu) map from scratch: {scratch:.1f} s (3-speed reduction "
                     f"{b['time']:.1f} s + map model {c['build']:.1f} s + map {c['map']:.1f} s; <= 120 s); map model "
                     f"error off the grid {c['error']:.1e}"
                     + (f"; previous pipeline {base['total']:.1f} s (ratio {scratch / base['total']:.2f}), "
                        f"error {base['error']:.1e}" if base else "")))
    now, ref = b["times"]["now"], b["times"]["reference"]
    rows += [
        (now["one"] <= 0.015 and a["time"] / now["one"] >= 200,
         f"one reduced point per call (off-grid speeds): {1e3 * now['one']:.2f} ms, {a['time'] / now['one']:.0f}x "
         f"the full solve (<= 15 ms, >= 200x; previous implementation {1e3 * ref['one']:.2f} ms in this run, "
         f"{a['time'] / ref['one']:.0f}x; CPU {1e3 * now['one_cpu']:.2f} against {1e3 * ref['one_cpu']:.2f} ms, ratio "
         f"{ref['one_cpu'] / now['one_cpu']:.2f})"),
        (now["batched"] <= 0.005,
         f"batched reduced points (40 off-grid speeds): {1e3 * now['batched']:.2f} ms each (<= 5 ms; previous "
         f"{1e3 * ref['batched']:.2f} ms; CPU {1e3 * now['batched_cpu']:.2f} against {1e3 * ref['batched_cpu']:.2f} "
         f"ms, ratio {ref['batched_cpu'] / now['batched_cpu']:.2f})"),
    ]
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--map", type=int, default=50, help="points per axis of the stability map")
    ap.add_argument("--map-dimension", type=int, default=100, help="basis dimension of the map's reduced model")
    ap.add_argument("--out", default=None, help="folder for the map figure (PNG)")
    ap.add_argument("--skip-study", action="store_true", help="leave out item 4 (the study, a few minutes)")
    ap.add_argument("--no-baseline", action="store_true", help="do not time the previous map pipeline")
    ap.add_argument("--skip-map", action="store_true", help="leave out item 3 (the map and its baseline)")
    ap.add_argument("--study-range", action="store_true",
                    help="also run the study with Omega as an aleatory range [2 pi, 8 pi] (several minutes more)")
    ap.add_argument("--compress-tol", type=float, default=1e-5,
                    help="truncation of item 2's second-level POD (d = 85 at 1e-5, 106 at 1e-6)")
    ap.add_argument("--dynamic-law", action="store_true", help="per-set cost of the Ostermeyer example's reduced model")
    ap.add_argument("--strip", action="store_true",
                    help="the 40 400-DOF example: eigenvalue count below 800 Hz and a sub-band's CEA (minutes)")
    ap.add_argument("--study-reference", action="store_true",
                    help="only item 4's study, now and with the previous implementation, interleaved (--repeat each)")
    ap.add_argument("--dask", action="store_true",
                    help="the 202 000-DOF example's shifts on a local Dask cluster, 1 and 2 workers (minutes)")
    args = ap.parse_args()
    folder = m0.locate()
    if folder is None:
        raise SystemExit("M0 matrices not found: set MODELGEN_M0_DIR (see modelgen/fe/m0.py)")
    start_load = load_average()
    print(f"load average at start: {start_load}  ({os.cpu_count()} CPUs; timings are medians of {args.repeat})")
    work = tempfile.mkdtemp(prefix="bench_fe_")
    path = m0.write_model(folder, work)
    if args.study_reference:
        if args.dynamic_law:
            f = dynamic_law_sets(args.repeat)
            print(f"  [{verdict(f['now'] <= 0.002)}] dynamic-law reduced set: {1e3 * f['now']:.3f} ms (<= 2 ms; "
                  f"previous continuation {1e3 * f['previous']:.3f} ms, LAPACK for every set "
                  f"{1e3 * f['reference']:.3f} ms in this run, load {load_average()})")
        r = study_against_reference(path, args.repeat)
        same = r["same"] and r["worst"] <= r["tolerance"]
        print(f"\nACCEPTANCE (load average at start {start_load}, at end {load_average()})\n"
              f"  [{verdict(r['time'] <= 30.0)}] FE study, default procedure: {r['time']:.1f} s (<= 30 s; previous "
              f"continuation {r['previous']:.1f} s, LAPACK for every set {r['reference']:.1f} s in this run)\n"
              f"  [{verdict(same)}] same numbers as LAPACK for every set (max Re to {r['worst']:.1e} 1/s)")
        return
    t_load, model = timed(lambda: modelgen.load_model(path))
    print(f"M0: n = {model.system.n}, matrices read and checked in {t_load:.2f} s")

    a = full_solve(model, args.repeat)
    b = speed_reduction(model, a["evaluator"], args.repeat, args.compress_tol)
    c = None if args.skip_map else stability_map_of(model, a["evaluator"], b["first"], args.map,
                                                    args.map_dimension, args.out)
    base = None if args.no_baseline or c is None else baseline_map(model, a["evaluator"], args.map,
                                                                   args.map_dimension, c["check"])
    d = None if args.skip_study else default_study(path)
    e = default_study(path, {"Omega": (2 * PI, 8 * PI)}) if args.study_range else None
    f = dynamic_law_sets(args.repeat) if args.dynamic_law else None
    g = strip_band() if args.strip else None
    h = dask_shifts() if args.dask else None
    end_load = load_average()

    rows = core_rows(args, a, b, c, base)
    if f is not None:
        rows.append((f["now"] <= 0.002, f"dynamic-law reduced set: {1e3 * f['now']:.3f} ms (<= 2 ms; previous "
                                        f"{1e3 * f['previous']:.3f} ms, LAPACK {1e3 * f['reference']:.3f} ms)"))
    if g is not None:
        rows.append((g["complete"], f"40 400-DOF strip: {g['counts'][800]} eigenvalues below 800 Hz (not 287); "
                                    f"sub-band with {g['n']}: {'complete' if g['complete'] else 'INCOMPLETE'} in "
                                    f"{g['time']:.0f} s"))
    if h is not None:
        rows.append((h["same"] and h["complete"],
                     f"{h['n']}-DOF example on a local Dask cluster: speed-up {h['speedup']:.2f} with {h['workers']} "
                     f"workers ({h['speedup'] / h['workers']:.2f} per worker), same eigenvalues, cover complete"))
    if d is not None:
        rows.append((d["time"] <= 30.0, f"FE study, default procedure: {d['time']:.0f} s (<= 30 s)"))
        rows.append((d["check"]["verdicts_agree"],
                     f"P(stable) of M0, default procedure, Coulomb, mu/mu_ref with mu_ref = 0.4 ASSUMED: "
                     f"{d['p']['nominal']:.4f} [{d['p']['min']:.4f}, {d['p']['max']:.4f}] (alpha = 0); reduced model "
                     f"error at held-back sets {d['check']['error_max']:.1e}, verdicts agree; {d['time']:.0f} s"))
    if e is not None:
        rows.append((e["check"]["verdicts_agree"],
                     f"P(stable) of M0 with Omega an aleatory range [2 pi, 8 pi]: {e['p']['nominal']:.4f} "
                     f"[{e['p']['min']:.4f}, {e['p']['max']:.4f}]; reduced model error at held-back sets "
                     f"{e['check']['error_max']:.1e}; {e['time']:.0f} s"))
    print(f"\nACCEPTANCE (load average at start {start_load}, at end {end_load}; 2-core machine shared or not: "
          "read absolute times with the load)")
    for ok, text in rows:
        print(f"  [{verdict(ok)}] {text}")
    print("\n| quantity | published (MATLAB, 4-core i7) | here | ratio here/published |")
    print("|---|---|---|---|")
    print(f"| full solve per Omega | {PUBLISHED['full']} s | {a['time']:.2f} s | {a['time'] / PUBLISHED['full']:.2f} |")
    print(f"| POD reduce | {PUBLISHED['reduce']} s (5 snapshots, d = 75) | {b['time']:.2f} s (3 snapshots, "
          f"d = {b['reduced'].d}) | {b['time'] / PUBLISHED['reduce']:.2f} |")
    print(f"| reduced per Omega | {PUBLISHED['per_point']} s | {b['per_point']:.3f} s | "
          f"{b['per_point'] / PUBLISHED['per_point']:.2f} |")


if __name__ == "__main__":
    main()
