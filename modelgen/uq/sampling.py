"""The sampling interval of P(stable): block bootstrap and a model of the sequence, side by side.

Two estimates of the same thing, the uncertainty of P(stable) from a finite, serially
dependent sequence of applications:

* the block bootstrap (:mod:`.bootstrap`): no model of the dependence, but it sees the
  dependence only up to its block length;
* the long-run variance of a fitted model of the sequence (:mod:`.longrun`): it
  extrapolates the memory beyond what blocks can hold, at the price of a model.

The headline interval is the **wider** of the two when the sequence determines the model
(its standard error varies by at most 50 % between sequences re-simulated from the fitted
model); otherwise the bootstrap, with words saying that memory the sequence cannot
determine may make it too narrow. The summary says which and why.
The standard error of the bootstrap at a range of fixed block lengths is kept as a
diagnostic (:func:`se_by_block_length`): a curve that still rises at the longest blocks is
memory comparable to the sequence, where the bootstrap alone understates the interval.
"""

from __future__ import annotations

import numpy as np

from . import bootstrap, longrun

#: resamples of each point of the block-length curve
CURVE_RESAMPLES = 500


def block_lengths(n: int) -> list[int]:
    """1, 2, 4, ... up to n / 3 (the longest block that leaves three per resample)."""
    out, b = [], 1
    while b <= max(1, n // 3):
        out.append(b)
        b *= 2
    return out


def se_by_block_length(margins, seed: int = 0) -> dict:
    """Moving-block bootstrap standard error of P(stable) at fixed block lengths."""
    x = np.asarray(margins, dtype=np.float64)
    n = int(np.isfinite(x).sum())
    lengths = block_lengths(n)
    se = [bootstrap.bootstrap_p_stable({"nominal": x}, n_boot=CURVE_RESAMPLES, seed=seed, method="moving-block",
                                       block_length=float(b))["nominal"]["std"] for b in lengths]
    return {"block_length": [float(b) for b in lengths], "std": [float(v) for v in se],
            "n_boot": CURVE_RESAMPLES}


def interval(margins, boot: dict, meta: dict, level: float, seed: int = 0, design=None) -> dict:
    """``results.MODEL.sampling``: the headline sampling interval of the nominal P(stable).

    ``margins``: nominal max Re (n,) in procedure order; ``boot``/``meta``: the
    :func:`.bootstrap.bootstrap_p_stable` entry of the nominal curve and its ``_meta``;
    ``design`` (n, k): the applications' design covariates (:func:`.longrun.design_features`).
    """
    model = longrun.long_run(margins, level=level, seed=seed, design=design)
    width_boot = boot["hi"] - boot["lo"]
    width_model = model.hi - model.lo if model.available else float("nan")
    use_model = bool(model.available and model.determined and width_model > width_boot)
    chosen = ({"lo": model.lo, "hi": model.hi, "std": model.std} if use_model
              else {"lo": boot["lo"], "hi": boot["hi"], "std": boot["std"]})
    if not model.available:
        why = f"block bootstrap only: no sequence model ({model.reason})"
    elif not model.determined:
        why = (f"block bootstrap; the sequence does not determine its own memory (the sequence model's standard "
               f"error of {100 * model.std:.1f} pp varies by {100 * model.se_spread:.0f} % between re-simulated "
               f"sequences), so memory longer than blocks of {meta['block_length']:g} may make this interval too "
               f"narrow")
    elif use_model:
        why = (f"the sequence model is wider than the block bootstrap: its memory of {model.memory:.3g} "
               f"applications (about {model.n_eff:.0f} effective independent applications out of {model.n}) "
               f"is longer than blocks of {meta['block_length']:g} can hold")
    else:
        why = (f"the block bootstrap (blocks of {meta['block_length']:g}) is at least as wide as the sequence "
               f"model (memory {model.memory:.3g} applications, about {model.n_eff:.0f} effective independent "
               f"applications out of {model.n})")
    return {"level": float(level), "estimate": boot["estimate"], **{k: float(v) for k, v in chosen.items()},
            "from": "sequence model" if use_model else "block bootstrap", "why": why,
            "bootstrap": {"lo": boot["lo"], "hi": boot["hi"], "std": boot["std"],
                          "method": meta["method"], "block_length": meta["block_length"]},
            "model": model.as_dict(), "se_by_block_length": se_by_block_length(margins, seed)}
