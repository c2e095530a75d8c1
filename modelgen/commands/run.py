"""``modelgen run``: the whole stability study under polymorphic friction uncertainty."""

from __future__ import annotations

import contextlib
import time

import click

from ..runtime import executor as _executor  # noqa: F401  (its import starts the window of others_busy)
from . import options as opt
from .reading import data_source, read_options, reader_options
from ..runtime.wording import count


@click.command("run")
@click.option("--data", "data", type=click.Path(), multiple=True,
              help="Measurement file (Parquet or CSV); with --profile also rig exports, folders or glob "
                   "patterns, repeatable. Default: the built-in synthetic procedure.")
@click.option("--profile", default=None, metavar="NAME|FILE",
              help="Reading profile of the rig's exports (docs/data.md, Reading profiles).")
@click.option("--columns", default=None, metavar="NAME=COLUMN,...",
              help="Map standard names (time, application, mu, temperature, normal_force, velocity) "
                   "to the file's columns.")
@click.option("--models", default="hoffmann_coulomb,hoffmann_ostermeyer", show_default=True,
              help="Comma-separated shipped model names or .toml paths.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="modelgen-study", show_default=True,
              help="Output folder (summary.json, applications.csv, figures, report.html), replaced as a whole "
                   "at the end; it must be new, empty or an unchanged output of an earlier run (its "
                   ".modelgen-output.json lists the files modelgen wrote), and hold none of the inputs.")
@click.option("--seed", type=opt.SEED, default=0, show_default=True, help="Seed of bootstrap and Monte Carlo.")
@click.option("--workers", type=opt.workers_type(), default=None,
              help=f"Run per-application work in N local processes (1..{opt.max_workers()}: the usable CPUs). "
                   "Default: 2 for a large procedure when the other programs leave a CPU free, else 1 (in "
                   "this process); the numbers are the same.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run per-application work on a dask.distributed scheduler, e.g. tcp://host:8786.")
@click.option("--scheduler-timeout", type=opt.SCHEDULER_TIMEOUT, default=10.0, show_default=True,
              help="Seconds to wait for the Dask scheduler to answer.")
@click.option("--mc", type=opt.MONTE_CARLO, default=0, show_default=True,
              help="Monte Carlo samples per model from the fitted joint parameter distribution (0 = off).")
@click.option("--alphas", default="0,0.25,0.5,0.75,1", show_default=True,
              help=f"Fuzzy alpha-levels in [0, 1] (at most {opt.MAX_ALPHAS} distinct).")
@click.option("--bootstrap", "n_boot", type=opt.BOOTSTRAP, default=2000, show_default=True,
              help="Bootstrap resamples.")
@click.option("--bootstrap-method", type=click.Choice(["moving-block", "stationary", "iid"]), default="moving-block",
              show_default=True, help="Resampling of the applications in procedure order (block length from the data).")
@click.option("--block-length", "block_length", type=opt.BLOCK_LENGTH, default=None,
              help="Applications per bootstrap block (moving block: rounded; stationary: the mean). Default: from "
                   "the data, the longest Politis-White length over the procedure's series.")
@click.option("--operating-point", "operating_point", type=click.Choice(["median", "per-application", "model"]),
              default="median", show_default=True,
              help="Where each application's law is evaluated: mapped from the procedure's median load-speed level "
                   "(median), from its own (per-application), or used as identified (model: s = 1).")
@click.option("--extremes-check/--no-extremes-check", "extremes_check", default=True, show_default=True,
              help="Confirm or improve the alpha-cut extremes of the grid by a local optimisation.")
@click.option("--identification-draws", "identification_draws", type=opt.IDENTIFICATION_DRAWS, default=200,
              show_default=True, help="Draws per application propagating the parameter covariance to max Re (0 = off).")
@click.option("--sweeps/--no-sweeps", "sweeps", default=True, show_default=True,
              help="P(stable) over a range of reference load-speed levels and of friction time scales.")
@click.option("--brake-frequency", "brake_frequency", type=opt.BRAKE_FREQUENCY, default=None, metavar="HZ",
              help="Squeal frequency of the brake the model stands for: places the friction law's physical time "
                   "scale on the time-scale sweep (default: the squeal band 1-16 kHz).")
@click.option("--backend", type=opt.Choices(opt.evaluator_backends), default="auto",
              show_default=True, help="Evaluator of the eigenvalues.")
@click.option("--refine", is_flag=True,
              help="Refine equation-error fits by output error (casadi) where that fits the data better.")
@click.option("--fit-strategy", "fit_strategy", default="auto", show_default=True,
              type=opt.Choices(opt.fit_strategies),
              help="Identification strategy for every law (auto: from each law and the data).")
