"""The errors-in-variables bias of equation-error fits: exact expectation against the Monte
Carlo reference, in one run.

Every fit is made three times with the bias computed by
:func:`modelgen.identify.noise.regressor_noise_bias` (exact, from the band of the smoothers'
noise covariance) and by the kept reference
:func:`~modelgen.identify.noise.regressor_noise_bias_sampled` with 4 draws (the previous
default, seed 0 in every fit) and with ``--draws`` draws (default 64, a seed per fit; it
converges to the exact value as ``1/sqrt(draws)``). Two procedures:

* ``stops``: the Ostermeyer law's own stop brakings of ``benchmarks/bench_stop_calibration.py``
  (seeds x 4 stops of 60 s, speeds 3-8, gamma / 4), where the check rejects alpha, beta, gamma;
* ``default``: the built-in synthetic procedure (``--applications`` of its 461).

Per procedure it prints the fits whose rejected parameters differ between the variants,
the largest and the median difference of ``eiv_bias_<p>`` (standard errors) from the exact
value, and the time spent in the bias function per fit (median over ``--repeat`` passes of
the fits, each variant timed in the same pass), with the ratio reference / exact and the
load average at the start and the end.

    python benchmarks/bench_eiv_bias.py [--seeds 10] [--applications 461] [--draws 64] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from modelgen.identify import equation_error, noise  # noqa: E402
from timing import load_average  # noqa: E402
from modelgen.identify.fit import fit_application, prepare  # noqa: E402


def _variants(draws: int) -> dict:
    exact = noise.regressor_noise_bias

    def sampled(k, fresh):
        count = [0]

        def bias(*args, slopes=None):
            count[0] += 1
            seed = count[0] if fresh else 0
            return noise.regressor_noise_bias_sampled(*args, draws=k, slopes=slopes, seed=seed)
        return bias

    # the previous default: 4 draws of seed 0 in every fit (so one realisation of its error for
    # fits of one length); the many-draw estimate with a seed per fit (independent realisations)
    return {"exact": exact, "MC 4": sampled(4, False), f"MC {draws}": sampled(draws, True)}


def _stop_apps(seeds: int):
    import modelgen
    from bench_stop_calibration import stop_kwargs
    from lawdata import law_procedure

    model = modelgen.load_model("hoffmann_ostermeyer")
    apps = []
    for seed in range(seeds):
        got, _ = law_procedure("hoffmann_ostermeyer", "stop", seed=seed, **stop_kwargs(model))
        apps += got
    return prepare(model.law), apps


def _default_apps(n: int):
    from modelgen.data import default_procedure, open_procedure
    from modelgen.uq.tasks import prepared_law
    from modelgen.workspace import Workspace

    ws = Workspace(("hoffmann_ostermeyer",))
    law = prepared_law(ws, ws.model("hoffmann_ostermeyer"))
    return law, list(open_procedure(default_procedure()).applications())[:n]


def _rejected(fit) -> frozenset:
    """The parameters the errors-in-variables check rejected (named in its reason)."""
    for part in fit.reason.split("; "):
        if "errors in variables" in part:
            return frozenset(part.split(" rejected:")[0].split(", "))
    return frozenset()


def compare(label: str, law, apps, draws: int, repeat: int) -> list[str]:
    variants = _variants(draws)
    spent = {k: [] for k in variants}
    fits = {}
    original = equation_error.regressor_noise_bias
    try:
        for _ in range(repeat):
            for name, fn in variants.items():
                clock = [0.0]

                def timed(*args, fn=fn, clock=clock, **kwargs):
                    t0 = time.perf_counter()
                    out = fn(*args, **kwargs)
                    clock[0] += time.perf_counter() - t0
                    return out

                equation_error.regressor_noise_bias = timed
                fits[name] = [fit_application(a, law) for a in apps]
                spent[name].append(clock[0] / len(apps))
    finally:
        equation_error.regressor_noise_bias = original
    params = list(fits["exact"][0].params)
    eiv = {k: np.array([[f.diagnostics.get(f"eiv_bias_{p}", np.nan) for p in params] for f in v])
           for k, v in fits.items()}
    rejected = {k: [_rejected(f) for f in v] for k, v in fits.items()}
    lines = [f"{label}: {len(apps)} fits; rejected by the check (exact): "
             + (", ".join(f"{p} {sum(p in r for r in rejected['exact'])}" for p in params
                          if any(p in r for r in rejected["exact"])) or "none")]
    t_exact = statistics.median(spent["exact"])
    for name in variants:
        if name == "exact":
            lines.append(f"  exact      bias {1e3 * t_exact:7.3f} ms per fit")
            continue
        differ = sum(a != b for a, b in zip(rejected[name], rejected["exact"]))
        d = np.abs(eiv[name] - eiv["exact"])
        t = statistics.median(spent[name])
        lines.append(f"  {name:10s} bias {1e3 * t:7.3f} ms per fit ({t / t_exact:5.1f} x exact); fits whose "
                     f"rejections differ: {differ}; |eiv_bias - exact| (se) max {np.nanmax(d):.3f}, "
                     f"median {np.nanmedian(d):.4f}")
    worst = np.nanmax(np.abs(eiv["exact"]), axis=0)
    lines.append("  largest |eiv_bias| (exact), se: " + ", ".join(f"{p} {w:.2f}" for p, w in zip(params, worst)))
    return lines


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--applications", type=int, default=461)
    ap.add_argument("--draws", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--procedures", default="stops,default")
    args = ap.parse_args(argv)
    print(f"load average at the start: {load_average()}")
    for which in args.procedures.split(","):
        law, apps = _stop_apps(args.seeds) if which == "stops" else _default_apps(args.applications)
        print("\n".join(compare(which, law, apps, args.draws, args.repeat)), flush=True)
    print(f"load average at the end: {load_average()}")


if __name__ == "__main__":
    main()
