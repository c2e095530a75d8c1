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


def binomial_interval(p_hat: float, n_eff: float, level: float) -> tuple[float, float]:
    """Clopper–Pearson interval of a proportion ``p_hat`` observed on ``n_eff`` effective
    independent applications (not necessarily an integer: the beta quantiles with
    ``k = p_hat n_eff`` successes); (nan, nan) without applications."""
    from scipy.special import betaincinv   # the beta quantile; scipy.stats costs 0.7 s to import

    if not (np.isfinite(p_hat) and np.isfinite(n_eff) and n_eff > 0):
        return float("nan"), float("nan")
    a = (1.0 - level) / 2.0
    k = p_hat * n_eff
    lo = 0.0 if k <= 0 else float(betaincinv(k, n_eff - k + 1.0, a))
    hi = 1.0 if k >= n_eff else float(betaincinv(k + 1.0, n_eff - k, 1.0 - a))
    return lo, hi


def _effective_n(margins, meta: dict, model) -> float:
    """Effective independent applications: the sequence model's, else the count over the
    bootstrap's block length (a block's applications move together)."""
    if model.available and np.isfinite(model.n_eff) and model.n_eff > 0:
        return float(min(model.n_eff, model.n))
    n = float(np.isfinite(np.asarray(margins, dtype=np.float64)).sum())
    b = meta.get("block_length", 1.0)
    return n / b if np.isfinite(b) and b >= 1 else n


def interval(margins, boot: dict, meta: dict, level: float, seed: int = 0, design=None,
             model: longrun.LongRun | None = None) -> dict:
    """``results.MODEL.sampling``: the headline sampling interval of the nominal P(stable).

    ``margins``: nominal max Re (n,) in procedure order; ``boot``/``meta``: the
    :func:`.bootstrap.bootstrap_p_stable` entry of the nominal curve and its ``_meta``;
    ``design`` (n, k): the applications' design covariates (:func:`.longrun.design_features`);
    ``model``: :func:`.longrun.long_run` of these margins, level, seed and design where the
    caller computed it already (None: computed here).
    """
    if model is None:
        model = longrun.long_run(margins, level=level, seed=seed, design=design)
    width_boot = boot["hi"] - boot["lo"]
    width_model = model.hi - model.lo if model.available else float("nan")
    use_model = bool(model.available and width_model > width_boot)
    chosen = ({"lo": model.lo, "hi": model.hi, "std": model.std} if use_model
              else {"lo": boot["lo"], "hi": boot["hi"], "std": boot["std"]})
    n_eff = _effective_n(margins, meta, model)
    b_lo, b_hi = binomial_interval(boot["estimate"], n_eff, level)
    # the floor where resampling cannot show the uncertainty: no sequence model (fewer than
    # its minimum of applications: a block bootstrap of a handful), or every application on
    # one side (each resample agrees, the bootstrap interval has zero width)
    degenerate = boot["estimate"] in (0.0, 1.0)
    use_binomial = bool((not model.available or degenerate) and np.isfinite(b_hi - b_lo)
                        and b_hi - b_lo > chosen["hi"] - chosen["lo"])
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
    source = "sequence model" if use_model else "block bootstrap"
    if use_binomial:
        # a resample of few applications (or of a sequence that is all stable or all
        # unstable) cannot show how little they say: the exact interval of the count is the floor
        why = (f"the exact binomial (Clopper-Pearson) interval of {boot['estimate']:.3g} on {n_eff:.3g} effective "
               f"applications is wider than the {source} ({100 * chosen['lo']:.1f} … {100 * chosen['hi']:.1f} %); "
               + why)
        z = 1.959963984540054
        chosen = {"lo": b_lo, "hi": b_hi, "std": max(float(chosen["std"]), (b_hi - b_lo) / (2 * z))}
        source = "exact binomial"
    return {"level": float(level), "estimate": boot["estimate"], **{k: float(v) for k, v in chosen.items()},
            "from": source, "why": why, "binomial": {"lo": b_lo, "hi": b_hi, "n_eff": float(n_eff)},
            "determined": bool(model.available and model.determined),
            "bootstrap": {"lo": boot["lo"], "hi": boot["hi"], "std": boot["std"],
                          "method": meta["method"], "block_length": meta["block_length"]},
            "model": model.as_dict(), "se_by_block_length": se_by_block_length(margins, seed)}
