"""Calibration of the sampling interval of P(stable) on procedures with different memory.

Four generators of the same AK-Master-type procedure (the built-in synthetic one), which
differ only in how the friction level remembers earlier applications:

* ``default``: the generator as shipped (patch memory AR(1) with lag-1 correlation 0.97);
* ``drift``: plus a slow AR(1) drift of the friction level with a memory of about 100
  applications (``[model_error] level_sigma = 0.03, level_correlation = 0.99``);
* ``regimes``: plus alternating fade / recovery blocks of 20-50 applications in which the
  level drops by 4 % (``regime_amplitude = 0.04``);
* ``independent``: no memory between applications (``memory_sigma = 0``, no COF drift).

For every generator and seed the whole study runs once (``--run``; the arrays each
estimator needs are saved to ``--store``); ``--analyse`` then compares, per generator and
model, the spread of the nominal P(stable) over the seeds with the mean standard error each
method reports (block bootstrap, sequence model, the headline = the wider) and the coverage
of their 95 % intervals of the generator's expected P(stable).
Calibrated: ratio spread / mean s.e. in [0.8, 1.25] and coverage 90-98 %. The standard error
of the spread over K seeds is ``sd / sqrt(2 (K - 1))``: 20 seeds pin the ratio to about
+-16 %, and the coverage of 20 intervals moves in steps of 5 % (a calibrated 95 % interval
covers all 20 with probability 0.36, 18 or 19 with 0.57). Thresholds are chosen on seeds
0-19 and reported on seeds 100-119 and, to resolve the coverage to about +-2 %, on seeds
1000-1099.

The truth is the generator's expected P(stable): the mean P over ``--truth-seeds`` (default:
every stored seed), each seed judged against the mean of the others, so that no interval is
judged against a truth that holds its own record; ``true`` is the spread over the truth seeds
against the mean s.e. (the spread of 20 seeds is itself uncertain). ``--analyse``
re-estimates the sequence model and the headline of every stored run with the current code
(the bootstrap rows are the stored ones), so a change of the model needs no new runs.
``--fast`` stores the Coulomb model only (its margins at the mean measured COF of each
application, from the procedure in memory, without the study's smoothing of the measured
COF: on seeds 100-119 of the default generator the same P(stable) as the study's Coulomb
model in 17 of 20, at most one application apart, in about a twentieth of the time) and its
block bootstrap. Runs stored before the design covariates held the schedule's thermal
history (design version 1) are brought up to date with ``--redesign``.

Usage (from the repository root)::

    python benchmarks/bench_sampling.py --run --fast --seeds 0-19,100-119,1000-1099 --store /tmp/sampling
    python benchmarks/bench_sampling.py --run --generators default --seeds 100-119 --store /tmp/sampling-study
    python benchmarks/bench_sampling.py --analyse --store /tmp/sampling --seeds 100-119 --truth-seeds 1000-1099
        [--json table.json]
    python benchmarks/bench_sampling.py --diagnose --models hoffmann_coulomb --store /tmp/sampling --seeds 100-119
        --truth-seeds 1000-1099

``--diagnose`` asks why a generator's interval is conservative or narrow. Per generator it adds
the restricted log-likelihoods of the truth seeds' records, which pools them into the
generator's own model as far as the grid holds it. It prints that model's standard error
against the true spread (is the model class right?) and the ratio of each summary of the
records' posteriors (most likely model, median, mean, 75 % quantile: is it the summary or the
prior?). It adds an oracle whose posterior may only choose among the generators' pooled models,
and, per pair of generators, how often one record's likelihood ratio between their pooled models
sides with the wrong one (can one record tell them apart at all?).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ACCEPT_RATIO = (0.8, 1.25)
#: version of the stored design covariates (2: with the thermal history of the schedule, 3: and its
#: interactions with the load and speed); older stored runs
#: are brought up to date with ``--redesign``
DESIGN_VERSION = 3
ACCEPT_COVER = (0.90, 0.98)
GENERATORS = {
    "default": {},
    "drift": {"level_sigma": 0.03, "level_correlation": 0.99},
    "regimes": {"regime_amplitude": 0.04, "regime_min": 20, "regime_max": 50},
    "independent": {"memory_sigma": 0.0},
}


def parse_seeds(text: str) -> list[int]:
    """``"0-19"`` or ``"0,3,7"`` (or a mix) -> sorted unique seeds."""
    seeds: set[int] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        a, _, b = part.partition("-")
        seeds.update(range(int(a), int(b or a) + 1))
    return sorted(seeds)


def procedure(generator: str):
    """The built-in procedure with the generator's ``[model_error]`` (and noise) settings."""
    from modelgen.data.procfile import load_procedure

    spec = load_procedure()
    settings = GENERATORS[generator]
    spec = dataclasses.replace(spec, model_error=dataclasses.replace(spec.model_error, **settings))
    if generator == "independent":
        spec = dataclasses.replace(spec, noise=dataclasses.replace(spec.noise, mu_drift=0.0))
    return spec


