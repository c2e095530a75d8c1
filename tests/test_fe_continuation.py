"""The band's eigenvalues from a neighbour's eigenbasis (modelgen.fe.continuation) against LAPACK."""

import numpy as np
import pytest

from modelgen.fe import continuation
from modelgen.fe.cea import in_region, open_right
from modelgen.fe.example import write_example

REGION = (-50.0, 100.0, 0.0, 500.0)


def family(n_pairs=20, seed=0, mover=None):
    """A real first-order family ``A(k) = A0 + k A1`` (m = 2 n_pairs): a few eigenvalue pairs
    near the region, the others far left; ``mover``: (Re at k = 0, Re at k = 1) of one pair
    that moves by that much (from far outside into the region)."""
    rng = np.random.default_rng(seed)
    m = 2 * n_pairs
    re = np.concatenate([rng.uniform(-30, 20, 4), rng.uniform(-5000, -300, n_pairs - 4)])
    im = np.concatenate([rng.uniform(50, 450, 4), rng.uniform(10, 3000, n_pairs - 4)])
    delta = np.zeros(n_pairs)
    if mover is not None:
        re[4], im[4] = mover[0], 300.0
        delta[4] = mover[1] - mover[0]
    blocks = lambda a, b: np.array([[a, b], [-b, a]])  # noqa: E731
    L0 = np.zeros((m, m))
    L1 = np.zeros((m, m))
    for j in range(n_pairs):
        L0[2 * j:2 * j + 2, 2 * j:2 * j + 2] = blocks(re[j], im[j])
        L1[2 * j:2 * j + 2, 2 * j:2 * j + 2] = blocks(delta[j], 0.0)
    V = np.eye(m) + 0.3 * rng.standard_normal((m, m))
    Vi = np.linalg.inv(V)
    A0 = V @ L0 @ Vi
    A1 = V @ L1 @ Vi + 20.0 * rng.standard_normal((m, m))  # a non-commuting part: every mode moves
    return A0, A1


def evaluate(A0, A1, ks):
    A = A0[None] + ks[:, None, None] * A1[None]
    values, stats = continuation.region_eigenvalues(A, A1[None], ks[None, :], slice(0, A0.shape[0]), REGION)
    return A, values, stats


def same_band(values, A):
    """Per accepted set: the reported eigenvalues (open right of the region) equal LAPACK's."""
    worst = 0.0
    for v, a in zip(values, A):
        if v is None:
            continue
        lam = np.linalg.eigvals(a)
        want, got = lam[in_region(lam, open_right(REGION))], v[in_region(v, open_right(REGION))]
        assert got.size == want.size
        if want.size:
            worst = max(worst, float(np.abs(got[:, None] - want[None, :]).min(axis=1).max() / np.abs(want).max()))
    return worst


def test_neighbouring_sets_give_lapacks_band_eigenvalues():
    A0, A1 = family()
    ks = np.linspace(0.0, 0.02, 160)
    A, values, stats = evaluate(A0, A1, np.random.default_rng(1).permutation(ks))
    assert stats["accepted"] >= 0.9 * ks.size and stats["groups"] >= ks.size // continuation.GROUP
    assert same_band(values, A) < 1e-11
    # max Re as the study takes it
    for v, a in zip(values, A):
        if v is not None:
            lam = np.linalg.eigvals(a)
            assert abs(v[in_region(v, open_right(REGION))].real.max()
                       - lam[in_region(lam, open_right(REGION))].real.max()) < 1e-9


def test_a_mode_entering_the_band_from_far_outside_is_never_missed():
    """A pair that moves from Re = -400 into the band across the sets: a group whose
    reference holds it outside the band must either see it (certificate) or leave the set
    to LAPACK, never report the band without it."""
    A0, A1 = family(mover=(-400.0, 40.0), seed=3)
    ks = np.linspace(0.0, 1.0, 96)  # far apart: the groups are wide
    A, values, stats = evaluate(A0, A1, ks)
    assert same_band(values, A) < 1e-9
    assert stats["accepted"] < ks.size  # some sets were too far from their reference
    entered = [j for j, a in enumerate(A) if np.any(in_region(np.linalg.eigvals(a), open_right(REGION))
                                                    & (np.linalg.eigvals(a).imag > 250))]
    assert entered  # the moving pair did enter the band at some sets


