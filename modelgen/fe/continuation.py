"""Eigenvalues of the band only, for many nearby first-order matrices, from a neighbour's
eigenbasis.

The reduced evaluator's sets differ by a few coefficients: for the sets of a study, the
first-order matrices ``A_s`` (m x m) of an affine model are ``A_s = A_r + sum_k (c_ks -
c_kr) A_k`` with a few varying coefficients ``c_k`` around a neighbouring reference set
``r``. LAPACK's ``geev`` at size m for every set spends almost all of its work on
eigenvalues far from the band (the reduced model's strongly damped and high modes).
Here, per group of neighbouring sets:

1. **Reference.** ``A_r`` balanced (``D^{-1} A_r D``, the diagonal scaling of LAPACK's
   ``gebal``) and its eigen-decomposition ``A_r X = X Λ`` (unit columns, ``X^{-1}``
   by LU). Every set of the group is then exactly similar to
   ``B_s = X^{-1} D^{-1} A_s D X = C + sum_k Δc_ks E_k`` with ``C = X^{-1} D^{-1} A_r D X``
   (≈ Λ) and ``E_k = X^{-1} D^{-1} A_k D X``: a set costs a few m x m sums.
2. **Split.** ``T``: the reference eigenvalues near the part of the plane that is reported
   (``open_right(region)``, with a margin of a tenth of the region's width on each side);
   ``U``: the others (for a reduced model most of them).
3. **Decoupling.** The invariant subspace of ``B_s`` near ``T`` is ``[I; Y]`` with ``Y``
   the solution of the Riccati equation ``B_UT + B_UU Y - Y B_TT - Y B_TU Y = 0``, solved by
   the fixed point ``Y_ij = (-B_UT - F_UU Y + Y F_TT + Y B_TU Y)_ij / (b_ii - b_jj)``
   (``F`` the off-diagonal parts; it converges at the rate of the perturbation over the
   spectral gap, a few iterations for neighbours). Then ``B_s`` is block triangular under
   the similarity ``[[I, 0], [Y, I]]``: the eigenvalues of ``T`` are exactly those of the
   |T| x |T| matrix ``B_TT + B_TU Y`` (nearly diagonal: its eigenvalues by a few
   diagonalizing similarities, :func:`_small_eigenvalues`, LAPACK where they do not
   converge), and those of ``U`` are those of ``W = B_UU - Y B_TU``.
4. **Certificate.** By Gershgorin's theorem every eigenvalue of ``W`` lies in a disc
   ``|z - w_ii| <= sum_{j != i} |w_ij|`` (the radii bounded by those of ``B_UU`` plus
   ``|Y| |B_TU|``, :func:`_outside_discs`: ``W`` is not formed). A set is accepted only when every such disc lies
   outside the reported part of the plane (left of ``re_lo``, or beyond an Im bound): no
   eigenvalue of ``U`` is then reported, and the reported ones are those of the small
   block. An eigenvalue of ``T`` within 1e-8 relative of the real axis is real (imaginary
   part 0) when no other one lies within 1e-6 relative (the matrix is real, so a complex
   one has its conjugate beside it); a set whose iteration does not converge (to 1e-13 in
   ``Y``), whose disc test fails, or with a near-real eigenvalue that is not isolated so
   is left to LAPACK (``None``): nothing is dropped.

The result agrees with LAPACK's eigenvalues of ``A_s`` to rounding (measured on M0:
≤ 1e-9 1/s in max Re, ``tests/test_fe_continuation.py`` and ``benchmarks/bench_fe.py``).
"""

from __future__ import annotations

import numpy as np

