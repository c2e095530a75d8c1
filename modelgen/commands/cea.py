"""``modelgen cea MODEL [--set NAME=VALUE ...] [--region RE_LO RE_HI IM_LO IM_HI] [--per-shift K] [--max-shifts N]``.

Complex eigenvalue analysis of a matrix model at one parameter set: every eigenvalue in
the region with its frequency and damping ratio, the shifts used and the coverage.
"""

from __future__ import annotations

import math

import click

from ..errors import UserError
from .options import CEA_MAX_SHIFTS, CEA_PER_SHIFT, parse_assignments


@click.command("cea")
@click.argument("model")
@click.option("--set", "assignments", multiple=True, metavar="NAME=VALUE", help="Parameter value (repeatable).")
@click.option("--region", nargs=4, type=float, default=None, metavar="RE_LO RE_HI IM_LO IM_HI",
              help="Region of the complex plane (1/s, rad/s); default: the model file's [analysis] region.")
@click.option("--per-shift", type=CEA_PER_SHIFT, default=24, show_default=True,
              help="Eigenvalues requested per shift (k); raise it for a region crowded with eigenvalues.")
@click.option("--max-shifts", type=CEA_MAX_SHIFTS, default=40, show_default=True,
              help="Shift budget (factorizations) before the cover is declared incomplete.")
def command(model, assignments, region, per_shift, max_shifts):
    """Eigenvalues of the matrix model MODEL (a .toml path) in a region of the complex plane."""
    from ..model import load_model

    loaded = load_model(model)
    if getattr(loaded, "kind", "") != "matrices":
        raise UserError("cea analyses matrix models (mechanics kind = \"matrices\"); use the Python API "
                        "for symbolic models", source=model)
    from ..fe.cea import CEAOptions

    options = CEAOptions(per_shift=per_shift, max_shifts=max_shifts, max_per_shift=max(200, per_shift))
    result = loaded.evaluator("sparse", options).solve(parse_assignments(assignments), region)[0]
    if result.method == "invalid":
        raise UserError(f"invalid parameter set: {result.reason}", source=model)
    click.echo(f"{loaded.name}: {result.eigenvalues.size} eigenvalues in the region "
               f"({result.method}, {result.factorizations} factorizations, {result.solves} solves, "
               f"{result.seconds:.2f} s, coverage {100 * result.coverage:.1f} %"
               f"{'' if result.complete else ', INCOMPLETE'})")
    click.echo(f"{'Re (1/s)':>14} {'Im (rad/s)':>14} {'f (Hz)':>11} {'damping':>10} {'residual':>9}")
    for lam, eta in zip(result.eigenvalues, result.residuals):
        damping = -lam.real / abs(lam) if lam != 0 else math.nan
        click.echo(f"{lam.real:14.6f} {lam.imag:14.4f} {abs(lam.imag) / (2 * math.pi):11.3f} {damping:10.2e} "
                   f"{eta:9.1e}")
    if not result.complete:
        click.echo(f"the region is not covered ({100 * result.coverage:.1f} %): eigenvalues may be missing; raise "
                   f"--per-shift (now {per_shift}) or --max-shifts (now {max_shifts}), or narrow the region", err=True)
        raise click.exceptions.Exit(1)
