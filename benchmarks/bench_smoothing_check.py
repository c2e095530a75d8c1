"""The smoothing check of the equation-error fit against coloured sensor noise.

A synthetic procedure (no model error, no rig artefacts) is fitted as written (white
noise), with its noise replaced by AR(1) noise of the same variance (phi = 0.8), by a
5-tap moving average of white noise (same variance), and with its time column in minutes
(white and AR(1) noise).
Per variant and sampling rate: applications ok / rejected by the smoothing check, the
largest lag-1 correlation of raw - smoothed and of the noise estimated from the raw
differences, and the z-scores (estimate - truth) / se of the ok fits.

    python benchmarks/bench_smoothing_check.py [--apps 4] [--duration 15] [--rates 100,1000]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from modelgen.cli import main
from modelgen.identify import equation_error as ee

PARAMS = ["alpha", "beta", "gamma", "delta", "epsilon", "T0"]
NOISY = ["mu", "temperature"]
RECORD: list[dict] = []


def _recording(original):
    def wrapped(self, signals, values, observed, raw, blocked, reasons):
        row = {}
        for state in self.law.library.states:
            column = self.law.column(state)
            f = signals.raw(column)[observed]
            row[f"r_{column}"] = ee._lag1(f - values[state][observed])
            row[f"n_{column}"] = ee._noise_lag1(f) if hasattr(ee, "_noise_lag1") else float("nan")
        RECORD.append(row)
        return original(self, signals, values, observed, raw, blocked, reasons)
    return wrapped


def _coloured(noise: np.ndarray, kind: str, rng) -> np.ndarray:
    sd = float(np.std(noise))
    white = rng.standard_normal(noise.size + 8)
    if kind.startswith("ar"):
        phi = float(kind[2:])
        out = np.empty_like(white)
        out[0] = white[0]
        for i in range(1, white.size):
            out[i] = phi * out[i - 1] + white[i]
    else:   # ma5
        out = np.convolve(white, np.ones(5) / 5.0, mode="same")
    out = out[8:]
    return out / np.std(out) * sd


def _variant(measured, truth, kind, seed):
    frame = measured.copy()
    if kind.endswith("minutes"):
        frame["time"] = frame["time"] / 60.0
        kind = kind.split("+")[0]
    if kind not in ("white", "minutes"):
        rng = np.random.default_rng(seed)
        for column in NOISY:
            for _, rows in frame.groupby("application").groups.items():
                clean = truth.loc[rows, column].to_numpy()
                noise = frame.loc[rows, column].to_numpy() - clean
                seen = np.isfinite(noise)
                coloured = np.full(noise.shape, np.nan)
                coloured[seen] = _coloured(noise[seen], kind, rng)
                frame.loc[rows, column] = clean + coloured
    return frame


def _fit(frame, folder: Path):
    data = folder / "data.parquet"
    frame.to_parquet(data)
    RECORD.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main(["fit", "--data", str(data), "--out", str(folder / "out"), "--quiet"])
    return pd.read_csv(folder / "out" / "parameters.csv"), pd.DataFrame(RECORD)


KINDS = ("white", "ar0.8", "ma5", "minutes", "ar0.8+minutes")


def run(apps: int, duration: float, rates, seed: int, kinds=KINDS) -> pd.DataFrame:
    ee.EquationError._smoothing_residual = _recording(ee.EquationError._smoothing_residual)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rate in rates:
            base = Path(tmp) / f"r{rate:g}"
            base.mkdir()
            path = base / "rig.parquet"
            main(["data", "synth", "--out", str(path), "--applications", str(apps), "--seed", str(seed),
                  "--duration", str(duration), "--rate", str(rate), "--no-model-error", "--artefacts", "none"])
            measured = pd.read_parquet(path)
            truth = pd.read_parquet(base / "rig.truth.parquet")
            first = truth.groupby("application")[PARAMS].first()
            for kind in kinds:
                folder = base / kind
                folder.mkdir()
                table, record = _fit(_variant(measured, truth, kind, seed), folder)
                ok = table[table.status == "ok"]
                z = np.concatenate([((ok[p] - first.loc[ok.application, p].to_numpy()) / ok[f"se_{p}"]).to_numpy()
                                    for p in PARAMS]) if len(ok) else np.array([])
                z = z[np.isfinite(z)]
                smeared = table["reason"].astype(str).str.contains("TV smoothing leaves").sum()
                rows.append(dict(rate_hz=rate, noise=kind, apps=len(table), ok=len(ok), smoothing_rejected=smeared,
                                 lag1_resid_max=record.filter(like="r_").max(axis=1).max(),
                                 lag1_resid_min=record.filter(like="r_").max(axis=1).min(),
                                 noise_lag1_max=record.filter(like="n_").max(axis=1).max(),
                                 z_abs_median=float(np.median(np.abs(z))) if z.size else np.nan,
                                 frac_z_lt3=float(np.mean(np.abs(z) < 3)) if z.size else np.nan))
    return pd.DataFrame(rows)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--apps", type=int, default=4)
    parser.add_argument("--duration", type=float, default=15.0)
    parser.add_argument("--rates", default="100,1000")
    parser.add_argument("--seed", type=int, default=4)
    parser.add_argument("--noise", default=",".join(KINDS), help="white, ar<phi>, ma5, minutes, ar<phi>+minutes")
    args = parser.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    table = run(args.apps, args.duration, [float(r) for r in args.rates.split(",")], args.seed, args.noise.split(","))
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"load average: {os.getloadavg()[0]:.2f}")
