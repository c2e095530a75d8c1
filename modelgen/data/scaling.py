"""Tribometer -> model similarity of a friction law, read from its model files.

A law identified on a tribometer runs in the brake model at a different operating point.
The law file's ``[similarity]`` names the matched law-level quantity ``q`` (an expression
of the law's inputs, e.g. the load-speed product ``abs(F_n*v_r)``) and, per parameter and
state, its exponents (see ``docs/model-files.md``). The mechanics file's
``[operating_point]`` names the contact quantities whose steady-state values are the law's
inputs in the model. With

    s = q_model / q_ref

(``q_model``: ``q`` at the model's operating point, default parameters; ``q_ref``: the
procedure's reference value, by default the median over usable applications of each
application's mean ``q`` on the measured inputs), a parameter's model value is
``p * s**e_quantity``. The ``time`` exponents scale the law's rates relative to the
mechanics: rates ``f`` times faster map ``p -> p * f**(-e_time)``.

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


def reference_value(per_application) -> float:
    """q_ref: the median of the per-application means (non-finite ones left out)."""
    values = np.asarray(per_application, dtype=np.float64)
    values = values[np.isfinite(values)]
    if not values.size:
        raise UserError("no reference value: no application has a finite mean of the law's matched quantity")
    return float(np.median(values))


@functools.singledispatch
def operating_point(model, evaluator=None) -> dict:
    """The model's operating point at its default parameters.

    Returns ``{"inputs": contact quantity -> value, "q": matched quantity there}`` from the
    mechanics' ``[operating_point]`` at the steady state of the model's ``evaluator`` (None:
    one built for this call, ``model.evaluator()``).
    """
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
    eq = (evaluator if evaluator is not None else model.evaluator()).equilibrium({})
    namespace = {f"{name}_0": float(np.asarray(value).ravel()[0]) for name, value in eq.items()}
    namespace.update(model.parameters)
    inputs = {name: float(fn(*(namespace[s] for s in names))) for name, (names, fn) in point.items()}
    out = {"inputs": inputs}
    quantity = facts.functions["quantity"]
    if quantity is not None:                       # matched_quantity's function, at the operating point
        out["q"] = float(np.asarray(quantity(*(np.float64(inputs[k]) for k in facts.input_names)), dtype=np.float64))
    return out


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