def test_real_eigenvalues_in_the_band_are_real_and_a_near_double_one_is_left_to_lapack():
    rng = np.random.default_rng(5)
    m = 12
    A1 = rng.standard_normal((m, m))
    # two isolated real eigenvalues in the band (a band from Im = 0 holds them): real, as LAPACK gives them
    A0 = np.diag(np.concatenate([[-10.0, 5.0], rng.uniform(-3000, -500, m - 2)]))
    A, values, stats = evaluate(A0, A1, np.linspace(0, 1e-3, 40))
    assert stats["accepted"] == 40 and same_band(values, A) < 1e-12
    assert all(np.sum(v.imag == 0) == 2 and np.sum(in_region(v, open_right(REGION))) == 2 for v in values)
    # a real eigenvalue within 1e-6 of another (a real pair or a complex pair?): LAPACK decides
    A0 = np.diag(np.concatenate([[-10.0, -10.0 * (1 + 1e-9)], rng.uniform(-3000, -500, m - 2)]))
    _, values, _ = evaluate(A0, 1e-9 * A1, np.linspace(0, 1e-3, 40))
    assert all(v is None for v in values)


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    import modelgen

    model = modelgen.load_model(write_example(tmp_path_factory.mktemp("cont"))["coulomb"])
    return model.reduced({"Omega": [30.0, 90.0], "mu": [0.0, 0.5, 1.0]})


@pytest.mark.slow          # 8-11 s: CI runs it with the slow suite
def test_the_reduced_evaluator_with_and_without_continuation(reduced):
    rng = np.random.default_rng(2)
    sets = {"Omega": rng.uniform(30.0, 90.0, 600), "mu": rng.uniform(0.0, 1.0, 600)}
    now = reduced.eigenvalues(sets)
    assert reduced.tracked["sets"] == 600 and reduced.tracked["accepted"] > 300
    try:
        reduced.continuation = False
        before = reduced.eigenvalues(sets)
        assert reduced.tracked["accepted"] == 0
    finally:
        del reduced.continuation
    for a, b in zip(now, before):
        assert a.size == b.size
        if b.size:
            assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max()


# ---------------------------------------------------------------- early stop of the CEA

@pytest.mark.slow          # 8-11 s: CI runs it with the slow suite
def test_a_band_with_far_more_eigenvalues_than_allowed_stops_early_with_the_count(tmp_path):
    import modelgen
    from modelgen.fe import cea

    model = modelgen.load_model(write_example(tmp_path)["coulomb"])
    M, D, K = (X[0] for X in model.evaluator().matrices({"mu": 0.5}))
    region = model.region
    # the inertia count predicts the band's eigenvalues of the damped, circulatory QEP
    lam = np.linalg.eigvals(np.linalg.solve(*reversed(cea.companion(M.toarray(), D.toarray(), K.toarray()))))
    true = int(np.sum((lam.imag > region[2]) & (lam.imag < region[3])))
    predicted = cea.predicted_count(cea._Pencil(M, D, K), region[2], region[3])
    assert abs(predicted - true) <= 2 and true > 5
    # the mass in units 1e4 too large: the band fills with modes; stopped after PREDICT_AFTER shifts
    wrong = 1e4 * M
    many = cea.predicted_count(cea._Pencil(wrong, D, K), region[2], region[3])
    assert many > 3 * true
    r = cea.solve_region(wrong, D, K, region, cea.CEAOptions(max_eigenvalues=2 * true, dense_below=0))
    assert not r.complete and r.factorizations == cea.PREDICT_AFTER
    assert f"about {many} eigenvalues" in r.reason and "units" in r.reason
    # a budget that allows them: no early stop (the cover goes on)
    r = cea.solve_region(wrong, D, K, region, cea.CEAOptions(max_eigenvalues=10 * many, dense_below=0,
                                                              max_shifts=6))
    assert r.factorizations > cea.PREDICT_AFTER and "eigenvalues (inertia" not in r.reason


