"""The derived-equations page of a model (``docs/models/<model>.md``).

Renders ``templates/docs/model.md.j2``: the model files as written, the equations of
motion, the steady state, the MAD matrices M, D, K (the paper's missing eq. (5) for the
Ostermeyer model), the coupling terms, the eigenvalues at the defaults and, for the
Hoffmann models, a row-by-row comparison with the paper's eqs. (4) and (6)-(17). LaTeX is
in ``$$`` blocks, which GitHub renders.

Used by ``modelgen docs`` and ``modelgen generate``.
"""

from __future__ import annotations

import re
from pathlib import Path

from . import staleness

TEMPLATE = "docs/model.md.j2"
_GREEK = {"alpha", "beta", "gamma", "delta", "mu", "lambda", "omega", "theta", "sigma", "tau", "phi", "rho",
          "eta", "kappa", "nu", "xi", "zeta", "psi", "chi"}
_GREEK_VAR = {"epsilon": r"\varepsilon"}


def default_out_dir() -> Path:
    from . import paths

    return paths.docs_models_dir() or Path.cwd() / "docs" / "models"


# --------------------------------------------------------------------------- public API


def docs_hash(model) -> str:
    """sha256 over the model files, the docs template and the code that derives and renders."""
    from . import paths
    from .symbolic import derive as symbolic
    from .symbolic import expressions, spec

    sources = [*model.spec.files, paths.templates_dir() / TEMPLATE, Path(__file__),
               Path(symbolic.__file__), Path(expressions.__file__), Path(spec.__file__)]
    return staleness.inputs_hash((Path(path).name, Path(path)) for path in sources)


def render_docs(model) -> str:
    """The Markdown page of one :class:`modelgen.model.Model` (str)."""
    from .codegen.render import environment

    env = environment()   # the one environment of generated text ("docs/..." templates)
    env.filters["cell"] = cell
    env.filters["sentence"] = lambda text: text[:1].upper() + text[1:]
    text = env.get_template(TEMPLATE).render(**_context(model), template=TEMPLATE, digest=docs_hash(model))
    return re.sub(r"\n{3,}", "\n\n", text)


def write_docs(models, out_dir=None, check: bool = False) -> list[Path]:
    """Write ``<out_dir>/<model>.md`` for each model; return the paths written.

    With ``check``: write nothing and return the pages that are missing or whose input
    hash differs (no symbolic work needed). ``out_dir`` defaults to the checkout's
    ``docs/models``; without a checkout and without ``out_dir`` nothing is done.
    """
    from . import paths
    from .runtime.atomic import write_text

    if out_dir is None:
        out_dir = paths.docs_models_dir()
        if out_dir is None:
            return []
    out_dir = Path(out_dir)
    result = []
    for model in models:
        target = out_dir / f"{model.name}.md"
        if check:
            if not staleness.is_current(target, docs_hash(model)):
                result.append(target)
            continue
        text = render_docs(model)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_text(target, text, fsync=False)
        result.append(target)
    return result


# --------------------------------------------------------------------------- LaTeX helpers


def latex_name(name: str, accent: str = "") -> str:
    """Typeset a model name: ``x1_dot`` -> ``\\dot{x}_{1}``, ``T_p_0`` -> ``T_{p,0}``, ``v_belt`` -> ``v_{belt}``.

    ``accent`` ("dot", "ddot") puts a time-derivative accent on the head letter.
    """
    if name.endswith("_dot"):
        return latex_name(name[:-4], "ddot" if accent == "dot" else "dot")
    if accent:
        head, _, sub = latex_name(name).partition("_")
        return rf"\{accent}{{{head}}}" + (f"_{sub}" if sub else "")
    subs = []
    if name.endswith("_0") and len(name) > 2:
        name, subs = name[:-2], ["0"]
    head, *parts = name.split("_")
    match = re.fullmatch(r"([A-Za-z]+?)(\d+)", head)
    if match and match.group(1) not in _GREEK:
        head, digits = match.groups()
        parts = [digits] + parts
    head = _GREEK_VAR.get(head, "\\" + head if head in _GREEK else head)
    parts = [p if len(p) <= 2 else rf"\mathrm{{{p}}}" for p in parts] + subs
    return head + (f"_{{{','.join(parts)}}}" if parts else "")


