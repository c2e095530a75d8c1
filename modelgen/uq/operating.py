"""Where the study evaluates each application's friction law, and what that choice does.

A law identified on a tribometer runs in the brake model at the model's own operating
point (the mechanics file's ``[operating_point]``: steady sliding at the default
mechanics). How its parameters get there is the law file's ``[similarity]``
(:mod:`modelgen.data.scaling`): one factor ``s = q_model / q_ref`` of the matched quantity
``q`` per application, ``q_model`` at the model's steady state with the procedure's identified
law (:func:`modelgen.data.scaling.representative_law`: the median of the fitted applications'
parameters; the law file's defaults only when none was fitted) mapped by that ``s`` (the
fixed point :func:`modelgen.data.scaling.mapped_operating_point`: independent of the units
the model and the data are written in). Three choices of ``q_ref``
(``modelgen run --operating-point``):

* ``median`` (default): ``q_ref`` is the median over the applications of each one's mean
  ``q``; every application is mapped with the same ``s``, so its law is carried from the
  procedure's typical load-speed product to the model's;
* ``per-application``: ``q_ref`` is the application's own mean ``q`` (``s_i = q_model(s_i) /
  q_i``), so every law is read at the load-speed product it was measured at;
* ``model``: ``s = 1``, the identified parameters are used in the model as they are (the
  paper's equations (13)-(17) read this way: the law's steady state at the model's own
  load-speed product, no rescaling).

None of the three is implied by the paper; each is an assumption of the study and the
result depends on it, so the study also reports

* :func:`reference_sweep`: P(stable) over a range of reference values ``q_ref`` (the
  range the applications span), with the three choices marked;
* :func:`time_scale_sweep`: P(stable) and max Re with the law's rates ``f`` times faster
  relative to the mechanics (the law file's ``time`` exponents), ``f`` from 1e-3 to 1e3,
  against the frozen-friction limit: a constant coefficient at the law's steady state
  ``mu_0`` (:func:`steady_coefficient`), which the dynamic law approaches as its rates
  become slow against the brake's modes (a brake squealing at kHz against a friction
  state that relaxes in seconds).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from . import cdf

CHOICES = ("median", "per-application", "model")
DEFAULT_CHOICE = "median"
#: rate factors of the time-scale sweep, 1e-3 ... 1e3 (f = 1 is the study itself)
TIME_FACTORS = tuple(10.0 ** (k / 2) for k in range(-6, 7))
#: reference values of the sensitivity sweep (log-spaced over the applications' range)
REFERENCE_POINTS = 13


@dataclass
class Similarity:
    """The tribometer -> model map of one model under one operating-point choice.

    ``s`` (n,): scale factor per application (NaN where the application has none);
    ``q_applications`` (n,): each application's mean matched quantity on its measured
    inputs (NaN where not usable or not declared); ``q_model``: the quantity at the
    model's operating point; ``q_median``: the median of ``q_applications``; ``entry``:
    the summary.json record (``results.MODEL.similarity``); ``s_median``, ``s_applications``
    (n,): the fixed points ``s = q_model(s) / q_ref`` at the median and at each application's
    own ``q`` (NaN where it has none), whatever the choice (None without ``[similarity]``)."""

    choice: str
    s: np.ndarray
    q_model: float | None
    q_applications: np.ndarray
    q_median: float | None
    entry: dict = field(default_factory=dict)
    s_median: float | None = None
    s_applications: np.ndarray | None = None
    law_parameters: dict | None = None


def check_choice(choice: str) -> str:
    if choice not in CHOICES:
        raise UserError(f"--operating-point: unknown choice {choice!r} (use {', '.join(CHOICES)})")
    return choice


def check_declarations(models, choice: str) -> None:
    """Refuse (one line naming the law file) a choice that needs a ``[similarity]`` the law lacks.

    ``median`` and ``per-application`` map a law with inputs through its declaration;
    ``model`` uses the parameters as identified and needs none. Checked before any work.
    """
    check_choice(choice)
    if choice == "model":
        return
    for model in models:
        law = model.spec.law                       # the file as read: no derivation needed
        if law.inputs and law.similarity is None:
            raise UserError(f"--operating-point {choice}: friction law {law.name!r} has inputs "
                            f"({', '.join(law.inputs)}) but declares no [similarity], so its tribometer parameters "
                            "cannot be mapped to the model (declare it, docs/model-files.md, or use "
                            "--operating-point model)", source=str(law.path))


def similarity(apps, model, evaluator, choice: str = DEFAULT_CHOICE, records=None) -> Similarity:
    """The map of ``model``'s law for the applications ``apps`` (procedure order) under ``choice``.

    ``median`` and ``per-application`` need the law's ``[similarity]`` and the mechanics'
    ``[operating_point]`` (a one-line refusal naming the file otherwise); ``model`` needs
    neither (the parameters are used as identified). ``records``: the applications' fits
    (:class:`~modelgen.uq.tasks.AppRecord`); the operating point is computed with their
    :func:`~modelgen.data.scaling.representative_law` (None, or none fitted: the law file's
    defaults, said in the entry's ``law``).
    """
    from ..data import scaling

    check_choice(choice)
    law = _law(model)
    n = len(apps)
    if choice == "model" and not _declares_similarity(law):
        return Similarity(choice, np.ones(n), None, np.full(n, np.nan), None, _entry_model_only(model))
    sim = scaling.require_similarity(law)
    q_apps = scaling.application_quantities(apps, law)
    q_median = scaling.reference_value(q_apps)
    fitted, n_fitted = scaling.representative_law(records or (), law.parameter_names)
    # the law mapped by s: the fixed point s = q_model(s) / q_ref, at the median and at every
    # application's own level at once (the start of the iteration, s = 1, is the model choice's point)
    fixed, s_apps = scaling.median_and_application_points(model, evaluator, q_median, q_apps, law_parameters=fitted)
    point = {"inputs": {k: float(v[0]) for k, v in fixed["inputs"].items()}, "q": float(fixed["q"][0])}
    q_model, s_median = point["q"], float(fixed["s"][0])
    if choice == "median":
        s = np.full(n, s_median)
    elif choice == "per-application":
        s = s_apps
    else:
        point = fixed["unmapped"]                                          # s = 1: the law as identified
        q_model = point["q"]
        s = np.ones(n)
    mapped = ", ".join(_mapped(name, e) for name, e in sim["exponents"].items()
                       if name in set(law.parameter_names))
    p_ref = q_median if choice != "model" else q_model
    entry = {"s": s_median if choice != "model" else 1.0, "r_ref_model": q_model, "p_ref_tribometer_w": p_ref,
             "model": model.name, "quantity": sim["text"], "operating_point": point["inputs"],
             "choice": choice, "q_ref_median": q_median, "law": _law_entry(fitted, n_fitted),
             "description": _description(choice, sim["text"], model.name, q_model, q_median, s_median, s, mapped,
                                         "the procedure's identified law" if fitted else "the law's defaults")}
    if choice == "per-application":
        finite = s[np.isfinite(s)]
        entry["s_per_application"] = {"min": float(finite.min()), "median": float(np.median(finite)),
                                      "max": float(finite.max())} if finite.size else None
    return Similarity(choice, s, q_model, q_apps, q_median, entry, s_median, s_apps, fitted)


def _law_entry(fitted: dict | None, n_fitted: int) -> dict:
    """summary.json's record of the law the operating point was computed with."""
    if fitted is None:
        return {"source": "defaults", "n_applications": 0,
                "meaning": "no application was fitted ok: the law file's defaults, as if in the data's units"}
    return {"source": "fitted median", "n_applications": n_fitted, "parameters": fitted,
            "meaning": "per parameter, the median of the identified values (tribometer units) of the applications "
                       "fitted ok: independent of the units of the measurement file's columns"}


def _entry_model_only(model) -> dict:
    return {"s": 1.0, "r_ref_model": None, "p_ref_tribometer_w": None, "model": model.name, "quantity": None,
            "operating_point": None, "choice": "model", "q_ref_median": None,
            "description": f"the identified parameters are used in {model.name} as they are (s = 1); the law "
                           "declares no [similarity], so no other operating point can be compared"}


def _mapped(name: str, exponents: dict) -> str:
    e = exponents["quantity"]
    return f"{name} unchanged" if e == 0 else f"{name}·s^{e:g}"


def _description(choice, text, model, q_model, q_median, s_median, s, mapped, law_text) -> str:
    if choice == "model":
        where = (f"the law's matched quantity {text} is {q_model:.4g} at the steady state of {model} at its "
                 f"default mechanics with {law_text} (q_model)")
    else:
        where = (f"the law's matched quantity {text} is {q_model:.4g} at the steady state of {model} at its "
                 f"default mechanics with {law_text} mapped by s (q_model, the fixed point "
                 f"s = q_model(s) / q_ref: the model's steady coefficient is the law's at q_ref, in any units)")
    if choice == "median":
        how = (f"every application is mapped with one factor s = q_model / q_ref = {q_model:.4g} / "
               f"{q_median:.4g} = {s_median:.4g}, q_ref the median over applications of each one's mean "
               f"measured {text}: every application is evaluated at this one operating point")
    elif choice == "per-application":
        finite = s[np.isfinite(s)]
        rng = f"{finite.min():.4g} … {finite.max():.4g}" if finite.size else "none"
        how = (f"each application is mapped with its own factor s_i = q_model(s_i) / q_i (q_i its own mean "
               f"measured {text}; s_i from {rng}, median {s_median:.4g} for the median choice): every law is "
               f"read at the load-speed level it was measured at and evaluated at the model's operating point "
               f"under its own map")
    else:
        how = (f"the identified parameters are used as they are (s = 1; the procedure's median {text} is "
               f"{q_median:.4g}): the law's steady state is taken at the model's own {text}, as the paper's "
               f"equations (13)-(17) read")
    return f"{where}; {how}; parameters in model units: {mapped}; time is not scaled."


# ----------------------------------------------------------------------------- steady coefficient
def steady_coefficient(model, params: dict, evaluator=None) -> np.ndarray:
    """The law's coefficient of friction at the model's steady state, ``mu_0`` (N,).

    ``model``: the loaded model; ``params``: law parameters in model units, name -> (N,)
    (mechanics at their defaults); ``evaluator``: the model's, for its steady state (None:
    one built for this call; none is needed for a law whose coefficient is a bare
    parameter). The coefficient expression of the law file is evaluated at the steady
    state of the model (its states there, and its inputs at the mechanics'
    ``[operating_point]``); NaN where the steady state is invalid. A mechanics without an
    operating point for the law's inputs is refused (UserError).
    """
    value = coefficient_at_operating_point(model, params, evaluator)
    if value is None:
        raise UserError(f"mechanics of {model.name!r} declares no [operating_point] for the law's inputs: the "
                        "steady coefficient of friction cannot be evaluated (docs/model-files.md)",
                        source=str(model.spec.mechanics.path))
    return value


def coefficient_at_operating_point(model, params: dict, evaluator=None) -> np.ndarray | None:
    """:func:`steady_coefficient`, or None where the mechanics declare no operating point for
    the law's inputs (instead of the refusal)."""
    facts = _law(model)
    if not hasattr(facts, "coefficient_symbols"):
        return _symbolic_steady_coefficient(model, params, evaluator)
    n = len(next(iter(params.values()))) if params else 1
    values = {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)) for k, v in model.parameters.items()}
    values.update({k: np.asarray(v, dtype=np.float64).reshape(n) for k, v in params.items()})
    names = facts.coefficient_symbols
    fn = facts.functions["steady_coefficient"]
    if set(names) <= set(values):                    # a bare parameter (Coulomb): no steady state needed
        return np.broadcast_to(np.asarray(fn(*(values[s] for s in names)), dtype=np.float64), (n,)).copy()
    eq = (evaluator if evaluator is not None else model.evaluator()).equilibrium(params)
    namespace = dict(values)
    namespace.update({f"{k}_0": np.asarray(v, dtype=np.float64).reshape(n) for k, v in eq.items()})
    namespace.update({z: namespace[f"{z}_0"] for z in facts.state_names if f"{z}_0" in namespace})
    inputs = set(facts.input_names)
    if inputs & set(names):
        point = facts.operating_point
        if point is None or not inputs <= set(point):
            return None
        for name in inputs:
            args, f = point[name]
            namespace[name] = np.broadcast_to(np.asarray(f(*(namespace[s] for s in args)), dtype=np.float64), (n,))
    return np.broadcast_to(np.asarray(fn(*(namespace[s] for s in names)), dtype=np.float64), (n,)).copy()


