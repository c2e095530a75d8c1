"""Discovery with negative controls: on procedures generated with four truths, does
``discover_procedure`` (what ``modelgen fit --discover`` runs) report the truth's structure,
with thresholds chosen on development seeds and the table reported on held-out seeds?

Truths (per seed a procedure of ``--applications`` applications, ``modelgen.data.synthesize``,
realistic rig artefacts, default sensor noise, the model-error process on):

* ``ostermeyer``: the built-in procedure (Ostermeyer law, AK-Master-type schedule); right
  answer: the coefficient's rate ``mu' ~ mu + T_p + mu*r`` (the law's terms);
* ``stribeck``: ``models/stribeck.toml --scatter 0.1`` on the ``stops`` schedule (stop
  brakings from 1-8 m/s to a tenth of it, which traverse the speeds of the fall); right
  answer: ``mu ~ 1 + exp(-(v_r/v_c))`` (the shipped law's form, exponent 1; ``v_c`` the
  library's characteristic speed, ``v_r`` the model's speed input);
* ``ratestate``: ``models/ratestate.toml --scatter 0.1`` on the ``velocity_steps`` schedule
  (theta carried over between applications and healed in the pauses); right answer:
  ``mu ~ 1 + log(v_r) + log(theta)`` with the ageing law;
* ``control``: ``benchmarks/laws/control_hump.toml --scatter 0.1`` on ``stops`` (a
  friction peak at one speed: no candidate of either library has its structure); right
  answer: "outside the library".

Discovery is blind: every procedure is discovered with the model ``hoffmann_ostermeyer``
(inputs F_n, v_r; measured states mu, T_p), its shipped rate-library settings (consistency
3, tolerance 10 %, chosen earlier on the built-in procedure's seeds 0 and 7) and the
coefficient library (``modelgen.identify.coefficient_library``) when no rate of the
coefficient is consistent across the pool.

Thresholds of the coefficient library (sign agreement, largest unexplained share, largest
quartile ratio of the scanned parameter; the size rule's tolerance stays the rate
library's 10 %) are chosen on the development seeds (``--dev-seeds``) from a grid: the setting
whose worst truth has the most right answers, then the most in all, then the nearest to
the shipped defaults. The table is then reported on the held-out seeds (``--seeds``) with
those thresholds, and with the shipped defaults. Per truth: the pooled outcome (one per
procedure) and the per-application rate (the share of the pooled applications whose own
selection, alone, is the truth's structure; for the control, that says "outside").

The per-procedure scans are kept (``--store DIR``) so that thresholds are re-chosen without
re-running discovery. Usage (from the repository root)::

    nice python benchmarks/bench_discovery_controls.py [--dev-seeds 0-9] [--seeds 100-109]
        [--applications 40] [--truths ostermeyer,stribeck,ratestate,control] [--jobs 2] [--store DIR]
"""

from __future__ import annotations

import argparse
import functools
import itertools
import os
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MODEL = "hoffmann_ostermeyer"
#: the size rule's tolerance, shared with the rate library (not tuned here)
TOLERANCE = 0.1
HERE = Path(__file__).resolve().parent
TRUTHS = {"ostermeyer": {},
          "stribeck": {"law": ("models", "stribeck.toml"), "schedule": "stops"},
          "ratestate": {"law": ("models", "ratestate.toml"), "schedule": "velocity_steps"},
          "control": {"law": ("benchmarks", "control_hump.toml"), "schedule": "stops"}}
GRID = {"sign_agreement": (0.7, 0.8, 0.9, 0.95), "max_unexplained": (0.02, 0.05, 0.1, 0.2),
        "max_spread": (1.5, 2.0, 3.0, 1e9)}


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def _law_path(spec) -> str:
    import modelgen

    where, name = spec["law"]
    return str(Path(modelgen.__file__).parent / "models" / name) if where == "models" else str(HERE / "laws" / name)


@functools.cache
def speed_name() -> str:
    """The name of the discovering model's speed input (the coefficient library's terms use it)."""
    from modelgen import load_model
    from modelgen.identify.discovery import _speed_input, prepare_discovery

    return _speed_input(prepare_discovery(load_model(MODEL).law).prepared)


def right_answer(truth: str) -> tuple[str, list | None]:
    """(kind, terms) of the truth's structure as discovery reports it."""
    from modelgen import load_model
    from modelgen.identify import coefficient_library as cl
    from modelgen.identify.discovery import prepare_discovery
    from modelgen.symbolic import spec as _spec

    if truth == "ostermeyer":
        return "rate", sorted(prepare_discovery(load_model(MODEL).law).expected["mu"])
    if truth == "control":
        return "outside", None
    from modelgen.symbolic.derive import friction_law

    law, _ = friction_law(_spec.read_law(_law_path(TRUTHS[truth])))
    return "coefficient", cl.expected_terms(law, speed_name())


