"""Sparse CEA, reduction and stability maps on the shipped FE-like example (pad on a disc strip)."""

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from threadpoolctl import threadpool_limits

import modelgen
from modelgen.fe import coverage
from modelgen.fe.cea import CEAOptions, in_region, solve_region
from modelgen.fe.example import write_example
from modelgen.fe.reduce import compare
from modelgen.fe.stability import map_figure, stability_map


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    files = write_example(tmp_path_factory.mktemp("fe_example"))
    return {law: modelgen.load_model(files[law]) for law in ("coulomb", "ostermeyer")}


def dense_eigenvalues(M, D, K):
    """Every finite eigenvalue of the QEP by QZ on the companion pencil (the oracle)."""
    M, D, K = (X.toarray() for X in (M, D, K))
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    alpha, beta = scipy.linalg.eig(A, B, right=False, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-12 * np.abs(alpha)
    return alpha[finite] / beta[finite]


def dense_max_real(model, params, region):
    """Max Re in the region from every eigenvalue of the first-order matrix (regular M)."""
    M, D, K = (X[0].toarray() for X in model.evaluator().matrices(params))
    n = M.shape[0]
    with threadpool_limits(1):
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
        lam = np.linalg.eigvals(A)
    return lam[in_region(lam, region)].real.max()


@pytest.mark.parametrize("law", ["coulomb", "ostermeyer"])
def test_sparse_cea_finds_exactly_the_dense_eigenvalues_in_the_region(example, law):
    model = example[law]
    ev = model.evaluator()
    params = {"mu": 0.6, "Omega": 80.0} if law == "coulomb" else {"Omega": 80.0}
    result = ev.solve(params)[0]
    assert result.method == "arnoldi" and result.complete and result.coverage == 1.0 and result.rejected == 0
    assert len(result.shifts) >= 2 and np.all(result.residuals < 1e-12)
    lam = dense_eigenvalues(*(X[0] for X in ev.matrices(params)))
    lam = lam[in_region(lam, model.region)]
    assert result.eigenvalues.size == lam.size > 40
    gap = np.abs(result.eigenvalues[:, None] - lam[None, :]).min(axis=1) / np.abs(lam).max()
    # the oracle itself (QZ of a singular pencil with border entries 1 beside 1e6) is only
    # this accurate for the bordered law rows; the sparse residuals above are 1e-12
    assert gap.max() < (1e-11 if law == "coulomb" else 2e-9)


def test_without_friction_every_speed_is_stable_and_friction_causes_flutter(example):
    ev = example["coulomb"].evaluator()
    speeds = [5.0, 60.0, 150.0]
    assert np.all(ev.max_real({"mu": 0.0, "Omega": speeds}) < 0)
    # flutter onset at Omega = 60 found on the dense oracle (Brent); the sparse CEA agrees on both sides
    region = example["coulomb"].region
    onset = scipy.optimize.brentq(lambda mu: dense_max_real(example["coulomb"], {"mu": mu}, region), 0.3, 0.8,
                                  xtol=1e-10)
    sparse = ev.max_real({"mu": [onset - 1e-8, onset + 1e-8]})
    assert sparse[0] < 0 < sparse[1]
    assert 0.45 < onset < 0.6


def test_changing_the_shifts_changes_no_eigenvalue(example):
    model = example["coulomb"]
    M, D, K = (X[0] for X in model.evaluator().matrices({"mu": 0.7}))
    a = solve_region(M, D, K, model.region, CEAOptions(per_shift=24))
    b = solve_region(M, D, K, model.region, CEAOptions(per_shift=10, seed=3))
    assert len(b.shifts) > len(a.shifts) and b.complete
    assert a.eigenvalues.size == b.eigenvalues.size
    assert np.abs(a.eigenvalues - b.eigenvalues).max() / np.abs(a.eigenvalues).max() < 1e-11
    # a region straddling the real axis: conjugate pairs, each once
    c = solve_region(M, D, K, (-300.0, 300.0, -2500.0, 2500.0), CEAOptions())
    assert c.eigenvalues.size == 2 * np.sum(a.eigenvalues.imag < 2500)
    np.testing.assert_allclose(np.sort_complex(c.eigenvalues), np.sort_complex(np.conj(c.eigenvalues)), rtol=0,
                               atol=1e-9)


@pytest.fixture(scope="module")
def reduced(example):
    return example["coulomb"].reduced({"Omega": [30.0, 90.0], "mu": [0.0, 0.5, 1.0]})


def test_reduced_equals_full_at_snapshots_and_is_close_elsewhere(example, reduced):
    model = example["coulomb"]
    full = model.evaluator()
    exact = reduced.with_dimension(reduced.basis.singular_values.size)
    assert exact.basis.error_estimate == 0 and exact.d > reduced.d and 0 < reduced.basis.error_estimate <= 1e-5
    at_snapshots = compare(exact, full, {"Omega": [30.0, 90.0], "mu": [0.5, 1.0]})
    assert max(c["error"] for c in at_snapshots) < 1e-10
    held_back = compare(reduced, full, {"Omega": [45.0, 70.0], "mu": [0.3, 0.7]})
    for c in held_back:
        assert c["error"] < 1e-5 and c["missing"] == 0 and c["stable_full"] == c["stable_reduced"]


def test_reduced_with_a_dynamic_law(example):
    model = example["ostermeyer"]
    reduced = model.reduced({"Omega": [40.0, 80.0]}, tol=1e-12)
    assert reduced.size == 2 * reduced.d + 2
    c = compare(reduced, model.evaluator(), {"Omega": [40.0, 80.0]})
    assert max(x["error"] for x in c) < 1e-10


def test_stability_map_and_its_figure(reduced):
    smap = stability_map(reduced, {"Omega": np.linspace(30, 90, 4), "mu": np.linspace(0.0, 1.0, 5)})
    assert smap.max_real.shape == (4, 5)
    assert np.all(smap.max_real[:, 0] < 0) and np.all(smap.max_real[:, -1] > 0)
    assert smap.unstable.size and np.all(smap.unstable[:, 2] > 0)
    np.testing.assert_allclose(smap.max_real.reshape(-1), reduced.max_real(
        {"Omega": np.repeat(smap.x, 5), "mu": np.tile(smap.y, 4)}))
    png = map_figure(smap)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_progress_counts_every_set_once_and_changes_no_eigenvalue(reduced):
    """Seven sets: the reduced model splits them over its two threads into blocks of 4 and 3
    (of unequal size); each block is counted once, and no eigenvalue changes."""
    sets = {"Omega": np.linspace(30.0, 90.0, 7), "mu": np.linspace(0.0, 1.0, 7)}
    done = []
    with_progress = reduced.eigenvalues(sets, progress=done.append)
    assert sorted(done) == [3, 4]
    for a, b in zip(with_progress, reduced.eigenvalues(sets)):
        np.testing.assert_array_equal(a, b)


def test_cea_command_says_when_its_shift_budget_leaves_the_region_uncovered(tmp_path, capsys):
    from modelgen.cli import main

    path = write_example(tmp_path)["coulomb"]
    assert main(["cea", str(path), "--per-shift", "8", "--max-shifts", "1"]) == 1
    captured = capsys.readouterr()
    assert "INCOMPLETE" in captured.out and "raise --per-shift (now 8) or --max-shifts (now 1)" in captured.err
    assert main(["cea", str(path)]) == 0
    out = capsys.readouterr().out
    assert "INCOMPLETE" not in out and "coverage 100.0 %" in out
    assert main(["cea", str(path), "--max-shifts", "0"]) == 2


def test_full_solves_through_an_executor(example):
    from modelgen.runtime.executor import Executor

    ev = example["coulomb"].evaluator()
    params = {"mu": [0.2, 0.7]}
    direct = ev.eigenvalues(params)
    spread = ev.eigenvalues(params, executor=Executor())
    for a, b in zip(direct, spread):
        np.testing.assert_array_equal(a, b)


def test_full_solves_in_threads_are_bitwise_those_of_one_thread(example):
    """The sets of one call solved in two threads (ARPACK's state per call, SuperLU without
    the GIL) give bitwise the eigenvalues, vectors, tolerances and shifts of one thread."""
    from modelgen.fe.evaluator import reentrant_arpack
    from modelgen.runtime.blas import blas_threads

    ev = example["coulomb"].evaluator()
    params = {"mu": [0.2, 0.55, 0.7, 0.35], "Omega": [60.0, 45.0, 80.0, 60.0]}
    ev.threads = 2
    with blas_threads(None):
        threaded = ev.solve(params, vectors=True)
    ev.threads = 1
    alone = ev.solve(params, vectors=True)
    assert reentrant_arpack() or ev.threads == 1
    for a, b in zip(threaded, alone):
        assert a.method == b.method == "arnoldi" and a.complete and b.complete
        for key in ("eigenvalues", "vectors", "tolerances", "shifts", "radii", "residuals"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_snapshot_solves_without_condition_numbers_find_the_same_eigenpairs(example):
    """``accuracy=False`` (the reduction's snapshots) skips the condition numbers only."""
    ev = example["coulomb"].evaluator()
    P = ev.parameter_array({"mu": [0.3, 0.6]})
    region = example["coulomb"].region
    plain, full = (ev.solve_sets(P, region, vectors=True, accuracy=a) for a in (False, True))
    for a, b in zip(plain, full):
        for key in ("eigenvalues", "vectors", "found", "residuals", "shifts"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        assert a.tolerances.size == b.tolerances.size
        # with accuracy the sign-deciding eigenvalues have one (the top one, descending real part);
        # the sparse path computes no condition number for the others (NaN: not known)
        assert np.isnan(a.tolerances).all() and np.isfinite(b.tolerances[0])


def test_exact_cover_test_agrees_with_dense_sampling():
    rng = np.random.default_rng(7)
    rect = (-1.0, 1.0, 0.0, 10.0)
    for _ in range(60):
        m = rng.integers(1, 7)
        centres = rng.uniform(-1, 1, m) + 1j * rng.uniform(0, 10, m)
        radii = rng.uniform(0.5, 5.0, m)
        covered = not coverage.uncovered_points(rect, centres, radii)
        xs, ys = np.meshgrid(np.linspace(-1, 1, 81), np.linspace(0, 10, 401))
        grid = (xs + 1j * ys).reshape(-1)
        sampled = np.all(np.any(np.abs(grid[:, None] - centres[None, :]) < radii[None, :], axis=1))
        if covered:
            assert sampled  # the exact test never claims a cover that sampling refutes
    assert not coverage.uncovered_points(rect, [0.0 + 5j], [6.0])
    assert coverage.uncovered_points(rect, [0.0 + 2j, 0.0 + 8j], [3.0, 3.0])  # gap near Im = 5


def test_reuse_and_compression_of_a_reduced_model(example, reduced):
    model = example["coulomb"]
    wider = model.reduced({"Omega": [120.0], "mu": [0.5]}, reuse=reduced)
    assert len(wider.basis.points) == len(reduced.basis.points) + 1
    assert wider.basis.vectors > reduced.basis.vectors and wider.d >= reduced.d
    X, Y = np.meshgrid(np.linspace(30, 90, 3), np.linspace(0.0, 1.0, 3), indexing="ij")
    points = {"Omega": X.reshape(-1), "mu": Y.reshape(-1)}
    small = reduced.compressed(points, tol=1e-6)
    assert small.d < reduced.d and small.basis.first_level["dimension"] == reduced.d
    # at its own points the compressed model keeps the region eigenvalues of the first level
    for a, b in zip(reduced.eigenvalues(points), small.eigenvalues(points)):
        assert a.size == b.size and np.abs(a - b).max() / np.abs(a).max() < 1e-7
    c = compare(small, model.evaluator(), {"Omega": [45.0], "mu": [0.7]})[0]
    assert c["error"] < 1e-5 and c["stable_full"] == c["stable_reduced"]


def test_compression_pod_in_the_basis_equals_the_pod_in_full_coordinates(example, reduced):
    """The second-level POD in the first basis' coordinates (an SVD of d rows) gives the
    basis of the previous POD of the n-row vectors (kept as the reference): the same
    singular values, the same dimension, the same span, the same eigenvalues."""
    X, Y = np.meshgrid(np.linspace(30, 90, 3), np.linspace(0.0, 1.0, 3), indexing="ij")
    points = {"Omega": X.reshape(-1), "mu": Y.reshape(-1)}
    now, ref = (reduced.compressed(points, tol=1e-6, reference=r) for r in (False, True))
    assert now.d == ref.d and now.basis.vectors == ref.basis.vectors
    k = min(now.basis.singular_values.size, 40)
    sigma, sigma_ref = now.basis.singular_values[:k], ref.basis.singular_values[:k]
    assert np.allclose(sigma, sigma_ref, rtol=1e-10, atol=1e-12 * sigma_ref[0])
    assert now.basis.error_estimate == pytest.approx(ref.basis.error_estimate, rel=1e-8)
    w = reduced.basis.weights if reduced.basis.weights is not None else 1.0
    Q, Q_ref = (np.linalg.qr(r.basis.V / np.reshape(w, (-1, 1)))[0] for r in (now, ref))
    assert np.linalg.svd(Q.T @ Q_ref, compute_uv=False).min() > 1 - 1e-9  # one subspace
    sets = {"Omega": [37.0, 55.0, 83.0], "mu": [0.15, 0.45, 0.85]}
    for a, b in zip(now.eigenvalues(sets), ref.eigenvalues(sets)):
        assert a.size == b.size and np.abs(a - b).max() / np.abs(b).max() < 1e-11


def test_written_model_files_name_the_shipped_law_by_name(tmp_path):
    """No absolute install path in written model files (they load after the install moves)."""
    from modelgen import paths
    from modelgen.fe import m0
    from modelgen.fe.example import write_example

    files = write_example(tmp_path / "ex", n_disc=6, n_pad=2)
    m0_model = m0.write_model(tmp_path / "matrices", tmp_path / "m0")
    for path in (files["coulomb"], files["ostermeyer"], m0_model):
        text = path.read_text()
        assert str(paths.models_dir()) not in text and "site-packages" not in text
    assert 'friction = "coulomb.toml"' in m0_model.read_text()
    assert 'friction = "ostermeyer.toml"' in files["ostermeyer"].read_text()
    assert modelgen.load_model(files["ostermeyer"]).law.name == "ostermeyer"
    mech = (tmp_path / "m0" / "m0_mechanics.toml").read_text()
    assert 'D = "D1 - DR + (mu/mu_ref)*(Omega_ref/Omega)*DR' in mech and "sensitivity = { mu_ref = [0.3, 0.5] }" in mech
