"""Overview plot of a whole procedure, as the paper's Fig. 6: COF and temperature over
sample number, plus the load-speed product |F_n v| (not the friction power mu F_n v).

The samples are streamed and reduced to a min/max envelope of about ``bins`` bins, so
the plot costs the same for 2.3 million or 23 million samples.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..runtime.atomic import atomic_path
from ..errors import UserError
from ..runtime.wording import count


def _envelope(values: np.ndarray, width: int):
    n = len(values)
    starts = np.arange(0, n, width)
    with np.errstate(all="ignore"):
        v = np.where(np.isfinite(values), values, np.nan)
        if np.isnan(v).all():
            nan = np.full(len(starts), np.nan)
            return starts, nan, nan, nan
        lo = np.fmin.reduceat(v, starts)
        hi = np.fmax.reduceat(v, starts)
        counts = np.add.reduceat(np.isfinite(v).astype(float), starts)
        mean = np.add.reduceat(np.nan_to_num(v), starts) / np.where(counts > 0, counts, np.nan)
    return starts, lo, hi, mean


def check_plot_target(out, inputs=()) -> None:
    """Refuse a plot destination that cannot be written or must not be, before any work: a
    folder, a path under a file, a folder without write permission, a special file system
    (a real probe, a temporary file created and removed beside the target, decides); one of
    ``inputs`` (the measurement file); a symbolic link (writing would go through it to the
    file it names, a modelgen figure or not); an existing file that is not a figure modelgen
    wrote (:func:`modelgen.runtime.provenance.is_modelgen_figure`: never overwrite a user's file)."""
    from ..runtime.provenance import is_modelgen_figure

    out = Path(out)
    try:
        if out.is_dir():
            raise UserError("--plot: is a directory (give a .png file name)", source=str(out))
        if out.exists() and not out.is_file():
            raise UserError("--plot: not a regular file", source=str(out))
        for given in inputs:
            if out.exists() and Path(given).exists() and os.path.samefile(out, given):
                raise UserError(f"--plot: is the measurement file {os.fspath(given)!r}; give another file name",
                                source=str(out))
        if out.is_symlink():
            raise UserError(_symlink_refusal(out), source=str(out))
        if out.exists() and not is_modelgen_figure(out):
            raise UserError("--plot: the file exists and is not a figure modelgen wrote; give a new file name "
                            "(modelgen never overwrites a file of yours)", source=str(out))
        parent = out.parent
        parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{out.name[:40]}.", suffix=".probe", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserError(f"--plot: cannot write here ({exc.strerror or exc})", source=str(out)) from None


def _symlink_refusal(out: Path) -> str:
    """The one-line reason a ``--plot`` destination that is a symbolic link is refused."""
    target = os.readlink(out)
    pointed = f"to {target!r}" if out.exists() else f"to {target!r}, which does not exist"
    return (f"--plot: is a symbolic link ({pointed}); modelgen does not write a figure through a link "
            "(it would change the file the link names): give the figure's own path or a new file name")


def plot_procedure(procedure, out, bins: int = 4000) -> Path:
    """Write the overview PNG of ``procedure`` (a :class:`~modelgen.data.read.Procedure`).

    Three stacked panels over the global sample number: (a) COF, (b) temperature in °C,
    (c) load-speed product |F_n v| in W; min/max envelope per bin with the bin mean as a
    line; every row of the file (as measured); failed applications shaded orange, the
    samples trimmed outside the loaded phases grey. Returns the output path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..runtime.provenance import figure_metadata

    out = Path(out)
    total = sum(a.n_samples for a in procedure.index)
    width = max(1, math.ceil(total / bins))
    series = {"mu": [], "temperature": [], "power": []}
    x_parts, failed, trimmed = [], [], []
    offset = 0
    for summary, app in zip(procedure.index, procedure.applications(analysed=False)):
        data = {"mu": app.mu, "temperature": app.temperature, "power": app.power}
        for name, values in data.items():
            starts, lo, hi, mean = _envelope(values, width)
            series[name].append((lo, hi, mean))
        x_parts.append(offset + starts)
        if app.status != "ok":
            failed.append((offset, offset + app.n_samples))
        # the file's rows are drawn: the spans are positions among them (trimmed_before/after
        # count the rows without the dropped duplicates, which shifted the shading by them)
        if summary.preparation is not None:
            trimmed.extend((offset + a, offset + b) for a, b in summary.preparation.not_analysed_rows())
        offset += app.n_samples
    x = np.concatenate(x_parts) if x_parts else np.zeros(0)

    labels = {"mu": "COF μ (–)", "temperature": "temperature (°C)", "power": "|F_n v| (W)"}
    fig, axes = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 1.6]})
    for ax, (name, parts), color in zip(axes, series.items(), ("tab:blue", "tab:red", "tab:gray")):
        lo, hi, mean = (np.concatenate([p[i] for p in parts]) if parts else np.zeros(0)
                        for i in range(3))
        ax.fill_between(x, lo, hi, color=color, alpha=0.35, linewidth=0, step="post")
        ax.plot(x, mean, color=color, linewidth=0.6)
        ax.set_ylabel(labels[name])
        ax.grid(alpha=0.3)
        for a, b in failed:
            ax.axvspan(a, b, color="orange", alpha=0.3, linewidth=0)
        for a, b in trimmed:
            ax.axvspan(a, b, color="0.6", alpha=0.25, linewidth=0)
    axes[0].set_title(f"{procedure.path.name}: {count(len(procedure.index), 'application')}, "
                      f"{count(total, 'sample')}" + (f", {len(failed)} failed (shaded)" if failed else "")
                      + (" (grey: outside the loaded phase, not analysed)" if trimmed else ""))
    axes[-1].set_xlabel("sample number")
    fig.tight_layout()
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, dpi=110, format="png", metadata=figure_metadata())
    except OSError as exc:
        raise UserError(f"cannot write plot: {exc.strerror or exc}", source=str(out)) from None
    finally:
        plt.close(fig)
    return out
