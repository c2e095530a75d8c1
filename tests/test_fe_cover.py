"""The region CEA's completeness and its verdicts, against dense QZ computed here.

* NLEVP's ``disk_brake100`` (tests/data/disk_brake100, BSD-3) read through a matrix model
  file: the sparse path (forced) and an independent dense QZ of the companion pencil give
  the same eigenvalues in the region, or the sparse path says INCOMPLETE;
* the example brakes: every region eigenvalue of the dense QZ is found by the sparse path;
* a congruence scaling of the DOFs (units) changes neither the eigenvalues nor their count;
* a static divergence (a real eigenvalue > 0) is found, named and makes the set unstable;
* marginal modes, a shift at an eigenvalue, a double eigenvalue, ``cea --format``.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

import modelgen
import modelgen.paths  # noqa: F401  (modelgen.paths.models_dir below)
from modelgen.cli import main
from modelgen.fe import cea
from modelgen.fe.cea import CEAOptions, in_region, solve_region
from modelgen.fe.example import matrices, write_example
from modelgen.fe.stability import classify, decisive_max_real, verdict

DATA = Path(__file__).parent / "data" / "disk_brake100"
SPARSE = CEAOptions(dense_below=0)


def qz_region(M, D, K, region) -> np.ndarray:
    """Every eigenvalue of the QEP in ``region`` by scipy's QZ of the first companion pencil."""
    M, D, K = (X.toarray() if sp.issparse(X) else np.asarray(X) for X in (M, D, K))
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    lam = scipy.linalg.eigvals(A, B)
    lam = lam[np.isfinite(lam)]
    return lam[in_region(lam, region)]


def discrepancy(found: np.ndarray, reference: np.ndarray) -> float:
    """Largest distance from a reference eigenvalue to the nearest found one, relative to
    max(|lambda|, 1 1/s); inf when the counts differ.

    An eigenvalue much smaller than the matrices' scale (here |lambda| ~ 1e-3 1/s beside
    1.4e4 1/s) has only absolute accuracy, about eps times that scale over the eigenvalue
    gap; relative to itself it differs between CPUs in the eighth digit (1.3e-8 on one,
    below 1e-8 on another). Below 1 1/s the bar is therefore absolute: 1e-8 1/s, far below
    any growth rate a verdict could depend on."""
    if found.size != reference.size:
        return np.inf
    if not reference.size:
        return 0.0
    floor = 1.0
    gaps = np.abs(reference[:, None] - found[None, :]).min(axis=1) / np.maximum(np.abs(reference), floor)
    back = np.abs(found[:, None] - reference[None, :]).min(axis=1) / np.maximum(np.abs(found), floor)
    return float(max(gaps.max(), back.max()))


@pytest.fixture(scope="module")
def disk_brake(tmp_path_factory):
    folder = tmp_path_factory.mktemp("disk_brake100")
    for path in DATA.iterdir():
        shutil.copy(path, folder / path.name)
    model = folder / "disk_brake100_coulomb.toml"
    model.write_text(model.read_text().replace("../../../modelgen/models/coulomb.toml",
                                               (modelgen.paths.models_dir() / "coulomb.toml").as_posix()))
    return modelgen.load_model(model)


@pytest.mark.parametrize("omega", [2 * np.pi, 4 * np.pi, 8 * np.pi])
def test_disk_brake100_sparse_equals_dense_qz(disk_brake, omega):
    region = (-50.0, 1.0, -5.0, 5.0)
    ev = disk_brake.evaluator(options=SPARSE)
    result = ev.solve({"omega": omega}, region)[0]
    M, D, K = (X[0] for X in ev.matrices({"omega": omega}))
    reference = qz_region(M, D, K, region)
    assert reference.size == 192 and np.sum(reference.imag == 0) > 30       # many real, heavily damped ones
    assert result.method == "arnoldi"
    # sound: complete means nothing is missing (earlier: 8-11 missing while "complete")
    assert result.complete and discrepancy(result.eigenvalues, reference) <= 1e-8


