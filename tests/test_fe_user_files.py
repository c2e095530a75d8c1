"""Matrix models written from the docs alone, with generated matrices: a user's own
parameter names, a law without states coupled through a `[contact]` velocity, the shipped
Coulomb law named by its file name, checked against dense solves built here."""

from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.linalg
import scipy.sparse as sp

import modelgen
from modelgen.fe.cea import CEAOptions, solve_region

N_NODES = 6                    # a chain of nodes with a tangential and a normal displacement
REGION = (-500.0, 500.0, 1.0, 1e5)


def _chain(n: int, k: float) -> np.ndarray:
    K = np.zeros((n, n))
    for i in range(n - 1):
        K[i:i + 2, i:i + 2] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
    return K + 0.2 * k * np.eye(n)


def structure(seed: int = 0) -> dict[str, np.ndarray]:
    """Mass, stiffness, a circulatory friction stiffness, a gyroscopic matrix and the
    contact row/column of a small strip (2 * N_NODES DOF)."""
    rng = np.random.default_rng(seed)
    n = 2 * N_NODES
    M = np.diag(0.01 * (1.0 + 0.3 * rng.random(n)))
    K = np.zeros((n, n))
    K[:N_NODES, :N_NODES] = _chain(N_NODES, 4e5)
    K[N_NODES:, N_NODES:] = _chain(N_NODES, 1e5)
    KR = np.zeros((n, n))
    KR[np.arange(N_NODES), N_NODES + np.arange(N_NODES)] = -1e5      # mu * normal force on the tangential DOF
    G = np.zeros((n, n))
    G[np.arange(N_NODES), N_NODES + np.arange(N_NODES)] = 0.01
    G -= G.T
    t = np.r_[np.ones(N_NODES), np.zeros(N_NODES)] / N_NODES           # friction force per unit coefficient / F_n
    s = -t * 1.0                                                        # sliding speed perturbation: -mean(u_dot)
    return dict(M=M, K=K, KR=KR, G=G, t=t, s=s)


MECHANICS = """
[mechanics]
name = "strip"
kind = "matrices"

[parameters]
speed = { default = 50.0, unit = "rad/s", description = "disc speed" }
kappa = { default = 0.5, unit = "-", description = "coefficient KR was built with" }
radius = { default = 0.1, unit = "m", description = "friction radius" }
preload = { default = 300.0, unit = "N", description = "normal force" }

[friction]
coefficient = "mu"
force = "preload*t"

[matrices]
Mm = "struct.npz:Mm"
Ks = "struct.npz:Ks"
KR = "fric.npz"
G = "struct.npz:G"
t = "t.npy"
s = "s.npy"

[assembly]
M = "Mm"
D = "2*Mm + speed*G"
K = "Ks + (mu/kappa)*KR"

[contact.v_r]
value = "speed*radius"
velocity = "s"
"""

FALLING = """
[law]
name = "falling"
inputs = ["v_r"]
coefficient = "f_kin + (f_stat - f_kin)/(1 + v_r/v_c)"

[parameters]
f_stat = { default = 0.6, unit = "-", description = "coefficient at rest" }
f_kin = { default = 0.3, unit = "-", description = "coefficient at high speed" }
v_c = { default = 2.0, unit = "m/s", description = "characteristic speed" }

[measured]
coefficient = "mu"
v_r = "velocity"

[similarity]
quantity = "v_r"

[similarity.exponents]
f_stat = {}
f_kin = {}
v_c = { quantity = 1 }
"""


def write_model(folder: Path, friction: str, data: dict) -> Path:
    """The strip's files in ``folder``; the composed file names the law as ``friction``."""
    np.savez(folder / "struct.npz", Mm=data["M"], Ks=data["K"], G=data["G"])
    sp.save_npz(folder / "fric.npz", sp.csr_matrix(0.5 * data["KR"]))
    np.save(folder / "t.npy", data["t"])
    np.save(folder / "s.npy", data["s"])
    (folder / "strip.toml").write_text(MECHANICS)
    (folder / "falling.toml").write_text(FALLING)
    path = folder / "strip_model.toml"
    path.write_text(f'[model]\nname = "strip_model"\nmechanics = "strip.toml"\nfriction = "{friction}"\n')
    return path


