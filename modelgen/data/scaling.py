"""Tribometer -> model similarity of a friction law, read from its model files.

A law identified on a tribometer runs in the brake model at a different operating point.
The law file's ``[similarity]`` names the matched law-level quantity ``q`` (an expression
of the law's inputs, e.g. the load-speed product ``abs(F_n*v_r)``) and, per parameter and
state, its exponents (see ``docs/model-files.md``). The mechanics file's
``[operating_point]`` names the contact quantities whose steady-state values are the law's
inputs in the model. With

    s = q_model / q_ref

(``q_ref``: the procedure's reference value, by default the median over usable
applications of each application's mean ``q`` on the measured inputs), a parameter's
model value is ``p * s**e_quantity``. ``q_model`` is ``q`` at the model's operating
point: its steady state at the default mechanics *with the law mapped by this s*
(:func:`mapped_operating_point`), so ``s`` is the fixed point ``s = q_model(s) / q_ref``;
the law there is the procedure's identified one (:func:`representative_law`), so that ``s``
follows a change of the data's units exactly.
The law's default parameters are in tribometer units; evaluated unmapped at the model's
inputs they would put the model at an operating point that depends on the units the
model is written in. At the fixed point the model's steady coefficient is the law's at
``q_ref`` (the map leaves the law invariant), whatever the model's units. The ``time``
exponents scale the law's rates relative to the mechanics: rates ``f`` times faster map
``p -> p * f**(-e_time)``.

A law with inputs and without ``[similarity]`` is refused with one line when the study
needs the map (never passed through unscaled); a law without inputs (Coulomb) needs none.
The declarations are checked for invariance when the model is derived
(:mod:`modelgen.symbolic.similarity`).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..fe.model import FEModel

#: dimensions a similarity exponent can refer to (``[similarity.exponents]``)
DIMENSIONS = ("quantity", "time")


def needs_similarity(law) -> bool:
    """True when the law's parameters can depend on the operating point (it has inputs)."""
    return bool(law.input_names)


def require_similarity(law) -> dict:
    """The law's similarity declaration, or a one-line refusal naming the law file (of its
    :class:`~modelgen.lawsim.facts.LawFacts`: ``{"exponents": ..., "text": ...}``, no expression)."""
    from ..lawsim.facts import LawFacts

    exponents = law.similarity_exponents if isinstance(law, LawFacts) else \
        (None if law.similarity is None else law.similarity["exponents"])
    if exponents is None:
        raise UserError(f"friction law {law.name!r} has inputs ({', '.join(law.input_names)}) but "
                        "declares no [similarity]: the study cannot map its tribometer parameters to the model "
                        "(declare the matched quantity and every parameter's exponents, docs/model-files.md)",
                        source=law.source or None)
    if isinstance(law, LawFacts):
        return {"exponents": exponents, "text": law.similarity_text}
    return law.similarity


def to_model_units(params: dict, s, law, time_factor=1.0) -> dict:
    """Law parameters from tribometer to model units.

    ``params``: name -> float or array (other names pass unchanged); ``s``: the quantity
    scale factor (scalar, or an array broadcasting against the values, e.g. one per
    application); ``time_factor``: rates this many times faster (1: unchanged);
    ``law``: a ``FrictionLaw``. A law without inputs is returned unchanged, and so is every
    law without ``[similarity]`` at ``s = 1`` and ``time_factor = 1`` (the identity
    whatever the exponents would be: the parameters used in model units as they are,
    ``--operating-point model``, need no ``[similarity]``).
    """
    if not needs_similarity(law) or (not _declares_similarity(law) and _identity(s, time_factor)):
        return dict(params)
    exps = require_similarity(law)["exponents"]
    out = {}
    for name, value in params.items():
        e = exps.get(name)
        if e is None:
            out[name] = value
            continue
        factor = np.asarray(s, dtype=np.float64) ** e["quantity"]
        if time_factor != 1.0 or e["time"]:
            factor = factor * np.asarray(time_factor, dtype=np.float64) ** (-e["time"])
        out[name] = value * factor if np.ndim(factor) or np.ndim(value) else value * float(factor)
    return out