@click.option("--average-step", "average_step", type=opt.AVERAGE_STEP, default=None, metavar="SECONDS",
              help=opt.AVERAGE_STEP_HELP)
@click.option("--slow-misfit/--no-slow-misfit", "slow_misfit", default=True, show_default=True,
              help=opt.SLOW_MISFIT_HELP)
@reader_options
@click.option("--set", "assignments", multiple=True, metavar="NAME=VALUE",
              help="Matrix (FE) models: hold a mechanics parameter at VALUE (repeatable), e.g. Omega=12.57.")
@click.option("--range", "ranges", multiple=True, metavar="NAME=LO:HI",
              help="Matrix (FE) models: an aleatory operating range (repeatable): every application is evaluated "
                   "at its own value, uniform on [LO, HI]; replaces the mechanics file's [analysis] ranges.")
@click.option("--fe-solver", type=click.Choice(["reduced", "full"]), default="reduced", show_default=True,
              help="Matrix models: a POD-reduced model built over the range the data need, its error measured "
                   "by held-back full solves (reduced), or a full CEA per set over the executor (full).")
@click.option("--fe-checks", type=opt.FE_CHECKS, default=3, show_default=True,
              help="Matrix models: held-back full solves that measure the reduced model's error.")
@click.option("--fe-map", type=opt.FE_MAP, default=25, show_default=True,
              help="Matrix models: points per axis of the stability map (0: no map).")
@opt.quiet_option
@opt.verbose_option
def command(data, profile, columns, models, out_dir, seed, workers, scheduler, scheduler_timeout, mc, alphas, n_boot,
            bootstrap_method, block_length, operating_point, extremes_check, identification_draws, sweeps,
            brake_frequency, backend, refine, fit_strategy, average_step, slow_misfit, contact, max_gap, force_offset,
            assignments, ranges, fe_solver, fe_checks, fe_map, quiet):
    """Probability of stability of the brake model per friction model, as a fuzzy number.

    Identifies each friction law per application, propagates the aleatory spread (empirical
    CDFs, bootstrap) and the model-error band (fuzzy alpha-cuts), and writes the results
    and a self-contained report.html into OUT.
    """
    from ..runtime.atomic import StagedFolder, write_text
    from ..data import parse_column_mapping
    from ..report.equations import model_equations
    from ..data.synth import prefetch_default_procedure
    from ..report.pool import FigurePool
    from ..report.write import prefetch_figures, summary_json, write_outputs
    from ..runtime.executor import make_executor
    from ..runtime.progress import Stages
    from ..uq.plan import plan_study
    from ..uq.study import StudyOptions, run_plan
    from ..workspace import Workspace

    # every argument is checked before any work: options, models, columns, output folder, scheduler
    names = opt.parse_models(models)
    opt.require_companion("scheduler_timeout", "--scheduler", scheduler is not None)
    opt.require_companion("block_length", "--bootstrap-method moving-block or stationary", bootstrap_method != "iid",
                          " (iid resampling has no blocks)")
    opt.require_companion("brake_frequency", "--sweeps", sweeps,
                          " (--no-sweeps leaves out the time-scale sweep the frequency places the law on)")
    alpha_levels = opt.parse_alphas(alphas)
    address = opt.scheduler_address(scheduler)
    column_map = parse_column_mapping(columns) or None
    reading = read_options(contact, max_gap, force_offset)
    given_data = list(data or ())
    data = data_source(data, profile, columns, reading)
    if not isinstance(data, str | type(None)):
        column_map = None
    fe = _fe_options(assignments, ranges, fe_solver, fe_checks, fe_map)
    fit_options = {"refine": True} if refine else {}
    if fit_strategy != "auto":
        fit_options["strategy"] = fit_strategy
    if average_step is not None:
        fit_options["average_step"] = average_step
    if not slow_misfit:
        fit_options["slow_misfit"] = False
    options = StudyOptions(models=names, alphas=alpha_levels, seed=seed, n_boot=n_boot,
                           bootstrap_method=bootstrap_method, mc=mc, backend=backend,
                           fit_options=fit_options or None, read_options=reading,
                           block_length=block_length, operating_point=operating_point, extremes_check=extremes_check,
                           identification_draws=identification_draws, sweeps=sweeps, fe=fe,
                           brake_frequency=brake_frequency)
    # local fit workers start first (their imports, while this process loads the models, checks the
    # output folder and reads the data); a scheduler is connected to once the arguments are checked
    local = _local_workers(workers, address, data)
    with local or contextlib.nullcontext():
        # the study's models loaded into its workspace and the options checked against them, once
        plan = plan_study(options, Workspace(names, backend))
        if fit_strategy != "auto":   # a strategy a law cannot meet: one line before any work
            from ..identify.fit import FitOptions, choose_strategy
            from ..uq.tasks import prepared_law

            for model in plan.loaded().values():
                choose_strategy(prepared_law(plan.workspace, model), FitOptions(strategy=fit_strategy))
        stages = Stages(quiet=quiet)
        inputs = [("--data", d) for d in given_data] + [("--models", given) for given in plan.workspace.sources]
        # the built-in procedure, if the cache lacks it, is made in a local worker while this process
        # prepares the models (with the fits in this process or on a cluster: in a process of its own);
        # the figure workers start once the fits are done (the statistics that follow run in this
        # process) with local fit workers, else once the data are read (until then a cold cache's
        # compilers, derivations and that process need both cores), one after the other, and use the
        # other core during the fits. With figures in the figure cache they start only for the first
        # figure that is not there.
        with StagedFolder(out_dir, "run", inputs=inputs) as staging, FigurePool(start=False) as figure_pool:
            chosen = local or make_executor(workers=workers, scheduler=address, timeout=scheduler_timeout)
            with chosen as executor:
                if executor.kind == "processes":
                    stages.after("identification", figure_pool.start_unless_cached)
                else:
                    stages.after("data", figure_pool.start_unless_cached)
                if data is None:   # the built-in procedure, when not cached: made in a worker meanwhile
                    prefetch_default_procedure(executor.submit, reading)
                prefetch_figures(stages, figure_pool)
                result = run_plan(plan, data, column_map, executor, stages)
            with stages.stage("report"):
                result.summary["provenance"]["timings"] = stages.timings
                equations = lambda: {n: model_equations(ms.model) for n, ms in result.models.items()}  # noqa: E731
                write_outputs(result, staging.path, equations, pool=figure_pool)
            stages.timings["total"] = stages.total()
            stages.cpu["total"] = time.process_time()
            result.summary["provenance"]["cpu_timings"] = stages.cpu
            write_text(staging.path / "summary.json", summary_json(result.summary))
    if not quiet:
        _echo_results(result.summary, out_dir, stages.timings["total"])


