"""Calibration of the sampling interval: spread of P(stable) over independent procedures.

Runs the whole study on K independent synthetic procedures (the built-in generator with
seeds ``--seeds``, default 100-115) and compares, per friction model, the standard
deviation of the nominal P(stable) over the procedures (what "another procedure on the
same material" really does) with the mean standard error the bootstrap reports from one
procedure, for every bootstrap method (iid, moving-block, stationary) on the same study
arrays, with the block length chosen as the study chooses it (per model: the longest
Politis-White length over that model's curves and the measured COF summaries of its own
applications, :func:`modelgen.uq.study.model_series`) and, for comparison, from the three
curves alone (``moving-block (own curves)``). A
calibrated interval has ratio spread / mean SE near 1; the acceptance band of issue 11 is
[0.6, 1.6] for both models.

The standard deviation over K procedures is itself uncertain: its standard error,
``sd / sqrt(2 (K - 1))`` (normal approximation), is printed beside it; use 16 or more
seeds for a ratio good to about +-20 %.

By default every procedure has the generator's default size, so the serial-correlation
structure (power blocks, carried-over temperature, pad memory) is the study's own.
``--applications`` / ``--duration`` shorten it for a smoke test only: a shorter duration
keeps the sequence of applications (schedule, carried-over state, pad memory) but
changes what one application holds (the ramp-in weighs more in the mean COF, so the
Coulomb P(stable) moves); fewer applications change the sequence itself (fewer power
blocks, a shorter sequence relative to the memory). The header says which was used.

The calibration of the headline interval (block bootstrap and sequence model) on four
generators with different memory is ``benchmarks/bench_sampling.py``; ``--sampling-store
DIR`` prints its table of the runs stored in DIR for ``--seeds`` (default 100-119 there)
instead of running this benchmark.

Usage (from the repository root)::

    python benchmarks/bench_calibration.py [--seeds 100-115] [--workers 2] [--json out.json]
        [--fixed-blocks 1,10,40] [--model-error off]
    python benchmarks/bench_calibration.py --sampling-store /tmp/sampling --seeds 100-119 --truth-seeds 1000-1099
        [--diagnose]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

METHODS = ("iid", "moving-block", "stationary")
ACCEPT = (0.6, 1.6)


def parse_seeds(text: str) -> list[int]:
    """``"100-115"`` or ``"100,103,107"`` (or a mix) -> sorted unique seeds."""
    seeds: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = (int(x) for x in part.split("-", 1))
            seeds.update(range(a, b + 1))
        else:
            seeds.add(int(part))
    if not seeds:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}")
    return sorted(seeds)


def one_procedure(task: tuple) -> dict:
    """Synthesize one procedure, run the study, bootstrap its arrays with every method as the
    study chooses the block length (one per procedure, from every model's curves and the
    measured COF summaries), with the former per-model rule (``own curves``) and with the
    moving-block bootstrap at each fixed block length asked for."""
    seed, synth_args, n_boot, fixed = task
    import numpy as np

    from modelgen.data import synthesize
    from modelgen.uq import bootstrap
    from modelgen.uq.study import StudyOptions, model_series, run_study

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"modelgen-calib-{seed}-") as tmp:
        path = Path(tmp) / f"procedure-{seed}.parquet"
        synthesize(path, seed=seed, **synth_args)
        result = run_study(path, options=StudyOptions(n_boot=n_boot, seed=0, extremes_check=False,
                                                      identification_draws=0, sweeps=False))
    out = {"seed": seed, "models": {}}
    for name, ms in result.models.items():
        series = model_series(ms)           # the study chooses each model's block length from its own series
        curves = {"nominal": ms.nominal, "min": ms.upper, "max": ms.lower}
        row = {"label": ms.label, "p_stable": ms.summary["p_stable"]["nominal"],
               "n": int(np.isfinite(ms.nominal).sum()), "methods": {}}
        for method in METHODS + ("moving-block (own curves)",):
            if method.endswith("(own curves)"):
                b = bootstrap.bootstrap_p_stable(curves, n_boot=n_boot, seed=0, method="moving-block")
                source = "own curves"
            else:
                length, source = bootstrap.procedure_block_length(method, series)
                b = bootstrap.bootstrap_p_stable(curves, n_boot=n_boot, seed=0, method=method, block_length=length)
            meta = b["_meta"]
            row["methods"][method] = {"std": b["nominal"]["std"], "block_length": meta["block_length"],
                                      "block_length_from": source}
            row["lag1"] = meta["lag1_autocorrelation"]["nominal"]
            row["lag1_indicator"] = meta["lag1_autocorrelation_indicator"]["nominal"]
        row["fixed"] = {str(b): bootstrap.bootstrap_p_stable(curves, n_boot=n_boot, seed=0, block_length=b)
                        ["nominal"]["std"] for b in fixed}
        out["models"][name] = row
    out["seconds"] = time.perf_counter() - t0
    return out


def run_all(seeds: list[int], synth_args: dict, n_boot: int, workers: int, fixed=()) -> list[dict]:
    tasks = [(s, synth_args, n_boot, tuple(fixed)) for s in seeds]
    done: list[dict] = []

    def report(res: dict) -> None:
        done.append(res)
        ps = ", ".join(f"{m['label']} P = {m['p_stable']:.3f}" for m in res["models"].values())
        print(f"bench_calibration: seed {res['seed']} done ({len(done)}/{len(seeds)}, "
              f"{res['seconds']:.1f} s): {ps}", file=sys.stderr, flush=True)

    if workers <= 1:
        for t in tasks:
            report(one_procedure(t))
    else:
        os.environ.setdefault("OMP_NUM_THREADS", "1")   # one process per core, no oversubscription
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(one_procedure, t) for t in tasks]):
                report(fut.result())
    return sorted(done, key=lambda r: r["seed"])


def summarise(results: list[dict]) -> dict:
    import numpy as np

    out = {}
    for name in results[0]["models"]:
        rows = [r["models"][name] for r in results]
        p = np.array([row["p_stable"] for row in rows])
        k = p.size
        sd = float(p.std(ddof=1)) if k > 1 else float("nan")
        entry = {"label": rows[0]["label"], "k": k, "p_mean": float(p.mean()), "spread": sd,
                 "spread_se": sd / math.sqrt(2 * (k - 1)) if k > 1 else float("nan"),
                 "lag1_mean": float(np.mean([row["lag1"] for row in rows])),
                 "lag1_indicator_mean": float(np.mean([row["lag1_indicator"] for row in rows])),
                 "methods": {}}
        for method in rows[0]["methods"]:
            se = np.array([row["methods"][method]["std"] for row in rows])
            bl = np.array([row["methods"][method]["block_length"] for row in rows])
            ratio = sd / float(se.mean())
            sources = [row["methods"][method]["block_length_from"] for row in rows]
            entry["methods"][method] = {
                "mean_se": float(se.mean()), "ratio": ratio,
                "block_length": {"median": float(np.median(bl)), "min": float(bl.min()), "max": float(bl.max())},
                "block_length_from": max(set(sources), key=sources.count) if sources else "",
                "accepted": bool(ACCEPT[0] <= ratio <= ACCEPT[1])}
        entry["fixed_block_ratio"] = {b: sd / float(np.mean([row["fixed"][b] for row in rows]))
                                      for b in rows[0]["fixed"]}
        out[name] = entry
    return out


def _sampling_table(parser: argparse.ArgumentParser, args) -> int:
    """--sampling-store: print (and with --json write) bench_sampling.py's table of the runs stored there."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_sampling

    if not args.sampling_store.is_dir():
        parser.error(f"--sampling-store {args.sampling_store}: no such folder")
    table = bench_sampling.analyse(args.sampling_store, list(bench_sampling.GENERATORS), args.seeds, args.truth_seeds)
    bench_sampling.print_table(table, args.seeds)
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))
    if args.diagnose:
        if args.truth_seeds is None:
            parser.error("--diagnose needs --truth-seeds (the seeds that are pooled)")
        d = bench_sampling.diagnose(args.sampling_store, list(bench_sampling.GENERATORS), args.seeds,
                                    args.truth_seeds, "hoffmann_coulomb")
        bench_sampling.print_diagnosis(d, args.seeds)
    return 0