def dense_region_eigenvalues(M, D, K, region=REGION) -> np.ndarray:
    """Eigenvalues of the companion linearisation in ``region``, by dense QZ."""
    n = M.shape[0]
    Z, eye = np.zeros((n, n)), np.eye(n)
    ev = scipy.linalg.eig(np.block([[Z, eye], [-K, -D]]), np.block([[eye, Z], [Z, M]]), right=False)
    ev = ev[np.isfinite(ev)]
    re_lo, re_hi, im_lo, im_hi = region
    return ev[(ev.real > re_lo) & (ev.real < re_hi) & (ev.imag > im_lo) & (ev.imag < im_hi)]


def assert_same_eigenvalues(found, expected, rtol=1e-8):
    found, expected = np.asarray(found), np.asarray(expected)
    assert len(found) == len(expected) > 0
    for z in expected:
        assert np.min(np.abs(found - z)) <= rtol * abs(z)


@pytest.mark.parametrize("dense_below", [400, 0])        # dense QZ and shift-invert Arnoldi
def test_a_law_without_states_couples_through_the_contact_velocity(tmp_path, dense_below):
    data = structure()
    model = modelgen.load_model(write_model(tmp_path, "falling.toml", data))
    evaluator = model.evaluator(backend="sparse", options=CEAOptions(dense_below=dense_below))
    sets = {"speed": [20.0, 60.0], "f_stat": [0.6, 0.8]}
    found = evaluator.eigenvalues(sets, region=REGION)
    for i, (speed, f_stat) in enumerate(zip(sets["speed"], sets["f_stat"])):
        f_kin, v_c, v_r = 0.3, 2.0, speed * 0.1
        mu0 = f_kin + (f_stat - f_kin) / (1 + v_r / v_c)
        slope = -(f_stat - f_kin) / v_c / (1 + v_r / v_c) ** 2             # d mu / d v_r
        D = 2 * data["M"] + speed * data["G"] - slope * np.outer(300.0 * data["t"], data["s"])
        K = data["K"] + mu0 * data["KR"]
        assert_same_eigenvalues(found[i], dense_region_eigenvalues(data["M"], D, K))
    # the falling characteristic is a negative damping: the same coefficient held constant
    # (f_stat = f_kin = mu0) has one unstable mode less
    frozen = evaluator.eigenvalues({"speed": 60.0, "f_stat": 0.425, "f_kin": 0.425}, region=REGION)[0]
    assert np.sum(np.real(found[1]) > 0) == np.sum(np.real(frozen) > 0) + 1


def test_the_shipped_coulomb_law_is_found_by_its_file_name(tmp_path):
    data = structure()
    model = modelgen.load_model(write_model(tmp_path, "coulomb.toml", data))
    assert list(model.parameters) == ["speed", "kappa", "radius", "preload", "mu"]
    found = model.evaluator(backend="sparse").eigenvalues({"mu": 0.4, "speed": 30.0}, region=REGION)[0]
    K = data["K"] + 0.4 * data["KR"]
    assert_same_eigenvalues(found, dense_region_eigenvalues(data["M"], 2 * data["M"] + 30.0 * data["G"], K))


def test_a_law_file_beside_the_model_takes_precedence_over_the_shipped_one(tmp_path):
    path = write_model(tmp_path, "coulomb.toml", structure())
    (tmp_path / "coulomb.toml").write_text(
        '[law]\nname = "coulomb"\ninputs = []\ncoefficient = "mu"\n\n'
        '[parameters]\nmu = { default = 0.123, unit = "-", description = "own coefficient" }\n')
    assert modelgen.load_model(path).parameters["mu"] == 0.123


def test_a_law_file_neither_beside_nor_shipped_names_both(tmp_path):
    path = write_model(tmp_path, "colomb.toml", structure())
    with pytest.raises(modelgen.errors.ModelFileError) as info:
        modelgen.load_model(path)
    message = str(info.value)
    assert "strip_model.toml" in message and "model.friction" in message
    assert "not found beside the model file" in message and "coulomb.toml" in message