def _local_workers(workers, address, data):
    """The study's executor where it is not a scheduler's (None with ``--scheduler``): the
    default (:func:`~modelgen.runtime.executor.auto_executor`) or ``--workers N`` local
    processes, made before the models are loaded, with their start-up begun
    (:func:`~modelgen.uq.tasks.warm_worker`: about 0.3 s of CPU each, importing NumPy and
    the fit code, which they did after the models' loading and the output folder's check)."""
    if address is not None:
        return None
    from ..runtime.executor import auto_executor, make_executor
    from ..uq.tasks import warm_worker

    chosen = auto_executor(_large(data)) if workers is None else make_executor(workers=workers)
    chosen.warm(warm_worker)
    return chosen


def _large(data) -> bool:
    """Whether the study's data are large enough for a default second worker
    (:func:`~modelgen.runtime.executor.auto_workers`), decided before they are read: the
    built-in procedure; a file of at least ``AUTO_MIN_BYTES``; an opened procedure (a reading
    profile, several files) of at least ``AUTO_MIN_APPLICATIONS`` applications."""
    import os

    from ..runtime.executor import AUTO_MIN_APPLICATIONS, AUTO_MIN_BYTES

    if data is None:
        return True
    if isinstance(data, str | os.PathLike):
        try:
            return os.path.getsize(data) >= AUTO_MIN_BYTES
        except OSError:
            return False
    try:
        return len(data) >= AUTO_MIN_APPLICATIONS
    except TypeError:
        return False


def _echo_results(summary: dict, out_dir, seconds: float) -> None:
    """The console's lines per model: P(stable) with its alpha = 0 cut and sampling interval
    (or "not determined"), P(stable | data) where the identification uncertainty was
    propagated, the adequacy sentence; then what the data were and where the report is."""
    for name, r in summary["results"].items():
        p = r["p_stable"]
        ci = r["sampling"]
        if not p.get("determined", True):
            used = r["n_applications"]
            click.echo(f"{name}: P(stable) not determined ({count(used, 'application')} usable, "
                       f"{r['n_failed']} excluded)")
        else:
            click.echo(f"{name}: P(stable) = {p['nominal']:.4f}  [{p['min']:.4f}, {p['max']:.4f}] (alpha = 0), "
                       f"{100 * ci['level']:.0f} % CI {ci['lo']:.4f}..{ci['hi']:.4f} "
                       f"({ci['from']}; bootstrap block {r['bootstrap']['block_length']:g}, {_sequence_note(ci)}), "
                       f"{count(r['n_applications'], 'application')}, {r['n_failed']} excluded{_reduced_note(r)}")
        for line in _pooling_warnings(r.get("pooling") or {}):
            click.echo(f"{name}: {line}")
        given_data = r.get("pooling", {}).get("p_stable")
        if given_data and given_data.get("expected") is not None and "lo" in given_data and p.get("determined", True):
            click.echo(f"{name}: P(stable | data) = {given_data['expected']:.4f}, "
                       f"{100 * given_data['level']:.0f} % {given_data['lo']:.4f}..{given_data['hi']:.4f} "
                       "(each application's identification uncertainty as a probability of stability; "
                       "this sequence of applications only, model error not in it)"
                       + (f"; {given_data['misfit_note']}" if given_data.get("misfit_note") else ""))
        for line in _sentences(r):
            click.echo(f"{name}: {line}")
    from .reading import time_unit_lines

    for line in time_unit_lines(summary["data"].get("info", {}).get("preparation", {}).get("notes")):
        click.echo(line)
    if summary["data"].get("synthetic"):
        click.echo("data: the built-in synthetic procedure (demonstration numbers, not a measurement; "
                   "give yours with --data)")
    click.echo(f"report: {out_dir}/report.html  ({seconds:.1f} s)")


