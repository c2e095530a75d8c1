"""The sign of a matrix model's friction stiffness, checked at load against its own friction force.

The structure's equation is ``M ẍ + D ẋ + K x = f`` with the friction force ``f = μ g`` on the
right-hand side (``[friction] force`` is ``g``, the force per unit coefficient, and the contact
quantities ``Q`` it depends on move with ``δQ = n_Q·x``, their ``displacement`` rows). Moved to
the left, the friction's displacement part is ``−μ ∂g/∂x``, so the assembly's ``∂K/∂μ`` should
be ``E = −Σ_Q (∂g/∂Q) n_Qᵀ`` (docs/fe.md). When the file's ``∂K/∂μ`` is exactly ``−E``, the
friction stiffness was written with the opposite sign (the Hoffmann brake's ``− mu*k2*E12``
never flutters): refused in one line; so is any other multiple ``c E`` (c = 1000: the stiffness in
N/mm and the force column in N, a unit change applied to part of the matrices; c = 0: no friction
stiffness at all). A ``∂K/∂μ`` that is not a multiple of ``E`` (friction stiffness from contacts
the file does not declare) is not judged. Compared on three random vectors
(no dense n × n product), at the default parameters and the default coefficient.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..errors import ModelFileError

#: relative agreement of ∂K/∂μ·r with ±E·r that counts as "the same matrix"
TOLERANCE = 1e-8


def check_friction_sign(spec, system, mu0: float) -> None:
    """Refuse a friction stiffness whose sign is opposite to the declared friction force, or
    that is another multiple of it (a unit change applied to part of the matrices, none)."""
    mech = spec.mechanics
    force = getattr(mech, "force", None)
    if force is None or not np.isfinite(mu0):
        return
    scalars = system.scalars
    values = {sym: float(spec.parameters[name].default) for name, sym in zip(scalars.parameter_names, scalars.symbols)}
    values[scalars.mu] = float(mu0)
    r = np.random.default_rng(0).standard_normal((system.n, 3))
    expected = _expected(mech, system, values, r)
    scale = np.max(np.abs(expected))
    if not np.isfinite(scale) or scale == 0.0:
        return
    terms = mech.assembly["K"].terms
    dK = sum(_number(sp.diff(scalars.sympy(tree), scalars.mu), values) * system.matrices[name]
             for name, tree in terms.items())
    actual = np.asarray(dK @ r) if not np.isscalar(dK) else np.zeros_like(expected)
    _judge(actual, expected, scale, str(mech.path))


def _expected(mech, system, values: dict, r: np.ndarray) -> np.ndarray:
    """``E r`` with ``E = −Σ_Q (∂g/∂Q) n_Qᵀ`` (module doc) at ``values``, for the vectors ``r``."""
    from ..symbolic import expressions
    from .system import _vectors

    scalars = system.scalars
    quantities = {name: sp.Symbol(f"_contact_{name}", real=True) for name in mech.contact}
    namespace = dict(scalars.namespace)
    namespace.update(quantities)
    force = mech.force
    g_vectors = _vectors(mech, force.terms, system.matrices, system.n, "friction.force")
    coefficients = [expressions.to_sympy(tree, namespace) for tree in force.terms.values()]
    back = {sym: scalars.namespace[name] for name, sym in quantities.items()}
    expected = np.zeros((system.n, r.shape[1]))
    for name, sym in quantities.items():
        displacement = mech.contact[name].displacement
        if not displacement or not any(c.has(sym) for c in coefficients):
            continue
        dg = np.array([_number(sp.diff(c, sym).subs(back), values) for c in coefficients]) @ g_vectors
        n_vectors = _vectors(mech, displacement.terms, system.matrices, system.n, f"contact.{name}.displacement")
        n_row = np.array([_number(scalars.sympy(t), values) for t in displacement.terms.values()]) @ n_vectors
        expected -= np.outer(dg, n_row @ r)
    return expected


def _judge(actual: np.ndarray, expected: np.ndarray, scale: float, source: str) -> None:
    """Accept ``actual = E r``; refuse ``-E r`` (flipped) and any other multiple ``c E r``."""
    if np.max(np.abs(actual - expected)) <= TOLERANCE * scale:
        return
    factor = float(np.sum(actual * expected) / np.sum(expected * expected))
    if np.max(np.abs(actual - factor * expected)) > TOLERANCE * scale * max(1.0, abs(factor)):
        return   # not a multiple of E: friction stiffness from contacts the file does not declare
    if abs(factor + 1.0) > 1e-6:
        raise ModelFileError(
            f"key 'assembly.K': the friction stiffness dK/dmu is {factor:.6g} times the one the friction force "
            "[friction] force = g and the contact displacements give (K carries -mu*dg/dx; docs/fe.md): "
            + ("K has no friction stiffness (the brake could not flutter by it)" if abs(factor) < 1e-6 else
               "a unit change or a factor applied to part of the matrices (e.g. K in N/mm, the force column in N)"),
            source=source)
    raise ModelFileError("key 'assembly.K': the friction stiffness dK/dmu is +dg/dx, the opposite of the sign the "
                         "friction force [friction] force = g and the contact displacements give (K x on the left, "
                         "f = mu*g on the right: K carries -mu*dg/dx; docs/fe.md): the friction term's sign is flipped",
                         source=source)


def _number(expr, values) -> float:
    return float(sp.sympify(expr).subs(values))