def tex(expr) -> str:
    """LaTeX of a sympy expression or matrix with model names typeset (see :func:`latex_name`)."""
    import sympy as sp

    expr = sp.sympify(expr)
    names = {s: latex_name(s.name) for s in expr.free_symbols if isinstance(s, sp.Symbol)}
    return sp.latex(expr, symbol_names=names, mat_str="bmatrix", mat_delim="", mul_symbol=None)


def _column(entries) -> str:
    return r"\begin{bmatrix}" + r"\\".join(entries) + r"\end{bmatrix}"


def _fmt(value: float, digits: int = 6) -> str:
    return f"{value:.{digits}g}"


# --------------------------------------------------------------------------- page content


def _display_namespace(model):
    """Every declared name -> a plain symbol of that name (equations as written)."""
    import sympy as sp

    spec = model.spec
    names = list(spec.parameters) + list(spec.mechanics.definitions) + list(spec.mechanics.contact)
    names += [c.name for c in spec.mechanics.coordinates] + [a.name for a in spec.mechanics.algebraic]
    names += list(spec.law.definitions) + list(spec.law.inputs) + [s.name for s in spec.law.states]
    names.append(spec.mechanics.coefficient)
    ns = {name: sp.Symbol(name, real=True) for name in names}
    vel = {c.name: sp.Symbol(f"{c.name}_dot", real=True) for c in spec.mechanics.coordinates}
    return ns, vel


def _equilibrium_values(sym, eq) -> list[dict]:
    """The steady state and the contact quantities there, at the defaults."""
    import sympy as sp

    rows = [{"name": latex_name(f"{k}_0"), "value": _fmt(float(v[0]), 8)} for k, v in eq.items()]
    for name, expr in sym.contact.items():
        value = float(sp.N(expr.subs(sym.at_equilibrium()).subs(sym.parameter_defaults)
                           .subs({s: float(eq[str(s)[:-2]][0]) for s in sym.equilibrium_symbols})))
        rows.append({"name": latex_name(f"{name}_0"), "value": _fmt(value, 8)})
    return rows


def _eigen_rows(lam) -> list[dict]:
    import numpy as np

    rows = []
    for value in lam:
        omega = abs(value)
        rows.append({"value": f"{value.real:.5f} {'+' if value.imag >= 0 else '-'} {abs(value.imag):.5f}i",
                     "real": f"{value.real:.5f}", "freq": f"{abs(value.imag) / (2 * np.pi):.5f}",
                     "zeta": f"{-value.real / omega:.5f}" if omega > 0 else "–"})
    return rows


def _steady_state_rows(sym):
    """(polynomial LaTeX or None, closed-form chain rows, validity rows) of the steady state."""
    import sympy as sp

    polynomial, chain = None, [{"lhs": latex_name(str(s)), "rhs": tex(v)} for s, v in sym.equilibrium_chain]
    validity = [{"expr": tex(expr), "reason": reason} for reason, expr in sym.validity]
    if sym.equilibrium_polynomial is None:
        return polynomial, chain, validity
    u, coeffs = sym.equilibrium_polynomial
    n = len(coeffs) - 1
    terms = " + ".join(f"a_{{{n - i}}} {latex_name(str(u))}^{{{n - i}}}" if n - i > 1 else
                       (f"a_{{1}} {latex_name(str(u))}" if n - i == 1 else "a_{0}") for i in range(n + 1))
    lines = [terms + " = 0"] + [f"a_{{{n - i}}} = {tex(c)}" for i, c in enumerate(coeffs)]
    polynomial = r"\begin{aligned}" + r" \\ ".join(f"& {line}" for line in lines) + r"\end{aligned}"
    root, discriminant = _root_in_coefficients(sym, u, coeffs)
    if root:
        chain[0]["rhs"] = root
    for row, (_, expr) in zip(validity, sym.validity):
        if discriminant is not None and sp.cancel(expr / discriminant).is_positive:
            row["expr"] = r"a_{1}^{2} - 4 a_{2} a_{0}"
    return polynomial, chain, validity


