"""The reduced evaluator's per-call path (operating point and coefficients once per call,
the mass checks once per mass) against scipy on the projected matrices of a small system,
and against the previous per-block path (the same numbers to the bit)."""

import numpy as np
import pytest
import scipy.linalg

import modelgen
from modelgen.fe.cea import in_region, open_right
from modelgen.fe.example import write_example

REGION = (-300.0, 300.0, 0.0, 5000.0)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    paths = write_example(tmp_path_factory.mktemp("fe_small"), n_disc=10, n_pad=3)  # 26 DOF
    return {kind: modelgen.load_model(paths[kind]) for kind in ("coulomb", "ostermeyer")}


def projected_eigenvalues(model, V, sets):
    """Every eigenvalue of ``V^T (λ²M + λD + K) V`` per set: the full matrices assembled by
    the sparse evaluator, projected here and solved by scipy's QZ of the companion pencil."""
    out = []
    for M, D, K in zip(*model.evaluator().matrices(sets)):
        Mr, Dr, Kr = (V.T @ (np.asarray(X.todense()) @ V) for X in (M, D, K))
        d = V.shape[1]
        A = np.block([[np.zeros((d, d)), np.eye(d)], [-Kr, -Dr]])
        B = np.block([[np.eye(d), np.zeros((d, d))], [np.zeros((d, d)), Mr]])
        lam = scipy.linalg.eigvals(A, B)
        out.append(lam[np.isfinite(lam)])
    return out


def test_one_point_and_batched_sets_give_scipys_eigenvalues_of_the_projected_system(models):
    model = models["coulomb"]
    red = model.reduced({"Omega": [40.0, 80.0], "mu": [0.3, 0.6]}, REGION)
    sets = {"Omega": np.array([47.0, 55.0, 63.0, 71.0, 77.0]), "mu": np.array([0.35, 0.42, 0.5, 0.58, 0.31])}
    exact = projected_eigenvalues(model, red.basis.V, sets)
    batched = red.all_eigenvalues(sets)
    one = [red.all_eigenvalues({"Omega": w, "mu": m})[0] for w, m in zip(sets["Omega"], sets["mu"])]
    for lam, b, o in zip(exact, batched, one):
        assert b.size == o.size == lam.size == 2 * red.d
        scale = np.abs(lam).max()
        for got in (b, o):  # every eigenvalue has its match, both ways
            gaps = np.abs(got[:, None] - lam[None, :])
            assert max(gaps.min(axis=0).max(), gaps.min(axis=1).max()) < 1e-9 * scale
        band = lam[in_region(lam, open_right(REGION))]
        assert band.size and abs(b[in_region(b, open_right(REGION))].real.max() - band.real.max()) < 1e-9 * scale


@pytest.mark.parametrize("kind", ["coulomb", "ostermeyer"])
def test_the_operating_point_once_per_call_changes_no_number(models, kind):
    """``once`` (the operating point and coefficients computed once per call, the blocks
    taking their columns) against the previous path (each block computing them again): the
    same eigenvalues to the bit, the same extrapolation notes, an invalid set in the middle."""
    model = models[kind]
    snapshots = {"Omega": [40.0, 80.0], "mu": [0.3, 0.6]} if kind == "coulomb" else \
        {"Omega": [40.0, 80.0], "beta": [1500.0, 2500.0]}
    red = model.reduced(snapshots, REGION)
    red.warn = False
    rng = np.random.default_rng(4)
    n = 300  # several blocks in two threads
    sets = {"Omega": rng.uniform(35.0, 85.0, n)}
    if kind == "coulomb":
        sets["mu"] = rng.uniform(0.3, 0.6, n)
    else:
        sets["beta"] = rng.uniform(1500.0, 2500.0, n)
    sets["Omega"][7] = -1.0  # the disc at rest or reversed: an invalid set
    results = {}
    for once in (True, False):
        red.once = once
        results[once] = (red.eigenvalues(sets, REGION), list(red.extrapolated), dict(red.tracked))
    (new, why_new, tracked_new), (old, why_old, tracked_old) = results[True], results[False]
    assert why_new == why_old and any(why_new) and tracked_new == tracked_old
    assert np.isnan(new[7].real).all() and np.isnan(old[7].real).all()
    for a, b in zip(new, old):
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def test_a_dynamic_laws_band_from_affine_terms_and_a_low_rank_change_is_lapacks(models):
    """The Ostermeyer law's first-order rows as the premultiplied K and D terms plus a change
    of rank 1 + ns (the coupling column times its row, the law's rows): the continuation's
    band eigenvalues from them against LAPACK's every eigenvalue of the same matrices, and
    against the continuation from the rows themselves (the previous implementation)."""
    model = models["ostermeyer"]
    red = model.reduced({"Omega": [40.0, 80.0], "beta": [1500.0, 2500.0]}, REGION)
    red.threads = 1
    rng = np.random.default_rng(2)
    n = 200
    sets = {"Omega": rng.uniform(42.0, 78.0, n), "beta": rng.uniform(1550.0, 2450.0, n)}
    factors = {}
    P = red.parameter_array(sets)
    op, c = red._assembled(P)
    A, _ = red._first_order(op, c, factors)
    terms, U, V, which = (factors[k] for k in ("terms", "U", "V", "which"))
    rebuilt = np.einsum("kN,kij->Nij", c[which], terms) + U @ V  # the rows below the first d, exactly
    assert np.abs(rebuilt - A[:, red.d:]).max() <= 1e-12 * np.abs(A[:, red.d:]).max()
    results = {}
    for name, low_rank, continuation in (("low rank", True, True), ("rows", False, True), ("lapack", True, False)):
        red.low_rank, red.continuation = low_rank, continuation
        results[name] = red.eigenvalues(sets, REGION)
        if continuation:
            assert red.tracked["accepted"] >= 0.9 * n
    for name in ("low rank", "rows"):
        for got, want in zip(results[name], results["lapack"]):
            assert got.size == want.size
            if want.size:
                scale = np.abs(want).max()
                assert np.abs(got[:, None] - want[None, :]).min(axis=1).max() < 1e-12 * scale
                assert abs(got.real.max() - want.real.max()) < 1e-12 * scale
