"""Wall time, CPU time and peak memory of the default study, per stage, against a baseline.

Runs ``modelgen run`` in fresh processes:

* cold: an empty cache (``MODELGEN_CACHE_DIR``), so the synthetic procedure, the symbolic
  derivation, the compiled evaluators and the procedure's validated index are all rebuilt;
* warm: the same cache again (what a user sees from the second run on).

Each is run ``--repeat`` times (default 3) and the medians are printed: per stage the wall
time and the main process's CPU time (summary.json ``provenance.timings`` and
``cpu_timings``), the whole process's wall time, its CPU time (worker processes included)
and the peak resident size of its largest process. The load average is printed at the
start and the end: on a busy machine the wall time measures the other programs too, the
CPU time much less so. The runs write bytecode caches, as on a user's machine (the
environment's PYTHONDONTWRITEBYTECODE is dropped for them): the first cold run writes
them, so the warm runs measure what a user's second run does.

``--baseline-python PY``: the same runs with another installation of modelgen (e.g. a
virtual environment holding the previous implementation), interleaved with the current one
so both see the same load; the ratios baseline / current are printed per row.
``--baseline-rev REV``: the baseline is git revision REV of this repository (``git archive``
into a temporary folder, run by this interpreter with that folder first on ``PYTHONPATH``:
the same packages, that revision's code), interleaved the same way.
``--warm-only``: no cold runs; the warm runs use ``MODELGEN_CACHE_DIR`` (or the user cache) as
it is, the baseline the same cache (its content is keyed by what it holds), after one untimed
run of each implementation (an exported revision's first run writes its bytecode caches).
``--workers N``: every run with ``--workers N`` (local worker processes).
``--scale K``: also one warm run on a procedure of K x 461 applications (peak memory).
``--fit``: also ``modelgen fit`` (the Ostermeyer law on the 461 applications, warm cache),
``--repeat`` times per implementation (target 5 s).

Targets (issue 21, a quiet 2-core machine): warm <= 5 s, cold <= 12 s; ``data`` (warm)
<= 0.3 s, ``identification`` <= 2.5 s, ``report`` <= 1 s; peak memory <= 500 MB, 5 x
applications <= 1 GB. Usage::

    python benchmarks/bench_run.py [--repeat 3] [--baseline-python /path/to/venv/bin/python] [--scale 5]
    python benchmarks/bench_run.py --warm-only --repeat 5 --baseline-rev main [--workers 2]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {"cold": 12.0, "warm": 5.0}
STAGE_TARGETS = {"data": 0.3, "identification": 2.5, "report": 1.0}   # warm runs
MEMORY_TARGET_MB = {"default": 500.0, "scaled": 1000.0}
FIT_TARGET = 5.0


#: ``--workers`` of every ``modelgen run`` (None: in-process, the command's default)
WORKERS: list = [None]
#: python -> the folder put first on ``PYTHONPATH`` for its runs (``--baseline-rev``)
SOURCES: dict = {}


def _env(**extra) -> dict:
    """The children's environment: this one, with bytecode caches written as on a user's
    machine (an environment that sets PYTHONDONTWRITEBYTECODE compiles every module from
    source on every run, 0.15-0.35 s of a warm run), and ``extra``."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return dict(env, **extra)


def run_once(python: str, cache: Path, out: Path, data: Path | None = None) -> dict:
    """One ``modelgen run`` in a child process: wall, CPU (with its workers), peak RSS, summary."""
    env = _env(MODELGEN_CACHE_DIR=str(cache), MPLBACKEND="Agg", **_source_path(python))
    cmd = [_python(python), "-m", "modelgen", "run", "--out", str(out), "--quiet"]
    if WORKERS[0]:
        cmd += ["--workers", str(WORKERS[0])]
    if data is not None:
        cmd += ["--data", str(data)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=tempfile.gettempdir())
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with status {os.waitstatus_to_exitcode(status)}")
    summary = json.loads((out / "summary.json").read_text())
    applications = hashlib.sha256((out / "applications.csv").read_bytes()).hexdigest()
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "rss_mb": usage.ru_maxrss / 1024.0,
            "summary": summary, "applications": applications}