def _context(model) -> dict:
    import sympy as sp

    from .symbolic import expressions

    spec, sym = model.spec, model.symbolic
    ns, vel = _display_namespace(model)
    build = lambda tree: expressions.to_sympy(tree, ns, vel)  # noqa: E731
    mech, law = spec.mechanics, spec.law

    definitions, contact, motion = _model_file_rows(mech, law, build)
    ev = model.evaluator("reference")
    eq = ev.equilibrium()
    lam = ev.eigenvalues()[0]
    eq_values = _equilibrium_values(sym, eq)
    eigen = _eigen_rows(lam)
    max_re = float(lam.real.max())
    polynomial, chain, validity = _steady_state_rows(sym)
    coupling = _coupling_rows(sym)

    assumptions = ", ".join(f"${c.text.replace('_', '_')}$" for c in mech.validity)
    files = [{"name": p.name, "role": role, "text": p.read_text("utf-8").strip()}
             for p, role in zip(spec.files, ("composed model", "mechanics", "friction law"))]
    return {
        "name": model.name, "title": model.title,
        "mechanics": {"name": mech.name, "title": mech.title},
        "law": {"name": law.name, "title": law.title, "states": [s.name for s in law.states]},
        "mad_coords": "$" + tex(sp.Matrix(sym.mad_coords).T) + "$",
        "states": "$" + tex(sp.Matrix(sym.states).T) + "$",
        "n_finite": sym.n_finite,
        "steady_kind": "closed form" if sym.equilibrium is not None else "numeric (Newton)",
        "parameters": [{"name": p.name, "default": f"{p.default:g}", "unit": p.unit, "description": p.description}
                       for p in spec.parameters.values()],
        "definitions": definitions, "contact": contact, "motion": motion,
        "coefficient_placeholder": latex_name(mech.coefficient), "coefficient": _coefficient_text(model),
        "eliminated": _eliminated(sym),
        "y_vector": tex(sp.Matrix(sym.states)), "rhs": tex(sym.rhs),
        "equilibrium_notes": [n.rstrip(".") for n in sym.equilibrium_notes],
        "assumptions": assumptions or "none declared",
        "polynomial": polynomial,
        "chain": chain,
        "residual": tex(sym.equilibrium_residual),
        "validity": validity,
        "equilibrium_values": eq_values,
        "x_vector": tex(sp.Matrix(sym.mad_coords)),
        "xd_vector": _column(latex_name(str(x), "dot") for x in sym.mad_coords),
        "xdd_vector": _column(latex_name(str(x), "ddot") for x in sym.mad_coords),
        "row_meaning": "; ".join(_mad_row(sym, i) for i in range(len(sym.mad_coords))),
        "M": tex(sym.M), "D": tex(sym.D), "K": tex(sym.K), "A": tex(sym.A),
        "coupling": coupling, "eigenvalues": eigen,
        "stability": f"{'stable' if max_re < 0 else 'unstable'}, max Re(λ) = {max_re:.5f} 1/s",
        "comparison": paper_comparison(model),
        "files": files,
    }


def _model_file_rows(mech, law, build):
    """``(definitions, contact, motion)`` rows of the model files as written (``build``: tree -> sympy)."""
    definitions = [{"lhs": latex_name(n), "rhs": tex(build(q.tree))} for n, q in mech.definitions.items()]
    definitions += [{"lhs": latex_name(n), "rhs": tex(build(q.tree))} for n, q in law.definitions.items()]
    contact = [{"lhs": latex_name(n), "rhs": tex(build(q.tree))} for n, q in mech.contact.items()]
    motion = []
    for c in mech.coordinates:
        motion.append({"lhs": f"{tex(build(c.mass))}\\, {latex_name(c.name, 'ddot')}", "rhs": tex(build(c.force))})
    for a in mech.algebraic:
        motion.append({"lhs": "0", "rhs": tex(build(a.residual))})
    for s in law.states:
        motion.append({"lhs": latex_name(s.name, "dot"), "rhs": tex(build(s.rate))})
    return definitions, contact, motion