def run_one(generator: str, seed: int, models: tuple, store: Path) -> dict:
    """Synthesise one procedure, run the study, save what the estimators need."""
    from modelgen.data import open_procedure, synthesize
    from modelgen.uq.longrun import design_features
    from modelgen.uq.study import StudyOptions, run_study

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"modelgen-sampling-{generator}-{seed}-") as tmp:
        path = Path(tmp) / "procedure.parquet"
        synthesize(path, seed=seed, procedure=procedure(generator))
        result = run_study(path, options=StudyOptions(models=models, n_boot=1000, seed=0, extremes_check=False,
                                                      identification_draws=0, sweeps=False))
        apps = list(open_procedure(path).applications())
        design = design_features([a.normal_force for a in apps], [a.velocity for a in apps], [a.time for a in apps])
    arrays, meta = {}, {"generator": generator, "seed": seed, "models": {}}
    for name, ms in result.models.items():
        arrays[f"{name}__nominal"] = ms.nominal
        s = ms.summary
        meta["models"][name] = {"p": s["p_stable"]["nominal"], "bootstrap": s["sampling"]["bootstrap"],
                                "model": s["sampling"]["model"], "headline": {k: s["sampling"][k] for k in
                                                                              ("lo", "hi", "std", "from")}}
    arrays["design"] = design
    arrays["design_version"] = np.array(DESIGN_VERSION)
    np.savez(store / f"{generator}-{seed}.npz", **arrays)
    (store / f"{generator}-{seed}.json").write_text(json.dumps(meta, default=float))
    return {"seconds": time.perf_counter() - t0, **{n: m["p"] for n, m in meta["models"].items()}}


def _reestimate(store: Path, gen: str, seed: int, name: str, row: dict) -> dict:
    """The stored run's row with the sequence model and headline of the current code (the headline
    rule of :func:`modelgen.uq.sampling.interval`: the wider of the bootstrap and the model)."""
    from modelgen.uq import longrun

    arrays = np.load(store / f"{gen}-{seed}.npz")
    if int(arrays.get("design_version", 1)) < DESIGN_VERSION:
        raise SystemExit(f"{store}/{gen}-{seed}.npz: stored design covariates predate version {DESIGN_VERSION}; "
                         f"run --redesign first")
    model = longrun.long_run(arrays[f"{name}__nominal"], seed=0, design=arrays["design"])
    boot = row["bootstrap"]
    wider = model.available and (model.hi - model.lo) > (boot["hi"] - boot["lo"])
    headline = {"lo": model.lo, "hi": model.hi, "std": model.std} if wider else boot
    return {**row, "model": {"lo": model.lo, "hi": model.hi, "std": model.std, "determined": model.determined},
            "headline": headline}


def _design(proc) -> np.ndarray:
    """The sequence model's design covariates of a procedure generated in memory."""
    from modelgen.uq import longrun

    m = proc.measured
    return longrun.design_features(list(m["normal_force"]), list(m["velocity"]), list(m["time"]))


