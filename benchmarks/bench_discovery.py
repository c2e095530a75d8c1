"""Discovery (the paper's DDM, eq. 21) on the default synthetic procedure: how often the
full-library (20-term) sparse regression recovers the truth law's structure on the stop
brakings, against the 90 % bar, and the time per application.

The procedure is the one ``modelgen data synth`` writes (AK-Master type, Ostermeyer law
as the truth, realistic rig artefacts, default sensor noise), with the model-error
process on (the default) and off; it is written to a temporary file and read back with
the reader, as ``modelgen fit --discover`` does. The stop brakings are the applications
of type ``stop`` in the truth file (:func:`modelgen.data.read_truth`).

Printed per model-error setting:

* the structure selected jointly from the applications whose inputs vary (the default of
  ``discover_procedure``), its bootstrap frequency, and the share of stop brakings whose
  reported terms are the law's (bar: 90 %, PASS/FAIL), with the time per application;
* each stop braking on its own (the per-application selection, no pooling);
* robustness: the pooled selection repeated on random pools of N applications with
  varying inputs, and on every block of the schedule as its own pool (share of pools and
  of their stop brakings recovering the law; mean bootstrap frequency of right and wrong
  structures).

Usage (from the repository root)::

    python benchmarks/bench_discovery.py [--seed 0] [--model-error both|on|off] [--pools 30,100] [--repeats 10]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from modelgen import load_model
from modelgen.data import open_procedure, read_truth, synth
from modelgen.identify.discovery import (DiscoveryOptions, discover_procedure, prepare_discovery,
                                         scan_application)
from modelgen.identify.pooling import PooledSelection

BAR = 0.90
MODEL = "hoffmann_ostermeyer"


def _procedure(folder: Path, seed: int, model_error: bool):
    path = folder / f"default_{seed}_{int(model_error)}.parquet"
    synth.synthesize(path, seed=seed, model_error=model_error, artefacts="realistic")
    return open_procedure(path), read_truth(path)


def _pooled(setup, scans: dict, ids, settings: DiscoveryOptions):
    """(law recovered, mean bootstrap frequency) of the pooled selection over ``ids``."""
    found, freq = [], []
    for j, state in enumerate(setup.states):
        pool = PooledSelection(setup.library.rates[j].size, settings.max_terms, settings.consistency,
                               settings.tolerance, settings.n_bootstrap, settings.seed)
        for i in ids:
            pool.add(scans[i][state].scan, i)
        chosen = pool.select(setup.complexity)
        names = setup.library.term_names(j)
        found.append({names[k] for k in chosen.support} == set(setup.expected[state]))
        freq.append(chosen.frequency)
    return all(found), float(np.mean(freq))


def _by_id(truth, column) -> dict:
    return dict(zip((int(i) for i in truth["application"]), truth[column]))


def robustness(apps, truth, law, settings, pools, repeats, seed) -> None:
    setup = prepare_discovery(law, settings.degree)
    kind, blocks = _by_id(truth, "type"), _by_id(truth, "block_name")
    scans, excited = {}, []
    for a in apps:
        d, data = scan_application(a, setup, settings=settings)
        if d.status == "ok" and d.excited:
            scans[int(a.id)] = data
            excited.append(int(a.id))
    rng = np.random.default_rng(seed)
    for n in pools:
        if n > len(excited):
            continue
        results = [_pooled(setup, scans, rng.choice(excited, n, replace=False), settings) for _ in range(repeats)]
        right = [f for ok, f in results if ok]
        wrong = [f for ok, f in results if not ok]
        print(f"    random pools of {n:3d} varying applications: law recovered in {len(right)} of {repeats} "
              f"(bootstrap frequency {np.mean(right) if right else float('nan'):.2f} when right, "
              f"{np.mean(wrong) if wrong else float('nan'):.2f} when wrong)")
    good = total = 0
    lines = []
    for name in dict.fromkeys(blocks.values()):
        members = [i for i in excited if blocks[i] == name]
        if len(members) < settings.min_pool:
            continue
        ok, freq = _pooled(setup, scans, members, settings)
        n_stops = sum(kind[i] == "stop" for i in members)
        good += ok * n_stops
        total += n_stops
        lines.append(f"{name} ({len(members)}): {'yes' if ok else 'no'} {freq:.2f}")
    if total:
        print(f"    each block its own pool: stop brakings recovering the law {100 * good / total:.0f} % "
              f"[{'; '.join(lines)}]")


def run(seed: int, model_error: bool, pools, repeats, folder: Path, robust: bool = True) -> bool:
    law = load_model(MODEL).law
    procedure, truth = _procedure(folder, seed, model_error)
    apps = list(procedure.applications())
    kind = _by_id(truth, "type")
    stops = np.array([kind.get(int(a.id)) == "stop" for a in apps])
    t0 = time.perf_counter()
    found = discover_procedure(apps, law)
    per_app = (time.perf_counter() - t0) / len(apps)
    pooled = np.array([bool(d.matches_law) for d in found.applications])
    own = np.array([bool(d.own_matches_law) for d in found.applications])
    share = pooled[stops].mean()
    label = "on (default)" if model_error else "off"
    structure = "; ".join(f"{s}' ~ {' + '.join(found.found(s) or ['(none)'])} "
                          f"(bootstrap {found.structure[s].frequency:.2f})" if s in found.structure else f"{s}: -"
                          for s in found.term_names)
    n_pool = max((s.n_applications for s in found.structure.values()), default=0)
    print(f"seed {seed}, model-error process {label}: {len(apps)} applications, {int(stops.sum())} stop brakings, "
          f"{n_pool} with varying inputs pooled, {found.applications[0].n_candidates} candidate terms per rate")
    print(f"  pooled structure: {structure}")
    verdict = "PASS" if share >= BAR else "FAIL"
    print(f"  stop brakings reporting the law's terms: {int(pooled[stops].sum())} of {int(stops.sum())} = "
          f"{100 * share:.0f} % (bar {100 * BAR:.0f} %) {verdict}; {per_app:.3f} s/application "
          f"({per_app * len(apps):.1f} s for the procedure)")
    print(f"  each stop braking alone (per-application selection): {int(own[stops].sum())} of {int(stops.sum())} = "
          f"{100 * own[stops].mean():.0f} %")
    if robust:
        robustness(apps, truth, law, found.settings, pools, repeats, seed)
    return share >= BAR


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model-error", choices=["both", "on", "off"], default="both")
    ap.add_argument("--pools", default="30,100", help="sizes of the random pools (comma separated; '' for none)")
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    pools = [int(p) for p in args.pools.split(",") if p.strip()]
    settings = {"both": (True, False), "on": (True,), "off": (False,)}[args.model_error]
    with tempfile.TemporaryDirectory() as tmp:
        passed = [run(args.seed, me, pools, args.repeats, Path(tmp)) for me in settings]
    print("discovery:", "PASS" if all(passed) else "FAIL")


if __name__ == "__main__":
    main()