def _mad_row(sym, i: int) -> str:
    """What row ``i`` of the MAD system is."""
    X = sym.mad_coords[i]
    if X in sym.coords:
        return f"equation of motion of ${latex_name(str(X))}$"
    if X in sym.algebraic:
        return f"residual of ${latex_name(str(X))}$"
    return f"rate of ${latex_name(str(X))}$"


_COUPLING_LABELS = {"df_mu_dxdot": r"$\partial f_\mu / \partial \dot x$",
                    "df_mu_dx": r"$\partial f_\mu / \partial x$",
                    "df_mu_dmu": r"$\partial f_\mu / \partial \mu$",
                    "df_x_dmu": r"$\partial f_x / \partial \mu$"}


def _coupling_rows(sym) -> list[dict]:
    """The non-empty coupling terms, labelled."""
    return [{"name": f"{_COUPLING_LABELS.get(key, key)} (`{key}`)", "value": tex(value)}
            for key, value in sym.coupling.items() if value.rows and value.cols]


def _coefficient_text(model) -> str:
    law = model.symbolic.friction_law
    coefficient = law.coefficient
    if coefficient in law.states:
        return f"its state ${latex_name(str(coefficient))}$"
    if coefficient in law.params:
        return f"its parameter ${latex_name(str(coefficient))}$"
    return f"${tex(coefficient)}$"


def _root_in_coefficients(sym, u, coeffs):
    """The chosen root written with a_2, a_1, a_0 and the discriminant (or (None, None))."""
    import sympy as sp

    if len(coeffs) == 2:
        return r"-a_{0} / a_{1}", None
    if len(coeffs) != 3:
        return None, None
    a2, a1, a0 = coeffs
    disc = a1**2 - 4 * a2 * a0
    value = complex(sp.N(sym.equilibrium[u].subs(sym.parameter_defaults)))
    for sign, text in ((-1, "-"), (1, "+")):
        root = complex(sp.N(((-a1 + sign * sp.sqrt(disc)) / (2 * a2)).subs(sym.parameter_defaults)))
        if abs(root - value) <= 1e-9 * max(1.0, abs(value)):
            return rf"\frac{{-a_{{1}} {text} \sqrt{{a_{{1}}^{{2}} - 4 a_{{2}} a_{{0}}}}}}{{2 a_{{2}}}}", disc
    return None, disc


def cell(text: str) -> str:
    """Make text safe inside a Markdown table cell (a '|' would end the cell)."""
    return text.replace(r"\left|", r"\left\vert ").replace(r"\right|", r"\right\vert ").replace("|", r"\vert ")


# --------------------------------------------------------------------------- paper comparison


def _eliminated(sym) -> str:
    """The algebraic coordinates solved from their residuals, as LaTeX."""
    import sympy as sp

    if not sym.algebraic:
        return "none"
    solved = sp.solve(sym.equations["residuals"], list(sym.algebraic), dict=True)[0]
    return ", ".join(f"${latex_name(str(a))} = {tex(solved[a])}$" for a in sym.algebraic)


def paper_comparison(model) -> list[dict]:
    """Rows comparing the derivation with the paper's eqs. (4), (6)-(17).

    Only for models built on the Hoffmann mechanics (parameters m k1 k2 k c1 c2 v_belt g,
    coordinates x1 x2, algebraic F_r); rows (6)-(17) only with the Ostermeyer law's
    parameters and states. Status is computed: symbolic equality where the expressions
    allow it, numbers at the defaults otherwise.
    """
    paper = _Paper.of(model)
    if paper is None:
        return []
    rows = [paper.row_4()]
    if not paper.has_ostermeyer_law():
        return rows
    rows += paper.rows_6_to_10()
    rows += paper.rows_11_to_14()
    rows += paper.rows_15_16()
    rows.append(paper.row_17())
    return rows


