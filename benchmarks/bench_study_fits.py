"""CPU time of the default study's identification stage (every application, every default
model, the chunks of ``fit_chunk`` run in this process) and a digest of its records, so a
change to the fits can be checked for the same numbers and timed on a loaded machine.

CPU time (user + sys of this process) is measured, not wall time: per process the least of
``--passes`` passes over the same applications (read once; the least is the pass the other
work on the machine disturbed least), and the median of ``--repeat`` such processes. ``--baseline REF`` also runs
this script on the package of git revision ``REF`` (extracted to a temporary folder, run
in a child process, passes alternated with this tree's), prints both medians and their
ratio, and whether the two digests agree (they must: the changes keep every number).

Usage (from the repository root)::

    python benchmarks/bench_study_fits.py [--repeat 3] [--passes 2] [--baseline main] [--profile]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np


def _digest(records) -> str:
    h = hashlib.sha256()
    for rec in records:
        h.update(f"{rec.model}|{rec.application}|{rec.status}|{rec.reason}|{rec.strategy}".encode())
        for part in (rec.params, rec.coulomb, rec.adequacy, rec.likelihood or {}):
            h.update(repr(sorted(part.items())).encode())
        h.update(repr(sorted((k, tuple(map(float, v))) for k, v in rec.bands.items())).encode())
        for arr in (rec.grid_params, rec.covariance):
            if arr is not None:
                h.update(np.ascontiguousarray(arr).tobytes())
        if rec.trace:
            for k in sorted(rec.trace):
                h.update(np.ascontiguousarray(rec.trace[k]).tobytes())
    return h.hexdigest()[:16]


def _workload():
    from modelgen.data import default_procedure, open_procedure
    from modelgen.runtime.executor import chunks
    from modelgen.uq.study import DEFAULT_MODELS, StudyOptions, _with_shared_values
    from modelgen.uq.tasks import fit_chunk, prepared_law
    from modelgen.workspace import Workspace

    options = StudyOptions()
    workspace = Workspace(DEFAULT_MODELS)
    models = {n: workspace.model(n) for n in DEFAULT_MODELS}
    apps = list(open_procedure(default_procedure()).applications())
    laws = {n: _with_shared_values(prepared_law(workspace, m), apps, options) for n, m in models.items()}
    tasks = [(laws, part, tuple(options.alphas), options.fit_options) for part in chunks(apps, options.chunk_size)]

    def run():
        return [rec for task in tasks for rec in fit_chunk(task)]

    return run, len(apps) * len(laws)


def _cpu(fn):
    t = os.times()
    out = fn()
    u = os.times()
    return (u.user - t.user) + (u.system - t.system), out


def _child(passes: int, profile: bool) -> None:
    """One JSON line: the CPU seconds of each pass and the digest."""
    run, n = _workload()
    run()                     # warm: compiled kernels, caches of the laws
    if profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        run()
        pr.disable()
        pstats.Stats(pr, stream=sys.stderr).sort_stats("cumulative").print_stats(45)
    from modelgen.identify import library

    plain, count = library.monomials, [0]

    def counted(*args):
        count[0] += 1
        return plain(*args)

    library.monomials = counted      # the library matrices computed (Library.evaluate)
    run()
    library.monomials = plain
    times, digest = [], None
    for _ in range(passes):
        cpu, records = _cpu(run)
        times.append(cpu)
        digest = _digest(records)
    import modelgen

    print(json.dumps({"cpu": times, "digest": digest, "fits": n, "evaluations": count[0],
                      "package": str(Path(modelgen.__file__).parent)}))


def _run_child(root: Path, passes: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", str(passes)],
                         cwd=root, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _extract(ref: str, folder: Path) -> Path:
    repo = Path(__file__).resolve().parents[1]
    archive = folder / "ref.tar"
    subprocess.run(["git", "-C", str(repo), "archive", "-o", str(archive), ref, "modelgen"], check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(folder, filter="data")
    return folder


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="processes per tree (median reported)")
    parser.add_argument("--passes", type=int, default=2, help="passes per process (the least counts)")
    parser.add_argument("--baseline", default=None, help="git revision to time against (same workload)")
    parser.add_argument("--profile", action="store_true", help="cProfile one pass (stderr)")
    parser.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _child(args.child, args.profile)
        return 0
    from timing import load_average

    print(f"load average at start: {load_average()}")
    here = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        base_root = _extract(args.baseline, Path(tmp)) if args.baseline else None
        mine, base = [], []
        for _ in range(args.repeat):       # alternated, so both see the same load
            r = _run_child(here, args.passes)
            mine.append(min(r["cpu"]))
            if base_root is not None:
                b = _run_child(base_root, args.passes)
                base.append(min(b["cpu"]))
    t = time.strftime("%H:%M:%S")
    print(f"{r['fits']} fits, this tree: CPU {np.median(mine):.2f} s (median of {len(mine)} processes: "
          + ", ".join(f"{x:.2f}" for x in mine)
          + f"), digest {r['digest']}, {r['evaluations']} library matrices per pass  [{t}]")
    if base:
        ratio = np.median(mine) / np.median(base)
        print(f"baseline {args.baseline}: CPU {np.median(base):.2f} s (" + ", ".join(f"{x:.2f}" for x in base)
              + f"), digest {b['digest']}, {b['evaluations']} library matrices ({b['package']}); "
              + f"ratio this/baseline {ratio:.3f}; "
              + ("same records" if b["digest"] == r["digest"] else "RECORDS DIFFER"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