def redesign(store: Path, generator: str, seed: int, thermal: dict) -> None:
    """Bring a stored run's design covariates to the current :func:`longrun.design_features`.
    Version 1 (loads and speeds only): its own seven columns are kept and the schedule's
    thermal-history columns are appended from one procedure of the same generator regenerated
    in memory (``thermal``, cached per generator): they depend on the seed only through the
    sensor noise of force and speed (below 5e-4 in standardised units), and regenerating
    every stored procedure would cost as much as the runs. Version 2: the interactions
    (:func:`longrun.thermal_interactions`) are appended to its own columns."""
    from modelgen.data.synth import generate

    from modelgen.uq import longrun

    path = store / f"{generator}-{seed}.npz"
    arrays = dict(np.load(path))
    version = int(arrays.get("design_version", 1))
    old = arrays["design"]
    if version == 1:
        if generator not in thermal:
            thermal[generator] = _design(generate(seed=seed, procedure=procedure(generator)))
        full = thermal[generator]
        if old.shape[0] != full.shape[0] or old.shape[1] != 7:
            raise SystemExit(f"{path}: stored design {old.shape} does not match the current {full.shape}; "
                             f"--run it anew")
        old = np.column_stack([old, full[:, 7:11]])
    elif old.shape[1] != 11:
        raise SystemExit(f"{path}: stored design {old.shape} is not version {version}'s; --run it anew")
    arrays["design"] = longrun.thermal_interactions(old, list(longrun.DESIGN_COLUMNS))
    arrays["design_version"] = np.array(DESIGN_VERSION)
    np.savez(path, **arrays)


def run_fast(generator: str, seed: int, store: Path) -> dict:
    """The constant-coefficient model without the file round trip: each application's margin is
    the Coulomb model's max Re at the application's mean measured COF (what the study's
    constant law identifies, without the TV smoothing), from the procedure generated in memory.
    Stores the margins, the design and the block bootstrap; the sequence model and the headline
    are computed by ``--analyse`` with the current code."""
    import modelgen
    from modelgen.data.synth import generate
    from modelgen.uq import bootstrap

    t0 = time.perf_counter()
    proc = generate(seed=seed, procedure=procedure(generator))
    mu = proc.measured["mu"].mean(axis=1)
    margins = np.asarray(modelgen.load_model("hoffmann_coulomb").evaluator("numpy").max_real({"mu": mu}), float)
    design = _design(proc)
    boot = bootstrap.bootstrap_p_stable({"nominal": margins}, n_boot=1000, seed=0)
    meta = boot.pop("_meta")
    np.savez(store / f"{generator}-{seed}.npz", hoffmann_coulomb__nominal=margins, design=design,
             design_version=np.array(DESIGN_VERSION))
    nominal = boot["nominal"]
    row = {"p": nominal["estimate"], "bootstrap": {"lo": nominal["lo"], "hi": nominal["hi"], "std": nominal["std"],
                                                   "method": meta["method"], "block_length": meta["block_length"]}}
    (store / f"{generator}-{seed}.json").write_text(json.dumps({"generator": generator, "seed": seed,
                                                                "models": {"hoffmann_coulomb": row}}, default=float))
    return {"seconds": time.perf_counter() - t0, "hoffmann_coulomb": row["p"]}


def _truth(runs: dict, name: str, truth_seeds: list[int] | None) -> tuple[dict, float, int]:
    """Per evaluated seed the truth (the mean P of the truth seeds other than itself: the generator's
    expected P, not fitted to the seed it judges), the spread (sd) of P over the truth seeds and
    their number. ``truth_seeds`` None: every stored seed."""
    pool = {s: r["models"][name]["p"] for s, r in runs.items() if truth_seeds is None or s in truth_seeds}
    values = np.array(list(pool.values()))
    total, k = float(values.sum()), values.size
    truth = {s: (total - pool[s]) / (k - 1) if s in pool else total / k for s in runs}
    return truth, float(values.std(ddof=1)) if k > 1 else float("nan"), k


def analyse(store: Path, generators: list[str], seeds: list[int], truth_seeds: list[int] | None = None) -> dict:
    """The calibration table from the stored runs. Truth: the mean P over ``truth_seeds`` (default:
    every stored seed) without the seed being judged; ``true_spread``: the sd of P over them."""
    out = {}
    for gen in generators:
        runs = {}
        for f in sorted(store.glob(f"{gen}-*.json")):
            runs[int(f.stem.rsplit("-", 1)[1])] = json.loads(f.read_text())
        if not runs:
            continue
        for name in next(iter(runs.values()))["models"]:
            truth, true_spread, k_truth = _truth(runs, name, truth_seeds)
            used = [s for s in seeds if s in runs]
            rows = [_reestimate(store, gen, s, name, runs[s]["models"][name]) for s in used]
            if len(rows) < 2:
                continue
            p = np.array([r["p"] for r in rows])
            t = np.array([truth[s] for s in used])
            sd = float(p.std(ddof=1))
            entry = {"k": len(rows), "truth": float(t.mean()), "k_truth": k_truth, "true_spread": true_spread,
                     "p_mean": float(p.mean()), "spread": sd, "spread_se": sd / math.sqrt(2 * (len(rows) - 1)),
                     "methods": {}}
            for method in ("bootstrap", "model", "headline"):
                se = np.array([r[method]["std"] for r in rows], dtype=float)
                lo = np.array([r[method]["lo"] for r in rows], dtype=float)
                hi = np.array([r[method]["hi"] for r in rows], dtype=float)
                covered = (lo <= t) & (t <= hi)
                entry["methods"][method] = {"mean_se": float(np.nanmean(se)), "ratio": sd / float(np.nanmean(se)),
                                            "ratio_true": true_spread / float(np.nanmean(se)),
                                            "cover": float(np.mean(covered)), "covered": int(covered.sum())}
            entry["not_determined"] = int(sum(not r["model"].get("determined", True) for r in rows))
            out[f"{gen} / {name}"] = entry
    return out