def test_arnoldi_runs_on_a_linearisation_barely_larger_than_the_shifts_eigenvalues():
    """ARPACK needs k + 1 < ncv <= size: a 13-DOF problem (26 rows, k = 24) and a re-solve
    with twice k above a user's Krylov size are solved, not refused by ARPACK."""
    rng = np.random.default_rng(1)
    for n, options in ((13, CEAOptions(dense_below=0)),
                       (40, CEAOptions(dense_below=0, per_shift=4, krylov=8, max_per_shift=64))):
        K = sp.diags(1e4 * (1 + rng.random(n))) + sp.diags(-2e3 * np.ones(n - 1), 1)
        K = (K + K.T).tocsr()
        M, D = sp.eye(n, format="csr"), 0.1 * sp.eye(n, format="csr")
        result = solve_region(M, D, K, (-10.0, 10.0, 0.0, 1e3), options)
        assert result.complete
        assert_same_eigenvalues(result.eigenvalues, dense_region_eigenvalues(M.toarray(), D.toarray(), K.toarray()))


def test_every_promised_matrix_format_reads_the_same_values(tmp_path):
    """.mat dense and sparse, Matrix Market general/symmetric in coordinate and array
    layout and the integer field, NumPy archives of both kinds and .npy."""
    from modelgen.fe.matrices import read_matrix

    rng = np.random.default_rng(2)
    A = sp.random(7, 7, density=0.4, random_state=3, format="csr") * 10
    S = (A + A.T).toarray()
    Z = np.round(S).astype(np.int64)
    scipy.io.savemat(tmp_path / "m.mat", {"dense": S, "sparse": sp.csc_matrix(S), "row": rng.random(7)})
    scipy.io.mmwrite(tmp_path / "sym.mtx", sp.coo_matrix(S), symmetry="symmetric")
    scipy.io.mmwrite(tmp_path / "symarray.mtx", S, symmetry="symmetric")
    scipy.io.mmwrite(tmp_path / "general.mtx", A.toarray())
    scipy.io.mmwrite(tmp_path / "int.mtx", sp.coo_matrix(Z), field="integer")
    np.savez(tmp_path / "arrays.npz", S=S)
    sp.save_npz(tmp_path / "sparse.npz", sp.csr_matrix(S))
    np.save(tmp_path / "S.npy", S)
    for reference, expected in (("m.mat:dense", S), ("m.mat:sparse", S), ("sym.mtx", S), ("symarray.mtx", S),
                                ("general.mtx", A.toarray()), ("int.mtx", Z), ("arrays.npz:S", S),
                                ("sparse.npz", S), ("S.npy", S)):
        read = read_matrix(reference, tmp_path, source="x.toml", key="matrices.X")
        np.testing.assert_allclose(read.toarray(), expected, rtol=1e-15, atol=0, err_msg=reference)
    assert read_matrix("m.mat:row", tmp_path, source="x.toml", key="matrices.r").shape == (1, 7)


def test_a_pattern_matrix_market_file_or_a_folder_is_refused_in_one_line(tmp_path):
    from modelgen.fe.matrices import read_matrix

    (tmp_path / "p.mtx").write_text("%%MatrixMarket matrix coordinate pattern general\n3 3 2\n1 1\n2 3\n")
    with pytest.raises(modelgen.errors.ModelFileError, match="key 'matrices.P': 'p.mtx' is a pattern Matrix Market"):
        read_matrix("p.mtx", tmp_path, source="x.toml", key="matrices.P")
    (tmp_path / "folder.mtx").mkdir()
    with pytest.raises(modelgen.errors.ModelFileError, match="'folder.mtx' is not a regular file"):
        read_matrix("folder.mtx", tmp_path, source="x.toml", key="matrices.P")


def test_the_terms_the_coefficient_enters_are_shown_with_definitions_written_out(tmp_path):
    from modelgen.fe.study import coefficient_terms

    path = write_model(tmp_path, "coulomb.toml", structure())
    mechanics = (tmp_path / "strip.toml").read_text()
    mechanics = mechanics.replace('K = "Ks + (mu/kappa)*KR"', 'K = "Ks + half*KR"').replace(
        "[friction]", '[definitions]\nratio = "mu/kappa"\nhalf = "ratio/2"\n\n[friction]')
    (tmp_path / "strip.toml").write_text(mechanics)
    assert coefficient_terms(modelgen.load_model(path).spec.mechanics) == ["K: (mu/(2*kappa))*KR"]


@pytest.mark.parametrize("value", ["abc", 1j, [0.3, "x"], {"a": 1}])
def test_a_parameter_value_that_is_not_a_real_number_is_a_user_error(tmp_path, value):
    model = modelgen.load_model(write_model(tmp_path, "coulomb.toml", structure()))
    with pytest.raises(modelgen.errors.UserError, match="parameter 'mu' must be a real number"):
        model.evaluator(backend="sparse").max_real({"mu": value})