def _law(model):
    """The model's law: its sympy-free facts where it keeps them (:func:`.tasks.law_of`)."""
    from .tasks import law_of

    return law_of(model)


def _exponents(law) -> dict | None:
    """The law's ``[similarity]`` exponents (of its facts or its symbolic form), None without one."""
    if hasattr(law, "unit_content"):
        return law.similarity_exponents
    return None if law.similarity is None else law.similarity["exponents"]


def _declares_similarity(law) -> bool:
    return _exponents(law) is not None


def _symbolic_steady_coefficient(model, params: dict, evaluator=None) -> np.ndarray | None:
    """:func:`coefficient_at_operating_point` of a model that keeps no law facts (its symbolic law)."""
    import sympy

    law = model.law
    n = len(next(iter(params.values()))) if params else 1
    values = {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)) for k, v in model.parameters.items()}
    values.update({k: np.asarray(v, dtype=np.float64).reshape(n) for k, v in params.items()})
    needed = law.coefficient.free_symbols
    names = {s.name for s in needed}
    if names <= set(values):                          # a bare parameter (Coulomb): no steady state needed
        symbols = sorted(needed, key=lambda x: x.name)
        fn = sympy.lambdify(symbols, law.coefficient, modules="numpy")
        return np.broadcast_to(np.asarray(fn(*(values[s.name] for s in symbols)), dtype=np.float64), (n,)).copy()
    inputs = {str(x) for x in law.inputs}
    point = model.symbolic.operating_point
    if inputs & names and (point is None or not inputs <= set(point)):
        return None
    eq = (evaluator if evaluator is not None else model.evaluator()).equilibrium(params)
    namespace = dict(values)
    namespace.update({f"{k}_0": np.asarray(v, dtype=np.float64).reshape(n) for k, v in eq.items()})
    namespace.update({str(z): namespace[f"{z}_0"] for z in law.states if f"{z}_0" in namespace})
    for name in inputs & names:
        expr = point[name]
        symbols = sorted(expr.free_symbols, key=lambda x: x.name)
        fn = sympy.lambdify(symbols, expr, modules="numpy")
        namespace[name] = np.broadcast_to(np.asarray(fn(*(namespace[s.name] for s in symbols)),
                                                     dtype=np.float64), (n,))
    symbols = sorted(needed, key=lambda x: x.name)
    fn = sympy.lambdify(symbols, law.coefficient, modules="numpy")
    return np.broadcast_to(np.asarray(fn(*(namespace[s.name] for s in symbols)), dtype=np.float64), (n,)).copy()


