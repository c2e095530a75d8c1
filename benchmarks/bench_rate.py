"""Fits of the same stop brakings sampled at 100 Hz to 20 kHz (a lab export's rate).

One procedure of the built-in generator (``modelgen data synth --schedule stops --duration 5
--seed S``) is written at each rate and fitted by ``modelgen fit`` (default strategy, auto).
Per rate the table gives the share of applications ``ok``, the reasons of the others (first
clause), per parameter over the ``ok`` fits the median relative error against the generator's
truth and the robust SD of z = (estimate - truth) / se (1.4826 MAD), and the CPU time of the
fit per application (the fit's process CPU, user + system, less the reader's start-up is not
separated: compare the rates within one run).

More samples of the same noise carry at least the information of fewer: the share ``ok``
should not fall with the rate and the errors should not grow.

    python benchmarks/bench_rate.py [--rates 100,1000,5000,20000] [--applications 12] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

PARAMS = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


_FIT = ("import sys; import modelgen.identify.base as b; b.AVERAGE_STEP = float(sys.argv[1]); "
        "from modelgen.cli import main; sys.exit(main(sys.argv[2:]))")


def _run(args: list[str], average_step: float | None = None) -> float:
    """CPU seconds of one ``modelgen`` command (``average_step``: the fit's
    :data:`modelgen.identify.base.AVERAGE_STEP`, 0 = the data as sampled)."""
    before = _cpu_children()
    head = ["-m", "modelgen"] if average_step is None else ["-c", _FIT, str(average_step)]
    subprocess.run([sys.executable, *head, "-q", *args], check=True, stdout=subprocess.DEVNULL)
    return _cpu_children() - before


def _truth(path: Path) -> pd.DataFrame:
    t = pd.read_parquet(path, columns=["application", *PARAMS])
    return t.dropna(subset=["alpha"]).groupby("application").first()


def _reason(text) -> str:
    if not isinstance(text, str) or not text:
        return ""
    if "smoothing's own bias" in text:
        return "smoothing bias"
    if "errors-in-variables" in text or "noise in the regressors" in text:
        return "eiv bias"
    if "not determined" in text:
        return "not determined"
    return text.split(";")[0][:40]


def rate_row(rate: float, n_apps: int, seed: int, work: Path, average_step: float) -> dict:
    data = work / f"s{int(rate)}.parquet"
    if not data.exists():
        _run(["data", "synth", "--out", str(data), "--schedule", "stops", "--applications", str(n_apps),
              "--duration", "5", "--rate", str(rate), "--seed", str(seed)])
    out = work / f"f{int(rate)}_{average_step:g}"
    cpu = _run(["fit", "--data", str(data), "--out", str(out), "--jobs", "1"], average_step)
    fits = pd.read_csv(out / "parameters.csv").set_index("application")
    truth = _truth(work / f"s{int(rate)}.truth.parquet")
    ok = fits[fits["status"] == "ok"]
    row = {"rate": rate, "ok": f"{len(ok)}/{len(fits)}", "cpu_per_app": cpu / len(fits),
           "reasons": dict(Counter(_reason(r) for r in fits.loc[fits["status"] != "ok", "reason"])),
           "strategies": dict(Counter(ok["strategy"]))}
    for p in PARAMS:
        tr = truth.loc[ok.index, p].to_numpy(float)
        est, se = ok[p].to_numpy(float), ok[f"se_{p}"].to_numpy(float)
        good = np.isfinite(est) & np.isfinite(se) & (se > 0)
        rel = np.abs(est[good] / tr[good] - 1.0)
        z = (est[good] - tr[good]) / se[good]
        row[f"err_{p}"] = float(np.median(rel)) if rel.size else np.nan
        row[f"sdz_{p}"] = float(1.4826 * np.median(np.abs(z - np.median(z)))) if z.size > 1 else np.nan
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", default="100,1000,5000,20000")
    ap.add_argument("--applications", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--average-steps", default="0,0.01",
                    help="the fit's AVERAGE_STEP values to compare, s (0: as sampled, the estimator before)")
    a = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}; {a.applications} stops of 5 s, seed {a.seed}")
    head = "rate_hz  ok     cpu/app_s " + " ".join(f"{p:>14s}" for p in PARAMS)
    print(head + "   (median |rel err| / robust SD z over ok fits)")
    with tempfile.TemporaryDirectory() as tmp:
        for step in (float(x) for x in a.average_steps.split(",")):
            print(f"-- AVERAGE_STEP = {step:g} s")
            rows = []
            for r in (float(x) for x in a.rates.split(",")):
                row = rate_row(r, a.applications, a.seed, Path(tmp), step)
                rows.append(row)
                cells = " ".join(f"{row[f'err_{p}']:6.3f}/{row[f'sdz_{p}']:6.2f}" for p in PARAMS)
                print(f"{r:7.0f}  {row['ok']:6s} {row['cpu_per_app']:8.2f}  {cells}")
                print(f"         not ok: {row['reasons']}  ok by: {row['strategies']}", flush=True)
            base = rows[0]["cpu_per_app"]
            print("cpu ratio to the first rate: "
                  + ", ".join(f"{r['rate']:.0f} Hz {r['cpu_per_app'] / base:.1f}x" for r in rows))


if __name__ == "__main__":
    main()
