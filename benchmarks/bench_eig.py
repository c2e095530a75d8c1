"""Eigenvalue throughput of the generated evaluators against LAPACK baselines.

Prints, for N Ostermeyer parameter sets drawn uniformly within +-30 % of the defaults:
sets/s of ``max_real`` (C, NumPy), ``is_stable`` (C, NumPy), batched
``numpy.linalg.eigvals`` on the same state matrices, the per-set ``scipy.linalg.eig``
loop (10^4 subset), the polynomial-root alternative, ctypes call overhead, cold
``modelgen generate`` time, evaluator load time from the cache and peak memory.

    python benchmarks/bench_eig.py [--sets 1000000] [--rounds 3] [--headline]

It starts with the headline: max Re for hoffmann_ostermeyer (6 finite eigenvalues) and
hoffmann_coulomb (4), generated C ``max_real`` and the kernel's single, two-lane
(previous), four-lane (AVX2) and eight-lane (AVX-512, the default where the CPU has it)
paths against batched ``numpy.linalg.eigvals``, medians of interleaved rounds in one run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np
from timing import timed


def sample(model, n, seed=0):
    rng = np.random.default_rng(seed)
    return {k: v * rng.uniform(0.7, 1.3, n) for k, v in model.parameters.items()}


def interleaved(fns: dict, rounds: int = 3) -> dict:
    """Median wall seconds of each ``fns[key]()`` over ``rounds`` rounds, the keys run in
    turn within each round (so load changes hit every candidate alike)."""
    times = {key: [] for key in fns}
    for _ in range(rounds):
        for key, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[key].append(time.perf_counter() - t0)
    return {key: float(np.median(v)) for key, v in times.items()}


def headline(name: str, n: int, rounds: int) -> None:
    """max Re of ``name``'s finite eigenvalues for n sets: generated C ``max_real`` and the
    kernel paths on precomputed A against batched ``numpy.linalg.eigvals``, interleaved."""
    import modelgen
    from modelgen.codegen import build

    model = modelgen.load_model(name)
    c = model.evaluator("c")
    params = sample(model, n)
    A = np.ascontiguousarray(c.state_matrix(params))
    nf = A.shape[1]
    lib = build.kernel()
    out = np.empty(n)
    fns = {"numpy.linalg.eigvals, batched, then max Re": lambda: np.linalg.eigvals(A).real.max(axis=1),
           "max_real, generated C (steady state + A + QR)": lambda: c.max_real(params),
           "kernel on precomputed A, 1 matrix at a time": lambda: lib.mg_max_real_batch(n, nf, A.ctypes.data,
                                                                                     out.ctypes.data),
           "kernel on precomputed A, 2 lanes (previous)": lambda: lib.mg_max_real2_batch(n, nf, A.ctypes.data,
                                                                                     out.ctypes.data),
           "kernel on precomputed A, 4 lanes (AVX2)": lambda: lib.mg_max_real4_batch(n, nf, A.ctypes.data,
                                                                                 out.ctypes.data),
           f"kernel on precomputed A, groups of 8 ({lib.mg_lanes()} lanes)": lambda: lib.mg_max_real8_batch(
               n, nf, A.ctypes.data, out.ctypes.data)}
    load = os.getloadavg()[0]
    med = interleaved(fns, rounds)
    base = med["numpy.linalg.eigvals, batched, then max Re"]
    print(f"{name}: {nf} finite eigenvalues, N = {n}, medians of {rounds} interleaved rounds, "
          f"load average {load:.2f} -> {os.getloadavg()[0]:.2f}")
    for label, seconds in med.items():
        print(f"  {label:50s} {seconds / n * 1e6:8.3f} us/set {base / seconds:7.1f}x")
    ref = np.linalg.eigvals(A).real.max(axis=1)
    mr = c.max_real(params)
    print(f"  max |max_real - LAPACK| = {np.nanmax(np.abs(mr - ref)):.1e}; "
          f"ratio max_real (C) / batched eigvals = {base / med['max_real, generated C (steady state + A + QR)']:.1f}x "
          f"(target >= 10x)\n")


def run_python(code: str, env=None) -> str:
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                            env={**os.environ, **(env or {})}, timeout=1200)
    if result.returncode != 0:
        raise RuntimeError(result.stderr)
    return result.stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=1_000_000)
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds for the headline ratios")
    parser.add_argument("--headline", action="store_true", help="only the headline ratios of both models")
    args = parser.parse_args()
    n = args.sets
    for name in ("hoffmann_ostermeyer", "hoffmann_coulomb"):
        headline(name, n, args.rounds)
    if args.headline:
        return

    import scipy.linalg

    import modelgen
    from modelgen.codegen import build

    model = modelgen.load_model("hoffmann_ostermeyer")
    c = model.evaluator("c")
    npy = model.evaluator("numpy")
    params = sample(model, n)
    print(f"load average at start: {os.getloadavg()[0]:.2f} (timings are wall clock, best of repeats)")
    print(f"machine: {os.cpu_count()} cores, numpy {np.__version__}, OpenMP threads {c.library.lib.mg_get_threads()}")
    print(f"N = {n} hoffmann_ostermeyer sets within +-30 % of the defaults\n")

    rows = []
    t_c, mr = timed(lambda: c.max_real(params), repeat=3)
    rows.append(("max_real, C (generated A + QR, 2 threads)", t_c))
    c.library.fn["set_threads"](1)
    t_c1, _ = timed(lambda: c.max_real(params), repeat=2)
    c.library.fn["set_threads"](0)
    rows.append(("max_real, C, 1 thread", t_c1))
    t_s, st = timed(lambda: c.is_stable(params), repeat=3)
    rows.append(("is_stable, C (char. poly + Routh-Hurwitz)", t_s))
    t_np, mr_np = timed(lambda: npy.max_real(params))
    rows.append(("max_real, NumPy backend (chunked eigvals)", t_np))
    t_snp, _ = timed(lambda: npy.is_stable(params))
    rows.append(("is_stable, NumPy backend", t_snp))

    A = c.state_matrix(params)
    t_eig, lam = timed(lambda: np.linalg.eigvals(A))
    rows.append(("numpy.linalg.eigvals, batched (N,6,6), eig only", t_eig))
    subset = A[:10_000]
    t_loop, _ = timed(lambda: [scipy.linalg.eig(a, right=False) for a in subset])
    t_loop *= n / len(subset)
    rows.append(("scipy.linalg.eig per-set loop (10^4, scaled)", t_loop))

    lib = build.kernel()
    coef = np.ascontiguousarray(c.char_poly(params))
    wr, wi = np.empty((n, 6)), np.empty((n, 6))
    t_kernel, _ = timed(lambda: lib.mg_eigvals_batch(n, 6, A.ctypes.data, wr.ctypes.data, wi.ctypes.data), 2)
    rows.append(("kernel QR on precomputed A (all eigenvalues)", t_kernel))
    t_roots, _ = timed(lambda: lib.mg_poly_roots_batch(n, 6, coef.ctypes.data, wr.ctypes.data, wi.ctypes.data), 2)
    rows.append(("kernel Aberth roots of char. poly (alternative)", t_roots))
    roots = wr + 1j * wi

    print(f"{'what':52s} {'sets/s':>12s} {'us/set':>8s} {'vs eigvals':>10s}")
    for label, seconds in rows:
        print(f"{label:52s} {n / seconds:12.3e} {seconds / n * 1e6:8.3f} {t_eig / seconds:9.1f}x")

    valid = np.isfinite(mr)
    ref = lam.real.max(axis=1)
    scale = np.abs(lam).max(axis=1)
    print(f"\nmax_real C vs LAPACK: max |diff| / spectral radius = "
          f"{np.nanmax(np.abs(mr - ref)[valid] / scale[valid]):.2e}; NumPy backend max |diff| = "
          f"{np.nanmax(np.abs(mr_np - mr)):.2e}")
    margin = np.abs(mr) > 1e-9
    print(f"is_stable agrees with max_real < 0 on {np.mean((st == (mr < 0))[margin]) * 100:.4f} % "
          f"(|max Re| > 1e-9), stable fraction {np.mean(mr < 0):.3f}")
    sub = slice(0, min(n, 100_000))
    root_err = np.abs(roots[sub, :, None] - lam[sub, None, :]).min(axis=1).max(axis=1) / scale[sub]
    print(f"Aberth roots vs LAPACK: median rel. error {np.median(root_err):.1e}, max {root_err.max():.1e}")
    print(f"load average now: {os.getloadavg()[0]:.2f}")
    print(f"\nratios: max_real (C) / batched eigvals = {t_eig / t_c:.1f}x (target >= 10x); "
          f"is_stable / batched eigvals = {t_eig / t_s:.1f}x (target >= 20x); "
          f"max_real (C) / scipy loop = {t_loop / t_c:.0f}x")

    one = {k: v[:1] for k, v in params.items()}
    p1, _ = c._checked(one)      # the (n_params, 1) parameter block the kernel reads
    out1 = np.empty(1)
    fn = c._fn["max_real"]
    calls = 20000
    t_call, _ = timed(lambda: [fn(p1.ctypes.data, out1.ctypes.data, 1) for _ in range(calls)], 3)
    t_api, _ = timed(lambda: [c.max_real(one) for _ in range(2000)], 3)
    print(f"\nctypes per-call cost (raw pointers, N=1, incl. one max_real): {t_call / calls * 1e6:.2f} us; "
          f"full API call for one set: {t_api / 2000 * 1e6:.1f} us")

    with tempfile.TemporaryDirectory() as tmp:
        env = {"MODELGEN_CACHE_DIR": os.path.join(tmp, "cache")}
        start = time.perf_counter()
        run_python(f"""
            from modelgen.cli import main
            raise SystemExit(main(["generate", "--out", {os.path.join(tmp, 'gen')!r}]))""", env)
        cold = time.perf_counter() - start
        start = time.perf_counter()
        run_python(f"""
            from modelgen.cli import main
            raise SystemExit(main(["generate", "--out", {os.path.join(tmp, 'gen2')!r}]))""", env)
        warm = time.perf_counter() - start
    print(f"modelgen generate, both models: cold (empty cache, incl. sympy derivation) {cold:.2f} s; "
          f"with the derivation cached {warm:.2f} s (target <= 10 s cold)")
    load = run_python("""
        import time
        t = time.perf_counter()
        import modelgen
        ev = modelgen.load_model("hoffmann_ostermeyer").evaluator()
        print(f"{time.perf_counter() - t:.3f} {ev.backend}")""")
    print(f"load_model(...).evaluator() from cache in a fresh process: {load.split()[0]} s "
          f"(backend {load.split()[1]}, target <= 0.5 s)")

    for what in ("max_real", "eigenvalues", "is_stable"):
        for backend in ("c", "numpy"):
            peak = run_python(f"""
                import resource, numpy as np, modelgen
                m = modelgen.load_model("hoffmann_ostermeyer"); ev = m.evaluator({backend!r})
                rng = np.random.default_rng(0)
                p = {{k: v * rng.uniform(0.7, 1.3, {n}) for k, v in m.parameters.items()}}
                def hwm():
                    for line in open("/proc/self/status"):
                        if line.startswith("VmHWM"):
                            return int(line.split()[1]) / 1024
                before = hwm()
                with open("/proc/self/clear_refs", "w") as f:   # reset the high-water mark
                    f.write("5")
                r = ev.{what}(p)
                print(before, hwm())""")
            setup, during = map(float, peak.split())
            print(f"peak RSS while evaluating {what}({n} sets), {backend}: {during:.0f} MB "
                  f"(process peak before, incl. imports/build: {setup:.0f} MB; target <= 1536 MB)")


if __name__ == "__main__":
    main()
