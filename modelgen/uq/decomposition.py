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

from . import cdf
from .operating import steady_coefficient
from .tasks import law_of


def constant_coefficient_parameter(model) -> str | None:
    """The parameter that is the law's coefficient when the law is a bare constant, else None."""
    law = law_of(model)
    if law.state_names or law.input_names:
        return None
    name = getattr(law, "coefficient_text", None) or str(law.coefficient)
    return name if name in set(law.parameter_names) else None


def same_mechanics(a, b) -> bool:
    """True when two models' mechanics are the same file content with the same parameter defaults."""
    ma, mb = a.spec.mechanics, b.spec.mechanics
    if ma.document != mb.document:
        return False
    names = set(ma.parameters) | set(mb.parameters)
    return all(a.parameters.get(k) == b.parameters.get(k) for k in names)


def dominant_frequency(plain, mu0) -> np.ndarray:
    """Frequency (Hz, (n,)) of the eigenvalue with the largest real part of the constant-law
    study ``plain``'s model at the coefficients ``mu0`` (n,); NaN where not evaluated."""
    coefficient = constant_coefficient_parameter(plain.model)
    out = np.full(np.size(mu0), np.nan)
    ok = np.isfinite(mu0)
    if coefficient is not None and ok.any():
        freq, _ = plain.evaluator.modes({coefficient: np.asarray(mu0)[ok]})
        out[ok] = np.asarray(freq, dtype=np.float64)[:, 0]
    return out


def frozen_limit(plain, rich, params_model: dict | None = None
                 ) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """max Re (n,) of the constant-coefficient study ``plain``'s model at ``rich``'s ``mu_0``.

    ``plain``/``rich``: :class:`~.study.ModelStudy` of the constant and the dynamic law (each
    with its model and evaluator);
    ``params_model``: ``rich``'s law parameters in model units to use instead of its own
    (name -> (n,)), e.g. mapped with another similarity factor.
    Returns ``(max_re (n,), mu_0 (n,), reason)`` over ``rich``'s applications (NaN where
    ``rich`` has no usable law), or ``(None, None, reason)`` when the pair does not allow it.
    """
    pm, rm = plain.model, rich.model
    coefficient = constant_coefficient_parameter(pm)
    if coefficient is None:
        return None, None, f"the law of {pm.name} is not a constant coefficient"
    if not same_mechanics(pm, rm):
        return None, None, f"{pm.name} and {rm.name} do not share their mechanics"
    usable = np.isfinite(rich.nominal)
    mu0 = np.full(rich.nominal.size, np.nan)
    out = np.full(rich.nominal.size, np.nan)
    if usable.any():
        source = rich.params_model if params_model is None else params_model
        params = {k: np.asarray(v, dtype=np.float64)[usable] for k, v in source.items()}
        mu0[usable] = steady_coefficient(rm, params, rich.evaluator)
        ok = usable & np.isfinite(mu0)
        if ok.any():
            others = {k: np.full(int(ok.sum()), v) for k, v in pm.parameters.items()
                      if k in set(law_of(pm).parameter_names) and k != coefficient}
            out[ok] = np.asarray(plain.evaluator.max_real({**others, coefficient: mu0[ok]}), dtype=np.float64)
    return out, mu0, ""


#: bootstrap resamples of the decomposition's intervals
N_BOOT = 2000


def smoothing_bandwidth(*curves) -> float:
    """Bandwidth (1/s) of the smoothed stability indicator ``Phi(-m / h)``: Silverman's rule on the
    pooled margins of the curves (their finite values)."""
    x = np.concatenate([np.asarray(c, dtype=np.float64)[np.isfinite(c)] for c in curves])
    if x.size < 2:
        return float("nan")
    iqr = float(np.subtract(*np.percentile(x, [75, 25])))
    spread = min(float(np.std(x, ddof=1)), iqr / 1.349) if iqr > 0 else float(np.std(x, ddof=1))
    return 1.06 * spread * x.size ** -0.2 if spread > 0 else float("nan")


