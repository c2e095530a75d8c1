"""Write a study's outputs into a folder: summary.json, applications.csv, PNG figures,
report.html. Every file is written atomically (temporary file + ``os.replace``); the
``run`` command writes them into a staging folder that replaces the output folder as a
whole (:class:`modelgen.runtime.atomic.StagedFolder`, which also writes the folder's provenance
marker, :mod:`modelgen.runtime.provenance`)."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import figures as F
from .pool import FigurePool, _Drawing, draw
from ..runtime.atomic import write_bytes, write_text
from ..runtime.jsonsafe import json_safe
from ..data.validate import READER_COLUMNS
from .html import FigureItem, render

_BASE_COLUMNS = ["model", "application", "status", "strategy", "reason", "mu_mean", "mu_min", "mu_max"]
_TAIL_COLUMNS = ["max_re_nominal", "max_re_min", "max_re_max", "stable_nominal"]
def summary_json(summary: dict) -> str:
    """The summary as indented, key-ordered-as-built JSON text (NaN written as null)."""
    return json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n"


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v)) if math.isfinite(v) else ""
    return str(v)


def _extra_columns(result) -> list[str]:
    """Columns the study's add-on analyses give per application (``ModelStudy.columns``):
    ``scale_factor`` (tribometer -> model), ``mu0`` and ``max_re_frozen`` (the law's steady
    coefficient and the constant law there), ``max_re_id_*`` and ``stable_id_share`` (the
    identification uncertainty of max Re), in the order first seen."""
    cols: list[str] = []
    for ms in result.models.values():
        cols += [c for c in getattr(ms, "columns", {}) if c not in cols]
    return cols


def _columns(result, taken: set[str]) -> tuple[list[str], list[str], dict[str, str]]:
    """Band columns, parameter columns (with ``<name>_model`` for rescaled laws) and the
    column of each law parameter: its name, or ``parameter_<name>`` when the name (or its
    ``_model`` column) is one of the study's own columns ``taken`` or a band column (a law
    parameter ``mu0`` beside the add-on column ``mu0``: both were one key of the row, and the
    parameter's estimate was replaced by the steady coefficient)."""
    param_cols: list[str] = []
    band_cols: list[str] = []
    for ms in result.models.values():
        for output in ms.summary.get("bands", []):
            band_cols += [c for c in (f"band_{output}_lo", f"band_{output}_hi") if c not in band_cols]
    taken = taken | set(band_cols)
    names: dict[str, str] = {}
    for ms in result.models.values():
        rescaled = "similarity" in ms.summary
        for k in ms.parameter_names:
            column = names.setdefault(k, f"parameter_{k}" if {k, f"{k}_model"} & taken else k)
            param_cols += [c for c in (column, f"{column}_model" if rescaled else None) if c and c not in param_cols]
        if ms.fe is not None:
            param_cols += [c for c in ms.fe.columns() if c not in param_cols]
    return band_cols, param_cols, names


def _row(ms, i: int, rec, names: dict[str, str]) -> dict:
    # several relaxing steady states at the operating point: every row says so
    from ..lawsim.roots import steady_ambiguity

    ambiguity = steady_ambiguity(getattr(getattr(ms, "model", None), "facts", None) and
                                 getattr(ms.model.facts, "steady_alternatives", None) or [])
    row = {"model": ms.name, "application": rec.application, "status": rec.status,
           "strategy": rec.strategy, "reason": "; ".join(t for t in (rec.reason, ambiguity) if t)}
    row.update({k: rec.coulomb.get(k) for k in ("mu_mean", "mu_min", "mu_max")})
    for output, (lo, hi) in rec.bands.items():
        row[f"band_{output}_lo"], row[f"band_{output}_hi"] = lo, hi
    rescaled = "similarity" in ms.summary
    for k in ms.parameter_names:
        row[names[k]] = rec.params.get(k)
        if rescaled:
            row[f"{names[k]}_model"] = ms.params_model[k][i]
    if ms.fe is not None:
        row.update(ms.fe.row(rec.application))
    nominal = ms.nominal[i]
    row["max_re_nominal"], row["max_re_min"], row["max_re_max"] = nominal, ms.lower[i], ms.upper[i]
    row["stable_nominal"] = bool(nominal < 0) if np.isfinite(nominal) else None
    for name, values in getattr(ms, "columns", {}).items():
        row[name] = values[i]
    row.update(getattr(rec, "adequacy", {}) or {})
    return row