def _records(store: Path, gen: str, name: str, seeds: list[int]) -> dict:
    """Per stored seed of ``gen``: P, the restricted log-likelihood and Var(P) of every grid model and
    the posterior weights (:func:`modelgen.uq.longrun.posterior`, current code)."""
    from modelgen.uq import longrun

    out = {}
    for s in seeds:
        if not (store / f"{gen}-{s}.npz").exists():
            continue
        arrays = np.load(store / f"{gen}-{s}.npz")
        x, design = arrays[f"{name}__nominal"], arrays["design"]
        keep = np.isfinite(x)
        post = longrun.posterior(x[keep], design[keep], seed=0)
        out[s] = {"p": float(np.mean(x[keep] < 0.0)), "loglik": post["loglik"], "variance": post["variance"],
                  "weight": post["weight"], "grid": post["grid"]}
    return out


def _summary_se(rec: dict, how: str) -> float:
    """One record's standard error from its posterior: the most likely model's, a posterior quantile
    of the variance or its posterior mean."""
    from modelgen.uq.longrun import _weighted_quantile

    V, w = rec["variance"], rec["weight"]
    if how == "most likely":
        return math.sqrt(V[int(np.argmax(w))])
    if how == "mean":
        return math.sqrt(float(np.dot(w, V)))
    return math.sqrt(_weighted_quantile(V, w, float(how.split()[-1])))


SUMMARIES = ("most likely", "quantile 0.5", "mean", "quantile 0.75")


def _pooled(records: dict, truth_seeds: list[int]) -> int:
    """The grid model with the largest restricted likelihood summed over the truth seeds (the
    generator's own model, as far as the grid can hold it)."""
    return int(np.argmax(sum(records[s]["loglik"] for s in truth_seeds if s in records)))


def _oracle(records: dict, pooled: dict, seeds: list[int], truth: float) -> dict:
    """The standard error a record gets when its posterior may only choose among the generators'
    pooled models (equal prior weights; the posterior mean of Var(P)), its ratio and coverage
    (normal quantile) on ``seeds``."""
    idx = np.array(sorted(set(pooled.values())))
    p = np.array([records[s]["p"] for s in seeds])
    se = []
    for s in seeds:
        ll = records[s]["loglik"][idx]
        w = np.exp(ll - ll.max())
        se.append(math.sqrt(float(np.dot(w / w.sum(), records[s]["variance"][idx]))))
    se = np.array(se)
    return {"ratio": float(p.std(ddof=1) / se.mean()), "cover": float(np.mean(np.abs(p - truth) <= 1.96 * se))}


def _discrimination(ra: dict, rb: dict, ia: int, ib: int, seeds: list[int]) -> dict:
    """How one record tells two generators apart: the log likelihood ratio of b's pooled model to
    a's on each of a's and b's records; misclassified = the mean share on the wrong side of 0 (the
    Neyman-Pearson test between the two models, the most powerful there is)."""
    la = np.array([ra[s]["loglik"][ib] - ra[s]["loglik"][ia] for s in seeds if s in ra])
    lb = np.array([rb[s]["loglik"][ib] - rb[s]["loglik"][ia] for s in seeds if s in rb])
    return {"misclassified": float(0.5 * (np.mean(la > 0) + np.mean(lb < 0))),
            "median_log_lr": [float(np.median(la)), float(np.median(lb))]}


