"""A rig export with artefacts against the same procedure without them (issue 9 acceptance).

Writes the synthetic procedure (``--applications``, default 461), then a copy with the
artefacts of a real rig added per application, as a test engineer's file would have them:

* an unloaded lead-in of 1.0 s and lead-out of 0.5 s (time continues on the grid): normal
  force = offset + uniform noise of ±0.5 N, COF = F_t / F_n of noise channels (wild);
* a normal-force sensor offset of -0.8 N on every sample (loaded ones included);
* three dropouts of 1-20 samples (NaN in every channel) at random places of the braking;
* one single-sample spike in a random channel in every other application.

Runs the whole study (in-process, same seed) on both files and prints, per model, the
applications used (and their share of those the clean file gives: none may be lost to
the artefacts), nominal P(stable) and its difference, the median relative
error of the identified Ostermeyer parameters against the ground truth (and the ratio
artefact / clean), and the wall time of each study (ratio). Targets: >= 99 % used,
|dP| <= 0.02, error ratio <= 1.2. Usage (from the repository root)::

    python benchmarks/bench_rig.py [--applications N] [--force-offset none|auto]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PARAMS = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")


def add_artefacts(clean: Path, out: Path, seed: int = 0) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {k: np.asarray(v) for k, v in pq.read_table(clean).to_pydict().items()}
    rng = np.random.default_rng(seed)
    parts = {k: [] for k in cols}
    ids = cols["application"]
    bounds = np.flatnonzero(np.diff(ids)) + 1
    for k, (lo, hi) in enumerate(zip(np.r_[0, bounds], np.r_[bounds, ids.size])):
        c = {name: v[lo:hi].astype(np.float64) for name, v in cols.items()}
        n = hi - lo
        h = float(np.median(np.diff(c["time"])))
        nb, na = int(round(1.0 / h)), int(round(0.5 / h))
        force = c["normal_force"] - 0.8
        loaded = [c["mu"], c["temperature"], force, c["velocity"]]
        for _ in range(3):
            length, at = int(rng.integers(1, 21)), int(rng.integers(20, n - 40))
            for signal in loaded:
                signal[at:at + length] = np.nan
        if k % 2 == 0:
            signal = loaded[int(rng.integers(0, 4))]
            at = int(rng.integers(20, n - 20))
            signal[at] += 8.0 * np.nanstd(signal) + 0.05 * abs(np.nanmean(signal))
        f_b = -0.8 + rng.uniform(-0.5, 0.5, nb)
        f_a = -0.8 + rng.uniform(-0.5, 0.5, na)
        seg = {
            "time": np.r_[c["time"][0] - h * np.arange(nb, 0, -1), c["time"], c["time"][-1] + h * np.arange(1, na + 1)],
            "application": np.full(nb + n + na, ids[lo]),
            "mu": np.r_[rng.uniform(-0.5, 0.5, nb) / f_b, loaded[0], rng.uniform(-0.5, 0.5, na) / f_a],
            "temperature": np.r_[np.full(nb, c["temperature"][0]), loaded[1], np.full(na, c["temperature"][-1])],
            "normal_force": np.r_[f_b, force, f_a],
            "velocity": np.r_[np.zeros(nb), loaded[3], np.zeros(na)],
        }
        for name in parts:
            parts[name].append(seg[name])
    table = {name: np.concatenate(v) for name, v in parts.items()}
    table["application"] = table["application"].astype(np.int64)
    pq.write_table(pa.table(table), out)


def study(path: Path, read_options: dict):
    from modelgen.uq.study import StudyOptions, run_study

    t0 = time.perf_counter()
    result = run_study(path, None, StudyOptions(seed=0, read_options=read_options))
    return time.perf_counter() - t0, result


def parameter_errors(result, truth: dict) -> np.ndarray:
    """Median |relative error| (6,) of the Ostermeyer parameters over usable applications."""
    ms = result.models["hoffmann_ostermeyer"]
    ids = [r.application for r in ms.records]
    true = {int(a): i for i, a in enumerate(truth["application"])}
    fitted = np.array([[r.params.get(p, np.nan) for p in PARAMS] for r in ms.records])
    ref = np.array([[truth[p][true[a]] for p in PARAMS] for a in ids])
    err = np.abs(fitted / ref - 1.0)
    err[~np.isfinite(ms.nominal)] = np.nan
    return np.nanmedian(err, axis=0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--applications", type=int, default=461)
    parser.add_argument("--force-offset", default="none")
    args = parser.parse_args()
    from modelgen.data import read_truth, synthesize

    with tempfile.TemporaryDirectory(prefix="modelgen-rig-") as tmp:
        clean, rig = Path(tmp) / "clean.parquet", Path(tmp) / "rig.parquet"
        truth = read_truth(synthesize(clean, n_applications=args.applications, seed=0))
        add_artefacts(clean, rig)
        study(clean, {})   # warm the model caches so both timings see the same state
        runs = {"clean": study(clean, {}), "artefacts": study(rig, {"force_offset": args.force_offset})}
    (t_clean, clean_res), (t_rig, rig_res) = runs["clean"], runs["artefacts"]
    prep = rig_res.summary["data"]["info"]["preparation"]
    print(f"{args.applications} applications; artefact file: {prep['trimmed_before']:,} + {prep['trimmed_after']:,} "
          f"samples trimmed, {prep['n_bridged']:,} bridged in {prep['applications_bridged']} applications "
          f"({prep['n_spikes']} spikes), F_n offset median {prep['force_offset_n']['median']:.3f} N "
          f"(--force-offset {args.force_offset})")
    for name in clean_res.summary["results"]:
        c, r = clean_res.summary["results"][name], rig_res.summary["results"][name]
        used = r["n_applications"] / c["n_applications"]
        dp = r["p_stable"]["nominal"] - c["p_stable"]["nominal"]
        print(f"{name}: {r['n_applications']} of {r['n_applications'] + r['n_failed']} applications used "
              f"(clean file {c['n_applications']}: {100 * used:.1f} % of them, target >= 99 %); P(stable) nominal "
              f"{r['p_stable']['nominal']:.4f} vs clean {c['p_stable']['nominal']:.4f}: dP = {dp:+.4f} "
              f"(target |dP| <= 0.02; {'meets' if abs(dp) <= 0.02 and used >= 0.99 else 'misses'} both)")
    e_clean, e_rig = parameter_errors(clean_res, truth), parameter_errors(rig_res, truth)
    print("median |relative error| " + ", ".join(f"{p} {100 * a:.2f} % / {100 * b:.2f} %"
                                                 for p, a, b in zip(PARAMS, e_rig, e_clean)) + " (artefacts / clean)")
    ratio = np.median(e_rig) / np.median(e_clean)
    worst = float(np.max(e_rig / e_clean))
    print(f"error ratio artefacts / clean: median over parameters {ratio:.3f}, worst parameter {worst:.3f} "
          f"(target <= 1.2, {'meets' if worst <= 1.2 else 'misses'})")
    print(f"study wall time: clean {t_clean:.1f} s, artefacts {t_rig:.1f} s, ratio {t_rig / t_clean:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