def _declares_similarity(law) -> bool:
    from ..lawsim.facts import LawFacts

    return (law.similarity_exponents if isinstance(law, LawFacts) else law.similarity) is not None


def _identity(s, time_factor) -> bool:
    """True when the map with scale ``s`` and ``time_factor`` is the identity (both exactly 1)."""
    return bool(np.all(np.asarray(s) == 1.0) and np.all(np.asarray(time_factor) == 1.0))


def to_tribometer_units(params: dict, s, law, time_factor=1.0) -> dict:
    """Inverse of :func:`to_model_units`."""
    return to_model_units(params, 1.0 / np.asarray(s, dtype=np.float64), law, 1.0 / np.asarray(time_factor))


def scale_factor(q_model: float, q_ref: float) -> float:
    """s = q_model / q_ref (both of the same matched quantity).

    Raises :class:`~modelgen.errors.UserError` (one line, exit 2) unless both are positive
    finite numbers (a procedure without load or speed, a model without normal force).
    """
    if not (np.isfinite(q_ref) and np.isfinite(q_model) and q_ref > 0 and q_model > 0):
        raise UserError(f"no scale factor from tribometer to model: the matched quantities must be positive "
                        f"(model {q_model:.6g}, procedure reference {q_ref:.6g})")
    return float(q_model) / float(q_ref)


def matched_quantity(law):
    """``q(inputs)`` as a NumPy function of the law's inputs (keyword arrays by input name),
    lambdified once with the law's facts (:func:`modelgen.lawsim.facts.facts_of`)."""
    from ..lawsim.facts import facts_of

    require_similarity(law)
    facts = facts_of(law)
    fn, names = facts.functions["quantity"], list(facts.input_names)
    return lambda values: np.asarray(fn(*(values[n] for n in names)), dtype=np.float64)


def application_quantity(app, law, quantity=None) -> float:
    """Mean of the matched quantity over one application's measured inputs (NaN if unusable)."""
    if getattr(app, "status", "ok") != "ok":
        return float("nan")
    quantity = quantity or matched_quantity(law)
    values = {}
    for name in law.input_names:
        column = law.measured.get(name, name)
        if not hasattr(app, column):
            raise UserError(f"key 'measured.{name}': column {column!r} is not a measured signal",
                            source=law.source or None)
        values[name] = np.asarray(getattr(app, column), dtype=np.float64)
    q = quantity(values)
    q = q[np.isfinite(q)]
    return float(np.mean(q)) if q.size else float("nan")


def application_quantities(apps, law) -> np.ndarray:
    """:func:`application_quantity` of every application (n,), the matched quantity lambdified once."""
    quantity = matched_quantity(law)
    return np.array([application_quantity(a, law, quantity) for a in apps], dtype=np.float64)


def reference_value(per_application) -> float:
    """q_ref: the median of the per-application means (non-finite ones left out)."""
    values = np.asarray(per_application, dtype=np.float64)
    values = values[np.isfinite(values)]
    if not values.size:
        raise UserError("no reference value: no application has a finite mean of the law's matched quantity")
    return float(np.median(values))


@functools.singledispatch
def operating_point(model, evaluator=None) -> dict:
    """The model's operating point at its default parameters, the law's as they are (``s = 1``).

    Returns ``{"inputs": contact quantity -> value, "q": matched quantity there}`` from the
    mechanics' ``[operating_point]`` at the steady state of the model's ``evaluator`` (None:
    one built for this call, ``model.evaluator()``). The operating point of the similarity
    map, with the law in model units, is :func:`mapped_operating_point`.
    """
    _point_declared(model)
    eq = (evaluator if evaluator is not None else model.evaluator()).equilibrium({})
    inputs = {name: float(np.asarray(v).ravel()[0]) for name, v in _point_inputs(model, eq, {}).items()}
    out = {"inputs": inputs}
    quantity = model.facts.functions["quantity"]
    if quantity is not None:                       # matched_quantity's function, at the operating point
        out["q"] = float(np.asarray(quantity(*(np.float64(inputs[k]) for k in model.facts.input_names)),
                                    dtype=np.float64))
    return out


