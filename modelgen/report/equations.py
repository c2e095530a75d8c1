"""The derived equations of a model as readable text blocks for the report.

Taken from the symbolic model (the expressions the generated evaluators compute), printed
with sympy's unicode pretty-printer so the report needs no math renderer.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

from ..fe.model import FEModel

MAX_WIDTH = 110


def _pretty(expr) -> str:
    import sympy

    return sympy.pretty(expr, use_unicode=True, wrap_line=False)


def _fits(text: str) -> bool:
    return max((len(line) for line in text.splitlines()), default=0) <= MAX_WIDTH


def _short(expr) -> str:
    import sympy

    text = sympy.sstr(expr)
    return text if len(text) <= MAX_WIDTH else "(expression of the parameters, see the model's docs page)"


def _law_item(law) -> tuple[str, str]:
    if law.states:
        rates = [f"d{s}/dt =\n{_pretty(r)}" for s, r in zip(law.states, list(law.rates))]
        return f"Friction law ({law.name}): rates of the friction states", "\n\n".join(rates)
    if not law.inputs:
        return f"Friction law ({law.name})", f"COF = {_pretty(law.coefficient)} (a constant parameter)"
    return f"Friction law ({law.name})", f"COF = {_pretty(law.coefficient)}"


def matrix_model_equations(model) -> list[tuple[str, str]]:
    """[(title, text)] for a matrix (FE) model: the friction law, the parametric QEP as the
    mechanics file assembles it, the matrices read, how the law couples (MAD augmentation),
    the validity conditions and the stability criterion in the analysed region."""
    mech, system = model.spec.mechanics, model.system
    items = [_law_item(model.law)]
    assembly = "\n".join(f"{key} = {mech.assembly[key].text}" for key in ("M", "D", "K"))
    definitions = "\n".join(f"{name} = {q.text}" for name, q in mech.definitions.items())
    items.append((f"Matrix mechanics ({mech.name}): (λ² M + λ D + K) x = 0, n = {system.n} degrees of freedom",
                  assembly + (f"\n\nwith {definitions}" if definitions else "")))
    rows = []
    for name, reference in mech.matrices.items():
        A = system.matrices[name]
        rows.append(f"{name:<8} {A.shape[0]} x {A.shape[1]}, {A.nnz} non-zeros   ({reference})")
    items.append(("Matrices read", "\n".join(rows)))
    if system.coupled:
        contact = "\n".join(
            f"{q.name} = {q.value_text}" + (f",  δ{q.name} = ({q.displacement.text})·x" if q.displacement else "")
            + (f" + ({q.velocity.text})·ẋ" if q.velocity else "") for q in mech.contact.values())
        items.append(("Coupling of the friction law (MAD augmentation, X = (x, law states, δμ))",
                      f"{contact}\nfriction force per unit coefficient g = {mech.force.text}\n"
                      "M ẍ + D ẋ + K x = g δμ;  δs' = A δs + B δu;  δμ = c_s·δs + c_u·δu  (law linearised at its "
                      "steady state)"))
    if mech.validity:
        items.append(("Validity conditions", "\n".join(f"{c.reason}:  {c.text}" for c in mech.validity)))
    region = model.region
    where = (f"{region[0]:g} < Re λ < {region[1]:g} 1/s, {region[2]:g} < Im λ < {region[3]:g} rad/s"
             if region else "the analysed region")
    items.append(("Stability criterion", f"every eigenvalue in {where} (sparse shift-invert CEA or the reduced "
                                         "model); stable ⇔ max Re(λ) < 0 there"))
    return items


@functools.singledispatch
def model_equations(model) -> list[tuple[str, str]]:
    """[(title, text)] for one model: friction law, first-order system, MAD matrices
    M, D, K of eq. (1), equilibrium and validity conditions. Items the symbolic model does
    not provide are left out.

    Pretty-printing the derivation takes sympy most of a second, so the text is kept in
    the cache beside the derivation (:func:`_cache_file`: keyed by the derivation's own
    cache key and this module's code) and read back while both are unchanged. A matrix
    (FE) model: :func:`matrix_model_equations`."""
    path = _cache_file(model)
    cached = _read(path)
    if cached is not None:
        return cached
    items = _symbolic_equations(model)
    if path is not None:
        from ..runtime.atomic import write_text

        try:
            write_text(path, json.dumps(items, ensure_ascii=False), fsync=False)
        except OSError:
            pass  # an unwritable cache only costs time
    return items


model_equations.register(FEModel, matrix_model_equations)


def _cache_file(model):
    """``<cache>/symbolic/<derivation key>-equations-<code>.json``, or None for a model
    without a spec (built in memory)."""
    spec = getattr(model, "spec", None)
    if spec is None or not getattr(spec, "hash", None):
        return None
    from .. import staleness
    from ..model import cache_path

    derivation = cache_path(spec)
    code = staleness.inputs_hash([("equations.py", Path(__file__))])[:12]
    return derivation.with_name(f"{derivation.stem}-equations-{code}.json")


def _read(path) -> list[tuple[str, str]] | None:
    """The cached items, or None (missing, unreadable or not a list of two strings each)."""
    if path is None:
        return None
    try:
        items = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(items, list) and all(isinstance(i, list) and len(i) == 2
                                            and all(isinstance(t, str) for t in i) for i in items)):
        return None
    return [(title, text) for title, text in items]


def _symbolic_equations(model) -> list[tuple[str, str]]:
    import sympy

    sm = model.symbolic
    items = [_law_item(sm.friction_law)]
    lhs = sympy.Matrix([sympy.Symbol(f"d{s}/dt") for s in sm.states])
    items.append(("First-order system y' = f(y, p) (algebraic friction force eliminated)",
                  _pretty(sympy.Eq(lhs, sm.rhs, evaluate=False))))
    coords = ", ".join(str(c) for c in sm.mad_coords)
    for name in ("M", "D", "K"):
        mat = getattr(sm, name, None)
        if mat is not None:
            items.append((f"MAD form, matrix {name} (rows/columns {coords}), at the equilibrium", _pretty(mat)))
    closed = "\n\n".join(f"{k} = {_pretty(v)}" for k, v in (sm.equilibrium or {}).items())
    if closed and _fits(closed):
        items.append(("Equilibrium (steady sliding), closed form", closed))
    elif getattr(sm, "equilibrium_residual", None) is not None:
        rows = [_pretty(sympy.Eq(r, 0)) for r in list(sm.equilibrium_residual)]
        note = " (closed form solved by modelgen; printed here as the conditions it satisfies)" if closed else ""
        items.append(("Equilibrium (steady sliding): conditions" + note, "\n\n".join(rows)))
    if sm.validity:
        items.append(("Validity conditions (each must be > 0)",
                      "\n".join(f"{reason}:  {_short(expr)} > 0" for reason, expr in sm.validity)))
    items.append(("Stability criterion",
                  f"{sm.n_finite} finite eigenvalues of det(λ² M + λ D + K) = 0 (eigenvalues of the "
                  "state matrix A); stable ⇔ max Re(λ) < 0"))
    return items