def _python(python: str) -> str:
    """The interpreter of an implementation key (``--baseline-rev``: this one, another source)."""
    return python.split("@", 1)[0]


def _source_path(python: str) -> dict:
    """``{"PYTHONPATH": folder}`` for an implementation run from an exported revision, else {}."""
    folder = SOURCES.get(python)
    if folder is None:
        return {}
    rest = os.environ.get("PYTHONPATH")
    return {"PYTHONPATH": str(folder) + (os.pathsep + rest if rest else "")}


def export_revision(rev: str, into: Path) -> Path:
    """The tree of git revision ``rev`` of the repository this script is in, exported into
    ``into`` (``git archive``; the working tree and its branches untouched)."""
    repo = Path(__file__).resolve().parent.parent
    into.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", rev], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def fit_once(python: str, cache: Path, out: Path) -> dict:
    """One ``modelgen fit`` of the default procedure (warm cache): wall and CPU (children included)."""
    env = _env(MODELGEN_CACHE_DIR=str(cache), **_source_path(python))
    cmd = [_python(python), "-m", "modelgen", "fit", "--model", "hoffmann_ostermeyer", "--out", str(out), "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with status {os.waitstatus_to_exitcode(status)}")
    return {"wall": time.perf_counter() - t0, "cpu": usage.ru_utime + usage.ru_stime, "rss_mb": usage.ru_maxrss / 1024}


def _median(runs: list[dict], key) -> float:
    values = [key(r) for r in runs]
    values = [v for v in values if v == v]
    return statistics.median(values) if values else float("nan")


def _stage(kind: str, name: str):
    def get(run):
        return run["summary"]["provenance"].get(kind, {}).get(name, float("nan"))
    return get


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} ({os.cpu_count()} CPUs)"


BASE_COLUMNS = "; baseline wall, ratio baseline/current, baseline CPU, ratio"


def _table(label: str, runs: dict[str, list[dict]], base: dict[str, list[dict]] | None) -> None:
    """Median per stage (wall / CPU) for cold and warm, with the baseline and its ratio."""
    stages = list(dict.fromkeys(s for kind in runs.values() for r in kind
                                for s in r["summary"]["provenance"]["timings"]))
    print(f"\n{label}: medians of {', '.join(f'{len(v)} {k}' for k, v in runs.items())} runs "
          f"(wall s / main-process CPU s{BASE_COLUMNS if base else ''})")
    head = f"{'stage':<38}"
    for kind in runs:
        head += f"{kind + ' wall':>11}{kind + ' cpu':>10}"
        head += f"{'base wall':>12}{'ratio':>7}{'base cpu':>10}{'ratio':>7}" if base else ""
    print(head)

    def row(name, wall, cpu):
        line = f"{name:<38}"
        for kind, rs in runs.items():
            w, c = _median(rs, wall), _median(rs, cpu)
            line += f"{w:>11.2f}{c:>10.2f}"
            if base:
                b, bc = _median(base[kind], wall), _median(base[kind], cpu)
                line += (f"{b:>12.2f}{(b / w if w > 0 else float('nan')):>7.2f}"
                         f"{bc:>10.2f}{(bc / c if c > 0 else float('nan')):>7.2f}")
        print(line)

    for s in stages:
        row(s, _stage("timings", s), _stage("cpu_timings", s))
    row("process (wall; CPU incl. workers)", lambda r: r["wall"], lambda r: r["cpu"])
    row("peak RSS, largest process (MB)", lambda r: r["rss_mb"], lambda r: float("nan"))