def test_disk_brake100_wide_region_complete_or_incomplete(disk_brake):
    """A region holding all 200 eigenvalues (down to -1.4e4 1/s): complete and equal, or INCOMPLETE."""
    region = (-2e4, 1.0, -5.0, 5.0)
    ev = disk_brake.evaluator(options=SPARSE)
    result = ev.solve({"omega": 4 * np.pi}, region)[0]
    reference = qz_region(*(X[0] for X in ev.matrices({"omega": 4 * np.pi})), region)
    assert reference.size == 200
    if result.complete:
        assert result.eigenvalues.size == 200 and discrepancy(result.eigenvalues, reference) <= 1e-8


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    return write_example(tmp_path_factory.mktemp("example"))


@pytest.mark.parametrize("law, params", [("coulomb", {"mu": 0.3}), ("coulomb", {"mu": 0.5, "kappa_R": 1.5}),
                                         ("ostermeyer", {"kappa_R": 1.5})])
def test_example_every_dense_eigenvalue_found(example, law, params):
    """The pad-on-strip example, Coulomb and Ostermeyer (bordered by the law's rows)."""
    model = modelgen.load_model(example[law])
    ev = model.evaluator(options=SPARSE)
    result = ev.solve(params)[0]
    reference = qz_region(*(X[0] for X in ev.matrices(params)), model.region)
    assert result.complete and discrepancy(result.eigenvalues, reference) <= 1e-8


def scaled(M, D, K, s):
    S = sp.diags(s)
    return tuple(S @ sp.csr_matrix(X) @ S for X in (M, D, K))


@pytest.mark.parametrize("options", [SPARSE, CEAOptions()], ids=["sparse", "dense"])
def test_congruence_scaling_leaves_eigenvalues_and_count(options):
    """Pad DOFs in mm (1e-3), disc DOFs scaled by 1e3, and random scales 10^-3...10^3."""
    m = matrices(10, 5)
    n = m["M"].shape[0]
    M = m["M"]
    D = 2 * M + 2e-6 * m["K0"] + 60 * m["DG"]
    K = m["K0"] + 2.0 * 0.5 * m["KR"] + 3600 * m["KG"]       # flutter (kappa_R mu = 1)
    region = (-300.0, 300.0, 0.0, 5000.0)
    base = solve_region(M, D, K, region, options)
    reference = qz_region(M, D, K, region)
    assert base.eigenvalues.real.max() > 0 and discrepancy(base.eigenvalues, reference) <= 1e-8
    rng = np.random.default_rng(3)
    pad = np.arange(20, n)
    for s in (np.where(np.isin(np.arange(n), pad), 1e-3, 1e3), np.where(np.isin(np.arange(n), pad), 200.0, 1.0),
              10.0 ** rng.uniform(-3, 3, n)):
        other = solve_region(*scaled(M, D, K, s), region, options)
        assert other.eigenvalues.size == base.eigenvalues.size
        assert discrepancy(other.eigenvalues, base.eigenvalues) <= 1e-8
        assert np.all(other.residuals < 1e-11)                 # the same acceptance, at round-off
        assert verdict(other.eigenvalues, other.tolerances) == verdict(base.eigenvalues, base.tolerances) == "flutter"


def divergent_model(folder) -> Path:
    """The example with 15 nodes (10 disc, 5 pad) and a negative pad stiffness k_pad on the
    pad's normal DOFs: one real eigenvalue near +118 1/s (a static divergence)."""
    files = write_example(folder, n_disc=10, n_pad=5)
    n = 30
    KP = np.zeros(n)
    KP[2 * (10 + np.arange(5)) + 1] = 1.0
    sp.save_npz(folder / "KP.npz", sp.diags(KP).tocsr())
    mech = files["mechanics"]
    text = mech.read_text()
    text = text.replace('kappa_R = {', 'k_pad = { default = -2.237e6, unit = "N/m", description = "pad support" }\n'
                                     'kappa_R = {')
    text = text.replace('KR = "KR.npz"', 'KR = "KR.npz"\nKP = "KP.npz"')
    text = text.replace('K = "K0 + kappa_R*mu*KR', 'K = "K0 + k_pad*KP + kappa_R*mu*KR')
    mech.write_text(text)
    return files["coulomb"]


