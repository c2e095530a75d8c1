"""CPU time of the admissibility check's steady states (the fitted law's steady coefficient
at the ~20 input points each application visited) for the default procedure's Ostermeyer
fits: every group of applications solved together (:func:`modelgen.identify.fit._steady_checks`
over a fit task's group, one Newton iteration over all their points) against each
application alone (the same function on a group of one, as before), and whether the two
give the same numbers (they must, to the last bit).

CPU time (``time.process_time``), the least of ``--passes`` passes per repeat and the
median of ``--repeat`` repeats, the two ways alternated so both see the same load; the load
average is printed at the start. Usage (from the repository root)::

    python benchmarks/bench_admissible.py [--applications 128] [--repeat 5] [--passes 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def _fits(n_apps: int):
    """Groups of ``(estimator, signals)`` of the Ostermeyer law's ok fits (up to its check)."""
    from modelgen.data import default_procedure, open_procedure
    from modelgen.identify import fit
    from modelgen.identify.base import FitOptions
    from modelgen.uq.study import DEFAULT_MODELS
    from modelgen.uq.tasks import prepared_law
    from modelgen.workspace import Workspace

    name = next(n for n in DEFAULT_MODELS if "ostermeyer" in n)
    law = prepared_law(Workspace([name]), Workspace([name]).model(name))
    opts = FitOptions.coerce(None)
    apps = [a for _, a in zip(range(n_apps), open_procedure(default_procedure()).applications())]
    groups = []
    for pairs in fit._groups(apps, opts.average_step):
        ests = [(fit._fitted(app, law, opts, signals), signals) for app, signals in pairs]
        groups.append([(e, s) for e, s in ests if e.status_ == "ok"])
    return law, groups


def _cpu(fn):
    t = time.process_time()
    out = fn()
    return time.process_time() - t, out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--applications", type=int, default=128, help="applications of the default procedure")
    parser.add_argument("--repeat", type=int, default=5, help="repeats (median reported)")
    parser.add_argument("--passes", type=int, default=3, help="passes per repeat (the least counts)")
    args = parser.parse_args()
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from timing import load_average

    from modelgen.identify import fit

    print(f"load average at start: {load_average()}")
    law, groups = _fits(args.applications)
    n = sum(len(g) for g in groups)

    def together():
        return [c for g in groups for c in fit._steady_checks(law, g)]

    def alone():
        out = []
        for g in groups:
            for est, signals in g:
                check = fit._check_of(law, signals)
                check.steady = _solve(law, check, est)
                out.append(check)
        return out

    a, b = together(), alone()
    same = all(np.array_equal(x.steady, y.steady, equal_nan=True) for x, y in zip(a, b))
    times = {"together": [], "alone": []}
    for _ in range(args.repeat):
        for key, fn in (("together", together), ("alone", alone)):
            times[key].append(min(_cpu(fn)[0] for _ in range(args.passes)))
    t, s = np.median(times["together"]), np.median(times["alone"])
    print(f"{n} ok fits in {len(groups)} groups: together CPU {t * 1e3:.1f} ms "
          f"({', '.join(f'{x * 1e3:.1f}' for x in times['together'])}), alone {s * 1e3:.1f} ms "
          f"({', '.join(f'{x * 1e3:.1f}' for x in times['alone'])}); ratio together/alone {t / s:.3f}; "
          f"per fit {t / n * 1e3:.2f} ms against {s / n * 1e3:.2f} ms; "
          + ("same steady coefficients" if same else "STEADY COEFFICIENTS DIFFER"))
    return 0


def _solve(law, check, est):
    """One fit's steady coefficients alone (what its check computes without a batch)."""
    from modelgen.identify import admissible

    points = admissible.steady_points(check.visited)
    return None if points is None else admissible.steady_coefficients(law.law, est.params_, points, check.hint)


if __name__ == "__main__":
    sys.exit(main())
