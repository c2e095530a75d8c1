"""Integrate a friction law alone under measured inputs (RK4, loop in generated C).

The law's states (e.g. ``mu``, ``T_p``) follow ``FrictionLaw.rates`` driven by the
measured contact inputs (``F_n(t)``, ``v_r(t)``), sampled uniformly at ``dt``. RK4 steps
from sample k to k+1 use the inputs at k, their linear interpolation at the half step,
and k+1. The C loop runs inside the generated library; without a compiler the NumPy
module integrates all applications of a batch at once.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import UserError

_EVALUATORS: dict[tuple, object] = {}
_MODELS: dict[str, object] = {}


def resolve_model(law_name_or_model):
    """The model whose generated code simulates ``law_name_or_model``.

    A :class:`~modelgen.model.Model` is returned as is; a name is a shipped model or the
    name of a dynamic friction law of one (e.g. ``"ostermeyer"``), else a model file path.
    Names are resolved once per process.
    """
    from ..model import Model, load_model, shipped_models

    if isinstance(law_name_or_model, Model):
        return law_name_or_model
    text = str(law_name_or_model)
    if text not in _MODELS:
        found = None
        for name in shipped_models():
            model = load_model(name)
            if model.name == text or (model.spec.law.name == text and model.spec.law.states):
                found = model
                break
        _MODELS[text] = found if found is not None else load_model(law_name_or_model)
    return _MODELS[text]


def evaluator_for(model, backend: str = "auto"):
    """The (per-process cached) generated evaluator of ``model`` for ``backend``."""
    key = (model.name, model.spec.hash, backend)
    if key not in _EVALUATORS:
        from .evaluators import make_evaluator

        _EVALUATORS[key] = make_evaluator(model, backend)
    return _EVALUATORS[key]


def _law_params(ev, params, batch: int | None) -> np.ndarray:
    names = ev.module.LAW_PARAMETERS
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
    model = resolve_model(law_name_or_model)
    ev = evaluator_for(model, backend)
    m = ev.module
    u = np.ascontiguousarray(inputs, dtype=np.float64)
    if u.ndim != 3 or u.shape[1] != len(m.LAW_INPUTS):
        raise UserError(f"inputs must have shape (B, {len(m.LAW_INPUTS)}, T) with rows "
                        f"{', '.join(m.LAW_INPUTS)}, got {np.shape(inputs)}")
    batch, _, steps = u.shape
    q = np.ascontiguousarray(np.broadcast_to(_law_params(ev, params, batch), (batch, len(m.LAW_PARAMETERS))))
    s0 = np.ascontiguousarray(np.broadcast_to(np.asarray(x0, dtype=np.float64).reshape(-1, len(m.LAW_STATES)),
                                              (batch, len(m.LAW_STATES))))
    out = np.empty((batch, len(m.LAW_STATES), steps))
    if not m.LAW_STATES or steps == 0:
        return out
    if not np.isfinite(dt) or dt <= 0:
        raise UserError(f"time step dt must be positive, got {dt}")
    if ev.library:
        ev.library.fn["law_simulate"](q.ctypes.data, s0.ctypes.data, u.ctypes.data, steps, float(dt),
                                      out.ctypes.data, batch)
        return out
    return _rk4_numpy(m.law_rates, q.T.copy(), s0.T.copy(), u, float(dt), out)


def _rk4_numpy(rates, q, s, u, dt, out):
    """Same scheme as the C loop, vectorised over the batch (q (n_q, B), s (n_s, B))."""
    k = [np.empty_like(s) for _ in range(4)]
    out[:, :, 0] = s.T
    for t in range(u.shape[2] - 1):
        u0, u1 = u[:, :, t].T, u[:, :, t + 1].T
        uh = 0.5 * (u0 + u1)
        rates(q, s, u0, k[0])
        rates(q, s + 0.5 * dt * k[0], uh, k[1])
        rates(q, s + 0.5 * dt * k[1], uh, k[2])
        rates(q, s + dt * k[2], u1, k[3])
        s = s + dt / 6.0 * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])
        out[:, :, t + 1] = s.T
    return out


def simulate_law(law_name_or_model, params, x0, inputs, dt: float, backend: str = "auto") -> np.ndarray:
    """Integrate one application: ``params`` (n_law_params,) or mapping, ``x0`` (n_states,),
    ``inputs`` (n_inputs, T) sampled every ``dt`` s. Returns states (n_states, T)."""
    u = np.asarray(inputs, dtype=np.float64)
    if u.ndim != 2:
        raise UserError(f"inputs must have shape (n_inputs, T), got {u.shape}")
    return simulate_batch(law_name_or_model, params, np.asarray(x0, dtype=np.float64)[None], u[None], dt,
                          backend)[0]
