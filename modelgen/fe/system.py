"""The parametric QEP of a matrix model: affine assembly, operating point and MAD augmentation.

For N parameter sets this module computes

1. the **operating point**: the friction coefficient ``mu0``, the contact values ``u0``
   (``[contact.Q] value``) and the law's steady states ``s0``. With a Coulomb law
   ``mu0`` is the law's coefficient; when the law's coefficient depends on the motion
   (states or inputs), ``mu0 = c(s0(u0(mu0)), u0(mu0))`` is solved per set (secant
   iteration on the scalar ``mu``; the contact values may depend on ``mu``);
2. the **affine assembly** ``M = Σ c_k(p, mu0) M_k`` (likewise D, K; coefficients from
   :mod:`modelgen.fe.scalars`), on the union sparsity pattern of the terms;
3. the **MAD augmentation** (docs/fe.md): with the law linearised at steady state
   (``δs' = A δs + B δu``, ``δmu = c_s·δs + c_u·δu``, :mod:`modelgen.fe.law`), the contact
   perturbations ``δu = N x + S ẋ`` (rows: the law inputs' ``displacement`` and
   ``velocity`` vectors) and the friction force per unit coefficient ``g``
   (``[friction] force``), the coordinates ``X = (x, s, μ̃)`` carry the bordered QEP::

       M_a = [[M, 0, 0], [0, 0, 0], [0, 0, 0]]
       D_a = [[D, 0, 0], [-B S, I, 0], [-c_u S, 0, 0]]
       K_a = [[K, 0, -g], [-B N, -A, 0], [-c_u N, -c_s, 1]]

   The first block row is ``M ẍ + D ẋ + K x = g δmu`` (the structure's equation with the
   friction force's coefficient perturbation on the right), the second the law's rates,
   the last the algebraic definition of ``μ̃ = δmu``. Its finite eigenvalues are those of
   the coupled linearisation (2n + n_states of them for a regular M); the algebraic row
   adds infinite ones only. A law with a constant coefficient (Coulomb) needs no border.

:class:`AffineBlocks` keeps every affine term separately, so the reduction can project
each one once (:mod:`modelgen.fe.reduce`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import ModelFileError
from ..identify import admissible
from ..runtime.wording import count
from .law import LinearisedLaw
from .matrices import read_matrix, symmetry_defect
from .scalars import ScalarFunctions
from .spec import law_is_coupled

FIXED_POINT_ITERATIONS = 60
FIXED_POINT_TOLERANCE = 1e-14
#: largest magnitude an assembled entry (bound: sum of |coefficient| * max|matrix| over the
#: terms) may reach: beyond it the squared norms of the backward error and the shifted
#: matrices ``sigma**2 M`` of the CEA overflow (float64 squares overflow near 1.3e154)
ENTRY_LIMIT = 1e150


class AffineSum:
    """``Σ_k c_k A_k`` over sparse matrices of one shape, on their union pattern (CSR)."""

    def __init__(self, matrices: list[sp.csr_matrix], shape: tuple[int, int]):
        self.shape = shape
        self.n_terms = len(matrices)
        if matrices:
            union = sum(abs(A) for A in matrices).tocsr()
        else:
            union = sp.csr_matrix(shape)
        union.sort_indices()
        self.indptr, self.indices = union.indptr, union.indices
        rows = np.repeat(np.arange(shape[0]), np.diff(union.indptr))
        ukey = rows.astype(np.int64) * shape[1] + union.indices
        self.data = np.zeros((self.n_terms, ukey.size))
        for k, A in enumerate(matrices):
            coo = A.tocoo()
            key = coo.row.astype(np.int64) * shape[1] + coo.col
            np.add.at(self.data[k], np.searchsorted(ukey, key), coo.data)
        self.matrices = matrices

    def assemble(self, coefficients: np.ndarray) -> sp.csr_matrix:
        """The sum for one set of coefficients (n_terms,)."""
        data = coefficients @ self.data if self.n_terms else np.zeros(0)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)


@dataclass
class OperatingPoint:
    """Steady sliding for N sets: ``mu`` (N,), ``contact`` (n_contact, N) in declaration
    order, ``law`` (:class:`~modelgen.fe.law.LawPoint`, None for a Coulomb law),
    ``valid`` bool (N,), ``reason`` str (N,) ("" where valid)."""

    mu: np.ndarray
    contact: np.ndarray
    law: object
    valid: np.ndarray
    reason: np.ndarray

    def taken(self, rows: np.ndarray) -> OperatingPoint:
        """The operating point of the sets ``rows`` (indices into the N sets)."""
        return OperatingPoint(self.mu[rows], self.contact[:, rows], None if self.law is None else self.law.taken(rows),
                              self.valid[rows], self.reason[rows])


class MatrixSystem:
    """A matrix model's matrices, read and checked, and its parametric augmented QEP."""

    def __init__(self, spec):
        self.spec = spec
        mech = spec.mechanics
        self.parameter_names = tuple(spec.parameters)
        index = {name: i for i, name in enumerate(self.parameter_names)}
        self.mech_rows = np.array([index[name] for name in mech.parameters], dtype=int)
        self.law_rows = np.array([index[name] for name in spec.law.parameters], dtype=int)
        #: lines on how files were read otherwise than their format's standard says (cea, the FE study)
        self.notes: list[str] = []
        self.matrices = _read_all(mech, self.notes)
        self.n = _dimension(mech, self.matrices)
        _vector_shapes(mech, self.matrices, self.n)
        self.scalars = ScalarFunctions(mech)
        self.coupled = bool(law_is_coupled(spec.law))
        positive = {c.tree[1] for c in list(mech.validity) + list(spec.law.validity)
                    if c.tree[0] == "name" and c.tree[1] in mech.contact}
        self.law = LinearisedLaw(spec.law, positive, {name: p.default for name, p in spec.parameters.items()})
        self.input_rows = np.array([list(mech.contact).index(q) for q in spec.law.inputs], dtype=int)

        trees = self._affine_terms(mech, spec)
        self._coefficients = self.scalars.compile(trees) if trees else None
        self._terms = _TermChecks(self, trees)
        self._terms.check_connected()
        #: DOFs (0-based) whose row and column hold only the diagonal in every matrix of M, D and K
        #: and that have mass: each is an oscillator of its own (:func:`decoupled_dofs`)
        self.decoupled = decoupled_dofs([self.matrices[m] for key in ("M", "D", "K") for m in mech.assembly[key].terms],
                                        [self.matrices[m] for m in mech.assembly["M"].terms], self.n)
        self.n_states = self.law.n_states
        self.size = self.n + (self.n_states + 1 if self.coupled else 0)

    def _affine_terms(self, mech, spec) -> list:
        """The coefficient trees of every affine term in coefficient order, with ``blocks``
        (M, D, K: the affine sum and its slice of the coefficients), ``vectors`` (a coupled
        law's contact displacement/velocity rows and friction force columns, likewise) and
        ``term_names`` (per term: where it is written and its matrix name, for the messages)."""
        trees, self.blocks = [], {}
        self.term_names: list[tuple[str, str]] = []
        for key in ("M", "D", "K"):
            terms = mech.assembly[key].terms
            self.blocks[key] = (AffineSum([self.matrices[m] for m in terms], (self.n, self.n)),
                                slice(len(trees), len(trees) + len(terms)))
            trees += list(terms.values())
            self.term_names += [(f"assembly.{key}", m) for m in terms]
        self.vectors = {}
        if not self.coupled:
            return trees
        parts = [(f"contact.{q}.{part}", (q, part), getattr(mech.contact[q], part))
                 for q in spec.law.inputs for part in ("displacement", "velocity")]
        parts.append(("friction.force", "force", mech.force))
        for where, key, expression in parts:
            terms = expression.terms if expression else {}
            self.vectors[key] = (_vectors(mech, terms, self.matrices, self.n, where),
                                 slice(len(trees), len(trees) + len(terms)))
            trees += list(terms.values())
            self.term_names += [(where, m) for m in terms]
        return trees

    # ------------------------------------------------------------------ operating point

    def operating_point(self, P: np.ndarray) -> OperatingPoint:
        """The steady sliding point for parameter sets ``P`` (n_params, N)."""
        pm, q = P[self.mech_rows], P[self.law_rows]
        n = P.shape[1]
        reason = np.full(n, "", dtype=object)
        outside = admissible.outside(self.law.symbolic, dict(zip(self.law.parameter_names, q)), signs_only=True)
        reason[:] = [f"outside the friction law's admissible region ({why})" if why else "" for why in outside]
        if not self.coupled:
            mu = self.law.coefficient(q, np.zeros((self.law.n_inputs, n)))
            contact = self.scalars.contact_values(pm, mu)
            law_point = None
        else:
            mu, converged = self._fixed_point(pm, q)
            reason[~converged] = "operating point: the friction coefficient's fixed point did not converge"
            contact = self.scalars.contact_values(pm, mu)
            law_point = self.law.at_steady_state(q, contact[self.input_rows])
            reason[(reason == "") & ~law_point.ok] = "operating point: the friction law has no steady state"
        for why, holds in self.scalars.validity(pm, mu):
            reason[(reason == "") & ~holds] = why
        if law_point is not None:
            for why, holds in self.law.validity(q, contact[self.input_rows], law_point.states):
                reason[(reason == "") & ~holds] = why
        reason[(reason == "") & ~np.isfinite(mu)] = "operating point: the friction coefficient is not finite"
        for name, row in zip(self.scalars.contact_names, contact):
            bad = (reason == "") & ~np.isfinite(row)
            reason[bad] = [f"operating point: contact value {name!r} is {_value(v)} at {self._terms.at(pm, mu, j)}"
                           for v, j in zip(row[bad], np.flatnonzero(bad))]
        checked = np.flatnonzero(reason == "")
        if checked.size:
            reason[checked] = self._terms.problems(pm[:, checked], mu[checked])
        return OperatingPoint(mu, contact, law_point, reason == "", reason.astype(str))

    def _fixed_point(self, pm: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Solve ``mu = c(s0(u0(mu)), u0(mu))`` per set by the secant method (vectorised)."""
        def G(mu):
            with np.errstate(all="ignore"):
                return self.law.coefficient(q, self.scalars.contact_values(pm, mu)[self.input_rows])

        n = pm.shape[1] if pm.size else q.shape[1]
        a = np.zeros(n)
        b = G(a)
        if not self.scalars.depends_on_mu:
            return b, np.isfinite(b)
        fa, fb = b - a, G(b) - b
        converged = np.zeros(n, dtype=bool)
        for _ in range(FIXED_POINT_ITERATIONS):
            with np.errstate(all="ignore"):
                slope = (fb - fa) / (b - a)
                step = np.where((slope != 0) & np.isfinite(slope), -fb / slope, fb)
            step = np.where(converged, 0.0, step)
            a, fa = b, fb
            b = b + step
            fb = G(b) - b
            converged |= np.abs(step) <= FIXED_POINT_TOLERANCE * (1.0 + np.abs(b))
            converged &= np.isfinite(b)
            if converged.all():
                break
        return b, converged

    # ------------------------------------------------------------------ assembly

    def coefficients(self, P: np.ndarray, op: OperatingPoint) -> np.ndarray:
        """Coefficients of every affine term (n_terms, N) at the operating point."""
        return self.coefficients_of(P[self.mech_rows], op.mu)

    def coefficients_of(self, pm: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """Coefficients (n_terms, N) at mechanics parameters ``pm`` (n_mech, N) and coefficient ``mu`` (N,)."""
        if self._coefficients is None:
            return np.zeros((0, np.asarray(mu).reshape(-1).shape[0]))
        with np.errstate(all="ignore"):
            return self._coefficients(pm, mu)

    def problems(self, pm: np.ndarray, mu: np.ndarray) -> list[str]:
        """Per set: "" or why its QEP cannot be solved though the validity holds (a NaN or
        infinite coefficient, an overflowing term, an unconnected DOF), one line each."""
        return self._terms.problems(pm, mu)

    def structural(self, coefficients: np.ndarray, i: int) -> tuple:
        """Sparse ``(M, D, K)`` of the structure (n x n) for set ``i``."""
        return tuple(block.assemble(coefficients[where, i]) for block, where in
                     (self.blocks[key] for key in ("M", "D", "K")))

    def contact_rows(self, coefficients: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(N (nu, n), S (nu, n), g (n,))`` for set ``i`` (coupled laws only)."""
        def vector(key):
            vectors, where = self.vectors[key]
            return coefficients[where, i] @ vectors if vectors.shape[0] else np.zeros(self.n)

        N = np.array([vector((q, "displacement")) for q in self.spec.law.inputs]).reshape(-1, self.n)
        S = np.array([vector((q, "velocity")) for q in self.spec.law.inputs]).reshape(-1, self.n)
        return N, S, vector("force")

    def matrices_at(self, P: np.ndarray, op: OperatingPoint | None = None):
        """Per set: the (augmented) sparse ``(M, D, K)``, or None where the set is invalid."""
        op = op or self.operating_point(P)
        coefficients = self.coefficients(P, op)
        out = []
        for i in range(P.shape[1]):
            if not op.valid[i]:
                out.append(None)
                continue
            M, D, K = self.structural(coefficients, i)
            if self.coupled:
                N, S, g = self.contact_rows(coefficients, i)
                M, D, K = border(M, D, K, N, S, g, op.law.A[i], op.law.B[i], op.law.c_s[i], op.law.c_u[i])
            out.append((M, D, K))
        return out


def border(M, D, K, N, S, g, A, B, c_s, c_u):
    """The bordered MAD matrices over ``X = (x, s, μ̃)`` (module doc) for one set.

    ``M, D, K`` sparse (n, n); ``N, S`` (nu, n) and ``g`` (n,) dense; ``A`` (ns, ns),
    ``B`` (ns, nu), ``c_s`` (ns,), ``c_u`` (nu,) from the law. Returns sparse CSR
    ``(M_a, D_a, K_a)`` of size n + ns + 1.
    """
    n, ns = M.shape[0], np.shape(A)[0]
    size, mu = n + ns + 1, n + ns
    c_s, c_u = np.reshape(c_s, ns), np.reshape(c_u, -1)
    A, B = np.reshape(A, (ns, ns)), np.reshape(B, (ns, c_u.size))
    N, S, g = np.reshape(N, (-1, n)), np.reshape(S, (-1, n)), np.reshape(g, n)
    states = np.arange(n, n + ns)

    def pieces(block, row0, col0):
        block = np.atleast_2d(block)
        r, c = np.nonzero(block)
        return r + row0, c + col0, block[r, c]

    def build(base, parts):
        coo = base.tocoo()
        rows, cols, vals = [coo.row], [coo.col], [coo.data]
        for r, c, v in parts:
            rows.append(np.asarray(r)), cols.append(np.asarray(c)), vals.append(np.asarray(v, dtype=float))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(size, size))

    M_a = build(M, [])
    D_a = build(D, [pieces(-B @ S, n, 0), (states, states, np.ones(ns)), pieces(-(c_u @ S)[None, :], mu, 0)])
    K_a = build(K, [pieces(-g[:, None], 0, mu), pieces(-B @ N, n, 0), pieces(-A, n, n),
                    pieces(-(c_u @ N)[None, :], mu, 0), pieces(-c_s[None, :], mu, n), ([mu], [mu], [1.0])])
    return M_a, D_a, K_a