def _adequacy_columns(result) -> list[str]:
    """The per-application adequacy statistics (``adequacy_r2_<output>``,
    ``adequacy_structured_<output>``, ``adequacy_runs_<output>``), in the order first seen."""
    cols: list[str] = []
    for ms in result.models.values():
        for rec in ms.records:
            cols += [c for c in (getattr(rec, "adequacy", {}) or {}) if c not in cols]
    return cols


def application_rows(result) -> tuple[list[str], list[dict]]:
    """Columns and rows of applications.csv: one row per model and application.

    Law parameters are in tribometer units (as identified) with the model-unit value in
    ``<name>_model`` for laws that are rescaled (their ``[similarity]``); bands per band
    output ``band_<output>_lo/hi``; max Re in 1/s; then the reader's decisions about the
    application (:data:`~modelgen.data.validate.READER_COLUMNS`: rows trimmed outside the
    loaded phase, samples bridged, force offset estimated and subtracted, N). Matrix models
    with an aleatory operating range add its value per application (e.g. ``Omega``).
    """
    extra, adequacy = _extra_columns(result), _adequacy_columns(result)
    band_cols, param_cols, names = _columns(result, {*_BASE_COLUMNS, *_TAIL_COLUMNS, *extra, *adequacy,
                                                     *READER_COLUMNS})
    reader = getattr(result, "reader", {})
    rows = [{**_row(ms, i, rec, names), **reader.get(rec.application, {})}
            for ms in result.models.values() for i, rec in enumerate(ms.records)]
    return _BASE_COLUMNS + band_cols + param_cols + _TAIL_COLUMNS + extra + adequacy + list(READER_COLUMNS), rows


def applications_csv(result) -> str:
    columns, rows = application_rows(result)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_fmt(row.get(c)) for c in columns])
    return buf.getvalue()


def build_figures(result, pool: FigurePool | None = None) -> list[FigureItem]:
    """All figures of the study in report order (paper figure numbers in the titles), drawn
    by ``pool``'s worker processes when one is given, else in this process (the same PNG
    bytes either way)."""
    return draw(_figure_items(result), pool)


def prefetch_figures(stages, pool: FigurePool) -> None:
    """Let ``pool`` draw the figures whose inputs are ready as the study goes on, while this
    process computes the rest: the comparison of the models' max Re curves once the
    ``stability`` stage has them, the CDFs, parameters and sampling figures once the
    ``statistics`` stage has their summaries (``stages.published["studies"]``). The report
    takes a prefetched figure only if its drawing is still the same
    (:meth:`FigurePool.prefetch`), so the files are those drawn at the end."""

    def comparisons():
        models = stages.published.get("studies") or {}
        if len(models) > 1:
            pool.prefetch([it.png for it in _comparison_items(models, {})])

    def summaries():
        models = stages.published.get("studies") or {}
        if models:
            pool.prefetch([it.png for it in _cdf_items(models) + _parameter_items(models) + _sampling_items(models)])

    stages.after("stability", comparisons)
    stages.after("statistics", summaries)


def _figure_items(result) -> list[FigureItem]:
    """The figures of :func:`build_figures` with a :class:`_Drawing` in place of each PNG."""
    models = result.models
    items = [_mean_cof_item(result)]
    items += _cdf_items(models)
    items += _parameter_items(models)
    items += _map_items(models)
    items += _bias_items(models, result.example)
    if len(models) > 1:
        items += _comparison_items(models, result.example)
    items += _similarity_figures(models)
    items += _sampling_items(models)
    return items


