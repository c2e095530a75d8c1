"""``modelgen data``: inspect measurement files and write synthetic procedures."""

from __future__ import annotations

import json

import click

from ..data.procfile import MAX_APPLICATIONS
from ..data.synth import DURATION_RANGE, MAX_TOTAL_SAMPLES, RATE_RANGE

COLUMNS_HELP = ("Map documented names (time, application, mu, temperature, normal_force, "
                "velocity) to the file's columns, e.g. mu=COF,temperature=T_disc.")


@click.group("data")
def command():
    """Tribometer measurement files: check, summarise, plot, synthesise."""


def _fmt_range(values, unit=""):
    if values is None:
        return "–"
    lo, hi = values
    return f"{lo:.4g} … {hi:.4g}{(' ' + unit) if unit else ''}"


def _fmt_spread(spread, unit):
    if spread is None:
        return "–"
    if abs(spread["max"] - spread["min"]) <= 1e-6 * max(abs(spread["max"]), 1e-12):
        return f"{spread['median']:.6g} {unit}"
    return f"{spread['median']:.6g} {unit} (min {spread['min']:.6g}, max {spread['max']:.6g})"


@command.command("info")
@click.argument("file", type=click.Path(dir_okay=True))
@click.option("--columns", default=None, metavar="NAME=COLUMN,...", help=COLUMNS_HELP)
@click.option("--plot", "plot_out", type=click.Path(dir_okay=False), default=None,
              help="Write an overview PNG: COF, temperature and |F_n v| over sample number.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def info(file, columns, plot_out, as_json):
    """Validate FILE and print applications, samples, rate, ranges and problems found."""
    from ..data import open_procedure, parse_column_mapping

    proc = open_procedure(file, columns=parse_column_mapping(columns))
    summary = proc.info()
    summary["sha256"] = proc.sha256
    if plot_out:
        from ..data.plot import plot_procedure

        plot_procedure(proc, plot_out)
        summary["plot"] = str(plot_out)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    r = summary["ranges"]
    lines = [
        f"file          {summary['path']} ({summary['format']}, sha256 {summary['sha256'][:12]})",
        f"applications  {summary['n_applications']} ({summary['n_ok']} ok, {summary['n_failed']} failed)",
        f"samples       {summary['n_samples']:,}",
        f"rate          {_fmt_spread(summary['rate_hz'], 'Hz')}",
        f"duration      {_fmt_spread(summary['duration_s'], 's')} per application",
        f"time          {_fmt_range(r['time'], 's')}",
        f"mu            {_fmt_range(r['mu'])}",
        f"temperature   {_fmt_range(r['temperature'], '°C')}",
        f"normal_force  {_fmt_range(r['normal_force'], 'N')}",
        f"velocity      {_fmt_range(r['velocity'], 'm/s')}",
    ]
    if summary["mean_mu"]:
        m = summary["mean_mu"]
        lines.append(f"mean COF      {m['mean']:.4f} ± {m['std']:.4f} over applications "
                     f"(min {m['min']:.4f}, max {m['max']:.4f})")
    if summary["reference_power_w"] is not None:
        lines.append(f"P_ref         {summary['reference_power_w']:.6g} W "
                     f"(median of per-application mean |F_n v|)")
    if summary["columns"]:
        lines.append("columns       " + ", ".join(f"{k}={v}" for k, v in summary["columns"].items()))
    problems = summary["problems"]
    lines.append(f"problems      {len(problems) or 'none'}")
    lines += [f"  {p}" for p in problems]
    if plot_out:
        lines.append(f"plot          {plot_out}")
    click.echo("\n".join(lines))


class FiniteFloat(click.FloatRange):
    """A float in a closed range; nan and inf are refused (click's FloatRange lets nan through)."""

    def convert(self, value, param, ctx):
        import math

        number = click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return super().convert(number, param, ctx)


@command.command("synth")
@click.option("--out", "out", type=click.Path(dir_okay=False), required=True,
              help="Output file, .parquet/.pq or .csv; the ground truth goes beside it "
                   "as <stem>.truth.parquet.")
@click.option("--procedure", default=None, metavar="NAME|FILE",
              help="Procedure file (truth law, nominal parameters, schedule) or a shipped name "
                   "[default: ostermeyer_ak_master].")
@click.option("--law", "law", type=click.Path(dir_okay=False), default=None,
              help="A friction-law file as the truth instead of a procedure; its defaults are the "
                   "nominal parameters in tribometer units.")
@click.option("--scatter", type=FiniteFloat(0.0, 2.0), default=None,
              help="With --law: log-normal scatter (standard deviation of ln) of every parameter "
                   "[default: 0].")
@click.option("--schedule", default=None, metavar="NAME|FILE",
              help="Schedule replacing the procedure's: ak_master, drags, stops, velocity_steps or a file.")
@click.option("--applications", "n_applications", type=click.IntRange(1, MAX_APPLICATIONS), default=None,
              help=f"Number of brake applications, 1 to {MAX_APPLICATIONS:,}; the blocks are scaled "
                   "[default: the schedule's, 461 for ak_master].")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1), default=0, show_default=True,
              help="Random seed, 0 to 2**63 - 1.")
@click.option("--duration", type=FiniteFloat(*DURATION_RANGE), default=None,
              help=f"Mean loaded duration of an application, s ({DURATION_RANGE[0]:g} to "
                   f"{DURATION_RANGE[1]:g}) [default: the schedule's, 50].")
@click.option("--rate", type=FiniteFloat(*RATE_RANGE), default=100.0, show_default=True,
              help=f"Sampling rate, Hz ({RATE_RANGE[0]:g} to {RATE_RANGE[1]:g}).")
@click.option("--artefacts", type=click.Choice(["none", "realistic"]), default="realistic", show_default=True,
              help="Rig artefacts: unloaded lead-in/out with force noise, a force offset, dropouts, spikes.")
@click.option("--no-model-error", "no_model_error", is_flag=True,
              help="Leave out the patch process the truth law does not contain.")
def synth(out, procedure, law, scatter, schedule, n_applications, seed, duration, rate, artefacts,
          no_model_error):
    """Write a synthetic tribometer procedure with known ground truth.

    At most MAX_TOTAL_SAMPLES loaded samples in all (applications x duration x rate).
    """
    from ..data import synthesize

    info = {}
    truth = synthesize(out, n_applications=n_applications, seed=seed, duration=duration, rate=rate,
                       model_error=not no_model_error, procedure=procedure, schedule=schedule, law=law,
                       scatter=scatter, artefacts=artefacts, report=info)
    click.echo(f"wrote {out} ({info['n_applications']} applications, {info['n_rows']:,} rows, "
               f"{info['procedure']} / {info['schedule']}, artefacts {artefacts}); ground truth {truth}")


synth.help = synth.help.replace("MAX_TOTAL_SAMPLES", f"{MAX_TOTAL_SAMPLES:,}")
