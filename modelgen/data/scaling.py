"""Mapping between tribometer units and the minimal model's friction power |r|.

On the tribometer the Ostermeyer law is driven by ``P = |F_n * v|`` in W (N·m/s) and the
fitted parameters are in tribometer units. The minimal model drives the same law with
``|r| = |F_n * v_r|`` in its own units (about 7.5 at the default mechanics). The map is a
single scale factor ``s = r_ref_model / P_ref``: the model's ``|r| = s * P``, where
``P_ref`` is the procedure's reference power (the median over applications of the mean
``|F_n v|`` of each application) and ``r_ref_model`` the model's ``|F_n v_belt|`` at its
operating point (passed in by the caller).

Under ``r -> s * r`` the law keeps its trajectories exactly when
``alpha -> alpha / s``, ``beta -> s * beta``, ``gamma -> s * gamma``,
``epsilon -> epsilon / s``, with ``delta`` and ``T0`` unchanged. Hence the steady state at
the model's operating point equals ``gamma * (T0 + epsilon * P_ref) / (beta + P_ref)`` in
tribometer units.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError

#: exponent of s in each law parameter's model value: p_model = p * s**k
SCALE_EXPONENT = {"alpha": -1, "beta": 1, "gamma": 1, "delta": 0, "epsilon": -1, "T0": 0}


def scale_factor(r_ref_model: float, p_ref: float) -> float:
    """s = r_ref_model / P_ref (model |r| per W of tribometer friction power).

    Raises :class:`~modelgen.errors.UserError` (one line, exit 2) unless both are positive
    finite numbers (a procedure without friction power, a model without normal force).
    """
    if not (np.isfinite(p_ref) and np.isfinite(r_ref_model) and p_ref > 0 and r_ref_model > 0):
        raise UserError(f"no scale factor from tribometer to model friction power: the reference powers "
                        f"must be positive (model |F_n v_belt| = {r_ref_model:.6g}, procedure P_ref = "
                        f"{p_ref:.6g} W)")
    return float(r_ref_model) / float(p_ref)


def to_model_units(params: dict, s: float) -> dict:
    """Ostermeyer parameters from tribometer to model units (other entries unchanged).

    Values may be floats or arrays (broadcast). Returns a new dict.
    """
    return {k: (v * s ** SCALE_EXPONENT[k] if k in SCALE_EXPONENT else v) for k, v in params.items()}


def to_tribometer_units(params: dict, s: float) -> dict:
    """Inverse of :func:`to_model_units`."""
    return to_model_units(params, 1.0 / s)


def steady_state(params: dict, power) -> tuple:
    """Ostermeyer steady state (mu, T_p) at |r| = power (same units as params)."""
    power = np.abs(np.asarray(power, dtype=float))
    T = params["T0"] + params["epsilon"] * power
    return params["gamma"] * T / (params["beta"] + power), T


def reference_power(procedure_or_truth) -> float:
    """P_ref, W: median over applications of the mean |F_n v| of each application.

    Accepts a :class:`~modelgen.data.read.Procedure` (failed applications excluded), a
    ground-truth dict from :func:`~modelgen.data.synth.read_truth` (mean of the
    noise-free power), a path to either file, or an array of per-application mean powers.
    A procedure without a usable application raises the one-line ``no usable application
    out of N (reasons: ...)`` :class:`~modelgen.errors.DataFileError`; no finite power at
    all a :class:`~modelgen.errors.UserError`.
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
    values = values[np.isfinite(values)]
    if not values.size:
        raise UserError("no reference power: no application has a finite mean friction power |F_n v|")
    return float(np.median(values))