def test_the_small_blocks_eigenvalues_are_lapacks_and_a_double_diagonal_goes_to_lapack():
    rng = np.random.default_rng(3)
    k = 24
    d = rng.uniform(-300, 50, k) + 1j * rng.uniform(-1000, 5000, k)
    S = np.array([np.diag(d) + 0.5 * (rng.standard_normal((k, k)) + 1j * rng.standard_normal((k, k)))
                  for _ in range(5)])
    S[4, 1, 1] = S[4, 0, 0]  # two equal diagonal entries: no similarity step, LAPACK
    S[4, 0, 1] = 3.0
    got = continuation._small_eigenvalues(S)
    for g, s in zip(got, S):
        want = np.linalg.eigvals(s)
        # each eigenvalue has LAPACK's within rounding (pairing by nearest)
        err = np.abs(g[:, None] - want[None, :]).min(axis=1).max()
        assert err <= 1e-12 * np.abs(want).max()
        assert np.allclose(np.sort_complex(g), np.sort_complex(want), rtol=0, atol=1e-9)
    assert np.array_equal(got[4], np.linalg.eigvals(S[4]))  # the double one is LAPACK's itself
    assert np.abs(got[0] - np.diag(S[0])).max() > 1e-6  # the off-diagonal part did move them


def test_the_small_blocks_stop_when_the_diagonal_is_their_eigenvalues(monkeypatch):
    """Off-diagonal 1e-2 of the gaps: after two similarity steps the off-diagonal part is
    ~1e-10 relative, its second-order shift of the diagonal ~1e-19: the diagonal is then the
    eigenvalues to rounding (a third step, to off-diagonal <= 2^-52, changes nothing)."""
    rng = np.random.default_rng(7)
    k = 40
    d = rng.uniform(-300, 50, k) + 1j * rng.uniform(-1000, 5000, k)
    gap = np.abs(d[:, None] - d[None, :])[~np.eye(k, dtype=bool)].min()
    S = np.array([np.diag(d) + 1e-2 * gap * (rng.standard_normal((k, k)) + 1j * rng.standard_normal((k, k)))
                  for _ in range(4)])
    solves = []
    solve = np.linalg.solve
    monkeypatch.setattr(np.linalg, "solve", lambda a, b: solves.append(1) or solve(a, b))
    got = continuation._small_eigenvalues(S)
    assert len(solves) == 2  # three before: until the off-diagonal part was below 2^-52
    for g, s in zip(got, S):
        want = np.linalg.eigvals(s)
        assert np.abs(g[:, None] - want[None, :]).min(axis=1).max() <= 1e-13 * np.abs(want).max()
        assert np.abs(want[:, None] - g[None, :]).min(axis=1).max() <= 1e-13 * np.abs(want).max()


def test_a_small_shift_with_a_large_step_is_not_taken_for_the_eigenvalues():
    # [[0, e], [f, 1]]: shift |e f| / 1 tiny, but |Z_21| = |f| = 0.5 is not a small step
    T = np.array([[[0.0, 1e-30], [0.5, 1.0]], [[0.0, 1e-30], [1e-5, 1.0]]], dtype=complex)
    Z = np.array([[[0.0, 1e-30], [-0.5, 0.0]], [[0.0, 1e-30], [-1e-5, 0.0]]], dtype=complex)
    assert continuation._diagonal_is_eigenvalues(T, Z, np.ones(2)).tolist() == [False, True]
    assert not continuation._diagonal_is_eigenvalues(T * np.nan, Z, np.ones(2)).any()


def _group_matrices(rng, sizes=(6, 18), couplings=(0.0, 2e-3)):
    """A group of nearly diagonal ``B`` (one per coupling): T (the first ``sizes[0]``) near the
    band, U far from it, off-diagonal entries ``coupling`` times the smallest T-U gap."""
    nt, nu = sizes
    lam_t = rng.uniform(-20, 50, nt) + 1j * rng.uniform(1000, 30000, nt)
    lam_u = rng.uniform(-3000, -400, nu) + 1j * rng.uniform(-60000, 60000, nu)
    lam = np.concatenate([lam_t, lam_u])
    gap = np.abs(lam_t[None, :] - lam_u[:, None]).min()
    m = nt + nu
    B = []
    for coupling in couplings:
        noise = rng.standard_normal((m, m)) + 1j * rng.standard_normal((m, m))
        np.fill_diagonal(noise, 0)
        B.append(np.diag(lam) + coupling * gap * noise)
    return np.array(B), nt


