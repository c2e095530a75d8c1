"""Every application used: P(stable) with partial pooling against the truth, over seeds.

Generates, per seed, a procedure of drag brakings whose force ramp-in starts at
``--ramp-start`` of the set force (default 0.6: a weak ramp, so part of the drags do not
excite the friction dynamics and their equation-error fits leave parameters undetermined),
runs the study with the Ostermeyer model only (``run_study``; bootstrap, extremes check and
sweeps reduced or off, 200 identification draws) and compares with the truth: the
generator's per-application parameters through the same similarity and evaluator.

Columns: applications not determining every parameter (``non-id``); the truth; the former
rule (non-identifiable applications dropped, nominal verdicts of the rest); the nominal
verdicts of all applications (borrowing ones at their posterior median); P(stable) as the
mean over all applications of P(stable | data of the application) from posterior draws
(the study's ``results.MODEL.pooling.p_stable.expected``) and its standard deviation given
the data (``sd`` = sqrt(sum p_i (1 - p_i)) / n: how far the realised share of the truth may
lie from it); the same over the borrowing
applications alone against their truth. The last rows: mean error, mean |error| and the
largest |error| over the seeds.

Usage (from the repository root)::

    python benchmarks/bench_pooling.py [--seeds 0-9] [--applications 120] [--ramp-start 0.6]
        [--model-error on|off]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MODEL = "hoffmann_ostermeyer"


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def _procedure_file(folder: Path, ramp_start: float) -> Path:
    """The built-in Ostermeyer procedure on the drags schedule with a weak ramp-in."""
    import modelgen

    shipped = Path(modelgen.__file__).parent / "models" / "procedures" / "ostermeyer_ak_master.toml"
    law = (shipped.parent.parent / "ostermeyer.toml").resolve()
    text = shipped.read_text().replace('law = "../ostermeyer.toml"', f'law = "{law.as_posix()}"')
    text = text.replace('schedule = "ak_master"', 'schedule = "drags"')
    text += f"\n[rig]\nramp_start_fraction = {ramp_start}\n"
    path = folder / "weak_drags.toml"
    path.write_text(text)
    return path


def one_seed(seed: int, folder: Path, procedure: Path, n_apps: int, model_error: bool) -> dict:
    from modelgen import registry
    from modelgen.data import synthesize
    from modelgen.data.synth import read_truth
    from modelgen.uq.study import StudyOptions, _model_units, run_study

    data = folder / f"drags_{seed}.parquet"
    synthesize(data, n_applications=n_apps, seed=seed, procedure=str(procedure), model_error=model_error)
    opts = StudyOptions(models=(MODEL,), n_boot=20, extremes_check=False, sweeps=False, alphas=(0.0, 1.0),
                        identification_draws=200, seed=seed)
    t0 = time.perf_counter()
    res = run_study(data, options=opts)
    seconds = time.perf_counter() - t0
    ms = res.models[MODEL]
    truth = read_truth(data)
    params = {k: np.asarray(truth[k], dtype=np.float64) for k in ms.parameter_names}
    true_re = np.asarray(registry.evaluator(MODEL, "auto").max_real(_model_units(MODEL, params, ms.scale)))
    stable = true_re < 0
    ok = np.array([r.status == "ok" for r in ms.records])
    borrowed = np.array([bool(r.borrowed) for r in ms.records])
    used = np.isfinite(ms.nominal)
    pool = ms.summary["pooling"]
    if not pool.get("available"):
        nan = float("nan")
        return {"seed": seed, "n": len(ms.records), "non_id": int(np.sum(~ok)), "used": int(used.sum()),
                "truth": float(stable.mean()), "dropped": float(np.mean(ms.nominal[ok & used] < 0)),
                "nominal": float(np.mean(ms.nominal[used] < 0)), "expected": nan, "sd": nan, "truth_b": nan,
                "expected_b": nan, "seconds": seconds, "reason": pool.get("reason", "")}
    p_i = ms.columns["p_stable_given_data"]
    return {"seed": seed, "n": len(ms.records), "non_id": int(np.sum(~ok)), "used": int(used.sum()),
            "truth": float(stable.mean()), "dropped": float(np.mean(ms.nominal[ok & used] < 0)),
            "nominal": float(np.mean(ms.nominal[used] < 0)), "expected": float(pool["p_stable"]["expected"]),
            "sd": float(pool["p_stable"]["sd"]),
            "truth_b": float(stable[borrowed].mean()) if borrowed.any() else float("nan"),
            "expected_b": float(np.mean(p_i[borrowed])) if borrowed.any() else float("nan"),
            "seconds": seconds}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--applications", type=int, default=120)
    parser.add_argument("--ramp-start", type=float, default=0.6)
    parser.add_argument("--model-error", choices=("on", "off"), default="on")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        procedure = _procedure_file(folder, args.ramp_start)
        print(f"drags, {args.applications} applications, ramp-in from {args.ramp_start:g} of the set force, "
              f"model-error process {args.model_error}")
        print("| seed | non-id | used | truth | dropped (former) | nominal, all | **P(stable) = mean P(stable|data)** "
              "| its sd | borrowing: truth / mean P | study s |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for seed in _seeds(args.seeds):
            r = one_seed(seed, folder, procedure, args.applications, args.model_error == "on")
            rows.append(r)
            print(f"| {seed} | {r['non_id']} of {r['n']} | {r['used']} | {r['truth']:.3f} | {r['dropped']:.3f} | "
                  f"{r['nominal']:.3f} | **{r['expected']:.3f}** | {r['sd']:.3f} | "
                  f"{r['truth_b']:.3f} / {r['expected_b']:.3f} | "
                  f"{r['seconds']:.1f} |" + (f" pooling not available: {r['reason']}" if r.get("reason") else ""),
                  flush=True)
    truth = np.array([r["truth"] for r in rows])
    for label, key in (("dropped (former)", "dropped"), ("nominal, all", "nominal"),
                       ("mean P(stable|data)", "expected")):
        e = np.array([r[key] for r in rows]) - truth
        e = e[np.isfinite(e)]
        if not e.size:
            continue
        print(f"{label}: error mean {e.mean():+.4f} (s.e. {e.std(ddof=1) / np.sqrt(e.size):.4f}), "
              f"mean |error| {np.abs(e).mean():.4f}, largest |error| {np.abs(e).max():.4f}, "
              f"seeds within 0.02: {int(np.sum(np.abs(e) <= 0.02))} of {e.size}")
    e = np.array([r["expected"] for r in rows]) - truth
    z = e / np.array([r["sd"] for r in rows])
    z = z[np.isfinite(z)]
    print(f"mean P(stable|data) against its own sd: RMS z {np.sqrt(np.mean(z ** 2)):.2f}, "
          f"|error| <= 2 sd in {int(np.sum(np.abs(z) <= 2))} of {z.size}")
    share = np.mean([r["used"] / r["n"] for r in rows])
    print(f"applications contributing: {100 * share:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