def _point_declared(model) -> None:
    """Refuse (one line naming the mechanics file) a symbolic model whose mechanics declare no
    ``[operating_point]`` for every input of the law."""
    facts = model.facts
    point = facts.operating_point
    if point is None:
        raise UserError(f"mechanics of {model.name!r} declares no [operating_point]: the study does not know "
                        "where to evaluate the friction law (docs/model-files.md)",
                        source=str(model.spec.mechanics.path))
    missing = [s for s in facts.input_names if s not in point]
    if missing:
        raise UserError(f"key 'operating_point.quantities': the law uses {missing[0]!r}, which the operating "
                        f"point does not list", source=str(model.spec.mechanics.path))


def _point_inputs(model, eq: dict, params: dict) -> dict:
    """The contact quantities of a symbolic model's ``[operating_point]`` at its steady state
    ``eq`` (name -> (N,)) with the parameters ``params`` (the others at their defaults)."""
    n = np.asarray(next(iter(eq.values()))).size if eq else 1
    namespace = {f"{name}_0": np.asarray(value, dtype=np.float64).reshape(-1) for name, value in eq.items()}
    namespace.update(model.parameters)
    namespace.update({k: np.asarray(v, dtype=np.float64) for k, v in params.items()})
    return {name: np.broadcast_to(np.asarray(fn(*(namespace[s] for s in names)), dtype=np.float64), (n,))
            for name, (names, fn) in model.facts.operating_point.items()}


@operating_point.register
def _matrix_operating_point(model: FEModel, evaluator=None) -> dict:
    """:func:`operating_point` of a matrix model: its ``[contact]`` operating values at the
    default parameters (with the steady coefficient they imply)."""
    from ..fe.evaluator import operating_values

    law = model.law
    values = operating_values(model, np.array([[v] for v in model.parameters.values()], dtype=np.float64))
    inputs = {name: float(values[name][0]) for name in law.input_names}
    bad = [k for k, v in inputs.items() if not np.isfinite(v)]
    if bad:
        raise UserError(f"the operating point of {model.name!r} at its default parameters is not valid "
                        f"({bad[0]} is not finite)", source=str(model.spec.mechanics.path))
    out = {"inputs": inputs}
    if law.similarity is not None:
        out["q"] = float(matched_quantity(law)({k: np.float64(v) for k, v in inputs.items()}))
    return out


#: the fixed point s = q_model(s) / q_ref has converged when s moves by at most this, relatively
FIXED_POINT_RTOL = 1e-12
#: iterations allowed (the Hoffmann models converge in 4 to 6 secant steps)
FIXED_POINT_ITERATIONS = 50


def model_quantity(model, evaluator, params: dict) -> tuple[np.ndarray, dict, np.ndarray]:
    """``q`` at the model's steady state with the law's parameters ``params`` (model units,
    name -> (N,); mechanics at their defaults): ``(q (N,), inputs name -> (N,), reason (N,))``,
    NaN and the evaluator's reason where the steady state is not valid."""
    if isinstance(model, FEModel):
        from ..fe.evaluator import operating_values

        P = evaluator.parameter_array(params) if evaluator is not None else _matrix_columns(model, params)
        values = operating_values(model, P)
        law = model.law
        inputs = {name: np.asarray(values[name], dtype=np.float64) for name in law.input_names}
        fn, names = matched_quantity(law), law.input_names
    else:
        _point_declared(model)
        evaluator = evaluator if evaluator is not None else model.evaluator()
        inputs = _point_inputs(model, evaluator.equilibrium(params), params)
        names = model.facts.input_names
        quantity = model.facts.functions["quantity"]
        fn = lambda values: np.asarray(quantity(*(values[k] for k in names)), dtype=np.float64)  # noqa: E731
    n = next(iter(inputs.values())).size
    with np.errstate(invalid="ignore", over="ignore"):
        q = np.broadcast_to(fn({k: inputs[k] for k in names}), (n,)).astype(np.float64)
    reason = np.full(n, "", dtype=object)
    bad = ~(np.isfinite(q) & (q > 0))
    if bad.any():
        why = _reasons(evaluator, params, n) if evaluator is not None else np.full(n, "", dtype=object)
        reason[bad] = [w or f"the matched quantity is {v:.6g} there, not positive" for w, v in zip(why[bad], q[bad])]
    return q, inputs, reason