def test_a_set_whose_riccati_step_has_converged_takes_no_further_step():
    """Set 0 is exactly block diagonal (its first step is already the fixed point), set 1 needs
    several steps: set 0 stops after one, so the steps summed over the sets are 1 + those of
    set 1 (before, every set of a group stepped as often as the slowest). Both sets' band
    eigenvalues are LAPACK's."""
    rng = np.random.default_rng(11)
    B, nt = _group_matrices(rng)
    B[0, :nt, nt:] = 0
    B[0, nt:, nt:] = np.diag(np.diag(B[0, nt:, nt:]))
    B[0, :nt, :nt] = np.diag(np.diag(B[0, :nt, :nt]))
    allowed = 1e-13 * np.abs(np.diag(B[1])[:nt]).max()
    Y, converged, iterations, steps = continuation._riccati(B, nt, allowed)
    assert converged.all() and iterations >= 3 and steps == 1 + iterations
    ok, small, _, _ = continuation._decouple(B, nt, allowed, (-100.0, 1000.0, 0.0, 40000.0))
    assert ok.all()
    for values, b in zip(small, B):
        want = np.linalg.eigvals(b)
        want = want[np.abs(want[:, None] - np.diag(b)[None, :nt]).min(axis=1) < 1.0]
        assert np.abs(np.sort_complex(values) - np.sort_complex(want)).max() <= 1e-13 * np.abs(want).max()


def test_a_small_block_that_is_done_takes_no_further_step(monkeypatch):
    """Two blocks nearly diagonal (done after one similarity step), two with off-diagonal 1e-2
    of the gaps (two steps): the second step solves only the two that need it."""
    rng = np.random.default_rng(5)
    k = 20
    d = rng.uniform(-300, 50, k) + 1j * rng.uniform(-1000, 5000, k)
    gap = np.abs(d[:, None] - d[None, :])[~np.eye(k, dtype=bool)].min()
    S = np.array([np.diag(d) + c * gap * (rng.standard_normal((k, k)) + 1j * rng.standard_normal((k, k)))
                  for c in (1e-9, 1e-2, 1e-9, 1e-2)])
    shapes = []
    solve = np.linalg.solve
    monkeypatch.setattr(np.linalg, "solve", lambda a, b: shapes.append(a.shape[0]) or solve(a, b))
    got = continuation._small_eigenvalues(S)
    assert shapes == [4, 2]
    for g, s in zip(got, S):
        want = np.linalg.eigvals(s)
        assert np.abs(g[:, None] - want[None, :]).min(axis=1).max() <= 1e-13 * np.abs(want).max()
        assert np.abs(want[:, None] - g[None, :]).min(axis=1).max() <= 1e-13 * np.abs(want).max()


def test_the_certificate_bounds_the_discs_of_the_rest_without_forming_it():
    """The discs of ``W = B_UU - Y B_TU`` from bounded radii: every set they accept has every
    eigenvalue of ``W`` (LAPACK) outside the reported part of the plane, and on a group nearly
    decoupled they accept what the exact discs of ``W`` accept; a set with an eigenvalue of the
    rest moved into the band is refused."""
    rng = np.random.default_rng(13)
    region = (-100.0, 1000.0, 0.0, 40000.0)
    B, nt = _group_matrices(rng, couplings=(1e-4, 1e-3, 2e-3, 1e-3))
    B[3, nt, nt] = 5.0 + 20000j  # an eigenvalue of U inside the band
    allowed = 1e-13 * np.abs(np.diag(B[0])[:nt]).max()
    Y, converged, _, _ = continuation._riccati(B, nt, allowed)
    BTU, BUU = B[:, :nt, nt:], B[:, nt:, nt:]
    ok = continuation._outside_discs(BUU, Y, BTU, region)
    assert ok.tolist() == [True, True, True, False]
    re_lo, _, im_lo, im_hi = region
    for W, accepted in zip(BUU - Y @ BTU, ok):
        w = np.diag(W)
        exact = np.abs(W).sum(axis=1) - np.abs(w)
        inside = (w.real + exact >= re_lo) & (w.imag + exact >= im_lo) & (w.imag - exact <= im_hi)
        assert accepted == (not inside.any())  # the exact row discs decide the same here
        values = np.linalg.eigvals(W)
        reported = (values.real > re_lo) & (values.imag >= im_lo) & (values.imag <= im_hi)
        assert not (accepted and reported.any())
