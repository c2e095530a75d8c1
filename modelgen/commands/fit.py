"""``modelgen fit``: fit a friction law to every application of a measurement file."""

from __future__ import annotations

import logging

import click

from ..runtime import executor as _executor  # noqa: F401  (its import starts the window of others_busy)
from . import options as opt
from .reading import data_source, read_options, reader_options
from ..runtime.wording import count

TVR_WEIGHT = opt.TVR_WEIGHT


@click.command("fit")
@click.option("--data", "data", type=click.Path(), multiple=True,
              help="Measurement file (Parquet or CSV); with --profile also rig exports, folders or glob "
                   "patterns, repeatable. Default: the built-in synthetic procedure.")
@click.option("--profile", default=None, metavar="NAME|FILE",
              help="Reading profile of the rig's exports (docs/data.md, Reading profiles).")
@click.option("--model", "model", default="hoffmann_ostermeyer", show_default=True,
              help="Shipped model name or path to a model .toml; its friction law is fitted.")
@click.option("--out", "out", type=click.Path(file_okay=False), required=True,
              help="Output folder (parameters.csv, discovery files), replaced as a whole at the end; it must "
                   "be new, empty or an unchanged output of an earlier fit, and hold none of the inputs.")
@click.option("--columns", default=None, metavar="NAME=COLUMN,...",
              help="Map documented column names to the file's, e.g. mu=COF,temperature=T_disc.")
@click.option("--jobs", type=opt.workers_type(0), default=None,
              help=f"Worker processes (1: in this process; 0: one per usable CPU; at most {opt.max_workers()}). "
                   "Default: 2 for a procedure of 100 applications or more when the other programs leave a "
                   "CPU free, else 1; the numbers are the same.")
@click.option("--refine", is_flag=True, help="Refine each fit by output error (simulate and match, casadi).")
@click.option("--strategy", type=opt.Choices(opt.fit_strategies),
              default="auto", show_default=True, help="Identification strategy (auto: from the law and the data).")
@click.option("--discover", is_flag=True,
              help="Also discover the law's structure by full-library sparse regression; writes "
                   "OUT/discovery.csv (per application) and OUT/discovery_terms.csv (per term).")
@click.option("--discover-degree", type=click.IntRange(1, 4), default=3, show_default=True,
              help="Total degree of the discovery library (3: 20 terms for two states and one input feature).")
@click.option("--discover-pool", type=click.Choice(["excited", "all", "none"]), default="excited",
              show_default=True,
              help="Applications the structure is selected from jointly: those whose inputs vary (excited), "
                   "all, or none (each application alone).")
@click.option("--discover-consistency", type=opt.CONSISTENCY, default=3.0, show_default=True,
              help="Smallest |mean| / standard deviation across the pooled applications of every coefficient "
                   "of the structure (3: each scatters by less than a third of its mean).")
@click.option("--alpha-mu", type=TVR_WEIGHT, default=None, help="TVR weight for the COF, s^2 (1e-12..1e6).")
@click.option("--alpha-T", "alpha_T", type=TVR_WEIGHT, default=None,
              help="TVR weight for the temperature, s^2 (1e-12..1e6).")
@click.option("--set", "set_values", multiple=True, metavar="NAME=VALUE,...",
              help="Law parameter values in the law's units, repeatable: the value a [fit] fixed parameter is "
                   "held at (e.g. rate-and-state v_0=1e-5 for a record sliding at um/s) or the start of a "
                   "fitted one (D_c=1e-5).")
@click.option("--average-step", "average_step", type=opt.AVERAGE_STEP, default=None, metavar="SECONDS",
              help=opt.AVERAGE_STEP_HELP)
@click.option("--slow-misfit/--no-slow-misfit", "slow_misfit", default=True, show_default=True,
              help=opt.SLOW_MISFIT_HELP)
