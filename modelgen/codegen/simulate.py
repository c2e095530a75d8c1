"""Integrate a friction law alone under measured inputs, sampled uniformly at ``dt``.

The law's states (e.g. ``mu``, ``T_p``) follow its rates driven by the measured contact
inputs (``F_n(t)``, ``v_r(t)``). The law is compiled from its own file or expressions
(:func:`modelgen.lawsim.unit.law_unit`, keyed by their content: an edited law file named
like a shipped law is simulated with its own equations) and integrated by the project's
one friction-law integrator, :func:`modelgen.lawsim.exponential.integrate` (exact
matrix-exponential steps at the interval-mean input for laws linear in their states,
exponential Rosenbrock-Euler sub-steps for the others), with the ``linear`` input
convention of :mod:`modelgen.lawsim.hold` shared by the fits and the synthetic generator.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..lawsim import hold as _hold

#: the input convention of the integration (linear between samples)
INPUT_HOLD = _hold.DEFAULT


def resolve_law(law):
    """``(unit, defaults)`` of a friction law given as a model (its law, with the model's
    default overrides), a ``FrictionLaw``, a ``LawSpec``, a law-file path, or the bare
    name of a shipped law file (``"ostermeyer"`` for ``ostermeyer.toml``)."""
    from ..lawsim.unit import law_unit
    from ..symbolic.derive import FrictionLaw
    from ..symbolic.spec import LawSpec, read_law

    if not isinstance(law, FrictionLaw | LawSpec | str | Path):
        law = getattr(law, "law", law)          # a model: its friction law
    if isinstance(law, FrictionLaw):
        return law_unit(law), dict(law.defaults)
    if not isinstance(law, LawSpec):
        law = read_law(_law_file(law))
    return law_unit(law), {name: p.default for name, p in law.parameters.items()}


def _law_file(law) -> Path:
    from ..paths import models_dir

    path = Path(law)
    if path.is_file():
        return path
    shipped = models_dir() / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    if path.parent == Path(".") and shipped.is_file():
        return shipped
    raise UserError("no such law file", source=str(path))


def _law_params(unit, defaults, params, batch: int | None) -> np.ndarray:
    names = unit.params
    if isinstance(params, Mapping):
        unknown = [k for k in params if k not in names]
        if unknown:
            raise UserError(f"unknown friction-law parameter {unknown[0]!r}; the law has: {', '.join(names)}")
        values = [np.asarray(params.get(name, defaults[name]), dtype=np.float64) for name in names]
        q = np.stack(np.broadcast_arrays(*values), axis=-1) if values else np.zeros((0,))
    else:
        q = np.asarray(params, dtype=np.float64)
    q = q.reshape(-1, len(names)) if batch is not None else q.reshape(1, -1)
    if q.shape[1] != len(names):
        raise UserError(f"friction-law parameters must have {len(names)} values ({', '.join(names)}), "
                        f"got shape {np.shape(params)}")
    return q


#: the values of ``backend``: "numpy" composes a linear law's steps in NumPy, the others in C when it builds
BACKENDS = ("auto", "c", "numpy")


def simulate_batch(law, params, x0, inputs, dt: float, backend: str = "auto") -> np.ndarray:
    """Integrate B applications at once.

    ``law``: see :func:`resolve_law`; ``params``: (B, n_law_params) in the law's parameter
    order (or a mapping of (B,) arrays; missing ones take their defaults); ``x0``:
    (B, n_states); ``inputs``: (B, n_inputs, T) in the law's input order, sampled every
    ``dt`` seconds. Returns (B, n_states, T). ``backend``: see :data:`BACKENDS` (the
    results agree to 1e-13).
    """
    from ..lawsim.exponential import integrate

    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    unit, defaults = resolve_law(law)
    u = np.ascontiguousarray(inputs, dtype=np.float64)
    if u.ndim != 3 or u.shape[1] != len(unit.inputs):
        raise UserError(f"inputs must have shape (B, {len(unit.inputs)}, T) with rows "
                        f"{', '.join(unit.inputs)}, got {np.shape(inputs)}")
    batch, _, steps = u.shape
    q = np.broadcast_to(_law_params(unit, defaults, params, batch), (batch, len(unit.params)))
    s0 = np.broadcast_to(np.asarray(x0, dtype=np.float64).reshape(-1, len(unit.states)), (batch, len(unit.states)))
    if not unit.states or steps == 0:
        return np.empty((batch, len(unit.states), steps))
    if not np.isfinite(dt) or dt <= 0:
        raise UserError(f"time step dt must be positive, got {dt}")
    return integrate(unit, q, s0, u, float(dt), compiled=backend != "numpy")


def simulate_law(law, params, x0, inputs, dt: float, backend: str = "auto") -> np.ndarray:
    """Integrate one application: ``params`` (n_law_params,) or mapping, ``x0`` (n_states,),
    ``inputs`` (n_inputs, T) sampled every ``dt`` s. Returns states (n_states, T)."""
    u = np.asarray(inputs, dtype=np.float64)
    if u.ndim != 2:
        raise UserError(f"inputs must have shape (n_inputs, T), got {u.shape}")
    return simulate_batch(law, params, np.asarray(x0, dtype=np.float64)[None], u[None], dt, backend)[0]
