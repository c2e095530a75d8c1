"""Integrate a friction law alone under measured inputs (RK4, loop in generated C).

The law's states (e.g. ``mu``, ``T_p``) follow ``FrictionLaw.rates`` driven by the
measured contact inputs (``F_n(t)``, ``v_r(t)``), sampled uniformly at ``dt``. RK4 steps
from sample k to k+1 use the inputs at k, their linear interpolation at the half step,
and k+1: the ``linear`` convention of :mod:`modelgen.lawsim.hold`, shared by the fits and
the synthetic generator (compiled into the generated C; :data:`INPUT_HOLD` states it). The
C loop runs inside the generated library; without a compiler the NumPy module integrates
all applications of a batch at once.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import UserError

#: the input convention of the generated RK4 loop (fixed in the template: linear between samples)
INPUT_HOLD = "linear"


def resolve_model(law_name_or_model):
    """The model whose generated code simulates ``law_name_or_model``.

    A :class:`~modelgen.model.Model` is returned as it is; a name is the name of a dynamic
    friction law of a shipped model (e.g. ``"ostermeyer"``), else a shipped model name or
    a model-file path (:mod:`modelgen.registry`).
    """
    from .. import registry

    if not isinstance(law_name_or_model, str | Path):
        return law_name_or_model
    return registry.model_with_law(str(law_name_or_model)) or registry.model(law_name_or_model)


def _law_params(ev, params, batch: int | None) -> np.ndarray:
    names = ev.law_parameter_names
    if isinstance(params, Mapping):
        unknown = [k for k in params if k not in names]
        if unknown:
            raise UserError(f"unknown friction-law parameter {unknown[0]!r}; the law has: {', '.join(names)}")
        values = [np.asarray(params.get(name, ev.defaults[name]), dtype=np.float64) for name in names]
        q = np.stack(np.broadcast_arrays(*values), axis=-1) if values else np.zeros((0,))
    else:
        q = np.asarray(params, dtype=np.float64)
    q = q.reshape(-1, len(names)) if batch is not None else q.reshape(1, -1)
    if q.shape[1] != len(names):
        raise UserError(f"friction-law parameters must have {len(names)} values ({', '.join(names)}), "
                        f"got shape {np.shape(params)}")
    return q


def simulate_batch(law_name_or_model, params, x0, inputs, dt: float, backend: str = "auto") -> np.ndarray:
    """Integrate B applications at once.

    ``params``: (B, n_law_params) in ``FrictionLaw.params`` order (or a mapping of
    (B,) arrays); ``x0``: (B, n_states); ``inputs``: (B, n_inputs, T) in
    ``FrictionLaw.inputs`` order, sampled every ``dt`` seconds. Returns (B, n_states, T).
    """
    from .. import registry

    ev = registry.evaluator(resolve_model(law_name_or_model), backend)
    inputs_, states = ev.law_input_names, ev.law_state_names
    u = np.ascontiguousarray(inputs, dtype=np.float64)
    if u.ndim != 3 or u.shape[1] != len(inputs_):
        raise UserError(f"inputs must have shape (B, {len(inputs_)}, T) with rows "
                        f"{', '.join(inputs_)}, got {np.shape(inputs)}")
    batch, _, steps = u.shape
    q = np.ascontiguousarray(np.broadcast_to(_law_params(ev, params, batch), (batch, len(ev.law_parameter_names))))
    s0 = np.ascontiguousarray(np.broadcast_to(np.asarray(x0, dtype=np.float64).reshape(-1, len(states)),
                                              (batch, len(states))))
    if not states or steps == 0:
        return np.empty((batch, len(states), steps))
    if not np.isfinite(dt) or dt <= 0:
        raise UserError(f"time step dt must be positive, got {dt}")
    return ev.law_simulate(q, s0, u, float(dt))


def simulate_law(law_name_or_model, params, x0, inputs, dt: float, backend: str = "auto") -> np.ndarray:
    """Integrate one application: ``params`` (n_law_params,) or mapping, ``x0`` (n_states,),
    ``inputs`` (n_inputs, T) sampled every ``dt`` s. Returns states (n_states, T)."""
    u = np.asarray(inputs, dtype=np.float64)
    if u.ndim != 2:
        raise UserError(f"inputs must have shape (n_inputs, T), got {u.shape}")
    return simulate_batch(law_name_or_model, params, np.asarray(x0, dtype=np.float64)[None], u[None], dt,
                          backend)[0]
