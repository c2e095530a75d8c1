"""``modelgen data``: inspect measurement files and write synthetic procedures."""

from __future__ import annotations

import math

import click

from ..data.procfile import MAX_APPLICATIONS
from ..runtime.wording import count as _count
from ..data.synth import DURATION_RANGE, MAX_TOTAL_SAMPLES, RATE_RANGE
from .options import FiniteFloat
from .reading import read_options, reader_options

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


def _preparation_lines(prep: dict, n_apps: int) -> list[str]:
    """The reader's decisions over the ``n_apps`` applications it passed (their totals: a
    failed application is not analysed), for ``data info``."""
    o = prep["options"]
    lines = [
        f"contact       loaded phase where F_n > {100 * o['contact']:g} % of each application's plateau "
        f"(95th percentile of |F_n|), held {_count(o['contact_hold'], 'sample')}",
        f"trimmed       {_count(prep['trimmed_before'], 'sample')} before, {prep['trimmed_after']:,} after the "
        f"loaded phase (in {prep['applications_trimmed']} of the {_count(n_apps, 'ok application')}); "
        f"{prep['n_analysed']:,} analysed",
        f"bridged       {_count(prep['n_bridged'], 'sample')} with a missing value in "
        f"{_count(prep['applications_bridged'], 'application')} (NaN/inf {prep['n_nonfinite']:,}, spikes "
        f"{prep['n_spikes']:,}, non-physical "
        f"excursions {prep['n_excursions']:,}, rows missing {prep['n_rows_inserted']:,}); longest bridged "
        f"gap {o['max_gap']:g} s",
    ]
    if prep.get("n_resampled") or prep.get("applications_resampled"):
        lines.append(f"resampled     {_count(prep['applications_resampled'], 'application')} with irregular time "
                     f"stamps onto a uniform grid; {_count(prep['n_resampled'], 'sample')} interpolated between stamps")
    if prep.get("n_duplicates"):
        lines.append(f"duplicates    {_count(prep['n_duplicates'], 'row')} dropped as exact duplicates of the row "
                     "before (the same time stamp and values) in "
                     f"{_count(prep['applications_deduplicated'], 'application')}")
    if prep["n_time_filled"]:
        lines.append(f"time stamps   {_count(prep['n_time_filled'], 'missing time stamp')} taken from the uniform grid")
    off = prep["force_offset_n"]
    estimate = (f"estimated in {_count(off['n_estimated'], 'application')}: median {off['median']:.4g} N "
                f"(min {off['min']:.4g}, max {off['max']:.4g})" if off else "not estimated (no unloaded samples)")
    policy = prep["force_offset_policy"]
    applied = prep["force_offset_applied"]
    if policy == "none":
        action = "not subtracted (--force-offset none)"
    elif policy == "auto":
        action = f"subtracted in {_count(applied['n_applications'], 'application')} (--force-offset auto)"
    else:
        action = f"{policy:.4g} N subtracted from every application (--force-offset {policy:g})"
    lines.append(f"F_n offset    {estimate}; {action}")
    for note, count in prep["notes"].items():
        if "subtracted (" not in note:   # the subtractions are the line above
            lines.append(f"  {count} × {note}")
    return lines


def _fmt_value(value) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return "–" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def _application_lines(records: list[dict]) -> list[str]:
    keys = ("id", "status", "trimmed_before", "trimmed_after", "n_analysed", "n_bridged", "n_spikes",
            "force_offset_n", "force_offset_applied_n")
    head = ("application", "status", "trim_before", "trim_after", "analysed", "bridged", "spikes",
            "offset_N", "subtracted_N")
    rows = [head] + [tuple(_fmt_value(r.get(k)) for k in keys) for r in records]
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    out = ["  " + "  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in rows]
    return ["per application"] + out


def _info_lines(summary: dict, per_application: bool, plot_out) -> list[str]:
    """The text report of `modelgen data info`: one line per item of SUMMARY (the procedure's info)."""
    r = summary["ranges"]
    lines = [
        f"file          {summary['path']} ({summary['format']}{_dialect(summary)}, sha256 {summary['sha256'][:12]})",
        f"applications  {summary['n_applications']} ({summary['n_ok']} ok, {summary['n_failed']} failed)",
        f"samples       {summary['n_samples']:,} analysed in {_count(summary['n_ok'], 'ok application')} "
        f"({_count(summary['n_rows'], 'row')} in the file)",
        f"rate          {_fmt_spread(summary['rate_hz'], 'Hz')}",
        f"duration      {_fmt_spread(summary['duration_s'], 's')} per ok application (loaded phase)",
        f"time          {_fmt_range(r['time'], 's')}",
        f"mu            {_fmt_range(r['mu'])}",
        f"temperature   {_fmt_range(r['temperature'], '°C')}"
        + (" (no temperature column in the file: analysed without it)"
           if "temperature" in summary.get("absent_columns", ()) else ""),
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
    if "profile" in summary:
        lines += _profile_lines(summary, per_application)
    lines += _preparation_lines(summary["preparation"], summary.get("n_ok", summary["n_applications"]))
    lines += _problem_lines(summary)
    if per_application:
        lines += _application_lines(summary["applications"])
    if plot_out:
        lines.append(f"plot          {plot_out}")
    return lines


#: failed applications listed one by one by ``data info``; beyond, one line per kind of problem
PROBLEM_LINES = 20


def _problem_lines(summary: dict) -> list[str]:
    """The problems: one line per failed application when there are at most
    :data:`PROBLEM_LINES`, else one line per kind (how many, and the first), and a file
    without an application that can be identified says so in one line."""
    problems = summary["problems"]
    lines = [f"problems      {len(problems) or 'none'}"]
    n_failed, kinds = summary["n_failed"], summary.get("problem_kinds")
    if n_failed > PROBLEM_LINES and kinds:
        lines += [f"  {k['kind']}: {k['count']} application(s), the first {k['first']}" for k in kinds]
        lines += [f"  {p}" for p in problems if not p.startswith("application ") or p.startswith("application ids")]
    else:
        lines += [f"  {p}" for p in problems]
    if summary["n_applications"] and not summary["n_ok"] and kinds:
        lines.append("usable        none: " + _no_usable_text(summary))
    return lines


def _no_usable_text(summary: dict) -> str:
    """``no usable application out of N (reasons: kind ×k, ...)``: nothing in the file can be
    identified."""
    shown = "; ".join(f"{k['kind']} ×{k['count']}" for k in summary["problem_kinds"][:3])
    more = len(summary["problem_kinds"]) - 3
    shown += f"; {more} other kind(s)" if more > 0 else ""
    return (f"no application of the {summary['n_applications']} can be identified (reasons: {shown}); "
            "`modelgen fit` and `modelgen run` refuse the file")


@command.command("info")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=True))
@click.option("--profile", default=None, metavar="NAME|FILE",
              help="Reading profile (TOML) of the rig's exports, or a shipped one (cetr_umt_linear, "
                   "velocity_step_rig); then FILES may be several files, folders or glob patterns.")