def _close(a, b) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(b))


class _Paper:
    """The comparison's steps (:func:`paper_comparison`): the model's symbols by name, its
    steady state at the defaults and the paper's expressions built from them."""

    MECHANICS = {"m", "k1", "k2", "k", "c1", "c2", "v_belt", "g"}
    LAW = {"alpha", "beta", "gamma", "delta", "epsilon", "T0"}

    def __init__(self, model, P, E, X, mu):
        import sympy as sp

        self.sp = sp
        self.sym = sym = model.symbolic
        self.P, self.E, self.X, self.mu = P, E, X, mu
        self.m, self.k1, self.k2, self.k, self.v, self.g = (P[n] for n in ("m", "k1", "k2", "k", "v_belt", "g"))
        eq = model.evaluator("reference").equilibrium()
        self.at = {**sym.parameter_defaults, **{E[f"{name}_0"]: float(value[0]) for name, value in eq.items()}}

    @classmethod
    def of(cls, model):
        """The comparison of ``model``, or None for a model the paper does not describe."""
        sym = model.symbolic
        P = {str(s): s for s in sym.params}
        E = {str(s): s for s in sym.equilibrium_symbols}
        X = [str(s) for s in sym.mad_coords]
        if not cls.MECHANICS <= set(P) or X[:3] != ["x1", "x2", "F_r"]:
            return None
        mu = E["mu_0"] if "mu_0" in E else P.get("mu")
        if mu is None:  # the paper's eq. (4) has a coefficient that is a parameter or a state
            return None
        return cls(model, P, E, X, mu)

    def num(self, expr) -> complex:
        """The value at the defaults (parameters and steady state)."""
        sp = self.sp
        return complex(sp.N(sp.sympify(expr).subs(self.at)))

    def has_ostermeyer_law(self) -> bool:
        return self.LAW <= set(self.P) and self.X[3:] == ["mu", "T_p"]

    # ------------------------------------------------------------------ eq. (4)

    def row_4(self) -> dict:
        sp, sym, P, m, k1, k2, k = self.sp, self.sym, self.P, self.m, self.k1, self.k2, self.k
        K11p, K22p, K12p = k1 + k / (2 * m), k2 + k / (2 * m), -k / (2 * m)
        K_paper = sp.Matrix([[K11p, K12p, 1], [K12p, K22p, 0], [0, -self.mu * k2, 1]])
        K_ours = sym.K[:3, :3]
        same = sp.simplify((K_ours - K_paper).subs(m, 1)) == sp.zeros(3, 3)
        differs_m = sp.simplify(K_ours - K_paper) != sp.zeros(3, 3)
        mech_ok = same and sym.M[:3, :3] == sp.diag(m, m, 0) and sym.D[:2, :2] == sp.diag(P["c1"], P["c2"])
        return {
            "eq": "4", "derived": "$K_{11} = k_1 + k/2,\\ K_{22} = k_2 + k/2,\\ K_{12} = K_{21} = -k/2$",
            "status": ("agrees for $m = 1$ kg" + ("; differs for $m \\neq 1$" if differs_m else "")) if mech_ok
            else "differs",
            "why": self._why_4() if mech_ok else "the MAD matrices of the mechanics differ from eq. (4)",
        }

    def _why_4(self) -> str:
        return ("the spring at 45° contributes $k\\cos^2 45° = k/2$ to the stiffness; a stiffness does not scale "
                "with the mass, so the paper's $k/(2m)$ is $k/2$ for its $m = 1$ kg. The printed damping vector "
                "has $x_2$ where $\\dot x_2$ belongs (typo). The friction row $F_r - \\mu k_2 x_2 = 0$ is the "
                "paper's third row" + (
                    "; with the Ostermeyer law it gains the column $-k_2 x_{2,0} = F_{n,0}$ "
                    "for $\\mu$ (the coupling $\\partial f_x/\\partial\\mu$)" if "mu_0" in self.E else ""))

    # ------------------------------------------------------------------ eqs. (6)-(10)

    def rows_6_to_10(self) -> list[dict]:
        sp, sym, P, E, k2, v = self.sp, self.sym, self.P, self.E, self.k2, self.v
        al, be, de, ep = (P[n] for n in ("alpha", "beta", "delta", "epsilon"))
        z0, mu0 = E["x2_0"], E["mu_0"]
        sgn = 1  # |r|/r on the steady-sliding branch r > 0
        printed = {
            "6": (sym.D[3, 0], -al * mu0 * k2 * z0 * sgn, "D_{41}"),
            "7": (sym.D[4, 0], de * ep * k2 * z0 * sgn, "D_{51}"),
            "8": (sym.K[3, 1], al * mu0 * k2 * v * sgn, "K_{42}"),
            "9": (sym.K[4, 1], -de * ep * k2 * v * sgn, "K_{52}"),
            "10": (sym.K[3, 3], al * (be - k2 * z0 * v), "K_{44}"),
        }
        why = {"agrees": "with $|r| = r$ on the steady-sliding branch",
               "magnitude agrees, sign differs": "eq. (1) places $-\\partial f_\\mu/\\partial(\\cdot)$ in D and K; "
                                                 "the printed term is $+\\partial f_\\mu/\\partial(\\cdot)$",
               "differs": "see the matrices above"}
        rows = []
        for number, (ours, paper, label) in printed.items():
            ratio = sp.simplify(ours / paper)
            status = "agrees" if ratio == 1 else "magnitude agrees, sign differs" if ratio == -1 else "differs"
            rows.append({"eq": number, "derived": f"${label} = {tex(ours)}$", "status": status, "why": why[status]})
        return rows

    # ------------------------------------------------------------------ eqs. (11)-(17): the steady state

    def _stiffness(self):
        k1, k2, k = self.k1, self.k2, self.k
        K11, K22, K12 = k1 + k / 2, k2 + k / 2, -k / 2
        return K11, K22, K12

    def _coefficients(self):
        """``(A_paper, B_paper, A_ours, B_ours)``: the normalised quadratic's coefficients as
        printed (eqs. (15), (16)) and as derived."""
        P, m, k2, v, g = self.P, self.m, self.k2, self.v, self.g
        be, ga, ep, T0 = (P[n] for n in ("beta", "gamma", "epsilon", "T0"))
        K11, K22, K12 = self._stiffness()
        Pk = K12 - K11 * K22 / K12
        den = v * k2 * (k2 * ga * ep + Pk)
        A_paper = (Pk * be + k2 * ga * T0 - K11 / K12 * m * g * k2 * v) / den
        B_paper = (K22 / K12 * m * g * be) / den
        A_ours = -(Pk * be + k2 * ga * T0 + K11 / K12 * m * g * k2 * v) / den
        B_ours = (K11 / K12 * m * g * be) / den
        return A_paper, B_paper, A_ours, B_ours

    def _polynomial_agrees(self, A_ours, B_ours) -> bool:
        """The derived steady-state polynomial in x2_0 is the quadratic with ``A_ours``, ``B_ours``."""
        sp, poly = self.sp, self.sym.equilibrium_polynomial
        if poly is None or str(poly[0]) != "x2_0" or len(poly[1]) != 3:
            return False
        a2, a1, a0 = poly[1]
        return sp.cancel(a1 / a2 - A_ours) == 0 and sp.cancel(a0 / a2 - B_ours) == 0

    def rows_11_to_14(self) -> list[dict]:
        sp, P, E, num, m, k2, v, g = self.sp, self.P, self.E, self.num, self.m, self.k2, self.v, self.g
        be, ga, ep, T0 = (P[n] for n in ("beta", "gamma", "epsilon", "T0"))
        z0, mu0, x0, Tp0 = E["x2_0"], E["mu_0"], E["x1_0"], E["T_p_0"]
        A_paper, B_paper, A_ours, B_ours = self._coefficients()
        z_paper = num(-A_paper / 2 - sp.sqrt((A_paper / 2) ** 2 - B_paper))
        z_ours = num(-A_ours / 2 - sp.sqrt((A_ours / 2) ** 2 - B_ours))
        z_value = num(z0)
        _, K22, K12 = self._stiffness()
        x0_paper = -z0 * K22 / K12 - m * g / K12
        r = -k2 * z0 * v
        return [
            {"eq": "11", "derived": "$x_{2,0} = -A/2 - \\sqrt{(A/2)^2 - B}$ with the derived $A$, $B$",
             "status": "agrees" if _close(z_ours, z_value) else "differs",
             "why": f"the branch with $F_n > 0$; with the printed (15)-(16) the formula gives {z_paper.real:.4f} "
                    f"instead of {z_value.real:.4f} at the defaults"},
            {"eq": "12", "derived": f"${latex_name('x1_0')} = {tex(sp.cancel(x0_paper))}$",
             "status": "agrees" if _close(num(x0_paper), num(x0)) else "differs",
             "why": "from the normal equation; the paper writes $K_{12}$ for $K_{21}$ (equal here)"},
            {"eq": "13", "derived": "$T_{p,0} = T_0 + \\varepsilon r$",
             "status": "agrees" if _close(num(T0 + ep * r), num(Tp0)) else "differs", "why": "$\\dot T_p = 0$"},
            {"eq": "14", "derived": "$\\mu_0 = \\gamma T_{p,0} / (\\beta + r)$",
             "status": "agrees" if _close(num(ga * Tp0 / (be + r)), num(mu0)) else "differs",
             "why": "$\\dot \\mu = 0$"},
        ]

    def rows_15_16(self) -> list[dict]:
        num = self.num
        A_paper, B_paper, A_ours, B_ours = self._coefficients()
        poly_ok = self._polynomial_agrees(A_ours, B_ours)
        denominator = "v_{belt} k_2 (k_2\\gamma\\varepsilon + K_{12} - K_{11}K_{22}/K_{12})"
        normalised = [
            ("15", "A", "-\\dfrac{(K_{12} - K_{11}K_{22}/K_{12})\\beta + k_2\\gamma T_0 + (K_{11}/K_{12})\\, m g k_2 "
                        "v_{belt}}{" + denominator + "}", A_ours, A_paper,
             "signs: the $\\beta$ and $T_0$ terms carry the opposite sign of the $m g$ term"),
            ("16", "B", "\\dfrac{(K_{11}/K_{12})\\, m g \\beta}{" + denominator + "}", B_ours, B_paper,
             "$K_{11}$ where the paper prints $K_{22}$: the constant term comes from the tangential equation "
             "$K_{11}x_{1,0} + K_{12}x_{2,0} + F_{r,0} = 0$"),
        ]
        rows = []
        for number, name, formula, ours, paper, why in normalised:
            status = "not checked" if not poly_ok else "agrees" if _close(num(paper), num(ours)) else "differs"
            rows.append({"eq": number, "derived": f"${name} = {formula}$", "status": status,
                         "why": f"{why} (derived {num(ours).real:.5f}, printed {num(paper).real:.5f} at the defaults); "
                                "$x_{2,0}^2 + A x_{2,0} + B = 0$ is the polynomial above divided by $a_2$"})
        return rows

    def row_17(self) -> dict:
        sp, sym = self.sp, self.sym
        r = -self.k2 * self.E["x2_0"] * self.v
        r_ours = sym.contact.get("F_n", 0) * sym.contact.get("v_r", 0)
        r_ours = sp.sympify(r_ours).subs(sym.at_equilibrium())
        return {"eq": "17", "derived": f"$r = F_n v_r = {tex(r_ours)}$",
                "status": "agrees" if sp.simplify(r_ours - r) == 0 else "differs",
                "why": "$F_n = -k_2 x_2$, $v_r = v_{belt} - \\dot x_1$ at rest"}