def diagnose(store: Path, generators: list[str], seeds: list[int], truth_seeds: list[int], name: str) -> dict:
    """Why an interval is conservative or narrow, generator by generator (see ``--diagnose``)."""
    recs = {g: _records(store, g, name, sorted(set(seeds) | set(truth_seeds))) for g in generators}
    recs = {g: r for g, r in recs.items() if r}
    pooled = {g: _pooled(r, truth_seeds) for g, r in recs.items()}
    out = {"generators": {}, "discrimination": {}}
    for g, r in recs.items():
        truth_p = np.array([r[s]["p"] for s in truth_seeds if s in r])
        used = [s for s in seeds if s in r]
        p = np.array([r[s]["p"] for s in used])
        grid = r[used[0]]["grid"]
        own = np.array([r[s]["variance"][pooled[g]] for s in truth_seeds if s in r])
        out["generators"][g] = {
            "true_spread": float(truth_p.std(ddof=1)), "spread": float(p.std(ddof=1)), "k": len(used),
            "pooled_model": dict(zip(("tau_short", "share_short", "tau_long", "share_long"),
                                     map(float, grid[pooled[g]]))),
            "pooled_model_se": float(math.sqrt(own.mean())),
            "ratio": {how: float(p.std(ddof=1) / np.mean([_summary_se(r[s], how) for s in used]))
                      for how in SUMMARIES},
            "oracle": _oracle(r, pooled, used, float(truth_p.mean()))}
    for a in recs:
        for b in recs:
            if a < b:
                out["discrimination"][f"{a} / {b}"] = _discrimination(recs[a], recs[b], pooled[a], pooled[b],
                                                                      truth_seeds)
    return out


def print_diagnosis(d: dict, seeds: list[int]) -> None:
    print(f"diagnosis of the sequence model's standard error, seeds {seeds[0]}..{seeds[-1]} (pooled over the truth "
          f"seeds: the grid model with the largest restricted likelihood summed over them)")
    print(f"{'generator':<13}{'true sd':>8}{'pooled model (tau_s, share_s, tau_l, share_l)':>48}{'its se':>8}  "
          + "".join(f"{'ratio, ' + h:>22}" for h in SUMMARIES) + f"{'oracle ratio/cover':>20}")
    for g, e in d["generators"].items():
        m = e["pooled_model"]
        model = f"({m['tau_short']:.2g}, {m['share_short']:.1f}, {m['tau_long']:.3g}, {m['share_long']:.1f})"
        print(f"{g:<13}{100 * e['true_spread']:>8.2f}{model:>48}{100 * e['pooled_model_se']:>8.2f}  "
              + "".join(f"{e['ratio'][h]:>22.2f}" for h in SUMMARIES)
              + f"{e['oracle']['ratio']:>14.2f}/{e['oracle']['cover']:.2f}")
    print("one record's likelihood ratio between two generators' pooled models (truth seeds): share of records "
          "closer to the other generator's model, median log LR (b : a) on a's and on b's records")
    for pair, e in d["discrimination"].items():
        print(f"  {pair:<26} misclassified {e['misclassified']:.2f}, median log LR "
              f"{e['median_log_lr'][0]:+.2f} / {e['median_log_lr'][1]:+.2f}")


def print_table(table: dict, seeds: list[int]) -> None:
    print(f"calibration of the sampling interval of P(stable), seeds {seeds[0]}..{seeds[-1]}: ratio = spread of "
          f"P over the seeds / mean reported s.e. (accepted {ACCEPT_RATIO[0]}..{ACCEPT_RATIO[1]}), true = spread over "
          f"the truth seeds / mean s.e., cover = share of 95 % intervals holding the truth (the mean P of the truth "
          f"seeds, accepted {ACCEPT_COVER[0]:.2f}..{ACCEPT_COVER[1]:.2f})")
    print(f"{'generator / model':<32}{'k':>4}{'P mean':>8}{'spread':>8}{'truth':>7}{'(sd, seeds)':>13}  "
          + "".join(f"{m + ' se/ratio/true/cover':>36}" for m in ("bootstrap", "model", "headline"))
          + "  not determined")
    for key, e in table.items():
        cells = "".join(f"{100 * m['mean_se']:>10.2f}{m['ratio']:>7.2f}{m['ratio_true']:>7.2f}{m['cover']:>7.2f}"
                        f"{m['covered']:>3d}/{e['k']:<3d}" for m in e["methods"].values())
        print(f"{key:<32}{e['k']:>4}{e['p_mean']:>8.3f}{100 * e['spread']:>8.2f}{e['truth']:>7.3f}"
              f"{100 * e['true_spread']:>7.2f}{e['k_truth']:>5d}  {cells}{e['not_determined']:>6}")
    heads = [e["methods"]["headline"] for e in table.values()]
    ok = all(ACCEPT_RATIO[0] <= m["ratio"] <= ACCEPT_RATIO[1] for m in heads)
    cover = all(ACCEPT_COVER[0] <= m["cover"] <= ACCEPT_COVER[1] for m in heads)
    print(f"headline ratios {'all' if ok else 'NOT all'} in {ACCEPT_RATIO}; headline coverage "
          f"{'all' if cover else 'NOT all'} in {ACCEPT_COVER}")


