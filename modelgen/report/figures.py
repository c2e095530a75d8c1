"""Figures of the study as PNG bytes (matplotlib, non-interactive Agg canvas).

Every function takes plain arrays and returns the PNG file content; the caller writes it
(atomically) and embeds it in the report. Max Re values are in 1/s. Figure numbers refer
to the paper (Ostermeyer et al., Vibration 2019).
"""

from __future__ import annotations

import io

from typing import TYPE_CHECKING

import numpy as np

from ..uq.cdf import ecdf, finite

_COLORS = {"nominal": "#1f3b73", "min": "#4f9bd9", "max": "#d9534f"}
_MODEL_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")
_DPI = 110


if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _figure(width: float = 6.4, height: float = 4.2) -> Figure:
    # matplotlib is imported by the first figure drawn: the study's process hands its figures to
    # the figure workers (:mod:`.pool`) and never needs it then (0.2-0.3 s of imports)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _bins(values, n_max: int = 40) -> int | np.ndarray:
    x = finite(values)
    return int(np.clip(np.sqrt(max(x.size, 1)) * 1.5, 5, n_max))


def _hist_range(values) -> tuple[float, float] | None:
    """A histogram range for values whose spread is below the resolution of their magnitude
    (all equal, or equal to 1e-9 relative: numpy cannot make finite-sized bins there): the
    values ± max(0.5, 1e-6 |value|). None (numpy's own) otherwise."""
    x = finite(values)
    if not x.size:
        return None
    lo, hi = float(x.min()), float(x.max())
    scale = max(abs(lo), abs(hi))
    if hi - lo > 1e-9 * scale:
        return None
    half = max(0.5, 1e-6 * scale)
    return lo - half, hi + half


def _step_cdf(ax, values, **kw):
    x, F = ecdf(values)
    if x.size:
        ax.step(np.concatenate([[x[0]], x]), np.concatenate([[0.0], F]), where="post", **kw)


def mean_cof_histogram(mu_mean) -> bytes:
    """Fig. 8a: histogram of the per-application mean COF (dimensionless)."""
    fig = _figure()
    ax = fig.add_subplot()
    x = finite(mu_mean)
    ax.hist(x, bins=_bins(x), range=_hist_range(x), color=_COLORS["nominal"], alpha=0.8, edgecolor="white")
    ax.set_xlabel("mean coefficient of friction per application")
    ax.set_ylabel("applications")
    ax.set_title(f"Mean COF of {x.size} applications")
    return _png(fig)


def stability_cdfs(title: str, nominal, lower, upper, p_stable: dict) -> bytes:
    """Figs. 8b/10/14: empirical CDFs of max Re -- nominal and the two bounding curves.

    ``lower``/``upper`` are per-application smallest/largest max Re of the band;
    ``p_stable`` holds "nominal", "min", "max" (the CDFs at max Re = 0).
    """
    fig = _figure()
    ax = fig.add_subplot()
    _step_cdf(ax, lower, color=_COLORS["min"], lw=1.4, label="smallest max Re of the band")
    _step_cdf(ax, nominal, color=_COLORS["nominal"], lw=2.0, label="nominal")
    _step_cdf(ax, upper, color=_COLORS["max"], lw=1.4, label="largest max Re of the band")
    ax.axvline(0.0, color="k", lw=0.8, ls="--")
    for key, marker in (("nominal", "o"), ("min", "v"), ("max", "^")):
        ax.plot([0.0], [p_stable[key]], marker=marker, color="k", ms=6, ls="none")
    text = ("P(stable) not determined" if p_stable.get("determined", True) is False else
            "P(stable) = {:.3f}  [{:.3f}, {:.3f}]".format(p_stable["nominal"], p_stable["min"], p_stable["max"]))
    ax.text(0.02, 0.97, text, transform=ax.transAxes, va="top")
    ax.set_xlabel("max Re(\u03bb)  [1/s]")
    ax.set_ylabel("cumulative probability")
    ax.set_ylim(0.0, 1.02)
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=8)
    return _png(fig)