def record_path(task) -> Path:
    """Where the record of ``task`` = (truth, seed, applications, store) is kept."""
    truth, seed, n_apps, store = task
    return Path(store) / f"{truth}_{seed}_{n_apps}.pkl"


def one(task) -> dict:
    """Generate one procedure, discover it; the record keeps what re-selection needs."""
    truth, seed, n_apps, store = task
    target = record_path(task)
    if target.exists():
        with open(target, "rb") as fh:
            return pickle.load(fh)
    from modelgen import load_model
    from modelgen.data import open_procedure, synthesize
    from modelgen.identify.discovery import discover_procedure

    spec = TRUTHS[truth]
    kwargs = {"law": _law_path(spec), "scatter": 0.1, "schedule": spec["schedule"]} if spec else {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{truth}_{seed}.parquet"
        synthesize(path, n_applications=n_apps, seed=seed, artefacts="realistic", **kwargs)
        t0 = time.perf_counter()
        found = discover_procedure(open_procedure(path), load_model(MODEL).law)
        seconds = time.perf_counter() - t0
    rate = found.rate_law()
    expected = set(found.expected["mu"])
    pooled = [d for d in found.applications if d.in_pool]
    record = {"truth": truth, "seed": seed, "n": len(found.applications), "seconds": seconds,
              "rate": sorted(rate) if rate is not None else None, "rate_any": found.found("mu"),
              "rate_pool": found.structure["mu"].n_applications if "mu" in found.structure else 0,
              "rate_own": [set(d.own_terms.get("mu", ())) == expected for d in pooled],
              "scans": getattr(found, "coefficient_scans", None), "shipped": found.discovered()}
    with open(target, "wb") as fh:
        pickle.dump(record, fh)
    return record


def outcome(record: dict, thresholds: dict, n_bootstrap: int = 0) -> tuple[tuple, list, float]:
    """((kind, terms), per-application own results, bootstrap frequency) under ``thresholds``."""
    from modelgen.identify import coefficient_library as cl

    if record["rate"] is not None:
        return ("rate", record["rate"]), [("rate", ["mu", "T_p", "mu*r"] if ok else None)
                                          for ok in record["rate_own"]], float("nan")
    scans = [s for s in (record["scans"] or []) if s.variation >= 0.2]
    if len(scans) < 5:
        return ("outside", None), [], float("nan")
    st = cl.select(scans, thresholds["sign_agreement"], TOLERANCE, thresholds["max_unexplained"], n_bootstrap,
                   speed=speed_name(), max_spread=thresholds["max_spread"])
    own = []
    for s in scans:
        terms, _ = cl.own_selection(s, TOLERANCE, thresholds["max_unexplained"], speed_name())
        own.append(("coefficient", terms) if terms is not None else ("outside", None))
    return (("coefficient", list(st.terms)) if st.found else ("outside", None)), own, st.frequency


def _same(a: tuple, b: tuple) -> bool:
    return a[0] == b[0] and (a[1] is None and b[1] is None or a[1] is not None and b[1] is not None
                             and set(a[1]) == set(b[1]))


def score(records, thresholds, answers) -> dict:
    """Per truth: (right pooled outcomes, procedures, right own selections, pooled applications)."""
    out = {}
    for r in records:
        got, own, _ = outcome(r, thresholds)
        right = answers[r["truth"]]
        if right[0] == "rate":
            own_right = sum(o[1] is not None for o in own)
        else:
            own_right = sum(_same(o, right) for o in own)
        a = out.setdefault(r["truth"], [0, 0, 0, 0])
        a[0] += _same(got, right)
        a[1] += 1
        a[2] += own_right
        a[3] += len(own)
    return out


def choose(records, answers, shipped: dict) -> dict:
    best, key, keys = None, None, []
    for values in itertools.product(*GRID.values()):
        th = dict(zip(GRID, values))
        s = score(records, th, answers)
        rates = [a[0] / a[1] for a in s.values()]
        distance = sum(abs(np.log(th[k] / shipped[k])) for k in GRID)
        k = (min(rates), sum(rates), -distance)
        keys.append((k[:2], th, {t: a[0] for t, a in s.items()}))
        if key is None or k > key:
            best, key = th, k
    ties = sum(k[0] == key[:2] for k in keys)
    worst = min(keys, key=lambda k: k[0])
    print(f"grid of {len(keys)} settings on the development seeds: {ties} reach the best (worst truth "
          f"{100 * key[0]:.0f} %); the worst setting {worst[1]} gives right answers {worst[2]}")
    return best


def table(records, thresholds, answers, title) -> None:
    print(f"\n{title}: sign agreement >= {thresholds['sign_agreement']:g}, unexplained <= "
          f"{thresholds['max_unexplained']:g}, scanned-parameter quartile ratio <= {thresholds['max_spread']:g} "
          f"(tolerance {TOLERANCE:g})")
    print("| truth | seed | reported structure | right | bootstrap frequency | own selection right | s |")
    print("|---|---|---|---|---|---|---|")
    for r in records:
        got, own, freq = outcome(r, thresholds, n_bootstrap=50)
        right = answers[r["truth"]]
        own_right = sum((o[1] is not None) if right[0] == "rate" else _same(o, right) for o in own)
        text = f"{got[0]}: {' + '.join(got[1])}" if got[1] else got[0]
        freq_text = f"{freq:.2f}" if np.isfinite(freq) else "–"
        print(f"| {r['truth']} | {r['seed']} | {text} | {'yes' if _same(got, right) else 'NO'} | {freq_text} | "
              f"{own_right} of {len(own)} | {r['seconds']:.0f} |")
    s = score(records, thresholds, answers)
    print("\n| truth | right structure, pooled (seeds) | per application (own selection) |")
    print("|---|---|---|")
    total = [0, 0, 0, 0]
    for truth, a in s.items():
        print(f"| {truth} | {a[0]} of {a[1]} ({100 * a[0] / a[1]:.0f} %) | {a[2]} of {a[3]} "
              f"({100 * a[2] / max(a[3], 1):.1f} %) |")
        total = [x + y for x, y in zip(total, a)]
    print(f"| all | {total[0]} of {total[1]} ({100 * total[0] / total[1]:.0f} %) | {total[2]} of {total[3]} "
          f"({100 * total[2] / max(total[3], 1):.1f} %) |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dev-seeds", default="0-9")
    parser.add_argument("--seeds", default="100-109")
    parser.add_argument("--applications", type=int, default=40)
    parser.add_argument("--truths", default=",".join(TRUTHS))
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--store", default=None, help="folder for the per-procedure records (default: temporary)")
    parser.add_argument("--cached", action="store_true",
                        help="report from the records in --store only (procedures without one are left out, and said)")
    args = parser.parse_args()
    from modelgen.identify.discovery import DiscoveryOptions

    truths = [t.strip() for t in args.truths.split(",") if t.strip()]
    answers = {t: right_answer(t) for t in truths}
    shipped = {k: getattr(DiscoveryOptions(), k) for k in GRID}
    store = args.store or tempfile.mkdtemp(prefix="bench_discovery_controls_")
    os.makedirs(store, exist_ok=True)
    dev = [(t, s, args.applications, store) for t in truths for s in _seeds(args.dev_seeds)]
    test = [(t, s, args.applications, store) for t in truths for s in _seeds(args.seeds)]
    print(f"records in {store}; load average {os.getloadavg()[0]:.1f}", flush=True)
    if args.cached:
        missing = [t for t in dev + test if not record_path(t).exists()]
        if missing:
            print(f"left out (no record): {', '.join(f'{t[0]} {t[1]}' for t in missing)}")
        dev = [t for t in dev if t not in missing]
        test = [t for t in test if t not in missing]
    tasks = sorted(dev + test, key=lambda t: (t in test, t[1], truths.index(t[0])))   # dev first, seeds interleaved
    if args.jobs > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(args.jobs) as pool:
            done = dict(zip(tasks, pool.map(one, tasks, chunksize=1)))
    else:
        done = {t: one(t) for t in tasks}
    dev_records, test_records = [done[t] for t in dev], [done[t] for t in test]
    for t in truths:
        print(f"right answer for {t}: {answers[t][0]}" + (f" {' + '.join(answers[t][1])}" if answers[t][1] else ""))
    chosen = choose(dev_records, answers, shipped) if dev_records else shipped
    print(f"\nthresholds chosen on the development seeds {args.dev_seeds}: {chosen} (shipped: {shipped})")
    if dev_records:
        table(dev_records, chosen, answers, f"development seeds {args.dev_seeds}")
    table(test_records, chosen, answers, f"HELD-OUT seeds {args.seeds}, thresholds from the development seeds")
    if chosen != shipped:
        table(test_records, shipped, answers, f"held-out seeds {args.seeds}, shipped thresholds")
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
