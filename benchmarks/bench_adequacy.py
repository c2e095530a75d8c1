"""Adequacy verdicts of the shipped laws on data they describe and on data they do not.

Positive controls: small law-true procedures (``tests/lawdata.py``: each law simulated as
its own truth, sensor noise added). Negative control: the rig export of
``benchmarks/nonlaw_rig.py`` (stop brakings whose friction follows another law). Prints,
per law and data set, the verdict, the usable applications, the medians of the
per-application statistics and the reasons (``modelgen.uq.adequacy``).

    python benchmarks/bench_adequacy.py [--applications 10] [--stops 20] [--seed 4]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

LAW_TRUE = [("hoffmann_stribeck", "stop", (3.0, 6.0)), ("hoffmann_ratestate", "steps", (0.5, 1.0, 2.0)),
            ("hoffmann_ostermeyer", "stop", (3.0, 8.0)), ("hoffmann_coulomb", "stop", (3.0, 6.0))]
#: nominal parameters other than the law file's defaults: the Ostermeyer defaults at these
#: stop speeds give a coefficient of 2-4 (and a contact temperature of 10^3-10^4), which the
#: measured-coefficient check ([0, 2]) refuses; a quarter of gamma keeps it at 0.2-1.4, as
#: ``tests/test_admissible.py`` and ``bench_stop_calibration.py`` do
NOMINAL = {"hoffmann_ostermeyer": lambda law: {"gamma": law.defaults["gamma"] / 4.0}}


def verdict_of(name: str, apps) -> dict:
    import modelgen
    from modelgen.identify.fit import fit_application, prepare
    from modelgen.uq import adequacy
    from modelgen.uq.tasks import AppRecord

    law = prepare(modelgen.load_model(name).law)
    records = []
    for app in apps:
        fit = fit_application(app, law)
        records.append(AppRecord(name, fit.application, fit.status, fit.reason, strategy=fit.strategy,
                                 adequacy={k: v for k, v in fit.diagnostics.items() if k.startswith("adequacy_")}))
    usable = np.array([r.status == "ok" for r in records])
    return adequacy.verdict(records, usable, name, bool(law.states or law.inputs))


def show(label: str, name: str, v: dict) -> None:
    med = "; ".join(f"{stat} " + ", ".join(f"{o} {x:.3f}" for o, x in d.items()) for stat, d in v["median"].items())
    print(f"{label:10s} {name:20s} {v['verdict']:13s} usable {v['n_usable']:3d}/{v['n_fitted']:<3d} {med}")
    for reason in v["reasons"]:
        print(f"{'':32s}- {reason}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--applications", type=int, default=10)
    parser.add_argument("--stops", type=int, default=20)
    parser.add_argument("--seed", type=int, default=4)
    args = parser.parse_args()
    from lawdata import law_procedure

    from modelgen.data import open_procedure

    import modelgen

    for name, kind, speeds in LAW_TRUE:
        nominal = NOMINAL[name](modelgen.load_model(name).law) if name in NOMINAL else None
        apps, _ = law_procedure(name, kind, n_apps=args.applications, seed=args.seed, duration=10.0, speeds=speeds,
                                nominal=nominal)
        show("law-true", name, verdict_of(name, apps))
    spec = importlib.util.spec_from_file_location("nonlaw_rig", ROOT / "benchmarks" / "nonlaw_rig.py")
    nonlaw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(nonlaw)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "nonlaw.csv"
        nonlaw.write(path, nonlaw.stop_brakings(args.stops, seed=0))
        apps = list(open_procedure(path).applications())
        for name, _, _ in LAW_TRUE:
            show("non-law", name, verdict_of(name, apps))


if __name__ == "__main__":
    main()