def _parts(levels: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-application contributions (n,) of each part from the indicator-like levels of the
    four evaluations (constant law at its own mu, at mu_0 read at the application's own
    level, at mu_0 mapped as the study maps it, dynamic law)."""
    a, b1, b2, c = (levels[k] for k in ("own", "steady", "mapped", "rich"))
    return {"steady_state_mu": b1 - a, "similarity_extrapolation": b2 - b1, "friction_dynamics": c - b2}


def _intervals(per_app: dict[str, np.ndarray], block_length: float, seed: int, level: float) -> dict:
    """Moving-block bootstrap of the mean of each part's per-application contributions (pp)."""
    from . import bootstrap

    names = list(per_app)
    values = np.vstack([per_app[k] for k in names])                 # (parts, n)
    n = values.shape[1]
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xDEC0]))
    idx = bootstrap.resample_indices(rng, n, N_BOOT, "moving-block", max(1.0, block_length))
    draws = 100.0 * values[:, idx].mean(axis=2)                      # (parts, n_boot)
    tail = 50.0 * (1.0 - level)
    out = {}
    for name, row in zip(names, draws):
        lo, hi = np.percentile(row, [tail, 100.0 - tail])
        out[name] = {"lo": float(lo), "hi": float(hi), "std": float(row.std(ddof=1))}
    return out