def _matrix_columns(model, params: dict) -> np.ndarray:
    n = max([np.asarray(v).size for v in params.values()] or [1])
    return np.array([np.broadcast_to(np.asarray(params.get(k, v), dtype=np.float64), (n,))
                     for k, v in model.parameters.items()], dtype=np.float64)


def _reasons(evaluator, params: dict, n: int) -> np.ndarray:
    try:
        _, why = evaluator.validity(params)
    except (AttributeError, NotImplementedError):
        return np.full(n, "", dtype=object)
    return np.broadcast_to(np.asarray(why, dtype=object), (n,)).copy()


def mapped_operating_point(model, evaluator, q_ref, strict: bool = True, start=None, law_parameters=None) -> dict:
    """The model's operating point with its law mapped to model units: the fixed point
    ``s = q_model(s) / q_ref``, for one reference value or an array of them (K,).

    ``q_model(s)``: the matched quantity at the model's steady state (mechanics at their
    defaults) with the law's parameters ``law_parameters`` (name -> float, tribometer units;
    None or a name left out: the law file's default) mapped by ``s`` (:func:`to_model_units`).
    The study passes the procedure's identified law (:func:`representative_law`): the law
    file's defaults are a fit's start, in whatever units its author measured in, and an
    operating point computed with them would move with the units of the data. Solved by secant steps on ``log s``, to
    :data:`FIXED_POINT_RTOL`, from ``start``: None, the first ``q_ref`` from ``s_0 =
    q_model(1) / q_ref`` (the law unmapped) and every other from the first's fixed point
    ``s_1``, the mapped estimate ``s_1 q_ref,1 / q_ref`` (exact where the model's ``q`` does
    not move with the law's map, which moves it little: 4 evaluations of the steady state
    instead of 5 for the Hoffmann-Ostermeyer model in SI, (t, mm, s) and (g, mm, s)); an
    array (K,) of such estimates (non-positive or NaN entries: from ``s = 1``); or
    ``"unmapped"``, every ``q_ref`` from ``s = 1``. Returns ``{"s", "q", "inputs": name ->
    (K,), "iterations" (the most any stage took), "reason": (K,) "" where converged}``
    (arrays, or floats for a scalar ``q_ref``; ``"unmapped"``: ``{"inputs", "q"}`` at ``s =
    1``, the law used as model units; None when no ``q_ref`` started there).
    ``strict``: a :class:`~modelgen.errors.UserError` (one line naming the
    mechanics file, the reference value and why) where the fixed point is not found; else
    NaN there and the reason.
    """
    law = _law_of(model)
    scalar = np.ndim(q_ref) == 0
    q_ref = np.atleast_1d(np.asarray(q_ref, dtype=np.float64))
    given = law_parameters or {}
    defaults = {k: np.full(q_ref.size, float(given.get(k, model.parameters[k]))) for k in law.parameter_names}
    state = _FixedPoint(model, evaluator, law, defaults, q_ref)
    state.solve(start)
    if strict and state.reason.any():
        k = int(np.flatnonzero(state.reason != "")[0])
        raise UserError(f"no operating point of {model.name!r} under the similarity map at q_ref = {q_ref[k]:.6g}: "
                        f"{state.reason[k]}", source=str(model.spec.mechanics.path))
    first = (lambda v: v[0]) if scalar else (lambda v: v)    # noqa: E731 - a scalar q_ref: its one value
    return {"s": first(state.s), "q": first(state.q), "inputs": {k: first(v) for k, v in state.inputs.items()},
            "iterations": state.iterations, "reason": first(state.reason), "q_ref": first(q_ref),
            "unmapped": state.unmapped}


