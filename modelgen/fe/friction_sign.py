"""The sign of a matrix model's friction stiffness, checked at load against its own friction force.

The structure's equation is ``M ẍ + D ẋ + K x = f`` with the friction force ``f = μ g`` on the
right-hand side (``[friction] force`` is ``g``, the force per unit coefficient, and the contact
quantities ``Q`` it depends on move with ``δQ = n_Q·x``, their ``displacement`` rows). Moved to
the left, the friction's displacement part is ``−μ ∂g/∂x``, so the assembly's ``∂K/∂μ`` should
be ``E = −Σ_Q (∂g/∂Q) n_Qᵀ`` (docs/fe.md). When the file's ``∂K/∂μ`` is exactly ``−E``, the
friction stiffness was written with the opposite sign (the Hoffmann brake's ``− mu*k2*E12``
never flutters): refused in one line. A ``∂K/∂μ`` that is neither (friction stiffness from
contacts the file does not declare, or none) is not judged. Compared on three random vectors
(no dense n × n product), at the default parameters and the default coefficient.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..errors import ModelFileError

#: relative agreement of ∂K/∂μ·r with ±E·r that counts as "the same matrix"
TOLERANCE = 1e-8


def check_friction_sign(spec, system, mu0: float) -> None:
    """Refuse a friction stiffness whose sign is opposite to the declared friction force."""
    mech = spec.mechanics
    force = getattr(mech, "force", None)
    if force is None or not np.isfinite(mu0):
        return
    from .system import _vectors

    scalars = system.scalars
    values = {sym: float(spec.parameters[name].default) for name, sym in zip(scalars.parameter_names, scalars.symbols)}
    values[scalars.mu] = float(mu0)
    quantities = {name: sp.Symbol(f"_contact_{name}", real=True) for name in mech.contact}
    namespace = dict(scalars.namespace)
    namespace.update(quantities)
    from ..symbolic import expressions

    g_vectors = _vectors(mech, force.terms, system.matrices, system.n, "friction.force")
    coefficients = [expressions.to_sympy(tree, namespace) for tree in force.terms.values()]
    back = {sym: scalars.namespace[name] for name, sym in quantities.items()}
    rng = np.random.default_rng(0)
    r = rng.standard_normal((system.n, 3))
    expected = np.zeros((system.n, 3))
    for name, sym in quantities.items():
        displacement = mech.contact[name].displacement
        if not displacement or not any(c.has(sym) for c in coefficients):
            continue
        dg = np.array([_number(sp.diff(c, sym).subs(back), values) for c in coefficients]) @ g_vectors
        n_vectors = _vectors(mech, displacement.terms, system.matrices, system.n, f"contact.{name}.displacement")
        n_row = np.array([_number(scalars.sympy(t), values) for t in displacement.terms.values()]) @ n_vectors
        expected -= np.outer(dg, n_row @ r)
    scale = np.max(np.abs(expected))
    if not np.isfinite(scale) or scale == 0.0:
        return
    terms = mech.assembly["K"].terms
    dK = sum(_number(sp.diff(scalars.sympy(tree), scalars.mu), values) * system.matrices[name]
             for name, tree in terms.items())
    actual = np.asarray(dK @ r) if not np.isscalar(dK) else np.zeros_like(expected)
    if np.max(np.abs(actual - expected)) <= TOLERANCE * scale or np.max(np.abs(actual + expected)) > TOLERANCE * scale:
        return
    raise ModelFileError("key 'assembly.K': the friction stiffness dK/dmu is +dg/dx, the opposite of the sign the "
                         "friction force [friction] force = g and the contact displacements give (K x on the left, "
                         "f = mu*g on the right: K carries -mu*dg/dx; docs/fe.md): the friction term's sign is flipped",
                         source=str(mech.path))


def _number(expr, values) -> float:
    return float(sp.sympify(expr).subs(values))
