"""Which part of the shift of P(stable) between a constant and a dynamic friction law is which.

Replacing a constant coefficient (Coulomb, fitted as the application's mean COF) by a
law with friction dynamics changes two things at once:

1. **the definition of mu**: the mechanics now slide at the law's steady-state
   coefficient ``mu_0`` at the model's operating point (:func:`.operating.steady_coefficient`),
   not at the mean measured COF;
2. **the friction dynamics**: the law's states couple to the mechanics (the MAD coupling
   terms of the paper's eq. (5)), which a constant coefficient does not.

Per application on the applications both models can use, the constant-coefficient model
is evaluated a third time, at the dynamic law's ``mu_0``. With the stability indicators
``a_i`` (constant law at its own mu), ``b_i`` (constant law at ``mu_0``), ``c_i`` (dynamic
law), ``(c_i - a_i) = (b_i - a_i) + (c_i - b_i)`` per application; averaged over the
common set, ``mu_definition`` and ``friction_dynamics`` add up to the total shift exactly
(reported in percentage points). The constant-coefficient model at ``mu_0`` is also the
frozen-friction limit of the dynamic law (its rates slow against the mechanics).

The decomposition needs the constant law's coefficient to be one of its parameters and
both models to share their mechanics (file content and parameter defaults); otherwise it
is ``None`` with the reason.
"""

from __future__ import annotations

import numpy as np

from .. import registry
from . import cdf
from .operating import steady_coefficient


def constant_coefficient_parameter(model) -> str | None:
    """The parameter that is the law's coefficient when the law is a bare constant, else None."""
    law = model.law
    if law.states or law.inputs:
        return None
    name = str(law.coefficient)
    return name if name in {str(p) for p in law.params} else None


def same_mechanics(a, b) -> bool:
    """True when two models' mechanics are the same file content with the same parameter defaults."""
    ma, mb = a.spec.mechanics, b.spec.mechanics
    if ma.document != mb.document:
        return False
    names = set(ma.parameters) | set(mb.parameters)
    return all(a.parameters.get(k) == b.parameters.get(k) for k in names)


def dominant_frequency(plain, mu0, backend: str) -> np.ndarray:
    """Frequency (Hz, (n,)) of the eigenvalue with the largest real part of the constant-law
    study ``plain``'s model at the coefficients ``mu0`` (n,); NaN where not evaluated."""
    pm = registry.model(plain.source or plain.name)
    coefficient = constant_coefficient_parameter(pm)
    out = np.full(np.size(mu0), np.nan)
    ok = np.isfinite(mu0)
    if coefficient is not None and ok.any():
        freq, _ = registry.evaluator(plain.source or plain.name, backend).modes({coefficient: np.asarray(mu0)[ok]})
        out[ok] = np.asarray(freq, dtype=np.float64)[:, 0]
    return out


def frozen_limit(plain, rich, backend: str) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """max Re (n,) of the constant-coefficient study ``plain``'s model at ``rich``'s ``mu_0``.

    ``plain``/``rich``: :class:`~.study.ModelStudy` of the constant and the dynamic law.
    Returns ``(max_re (n,), mu_0 (n,), reason)`` over ``rich``'s applications (NaN where
    ``rich`` has no usable law), or ``(None, None, reason)`` when the pair does not allow it.
    """
    pm = registry.model(plain.source or plain.name)
    rm = registry.model(rich.source or rich.name)
    coefficient = constant_coefficient_parameter(pm)
    if coefficient is None:
        return None, None, f"the law of {pm.name} is not a constant coefficient"
    if not same_mechanics(pm, rm):
        return None, None, f"{pm.name} and {rm.name} do not share their mechanics"
    usable = np.isfinite(rich.nominal)
    mu0 = np.full(rich.nominal.size, np.nan)
    out = np.full(rich.nominal.size, np.nan)
    if usable.any():
        params = {k: v[usable] for k, v in rich.params_model.items()}
        mu0[usable] = steady_coefficient(rich.source or rich.name, params, backend)
        ok = usable & np.isfinite(mu0)
        if ok.any():
            others = {k: np.full(int(ok.sum()), v) for k, v in pm.parameters.items()
                      if k in {str(p) for p in pm.law.params} and k != coefficient}
            ev = registry.evaluator(plain.source or plain.name, backend)
            out[ok] = np.asarray(ev.max_real({**others, coefficient: mu0[ok]}), dtype=np.float64)
    return out, mu0, ""