def median_and_application_points(model, evaluator, q_median: float, q_apps,
                                  law_parameters=None) -> tuple[dict, np.ndarray]:
    """The fixed points at the median ``q_ref`` and at every application's own level at once:
    ``(point, s_apps)``, ``point`` the :func:`mapped_operating_point` result over ``[q_median,
    q_apps[ok]...]`` (index 0 the median's, solved from ``s = 1``, the applications' from the
    median's fixed point), ``s_apps`` (n,) each application's own factor
    ``s_i = q_model(s_i) / q_i`` (NaN where ``q_i`` is not a positive number). A fixed point
    not found, at the median or at an application's level, is refused in one line naming the
    mechanics file and the application. ``law_parameters``: as for :func:`mapped_operating_point`."""
    q_apps = np.asarray(q_apps, dtype=np.float64)
    ok = np.isfinite(q_apps) & (q_apps > 0)
    fixed = mapped_operating_point(model, evaluator, np.concatenate([[q_median], q_apps[ok]]), strict=False,
                                   law_parameters=law_parameters)
    reason, where = fixed["reason"], str(model.spec.mechanics.path)
    if reason[0]:
        raise UserError(f"no operating point of {model.name!r} under the similarity map at the median q_ref = "
                        f"{q_median:.6g}: {reason[0]}", source=where)
    bad = reason[1:] != ""
    if bad.any():
        k = int(np.flatnonzero(ok)[np.flatnonzero(bad)[0]])
        raise UserError(f"no operating point of {model.name!r} under the similarity map at the level of application "
                        f"{k} (q = {q_apps[k]:.6g}): {reason[1:][bad][0]}", source=where)
    s = np.full(q_apps.size, np.nan)
    s[ok] = fixed["s"][1:]
    return fixed, s


def representative_law(records, names) -> tuple[dict | None, int]:
    """The procedure's identified law for its operating point: per parameter, the median over
    the applications fitted ``ok`` of their identified values (tribometer units), and how many
    there were; ``(None, 0)`` when none was (the law file's defaults are then used).

    The median commutes with every change of units (a positive factor, an offset), so the
    operating point, and every result mapped through it, does not depend on the units of the
    measurement file's columns as long as the law's ``[similarity]`` carries them."""
    rows = [r.params for r in records if r.status == "ok" and all(np.isfinite(r.params.get(k, np.nan)) for k in names)]
    if not rows:
        return None, 0
    return {k: float(np.median([p[k] for p in rows])) for k in names}, len(rows)


def _law_of(model):
    """The model's law: a symbolic model's sympy-free facts (``model.facts``), a matrix model's law."""
    return model.facts if getattr(type(model), "facts", None) is not None else model.law