# ----------------------------------------------------------------------------- sweeps
def nominal_parameters(ms) -> dict:
    """Identified (tribometer-unit) parameters of every application, name -> (n,); NaN where unusable."""
    usable = np.isfinite(ms.nominal)
    return {k: np.array([r.params.get(k, np.nan) if ok else np.nan for r, ok in zip(ms.records, usable)])
            for k in ms.parameter_names}


def _evaluate(evaluator, params: dict) -> np.ndarray:
    keep = np.all([np.isfinite(v) for v in params.values()], axis=0)
    out = np.full(keep.size, np.nan)
    if keep.any():
        out[keep] = np.asarray(evaluator.max_real({k: v[keep] for k, v in params.items()}), dtype=np.float64)
    return out


def _max_real_summary(values) -> dict:
    x = cdf.finite(values)
    if not x.size:
        return {"median": None, "q05": None, "q95": None, "mean": None}
    q05, med, q95 = np.quantile(x, [0.05, 0.5, 0.95])
    return {"median": float(med), "q05": float(q05), "q95": float(q95), "mean": float(x.mean())}


def reference_sweep(ms, sim: Similarity, points: int = REFERENCE_POINTS) -> dict:
    """P(stable) of ``ms``'s nominal laws over a range of one common reference value ``q_ref``.

    ``s = q_model / q_ref`` for every application, ``q_ref`` log-spaced over the range
    of the usable applications' own mean ``q`` (the median included); the three
    operating-point choices are given beside the curve. A ``q_ref`` where the fixed point is
    not found has P(stable) NaN, ``n_valid`` None and its reason in ``reasons`` (aligned with
    ``q_ref``, "" where found), counted in ``n_without_operating_point`` and said in ``note``
    (:func:`failed_points_note`; "" when every point has one). Returns the summary.json entry
    ``results.MODEL.reference_sensitivity`` or ``{"available": False, "reason"}``.
    """
    from ..data import scaling

    law = _law(ms.model)
    if sim.q_model is None:
        return {"available": False, "reason": f"law {law.name!r} declares no [similarity]"}
    usable = np.isfinite(ms.nominal) & np.isfinite(sim.q_applications) & (sim.q_applications > 0)
    q = sim.q_applications[usable]
    if q.size < 2 or not q.max() > q.min():
        return {"available": False, "reason": "the applications do not span a range of the matched quantity"}
    raw = nominal_parameters(ms)
    grid = np.unique(np.concatenate([np.geomspace(q.min(), q.max(), points), [sim.q_median]]))
    # NaN where none; every q_ref from the median's fixed point (a mapped estimate, not the law unmapped)
    fixed = scaling.mapped_operating_point(ms.model, ms.evaluator, grid, strict=False,
                                           start=sim.s_median * sim.q_median / grid,
                                           law_parameters=sim.law_parameters)
    p, n_valid = [], []
    choices = {}
    for choice, s in (("median", np.full(ms.nominal.size, sim.s_median)),
                      ("per-application", np.where(usable, sim.s_applications, np.nan)),
                      ("model", np.ones(ms.nominal.size))):
        if choice == sim.choice:
            x = ms.nominal[usable]
        else:
            x = _evaluate(ms.evaluator, scaling.to_model_units(raw, s, law))[usable]
        choices[choice] = {"p_stable": cdf.p_stable(x), "n_valid": int(np.isfinite(x).sum())}
    reasons = [str(r) for r in fixed["reason"]]
    for s_ref, why in zip(fixed["s"], reasons):
        if why:                               # no operating point there: nothing evaluated, the reason kept
            p.append(float("nan"))
            n_valid.append(None)
            continue
        values = _evaluate(ms.evaluator, scaling.to_model_units(raw, np.full(ms.nominal.size, s_ref), law))
        x = values[usable]
        p.append(cdf.p_stable(x))
        n_valid.append(int(np.isfinite(x).sum()))
    return {"available": True, "quantity": sim.entry.get("quantity"), "q_model": sim.q_model,
            "q_ref": [float(v) for v in grid], "s": [float(v) for v in fixed["s"]],
            "p_stable": p, "n_valid": n_valid, "reasons": reasons,
            "n_without_operating_point": sum(bool(r) for r in reasons),
            "note": failed_points_note(grid, reasons, sim.entry.get("quantity")), "q_median": sim.q_median,
            "q_range": [float(q.min()), float(q.max())], "n_applications": int(usable.sum()),
            "choices": choices, "chosen": sim.choice,
            "method": "the nominal law of every usable application mapped with one factor s = q_model / q_ref "
                      "for each q_ref (log-spaced over the applications' own mean values, the median "
                      "included), s the fixed point s = q_model(s) / q_ref (q_model with the law mapped by s); "
                      "P(stable) over the applications valid at that q_ref"}