def _mean_cof_item(result) -> FigureItem:
    """The histogram of the mean COF per application (the Coulomb law's study input)."""
    n_used = int(np.isfinite(result.mean_cof).sum())
    return FigureItem(
        "mean_cof_histogram.png", "Mean coefficient of friction per application (paper Fig. 8a)",
        f"Histogram of the mean measured COF of each of the {n_used} applications: the Coulomb law's "
        "parameter and the aleatory input of its study.", _Drawing(F.mean_cof_histogram, result.mean_cof))


def _cdf_items(models: dict) -> list[FigureItem]:
    """Per model: the nominal and bounding CDFs of max Re with P(stable) in the caption."""
    items: list[FigureItem] = []
    for name, ms in models.items():
        p = ms.summary["p_stable"]
        items.append(FigureItem(
            f"cdf_{name}.png", f"{ms.label}: empirical CDFs of max Re(λ) (paper Figs. 8b, 10, 14)",
            "Nominal curve: the fitted law of each application. Bounding curves: per application the "
            "smallest and largest max Re over the corners of its model-error band. "
            + (f"The curves at max Re = 0 give P(stable) = {p['nominal']:.3f} with the α = 0 interval "
               f"[{p['min']:.3f}, {p['max']:.3f}]." if p.get("determined", True) else
               (ms.summary["adequacy"].get("sentence") or "P(stable) is not determined.")),
            _Drawing(F.stability_cdfs, f"{ms.label} friction model", ms.nominal, ms.lower, ms.upper, p)))
    return items


def _parameter_items(models: dict) -> list[FigureItem]:
    """Per model with identified parameters: their histograms."""
    items: list[FigureItem] = []
    for name, ms in models.items():
        if "similarity" in ms.summary or ms.summary.get("friction_law_states"):
            items.append(FigureItem(
                f"parameters_{name}.png", f"{ms.label}: identified parameters (paper Fig. 12)",
                "Histograms of the friction-law parameters identified per application, in model units "
                "(the aleatory input of the study).",
                _Drawing(F.parameter_histograms, f"{ms.label} law parameters", ms.params_model, ms.units)))
    return items


def _map_items(models: dict) -> list[FigureItem]:
    """Per model with an FE stability map: its figure."""
    items: list[FigureItem] = []
    for name, ms in models.items():
        if ms.fe is not None and ms.fe.map is not None:
            items.append(_map_item(name, ms))
    return items


def _bias_items(models: dict, ex: dict) -> list[FigureItem]:
    """Per model with bias terms in the example application: their trace and histogram."""
    items: list[FigureItem] = []
    for name, ms in models.items():
        b = ex.get("biases", {}).get(name)
        if b:
            items.append(FigureItem(
                f"bias_{name}.png", f"{ms.label}: bias terms of application #{ex['application']} "
                                    f"(paper Figs. 9, 13)",
                "Measured minus modelled signal over the application (left) and its histogram (right). "
                "The range of the bias is the application's model-error band.",
                _Drawing(F.bias_terms, f"{ms.label}, application #{ex['application']}", _time_of(ex, name), b,
                             _units(ms))))
    return items


def _comparison_items(models: dict, ex: dict) -> list[FigureItem]:
    """The figures comparing two or more friction models (nominal, COF bias, bands)."""
    items: list[FigureItem] = []
    items.append(FigureItem(
        "comparison_nominal.png", "Nominal max Re(λ) of the friction models (paper Fig. 15)",
        "Histograms and CDFs of the nominal max Re: the aleatory part of the uncertainty per model.",
        _Drawing(F.nominal_comparison, {ms.label: ms.nominal for ms in models.values()})))
    mu_bias = {models[n].label: b["mu"] for n, b in ex.get("biases", {}).items() if "mu" in b}
    if len(mu_bias) > 1:
        items.append(FigureItem(
            "comparison_bias.png", f"COF bias of application #{ex['application']} (paper Fig. 16)",
            "The constant Coulomb COF cannot follow the time dependence of the measured COF; a law "
            "with friction dynamics leaves a smaller, even bias and so a narrower band.",
            _Drawing(F.bias_comparison, f"application #{ex['application']}",
                              {models[n].label: _time_of(ex, n) for n in ex.get("biases", {})}, mu_bias)))
    items.append(FigureItem(
        "comparison_bands.png", "Polymorphic uncertainty of the friction models (paper Fig. 17)",
        "Nominal and bounding CDFs of each model in one plot: the gap between a model's dashed curves "
        "at max Re = 0 is its model-error interval of P(stable).",
        _Drawing(F.band_comparison, {ms.label: (ms.nominal, ms.lower, ms.upper) for ms in models.values()})))
    return items