@pytest.fixture(scope="module")
def divergent(tmp_path_factory):
    return divergent_model(tmp_path_factory.mktemp("divergent"))


def test_static_divergence_found_and_named(divergent, capsys):
    model = modelgen.load_model(divergent)
    for options in (SPARSE, CEAOptions()):
        ev = model.evaluator(options=options)
        result = ev.solve({})[0]
        reference = qz_region(*(X[0] for X in ev.matrices({})), model.region)
        real = reference[(reference.imag == 0) & (reference.real > 0)]
        assert real.size == 1 and 100 < real[0].real < 200
        assert result.complete and discrepancy(result.eigenvalues, reference) <= 1e-8
        assert verdict(result.eigenvalues, result.tolerances) == "divergence"
    assert main(["cea", str(divergent), "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["verdict"] == "divergence" and out["counts"]["divergence"] == 1
    top = out["eigenvalues"][0]
    assert top["verdict"] == "divergence" and top["im"] == 0.0 and top["re"] == float(real[0].real) or \
        abs(top["re"] - real[0].real) <= 1e-8 * abs(real[0].real)
    assert main(["cea", str(divergent)]) == 0
    assert "verdict: divergence" in capsys.readouterr().out


@pytest.mark.parametrize("solver", ["full", "reduced"])
def test_study_of_a_divergent_brake_is_never_stable(divergent, solver):
    from modelgen.fe.study import FEStability, FEStudyOptions
    from modelgen.uq import cdf

    model = modelgen.load_model(divergent)
    step = FEStability(model, FEStudyOptions(solver=solver, map_points=0, checks=1, levels=2, compress=0))
    mu = np.linspace(0.2, 0.5, 8)
    apps = np.arange(8)
    values = step.max_real({"mu": mu}, apps, np.ones(8, dtype=bool))
    assert np.all(values > 100) and cdf.p_stable(values) == 0.0
    summary = step.summary()
    assert summary["verdicts"]["divergence"] + summary["verdicts"]["divergence and flutter"] == 8
    kinds = [m["kind"] for m in summary["unstable_modes"]]
    assert "divergence" in kinds
    mode = summary["unstable_modes"][kinds.index("divergence")]
    assert mode["frequency_hz"]["max"] == 0.0 and mode["applications"] == 8


def test_marginal_modes_are_counted_apart_never_unstable():
    lam = np.array([1e-5 + 5000j, -2.0 + 100j, 3.0 + 0j])
    tol = np.array([1e-3, 1e-9, 1e-9])
    assert list(classify(lam, tol)) == ["marginal", "stable", "divergence"]
    assert verdict(lam[:2], tol[:2]) == "marginal" and verdict(lam[1:2], tol[1:2]) == "stable"
    assert decisive_max_real(lam[:2], tol[:2]) == -1e-3 and decisive_max_real(lam, tol) == 3.0
    assert verdict(np.array([0.5 + 10j, 3.0]), 0.0) == "divergence and flutter"


def test_shift_exactly_at_an_eigenvalue_is_moved():
    """P(σ) exactly singular at σ = 2 (an eigenvalue of M = I, D = 0, K = -diag(j²))."""
    n = 40
    M, D, K = sp.identity(n, format="csr"), sp.csr_matrix((n, n)), sp.diags(-np.arange(1.0, n + 1) ** 2).tocsr()
    pencil = cea._Pencil(M, D, K)
    shift = cea._shift_solve(pencil, 2.0 + 0j, 6, CEAOptions())
    assert shift.sigma != 2.0 and np.min(np.abs(shift.lam - 2.0)) < 1e-10
    result = solve_region(M, D, K, (0.5, 10.5, -1.0, 1.0), SPARSE)
    found = np.sort(result.eigenvalues.real)    # those right of Re = 10.5 the shifts found are reported too
    np.testing.assert_allclose(found[found < 10.5], np.arange(1.0, 11.0), rtol=1e-12)
    np.testing.assert_allclose(found[found > 10.5], np.arange(11.0, 11.0 + (found > 10.5).sum()), rtol=1e-12)
    assert result.complete and np.all(result.eigenvalues.imag == 0)


def test_a_double_eigenvalue_keeps_both_copies():
    """Two identical uncoupled oscillators: each eigenvalue twice, with independent vectors."""
    k = np.repeat(np.arange(1.0, 121.0) ** 2, 2)
    n = k.size
    M, D, K = sp.identity(n, format="csr"), 0.01 * sp.identity(n, format="csr"), sp.diags(k).tocsr()
    region = (-1.0, 1.0, 0.0, 30.5)
    result = solve_region(M, D, K, region, SPARSE)
    reference = qz_region(M, D, K, region)
    assert reference.size == 60 and result.complete and discrepancy(result.eigenvalues, reference) <= 1e-8


def test_cea_csv_and_json_carry_full_precision(divergent, capsys):
    model = modelgen.load_model(divergent)
    exact = model.evaluator().solve({"mu": 0.45})[0]
    assert main(["cea", str(divergent), "--set", "mu=0.45", "--format", "csv"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == "re,im,frequency_hz,damping_ratio,backward_error,tolerance,verdict"
    rows = [line.split(",") for line in lines[1:]]
    assert len(rows) == exact.eigenvalues.size
    assert [complex(float(r[0]), float(r[1])) for r in rows] == list(exact.eigenvalues)   # bit for bit
    assert main(["cea", str(divergent), "--set", "mu=0.45", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [complex(e["re"], e["im"]) for e in out["eigenvalues"]] == list(exact.eigenvalues)
    assert main(["cea", str(divergent), "--format", "xml"]) == 2


def test_a_region_beyond_any_cover_is_one_line():
    from modelgen.errors import UserError

    m = matrices(100, 10)
    M, D, K = m["M"], 2 * m["M"] + 2e-6 * m["K0"], m["K0"]
    with pytest.raises(UserError, match="region .* cannot be covered"):
        solve_region(M, D, K, (-1e300, 1e300, 0.0, 1e300), SPARSE)


def _in_units(folder, factor) -> dict:
    """The 15-node example with its pad DOFs in other units: x_pad -> factor * x_pad in the files
    (M, K, D terms T·A·T, the contact row n T, the force column T t)."""
    import scipy.io

    files = write_example(folder, n_disc=10, n_pad=5)
    T = np.ones(30)
    T[20:] = factor
    St = sp.diags(T)
    mats = scipy.io.loadmat(folder / "structure.mat")
    scipy.io.savemat(folder / "structure.mat", {k: (St @ sp.csc_matrix(mats[k]) @ St).tocsc()
                                                for k in ("M", "K0", "DG", "KG")})
    sp.save_npz(folder / "KR.npz", (St @ sp.load_npz(folder / "KR.npz") @ St).tocsr())
    for name, shape in (("n", (1, -1)), ("t", (-1, 1))):
        v = scipy.io.mmread(str(folder / f"{name}.mtx"))
        v = np.asarray(v.todense() if sp.issparse(v) else v).reshape(-1)
        scipy.io.mmwrite(str(folder / f"{name}.mtx"), (v * T).reshape(shape))
    return files


def test_units_of_the_dofs_change_neither_cea_nor_the_reduced_study(tmp_path):
    """Through model files: the pad in mm (1e-3) or scaled by 200; the full solve and the
    study's reduced model (its POD is taken in the equilibrated coordinates) give the same numbers."""
    from modelgen.fe.study import FEStability, FEStudyOptions

    out = []
    for k, factor in enumerate((1.0, 1e-3, 200.0)):
        model = modelgen.load_model(_in_units(tmp_path / str(k), factor)["coulomb"])
        full = model.evaluator().solve({"kappa_R": 2.0})[0]
        step = FEStability(model, FEStudyOptions(solver="reduced", map_points=0, checks=1, levels=2, compress=0,
                                                 values={"kappa_R": 2.0}))
        out.append((full.eigenvalues, step.max_real({"mu": np.linspace(0.2, 0.6, 8)}, np.arange(8))))
    (lam, values), others = out[0], out[1:]
    assert values.max() > 0 and values.min() > 0     # flutter at every set (kappa_R mu >= 0.4)
    for other_lam, other_values in others:
        assert discrepancy(other_lam, lam) <= 1e-8
        np.testing.assert_allclose(other_values, values, rtol=1e-8)


def test_an_unconnected_dof_is_named_in_one_line():
    from modelgen.errors import UserError

    m = matrices(10, 5)
    keep = sp.diags(np.where(np.arange(30) == 3, 0.0, 1.0))
    M, D, K = (keep @ X @ keep for X in (m["M"], 2 * m["M"] + 2e-6 * m["K0"], m["K0"]))
    for options in (SPARSE, CEAOptions()):
        with pytest.raises(UserError, match="DOF 3 .*no mass, damping or stiffness"):
            solve_region(M, D, K, (-300.0, 300.0, 0.0, 5000.0), options)


def test_rounds_of_shifts_find_the_same_eigenvalues_wherever_they_run(example):
    """``batch`` shifts per round: complete and equal to QZ; in this process and in two
    worker processes bitwise the same (the executor decides where, not what)."""
    from modelgen.runtime.executor import make_executor

    model = modelgen.load_model(example["coulomb"])
    params = {"mu": 0.3}
    reference = qz_region(*(X[0] for X in model.evaluator(options=SPARSE).matrices(params)), model.region)
    one = model.evaluator(options=CEAOptions(dense_below=0, per_shift=8)).solve(params)[0]
    rounds = CEAOptions(dense_below=0, per_shift=8, batch=3)
    here = model.evaluator(options=rounds).solve(params)[0]
    with make_executor(2) as executor:
        there = model.evaluator(options=rounds).solve(params, executor=executor)[0]
    for result in (one, here, there):
        assert result.complete and discrepancy(result.eigenvalues, reference) <= 1e-8
    assert len(here.shifts) > 3 and np.array_equal(here.eigenvalues, there.eigenvalues)
    assert np.array_equal(here.shifts, there.shifts)


def test_band_shifts_take_k_from_the_density_found():
    """A band of half-width 10 with eigenvalues every 0.5 along Im: ~2 per unit, so a disc of
    1.5 half-widths (radius 15) needs about 1.25 * 2 * 30 = 75 eigenvalues."""
    from modelgen.fe.cea import _band_k, _Shift, krylov_size, line_density

    lam = 0.5j * np.arange(1, 41) + 100j       # 40 eigenvalues, 0.5 apart, around sigma = 110i
    shift = _Shift(110j, 40, lam, np.zeros((1, 40)), np.zeros(40), 10.0, 0, 0)
    inside = lam[np.abs(lam - 110j) < 10.0]
    delta = inside.size / np.ptp(inside.imag)           # 39 eigenvalues over 19 of Im: ~2 per unit
    assert line_density([shift]) == pytest.approx(delta) and 2.0 < delta < 2.1
    k, radius = _band_k([shift], 10.0, CEAOptions())
    assert k == int(np.ceil(1.25 * delta * 2 * 15.0)) and radius == pytest.approx(k / (1.25 * 2 * delta))
    assert _band_k([shift], 1.0, CEAOptions())[0] == 24      # a sparse band keeps per_shift
    assert krylov_size(24) == 49 and krylov_size(60) == 180
