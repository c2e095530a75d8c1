"""The study's two add-on analyses of one model, wired from its per-application records.

* :func:`extremes_check`: the global check of the alpha-cut extremes
  (:func:`.extremes.refine_extremes`): from the best grid point of every application and
  alpha-level a bounded quasi-Newton search over the cut's box of band shifts, with the
  law refitted to the shifted data at every point it visits. The refits use the refit
  data each fit carries (:class:`~modelgen.identify.equation_error.ShiftedRefit` of an
  equation-error fit, solved for all applications at once by
  :class:`~modelgen.identify.equation_error.BatchRefit`; the constant coefficient's
  ``mean + shift``); a law refitted by Gauss-Newton per point (the least-squares
  strategies) has none, and the check is skipped for it with that reason.
* :func:`identification`: the identification uncertainty of every application's
  parameters (their covariance from the estimator) propagated to max Re
  (:mod:`.propagation`), linearised and by seeded draws, reported beside the model-error
  band and combined with its alpha-cuts as an interval sum.

Both evaluate max Re in the driver, in model units (the study's scale factor per
application), with the model's evaluator; both return summary.json entries and the
per-application columns of applications.csv.
"""

from __future__ import annotations

import numpy as np

from . import extremes, propagation

#: draws per application of the identification-uncertainty propagation (0 = off)
DEFAULT_DRAWS = propagation.DEFAULT_DRAWS


def _law(ms):
    """The model's law (its sympy-free facts where it keeps them, :func:`.tasks.law_of`)."""
    from .tasks import law_of

    return law_of(ms.model)


def _unit_factors(ms, s: np.ndarray) -> np.ndarray:
    """(n, p) factors tribometer -> model units of every parameter and application."""
    from ..data import scaling

    ones = {k: np.ones(s.size) for k in ms.parameter_names}
    mapped = scaling.to_model_units(ones, s, _law(ms))
    return np.column_stack([np.broadcast_to(np.asarray(mapped[k], dtype=np.float64), (s.size,))
                            for k in ms.parameter_names])


def _max_real_model_units(ms):
    """``max_real(P (N, p) in model units) -> (N,)`` of the model's evaluator."""
    ev = ms.evaluator
    names = ms.parameter_names

    def max_real(P):
        P = np.atleast_2d(np.asarray(P, dtype=np.float64))
        if P.shape[0] == 0:
            return np.empty(0)
        return np.asarray(ev.max_real({k: P[:, j] for j, k in enumerate(names)}), dtype=np.float64)

    return max_real


# ----------------------------------------------------------------------------- extremes
class _Batched:
    """Refits (K, p) of many applications at once from the records' refit data."""

    def __init__(self, refitters: list, n_params: int):
        from ..identify.equation_error import BatchRefit, ShiftedRefit
        from ..identify.least_squares import ConstantRefit

        present = [r for r in refitters if r is not None]
        self.kind = None
        if present and all(isinstance(r, ShiftedRefit) for r in present):
            self.kind = "shifted"
            self._batch = BatchRefit([_Carrier(r, n_params) for r in refitters])
        elif present and all(isinstance(r, ConstantRefit) for r in present):
            self.kind = "constant"
            first = present[0]
            self._index, self._n = first.index, first.n_params
            self._mean = np.array([r.mean if r is not None else np.nan for r in refitters])
            # the band's ends are the measured extremes themselves, as in ConstantRefit
            self._ends = np.array([(r.band[0], r.band[1], r.lo, r.hi) if r is not None else (np.nan,) * 4
                                   for r in refitters])

    def __call__(self, apps, shifts) -> np.ndarray:
        if self.kind == "shifted":
            return self._batch(apps, shifts)
        out = np.full((apps.size, self._n), np.nan)
        d = shifts[:, 0]
        lo_end, hi_end, lo, hi = self._ends[apps].T
        out[:, self._index] = np.where(d == lo_end, lo, np.where(d == hi_end, hi, self._mean[apps] + d))
        return out


class _Carrier:
    """What :class:`BatchRefit` reads of a fit: its refit data and the number of parameters."""

    def __init__(self, refitter, n_params: int):
        self._refitter = refitter
        self.params = dict.fromkeys(range(n_params))


def refit_objective(ms, s: np.ndarray):
    """``objective(apps (K,), shifts (K, dim)) -> max Re (K,)`` of the law refitted to each
    application's data shifted on its band outputs (model units, the study's evaluator), or
    ``(None, reason)`` when the fits carry no refit data. ``s`` (n,): scale factors."""
    usable = np.isfinite(ms.nominal)
    refitters = [getattr(r, "refitter", None) if ok else None for r, ok in zip(ms.records, usable)]
    if not any(r is not None for r in refitters):
        return None, "the fits carry no refit data (Gauss-Newton refits per point): grid only"
    batched = _Batched(refitters, len(ms.parameter_names))
    if batched.kind is None:
        return None, "the fits' refit data are of different kinds: grid only"
    factors = _unit_factors(ms, s)
    max_real = _max_real_model_units(ms)

    def objective(apps, shifts):
        apps = np.asarray(apps, dtype=np.int64).ravel()
        shifts = np.atleast_2d(np.asarray(shifts, dtype=np.float64))
        if apps.size == 0:
            return np.empty(0)
        P = batched(apps, shifts) * factors[apps]
        out = np.full(apps.size, np.nan)
        ok = np.all(np.isfinite(P), axis=1)
        if ok.any():
            out[ok] = max_real(P[ok])
        return out

    return objective, ""