def parameter_histograms(title: str, params: dict[str, np.ndarray], units: dict[str, str] | None = None) -> bytes:
    """Fig. 12: one histogram per fitted friction-law parameter (arrays (n,) each)."""
    names = list(params)
    cols = min(3, max(len(names), 1))
    rows = int(np.ceil(len(names) / cols)) or 1
    fig = _figure(3.0 * cols, 2.5 * rows)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, name in zip(axes, names):
        x = finite(params[name])
        unit = (units or {}).get(name, "")
        label = f"{name} [{unit}]" if unit else name
        if x.size:
            lo, hi = np.percentile(x, [1.0, 99.0])
            pad = 0.1 * (hi - lo) if hi > lo else max(abs(lo), 1.0) * 0.1
            lo, hi = lo - pad, hi + pad
            outside = int(np.sum((x < lo) | (x > hi)))
            ax.hist(x[(x >= lo) & (x <= hi)], bins=_bins(x), range=(lo, hi),
                    color=_COLORS["nominal"], alpha=0.8, edgecolor="white")
            if outside:
                label += f"\n({outside} outside the range shown)"
        ax.set_xlabel(label)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    axes[0].set_ylabel("applications")
    fig.suptitle(title)
    return _png(fig)


def bias_terms(title: str, time, biases: dict[str, np.ndarray], units: dict[str, str] | None = None) -> bytes:
    """Figs. 9/13: bias (measured - model) over time (left) and its histogram (right).

    ``time`` (T,) in s; ``biases`` maps a signal name ("mu", "T_p") to a (T,) array.
    """
    names = list(biases)
    fig = _figure(8.0, 2.6 * len(names))
    axes = fig.subplots(len(names), 2, squeeze=False, width_ratios=[3, 1])
    t = np.asarray(time, dtype=np.float64)
    for (ax_t, ax_h), name in zip(axes, names):
        b = np.asarray(biases[name], dtype=np.float64)
        unit = (units or {}).get(name, "")
        label = f"bias of {name}" + (f" [{unit}]" if unit else "")
        ax_t.plot(t, b, lw=0.7, color=_COLORS["nominal"])
        ax_t.axhline(0.0, color="k", lw=0.6)
        ax_t.set_ylabel(label)
        ax_h.hist(finite(b), bins=30, range=_hist_range(b), orientation="horizontal", color=_COLORS["nominal"],
                  alpha=0.8)
        ax_h.set_xlabel("samples")
    axes[-1][0].set_xlabel("time [s]")
    fig.suptitle(title)
    return _png(fig)


def bias_comparison(title: str, time, biases: dict[str, np.ndarray]) -> bytes:
    """Fig. 16: COF bias of one application under each friction model (label -> (T,)).

    ``time``: (T,) s shared by every model, or label -> (T_label,) when the traces differ."""
    fig = _figure(8.0, 3.2)
    ax_t, ax_h = fig.subplots(1, 2, width_ratios=[3, 1])
    for color, (label, b) in zip(_MODEL_COLORS, biases.items()):
        b = np.asarray(b, dtype=np.float64)
        t = time[label] if isinstance(time, dict) else time
        width = np.nanmax(b) - np.nanmin(b) if np.isfinite(b).any() else float("nan")
        ax_t.plot(t, b, lw=0.7, color=color, label=f"{label} (band width {width:.3f})")
        ax_h.hist(finite(b), bins=30, range=_hist_range(b), orientation="horizontal", color=color, alpha=0.5)
    ax_t.axhline(0.0, color="k", lw=0.6)
    ax_t.set_xlabel("time [s]")
    ax_t.set_ylabel("bias of the COF")
    ax_t.legend(fontsize=8)
    ax_h.set_xlabel("samples")
    fig.suptitle(title)
    return _png(fig)


