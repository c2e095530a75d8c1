"""Whether the nominal P(stable) and P(stable | data) agree, and which one to design with.

The study reports two probabilities of stability that leave model error out:

* the **nominal** P(stable): the share of applications whose max Re at its point estimate is
  negative, with its identification interval (each application's max Re interval from its
  parameter covariance, :func:`modelgen.uq.checks.identification`);
* **P(stable | data)** (:mod:`modelgen.uq.pooled`): the mean over the applications of the
  share of each one's parameter posterior (under the procedure's population) that is stable,
  with its interval.

Both count the same applications; they differ in how an application's identification
uncertainty enters: as nothing (a 0/1 verdict at the point estimate) or as a probability.
When their intervals do not overlap the two numbers cannot both describe the procedure, and
printing them side by side without a word leaves the user to guess. :func:`compare` says so,
what it means and which number to design with (``results.MODEL.p_stable_agreement``).
"""

from __future__ import annotations

import math

import numpy as np

#: an application "near the boundary": its P(stable | data) strictly between these
NEAR = (0.05, 0.95)


def _finite(*values) -> bool:
    return all(isinstance(v, int | float) and math.isfinite(v) for v in values)


def _unavailable(reason: str) -> dict:
    return {"available": False, "reason": reason}


def compare(entry: dict, given_data=None) -> dict:
    """The agreement record of one model's summary ``entry`` (``results.MODEL``).

    ``given_data``: each application's P(stable | data) (n,), NaN where not usable, for the
    count of applications near the stability boundary. The nominal interval is the
    identification interval of the nominal P(stable) (with the nominal itself); the two
    disagree when it does not overlap P(stable | data)'s interval.
    """
    p = entry.get("p_stable") or {}
    ident = (entry.get("identification") or {})
    pooled = ((entry.get("pooling") or {}).get("p_stable")) or {}
    if not p.get("determined", True) or not _finite(p.get("nominal")):
        return _unavailable("P(stable) is not determined")
    interval = (ident.get("p_stable") or {}) if ident.get("available") else {}
    if not _finite(interval.get("lo"), interval.get("hi")):
        return _unavailable("no identification interval of P(stable)")
    if not _finite(pooled.get("expected"), pooled.get("lo"), pooled.get("hi")):
        return _unavailable("no P(stable | data)")
    nominal = float(p["nominal"])
    lo, hi = min(float(interval["lo"]), nominal), max(float(interval["hi"]), nominal)
    g, g_lo, g_hi = float(pooled["expected"]), float(pooled["lo"]), float(pooled["hi"])
    agree = not (hi < g_lo or lo > g_hi)
    shares = np.asarray(given_data if given_data is not None else [], dtype=np.float64)
    shares = shares[np.isfinite(shares)]
    near = int(np.sum((shares > NEAR[0]) & (shares < NEAR[1])))
    out = {"available": True, "agree": bool(agree), "nominal": nominal, "nominal_interval": [lo, hi],
           "given_data": g, "given_data_interval": [g_lo, g_hi], "n_near_boundary": near,
           "n_applications": int(shares.size), "near_boundary": list(NEAR),
           "design_with": "either (they agree)" if agree else "p_stable_given_data",
           "sentence": "" if agree else sentence(nominal, (lo, hi), g, (g_lo, g_hi), near, int(shares.size))}
    return out


def sentence(nominal: float, interval, given: float, given_interval, near: int, n: int) -> str:
    """The words for a disagreement: what the two numbers are, what their disagreement
    means, and which one to design with."""
    count = f" ({near} of {n} applications have a P(stable | data) between 5 % and 95 %)" if n else ""
    direction = "below" if nominal < given else "above"
    return (f"P(stable) = {nominal:.2f} (identification interval {interval[0]:.2f} … {interval[1]:.2f}) and "
            f"P(stable | data) = {given:.2f} ({given_interval[0]:.2f} … {given_interval[1]:.2f}) disagree beyond "
            f"their intervals: the nominal P(stable) counts each application's verdict at its point estimate, "
            f"P(stable | data) weighs each application's identification uncertainty (the stable share of its "
            f"parameter posterior). The nominal lies {direction} it because many applications are near the "
            f"stability boundary with uncertain parameters{count}, or because the point estimates are biased. "
            f"Design with P(stable | data) = {given:.2f} ({given_interval[0]:.2f} … {given_interval[1]:.2f}), "
            "not with the nominal count; model error is in neither (the model-error band of P(stable) shows "
            "its size).")
