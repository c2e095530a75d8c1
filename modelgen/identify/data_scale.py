"""The nonlinear fits in the data's units: start, search bounds and coordinates mapped by the
law file's ``[similarity]`` exponents to the scale of the application's own data.

A measurement file whose speed is in km/h (or force in kN) read without a unit is the same
physics in other numbers: a law with ``[similarity]`` then fits the same law with every
parameter scaled by ``c ** e`` (``c`` the unit factor of the matched quantity, ``e`` the
parameter's ``quantity`` exponent). Equation error is a linear regression and equivariant
by itself; the nonlinear fits (algebraic least squares, output error, the joint fit of
shared parameters) start from the law file's defaults and search inside its ``[fit]
bounds``, numbers the law's author chose for some scale of the data: the defaults read in
the data's units described another law (a Stribeck ``v_s = 0.5`` is 0.5 m/s in m/s but
0.14 m/s in km/h), and the Gauss–Newton coordinates and convergence test were not
invariant either.

Here the law file's defaults of the fitted parameters are read as values for data whose
typical matched quantity ``q`` is 1 and mapped to the application by ``q_data ** e``, where
``q_data`` is the mean of ``|q|`` over the application's samples (a mean commutes with a
change of units, so ``q_data`` scales by exactly the unit factor), and the solver works
in ``p / q_data ** e`` (:class:`.least_squares.Transform`): the same numbers in any units,
up to rounding. Not mapped: values stated by the user (``--set``), ``[fit] fixed`` values
(part of the law as stated, in the data's units), starts handed over by another fit
(equation error's estimate, already in the data's units), the ``[fit] bounds`` and the
``[admissible]`` region (physical statements in the reader's units, which a file whose
units are declared is converted to; bounds at 0 and infinity hold in any units) and time
(the reader's seconds). A law without ``[similarity]``, or an application without a
positive finite ``q``, is fitted from its defaults as written.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["typical_quantity", "to_data", "quantity_exponents"]


def quantity_exponents(law) -> dict | None:
    """Parameter -> quantity exponent of the prepared law's ``[similarity]`` (None without)."""
    from ..data import scaling

    facts = getattr(law, "law", None)
    if facts is None or not law.inputs or not scaling._declares_similarity(facts):
        return None
    exps = scaling.require_similarity(facts)["exponents"]
    return {p: float(exps.get(p, {}).get("quantity", 0.0)) for p in law.params}


def typical_quantity(law, signals) -> float | None:
    """Mean of ``|q|`` (the law's matched quantity) over the application's samples where it is
    finite (the study's level of an application, :func:`modelgen.data.scaling.application_quantity`,
    of the magnitude); None when the law declares no ``[similarity]`` or it is not positive.
    Not the median: an application whose holds outlast its slides has the median speed of
    its holds (slide-hold-slide with 100 s holds: 0.44 mm/s of sensor noise, against a
    mean of 0.26 m/s)."""
    from ..data import scaling

    if quantity_exponents(law) is None:
        return None
    values = {n: np.asarray(signals.raw(law.column(n)), dtype=np.float64) for n in law.inputs}
    with np.errstate(all="ignore"):
        q = np.abs(np.broadcast_to(scaling.matched_quantity(law.law)(values), signals.time.shape))
    q = q[np.isfinite(q)]
    if not q.size:
        return None
    c = float(np.mean(q))
    return c if np.isfinite(c) and c > 0 else None


def to_data(law, signals):
    """``law`` (a :class:`~.base.PreparedLaw`) for one application's nonlinear fit: the
    defaults of its fitted parameters (not ``stated`` by the user) times ``q_data ** e``, and
    ``scales`` (parameter -> ``q_data ** e``) for the solver's coordinates; its ``[fit]
    bounds`` as written (a physical statement, in the data's units). Unchanged when already
    mapped, or without ``[similarity]`` or ``q_data``."""
    if law.scales:
        return law
    exps = quantity_exponents(law)
    c = typical_quantity(law, signals) if exps else None
    if c is None:
        return law
    scales = {p: c ** e for p, e in exps.items()}
    held = set(law.fixed) | set(law.stated)
    defaults = {p: (v * scales[p] if p in scales and p not in held else v) for p, v in law.defaults.items()}
    return dataclasses.replace(law, defaults=defaults, scales=scales, data_scale=c)