class _TermChecks:
    """What the affine terms say about a parameter set before any solve: a coefficient
    that is NaN or infinite, an assembled entry beyond :data:`ENTRY_LIMIT` (overflow), and
    a degree of freedom that no term with a nonzero coefficient touches (an unconnected
    DOF: a zero row or column in M, D and K together makes ``P(sigma)`` singular for
    every shift)."""

    def __init__(self, system: MatrixSystem, trees: list):
        self.system = system
        mech = system.spec.mechanics
        self.source = str(mech.path)
        scalars = system.scalars
        self.texts = [expressions_text(scalars.sympy(tree)) for tree in trees]
        symbols = [scalars.sympy(tree).free_symbols for tree in trees]
        self.uses = [[name for name, sym in zip(scalars.parameter_names, scalars.symbols) if sym in used]
                     + ([mech.coefficient] if scalars.mu in used else []) for used in symbols]
        self.coefficient = mech.coefficient
        self.scale = np.array([abs(system.matrices[m]).max() if system.matrices[m].nnz else 0.0
                               for _, m in system.term_names])
        self.structural = np.array([where.startswith("assembly.") for where, _ in system.term_names])
        n = system.n
        rows, cols = [], []
        for (where, m) in system.term_names:
            A = system.matrices[m]
            if where.startswith("assembly."):
                rows.append(np.diff(A.tocsr().indptr) > 0)
                cols.append(np.diff(A.tocsc().indptr) > 0)
            else:  # vectors: the force column couples rows, the contact rows couple columns
                support = np.asarray(abs(A).sum(axis=0 if A.shape[0] == 1 else 1)).reshape(-1) > 0
                rows.append(support if where == "friction.force" else np.zeros(n, dtype=bool))
                cols.append(support if where != "friction.force" else np.zeros(n, dtype=bool))
        self.rows = np.array(rows).reshape(len(rows), n)
        self.cols = np.array(cols).reshape(len(cols), n)
        self.mass_terms = np.flatnonzero([where == "assembly.M" for where, _ in system.term_names])
        self.mass_diagonals = np.array([system.matrices[system.term_names[k][1]].diagonal()
                                        for k in self.mass_terms]).reshape(len(self.mass_terms), n)
        self.mass_pairs = _off_diagonal_pairs([system.matrices[system.term_names[k][1]] for k in self.mass_terms], n)
        #: a row of M's coefficients (its bytes) -> :meth:`_worst_minor` there (the check is a pass over
        #: every entry of M: ~1 ms on M0 per call); emptied beyond 4096 rows
        self._minors: dict = {}

    def at(self, pm: np.ndarray, mu: np.ndarray, j: int, names=None) -> str:
        """``"Omega=1e+200, mu=0.4"``: the parameters (all, or ``names``) of set ``j``."""
        pnames = self.system.scalars.parameter_names
        values = {**dict(zip(pnames, pm[:, j])), self.coefficient: mu[j]}
        shown = names if names else list(pnames) + [self.coefficient]
        return ", ".join(f"{k}={values[k]:.6g}" for k in shown) or "the parameters"

    def check_connected(self) -> None:
        """Refuse at load a DOF that no assembly term touches (whatever the coefficients)."""
        dof = self.unconnected(np.ones(len(self.scale), dtype=bool))
        if dof is not None:
            raise ModelFileError(f"key 'assembly': {dof} in every matrix of M, D and K: the dynamic stiffness "
                                 "P(sigma) = sigma^2 M + sigma D + K is singular for every sigma (remove the DOF "
                                 "or connect it)", source=self.source)

    def unconnected(self, active: np.ndarray) -> str | None:
        """Which DOF is unconnected by the terms ``active`` (bool per term), or None."""
        rows = np.logical_or.reduce(self.rows[active], axis=0) if active.any() else np.zeros(self.system.n, bool)
        cols = np.logical_or.reduce(self.cols[active], axis=0) if active.any() else np.zeros(self.system.n, bool)
        dead = np.flatnonzero(~rows | ~cols)
        if not dead.size:
            return None
        i = int(dead[0])
        what = "row and column" if not rows[i] and not cols[i] else ("row" if not rows[i] else "column")
        more = f" ({dead.size} such DOFs; the first)" if dead.size > 1 else ""
        return f"DOF {i + 1}{more} (1-based index) is unconnected: its {what} is zero"

    def problems(self, pm: np.ndarray, mu: np.ndarray) -> list[str]:
        """Per set (columns of ``pm``, ``mu``): "" or the reason it cannot be solved."""
        coefficients = self.system.coefficients_of(pm, mu)
        out = [""] * pm.shape[1]
        if coefficients.shape[0] == 0:
            return out
        finite = np.isfinite(coefficients)
        with np.errstate(all="ignore"):
            reach = np.abs(coefficients) * self.scale[:, None]
        for j in np.flatnonzero(~finite.all(axis=0)):
            k = int(np.flatnonzero(~finite[:, j])[0])
            where, matrix = self.system.term_names[k]
            out[j] = (f"{where}: the coefficient of {matrix!r} ({self.texts[k]}) is {_value(coefficients[k, j])} at "
                      f"{self.at(pm, mu, j, self.uses[k])}")
        for key in ("M", "D", "K"):
            self._overflow(out, pm, mu, coefficients, finite, reach, key)
        self._negative_mass(out, pm, mu, coefficients)
        self._singular(out, pm, mu, coefficients)
        return out

    def _negative_mass(self, out: list[str], pm: np.ndarray, mu: np.ndarray, coefficients: np.ndarray) -> None:
        """Fill ``out[j]`` (where still "") for sets whose assembled M has a negative diagonal
        entry: a mass matrix is positive semi-definite, so the model (a sign or a unit of a term)
        is wrong there, and its eigenvalues would read as a divergence of the brake (one check
        per distinct row of M's coefficients)."""
        if not self.mass_terms.size:
            return
        rows = coefficients[self.mass_terms].T
        finite = np.isfinite(rows).all(axis=1)
        unique, inverse = unique_rows(rows[finite])
        with np.errstate(all="ignore"):
            diagonals = unique @ self.mass_diagonals
        sets, which = np.flatnonzero(finite), np.asarray(inverse).reshape(-1)
        negative = diagonals.min(axis=1, initial=0.0)[which] < 0
        for j, u in zip(sets[negative], which[negative]):
            if out[j]:
                continue
            dof = int(np.argmin(diagonals[u]))
            out[j] = (f"assembly.M: the mass matrix has a negative diagonal entry ({diagonals[u, dof]:.6g} at DOF "
                      f"{dof + 1}, 1-based) at {self.at(pm, mu, j)}: a mass matrix is positive semi-definite, so a "
                      "term's sign or unit is wrong (its eigenvalues would read as a divergence, not as squeal)")
        self._indefinite_mass(out, pm, mu, sets, which, unique, diagonals)
        self._mass_inertia(out, pm, mu, sets, which, unique)

    def _mass_inertia(self, out, pm, mu, sets, which, unique) -> None:
        """Fill ``out[j]`` (where still "") for sets whose assembled M has a negative
        eigenvalue that neither a diagonal entry nor a 2 x 2 minor shows (M = [[1, .9, .9],
        [.9, 1, -.9], [.9, -.9, 1]], eigenvalues -0.8, 1.9, 1.9, gave a confident
        "divergence"): the inertia of the symmetric part (:func:`negative_eigenvalues`), once
        per distinct row of M's coefficients."""
        cache = self.__dict__.setdefault("_inertia", {})
        for u in range(unique.shape[0]):
            targets = [j for j in sets[which == u] if not out[j]]
            if not targets:
                continue
            key = unique[u].tobytes()
            if key not in cache:
                M = sum(c * self.system.matrices[self.system.term_names[k][1]]
                        for c, k in zip(unique[u], self.mass_terms))
                cache[key] = negative_eigenvalues(sp.csr_matrix(M))
            count = cache[key]
            for j in targets if count else ():
                out[j] = (f"assembly.M: the mass matrix is not positive semi-definite: its symmetric part has "
                          f"{count} negative eigenvalue{'s' if count > 1 else ''} at {self.at(pm, mu, j)}; a term "
                          "is permuted, mis-scaled or of the wrong sign (its eigenvalues would read as a divergence, "
                          "not as squeal)")

    def _indefinite_mass(self, out, pm, mu, sets, which, unique, diagonals) -> None:
        """Fill ``out[j]`` (where still "") for sets whose assembled M has a 2 x 2 principal
        minor below zero, ``m_ij² > m_ii m_jj`` for the symmetric part — not positive
        semi-definite although every diagonal entry is positive (a permuted or mis-scaled
        term; M = [[1, 2], [2, 1]] gave a confident "divergence")."""
        index, inverse, weights = self.mass_pairs
        if not index[0].size:
            return
        cache = self._minors
        for u in range(unique.shape[0]):
            key = unique[u].tobytes()
            if key not in cache:
                if len(cache) > 4096:
                    cache.clear()
                cache[key] = self._worst_minor(unique[u], diagonals[u])
            if cache[key] is None:
                continue
            value, i, jj, di, dj = cache[key]
            for j in sets[which == u]:
                if not out[j]:
                    out[j] = (f"assembly.M: the mass matrix is not positive semi-definite: its entry "
                              f"{value:.6g} at DOFs ({i + 1}, {jj + 1}) (1-based) exceeds the root of the "
                              f"diagonal product {di:.6g} x {dj:.6g} at {self.at(pm, mu, j)}; a term is "
                              "permuted, mis-scaled or of the wrong sign (its eigenvalues would read as a divergence, "
                              "not as squeal)")

    def _worst_minor(self, coefficients: np.ndarray, d: np.ndarray):
        """``(m_ij, i, j, m_ii, m_jj)`` of the 2 x 2 principal minor of M (the mass terms'
        ``coefficients``, its diagonal ``d``) furthest below zero, or None when none is."""
        index, inverse, weights = self.mass_pairs
        with np.errstate(all="ignore"):
            values = np.bincount(inverse, weights=np.concatenate([c * w for c, w in zip(coefficients, weights)]),
                                 minlength=index[0].size)
            excess = values ** 2 - d[index[0]] * d[index[1]] * (1.0 + 1e-9)
        bad = np.flatnonzero(excess > 1e-300)
        if not bad.size:
            return None
        k = int(bad[np.argmax(excess[bad])])
        i, jj = int(index[0][k]), int(index[1][k])
        return values[k], i, jj, d[i], d[jj]

    def _overflow(self, out: list[str], pm: np.ndarray, mu: np.ndarray, coefficients: np.ndarray,
                  finite: np.ndarray, reach: np.ndarray, key: str) -> None:
        """Fill ``out[j]`` (where still "") for sets whose assembled ``key`` matrix may exceed
        :data:`ENTRY_LIMIT`, naming the largest term."""
        terms = np.array([where == f"assembly.{key}" for where, _ in self.system.term_names])
        if not terms.any():
            return
        with np.errstate(all="ignore"):
            bound = reach[terms].sum(axis=0)
        for j in np.flatnonzero(finite.all(axis=0) & ~(bound <= ENTRY_LIMIT)):
            if out[j]:
                continue
            k = int(np.flatnonzero(terms)[np.argmax(reach[terms, j])])
            where, matrix = self.system.term_names[k]
            out[j] = (f"{where}: overflow: the term {self.texts[k]}*{matrix} reaches "
                      f"{reach[k, j]:.3g} (coefficient {coefficients[k, j]:.3g} x max|{matrix}| "
                      f"{self.scale[k]:.3g}) at {self.at(pm, mu, j, self.uses[k])}, beyond {ENTRY_LIMIT:g} "
                      "(the eigenvalue analysis would overflow)")

    def _singular(self, out: list[str], pm: np.ndarray, mu: np.ndarray, coefficients: np.ndarray) -> None:
        """Fill ``out[j]`` (where still "") for sets whose nonzero terms leave a DOF unconnected
        (one check per pattern of nonzero coefficients)."""
        patterns = {}
        for j in range(pm.shape[1]):
            if out[j]:
                continue
            active = coefficients[:, j] != 0
            key = active.tobytes()
            if key not in patterns:
                patterns[key] = self.unconnected(active)
            if patterns[key]:
                out[j] = f"{patterns[key]} in M, D and K at {self.at(pm, mu, j)} (P(sigma) is singular)"


def unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``numpy.unique(rows, axis=0, return_inverse=True)`` (the inverse flat), without its cost
    for a single row (one parameter set per call: two such calls were 5 % of a reduced M0 point)."""
    if rows.shape[0] == 1:
        return rows.copy(), np.zeros(1, dtype=np.intp)
    unique, inverse = np.unique(rows, axis=0, return_inverse=True)
    return unique, np.reshape(inverse, -1)


def expressions_text(expr) -> str:
    """A coefficient as text for messages (sympy's plain printer)."""
    import sympy

    return sympy.sstr(expr)


def _value(v: float) -> str:
    return "NaN" if np.isnan(v) else ("+inf" if v > 0 else "-inf") if np.isinf(v) else f"{v:.6g}"


# --------------------------------------------------------------------------- reading


def _read_all(mech, notes: list | None = None) -> dict[str, sp.csr_matrix]:
    out = {}
    for name, reference in mech.matrices.items():
        out[name] = read_matrix(reference, mech.path.parent, source=str(mech.path), key=f"matrices.{name}",
                                notes=notes)
    _triangles(mech, out)
    for names, sign, kind in ((mech.symmetric, 1, "symmetric"), (mech.skew, -1, "skew-symmetric")):
        for name in names:
            A = out[name]
            if A.shape[0] != A.shape[1]:
                raise ModelFileError(f"key 'symmetry': {name!r} is declared {kind} but has shape {A.shape}",
                                     source=str(mech.path))
            defect = symmetry_defect(A, sign)
            if defect > mech.symmetry_tolerance:
                raise ModelFileError(f"key 'symmetry': {name!r} is declared {kind} but max|A {'-+'[sign < 0]} A^T|"
                                     f"/max|A| = {defect:.3g} > tolerance {mech.symmetry_tolerance:g}",
                                     source=str(mech.path))
    return out


def decoupled_dofs(matrices: list, masses: list, n: int) -> np.ndarray:
    """DOFs (0-based) whose row and column hold no off-diagonal entry in any of ``matrices`` and
    a diagonal entry in one of ``masses``: each adds the eigenvalues of its own oscillator
    ``m λ² + d λ + k = 0``. A constraint row left in the matrices with a unit diagonal in M and K
    (a Dirichlet condition applied as an identity row) is one: M0 with 12 such rows gave 12
    undamped eigenvalues at λ = i (0.159 Hz), a 'marginal' verdict for a stable brake, and a
    solve 14x slower (a 12-fold eigenvalue)."""
    coupled = np.zeros(n, dtype=bool)
    for A in matrices:
        coo = sp.coo_matrix(A)
        off = (coo.row != coo.col) & (coo.data != 0)
        coupled[coo.row[off]] = True
        coupled[coo.col[off]] = True
    massive = np.zeros(n, dtype=bool)
    for A in masses:
        massive |= np.asarray(A.diagonal()) != 0
    return np.flatnonzero(massive & ~coupled)


def decoupled_note(dofs, matrices) -> dict | None:
    """What :func:`decoupled_dofs` found, for every output that reports on the model (``modelgen
    cea``'s note on stderr, an FE study's ``results.MODEL.fe.decoupled``, its report and
    console): ``{"dofs": [1-based], "n", "first", "eigenvalue": {"re", "im"}, "hz", "sentence"}``
    with the first DOF's own oscillator ``m λ² + d λ + k = 0`` at the parameter set of
    ``matrices`` (``(M, D, K)``, each a list whose first entry is that set's sparse matrix, as
    an evaluator's ``matrices`` returns them); None when no DOF is decoupled."""
    dofs = [int(i) for i in np.asarray(dofs).ravel()]
    if not dofs:
        return None
    i = dofs[0]
    m, d, k = (float(X[0][i, i]) for X in matrices)
    lam = np.roots([m, d, k])
    lam = lam[np.argmax(lam.imag)]
    sign, hz = "+-"[int(lam.imag < 0)], abs(lam.imag) / (2 * math.pi)
    sentence = (f"{count(len(dofs), 'DOF', thousands=False)} with mass (first: DOF {i + 1}, 1-based) "
                f"{'is' if len(dofs) == 1 else 'are'} decoupled (row and column hold only the diagonal in every "
                f"matrix of M, D and K): each adds an oscillator's eigenvalues of its own (DOF {i + 1}: λ = "
                f"{lam.real + 0.0:.6g} {sign} {abs(lam.imag):.6g}i, {hz:.6g} Hz); "
                "constraint rows left in with a unit diagonal? remove those DOFs (a DOF without mass adds no "
                "eigenvalue)")
    return {"dofs": [j + 1 for j in dofs], "n": len(dofs), "first": i + 1,
            "eigenvalue": {"re": float(lam.real), "im": float(abs(lam.imag))}, "hz": float(hz), "sentence": sentence}


def one_triangle(A: sp.csr_matrix) -> str | None:
    """``"upper"`` or ``"lower"`` when ``A`` looks like one triangle of a symmetric matrix (square,
    more than one row, a nonzero diagonal entry in more than half of its rows, and every one of its
    off-diagonal entries, at least one, on that side of the diagonal); else None. A sparse export
    that stores a symmetric matrix's upper triangle only (as Matrix Market and Harwell-Boeing
    files do) read as written is a triangular matrix with other eigenvalues: a pad-on-ring brake
    stored so read 'stable' (max Re -1.25 1/s) where it flutters at +2.38 1/s."""
    n = A.shape[0]
    if A.shape[1] != n or n < 2:
        return None
    coo = A.tocoo()
    off = coo.row != coo.col
    if not off.any() or np.count_nonzero(A.diagonal()) * 2 <= n:
        return None
    above = int(np.count_nonzero(coo.row[off] < coo.col[off]))
    if above == int(off.sum()):
        return "upper"
    return "lower" if above == 0 else None


def _triangles(mech, matrices: dict) -> None:
    """Mirror the matrices ``[symmetry] triangle`` names (one triangle stored: ``A + Aᵀ - diag A``)
    and refuse, in one line naming it, any other matrix of the assembly that holds one triangle
    only (:func:`one_triangle`), unless ``[symmetry] triangular`` says it is triangular as written."""
    def fail(name, message):
        return ModelFileError(f"key 'matrices.{name}': {mech.matrices[name]!r} {message}", source=str(mech.path))

    for name in mech.triangle:
        A = matrices[name]
        if A.shape[0] != A.shape[1]:
            raise fail(name, f"is declared one triangle of a symmetric matrix ([symmetry] triangle) but has shape "
                             f"{A.shape}")
        lower, upper = sp.tril(A, -1), sp.triu(A, 1)
        if lower.nnz and upper.nnz:
            raise fail(name, f"is declared one triangle of a symmetric matrix ([symmetry] triangle) but holds "
                             f"{upper.nnz} entries above the diagonal and {lower.nnz} below: a file storing both "
                             "triangles is the whole matrix (remove it from [symmetry] triangle)")
        matrices[name] = sp.csr_matrix(A + (lower + upper).T)
        matrices[name].sort_indices()
    used = {m for key in ("M", "D", "K") for m in mech.assembly[key].terms}
    for name in mech.matrices:
        if name not in used or name in mech.triangle or name in mech.triangular:
            continue
        side = one_triangle(matrices[name])
        if side is not None:
            A = matrices[name]
            count = sp.triu(A, 1).nnz if side == "upper" else sp.tril(A, -1).nnz
            here, other = ("above", "below") if side == "upper" else ("below", "above")
            raise fail(name, f"holds only its {side} triangle ({count} entries {here} the diagonal, none {other}, "
                             "the diagonal set): a symmetric matrix stored as one "
                             "triangle reads as a triangular matrix whose eigenvalues are not the structure's; "
                             f"add it to [symmetry] triangle = [{name!r}] to have it mirrored, or to [symmetry] "
                             "triangular if it is triangular as written")


def _dimension(mech, matrices) -> int:
    first = next(iter(mech.assembly["M"].terms))
    n = None
    for key in ("M", "D", "K"):
        for name in mech.assembly[key].terms:
            shape = matrices[name].shape
            if shape[0] != shape[1]:
                raise ModelFileError(f"key 'assembly.{key}': matrix {name!r} is not square (shape {shape})",
                                     source=str(mech.path))
            if n is None:
                n = shape[0]
            elif shape[0] != n:
                raise ModelFileError(f"key 'assembly.{key}': matrix {name!r} is {shape[0]} x {shape[1]} but "
                                     f"{first!r} is {n} x {n}", source=str(mech.path))
    return n


def _vector_shapes(mech, matrices: dict, n: int) -> None:
    """Every vector the mechanics file names (contact perturbations, the friction force) has
    the model's length, whether or not the law uses it: a Coulomb law (nothing coupled) used
    to take an ``e1`` of length 3 in a 2-DOF model without a word."""
    for q, contact in mech.contact.items():
        for part in ("displacement", "velocity"):
            expression = getattr(contact, part)
            if expression:
                _vectors(mech, expression.terms, matrices, n, f"contact.{q}.{part}")
    if getattr(mech, "force", None) is not None:
        _vectors(mech, mech.force.terms, matrices, n, "friction.force")


def _vectors(mech, terms: dict, matrices: dict, n: int, key: str) -> np.ndarray:
    """Dense (n_terms, n) rows of the vectors an affine vector expression names."""
    rows = []
    for name in terms:
        A = matrices[name]
        if A.shape not in ((1, n), (n, 1)):
            raise ModelFileError(f"key {key!r}: {name!r} must be a vector of length {n} (1 x {n} or {n} x 1), "
                                 f"got shape {A.shape}", source=str(mech.path))
        rows.append(np.asarray(A.todense()).reshape(-1))
    return np.array(rows).reshape(len(rows), n)


#: an eigenvalue of a mass matrix below -MASS_TOLERANCE times its largest diagonal entry is negative
MASS_TOLERANCE = 1e-10
#: up to this size the mass matrix's eigenvalues are computed densely, beyond it its inertia
DENSE_INERTIA = 600


def negative_eigenvalues(M: sp.csr_matrix) -> int:
    """How many eigenvalues of the symmetric part of ``M`` lie below -MASS_TOLERANCE times its
    largest diagonal entry (0 for a positive semi-definite mass matrix; DOFs with a zero
    diagonal, massless, are left out: a PSD matrix has a zero row there, which the 2 x 2
    minors check). Small matrices: ``eigvalsh``; large ones: Sylvester's law of inertia on
    the LDLᵀ factorisation of ``S + MASS_TOLERANCE diag(S)`` (SuperLU, symmetric mode,
    diagonal pivots: the signs of U's diagonal), dense when SuperLU had to pivot off the
    diagonal and the matrix is not too large (else not judged, 0)."""
    S = ((M + M.T) * 0.5).tocsr()
    d = S.diagonal()
    keep = np.flatnonzero(d > 0)
    if not keep.size:
        return 0
    S, d = S[keep][:, keep], d[keep]
    bound = MASS_TOLERANCE * float(d.max())
    if S.shape[0] > DENSE_INERTIA:
        import scipy.sparse.linalg as sla

        try:
            lu = sla.splu((S + sp.diags(MASS_TOLERANCE * d)).tocsc(), permc_spec="MMD_AT_PLUS_A",
                          diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        except RuntimeError:  # exactly singular after the shift: not positive definite there
            lu = None
        if lu is not None and np.array_equal(lu.perm_r, lu.perm_c):
            return int(np.count_nonzero(lu.U.diagonal() < 0))
        if S.shape[0] > 8 * DENSE_INERTIA:
            return 0
    return int(np.count_nonzero(np.linalg.eigvalsh(S.toarray()) < -bound))


def _off_diagonal_pairs(matrices: list, n: int) -> tuple:
    """The strictly upper off-diagonal pattern of the symmetric parts of ``matrices`` (sparse,
    n x n): ``((rows, cols) of the pattern's entries, inverse (the entry of each stored
    value, all matrices concatenated), weights (per matrix its values halved: (A + Aᵀ)/2))``."""
    keys, weights = [], []
    for A in matrices:
        A = A.tocoo()
        off = A.row != A.col
        i, j = np.minimum(A.row[off], A.col[off]), np.maximum(A.row[off], A.col[off])
        keys.append(i.astype(np.int64) * n + j)
        weights.append(0.5 * np.asarray(A.data[off], dtype=np.float64))
    allkeys = np.concatenate(keys) if keys else np.zeros(0, np.int64)
    unique, inverse = np.unique(allkeys, return_inverse=True)
    return (unique // n, unique % n), np.asarray(inverse).reshape(-1), weights
