"""The sampling interval of P(stable): block bootstrap and a model of the sequence, side by side.

Two estimates of the same thing, the uncertainty of P(stable) from a finite, serially
dependent sequence of applications:

* the block bootstrap (:mod:`.bootstrap`): no model of the dependence, but it sees the
  dependence only up to its block length;
* the long-run variance of a fitted model of the sequence (:mod:`.longrun`): it
  extrapolates the memory beyond what blocks can hold, at the price of a model; its
  interval is a t interval with the degrees of freedom its posterior leaves the variance.

The headline interval is the **wider** of the two. When the sequence does not determine its
own memory (the posterior of the model's standard error spans more than a factor
``longrun.MAX_SE_BAND`` between its 10 % and 90 % quantiles) the model's interval is built
from the upper (90 %) quantile instead, so the headline is not a narrow interval the data
cannot back, and the words say that the memory is not determined. The summary says which
and why.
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
    use_model = bool(model.available and width_model > width_boot)
    chosen = ({"lo": model.lo, "hi": model.hi, "std": model.std} if use_model
              else {"lo": boot["lo"], "hi": boot["hi"], "std": boot["std"]})
    if not model.available:
        why = f"block bootstrap only: no sequence model ({model.reason})"
    else:
        quantile = (f"t quantile with {model.dof:.2g} degrees of freedom" if np.isfinite(model.dof)
                    else "normal quantile")
        memory = (f"memory {model.memory:.3g} applications, about {model.n_eff:.0f} effective independent "
                  f"applications out of {model.n}, {quantile}")
        if use_model:
            why = (f"the sequence model is wider than the block bootstrap (blocks of {meta['block_length']:g}): "
                   f"{memory}")
        else:
            why = (f"the block bootstrap (blocks of {meta['block_length']:g}) is at least as wide as the sequence "
                   f"model ({memory})")
        if not model.determined:
            why += (f"; NOT DETERMINED: the sequence does not determine its own memory (the model's standard error "
                    f"lies between {100 * model.se_band[0]:.1f} and {100 * model.se_band[1]:.1f} pp, a factor "
                    f"{model.se_spread:.1f}), so the model's interval uses the upper value")
    return {"level": float(level), "estimate": boot["estimate"], **{k: float(v) for k, v in chosen.items()},
            "from": "sequence model" if use_model else "block bootstrap", "why": why,
            "determined": bool(model.available and model.determined),
            "bootstrap": {"lo": boot["lo"], "hi": boot["hi"], "std": boot["std"],
                          "method": meta["method"], "block_length": meta["block_length"]},
            "model": model.as_dict(), "se_by_block_length": se_by_block_length(margins, seed)}