def _determined(ms) -> bool:
    """Whether the model's P(stable) is determined: the figures that plot a P(stable) (its fuzzy
    membership, its standard error, the sweeps) leave out one that is not (a minority of usable
    applications; the report says so in its place)."""
    return (ms.summary.get("p_stable") or {}).get("determined", True) is not False


def _sampling_items(models: dict) -> list[FigureItem]:
    """P(stable) as a fuzzy number and its sampling standard error against the block length."""
    items: list[FigureItem] = []
    fz = {}
    models = {name: ms for name, ms in models.items() if _determined(ms)}
    if not models:
        return items
    for ms in models.values():
        s = ms.summary
        ci = s["sampling"]
        fz[ms.label] = {"alpha": s["fuzzy"]["alpha"], "lower": s["fuzzy"]["lower"],
                        "upper": s["fuzzy"]["upper"], "ci": (ci["lo"], ci["hi"])}
    items.append(FigureItem(
        "fuzzy_p_stable.png", "P(stable) as a fuzzy number",
        "Membership function of P(stable) from the α-cuts of the model-error bands (transformation-method "
        "grid over each band); bars: the sampling interval of the nominal value from the finite, serially "
        "dependent sequence of applications (the wider of block bootstrap and sequence model).",
        _Drawing(F.fuzzy_membership, fz)))
    items.append(FigureItem(
        "sampling_se.png", "Standard error of P(stable) against the bootstrap block length",
        "Moving-block bootstrap standard error at fixed block lengths (points), the block length the study "
        "chose (ring) and the sequence model's standard error (dashed; dotted where the sequence does not "
        "determine the model's memory, which then reports its upper, 90 % posterior value). A curve that "
        "still rises at the longest blocks is memory comparable to the sequence: there the bootstrap alone "
        "understates the interval and the sequence model sets the headline.",
        _Drawing(F.sampling_se, {ms.label: ms.summary["sampling"] for ms in models.values()})))
    return items


def _time_of(example: dict, model: str):
    """The time axis of one model's bias trace (its own when the laws were fitted on different grids)."""
    return example.get("times", {}).get(model, example["time"])


def _similarity_figures(models: dict) -> list[FigureItem]:
    """The time-scale sweep and the reference-value sensitivity of every model that has them."""
    items = []
    for name, ms in models.items():
        if not _determined(ms):
            continue
        sweep = ms.summary.get("time_scale_sweep") or {}
        if sweep.get("available"):
            frozen = sweep.get("frozen_limit")
            items.append(FigureItem(
                f"time_scale_{name}.png", f"{ms.label}: friction time scale against the mechanics",
                "The friction law's rates multiplied by f relative to the brake model's mechanics (f = 1: the law "
                "as identified on the tribometer, the study's result). Small f: the friction state cannot follow "
                "the vibration"
                + (f" and the result tends to the frozen-friction limit (dashed: a constant coefficient at the law's "
                   f"steady state μ₀, P(stable) = {frozen['p_stable']:.3f})"
                   if frozen and math.isfinite(frozen.get("p_stable") or float("nan")) else "")
                + "; large f: the coefficient follows its steady-state characteristic at once.",
                _Drawing(F.time_scale_sweep, f"{ms.label} law: rates × f", sweep), section="similarity"))
        ref = ms.summary.get("reference_sensitivity") or {}
        if ref.get("available"):
            items.append(FigureItem(
                f"reference_sensitivity_{name}.png", f"{ms.label}: P(stable) against the similarity's reference value",
                f"Every application's law mapped with one factor s = q_model / q_ref for a range of q_ref "
                f"({ref.get('quantity')}, tribometer units, over the applications' own range); the square marks the "
                "median (the default), the lines the other operating-point choices.",
                _Drawing(F.reference_sensitivity, f"{ms.label} law: reference value of the similarity", ref),
                section="similarity"))
    return items