class _FixedPoint:
    """Secant iteration on ``h(u) = log(q_model(e^u) / q_ref) - u`` for every reference value,
    in stages of rows (:meth:`solve`)."""

    def __init__(self, model, evaluator, law, defaults, q_ref):
        self.model, self.evaluator, self.law, self.defaults, self.q_ref = model, evaluator, law, defaults, q_ref
        self.reason = np.full(q_ref.size, "", dtype=object)
        self.q = np.full(q_ref.size, np.nan)
        self.inputs: dict = {}
        self.iterations = 0
        self.unmapped = None

    def g(self, s: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``q_model(s) / q_ref`` of ``rows`` (NaN where the mapped steady state is not valid,
        its reason kept)."""
        params = to_model_units({k: v[rows] for k, v in self.defaults.items()}, s, self.law)
        q, inputs, why = model_quantity(self.model, self.evaluator, params)
        self.q[rows] = q
        for k, v in inputs.items():
            self.inputs.setdefault(k, np.full(self.q_ref.size, np.nan))[rows] = v
        reason = self.reason[rows]
        fresh = (why != "") & (reason == "")
        reason[fresh] = [f"the steady state with the law mapped by s = {v:.6g} is not valid ({w})"
                         for v, w in zip(s[fresh], why[fresh])]
        self.reason[rows] = reason
        return q / self.q_ref[rows]

    def _stages(self, start):
        """``(rows, their start or None: from s = 1)`` in order (:func:`mapped_operating_point`);
        the second stage's start is read once the first is solved."""
        n = self.q_ref.size
        if isinstance(start, str) or (start is None and n == 1):
            yield np.arange(n), None
            return
        if start is not None:
            yield np.arange(n), np.broadcast_to(np.asarray(start, dtype=np.float64), (n,))
            return
        yield np.arange(1), None
        s1 = self.q[0] / self.q_ref[0] if self.reason[0] == "" else np.nan
        yield np.arange(1, n), s1 * self.q_ref[0] / self.q_ref[1:]

    def solve(self, start=None) -> None:
        if not (np.all(np.isfinite(self.q_ref)) and np.all(self.q_ref > 0)):
            raise UserError(f"no scale factor from tribometer to model: the reference value of the matched "
                            f"quantity must be positive (procedure reference {float(np.min(self.q_ref)):.6g})")
        for rows, first in self._stages(start):
            self.iterations = max(self.iterations, self._iterate(rows, first))
        bad = self.reason != ""
        self.s = np.where(bad, np.nan, self.q / self.q_ref)
        self.q = np.where(bad, np.nan, self.q)
        self.inputs = {k: np.where(bad, np.nan, v) for k, v in self.inputs.items()}

    def _iterate(self, rows: np.ndarray, start) -> int:
        """The secant steps of ``rows`` from ``start`` (None, or a non-positive entry: ``s = 1``,
        the law unmapped, kept as ``unmapped`` for row 0); the number of evaluations."""
        with np.errstate(divide="ignore", invalid="ignore"):
            u0 = np.zeros(rows.size) if start is None else np.where(np.isfinite(start) & (start > 0),
                                                                    np.log(start), 0.0)
        h0 = np.log(self.g(np.exp(u0), rows)) - u0
        if start is None and rows[0] == 0:
            self.unmapped = {"inputs": {k: float(v[0]) for k, v in self.inputs.items()}, "q": float(self.q[0])}
        u1 = u0 + h0                                     # a plain step of the map s -> q_model(s) / q_ref
        h1 = np.log(self.g(np.exp(u1), rows)) - u1
        iterations = 2
        while True:
            done = np.abs(h1) <= FIXED_POINT_RTOL
            open_ = ~done & (self.reason[rows] == "")
            if not open_.any():
                return iterations
            if iterations >= FIXED_POINT_ITERATIONS:
                self.reason[rows[open_]] = [f"the fixed point s = q_model(s) / q_ref did not converge in "
                                            f"{iterations} iterations (s = {np.exp(u):.6g}, relative change "
                                            f"{abs(h):.3g})" for u, h in zip(u1[open_], h1[open_])]
                return iterations
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = (h1 - h0) / (u1 - u0)
                step = np.where(np.isfinite(slope) & (slope != 0), -h1 / slope, h1)   # else a plain step
            step = np.where(done, 0.0, np.clip(step, -2.0, 2.0))
            u0, h0 = u1, h1
            u1 = u1 + step
            h1 = np.where(done, h0, np.log(self.g(np.exp(u1), rows)) - u1)
            iterations += 1


def reference_power(procedure_or_truth) -> float:
    """P_ref, W: median over applications of the mean measured |F_n v| of each application.

    The reader's load-speed summary (``ApplicationSummary.mean_power``), reported by
    ``modelgen data info``. Accepts a :class:`~modelgen.data.read.Procedure` (failed
    applications excluded), a ground-truth dict from :func:`~modelgen.data.synth.read_truth`
    (mean of the noise-free power), a path to either file, or an array of per-application
    mean powers. A procedure without a usable application raises the one-line ``no usable
    application out of N (reasons: ...)`` :class:`~modelgen.errors.DataFileError`; no
    finite power at all a :class:`~modelgen.errors.UserError`.
    """
    from .read import Procedure, open_procedure

    obj = procedure_or_truth
    if isinstance(obj, (str, Path)):
        path = Path(obj)
        if path.name.endswith(".truth.parquet"):
            from .synth import read_truth
            obj = read_truth(path)
        else:
            obj = open_procedure(path)
    if isinstance(obj, Procedure):
        obj.require_usable()
        values = [a.mean_power for a in obj.index if a.status == "ok"]
    elif isinstance(obj, dict):
        values = obj["mean_power"]
    else:
        values = obj
    values = np.asarray(values, dtype=float)
    if not np.isfinite(values).any():
        raise UserError("no reference power: no application has a finite mean load-speed product |F_n v|")
    return reference_value(values)
