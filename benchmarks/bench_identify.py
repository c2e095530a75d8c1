"""Identification of any declared law: accuracy against per-application truth and the cost
of output error against equation error, measured in the same run.

Procedures come from the built-in generator (:mod:`modelgen.data.synth`, any law file as
the truth, per-application true parameters):

1. Stribeck-type law on the ``stops`` schedule and rate-and-state law (v_0 fixed) on the
   ``velocity_steps`` schedule: median |relative error| per parameter and the share of
   ``ok`` applications (bars: 10 % Stribeck, 15 % rate-and-state, >= 90 % ok).
2. Ostermeyer law on the default procedure (AK-Master type) without the model-error
   process ("clean") and with 3x the COF sensor noise: equation error against output
   error (casadi, ``strategy="output-error"``: started from the equation-error estimate,
   whose time is included) — median error per parameter, and the per-application time of
   each with their ratio (bars: output error no worse on clean, better with 3x noise;
   <= 0.2 s per application).
3. Discovery on the stop brakings of the default procedure: share of applications whose
   full-library (20 terms) sparse regression reports exactly the law's terms (bar: 90 %;
   ``benchmarks/bench_discovery.py``, which also measures its robustness).

Usage (from the repository root)::

    python benchmarks/bench_identify.py [--applications 60] [--seed 0] [--only laws|output-error|discovery]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from modelgen import load_model
from modelgen.data import Application, synth
from modelgen.identify.fit import estimate, fit_application, prepare
from modelgen.paths import models_dir

COF_NOISE = 0.0025      # the generator's COF sensor noise (σ)

PROCEDURES = {
    "stribeck_stops": ("stribeck.toml", "stops", {"mu_s": (0.5, 0.05), "mu_k": (0.38, 0.05), "v_s": (0.5, 0.10)}),
    "ratestate_steps": ("ratestate.toml", "velocity_steps",
                        {"mu_0": (0.4, 0.03), "a": (0.012, 0.10), "b": (0.018, 0.10), "D_c": (0.5, 0.10),
                         "v_0": (1.0, 0.0)}),
}


def _procedure_file(folder: Path, name: str) -> Path:
    law, schedule, parameters = PROCEDURES[name]
    lines = ["[procedure]", f'name = "{name}"', f'law = "{models_dir() / law}"', f'schedule = "{schedule}"',
             "[parameters]"]
    lines += [f"{k} = {{ nominal = {v}, scatter = {s} }}" for k, (v, s) in parameters.items()]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def applications(proc, noise_factor: float = 1.0, seed: int = 0) -> list:
    """The generated procedure as applications; COF noise raised to ``noise_factor`` x."""
    rng = np.random.default_rng(seed)
    extra = np.sqrt(max(noise_factor ** 2 - 1.0, 0.0)) * COF_NOISE
    m = proc.measured
    out = []
    for i in range(proc.n_applications):
        mu = np.asarray(m["mu"][i], dtype=np.float64)
        out.append(Application(id=i + 1, time=np.asarray(m["time"][i]), mu=mu + extra * rng.standard_normal(mu.size),
                               temperature=np.asarray(m["temperature"][i]),
                               normal_force=np.asarray(m["normal_force"][i]),
                               velocity=np.asarray(m["velocity"][i]), rate_hz=100.0))
    return out


def relative_errors(fits, truth, names) -> np.ndarray:
    return np.array([[f.params[k] / truth[k][i] - 1.0 for k in names] for i, f in enumerate(fits)])


def _report(name, fits, truth, names, bar):
    err = np.abs(relative_errors(fits, truth, names))
    median = np.nanmedian(err, axis=0)
    ok = np.mean([f.status == "ok" for f in fits])
    cells = ", ".join(f"{k} {100 * m:.2f} %" for k, m in zip(names, median))
    verdict = "PASS" if np.all(median <= bar) and ok >= 0.9 else "FAIL"
    print(f"{name}: median |rel. error| {cells}; ok {100 * ok:.0f} % (bar {100 * bar:.0f} %, 90 % ok) {verdict}")


def laws(n: int, seed: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for name, model, bar in (("stribeck_stops", "hoffmann_stribeck", 0.10),
                                 ("ratestate_steps", "hoffmann_ratestate", 0.15)):
            proc = synth.generate(n, seed=seed, procedure=_procedure_file(Path(tmp), name))
            law = prepare(load_model(model).law)
            t0 = time.perf_counter()
            fits = [fit_application(a, law) for a in applications(proc)]
            per_app = (time.perf_counter() - t0) / n
            strategy = ", ".join(sorted({f.strategy for f in fits}))
            _report(f"{model} on {name} ({strategy}, {per_app:.3f} s/application)", fits, proc.params,
                    [p for p in law.params if p not in law.fixed], bar)


def output_error(n: int, seed: int) -> None:
    law = prepare(load_model("hoffmann_ostermeyer").law)
    names = list(law.params)
    proc = synth.generate(n, seed=seed + 1, model_error_on=False)
    for label, factor in (("clean default procedure", 1.0), ("3x COF noise", 3.0)):
        apps = applications(proc, factor, seed)
        rows = {}
        for strategy, options in (("equation error", {}), ("output error", {"strategy": "output-error"})):
            t0 = time.perf_counter()
            fits = [estimate(app, law, options).result() for app in apps]
            rows[strategy] = ((time.perf_counter() - t0) / n, fits)
        print(f"Ostermeyer, {label} ({n} applications):")
        medians = {}
        for strategy, (per_app, fits) in rows.items():
            err = np.abs(relative_errors(fits, proc.params, names))
            medians[strategy] = np.nanmedian(err, axis=0)
            ok = np.mean([f.status == "ok" for f in fits])
            cells = ", ".join(f"{k} {100 * m:.2f}" for k, m in zip(names, medians[strategy]))
            print(f"  {strategy:15s} {per_app:.3f} s/application, ok {100 * ok:.0f} %, median |rel. error| % {cells}")
        ratio = rows["output error"][0] / rows["equation error"][0]
        better = medians["output error"] <= medians["equation error"] * (1.0 + 1e-9)
        print(f"  time ratio output/equation error {ratio:.1f}x; output error no worse for "
              f"{int(better.sum())} of {len(names)} parameters; "
              f"mean of medians {100 * medians['equation error'].mean():.2f} % -> "
              f"{100 * medians['output error'].mean():.2f} %")


def discovery(n: int, seed: int) -> None:
    """Discovery on the default procedure (model-error process on and off): the full
    benchmark with its robustness checks is ``benchmarks/bench_discovery.py``."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from bench_discovery import run

    with tempfile.TemporaryDirectory() as tmp:
        for model_error in (True, False):
            run(seed, model_error, [], 0, Path(tmp), robust=False)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--applications", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", choices=["laws", "output-error", "discovery"], default=None)
    args = ap.parse_args()
    for name, fn in (("laws", laws), ("output-error", output_error), ("discovery", discovery)):
        if args.only in (None, name):
            fn(args.applications, args.seed)


if __name__ == "__main__":
    main()