def _synth_args(args) -> dict:
    """The generator's keyword arguments that --applications, --duration and --model-error change."""
    synth_args = {}
    if args.applications is not None:
        synth_args["n_applications"] = args.applications
    if args.duration is not None:
        synth_args["duration"] = args.duration
    if args.model_error == "off":
        synth_args["model_error"] = False
    return synth_args


def _print_model(name: str, e: dict) -> None:
    """Print one model's block of the table: spread, then each method's standard error, ratio and block length."""
    print(f"\n{e['label']} ({name}): P(stable) mean {100 * e['p_mean']:.1f} %, spread (sd) "
          f"{100 * e['spread']:.2f} ± {100 * e['spread_se']:.2f} pp over {e['k']} procedures; "
          f"lag-1 autocorrelation of max Re {e['lag1_mean']:.2f} (indicator {e['lag1_indicator_mean']:.2f})")
    print(f"  {'method':<27}{'mean SE (pp)':>13}{'ratio':>8}   {'block length median [min, max]':<32}"
          f"{'verdict':<10}set by (most often)")
    for method, m in e["methods"].items():
        bl = m["block_length"]
        blocks = f"{bl['median']:.0f} [{bl['min']:.0f}, {bl['max']:.0f}]"
        print(f"  {method:<27}{100 * m['mean_se']:>13.2f}{m['ratio']:>8.2f}   {blocks:<32}"
              f"{'accepted' if m['accepted'] else 'outside':<10}{m['block_length_from'] or '-'}")
    if e["fixed_block_ratio"]:
        print("  moving block, fixed length: "
              + ", ".join(f"b = {b}: {r:.2f}" for b, r in e["fixed_block_ratio"].items()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("100-115"),
                        help="seeds of the synthetic procedures, e.g. 100-115 or 100,101,107 (default 100-115)")
    parser.add_argument("--workers", type=int, default=1, help="procedures run in parallel processes")
    parser.add_argument("--n-boot", type=int, default=2000, help="bootstrap resamples (default 2000)")
    parser.add_argument("--applications", type=int, default=None, help="applications per procedure (changes the "
                        "correlation structure; default: the generator's)")
    parser.add_argument("--duration", type=float, default=None, help="seconds per application (default: generator's)")
    parser.add_argument("--model-error", choices=("on", "off"), default="on",
                        help="the generator's model-error process (patch memory and cycles); off: a diagnosis of "
                             "what the memory does to the spread (default on, the default procedure)")
    parser.add_argument("--fixed-blocks", default="", metavar="B,B,...",
                        help="also the ratio of the moving-block bootstrap at these fixed block lengths")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers to this file")
    parser.add_argument("--sampling-store", type=Path, default=None, metavar="DIR",
                        help="print the calibration table of bench_sampling.py for the runs stored in DIR")
    parser.add_argument("--truth-seeds", type=parse_seeds, default=None, metavar="SEEDS",
                        help="with --sampling-store: the stored seeds whose mean P is the truth (default: all)")
    parser.add_argument("--diagnose", action="store_true",
                        help="with --sampling-store: also print why each generator's interval is conservative or "
                             "narrow (bench_sampling.py --diagnose)")
    args = parser.parse_args()
    if args.sampling_store is not None:
        return _sampling_table(parser, args)
    if len(args.seeds) < 2:
        parser.error("need at least two seeds for a spread")
    synth_args = _synth_args(args)
    from modelgen.data import synth

    t0 = time.perf_counter()
    fixed = [int(b) for b in args.fixed_blocks.split(",") if b.strip()]
    results = run_all(args.seeds, synth_args, args.n_boot, args.workers, fixed)
    wall = time.perf_counter() - t0
    table = summarise(results)
    seeds = args.seeds
    print(f"calibration of the bootstrap: {len(seeds)} synthetic procedures (generator version "
          f"{synth.GENERATOR_VERSION}, seeds {seeds[0]}..{seeds[-1]}"
          f"{', ' + json.dumps(synth_args) if synth_args else ', default size'}), "
          f"{args.n_boot} resamples, {wall:.0f} s with {args.workers} worker(s)")
    print("ratio = spread of nominal P(stable) over the procedures / mean bootstrap standard error "
          f"(calibrated: ~1; accepted: {ACCEPT[0]}..{ACCEPT[1]})")
    for name, e in table.items():
        _print_model(name, e)
    if args.json:
        args.json.write_text(json.dumps({"seeds": seeds, "synth_args": synth_args, "n_boot": args.n_boot,
                                         "models": table, "procedures": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