def _verdicts(runs: dict, scaled: dict | None, scale: int) -> None:
    """Medians against the issue's targets, memory, the study's numbers (and whether they
    equal the baseline's)."""
    cur = runs["current"]
    for kind in [k for k in ("cold", "warm") if k in cur]:
        wall = _median(cur[kind], lambda r: r["wall"])
        cpu = _median(cur[kind], lambda r: r["cpu"])
        line = (f"{kind}: {wall:.1f} s wall ({cpu:.1f} s CPU), target {TARGETS[kind]:.0f} s, ratio "
                f"{wall / TARGETS[kind]:.2f} ({'meets' if wall <= TARGETS[kind] else 'misses'} the target)")
        if "baseline" in runs:
            b = _median(runs["baseline"][kind], lambda r: r["wall"])
            bc = _median(runs["baseline"][kind], lambda r: r["cpu"])
            line += f"; baseline {b:.1f} s wall ({bc:.1f} s CPU): {b / wall:.2f}x wall, {bc / cpu:.2f}x CPU"
        print(line)
    for stage, target in STAGE_TARGETS.items():
        w = _median(cur["warm"], _stage("timings", stage))
        c = _median(cur["warm"], _stage("cpu_timings", stage))
        print(f"warm {stage}: {w:.2f} s wall, {c:.2f} s CPU (main process), target {target:g} s "
              f"({'meets' if w <= target else 'misses'} by the wall time, "
              f"{'meets' if c <= target else 'misses'} by the CPU time)")
    rss = _median(cur["warm"], lambda r: r["rss_mb"])
    print(f"peak memory, default study: {rss:.0f} MB (largest process), target {MEMORY_TARGET_MB['default']:.0f} MB")
    if scaled is not None:
        print(f"peak memory, {scale} x applications "
              f"({scaled['summary']['data']['n_applications']}): {scaled['rss_mb']:.0f} MB, "
              f"{scaled['wall']:.1f} s wall, target {MEMORY_TARGET_MB['scaled']:.0f} MB")
    r = cur["warm"][-1]["summary"]["results"]
    for model, res in r.items():
        p = res["p_stable"]
        print(f"{model}: P(stable) {p['nominal']:.4f} [{p['min']:.4f}, {p['max']:.4f}], "
              f"{res['n_applications']} used, {res['n_failed']} excluded")
    every = [r for impl in runs.values() for kind in impl.values() for r in kind]
    results = {json.dumps(r["summary"]["results"], sort_keys=True) for r in every}
    tables = {r["applications"] for r in every}
    kinds = " and ".join(k for k in ("cold", "warm") if k in cur)
    print(f"results (summary.json 'results') and applications.csv identical over all {len(every)} runs "
          f"({kinds}{', both implementations' if 'baseline' in runs else ''}): "
          f"{len(results) == 1} and {len(tables) == 1}")


def _cold_runs(parser, args) -> int:
    """Number of cold runs: --cold, else --repeat; at least 1 (the warm runs use its cache)."""
    n_cold = args.repeat if args.cold is None else args.cold
    if n_cold < 1:
        parser.error("--cold: at least 1 (the warm runs use the first cold run's cache)")
    return n_cold


def _scaled_run(tmp: Path, cache: Path, scale: int) -> dict:
    """--scale K: synthesise K x 461 applications, run once cold (validates, caches), return the warm run."""
    data = tmp / f"procedure-x{scale}.parquet"
    env = _env(MODELGEN_CACHE_DIR=str(cache))
    subprocess.run([sys.executable, "-m", "modelgen", "data", "synth", "--out", str(data),
                    "--applications", str(461 * scale), "--artefacts", "none"],
                   env=env, check=True, stdout=subprocess.DEVNULL)
    run_once(sys.executable, cache, tmp / "scaled-cold", data)   # validates, caches
    return run_once(sys.executable, cache, tmp / "scaled-warm", data)


def _fit_line(fits: dict) -> str:
    """The line on `modelgen fit`'s median times against FIT_TARGET (and the baseline's, if timed)."""
    wall, cpu = _median(fits["current"], lambda r: r["wall"]), _median(fits["current"], lambda r: r["cpu"])
    line = (f"fit (461 applications, Ostermeyer law): {wall:.1f} s wall ({cpu:.1f} s CPU), target "
            f"{FIT_TARGET:g} s ({'meets' if wall <= FIT_TARGET else 'misses'} by the wall time)")
    if "baseline" in fits:
        b, bc = _median(fits["baseline"], lambda r: r["wall"]), _median(fits["baseline"], lambda r: r["cpu"])
        line += f"; baseline {b:.1f} s wall ({bc:.1f} s CPU): {b / wall:.2f}x wall, {bc / cpu:.2f}x CPU"
    return line