@click.option("--columns", default=None, metavar="NAME=COLUMN,...", help=COLUMNS_HELP)
@reader_options
@click.option("--plot", "plot_out", type=click.Path(dir_okay=False), default=None,
              help="Write an overview PNG: COF, temperature and |F_n v| over sample number (a new file, or "
                   "a figure modelgen wrote earlier: any other file is never overwritten).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON (with one record per application).")
@click.option("--per-application", "per_application", is_flag=True,
              help="Also list every application's trimmed, bridged and offset numbers.")
@click.option("--strict", is_flag=True,
              help="Exit with status 2 (one line) when no application is usable.")
def info(files, profile, columns, contact, max_gap, force_offset, plot_out, as_json, per_application, strict):
    """Validate FILES and print applications, samples, rate, ranges, the reader's decisions
    (loaded phase, bridged samples, force offset) and the problems found."""
    from .reading import open_data

    options = read_options(contact, max_gap, force_offset)
    if plot_out is not None and not str(plot_out).strip():
        from ..errors import UserError

        raise UserError("--plot: empty file name; give the figure's file name (.png), or leave the option out")
    if plot_out:
        from ..data.plot import check_plot_target

        check_plot_target(plot_out, inputs=list(files))
    proc = open_data(files, profile, columns, options)
    if strict:
        proc.require_usable()
    summary = proc.info(per_application=as_json or per_application)
    summary["sha256"] = proc.sha256
    if plot_out:
        from ..data.plot import plot_procedure

        plot_procedure(proc, plot_out)
        summary["plot"] = str(plot_out)
    if as_json:
        from ..report.write import summary_json

        click.echo(summary_json(summary), nl=False)
        return
    click.echo("\n".join(_info_lines(summary, per_application, plot_out)))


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
    click.echo(f"wrote {out} ({_count(info['n_applications'], 'application')}, {_count(info['n_rows'], 'row')}, "
               f"{info['procedure']} / {info['schedule']}, artefacts {artefacts}); ground truth {truth}")


synth.help = synth.help.replace("MAX_TOTAL_SAMPLES", f"{MAX_TOTAL_SAMPLES:,}")


def _dialect(summary: dict) -> str:
    """``", ';' separated, decimal comma, units row s - ..."`` for a CSV file that is not plain."""
    d = summary.get("csv_dialect")
    if not d:
        return ""
    separator = "tab" if d["delimiter"] == "\t" else repr(d["delimiter"])
    shown = "" if d["delimiter"] == "," else f", {separator} separated"
    shown += ", decimal comma" if d["decimal_point"] == "," else ""
    return shown + (f", units row {' '.join(u or '-' for u in d['units_row'])}" if d.get("units_row") else "")


def _profile_lines(summary: dict, per_application: bool) -> list[str]:
    """What a reading profile read: the profile, the columns, every file and its metadata."""
    prof = summary["profile"]
    lines = [f"profile       {prof['name']} ({prof['file']}): split per {prof['split']}"
             + (f" ({prof['split_column'] or prof['stroke_column']})" if prof['split_column'] or prof['stroke_column']
                else "")]
    lines += [f"  {text}" for text in prof["columns"].values()]
    lines += [f"  {note}" for note in prof["notes"]]
    if prof["absent"]:
        lines.append(f"  not in the exports (not required, not checked): {', '.join(prof['absent'])}")
    lines.append(f"files         {summary['n_files']}")
    shown = summary["files"] if per_application or len(summary["files"]) <= 10 else summary["files"][:10]
    for f in shown:
        lines.append(f"  {f['name']}: {_count(f['n_applications'], 'application')}, {f['n_ok']} ok")
        meta = {k: v for k, v in f["metadata"].items() if k != "text"}
        if meta:
            lines.append("    " + "; ".join(f"{k}: {v}" for k, v in list(meta.items())[:8])
                         + (" ..." if len(meta) > 8 else ""))
    if len(shown) < len(summary["files"]):
        lines.append(f"  ... {len(summary['files']) - len(shown)} more (--per-application lists all)")
    return lines