#: failed reference values named one by one in :func:`failed_points_note` (the rest counted)
NAMED_POINTS = 3


def failed_points_note(grid, reasons, quantity=None) -> str:
    """The sentence of a reference sweep whose fixed point failed at some ``q_ref`` (``reasons``
    aligned with ``grid``, "" where found): how many, each (the first :data:`NAMED_POINTS`) with
    its reason; "" when every point has one."""
    bad = [(float(q), r) for q, r in zip(grid, reasons) if r]
    if not bad:
        return ""
    named = "; ".join(f"q_ref = {q:.4g}: {r}" for q, r in bad[:NAMED_POINTS])
    more = f"; and {len(bad) - NAMED_POINTS} more (summary.json reasons)" if len(bad) > NAMED_POINTS else ""
    return (f"no operating point under the similarity map at {len(bad)} of {len(grid)} "
            f"reference values of {quantity or 'the matched quantity'} ({named}{more}); P(stable) is not given "
            "there")


def time_scale_sweep(ms, s: np.ndarray, frozen: np.ndarray | None = None,
                     frozen_source: str = "", factors=TIME_FACTORS) -> dict:
    """P(stable) and max Re of ``ms``'s nominal laws with the law's rates ``f`` times faster.

    ``s`` (n,): the study's scale factors; ``frozen`` (n,): max Re of the frozen-friction
    limit per application (a constant coefficient at ``mu_0``), or None. The parameters
    are mapped through the law file's ``time`` exponents (``p -> p f**(-e_time)``); the
    steady state does not move, only how fast the friction state follows the mechanics.
    Returns ``results.MODEL.time_scale_sweep`` or ``{"available": False, "reason"}``.
    """
    from ..data import scaling

    law = _law(ms.model)
    if not law.state_names:
        return {"available": False, "reason": f"law {law.name!r} has no states: its coefficient follows the "
                                              "mechanics instantly, there is no rate to scale"}
    if not _declares_similarity(law):
        return {"available": False, "reason": f"law {law.name!r} declares no [similarity] time exponents: the "
                                              "study does not know how its rates scale (docs/model-files.md)"}
    usable = np.isfinite(ms.nominal)
    if not usable.any():   # else every P(stable) is null and the "largest departure" sits at the first f
        return {"available": False, "reason": "no usable application: no law to scale"}
    raw = nominal_parameters(ms)
    p, stats, n_valid = [], [], []
    for f in factors:
        if f == 1.0:
            values = ms.nominal
        else:
            values = _evaluate(ms.evaluator, scaling.to_model_units(raw, s, law, time_factor=f))
        x = values[usable]
        p.append(cdf.p_stable(x))
        n_valid.append(int(np.isfinite(x).sum()))
        stats.append(_max_real_summary(x))
    out = {"available": True, "factors": [float(f) for f in factors], "p_stable": p, "n_valid": n_valid,
           "max_real": {k: [st[k] for st in stats] for k in ("median", "q05", "q95", "mean")},
           "n_applications": int(usable.sum()),
           "exponents": {k: e["time"] for k, e in _exponents(law).items()
                         if k in set(ms.parameter_names) and e["time"]},
           "frozen_limit": None,
           "method": "rates f times faster relative to the mechanics through the law file's time exponents "
                     "(p -> p f^(-e_time)), nominal law of every usable application at the study's operating "
                     "point; f = 1 is the study itself"}
    if frozen is not None:
        x = np.asarray(frozen, dtype=np.float64)[usable]
        out["frozen_limit"] = {"p_stable": cdf.p_stable(x), "max_real": _max_real_summary(x),
                               "n_valid": int(np.isfinite(x).sum()), "source": frozen_source}
    reference = out["frozen_limit"]["p_stable"] if frozen is not None else p[list(factors).index(1.0)]
    gaps = np.abs(np.asarray(p, dtype=np.float64) - reference)
    k = int(np.nanargmax(gaps)) if np.isfinite(gaps).any() else 0
    out["largest_departure"] = {"factor": float(factors[k]), "p_stable": p[k], "pp": 100.0 * float(p[k] - reference),
                                "from": "frozen_limit" if frozen is not None else "f = 1"}
    return out