def _map_item(name: str, ms) -> FigureItem:
    """The stability map of a matrix model (max Re over the operating range × the coefficient)."""
    from ..fe.stability import map_figure

    smap, fe = ms.fe.map, ms.summary.get("fe", {})
    reduced = fe.get("reduced", {})
    check = reduced.get("check", {})
    x, y = smap.names
    span = (f"{x} over {smap.x.min():.4g} … {smap.x.max():.4g}" if x else "the one operating point") + \
        f" and {y} over {smap.y.min():.4g} … {smap.y.max():.4g} (the range the applications span)"
    error = (f" Its relative eigenvalue error at {len(check.get('points', []))} held-back study sets was at most "
             f"{check['error_max']:.1e} (max Re within {check['max_real_error_max']:.2g} 1/s)."
             if check.get("points") else " Its error is not measured (no held-back full solves).")
    caption = (f"max Re λ of the region eigenvalues over {span}; other parameters at the study set of median "
               f"coefficient. Black line: the stability boundary Re = 0. Right: frequency (kHz) of every unstable "
               f"eigenvalue on the grid, coloured by its growth rate. Evaluated with the reduced model "
               f"(d = {reduced.get('dimension')}).{error}")
    title = f"{ms.label}: stability map of the FE brake"
    return FigureItem(f"stability_map_{name}.png", title, caption, _Drawing(map_figure, smap, title))


def _units(ms) -> dict:
    """Units of the band outputs of a model (for the bias figure axes)."""
    return {k: u for k, u in ms.output_units.items() if u not in ("", "-")}


def _coefficient_output(ms) -> str:
    """The name of a model's coefficient among its law's outputs (``mu``, or a state ``z``)."""
    law = getattr(getattr(ms.model, "spec", None), "law", None)
    return law.coefficient_output if law is not None else "mu"


def failures(result) -> list[dict]:
    """Excluded (model, application, reason) rows for the report."""
    return [{"model": ms.name, "application": r.application, "reason": r.reason}
            for ms in result.models.values() for r, v in zip(ms.records, np.isfinite(ms.nominal)) if not v]


def write_outputs(result, out_dir: str | Path, equations=None, pool: FigurePool | None = None) -> dict[str, Path]:
    """Write every output file of ``result`` into ``out_dir``; returns name -> path.

    ``equations``: model -> [(title, text)] for the report, or a function returning that
    (called while ``pool``, a :class:`FigurePool`, draws the figures)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    items = _figure_items(result)
    pending = pool.submit([it.png for it in items]) if pool is not None else None
    equations = equations() if callable(equations) else equations
    csv_text = applications_csv(result)
    pngs = pending.result() if pending is not None else [d() for d in (it.png for it in items)]
    figs = [replace(it, png=png) for it, png in zip(items, pngs)]
    for fig in figs:
        paths[fig.name] = write_bytes(out / fig.name, fig.png)
    result.summary["outputs"] = ["summary.json", "applications.csv", "report.html"] + [f.name for f in figs]
    paths["applications.csv"] = write_text(out / "applications.csv", csv_text)
    labels = {n: ms.label for n, ms in result.models.items()}
    html = render(json_safe(result.summary), figs, equations or {}, labels, failures(result),
                  coefficients={n: _coefficient_output(ms) for n, ms in result.models.items()})
    paths["report.html"] = write_text(out / "report.html", html)
    paths["summary.json"] = write_text(out / "summary.json", summary_json(result.summary))
    return paths