@pytest.mark.parametrize("tol", [-1e-3, 1.0, float("nan"), "1e-5", True])
def test_a_reduction_tolerance_outside_0_1_is_refused_before_any_solve(tmp_path, tol, monkeypatch):
    from modelgen.fe import evaluator as fe_evaluator

    model = modelgen.load_model(write_model(tmp_path, "coulomb.toml", structure()))
    monkeypatch.setattr(fe_evaluator.SparseEvaluator, "solve_sets",
                        lambda *a, **k: pytest.fail("a full solve ran before the tolerance was checked"))
    with pytest.raises(modelgen.errors.UserError, match="truncation tolerance"):
        model.reduced(snapshots={"mu": [0.3, 0.5]}, tol=tol)


@pytest.mark.slow
def test_a_study_whose_every_set_violates_a_validity_condition_names_that_condition(tmp_path, capsys):
    from modelgen.cli import main

    path = write_model(tmp_path, "coulomb.toml", structure())
    with open(tmp_path / "strip.toml", "a") as mechanics:
        mechanics.write('\n[analysis]\nregion = [-500.0, 500.0, 1.0, 1e5]\n\n'
                        '[[validity]]\ncondition = "speed > 0"\nreason = "disc at rest"\n')
    options = ["--out", str(tmp_path / "out"), "--quiet", "--bootstrap", "10", "--identification-draws", "0",
               "--no-sweeps", "--fe-map", "0"]
    # refused before any work: no coefficient of friction in [0, 2] makes the set valid
    status = main(["run", "--models", str(path), "--set", "speed=-1", *options])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.count("\n") == 0
    assert "strip.toml" in err and "at speed=-1 the mechanics' validity fails for every coefficient" in err
    assert "(disc at rest)" in err
    # valid for some coefficients, not for any the applications measured: found per application
    with open(tmp_path / "strip.toml", "a") as mechanics:
        mechanics.write('\n[[validity]]\ncondition = "mu > 1.5"\nreason = "coefficient at most 1.5"\n')
    status = main(["run", "--models", str(path), *options])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.count("\n") == 0
    assert "strip_model: no usable application out of" in err and "(reasons: coefficient at most N ×461)" in err


def test_a_model_file_changed_on_disk_is_read_again_by_the_workspace(tmp_path):
    import os

    from modelgen.workspace import Workspace, in_worker

    path = write_model(tmp_path, "coulomb.toml", structure())
    workspace = Workspace((str(path),))
    first = workspace.model(path)
    assert workspace.model(path) is first and workspace.model(str(path)) is first
    sparse = workspace.evaluator(first, "sparse")
    assert workspace.evaluator(path, "sparse") is sparse
    mechanics = tmp_path / "strip.toml"
    status = mechanics.stat()
    os.utime(mechanics, ns=(status.st_atime_ns, status.st_mtime_ns + 10**9))     # touched, same content
    assert workspace.model(path) is first and workspace.evaluator(path, "sparse") is sparse
    mechanics.write_text(mechanics.read_text().replace('preload = { default = 300.0', 'preload = { default = 310.0'))
    again = workspace.model(path)
    assert again is not first and again.parameters["preload"] == 310.0 and first.parameters["preload"] == 300.0
    assert workspace.model("strip_model") is again                       # the name follows the new reading
    assert workspace.evaluator(again, "sparse") is not sparse            # built again for the new content
    assert in_worker(workspace.description) is workspace                 # a task in this process: the same one
    assert again.loader(str(path)) is again                              # a matrix model's tasks read through it
    values = dict(np.load(tmp_path / "struct.npz"))
    np.savez(tmp_path / "struct.npz", **{**values, "Ks": 2.0 * values["Ks"]})   # a matrix file changes
    third = workspace.model(path)
    assert third is not again
    region = (-500.0, 500.0, 1.0, 1e5)
    stiff = workspace.evaluator(third, "sparse").max_real({"mu": [0.1]}, region)
    soft = again.evaluator("sparse").max_real({"mu": [0.1]}, region)
    assert np.isfinite(stiff).all() and np.isfinite(soft).all() and not np.allclose(stiff, soft)