@reader_options
@opt.quiet_option
@opt.verbose_option
def command(data, profile, model, out, columns, jobs, refine, strategy, discover, discover_degree, discover_pool,
            discover_consistency, alpha_mu, alpha_T, set_values, average_step, slow_misfit, contact, max_gap,
            force_offset, quiet):
    """Fit the friction law of MODEL to each application; write OUT/parameters.csv.

    One row per application: the strategy, the law parameters (tribometer units), their
    standard errors and 95 % intervals (lo_, hi_), the smoothed COF mean/min/max, the bias
    bands, diagnostics, a status (ok, non-identifiable, failed) and the reason, and the reader's decisions
    (samples trimmed outside the loaded phase, bridged, force offset). Applications the
    reader rejected are kept with their reason. When every application failed,
    parameters.csv is still written and the command exits with status 2 and one line.
    With --discover, full-library sparse regression selects the terms of every state rate
    jointly over the applications whose inputs vary (each application keeps its own
    coefficients); OUT/discovery.csv lists per application the terms, coefficients, z
    values and the application's own selection, OUT/discovery_terms.csv the bootstrap
    inclusion and consistency per term. When no rate of the coefficient is a law of it
    (or the law has no measured state), the coefficient itself is tried as a law of the
    speed (Stribeck falls, rate-and-state ageing, with the nonlinear parameter scanned);
    OUT/discovery_coefficient.csv lists every candidate structure and the verdict, which
    may be that the data lie outside the library.
    """
    from ..data import parse_column_mapping
    from ..model import load_model
    from .simulate import _numbers, _pairs

    values = _numbers(_pairs(set_values, "--set"), "--set")

    options = {"refine": refine, "strategy": strategy, "slow_misfit": slow_misfit}
    for name, value in (("alpha_mu", alpha_mu), ("alpha_T", alpha_T), ("average_step", average_step)):
        if value is not None:   # finite: the option's type refuses nan and inf
            options[name] = value
    column_map = parse_column_mapping(columns)
    reading = read_options(contact, max_gap, force_offset)
    settings = {"pool": discover_pool, "consistency": discover_consistency}
    _require_discover(discover)
    if discover:
        from ..identify.discovery import DiscoveryOptions

        DiscoveryOptions(degree=discover_degree, **settings)   # bad settings fail before any work
    from ..runtime.atomic import StagedFolder

    inputs = [("--data", d) for d in data or ()] + [("--model", model)]
    with StagedFolder(out, "fit", inputs=inputs) as staging:  # before any work
        out_dir = staging.target
        model_obj = load_model(model)
        source = data_source(data, profile, columns, reading)
        counts, found, fits, procedure, law = _fit(source, column_map, reading, model_obj, jobs, options, discover,
                                                   discover_degree, settings, staging.path, values, quiet)
    target = out_dir / "parameters.csv"
    if not counts["ok"] and not counts["non-identifiable"] and not counts["inadmissible"]:
        from ..data.reasons import no_usable

        _echo_time_unit_notes(procedure)    # the cause may be the time base: said before the stop

        raise no_usable(len(fits), [f.reason for f in fits], source=str(procedure.path),
                        prefix=f"{model_obj.name}: ", suffix=f"; per application in {target}")
    used = sorted({f.strategy for f in fits if f.strategy})
    click.echo(f"fitted {law.name} to {count(len(fits), 'application')} by {', '.join(used) or 'no strategy'} "
               f"({counts['ok']} ok, {counts['non-identifiable']} non-identifiable, "
               f"{counts['inadmissible']} inadmissible, {counts['failed']} failed)"
               f" -> {target}")
    _echo_time_unit_notes(procedure)
    if found is not None:
        _report_discovery(found, out_dir)


def _echo_time_unit_notes(procedure) -> None:
    """The reader's time-unit notes (:func:`.reading.time_unit_lines`) on the console."""
    from .reading import time_unit_lines

    preparation = getattr(procedure, "preparation", None)
    for line in time_unit_lines(preparation().get("notes", {}) if callable(preparation) else {}):
        click.echo(line)


#: applications per task of the fit (the unit of its progress)
FIT_CHUNK = 16


def _require_discover(discover: bool) -> None:
    """A ``--discover-*`` setting given on the command line without ``--discover`` is one line:
    it used to be ignored without a word (``--discover-degree 4`` ran no discovery)."""
    for name in ("discover_degree", "discover_pool", "discover_consistency"):
        opt.require_companion(name, "--discover", discover)