#: sets per reference eigen-decomposition
GROUP = 32
#: smallest group worth a reference decomposition (smaller remainders go to LAPACK)
MIN_GROUP = 6
#: a set joins a group when its first-order change reaches at most this fraction of the
#: distance of every outside eigenvalue to the reported area
ADMISSIBLE = 1.0
#: convergence of the Riccati iteration (max |ΔY|; Y is dimensionless)
Y_TOL = 1e-13
MAX_ITERATIONS = 12
#: or: the last change of Y moves the small block by at most this, relative to its largest eigenvalue
EIGENVALUE_TOL = 1e-13
#: condition number (Frobenius) of the reference eigenvectors above which a group is left to LAPACK
MAX_CONDITION = 1e8
#: margin of the split, as a fraction of the region's width and height
MARGIN = 0.25
#: similarity steps for the small block's eigenvalues before LAPACK takes it
SMALL_STEPS = 6
#: largest step entry |Z_ij| at which the second-order shift of the diagonal bounds its distance to the eigenvalues
SMALL_Z = 1e-4


def order(coef: np.ndarray) -> np.ndarray:
    """An order of the sets (columns of ``coef`` (n_terms, N)) that keeps neighbours
    together: along the principal direction of the varying coefficients, each scaled to
    its spread."""
    N = coef.shape[1]
    spread = np.ptp(coef, axis=1) if N else np.zeros(coef.shape[0])
    var = spread > 0
    if not var.any():
        return np.arange(N)
    Z = (coef[var] - coef[var].mean(axis=1, keepdims=True)) / spread[var, None]
    u, _, _ = np.linalg.svd(Z, full_matrices=False)
    return np.argsort(u[:, 0] @ Z, kind="stable")


