"""Check that a friction law's declared similarity leaves the law invariant.

A law file's ``[similarity]`` (see ``docs/model-files.md``) says how every parameter and
state transforms under two changes of scale:

* **quantity**: the matched law-level quantity ``q`` (e.g. the load-speed product
  ``abs(F_n*v_r)``, not the friction power ``mu*F_n*v_r``) grows by a factor ``s``
  between tribometer and model; the model value of a parameter is ``p * s**e`` (``e``
  its ``quantity`` exponent), a state ``z`` becomes ``z * s**e``. The law is similar
  when, for every split of ``s`` over the inputs of ``q``, the coefficient is unchanged
  and every rate scales like its state.
* **time**: the law's rates become ``f`` times faster, the inputs held fixed. A parameter
  (and state) of dimension ``seconds**e`` maps to ``p * f**(-e)``; the coefficient must be
  unchanged and the rate of a state ``z`` must become ``f * f**(-e_z)`` times its value.

Both are checked numerically at random positive points (inputs positive: the sliding
branch) to 1e-9 relative; a declaration that is not an invariance is a one-line
:class:`~modelgen.errors.ModelFileError` naming the law file.
"""

from __future__ import annotations

import math
import random

import sympy as sp

from ..errors import ModelFileError

_TOLERANCE = 1e-9


def _positive(law) -> dict:
    return {sym: sp.Symbol(sym.name, positive=True) for sym in (*law.inputs, *law.params, *law.states)}


def _power_of(expr, var) -> float | None:
    """``d ln|q| / d ln x`` when it is a constant (q a product of powers of x), else None."""
    k = sp.simplify(var * sp.diff(expr, var) / expr)
    return float(k) if k.is_number else None


def _mismatch(law, mapping: dict, expected_rate_factor: dict, rng: random.Random) -> str | None:
    """Name of the first expression that the substitution ``mapping`` does not transform as expected."""
    pos = _positive(law)
    pairs = [("the coefficient", law.coefficient, sp.Integer(1))]
    pairs += [(f"the rate of {z.name!r}", rate, expected_rate_factor[z.name])
              for z, rate in zip(law.states, list(law.rates))]
    for label, expr, factor in pairs:
        original = expr.xreplace(pos)
        scaled = original.xreplace(mapping)
        symbols = sorted(scaled.free_symbols | original.free_symbols | sp.sympify(factor).free_symbols,
                         key=lambda x: x.name)
        for _ in range(3):
            point = {sym: sp.Float(rng.uniform(0.5, 2.0), 30) for sym in symbols}
            if _differs(sp.N(scaled.xreplace(point), 25), sp.N((factor * original).xreplace(point), 25)):
                return label
    return None


def _differs(a, b) -> bool:
    """Whether two values of an expression differ beyond :data:`_TOLERANCE`, relative to the
    larger, compared in sympy's own floats where they are beyond double precision (a term
    ``exp(1000*v_r/v_s)`` at the check's random points is 10^868: as Python complex numbers
    the check ended the derivation with "OverflowError: absolute value too large")."""
    try:
        x, y = complex(a), complex(b)
        if not any(math.isinf(v) for v in (x.real, x.imag, y.real, y.imag)):
            return abs(x - y) > _TOLERANCE * max(1.0, abs(x), abs(y))
    except OverflowError:
        pass
    if not (a.is_finite and b.is_finite):       # infinite in sympy too: as the doubles compared them
        return complex(a) != complex(b)
    return bool(sp.Abs(a - b) > _TOLERANCE * sp.Max(1, sp.Abs(a), sp.Abs(b)))


def check_similarity(law) -> None:
    """Raise :class:`ModelFileError` if ``law.similarity`` (a ``FrictionLaw``) is no invariance."""
    sim = law.similarity
    if sim is None:
        return
    rng = random.Random(20190101)
    pos = _positive(law)
    exps = sim["exponents"]
    quantity = sim["quantity"].xreplace(pos)
    used = [x for x in law.inputs if quantity.has(pos[x])]
    s, f = sp.Symbol("s__scale", positive=True), sp.Symbol("f__scale", positive=True)
    where = "key 'similarity.exponents': "
    for x in used:
        k = _power_of(quantity, pos[x])
        if not k:
            raise ModelFileError(f"key 'similarity.quantity': {sim['text']!r} is not a product of powers of "
                                 f"the inputs (in {x.name})", source=law.source)
        mapping = {pos[p]: pos[p] * s ** sp.nsimplify(exps[p.name]["quantity"]) for p in law.params}
        mapping.update({pos[z]: pos[z] * s ** sp.nsimplify(exps[z.name]["quantity"]) for z in law.states})
        mapping[pos[x]] = pos[x] * s ** sp.nsimplify(1 / sp.nsimplify(k))
        factors = {z.name: s ** sp.nsimplify(exps[z.name]["quantity"]) for z in law.states}
        bad = _mismatch(law, mapping, factors, rng)
        if bad:
            raise ModelFileError(f"{where}the 'quantity' exponents do not leave the law invariant when "
                                 f"{sim['text']} is scaled through {x.name}: {bad} changes", source=law.source)
    mapping = {pos[p]: pos[p] * f ** sp.nsimplify(-exps[p.name]["time"]) for p in law.params}
    mapping.update({pos[z]: pos[z] * f ** sp.nsimplify(-exps[z.name]["time"]) for z in law.states})
    factors = {z.name: f ** sp.nsimplify(1 - exps[z.name]["time"]) for z in law.states}
    bad = _mismatch(law, mapping, factors, rng)
    if bad:
        raise ModelFileError(f"{where}the 'time' exponents do not make the law's rates uniformly faster: "
                             f"{bad} does not scale as declared", source=law.source)
