"""Equation error's remaining smoothing bias on drags, against a truth the tool did not make.

The independent generator (``benchmarks/independent_truth.py``, written from the paper
alone) makes drags and stops of the Ostermeyer law. Each application is fitted by
``modelgen.identify.fit.fit_application`` with the strategy ``auto`` (equation error,
refitted by output error where its smoothing correction does not settle), once with the
correction's remaining error as the whole tail of its fixed-point iteration
(:func:`modelgen.identify.equation_error.remaining_smoothing_error`, the code) and once with
``--first-term``: its first term only (``change² / |step|``, the estimate before). Prints,
per kind of application and strategy among the ``ok`` fits, the median, robust SD and 95 %
coverage of ``z = (estimate - truth) / se`` per parameter, and the CPU time of the fits.

``--default`` fits the default study's procedure instead (461 applications, the project's
own generator, where equation error is calibrated) both ways and counts the applications
whose strategy, status or parameters change.

    python benchmarks/bench_ee_drags.py [--seeds 0,1,2] [--applications 60] [--first-term]
    python benchmarks/bench_ee_drags.py --default
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

PARAMS = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")


def first_term(step, change):
    """The remaining error as estimated before: the first step not taken only."""
    step, change = np.abs(step), np.abs(change)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(change < step, change * change / step, change)


def _law():
    import modelgen
    from modelgen.identify.fit import prepare

    return prepare(modelgen.load_model("hoffmann_ostermeyer").law)


def robust_sd(z) -> float:
    q = np.percentile(np.asarray(z, dtype=float), [25, 75])
    return float((q[1] - q[0]) / 1.349)


def independent(seeds, n: int) -> list[dict]:
    """One row per application of the independent procedures ``seeds`` (n applications each)."""
    import independent_truth as it

    from modelgen.data import open_procedure
    from modelgen.identify.fit import fit_application

    law = _law()
    rows = []
    for seed in seeds:
        folder = Path(tempfile.mkdtemp())
        truth = it.generate(seed, n, folder / "rig.csv", replicates=0)
        for app in open_procedure(folder / "rig.csv").applications():
            a = truth["applications"][app.id - 1]
            t0 = time.process_time()
            fit = fit_application(app, law)
            cpu = time.process_time() - t0
            se = np.sqrt(np.diag(fit.covariance)) if fit.covariance is not None else np.full(len(PARAMS), np.nan)
            z = {k: (fit.params[k] - a[k]) / e for k, e in zip(PARAMS, se)}
            rows.append(dict(seed=seed, application=app.id, kind=a["kind"], status=fit.status,
                             strategy=fit.strategy, z=z, cpu=cpu))
    return rows


def table(rows: list[dict]) -> None:
    print("counts:", dict(Counter((r["kind"], r["status"], r["strategy"]) for r in rows)))
    print(f"CPU of the fits: {sum(r['cpu'] for r in rows):.1f} s")
    print("| ok fits | n | " + " | ".join(f"{k} med z / SD(z) / cover" for k in PARAMS) + " |")
    print("|---|---|" + "---|" * len(PARAMS))
    for kind in ("drag", "stop"):
        for strategy in ("equation-error", "output-error"):
            group = [r for r in rows if r["status"] == "ok" and r["kind"] == kind and r["strategy"] == strategy]
            if not group:
                continue
            cells = []
            for k in PARAMS:
                z = np.array([r["z"][k] for r in group])
                cells.append(f"{np.median(z):+.2f} / {robust_sd(z) if z.size > 3 else float('nan'):.2f} / "
                             f"{100 * np.mean(np.abs(z) < 1.96):.0f} %")
            print(f"| {kind}s, {strategy} | {len(group)} | " + " | ".join(cells) + " |")
    for kind in ("drag", "stop"):
        group = [r for r in rows if r["status"] == "ok" and r["kind"] == kind]
        cover = {k: 100 * np.mean([abs(r["z"][k]) < 1.96 for r in group]) for k in PARAMS}
        print(f"all ok {kind}s ({len(group)}): coverage " + ", ".join(f"{k} {v:.0f} %" for k, v in cover.items()))


def default_study() -> None:
    from modelgen.data import default_procedure, open_procedure
    from modelgen.identify import equation_error
    from modelgen.identify.fit import fit_application

    law = _law()
    apps = list(open_procedure(default_procedure()).applications())
    out, cpu = {}, {}
    for name, rule in (("whole tail", equation_error.remaining_smoothing_error), ("first term", first_term)):
        equation_error.remaining_smoothing_error = rule
        t0 = time.process_time()
        out[name] = [fit_application(app, law) for app in apps]
        cpu[name] = time.process_time() - t0
    pairs = zip(out["first term"], out["whole tail"])
    changed = [(a.application, a.status, a.strategy, b.status, b.strategy) for a, b in pairs
               if (a.status, a.strategy) != (b.status, b.strategy)
               or not np.array_equal([a.params[k] for k in PARAMS], [b.params[k] for k in PARAMS], equal_nan=True)]
    print(f"default procedure: {len(apps)} applications; strategies (whole tail): "
          f"{dict(Counter((f.status, f.strategy) for f in out['whole tail']))}")
    print(f"changed against the first-term estimate: {len(changed)} {changed[:10]}")
    print(f"CPU: whole tail {cpu['whole tail']:.2f} s, first term {cpu['first term']:.2f} s "
          f"(ratio {cpu['whole tail'] / cpu['first term']:.3f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--applications", type=int, default=60)
    ap.add_argument("--first-term", action="store_true", help="the remaining error's first term only (before)")
    ap.add_argument("--default", action="store_true", help="the default study's procedure, both estimates")
    args = ap.parse_args(argv)
    if args.default:
        default_study()
        return 0
    if args.first_term:
        from modelgen.identify import equation_error

        equation_error.remaining_smoothing_error = first_term
    table(independent([int(s) for s in args.seeds.split(",")], args.applications))
    return 0


if __name__ == "__main__":
    sys.exit(main())