def _implementations(args, tmp: Path) -> dict:
    """name -> interpreter key of the implementations timed: ``current`` (this python and
    this tree) and the ``baseline`` of ``--baseline-python`` or ``--baseline-rev`` (exported
    into ``tmp``)."""
    impls = {"current": sys.executable}
    if args.baseline_python:
        impls["baseline"] = args.baseline_python
    elif args.baseline_rev:
        impls["baseline"] = f"{sys.executable}@{args.baseline_rev}"
        SOURCES[impls["baseline"]] = export_revision(args.baseline_rev, tmp / "baseline-src")
    return impls


def _caches(impls: dict, tmp: Path, n_cold: int, warm_only: bool) -> dict:
    """name -> the cache folders of its cold runs (the warm runs use the first); with
    ``warm_only`` the one cache of ``MODELGEN_CACHE_DIR`` (or the user cache) for all."""
    if warm_only:
        user = Path(os.environ.get("MODELGEN_CACHE_DIR") or Path.home() / ".cache" / "modelgen")
        return {name: [user] for name in impls}
    return {name: [tmp / f"cache-{name}-{k}" for k in range(n_cold)] for name in impls}


def _timed_runs(impls: dict, runs: dict, caches: dict, tmp: Path, n_cold: int, args) -> dict:
    """The cold, warm (and ``--fit``) runs of every implementation, interleaved so that all
    see the same load, appended to ``runs``; returns the fit timings per implementation."""
    for name, python in impls.items() if args.warm_only else ():   # untimed: bytecode caches written
        run_once(python, caches[name][0], tmp / f"{name}-prime")
    for k in range(n_cold):                    # cold runs, the implementations interleaved
        for name, python in impls.items():
            runs[name]["cold"].append(run_once(python, caches[name][k], tmp / f"{name}-cold{k}"))
    for k in range(args.repeat):               # warm runs on the first cold run's cache
        for name, python in impls.items():
            runs[name]["warm"].append(run_once(python, caches[name][0], tmp / f"{name}-warm{k}"))
    fits = {name: [] for name in impls}
    for k in range(args.repeat if args.fit else 0):
        for name, python in impls.items():
            fits[name].append(fit_once(python, caches[name][0], tmp / f"{name}-fit{k}"))
    return fits


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each kind (medians; default 3)")
    parser.add_argument("--cold", type=int, default=None, help="cold runs (default: --repeat)")
    parser.add_argument("--baseline-python", default=None, help="python of an installation of the previous version")
    parser.add_argument("--baseline-rev", default=None, metavar="REV",
                        help="the baseline is this git revision of the repository (run by this python)")
    parser.add_argument("--warm-only", action="store_true",
                        help="no cold runs: warm runs on MODELGEN_CACHE_DIR (or the user cache) as it is")
    parser.add_argument("--workers", type=int, default=None,
                        help="`modelgen run --workers N` (default: in-process, the command's default)")
    parser.add_argument("--scale", type=int, default=0, help="also a warm run on K x 461 applications (memory)")
    parser.add_argument("--fit", action="store_true", help="also time `modelgen fit` on the default procedure")
    args = parser.parse_args()
    WORKERS[0] = args.workers
    if args.baseline_python and args.baseline_rev:
        parser.error("give --baseline-python or --baseline-rev, not both")
    print(f"start: {_load()}", flush=True)
    n_cold = 0 if args.warm_only else _cold_runs(parser, args)
    with tempfile.TemporaryDirectory(prefix="modelgen-bench-") as tmp:
        tmp = Path(tmp)
        impls = _implementations(args, tmp)
        runs = {name: ({"warm": []} if args.warm_only else {"cold": [], "warm": []}) for name in impls}
        caches = _caches(impls, tmp, n_cold, args.warm_only)
        fits = _timed_runs(impls, runs, caches, tmp, n_cold, args)
        scaled = _scaled_run(tmp, caches["current"][0], args.scale) if args.scale > 1 else None
    print(f"end: {_load()}")
    _table("current", runs["current"], runs.get("baseline"))
    if "baseline" in runs:
        _table("baseline", runs["baseline"], None)
    _verdicts(runs, scaled, args.scale)
    if args.fit:
        print(_fit_line(fits))
    return 0


if __name__ == "__main__":
    sys.exit(main())