def _sentences(r: dict) -> list[str]:
    """The console's sentences of one model after its numbers: whether the two P(stable)
    agree, the law's adequacy, reference values of the sweep without an operating point, the
    marginal sets, a matrix model's reading notes and decoupled DOFs."""
    lines = [(r.get("p_stable_agreement") or {}).get("sentence"), (r.get("adequacy") or {}).get("sentence")]
    note = (r.get("reference_sensitivity") or {}).get("note")
    lines.append(f"warning: reference sweep: {note}" if note else None)
    lines.append((r.get("marginal") or {}).get("sentence"))
    lines += [f"note: {line}" for line in (r.get("fe") or {}).get("notes", [])]
    decoupled = (r.get("fe") or {}).get("decoupled")
    lines.append(f"note: {decoupled['sentence']}" if decoupled else None)
    return [line for line in lines if line]


def _pooling_warnings(pool: dict) -> list[str]:
    """The console's lines on the partial pooling: applications fitted outside the law's
    admissible region that enter P(stable) at their posterior; warnings for non-identifiable
    or inadmissible applications left out of P(stable), and for a population whose fit did
    not converge (its numbers marked)."""
    lines = []
    k = pool.get("n_inadmissible_borrowing")
    if k:
        lines.append(f"{count(k, 'application')} fitted outside the law's admissible region (status inadmissible, "
                     "flagged) enter P(stable) at their posterior under the procedure's population: their own "
                     "estimates outside the region not used, posterior draws outside it not counted (see their "
                     "reasons)")
    for key, what in (("n_left_out", "non-identifiable application"),
                      ("n_inadmissible_left_out", "inadmissible application")):
        if pool.get(key):
            lines.append(f"warning: {count(pool[key], what)} left out of "
                         f"P(stable) ({pool.get('reason') or 'no finite posterior under the population'}; "
                         "see their reasons)")
    if pool.get("available") and pool.get("converged") is False:
        lines.append(f"warning: the population's fit did not converge ({pool.get('iterations')} EM iterations"
                     + (f"; {pool['convergence']}" if pool.get("convergence") else "")
                     + "): P(stable | data) and the borrowed parameters rest on it")
    return lines


def _reduced_note(r: dict) -> str:
    """For a matrix model evaluated on a reduced model without held-back full solves: that
    the reduced model's error is not measured (P(stable) rests on it unchecked)."""
    reduced = (r.get("fe") or {}).get("reduced")
    if not reduced or reduced.get("purpose") != "every set of the study" or (reduced.get("check") or {}).get("points"):
        return ""
    return ("; on the reduced model, whose error is not measured (--fe-checks 0: no held-back full solves; "
            "use --fe-checks N or --fe-solver full)")


def _sequence_note(ci: dict) -> str:
    """The sequence model's memory, or why it gave no interval."""
    model = ci.get("model") or {}
    if model.get("available") and model.get("memory") is not None:
        return f"sequence-model memory {model['memory']:.3g}"
    return f"no sequence model: {model.get('reason') or 'not available'}"


def _fe_options(assignments, ranges, solver, checks, points):
    """The study's options for matrix models (None when none of them is given)."""
    ctx = click.get_current_context(silent=True)
    if ctx is not None and all(ctx.get_parameter_source(name) is click.core.ParameterSource.DEFAULT
                               for name in ("assignments", "ranges", "fe_solver", "fe_checks", "fe_map")):
        return None      # all defaults: the FE study's module (scipy.sparse) is not imported for nothing
    from ..fe.study import FEStudyOptions

    values, spans = opt.parse_assignments(assignments), opt.parse_ranges(ranges)
    options = FEStudyOptions(values=values, ranges=spans, solver=solver, checks=checks, map_points=points)
    return options if options != FEStudyOptions() else None
