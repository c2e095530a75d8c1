"""Calibration of the built-in synthetic procedure, as the Markdown table of docs/data.md.

Generates the default procedure (seed 0, ``--artefacts none``), measures what the
calibration promises (mean COF, temperature, the Ostermeyer steady state at the
reference power, the nominal P(stable) of both shipped models from the truth) and runs
``modelgen run`` on the file for the study's own numbers. ``--write-docs`` replaces the
section between the calibration markers of docs/data.md. Usage::

    python benchmarks/synth_calibration.py [--write-docs] [--no-study]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "data.md"
BEGIN = "<!-- calibration:begin (written by benchmarks/synth_calibration.py --write-docs) -->"
END = "<!-- calibration:end -->"
SETTINGS_BEGIN = "<!-- settings:begin (written by benchmarks/synth_calibration.py --write-docs) -->"
SETTINGS_END = "<!-- settings:end -->"
CRITICAL_MU = 0.39


def _truth_numbers(proc) -> dict:
    import modelgen
    from modelgen.data.scaling import reference_power, scale_factor, steady_state, to_model_units

    means = proc.measured["mu"].mean(axis=1)
    bands = np.array([np.ptp(row) for row in proc.truth["mu"]])
    types = proc.per_application["type"]
    first_drag = int(np.flatnonzero(types == "drag")[0])
    T = proc.truth["temperature"]
    coulomb = modelgen.load_model("hoffmann_coulomb").evaluator("numpy")
    model = modelgen.load_model("hoffmann_ostermeyer")
    x2 = coulomb.equilibrium({"mu": CRITICAL_MU})["x2"][0]
    r_ref = float(abs(model.parameters["k2"] * x2 * model.parameters["v_belt"]))
    p_ref = reference_power(proc.per_application["mean_power"])
    mu_ref, _ = steady_state(proc.params, p_ref)
    s = scale_factor(r_ref, p_ref)
    return {
        "mean_cof": (means.mean(), means.std(), means.min(), means.max()),
        "band_drag": (first_drag + 1, bands[first_drag], np.median(bands[types == "drag"])),
        "band_stop": np.median(bands[types == "stop"]), "temperature": (T.min(), T.max()), "p_ref": p_ref,
        "steady": (np.median(mu_ref), np.mean(mu_ref < CRITICAL_MU)),
        "p_coulomb": float(np.mean(coulomb.max_real({"mu": means}) < 0)),
        "p_ostermeyer": float(np.mean(model.evaluator("numpy").max_real(to_model_units(proc.params, s)) < 0)),
        "samples": proc.plan.n_samples.sum(), "n": proc.plan.n,
    }


def _blocks(proc) -> list[str]:
    names = proc.per_application["block_name"]
    means = proc.measured["mu"].mean(axis=1)
    T = proc.truth["temperature"]
    rows = ["| block | type | applications | loaded s | pause s | mean COF | temperature °C | mean power W |",
            "|---|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(names):
        idx = np.flatnonzero(names == name)
        t_lo = min(T[i].min() for i in idx)
        t_hi = max(T[i].max() for i in idx)
        rows.append(f"| {name} | {proc.per_application['type'][idx[0]]} | {len(idx)} | "
                    f"{proc.per_application['duration_s'][idx].mean():.1f} | "
                    f"{proc.per_application['pause_s'][idx[0]]:g} | "
                    f"{means[idx].mean():.3f} ± {means[idx].std():.3f} | {t_lo:.0f} … {t_hi:.0f} | "
                    f"{proc.per_application['mean_power'][idx].mean():.0f} |")
    return rows


def _study() -> dict | None:
    from modelgen.data import synthesize

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "clean.parquet"
        synthesize(data)
        done = subprocess.run([sys.executable, "-m", "modelgen", "run", "--data", str(data), "--out",
                               str(Path(tmp) / "study"), "--quiet", "--workers", "2"], capture_output=True,
                              text=True, cwd=ROOT)
        if done.returncode != 0:
            print(f"modelgen run failed: {done.stderr.strip()}", file=sys.stderr)
            return None
        summary = json.loads((Path(tmp) / "study" / "summary.json").read_text())
    return {name: (r["p_stable"], r["n_applications"], r["n_failed"]) for name, r in summary["results"].items()}


def table(study: bool = True) -> str:
    from modelgen.data import synth

    proc = synth.generate()
    t = _truth_numbers(proc)
    m = t["mean_cof"]
    lines = [BEGIN, "",
             f"Default procedure, seed 0, `--artefacts none`: {t['n']} applications, {t['samples']:,} loaded samples.",
             "",
             "| quantity | target | default procedure |", "|---|---|---|",
             f"| mean COF per application | ≈ 0.40, spread like Fig. 8a | {m[0]:.3f} ± {m[1]:.3f} "
             f"({m[2]:.2f} … {m[3]:.2f}) |",
             f"| COF band (max − min, noise-free) of the first drag (application {t['band_drag'][0]}) | ≈ 0.04 "
             f"(section 3.3: 0.043) | {t['band_drag'][1]:.3f} (median of the drags {t['band_drag'][2]:.3f}, of the "
             f"stops {t['band_stop']:.3f}) |",
             f"| temperature | plausible, rising in the fade block | {t['temperature'][0]:.0f} … "
             f"{t['temperature'][1]:.0f} °C |",
             f"| reference power P_ref | – | {t['p_ref']:.1f} W |",
             f"| Ostermeyer steady state at P_ref | straddles 0.39 | median {t['steady'][0]:.3f}, "
             f"{100 * t['steady'][1]:.0f} % below 0.39 |",
             f"| nominal P(stable), Coulomb (mean COF) | 0.2 … 0.8 | {t['p_coulomb']:.2f} |",
             f"| nominal P(stable), Ostermeyer (true parameters, mapped) | 0.2 … 0.8 | {t['p_ostermeyer']:.2f} |"]
    if study:
        result = _study()
        if result is not None:
            for name, (p, used, failed) in result.items():
                lines.append(f"| `modelgen run --data FILE`, {name} | 0.2 … 0.8 | nominal {p['nominal']:.3f} "
                             f"(band {p['min']:.3f} … {p['max']:.3f}), {used} used, {failed} failed |")
    lines += ["", *_blocks(proc), "", END]
    return "\n".join(lines)


def settings() -> str:
    """The default procedure's parameter table and every setting with default, unit and range."""
    from dataclasses import fields

    from modelgen.data.procfile import SETTINGS, load_procedure

    spec = load_procedure()
    lines = [SETTINGS_BEGIN, "", f"Truth parameters of `{spec.path.name}` (law `{spec.law.path.name}`):", "",
             "| parameter | nominal | unit | scatter (σ of ln) |", "|---|---|---|---|"]
    for name, nom in spec.parameters.items():
        lines.append(f"| `{name}` | {nom.nominal:g} | {nom.unit} | {nom.scatter:g} |")
    for table, cls in SETTINGS.items():
        lines += ["", f"`[{table}]` — {cls.__doc__.splitlines()[0].split(' (table')[0]}:", "",
                  "| key | default | unit | range | meaning |", "|---|---|---|---|---|"]
        for f in fields(cls):
            m = f.metadata
            lines.append(f"| `{f.name}` | {f.default:g} | {m['unit']} | {m['lo']:g} … {m['hi']:g} | "
                         f"{m['description']} |")
    lines += ["", SETTINGS_END]
    return "\n".join(lines)


def _replace(doc: str, begin: str, end: str, text: str) -> str:
    if begin not in doc or end not in doc:
        sys.exit(f"{DOCS}: markers {begin!r} not found")
    head, rest = doc.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + text + tail


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--no-study", action="store_true", help="skip modelgen run (the slow part)")
    args = ap.parse_args()
    text, listing = table(study=not args.no_study), settings()
    print(listing, text, sep="\n\n")
    if args.write_docs:
        doc = _replace(DOCS.read_text(), SETTINGS_BEGIN, SETTINGS_END, listing)
        DOCS.write_text(_replace(doc, BEGIN, END, text))
        print(f"wrote {DOCS}")


if __name__ == "__main__":
    main()
