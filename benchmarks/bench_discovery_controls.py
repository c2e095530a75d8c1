"""Discovery with negative controls: what the Ostermeyer model's discovery reports on
procedures whose truth is the Ostermeyer law, a Stribeck law and a rate-and-state law.

Per truth and seed a procedure of ``--applications`` applications is generated
(``modelgen.data.synthesize``, realistic artefacts, default sensor noise):

* ``ostermeyer``: the built-in procedure (Ostermeyer truth, AK-Master-type schedule,
  model-error process on);
* ``stribeck``: ``--law stribeck.toml --scatter 0.1`` on the AK-Master-type schedule (the
  stop brakings vary the speed the law depends on);
* ``ratestate``: ``--law ratestate.toml --scatter 0.1`` on the velocity-step schedule.

Discovery runs with the model ``hoffmann_ostermeyer`` (its library: every monomial of
degree <= 3 in mu, T_p and r = F_n v_r for both rates) and its shipped settings (pooled
over the applications whose inputs vary, consistency >= 3, tolerance 10 %: chosen on the
built-in procedure's seeds 0 and 7, i.e. on seeds other than the reported ones).

Outcome per procedure for the coefficient rate mu' (the temperature rate of every
generator is the disc's own thermal model): ``law`` — the pooled structure is the
Ostermeyer one; ``none`` — no structure of the library is consistent across the pool (the
tool says the data lie outside its library); ``other`` — a different structure. The
right answer is ``law`` for the Ostermeyer truth and ``none`` for the two others (neither
law is a polynomial rate of a measured state). Per application: the share of applications
whose *own* selection is the Ostermeyer mu' structure.

Usage (from the repository root)::

    python benchmarks/bench_discovery_controls.py [--seeds 100-109] [--applications 120]
        [--truths ostermeyer,stribeck,ratestate]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MODEL = "hoffmann_ostermeyer"
TRUTHS = {"ostermeyer": {}, "stribeck": {"law": "stribeck.toml", "schedule": "ak_master"},
          "ratestate": {"law": "ratestate.toml", "schedule": "velocity_steps"}}


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def one(truth: str, seed: int, n_apps: int, folder: Path) -> dict:
    import modelgen
    from modelgen import load_model
    from modelgen.data import open_procedure, synthesize
    from modelgen.identify.discovery import discover_procedure

    spec = TRUTHS[truth]
    path = folder / f"{truth}_{seed}.parquet"
    kwargs = {}
    if spec:
        kwargs = {"law": str(Path(modelgen.__file__).parent / "models" / spec["law"]), "scatter": 0.1,
                  "schedule": spec["schedule"]}
    synthesize(path, n_applications=n_apps, seed=seed, artefacts="realistic", **kwargs)
    t0 = time.perf_counter()
    found = discover_procedure(open_procedure(path), load_model(MODEL).law)
    seconds = time.perf_counter() - t0
    state = "mu"
    expected = set(found.expected[state])
    terms = found.found(state)
    outcome = "none" if terms is None else ("law" if set(terms) == expected else "other")
    apps = [d for d in found.applications if d.status == "ok"]
    own = [set(d.own_terms.get(state, ())) == expected for d in apps]
    s = found.structure.get(state)
    return {"truth": truth, "seed": seed, "outcome": outcome, "terms": " + ".join(terms or ["(none)"]),
            "frequency": float(s.frequency) if s is not None else float("nan"),
            "pool": int(s.n_applications) if s is not None else 0, "own": float(np.mean(own)) if own else 0.0,
            "n": len(found.applications), "seconds": seconds}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="100-109")
    parser.add_argument("--applications", type=int, default=120)
    parser.add_argument("--truths", default=",".join(TRUTHS))
    args = parser.parse_args()
    truths = [t.strip() for t in args.truths.split(",") if t.strip()]
    right = {"ostermeyer": "law", "stribeck": "none", "ratestate": "none"}
    print("| truth | seed | mu' structure reported | outcome | bootstrap frequency | pooled | "
          "applications whose own selection is the Ostermeyer mu' | s |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for truth in truths:
            for seed in _seeds(args.seeds):
                r = one(truth, seed, args.applications, Path(tmp))
                rows.append(r)
                print(f"| {truth} | {seed} | {r['terms']} | {r['outcome']} | {r['frequency']:.2f} | {r['pool']} | "
                      f"{100 * r['own']:.0f} % of {r['n']} | {r['seconds']:.0f} |", flush=True)
    for truth in truths:
        mine = [r for r in rows if r["truth"] == truth]
        ok = sum(r["outcome"] == right[truth] for r in mine)
        own = np.mean([r["own"] for r in mine])
        print(f"{truth}: right answer ({right[truth]}) in {ok} of {len(mine)} seeds "
              f"({100 * ok / len(mine):.0f} %); per application the own selection is the Ostermeyer mu' in "
              f"{100 * own:.1f} % on average")
    return 0


if __name__ == "__main__":
    sys.exit(main())