def _fit(source, column_map, reading, model_obj, jobs, options, discover, discover_degree, settings, folder,
         values=None, quiet=False):
    """Fit (and discover) over the procedure (``source``: an opened procedure, a path or None for
    the default); the CSV files are written into ``folder``; ``values`` ({parameter: value},
    ``--set``) replace the law's defaults. Progress (a bar on a terminal, log lines otherwise) unless ``quiet``."""
    from ..data import default_procedure, open_procedure
    from ..identify.base import require_columns, with_values
    from ..identify.fit import FitOptions, fit_procedure, parameter_rows, prepare

    law = getattr(model_obj, "facts", None) or model_obj.symbolic.friction_law   # the facts: no sympy
    prepared = with_values(prepare(law), values or {})
    require_columns(prepared)
    procedure = (source if not isinstance(source, str | type(None)) else
                 open_procedure(source if source else default_procedure(), columns=column_map, options=reading))
    from ..runtime.executor import AUTO_MIN_APPLICATIONS, auto_executor, make_executor, usable_cpus

    if jobs is None:
        chosen = auto_executor(len(procedure) >= AUTO_MIN_APPLICATIONS)
    else:
        chosen = make_executor(workers=usable_cpus() if jobs == 0 else jobs)
    workers = chosen.workers
    from ..runtime.progress import Stages
    from ..uq.tasks import warm_worker

    # a bar on a terminal; without one, progress lines for the steps that last (the start and
    # end lines at DEBUG: a short fit's output stays its result line, which scripts parse)
    stages = Stages(quiet=quiet, announce=logging.DEBUG)
    found = None
    with chosen as executor:
        executor.warm(warm_worker)    # the workers start (and import the fit code) while this process reads
        tasks = -(-len(procedure) // FIT_CHUNK)
        with stages.stage(f"fit {law.name}", total=tasks, unit="chunk") as advance:
            fits = fit_procedure(procedure, prepared, executor=executor, options=FitOptions(**options),
                                 chunk_size=FIT_CHUNK, progress=advance)
        if discover:
            with stages.stage("discovery", total=len(procedure), unit="application") as advance:
                found = _discover(procedure, law, discover_degree, settings, options,
                                  None if workers == 1 else executor, advance)
    _write_csv(folder / "parameters.csv", parameter_rows(fits), ["application", "law", "status", "strategy", "reason"])
    if found is not None:
        from ..identify.discovery import discovery_rows, structure_rows

        _write_csv(folder / "discovery.csv", discovery_rows(found), ["application", "status"])
        _write_csv(folder / "discovery_terms.csv", structure_rows(found), ["state", "term"])
        if found.coefficient is not None:
            from ..identify.discovery import coefficient_rows

            _write_csv(folder / "discovery_coefficient.csv", coefficient_rows(found), ["terms"])
    counts = {s: sum(f.status == s for f in fits) for s in ("ok", "non-identifiable", "inadmissible", "failed")}
    return counts, found, fits, procedure, law


def _discover(procedure, law, degree, settings, fit_options, executor, progress=None):
    """Discovery with the fit's TVR weights where given (else the coefficient at the
    discovery default, DISCOVERY_ALPHA_MU) and its --average-step."""
    from ..identify.discovery import DISCOVERY_ALPHA_MU, discover_procedure

    options = {"alpha_mu": DISCOVERY_ALPHA_MU}
    options.update({k: v for k, v in fit_options.items() if k in ("alpha_mu", "alpha_T", "average_step")})
    return discover_procedure(procedure, law, degree=degree, options=options, settings=settings, executor=executor,
                              progress=progress)


def _report_discovery(found, out_dir) -> None:
    from ..identify.discovery import discovery_rows

    rows = discovery_rows(found)
    if found.coefficient is not None:
        _report_coefficient(found, out_dir)
    own = sum(1 for d in found if d.own_matches_law)
    pooled = {s: found.found(s) for s in found.term_names}
    if pooled and all(t is not None for t in pooled.values()):
        n = max(st.n_applications for st in found.structure.values())
        terms = "; ".join(f"{s}' ~ {' + '.join(t)} (bootstrap {found.structure[s].frequency:.2f})"
                          for s, t in pooled.items())
        verdict = {True: "the law's terms", False: "not the law's terms", None: "no law terms to compare"}[
            found.matches_law]
        click.echo(f"discovery: structure selected from {count(n, 'application')} with varying inputs: {terms} "
                   f"({verdict}); alone, {own} of {count(len(rows), 'application')} give the law's terms -> "
                   f"{out_dir / 'discovery.csv'}, {out_dir / 'discovery_terms.csv'}")
    else:
        agree = sum(1 for d in found if d.matches_law)
        why = "; ".join(f"{s}: {n}" for s, n in found.notes.items())
        click.echo(f"discovery: {agree} of {count(len(rows), 'application')} recover the law's terms"
                   f"{' (' + why + ')' if why else ''} -> {out_dir / 'discovery.csv'}")


def _report_coefficient(found, out_dir) -> None:
    """The coefficient library's verdict (run when no rate of the coefficient is a law of it)."""
    st = found.coefficient
    own = sum(1 for d in found if d.law_matches)
    if st.found:
        scanned = (f"; {st.parameter[0]} = {st.parameter[1]:.3g} (quartiles {st.parameter[2]:.3g}-"
                   f"{st.parameter[3]:.3g}) scanned per application" if st.parameter else "")
        verdict = {True: "the law's terms", False: "not the law's terms", None: "no law terms to compare"}[
            found.law_matches]
        click.echo(f"discovery: the coefficient as a law of the speed, from "
                   f"{count(st.n_applications, 'application')}: {st.law(found.speed)}{scanned}; unexplained "
                   f"{st.unexplained:.1%}, bootstrap {st.frequency:.2f} ({verdict}); alone, {own} of "
                   f"{count(len(found), 'application')} give the law's terms -> "
                   f"{out_dir / 'discovery_coefficient.csv'}")
    elif not st.pooled:
        click.echo(f"discovery: the coefficient as a law of the speed is not pooled ({st.reason}); alone, {own} of "
                   f"{count(len(found), 'application')} give the law's terms -> {out_dir / 'discovery.csv'}")
    else:
        click.echo(f"discovery: the coefficient is outside the library: {st.reason} -> "
                   f"{out_dir / 'discovery_coefficient.csv'}")


def _write_csv(target, rows, default_fields):
    import csv

    from ..runtime.atomic import atomic_path

    fields = list(rows[0]) if rows else default_fields
    with atomic_path(target) as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
