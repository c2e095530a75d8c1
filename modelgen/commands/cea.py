"""``modelgen cea MODEL [--set NAME=VALUE ...] [--region RE_LO RE_HI IM_LO IM_HI] [--per-shift K] [--max-shifts N]
[--format table|csv|json]
[--workers N | --scheduler ADDRESS] [--batch B]``.

Complex eigenvalue analysis of a matrix model at one parameter set: every eigenvalue in
the region with its frequency, damping ratio, backward error, accuracy and verdict
(stable, marginal, flutter, divergence), the shifts used and the coverage. ``table``
(default) is for reading; ``csv`` and ``json`` carry every float at full precision
(``repr``: the shortest string that reads back to the same double). ``--workers`` /
``--scheduler``: the shifts of each round (``--batch``, default the number of workers) are
solved in parallel by local processes or a Dask cluster's workers (a default batch is at most
``CEA_MAX_BATCH``, the option's maximum, however many workers a cluster has).
"""

from __future__ import annotations

import json
import math

import click

from ..fe.stability import verdict

from ..errors import UserError
from ..runtime.jsonsafe import json_safe
from .options import CEA_MAX_BATCH, CEA_MAX_SHIFTS, CEA_PER_SHIFT, max_workers, parse_assignments, workers_type
from ..runtime.wording import count

FORMATS = ("table", "csv", "json")


def default_batch(workers) -> int:
    """``--batch`` when not given: the executor's worker count (a Dask cluster's may be any
    number), within the option's range 1..``CEA_MAX_BATCH``."""
    return min(max(int(workers or 1), 1), CEA_MAX_BATCH)
COLUMNS = ("re", "im", "frequency_hz", "damping_ratio", "backward_error", "tolerance", "verdict")


@click.command("cea")
@click.argument("model")
@click.option("--set", "assignments", multiple=True, metavar="NAME=VALUE", help="Parameter value (repeatable).")
@click.option("--region", nargs=4, type=float, default=None, metavar="RE_LO RE_HI IM_LO IM_HI",
              help="Region of the complex plane (1/s, rad/s); default: the model file's [analysis] region.")
@click.option("--per-shift", type=CEA_PER_SHIFT, default=24, show_default=True,
              help="Eigenvalues requested per shift (k); raise it for a region crowded with eigenvalues.")
@click.option("--max-shifts", type=CEA_MAX_SHIFTS, default=40, show_default=True,
              help="Shift budget (factorizations) before the cover is declared incomplete.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="table", show_default=True,
              help="table: for reading; csv, json: every float at full precision.")