def decompose(plain, rich, frozen: np.ndarray | None, reason: str = "") -> dict:
    """``comparison.decomposition``: the shift of P(stable) from ``plain`` to ``rich`` split in two.

    ``plain``/``rich``: the two :class:`~.study.ModelStudy` (same applications, same
    order); ``frozen`` (n,): :func:`frozen_limit`'s max Re (None: not available, with
    ``reason``). Parts in percentage points over the applications usable in all three
    evaluations; they sum to ``total`` exactly.
    """
    if frozen is None:
        return {"available": False, "reason": reason}
    a, c = np.asarray(plain.nominal, dtype=np.float64), np.asarray(rich.nominal, dtype=np.float64)
    b = np.asarray(frozen, dtype=np.float64)
    common = np.isfinite(a) & np.isfinite(b) & np.isfinite(c)
    n = int(common.sum())
    if n == 0:
        return {"available": False, "reason": "no application is usable for both models"}
    sa, sb, sc = (x[common] < 0.0 for x in (a, b, c))
    part_mu = (sb.astype(float) - sa) / n            # per-application contributions (n,)
    part_dyn = (sc.astype(float) - sb) / n
    mu_definition = 100.0 * float(part_mu.sum())
    friction_dynamics = 100.0 * float(part_dyn.sum())
    total = 100.0 * float((sc.astype(float) - sa).sum() / n)
    mean = {k: float(np.mean(x[common])) for k, x in (("plain_at_own_mu", a), ("plain_at_mu0", b), ("rich", c))}
    return {
        "available": True, "unit": "percentage points",
        "mu_definition": mu_definition, "friction_dynamics": friction_dynamics, "total": total,
        "n_common": n, "models": [plain.name, rich.name],
        "p_stable": {"plain_at_own_mu": float(sa.mean()), "plain_at_mu0": float(sb.mean()),
                     "rich": float(sc.mean())},
        "mean_max_real": mean,
        "flips": {"mu_definition": {"to_stable": int(np.sum(sb & ~sa)), "to_unstable": int(np.sum(~sb & sa))},
                  "friction_dynamics": {"to_stable": int(np.sum(sc & ~sb)), "to_unstable": int(np.sum(~sc & sb))}},
        "reported_shift": 100.0 * (cdf.p_stable(c) - cdf.p_stable(a)),
        "method": f"per application on the {n} applications usable for both models: {plain.label} at its own "
                  f"coefficient (the application's mean COF) -> {plain.label} at the {rich.label} law's "
                  f"steady-state coefficient mu_0 at the model's operating point (mu_definition) -> the "
                  f"{rich.label} law with its dynamics (friction_dynamics); the parts sum to the total",
    }


def sentence(d: dict, plain_label: str, rich_label: str) -> str:
    """The comparison's words for the decomposition (empty when not available)."""
    if not d.get("available"):
        return ""
    p = d["p_stable"]
    return (f"Of the {d['total']:+.1f} percentage points between the two models (on the {d['n_common']} "
            f"applications both can use), {d['mu_definition']:+.1f} come from the definition of μ: the "
            f"{plain_label} model at the {rich_label} law's steady-state coefficient μ₀ already gives "
            f"{100 * p['plain_at_mu0']:.1f} % instead of {100 * p['plain_at_own_mu']:.1f} % at the mean "
            f"measured COF; the friction dynamics (the coupling of the law's states to the mechanics) "
            f"contribute {d['friction_dynamics']:+.1f}.")
