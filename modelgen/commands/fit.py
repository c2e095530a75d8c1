"""``modelgen fit``: fit a friction law to every application of a measurement file."""

from __future__ import annotations

import click

from . import options as opt
from .reading import read_options, reader_options

#: TVR weights, s^2 (default 0.003; see modelgen.identify.tvr)
TVR_WEIGHT = click.FloatRange(1e-12, 1e6)


@click.command("fit")
@click.option("--data", "data", type=click.Path(dir_okay=False), default=None,
              help="Measurement file (Parquet or CSV); default: the built-in synthetic procedure.")
@click.option("--model", "model", default="hoffmann_ostermeyer", show_default=True,
              help="Shipped model name or path to a model .toml; its friction law is fitted.")
@click.option("--out", "out", type=click.Path(file_okay=False), required=True,
              help="Output directory; parameters.csv is written there.")
@click.option("--columns", default=None, metavar="NAME=COLUMN,...",
              help="Map documented column names to the file's, e.g. mu=COF,temperature=T_disc.")
@click.option("--jobs", type=opt.workers_type(0), default=1, show_default=True,
              help=f"Worker processes (1: in this process; 0: one per usable CPU; at most {opt.max_workers()}).")
@click.option("--refine", is_flag=True, help="Refine each fit by output error (simulate and match, casadi).")
@click.option("--strategy", type=click.Choice(["auto", "equation-error", "algebraic", "output-error"]),
              default="auto", show_default=True, help="Identification strategy (auto: from the law and the data).")
@click.option("--discover", is_flag=True,
              help="Also run full-library sparse regression per application; writes OUT/discovery.csv.")
@click.option("--discover-degree", type=click.IntRange(1, 4), default=3, show_default=True,
              help="Total degree of the discovery library (3: 20 terms for two states and one input feature).")
@click.option("--alpha-mu", type=TVR_WEIGHT, default=None, help="TVR weight for the COF, s^2 (1e-12..1e6).")
@click.option("--alpha-T", "alpha_T", type=TVR_WEIGHT, default=None,
              help="TVR weight for the temperature, s^2 (1e-12..1e6).")
@reader_options
def command(data, model, out, columns, jobs, refine, strategy, discover, discover_degree, alpha_mu, alpha_T, contact,
            max_gap, force_offset):
    """Fit the friction law of MODEL to each application; write OUT/parameters.csv.

    One row per application: the strategy, the law parameters (tribometer units) and
    their standard errors, the smoothed COF mean/min/max, the bias bands, diagnostics, a
    status (ok, non-identifiable, failed) and the reason, and the reader's decisions
    (samples trimmed outside the loaded phase, bridged, force offset). Applications the
    reader rejected are kept with their reason. When every application failed,
    parameters.csv is still written and the command exits with status 2 and one line.
    With --discover, OUT/discovery.csv lists the terms full-library sparse regression
    finds per application.
    """
    import math

    from ..data import default_procedure, open_procedure, parse_column_mapping
    from ..errors import UserError
    from ..identify.fit import FitOptions, fit_procedure, parameter_rows, prepare
    from ..model import load_model

    options = {"refine": refine, "strategy": strategy}
    for name, value in (("alpha_mu", alpha_mu), ("alpha_T", alpha_T)):
        if value is not None:
            if not math.isfinite(value):
                raise UserError(f"--{name.replace('_', '-')} must be a finite number, got {value}")
            options[name] = value
    column_map = parse_column_mapping(columns)
    reading = read_options(contact, max_gap, force_offset)
    out_dir = opt.writable_folder(out)  # before any work
    model_obj = load_model(model)
    law = model_obj.symbolic.friction_law
    procedure = open_procedure(data if data else default_procedure(), columns=column_map, options=reading)
    procedure.require_usable()
    prepared = prepare(law)
    workers = opt.usable_cpus() if jobs == 0 else jobs
    if workers == 1:
        fits = fit_procedure(procedure, prepared, options=FitOptions(**options))
    else:
        from ..uq.executor import ProcessExecutor

        with ProcessExecutor(workers) as executor:
            fits = fit_procedure(procedure, prepared, executor=executor, options=FitOptions(**options))
    target = out_dir / "parameters.csv"
    _write_csv(target, parameter_rows(fits), ["application", "law", "status", "strategy", "reason"])
    counts = {s: sum(f.status == s for f in fits) for s in ("ok", "non-identifiable", "failed")}
    if not counts["ok"] and not counts["non-identifiable"]:
        from ..data.reasons import no_usable

        raise no_usable(len(fits), [f.reason for f in fits], source=str(procedure.path),
                        prefix=f"{model_obj.name}: ", suffix=f"; per application in {target}")
    used = sorted({f.strategy for f in fits if f.strategy})
    click.echo(f"fitted {law.name} to {len(fits)} applications by {', '.join(used) or 'no strategy'} "
               f"({counts['ok']} ok, {counts['non-identifiable']} non-identifiable, {counts['failed']} failed)"
               f" -> {target}")
    if discover:
        from ..identify.discovery import discover_procedure, discovery_rows

        rows = discovery_rows(discover_procedure(procedure, law, degree=discover_degree))
        _write_csv(out_dir / "discovery.csv", rows, ["application", "status"])
        agree = sum(1 for r in rows if r.get("matches_law") is True)
        click.echo(f"discovery: {agree} of {len(rows)} applications recover the law's terms -> "
                   f"{out_dir / 'discovery.csv'}")


def _write_csv(target, rows, default_fields):
    import csv

    from ..atomic import atomic_path

    fields = list(rows[0]) if rows else default_fields
    with atomic_path(target) as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
