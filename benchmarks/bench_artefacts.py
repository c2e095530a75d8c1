"""Rig artefacts against a clean file: the acceptance of issue 9 for the reader.

Generates the same synthetic procedure (same seed: same truth, parameters and sensor
noise) with ``--artefacts none`` and ``--artefacts realistic`` (unloaded lead-in/out with
±0.5 N force noise, a -0.8 N force offset, three dropouts of 1-20 samples per
application, rare spikes), runs ``modelgen run`` and ``modelgen fit`` on both and prints

* the share of applications each model used (target >= 99 % on the artefact file),
* the nominal P(stable) of each model on both files and the difference (|dP| <= 0.02),
* the median relative error of the fitted parameters against the truth on both files and
  the ratio artefacts / clean (<= 1.2).

A command that fails is reported with its message and counts as a failed target; the
script always runs to the end. Usage::

    python benchmarks/bench_artefacts.py [--applications 461] [--seed 0] [--workers 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET_USED = 0.99
TARGET_DP = 0.02
TARGET_RATIO = 1.2
FIT_MODEL = "hoffmann_ostermeyer"


def _modelgen(*args) -> tuple[bool, str, float]:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "modelgen", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT)
    message = (done.stderr.strip().splitlines() or [""])[-1] if done.returncode else done.stdout.strip()
    return done.returncode == 0, message, time.perf_counter() - t0


def _study(data: Path, out: Path, workers: int) -> dict:
    ok, message, wall = _modelgen("run", "--data", data, "--out", out, "--quiet", "--workers", workers)
    result = {"ok": ok, "message": message, "wall": wall, "models": {}}
    if ok:
        summary = json.loads((out / "summary.json").read_text())
        for name, r in summary["results"].items():
            total = r["n_applications"] + r["n_failed"]
            result["models"][name] = {"used": r["n_applications"] / total if total else 0.0,
                                      "n_used": r["n_applications"], "n_total": total,
                                      "p": r["p_stable"]["nominal"], "reasons": r.get("failure_reasons", {})}
    return result


def _fit_errors(data: Path, out: Path) -> dict:
    """Median relative error per parameter of the ok fits against the per-application truth."""
    from modelgen.data import read_truth

    ok, message, wall = _modelgen("fit", "--data", data, "--model", FIT_MODEL, "--out", out)
    result = {"ok": ok, "message": message, "wall": wall, "errors": {}}
    if not ok:
        return result
    truth = read_truth(data)
    index = {int(a): i for i, a in enumerate(truth["application"])}
    names = [n for n in truth["metadata"]["nominal_parameters"]]
    errors = {n: [] for n in names}
    with open(out / "parameters.csv") as fh:
        rows = list(csv.DictReader(fh))
    for row in rows:
        if row.get("status") != "ok":
            continue
        i = index[int(row["application"])]
        for n in names:
            value = float(row.get(n, "nan") or "nan")
            if math.isfinite(value):
                errors[n].append(abs(value / truth[n][i] - 1.0))
    result["errors"] = {n: statistics.median(v) for n, v in errors.items() if v}
    result["n_ok"] = sum(r.get("status") == "ok" for r in rows)
    result["n_rows"] = len(rows)
    return result


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--applications", type=int, default=461)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="keep the files and studies in this folder")
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp()) if args.keep is None else args.keep
    folder.mkdir(parents=True, exist_ok=True)
    files, studies, fits = {}, {}, {}
    try:
        for mode in ("none", "realistic"):
            files[mode] = folder / f"{mode}.parquet"
            ok, message, wall = _modelgen("data", "synth", "--out", files[mode], "--artefacts", mode,
                                          "--applications", args.applications, "--seed", args.seed)
            if not ok:
                sys.exit(f"data synth --artefacts {mode} failed: {message}")
            print(f"synth {mode:9s} {wall:6.1f} s  {message}")
        for mode, path in files.items():
            studies[mode] = _study(path, folder / f"study-{mode}", args.workers)
            fits[mode] = _fit_errors(path, folder / f"fit-{mode}")
            s, f = studies[mode], fits[mode]
            print(f"run   {mode:9s} {s['wall']:6.1f} s  {'ok' if s['ok'] else 'FAILED: ' + s['message']}")
            print(f"fit   {mode:9s} {f['wall']:6.1f} s  {'ok' if f['ok'] else 'FAILED: ' + f['message']}")
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)
    _report(studies, fits)


def _report(studies: dict, fits: dict) -> None:
    checks = []
    clean, real = studies["none"], studies["realistic"]
    print("\napplications used and nominal P(stable)")
    print(f"  {'model':22s} {'used clean':>11s} {'used artef.':>11s} {'P clean':>8s} {'P artef.':>8s} {'dP':>8s}")
    for name in clean["models"] or real["models"] or {FIT_MODEL: None}:
        c, r = clean["models"].get(name), real["models"].get(name)
        used_c = f"{c['used']:.1%}" if c else "–"
        used_r = f"{r['used']:.1%}" if r else "–"
        dp = (r["p"] - c["p"]) if (c and r) else None
        print(f"  {name:22s} {used_c:>11s} {used_r:>11s} {c['p'] if c else float('nan'):8.3f} "
              f"{r['p'] if r else float('nan'):8.3f} {dp if dp is not None else float('nan'):8.3f}")
        checks.append((f"{name}: >= {TARGET_USED:.0%} of applications used with artefacts",
                       r is not None and r["used"] >= TARGET_USED))
        checks.append((f"{name}: |dP| <= {TARGET_DP}", dp is not None and abs(dp) <= TARGET_DP))
        if r and r["reasons"]:
            top = sorted(r["reasons"].items(), key=lambda kv: -kv[1])[:3]
            print("    artefact file, failure reasons: " + "; ".join(f"{n}x {why[:90]}" for why, n in top))
    print(f"\nmedian relative parameter error against the truth ({FIT_MODEL}, ok fits)")
    ec, er = fits["none"]["errors"], fits["realistic"]["errors"]
    print(f"  {'parameter':10s} {'clean':>9s} {'artefacts':>10s} {'ratio':>7s}")
    ratios = []
    for name in ec or er:
        a, b = ec.get(name), er.get(name)
        ratio = b / a if (a and b is not None) else None
        if ratio is not None:
            ratios.append(ratio)
        print(f"  {name:10s} {a if a is not None else float('nan'):9.4f} {b if b is not None else float('nan'):10.4f} "
              f"{ratio if ratio is not None else float('nan'):7.2f}")
    for mode in ("none", "realistic"):
        f = fits[mode]
        if f["ok"]:
            print(f"  {mode}: {f['n_ok']} of {f['n_rows']} applications fitted ok")
    overall = statistics.median(ratios) if ratios else None
    checks.append((f"median error ratio artefacts / clean <= {TARGET_RATIO} (median over parameters: "
                   f"{overall if overall is not None else float('nan'):.2f}; worst "
                   f"{max(ratios) if ratios else float('nan'):.2f})",
                   bool(ratios) and max(ratios) <= TARGET_RATIO))
    print()
    for text, ok in checks:
        print(f"{'PASS' if ok else 'FAIL'}  {text}")
    print("PASS" if all(ok for _, ok in checks) else "FAIL")


if __name__ == "__main__":
    main()
