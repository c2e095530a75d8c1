"""The smoothing check of the equation-error fit against coloured sensor noise.

A synthetic procedure (no model error, no rig artefacts) is fitted as written (white
noise), with its noise replaced by AR(1) noise of the same variance (phi = 0.8), by a
5-tap moving average of white noise (same variance), and with its time column in minutes
(white and AR(1) noise).
Per variant and sampling rate: applications ok / rejected by the smoothing check, the
largest lag-1 correlation of raw - smoothed and of the noise estimated from the raw
differences, and the z-scores (estimate - truth) / se of the ok fits, pooled over the
seeds: median |z|, the share within |z| < 3, the robust SD of z and the share of 95 %
intervals covering the truth, over every parameter, and the median z of each parameter.
``--no-drift``: the generator's sensor drifts off (its temperature sensor drifts by 1.5 °C over
the procedure, an offset per application that no noise-based standard error covers: at 1 kHz
it is about one standard error of T0).

    python benchmarks/bench_smoothing_check.py [--apps 4] [--duration 15] [--rates 100,1000] [--seeds 4,5,6]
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
from modelgen.identify.calibration import robust_sd
from modelgen.paths import models_dir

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


def _procedure(folder: Path) -> Path:
    """The built-in procedure with the sensor drifts off (``--no-drift``)."""
    text = (models_dir() / "procedures" / "ostermeyer_ak_master.toml").read_text()
    text = text.replace('law = "../ostermeyer.toml"', f'law = "{(models_dir() / "ostermeyer.toml").as_posix()}"')
    path = folder / "no_drift.toml"
    path.write_text(text + "\n[noise]\ntemperature_drift = 0.0\nmu_drift = 0.0\n")
    return path


def _z(ok: pd.DataFrame, first: pd.DataFrame) -> pd.DataFrame:
    """z per parameter of the ok fits (none: an empty frame; a run with no usable application
    writes no standard-error columns)."""
    if not len(ok):
        return pd.DataFrame(columns=PARAMS, dtype=float)
    return pd.DataFrame({p: (ok[p] - first.loc[ok.application, p].to_numpy()) / ok[f"se_{p}"] for p in PARAMS})


def run(apps: int, duration: float, rates, seeds, kinds=KINDS, drift: bool = True) -> pd.DataFrame:
    ee.EquationError._smoothing_residual = _recording(ee.EquationError._smoothing_residual)
    found = {}
    with tempfile.TemporaryDirectory() as tmp:
        procedure = [] if drift else ["--procedure", str(_procedure(Path(tmp)))]
        for rate in rates:
            for seed in seeds:
                base = Path(tmp) / f"r{rate:g}s{seed}"
                base.mkdir()
                path = base / "rig.parquet"
                main(["data", "synth", "--out", str(path), "--applications", str(apps), "--seed", str(seed),
                      "--duration", str(duration), "--rate", str(rate), "--no-model-error", "--artefacts", "none",
                      *procedure])
                measured = pd.read_parquet(path)
                truth = pd.read_parquet(base / "rig.truth.parquet")
                first = truth.groupby("application")[PARAMS].first()
                for kind in kinds:
                    folder = base / kind
                    folder.mkdir()
                    table, record = _fit(_variant(measured, truth, kind, seed), folder)
                    ok = table[table.status == "ok"]
                    found.setdefault((rate, kind), []).append((table, record, _z(ok, first)))
    rows = []
    for (rate, kind), parts in found.items():
        table = pd.concat([t for t, _, _ in parts])
        record = pd.concat([r for _, r, _ in parts])
        zt = pd.concat([z for _, _, z in parts])
        z = zt.to_numpy().ravel()
        z = z[np.isfinite(z)]
        smeared = table["reason"].astype(str).str.contains("TV smoothing leaves").sum()
        row = dict(rate_hz=rate, noise=kind, apps=len(table), ok=int((table.status == "ok").sum()),
                   smoothing_rejected=smeared,
                   lag1_resid_max=record.filter(like="r_").max(axis=1).max(),
                   lag1_resid_min=record.filter(like="r_").max(axis=1).min(),
                   noise_lag1_max=record.filter(like="n_").max(axis=1).max(),
                   z_abs_median=float(np.median(np.abs(z))) if z.size else np.nan,
                   frac_z_lt3=float(np.mean(np.abs(z) < 3)) if z.size else np.nan,
                   rsd_z=robust_sd(z) if z.size else np.nan,
                   cover95=float(np.mean(np.abs(z) <= 1.959964)) if z.size else np.nan)
        row.update({f"z_{p}": float(np.nanmedian(zt[p])) if len(zt) else np.nan for p in PARAMS})
        rows.append(row)
    return pd.DataFrame(rows)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--apps", type=int, default=4)
    parser.add_argument("--duration", type=float, default=15.0)
    parser.add_argument("--rates", default="100,1000")
    parser.add_argument("--seed", type=int, default=4, help="one seed (the table's 6 applications: seed 4)")
    parser.add_argument("--seeds", default=None, help="comma-separated seeds, pooled (instead of --seed)")
    parser.add_argument("--noise", default=",".join(KINDS), help="white, ar<phi>, ma5, minutes, ar<phi>+minutes")
    parser.add_argument("--no-drift", action="store_true", help="the generator's sensor drifts off")
    args = parser.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else [args.seed]
    table = run(args.apps, args.duration, [float(r) for r in args.rates.split(",")], seeds, args.noise.split(","),
                drift=not args.no_drift)
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"load average: {os.getloadavg()[0]:.2f}")