def nominal_comparison(nominal: dict[str, np.ndarray]) -> bytes:
    """Fig. 15: histograms (a) and CDFs (b) of the nominal max Re per model (label -> (n,))."""
    fig = _figure(9.0, 3.6)
    ax_h, ax_c = fig.subplots(1, 2)
    allx = np.concatenate([finite(v) for v in nominal.values()] or [np.zeros(1)])
    spread = _hist_range(allx) or ((allx.min(), allx.max()) if allx.size else None)
    bins = np.linspace(*spread, 40) if spread else 20
    for color, (label, v) in zip(_MODEL_COLORS, nominal.items()):
        ax_h.hist(finite(v), bins=bins, color=color, alpha=0.5, label=label)
        _step_cdf(ax_c, v, color=color, lw=1.6, label=label)
    for ax in (ax_h, ax_c):
        ax.axvline(0.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel("nominal max Re(\u03bb)  [1/s]")
        ax.legend(fontsize=8)
    ax_h.set_ylabel("applications")
    ax_c.set_ylabel("cumulative probability")
    ax_h.set_title("(a) histogram")
    ax_c.set_title("(b) empirical CDF")
    return _png(fig)


def band_comparison(curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> bytes:
    """Fig. 17: the three CDFs of each model in one plot (label -> (nominal, lower, upper))."""
    fig = _figure(7.0, 4.4)
    ax = fig.add_subplot()
    for color, (label, (nominal, lower, upper)) in zip(_MODEL_COLORS, curves.items()):
        _step_cdf(ax, nominal, color=color, lw=2.0, label=f"{label} nominal")
        _step_cdf(ax, lower, color=color, lw=1.0, ls="--", label=f"{label} band")
        _step_cdf(ax, upper, color=color, lw=1.0, ls="--")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("max Re(\u03bb)  [1/s]")
    ax.set_ylabel("cumulative probability")
    ax.set_ylim(0.0, 1.02)
    ax.set_title("Polymorphic uncertainty: friction models compared")
    ax.legend(fontsize=8, loc="lower right")
    return _png(fig)


def fuzzy_membership(fuzzy: dict[str, dict]) -> bytes:
    """Membership function of the fuzzy P(stable) per model, with its sampling interval.

    ``fuzzy`` maps a label to {"alpha" (m,), "lower" (m,), "upper" (m,),
    "ci": (lo, hi) or None}; the cut at alpha is [lower, upper].
    """
    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot()
    for k, (color, (label, f)) in enumerate(zip(_MODEL_COLORS, fuzzy.items())):
        a = np.asarray(f["alpha"], dtype=np.float64)
        lo = np.asarray(f["lower"], dtype=np.float64)
        hi = np.asarray(f["upper"], dtype=np.float64)
        order = np.argsort(a)
        xs = np.concatenate([lo[order], hi[order][::-1]])
        ys = np.concatenate([a[order], a[order][::-1]])
        ax.plot(xs, ys, color=color, lw=1.8, marker="o", ms=3, label=f"{label} fuzzy P(stable)")
        ax.fill(xs, ys, color=color, alpha=0.15)
        ci = f.get("ci")
        if ci is not None:
            y = -0.06 - 0.05 * k
            ax.plot(ci, [y, y], color=color, lw=4, alpha=0.6, solid_capstyle="butt",
                    label=f"{label} 95 % sampling interval of nominal")
    ax.set_xlabel("P(stable)")
    ax.set_ylabel("membership \u03b1")
    ax.set_ylim(-0.06 - 0.05 * len(fuzzy), 1.05)
    lo_x, hi_x = ax.get_xlim()
    pad = 0.05 * max(hi_x - lo_x, 0.02)
    ax.set_xlim(max(0.0, lo_x - pad), min(1.0, hi_x + pad))
    ax.set_title("P(stable) as a fuzzy number")
    ax.legend(fontsize=8, loc="upper left")
    return _png(fig)


def sampling_se(sampling: dict[str, dict]) -> bytes:
    """Bootstrap standard error of P(stable) against the block length, per model, with the
    chosen block length and the sequence model's standard error (``results.MODEL.sampling``)."""
    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot()
    for color, (label, s) in zip(_MODEL_COLORS, sampling.items()):
        curve = s["se_by_block_length"]
        b, se = np.asarray(curve["block_length"]), 100.0 * np.asarray(curve["std"])
        ax.plot(b, se, color=color, marker="o", ms=4, lw=1.5, label=f"{label}: block bootstrap")
        boot = s["bootstrap"]
        ax.plot([boot["block_length"]], [100.0 * boot["std"]], color=color, marker="o", ms=10, mfc="none")
        model = s["model"]
        if model.get("available"):
            settled = model.get("determined", True)
            ax.axhline(100.0 * model["std"], color=color, ls="--" if settled else ":", lw=1.2,
                       label=f"{label}: sequence model (memory {model['memory']:.3g})"
                             + ("" if settled else ", not determined by the sequence"))
    ax.set_xscale("log", base=2)
    ax.set_xlabel("block length [applications]")
    ax.set_ylabel("standard error of P(stable) [pp]")
    ax.set_title("Sampling uncertainty against the block length")
    ax.legend(fontsize=8, loc="upper left")
    return _png(fig)


def time_scale_sweep(title: str, sweep: dict) -> bytes:
    """P(stable) (left) and max Re (right, median and 5-95 % band over applications) against
    the factor ``f`` of the friction law's rates relative to the mechanics (log axis).

    ``sweep``: ``results.MODEL.time_scale_sweep`` ("factors", "p_stable", "max_real" with
    "median"/"q05"/"q95" lists, 1/s; "frozen_limit" or None: the constant coefficient at mu_0).
    """
    fig = _figure(9.0, 3.8)
    ax_p, ax_r = fig.subplots(1, 2)
    f = np.asarray(sweep["factors"], dtype=np.float64)
    p = np.asarray([np.nan if v is None else v for v in sweep["p_stable"]], dtype=np.float64)
    mr = {k: np.asarray([np.nan if v is None else v for v in sweep["max_real"][k]], dtype=np.float64)
          for k in ("median", "q05", "q95")}
    ax_p.semilogx(f, p, marker="o", color=_COLORS["nominal"], lw=1.8, label="dynamic law")
    phys_band = (sweep.get("physical_time_scale") or {}).get("factor_band")
    if phys_band:
        f_lo = min(float(f.min()), phys_band[0] / 2.0)
        ax_p.set_xlim(f_lo, float(f.max()) * 2.0)
        ax_r.set_xlim(f_lo, float(f.max()) * 2.0)
    ax_r.fill_between(f, mr["q05"], mr["q95"], color=_COLORS["min"], alpha=0.25, label="5-95 % of applications")
    ax_r.semilogx(f, mr["median"], marker="o", color=_COLORS["nominal"], lw=1.8, label="median")
    frozen = sweep.get("frozen_limit")
    phys = sweep.get("physical_time_scale") or {}
    if phys.get("available"):
        lo, hi = phys["factor_band"]
        for ax in (ax_p, ax_r):
            ax.axvspan(lo, hi, color="0.85", alpha=0.6, lw=0,
                       label=f"physical time scale, brake squealing at "
                             f"{phys['squeal_band_hz'][0] / 1e3:g}-{phys['squeal_band_hz'][1] / 1e3:g} kHz")
        ax_p.plot(phys["factor_band"], phys["p_stable_band"], ls="none", marker="s", ms=4, color="0.3")
        if phys.get("factor"):
            ax_p.plot([phys["factor"]], [phys["p_stable"]], ls="none", marker="D", ms=6, color="0.1")
            for ax in (ax_p, ax_r):
                ax.axvline(phys["factor"], color="0.2", lw=1.2, ls="-.",
                           label=f"this brake ({phys['brake_frequency_hz']:g} Hz): f = {phys['factor']:.2g}")
    if frozen:
        ax_p.axhline(frozen["p_stable"], color=_COLORS["max"], ls="--", lw=1.2,
                     label=f"frozen friction (constant μ₀): {frozen['p_stable']:.3f}")
        fm = frozen["max_real"]
        if fm.get("median") is not None:
            ax_r.axhline(fm["median"], color=_COLORS["max"], ls="--", lw=1.2, label="frozen friction, median")
    for ax in (ax_p, ax_r):
        ax.axvline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xlabel("friction-law rates × f (relative to the mechanics)")
        ax.legend(fontsize=7, loc="best")
    ax_r.axhline(0.0, color="k", lw=0.6)
    ax_p.set_ylabel("P(stable)")
    ax_r.set_ylabel("max Re(\u03bb)  [1/s]")
    ax_p.set_title("(a) P(stable); f = 1: the study")
    ax_r.set_title("(b) max Re over applications")
    fig.suptitle(title)
    return _png(fig)


def reference_sensitivity(title: str, sweep: dict) -> bytes:
    """P(stable) against the reference value q_ref of the similarity (log axis), the median
    choice marked and the other operating-point choices as horizontal lines.

    ``sweep``: ``results.MODEL.reference_sensitivity`` ("q_ref", "p_stable", "q_median",
    "quantity", "choices": {choice: {"p_stable"}}).
    """
    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot()
    q = np.asarray(sweep["q_ref"], dtype=np.float64)
    p = np.asarray([np.nan if v is None else v for v in sweep["p_stable"]], dtype=np.float64)
    ax.semilogx(q, p, marker="o", color=_COLORS["nominal"], lw=1.8, label="one reference value for all applications")
    median = sweep["q_median"]
    k = int(np.argmin(np.abs(q - median)))
    ax.plot([q[k]], [p[k]], marker="s", ms=9, color=_COLORS["max"], ls="none", label="median (default)")
    styles = {"per-application": ":", "model": "-."}
    for choice, style in styles.items():
        value = sweep.get("choices", {}).get(choice, {}).get("p_stable")
        if value is not None:
            ax.axhline(value, color="k", ls=style, lw=1.0, label=f"{choice}: {value:.3f}")
    ax.set_xlabel(f"reference value q_ref of {sweep.get('quantity') or 'the matched quantity'} (tribometer units)")
    ax.set_ylabel("P(stable)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    return _png(fig)