#: the frequency range that defines brake squeal (Hz): where a brake the minimal model stands
#: for would sit when its squeal frequency is not declared
SQUEAL_BAND_HZ = (1000.0, 16000.0)


def physical_time_scale(ms, s: np.ndarray, mode_hz: float | None,
                        brake_hz: float | None = None, source: str = "") -> dict:
    """The factor ``f`` that maps the tribometer's seconds to the brake's, and P(stable) there.

    The study runs the law's rates in the mechanics' own time unit (``f = 1``: one tribometer
    second is one model time unit). A model whose unstable mode has frequency ``mode_hz`` in
    its own units, standing for a brake that squeals at ``brake_hz`` (Hz), has its time unit
    ``mode_hz / brake_hz`` seconds long, so the law's physical rates are ``f = mode_hz /
    brake_hz`` times the study's. ``brake_hz`` None: the squeal band 1-16 kHz
    (:data:`SQUEAL_BAND_HZ`) gives the range of ``f``. Returns
    ``time_scale_sweep.physical_time_scale``.
    """
    from ..data import scaling

    if not mode_hz or not np.isfinite(mode_hz) or mode_hz <= 0:
        return {"available": False, "reason": "no frequency of the model's dominant mode"}
    law = _law(ms.model)
    raw = nominal_parameters(ms)
    usable = np.isfinite(ms.nominal)

    def p_at(f: float) -> float:
        return cdf.p_stable(_evaluate(ms.evaluator, scaling.to_model_units(raw, s, law, time_factor=f))[usable])

    band = [mode_hz / SQUEAL_BAND_HZ[1], mode_hz / SQUEAL_BAND_HZ[0]]
    out = {"available": True, "mode_frequency_model_hz": float(mode_hz), "squeal_band_hz": list(SQUEAL_BAND_HZ),
           "factor_band": band, "p_stable_band": [p_at(f) for f in band],
           "brake_frequency_hz": None if brake_hz is None else float(brake_hz),
           "factor": None, "p_stable": None, "source": source or "squeal band (no frequency declared)",
           "method": "f = (frequency of the model's dominant mode in its own time unit) / (the brake's squeal "
                     "frequency in Hz): the law's rates in seconds measured against the brake's period"}
    if brake_hz is not None:
        out["factor"] = float(mode_hz / brake_hz)
        out["p_stable"] = p_at(out["factor"])
    return out