def _run_missing(args, generators: list[str]) -> None:
    """Run and store every (generator, seed) of ARGS not yet in the store (--fast: the quick model)."""
    for seed in args.seeds:
        for gen in generators:
            if (args.store / f"{gen}-{seed}.json").exists():
                continue
            res = (run_fast(gen, seed, args.store) if args.fast
                   else run_one(gen, seed, tuple(args.models.split(",")), args.store))
            print(f"bench_sampling: {gen} seed {seed}: {res}", file=sys.stderr, flush=True)


def _redesign_stored(store: Path, generators: list[str], seeds: list[int]) -> None:
    """Bring the design covariates of the stored runs older than DESIGN_VERSION up to date."""
    thermal: dict = {}
    for seed in seeds:
        for gen in generators:
            path = store / f"{gen}-{seed}.npz"
            if path.exists() and int(np.load(path).get("design_version", 1)) < DESIGN_VERSION:
                redesign(store, gen, seed, thermal)
                print(f"bench_sampling: {gen} seed {seed}: design updated", file=sys.stderr, flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="store_true", help="run the studies and store their arrays")
    parser.add_argument("--redesign", action="store_true", help="bring the stored runs' design covariates up to "
                        "the current version (regenerates each procedure in memory)")
    parser.add_argument("--analyse", action="store_true", help="print the calibration table of the stored runs")
    parser.add_argument("--diagnose", action="store_true", help="print why the sequence model's standard error is "
                        "conservative or narrow: the generators' pooled models and their standard error, the ratio "
                        "of each posterior summary, an oracle that knows the pooled models, and how well one record "
                        "tells two generators apart (the truth seeds pool)")
    parser.add_argument("--json", type=Path, help="also write the table to this file")
    parser.add_argument("--generators", default=",".join(GENERATORS))
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("100-119"))
    parser.add_argument("--truth-seeds", type=parse_seeds, default=None, help="stored seeds whose mean P is the "
                        "truth (each seed judged against the others' mean; default: every stored seed)")
    parser.add_argument("--models", default="hoffmann_coulomb,hoffmann_ostermeyer")
    parser.add_argument("--store", type=Path, required=True, help="folder of the stored runs")
    parser.add_argument("--fast", action="store_true", help="the constant-coefficient model from the procedure in "
                        "memory (mean measured COF per application) instead of the whole study")
    args = parser.parse_args()
    generators = [g for g in args.generators.split(",") if g]
    unknown = set(generators) - set(GENERATORS)
    if unknown:
        parser.error(f"unknown generator(s) {sorted(unknown)}; known: {', '.join(GENERATORS)}")
    args.store.mkdir(parents=True, exist_ok=True)
    if args.run:
        _run_missing(args, generators)
    if args.redesign:
        _redesign_stored(args.store, generators, args.seeds)
    if args.analyse:
        table = analyse(args.store, generators, args.seeds, args.truth_seeds)
        print_table(table, args.seeds)
        if args.json:
            args.json.write_text(json.dumps(table, indent=1))
    if args.diagnose:
        if args.truth_seeds is None:
            parser.error("--diagnose needs --truth-seeds (the seeds that are pooled)")
        d = diagnose(args.store, generators, args.seeds, args.truth_seeds, args.models.split(",")[0])
        print_diagnosis(d, args.seeds)
        if args.json:
            args.json.with_suffix(".diagnosis.json").write_text(json.dumps(d, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