@click.option("--workers", type=workers_type(), default=None,
              help=f"Local processes solving the shifts of a round in parallel (1..{max_workers()}: the usable "
                   "CPUs).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="A Dask scheduler (tcp://host:port) whose workers solve the shifts of a round.")
@click.option("--batch", type=click.IntRange(min=1, max=CEA_MAX_BATCH), default=None,
              help=f"Shifts placed per round (1..{CEA_MAX_BATCH}; default: the number of workers, at most "
                   f"{CEA_MAX_BATCH}; the eigenvalues depend on it, not on where the shifts run).")
def command(model, assignments, region, per_shift, max_shifts, fmt, workers, scheduler, batch):
    """Eigenvalues of the matrix model MODEL (a .toml path) in a region of the complex plane."""
    from ..model import load_model

    from ..fe.model import is_matrix_model

    loaded = load_model(model)
    if not is_matrix_model(loaded):
        raise UserError("cea analyses matrix models (mechanics kind = \"matrices\"); use the Python API "
                        "for symbolic models", source=model)
    from ..fe.cea import CROWDED_BAND, CEAOptions
    from ..fe.evaluator import resolve_region
    from ..fe.stability import classify

    from ..runtime.executor import make_executor

    params = parse_assignments(assignments)
    from ..identify.admissible import refuse_given

    refuse_given(loaded.law, params, "--set")
    with make_executor(workers, scheduler) as executor:
        options = CEAOptions(per_shift=per_shift, max_shifts=max_shifts, max_per_shift=max(200, per_shift),
                             batch=batch or default_batch(executor.workers))
        evaluator = loaded.evaluator("sparse", options)
        result = evaluator.solve(params, region, executor=executor)[0]
    if result.method == "invalid":
        raise UserError(f"invalid parameter set: {result.reason}", source=model)
    kinds = classify(result.eigenvalues, result.tolerances)
    rows = [_row(lam, eta, tol, kind) for lam, eta, tol, kind in
            zip(result.eigenvalues, result.residuals, result.tolerances, kinds)]
    used = resolve_region(region, evaluator.region)
    overall = _overall(result, used)
    counts = {kind: int(sum(k == kind for k in kinds)) for kind in ("stable", "marginal", "flutter", "divergence")}
    if fmt == "json":
        click.echo(json.dumps(json_safe({"model": loaded.name, "verdict": overall, "complete": bool(result.complete),
                                       "coverage": result.coverage, "reason": result.reason, "method": result.method,
                                       "factorizations": result.factorizations, "solves": result.solves,
                                       "seconds": result.seconds, "counts": counts,
                                       "eigenvalues": rows}), allow_nan=False))
    elif fmt == "csv":
        click.echo(",".join(COLUMNS))
        for row in rows:
            click.echo(",".join(_text(row[key]) for key in COLUMNS))
    else:
        _table(loaded.name, result, used, rows, counts,
               overall)
    _decoupled_note(loaded.system, evaluator, params)
    if result.complete and result.eigenvalues.size == 0:
        click.echo("the region holds no eigenvalue, which says nothing of the model's stability: widen the region "
                   "(a band without modes, or matrices in other units than the region's 1/s and rad/s)", err=True)
        raise click.exceptions.Exit(1)
    if not result.complete:
        advice = ("narrow the region, or check the matrices' units (more shifts do not help)"
                  if result.reason.startswith(CROWDED_BAND) else
                  f"raise --per-shift (now {per_shift}) or --max-shifts (now {max_shifts}), or narrow the region")
        click.echo(f"the region is not covered ({100 * result.coverage:.1f} %): {result.reason or 'cover incomplete'}; "
                   f"eigenvalues may be missing; {advice}", err=True)
        raise click.exceptions.Exit(1)


def _decoupled_note(system, evaluator, params) -> None:
    """Notes on stderr (the verdict stands): a matrix file read otherwise than its standard says
    (``system.notes``), and DOFs with mass decoupled from the rest
    (:func:`modelgen.fe.system.decoupled_note`), with the first one's own eigenvalues."""
    from ..fe.system import decoupled_note

    for line in system.notes:                 # files read otherwise than their standard (a mirrored upper triangle)
        click.echo(f"note: {line}", err=True)
    if len(system.decoupled):
        click.echo(f"note: {decoupled_note(system.decoupled, evaluator.matrices(params))['sentence']}", err=True)


def _overall(result, region) -> str:
    """The set's verdict; on the sparse path a verdict without an unstable eigenvalue says that
    the shifts searched only to the region's right bound (one found beyond it is reported)."""
    if not result.complete:
        return "unknown (cover incomplete)"
    if result.eigenvalues.size == 0:
        return "not determined (no eigenvalue in the region)"
    overall = verdict(result.eigenvalues, result.tolerances)
    if result.method != "dense" and overall in ("stable", "marginal"):
        overall += f" for Re λ < {region[1]:g} (the region's bound: the shifts do not search beyond it)"
    return overall


def _row(lam: complex, eta: float, tol: float, kind: str) -> dict:
    damping = -lam.real / abs(lam) if lam != 0 else math.nan
    return {"re": float(lam.real), "im": float(lam.imag), "frequency_hz": abs(float(lam.imag)) / (2 * math.pi),
            "damping_ratio": float(damping), "backward_error": float(eta), "tolerance": float(tol),
            "verdict": str(kind)}


def _text(value) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def _table(name: str, result, region, rows: list[dict], counts: dict, overall: str) -> None:
    beyond = int((result.eigenvalues.real >= region[1]).sum())
    right = f", {beyond} of them to the right of Re = {region[1]:g} (found, reported)" if beyond else ""
    click.echo(f"{name}: {count(result.eigenvalues.size, 'eigenvalue')} in the region{right} "
               f"({result.method}, {count(result.factorizations, 'factorization')}, {count(result.solves, 'solve')}, "
               f"{result.seconds:.2f} s, coverage {100 * result.coverage:.1f} %"
               f"{'' if result.complete else ', INCOMPLETE'})")
    click.echo(f"verdict: {overall} ({counts['flutter']} flutter, {counts['divergence']} divergence (real λ > 0), "
               f"{counts['marginal']} marginal (|Re λ| within its accuracy), {counts['stable']} stable)")
    click.echo(f"{'Re (1/s)':>16} {'Im (rad/s)':>16} {'f (Hz)':>12} {'damping':>10} {'residual':>9} "
               f"{'accuracy':>9}  verdict")
    for row in rows:
        click.echo(f"{row['re']:16.9g} {row['im']:16.9g} {row['frequency_hz']:12.6g} {row['damping_ratio']:10.2e} "
                   f"{row['backward_error']:9.1e} {_accuracy(row['tolerance'])}  {row['verdict']}")
    if any(math.isnan(row["tolerance"]) for row in rows):
        click.echo("(accuracy -: not computed, one sparse LU per eigenvalue; it is computed for the eigenvalues "
                   "that decide the verdict: the largest real parts, every Re λ > 0 (each mode counted unstable), and "
                   "every |Re λ| within 1e8 residual |λ|)")
    click.echo("(--format csv or json: every value at full precision)")


def _accuracy(tol: float) -> str:
    return f"{'-':>9}" if math.isnan(tol) else f"{tol:9.1e}"