def extremes_check(ms, s: np.ndarray) -> tuple[dict, extremes.ExtremesCheck | None]:
    """``results.MODEL.fuzzy.extremes_check`` and the refined envelopes (or None when skipped).

    ``ms``: the :class:`~.study.ModelStudy` (values on its grid); ``s`` (n,): scale factors.
    """
    objective, reason = refit_objective(ms, s)
    if objective is None:
        return {"run": False, "reason": reason}, None
    usable = np.isfinite(ms.nominal)
    bands = ms.band_names()
    lo = np.full((ms.nominal.size, ms.grid.dim), np.nan)
    hi = np.full_like(lo, np.nan)
    for i, (rec, ok) in enumerate(zip(ms.records, usable)):
        if ok:   # an application borrowing from the population has no band: zero width
            lo[i] = [rec.bands.get(b, (0.0, 0.0))[0] for b in bands]
            hi[i] = [rec.bands.get(b, (0.0, 0.0))[1] for b in bands]
    values = np.where(usable[:, None], ms.values, np.nan)
    lo, hi = np.where(usable[:, None], lo, 0.0), np.where(usable[:, None], hi, 0.0)
    check = extremes.refine_extremes(objective, lo, hi, ms.grid, values)
    entry = {"run": True, **check.summary()}
    return entry, check


# ----------------------------------------------------------------------------- identification
def identification(ms, s: np.ndarray, seed, n_draws: int = DEFAULT_DRAWS,
                   band_lower=None, band_upper=None) -> tuple[dict, dict]:
    """``results.MODEL.identification`` and its applications.csv columns (name -> (n,)).

    The covariance of every usable application (tribometer units, from its estimator) is
    mapped to model units with the study's scale factors (the map is diagonal and
    linear) and propagated to max Re; ``band_lower``/``band_upper`` (m, n): the per-level
    envelopes of max Re over the band (the grid's, or the refined ones) for the combined
    cuts.
    """
    n, p = ms.nominal.size, len(ms.parameter_names)
    usable = np.isfinite(ms.nominal)
    mean = np.full((n, p), np.nan)
    cov = np.full((n, p, p), np.nan)
    for i, (rec, ok) in enumerate(zip(ms.records, usable)):
        c = getattr(rec, "covariance", None)
        if getattr(rec, "borrowed", ()) and rec.posterior is not None:
            c = rec.posterior["params_cov"]     # borrowed parameters: the posterior under the population
        if ok and c is not None and np.shape(c) == (p, p):
            mean[i] = [rec.params.get(k, np.nan) for k in ms.parameter_names]
            cov[i] = c
    has = np.all(np.isfinite(mean), axis=1) & np.all(np.isfinite(cov), axis=(1, 2))
    if not has.any():
        return ({"available": False, "n_without_covariance": int(usable.sum()),
                 "reason": "no application's fit gives a parameter covariance (e.g. a constant coefficient "
                           "fitted as the mean of the measured COF)"}, {})
    factors = _unit_factors(ms, np.where(np.isfinite(s), s, 1.0))
    mean_m = mean * factors
    cov_m = cov * factors[:, :, None] * factors[:, None, :]
    max_real = _max_real_model_units(ms)
    sd_lin, _, nominal = propagation.linearised(max_real, mean_m, cov_m)
    positive = np.all(mean_m[has] > 0, axis=0)
    result = propagation.sampled(max_real, mean_m, cov_m, n_draws=n_draws, seed=seed, log_mask=positive)
    nominal = np.where(usable, ms.nominal, np.nan)
    entry = propagation.summarise(nominal, sd_lin, result, ms.grid if band_lower is not None else None,
                                  band_lower, band_upper)
    entry["available"] = True
    if band_lower is not None and band_upper is not None:
        width = (np.asarray(band_upper) - np.asarray(band_lower))[0][has & usable]
        width = width[np.isfinite(width)]
        entry["band_max_real_width"] = {"median": float(np.median(width)) if width.size else None,
                                        "mean": float(np.mean(width)) if width.size else None,
                                        "alpha": 0.0}
    entry["log_normal_parameters"] = [k for k, m in zip(ms.parameter_names, positive) if m]
    columns = {"max_re_id_sd": result.sd, "max_re_id_sd_linear": sd_lin, "max_re_id_lo": result.lo,
               "max_re_id_hi": result.hi, "stable_id_share": result.p_stable}
    return entry, columns