def decompose(plain, rich, frozen: np.ndarray | None, reason: str = "", own_level: np.ndarray | None = None,
              block_length: float = 1.0, seed: int = 0, level: float = 0.95) -> dict:
    """``comparison.decomposition``: the shift of P(stable) from ``plain`` to ``rich`` split in parts.

    ``plain``/``rich``: the two :class:`~.study.ModelStudy` (same applications, same
    order); ``frozen`` (n,): :func:`frozen_limit`'s max Re, the constant law at the dynamic
    law's ``mu_0`` as the study maps it to the model (None: not available, with
    ``reason``); ``own_level`` (n,): the same with each application's law read at its own
    load-speed level (the per-application similarity factor; None: the study's mapping,
    so the similarity part is zero). Parts in percentage points over the applications
    usable in every evaluation, they sum to ``total`` exactly:

    * ``steady_state_mu``: the constant law at the law's steady state ``mu_0`` at the
      application's own level instead of at the application's mean measured COF;
    * ``similarity_extrapolation``: ``mu_0`` carried from the application's own level to
      the model's operating point by the law file's ``[similarity]`` as the study maps it;
    * ``friction_dynamics``: the law's states coupled to the mechanics;
    * ``mu_definition`` = the first two together (the former two-part split).

    Each part has a moving-block bootstrap interval (``intervals``, ``block_length`` of the
    dynamic law's study) and a smoothed, margin-based estimate beside the count
    (``smoothed``: the indicator replaced by ``Phi(-max Re / h)``), which does not jump with
    single verdict flips.
    """
    if frozen is None:
        return {"available": False, "reason": reason}
    from scipy.special import ndtr

    a, c = np.asarray(plain.nominal, dtype=np.float64), np.asarray(rich.nominal, dtype=np.float64)
    b2 = np.asarray(frozen, dtype=np.float64)
    b1 = b2 if own_level is None else np.asarray(own_level, dtype=np.float64)
    common = np.isfinite(a) & np.isfinite(b1) & np.isfinite(b2) & np.isfinite(c)
    n = int(common.sum())
    if n == 0:
        return {"available": False, "reason": "no application is usable for both models"}
    curves = {"own": a[common], "steady": b1[common], "mapped": b2[common], "rich": c[common]}
    stable = {k: (v < 0.0).astype(np.float64) for k, v in curves.items()}
    parts = _parts(stable)
    h = smoothing_bandwidth(*curves.values())
    smooth_parts = _parts({k: ndtr(-v / h) for k, v in curves.items()}) if np.isfinite(h) else None
    out_parts = {k: 100.0 * float(v.mean()) for k, v in parts.items()}
    total = 100.0 * float((stable["rich"] - stable["own"]).mean())
    sa, sb1, sb2, sc = (stable[k].astype(bool) for k in ("own", "steady", "mapped", "rich"))
    result = {
        "available": True, "unit": "percentage points", **out_parts,
        "mu_definition": out_parts["steady_state_mu"] + out_parts["similarity_extrapolation"],
        "total": total, "n_common": n, "models": [plain.name, rich.name],
        "p_stable": {"plain_at_own_mu": float(sa.mean()), "plain_at_mu0_own_level": float(sb1.mean()),
                     "plain_at_mu0": float(sb2.mean()), "rich": float(sc.mean())},
        "mean_max_real": {"plain_at_own_mu": float(curves["own"].mean()),
                          "plain_at_mu0_own_level": float(curves["steady"].mean()),
                          "plain_at_mu0": float(curves["mapped"].mean()), "rich": float(curves["rich"].mean())},
        "flips": {"mu_definition": {"to_stable": int(np.sum(sb2 & ~sa)), "to_unstable": int(np.sum(~sb2 & sa))},
                  "friction_dynamics": {"to_stable": int(np.sum(sc & ~sb2)), "to_unstable": int(np.sum(~sc & sb2))}},
        "intervals": {**_intervals(parts, block_length, seed, level), "level": float(level),
                      "block_length": float(block_length)},
        "smoothed": None if smooth_parts is None else {
            **{k: 100.0 * float(v.mean()) for k, v in smooth_parts.items()},
            "bandwidth": h, "intervals": _intervals(smooth_parts, block_length, seed, level),
            "method": "stability indicator replaced by Phi(-max Re / h), h by Silverman's rule on the pooled "
                      "margins (1/s)"},
        "similarity_split": own_level is not None,
        "reported_shift": 100.0 * (cdf.p_stable(c) - cdf.p_stable(a)),
        "method": f"per application on the {n} applications usable in every evaluation: {plain.label} at its own "
                  f"coefficient (the application's mean COF) -> {plain.label} at the {rich.label} law's "
                  f"steady-state coefficient mu_0 at the application's own load-speed level (steady_state_mu) -> "
                  f"mu_0 mapped to the model's operating point by the law's similarity (similarity_extrapolation) "
                  f"-> the {rich.label} law with its dynamics (friction_dynamics); the parts sum to the total",
    }
    return result


def sentence(d: dict, plain_label: str, rich_label: str) -> str:
    """The comparison's words for the decomposition (empty when not available)."""
    if not d.get("available"):
        return ""
    p, ci = d["p_stable"], d["intervals"]

    def part(key):
        return f"{d[key]:+.1f} [{ci[key]['lo']:+.1f}, {ci[key]['hi']:+.1f}]"

    return (f"Of the {d['total']:+.1f} percentage points between the two models (on the {d['n_common']} "
            f"applications both can use), {d['mu_definition']:+.1f} come from the definition of μ: the "
            f"{plain_label} model at the {rich_label} law's steady-state coefficient μ₀ already gives "
            f"{100 * p['plain_at_mu0']:.1f} % instead of {100 * p['plain_at_own_mu']:.1f} % at the mean "
            f"measured COF ({part('steady_state_mu')} from the steady-state μ₀ at each application's own level "
            f"instead of its mean measured COF, {part('similarity_extrapolation')} from the similarity "
            f"extrapolation to the model's operating point); the friction dynamics (the coupling of the law's "
            f"states to the mechanics) contribute {part('friction_dynamics')} "
            f"({100 * ci['level']:.0f} % block-bootstrap intervals"
            + (f"; smoothed margin-based estimate {d['smoothed']['friction_dynamics']:+.1f}" if d.get("smoothed")
               else "") + ").")