def region_eigenvalues(A: np.ndarray, terms: np.ndarray, coef: np.ndarray, rows: slice, region,
                       group: int = GROUP, factors=None) -> tuple[list, dict]:
    """Per set ``s`` (first axis of ``A`` (N, m, m), real): the eigenvalues of ``A[s]`` in
    and near ``open_right(region)`` (module doc), or None where the set is left to LAPACK.

    ``terms`` (n_terms, len(rows), m): the affine terms of the rows ``rows`` of ``A``, with
    ``A[s][rows] = A[r][rows] + sum_k (coef[k, s] - coef[k, r]) terms[k]`` for any two sets
    (the other rows do not depend on the set); ``coef`` (n_terms, N). Returns the list and
    counts ``{"groups", "accepted", "iterations", "steps"}`` (``steps``: Riccati steps summed over the
    sets, each set stepping until its own step has converged).

    ``factors`` ``(U (N, k, p), V (N, p, m), which)`` for rows that are affine plus a change of
    low rank (a law's coupling and states): ``A[s][rows] = sum_j coef[which[j], s] terms[j] +
    U[s] V[s]`` (``terms`` (len(which), k, m)); a group's ``B`` then costs a few m x m sums per
    set (:func:`_low_rank`) instead of two products of the rows' size. The groups are those of
    the generic path (``terms`` None: the rows taken from ``A`` itself)."""
    N = A.shape[0]
    out: list = [None] * N
    stats = {"groups": 0, "accepted": 0, "iterations": 0, "steps": 0}
    rest = order(coef)
    while rest.size >= MIN_GROUP:
        done = _group(A, int(rest[min(group // 2, rest.size - 1)]), rest, terms, coef, rows, region, out, stats,
                      group, factors)
        rest = rest[~np.isin(rest, done)]
    return out, stats


def _group(A, r, candidates, terms, coef, rows, region, out, stats, group, factors=None) -> np.ndarray:
    """The group of reference ``r`` among the ``candidates`` (module doc): accepted sets'
    eigenvalues into ``out``. Returns the sets it took (the others are for later groups);
    the reference's neighbours alone when it does not serve (they are left to LAPACK)."""
    alone = np.unique(np.concatenate([[r], candidates[:max(group // 2, 1)]]))
    with np.errstate(all="ignore"):
        reference = _reference(A[r], region)
        if reference is None:
            return alone
        stats["groups"] += 1
        scale, Ab, lam, X, Xi, nt = reference
        C = Xi @ Ab @ X
        if factors is not None:
            idx, B = _low_rank(r, candidates, terms, coef, factors, rows, scale, X, Xi, C, group)
        elif terms is None:
            idx, B = _generic(A, r, candidates, rows, scale, X, Xi, C, group)
        else:
            idx, B = _affine(r, candidates, terms, coef, rows, region, scale, lam[nt:], X, Xi, C, nt, group)
        if idx.size < MIN_GROUP:
            return alone
        ok, small, iterations, steps = _decouple(B, nt, EIGENVALUE_TOL * np.abs(lam[:nt]).max(), region)
    stats["iterations"] += iterations
    stats["steps"] += steps
    if small is not None:
        small, doubtful = _real_axis(small, region)
        for j, values, bad in zip(np.flatnonzero(ok), small, doubtful):
            if np.all(np.isfinite(values)) and not bad:
                out[int(idx[j])] = values
                stats["accepted"] += 1
    return idx


def _real_axis(small: np.ndarray, region) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of the small blocks (n, |T|) within 1e-8 relative of the real axis: real
    (imaginary part 0, as LAPACK gives them for a real matrix) when no other eigenvalue of the
    block lies within 1e-6 relative (the matrix is real: a non-real eigenvalue has its
    conjugate next to it, and the band's split keeps the conjugate in ``T`` when the band
    reaches the axis); ``doubtful`` (n,) where one is not isolated so (a real pair or a
    complex pair cannot be told apart: LAPACK decides) or the band does not reach the axis."""
    _, _, im_lo, im_hi = region
    height = im_hi - im_lo if np.isfinite(im_hi - im_lo) else max(abs(im_lo), 1.0)
    size = np.maximum(np.abs(small), 1e-300)
    near = np.abs(small.imag) <= 1e-8 * size
    if not near.any():
        return small, np.zeros(small.shape[0], dtype=bool)
    gaps = np.abs(small[:, :, None] - small[:, None, :])
    gaps[:, np.arange(small.shape[1]), np.arange(small.shape[1])] = np.inf
    isolated = gaps.min(axis=2) > 1e-6 * size
    reaches = im_lo - MARGIN * height < 0 < im_hi + MARGIN * height
    doubtful = np.any(near & ~isolated, axis=1) | (near.any(axis=1) & (not reaches))
    return np.where(near & isolated, small.real + 0j, small), doubtful


def _affine(r, candidates, terms, coef, rows, region, scale, outside, X, Xi, C, nt, group):
    """The group's sets and their ``B`` from the affine terms: the candidates whose
    first-order change, row by row of the reference's eigenbasis, reaches at most
    :data:`ADMISSIBLE` of each outside eigenvalue's distance to the reported area, at most
    ``group`` of them."""
    re_lo, _, im_lo, im_hi = region
    var = np.flatnonzero(np.ptp(coef[:, candidates], axis=1) > 0)
    left = Xi[:, rows]
    E = _term_basis(terms, var, left, scale[rows], scale, X)
    if var.size:
        distance = np.max([re_lo - outside.real, im_lo - outside.imag, outside.imag - im_hi], axis=0)
        reach = np.abs(E[:, nt:, :]).sum(axis=2) / distance  # (n_var, |U|)
        ratio = (np.abs(coef[var][:, candidates] - coef[var][:, [r]]).T @ reach).max(axis=1)
    else:
        ratio = np.zeros(candidates.size)
    nearest = np.argsort(ratio, kind="stable")[:group]
    idx = candidates[nearest[ratio[nearest] < ADMISSIBLE]]
    return idx, _shifted(C, coef[var], E, idx, r)


def _generic(A, r, candidates, rows, scale, X, Xi, C, group):
    """The group's sets and their ``B`` without affine terms: the ``group`` candidates next
    in the order, ``B = C + X^{-1} (D^{-1} (A_s - A_r) D)[rows] X`` (two products per set)."""
    idx = candidates[:group]
    n, m = idx.size, A.shape[1]
    k = len(range(m)[rows])
    # the group's rows side by side (k, n, m): the two products are then one each for the
    # group; X's float64 view interleaves its real and imaginary parts column by column, so
    # the real change times it, viewed as complex, is the change times X
    change = A[idx, rows].transpose(1, 0, 2)
    change = (change - A[r, rows][:, None, :]) / scale[rows, None, None] * scale[None, None, :]
    right = (change.reshape(k * n, m) @ np.ascontiguousarray(X).view(np.float64)).view(complex)
    left = np.ascontiguousarray(Xi[:, rows]) @ right.reshape(k, n * m)
    return idx, np.add(left.reshape(m, n, m).transpose(1, 0, 2), C, out=np.empty((n, m, m), dtype=complex))


def _low_rank(r, candidates, terms, coef, factors, rows, scale, X, Xi, C, group):
    """As :func:`_generic` (the same group) for rows that are affine plus ``U V``
    (:func:`region_eigenvalues`): ``B = C + sum_j Δc_j E_j + L_s R_s - L_r R_r`` with
    ``E_j = X^{-1}[:, rows] (D^{-1} terms_j D) X`` once per group and the change's factors
    ``L = X^{-1}[:, rows] D^{-1} U``, ``R = V D X`` of size m x p per set."""
    U, V, which = factors
    idx = candidates[:group]
    sel = np.append(idx, r)
    left = np.ascontiguousarray(Xi[:, rows])
    row_scale = scale[rows]
    var = np.flatnonzero(np.ptp(coef[which][:, sel], axis=1) > 0)
    B = _shifted(C, coef[which[var]], _term_basis(terms, var, left, row_scale, scale, X), idx, r)
    L = left @ (U[sel] / row_scale[None, :, None])  # (n + 1, m, p)
    R = (V[sel] * scale[None, None, :]) @ X  # (n + 1, p, m)
    low = L @ R
    B += low[:-1]
    B -= low[-1]
    return idx, B


def _term_basis(terms, var, left, row_scale, scale, X) -> np.ndarray:
    """``E_k = X^{-1}[:, rows] (D^{-1} terms_k D) X`` (``left`` = ``X^{-1}[:, rows]``, ``D`` the
    balancing ``scale``, ``row_scale`` its rows) of the varying terms ``var``: (n_var, m, m)."""
    return np.array([left @ ((terms[k] / row_scale[:, None] * scale[None, :]) @ X) for k in var])


def _shifted(C, coef_var, E, idx, r) -> np.ndarray:
    """``B_s = C + sum_k (coef_var[k, s] - coef_var[k, r]) E_k`` of the sets ``idx``: (n, m, m)."""
    B = np.repeat(C[None], idx.size, axis=0)
    if E.size and idx.size:
        dc = (coef_var[:, idx] - coef_var[:, [r]]).T  # (n, n_var)
        B += (dc @ E.reshape(E.shape[0], -1)).reshape(B.shape)
    return B


def _reference(Ar: np.ndarray, region):
    """``(scale, balanced A_r, eigenvalues, X, X^{-1}, |T|)`` with the eigenvalues of ``T``
    first, or None when the reference does not serve (no split, an ill-conditioned basis)."""
    import scipy.linalg

    re_lo, re_hi, im_lo, im_hi = region
    try:
        _, (scale, _) = scipy.linalg.matrix_balance(Ar, permute=False, separate=True)
        Ab = Ar / scale[:, None] * scale[None, :]
        lam, X = np.linalg.eig(Ab)
        X = X / np.linalg.norm(X, axis=0)
        Xi = np.linalg.inv(X)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(Xi))) or \
            np.linalg.norm(X) * np.linalg.norm(Xi) > MAX_CONDITION:
        return None
    width = re_hi - re_lo if np.isfinite(re_hi - re_lo) else max(abs(re_lo), 1.0)
    height = im_hi - im_lo if np.isfinite(im_hi - im_lo) else max(abs(im_lo), 1.0)
    near = (lam.real > re_lo - MARGIN * width) & (lam.imag > im_lo - MARGIN * height) & \
        (lam.imag < im_hi + MARGIN * height)
    nt = int(near.sum())
    if not nt or nt == lam.size:
        return None  # nothing to gain (all in the band) or nothing to compute: LAPACK decides
    first = np.argsort(~near, kind="stable")  # T first: the blocks are slices
    return scale, Ab, lam[first], X[:, first], Xi[first], nt


def _decouple(B: np.ndarray, nt: int, allowed: float, region):
    """The Riccati iteration and the certificate (module doc) for the group's ``B`` (n, m, m)
    with ``T`` the first ``nt`` indices; ``allowed``: the eigenvalue change the last step may
    leave. Returns ``(accepted (n,), eigenvalues of T of the accepted sets or None, iterations,
    steps summed over the sets)``; a set leaves the iteration once its own step has converged
    (:func:`_riccati`)."""
    BTT, BTU, BUU = B[:, :nt, :nt], B[:, :nt, nt:], B[:, nt:, nt:]
    Y, converged, iterations, steps = _riccati(B, nt, allowed)
    ok = _outside_discs(BUU, Y, BTU, region) & converged
    if not ok.any():
        return ok, None, iterations, steps
    return ok, _small_eigenvalues(BTT[ok] + BTU[ok] @ Y[ok]), iterations, steps


def _outside_discs(BUU: np.ndarray, Y: np.ndarray, BTU: np.ndarray, region) -> np.ndarray:
    """Per set (n,): whether every Gershgorin disc of ``W = B_UU - Y B_TU`` (row discs, or
    column discs) lies outside the reported part of the plane (left of ``re_lo`` or beyond an
    Im bound). The discs' centres are ``W``'s diagonal; their radii are bounded without forming
    ``W``: the off-diagonal row sums of ``|B_UU|`` plus ``|Y| (|B_TU| 1)`` (columns: plus
    ``(1ᵀ|Y|) |B_TU|``), which holds every off-diagonal sum of ``|W|`` (the product ``Y B_TU``,
    |U|² |T| per set, was as large as a Riccati step's largest product)."""
    re_lo, _, im_lo, im_hi = region
    u = np.arange(BUU.shape[1])
    size = np.abs(BUU)
    own = size[:, u, u]
    w = BUU[:, u, u] - np.einsum("nik,nki->ni", Y, BTU)
    y, b = np.abs(Y), np.abs(BTU)
    rows = size.sum(axis=2) - own + (y @ b.sum(axis=2)[:, :, None])[:, :, 0]
    columns = size.sum(axis=1) - own + (y.sum(axis=1)[:, None, :] @ b)[:, 0, :]
    ok = np.zeros(BUU.shape[0], dtype=bool)
    for radius in (rows, columns):
        outside = (w.real + radius < re_lo) | (w.imag + radius < im_lo) | (w.imag - radius > im_hi)
        ok |= np.all(outside, axis=1)
    return ok


def _riccati(B: np.ndarray, nt: int, allowed: float) -> tuple[np.ndarray, np.ndarray, int, int]:
    """``(Y (n, m - nt, nt), converged (n,), iterations, steps summed over the sets)``: the
    fixed point of the Riccati equation (module doc) per set of ``B``. Each step costs three
    products per set (``B_TU Y``, ``Y (F_TT + B_TU Y)``, ``F_UU Y``). The sets are taken in
    the order of their first step's size (those nearest the reference first, which converge
    first), and a leading run of sets whose step has converged (:data:`Y_TOL`, or a move of the
    small block below ``allowed``) takes no further step: the others go on as one contiguous
    block (no copies), so a group costs about the steps its sets need rather than its slowest
    set's for all of them (M0's study: 4 188 set-steps instead of 5 344)."""
    n = B.shape[0]
    BTT, BTU, BUT, BUU = B[:, :nt, :nt], B[:, :nt, nt:], B[:, nt:, :nt], B[:, nt:, nt:]
    t, u = np.arange(nt), np.arange(B.shape[1] - nt)
    G = 1 / (BUU[:, u, u][:, :, None] - BTT[:, t, t][:, None, :])  # the step multiplies by the reciprocal gaps
    Y = -BUT * G
    first = np.argsort(np.abs(Y).reshape(n, -1).max(axis=1), kind="stable")
    FTT, FUU = BTT[first], BUU[first]  # the copies the off-diagonal parts need anyway, in that order
    FTT[:, t, t] = 0
    FUU[:, u, u] = 0
    TU, UT, G, Y = BTU[first], BUT[first], G[first], Y[first]
    # how far a change of Y moves the small block B_TT + B_TU Y (rounding of the similarity
    # is of the order of ``allowed`` too)
    reach = np.abs(TU).sum(axis=2).max(axis=1)
    converged = np.zeros(n, dtype=bool)
    lo = iterations = steps = 0  # the sets lo: still step
    while iterations < MAX_ITERATIONS and lo < n:
        # -B_UT - F_UU Y + Y (F_TT + B_TU Y): one product with Y on the left, in place
        Ya = Y[lo:]
        right = TU[lo:] @ Ya
        right += FTT[lo:]
        new = Ya @ right
        new -= FUU[lo:] @ Ya
        new -= UT[lo:]
        new *= G[lo:]
        step = np.abs(new - Ya).reshape(n - lo, -1).max(axis=1)
        Y[lo:] = new
        iterations += 1
        steps += n - lo
        converged[lo:] |= (step <= Y_TOL) | (step * reach[lo:] <= allowed)  # a NaN step never converges
        while lo < n and converged[lo]:
            lo += 1
    out = np.empty_like(Y)
    out[first] = Y
    done = np.empty(n, dtype=bool)
    done[first] = converged
    return out, done, iterations, steps


def _small_eigenvalues(S: np.ndarray) -> np.ndarray:
    """Eigenvalues of the small blocks ``S`` (n, k, k), each nearly diagonal (the band's
    reference eigenvalues plus the set's change): by similarities ``(I + Z)^{-1} S (I + Z)``
    with ``Z_ij = s_ij / (s_jj - s_ii)`` (off-diagonal), which remove the off-diagonal part
    to first order, so that it falls quadratically (2 steps on the examples). A block is
    done when its diagonal is its eigenvalues to rounding: every off-diagonal entry at most
    2^-52 of its largest entry, or (:func:`_diagonal_is_eigenvalues`) the second-order shift
    of each diagonal entry, ``sum_j |s_ij| |Z_ji|``, at most 2^-52 of it with ``|Z| <=``
    :data:`SMALL_Z` (the higher orders then smaller still); a block that does not get there
    in :data:`SMALL_STEPS` steps (close diagonal entries, a singular step) goes to LAPACK. A
    block that is done takes no further step (on M0's study four blocks in five are done after
    one step; they were stepped again with the others)."""
    n, k, _ = S.shape
    out = np.empty((n, k), dtype=complex)
    if not n:
        return out
    i = np.arange(k)
    eye = np.eye(k)
    scale = np.abs(S).reshape(n, -1).max(axis=1)
    done = np.zeros(n, dtype=bool)
    active = np.arange(n)  # the blocks still stepping (T holds them)
    T = S
    with np.errstate(all="ignore"):
        for step in range(SMALL_STEPS + 1):
            d = T[:, i, i]
            Z = T / (d[:, None, :] - d[:, :, None])
            Z[:, i, i] = 0
            if step:
                finished = _diagonal_is_eigenvalues(T, Z, scale[active])
                out[active[finished]] = d[finished]
                done[active[finished]] = True
                if finished.all() or step == SMALL_STEPS:
                    break
                if finished.any():  # a block done takes no further step
                    active, T, Z = active[~finished], T[~finished], Z[~finished]
            Z += eye
            try:
                T = np.linalg.solve(Z, T @ Z)
            except np.linalg.LinAlgError:
                break
    if not done.all():
        out[~done] = np.linalg.eigvals(S[~done])
    return out


def _diagonal_is_eigenvalues(T: np.ndarray, Z: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Per block of ``T`` (n, k, k) with the next step's ``Z`` (its diagonal 0): whether the
    diagonal is the eigenvalues to rounding (:func:`_small_eigenvalues`); a NaN never passes."""
    n, k, _ = T.shape
    off = np.abs(T)
    off[:, np.arange(k), np.arange(k)] = 0
    tiny = off.reshape(n, -1).max(axis=1) <= 2.0 ** -52 * scale
    z = np.abs(Z)
    shift = np.einsum("nij,nji->ni", off, z).max(axis=1)
    return tiny | ((shift <= 2.0 ** -52 * scale) & (z.reshape(n, -1).max(axis=1) <= SMALL_Z))
