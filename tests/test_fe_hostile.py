"""Matrix models built here from the docs alone, with answers known in closed form.

A flutter pair: ``M = I``, ``D = c I``, ``K = K0 + mu*KR`` with ``K0 = diag(k1, k2)`` and the
circulatory ``KR = [[0, a], [-a, 0]]`` (plus independent oscillators). The stiffness
eigenvalues ``s = a0 ± sqrt(d² - mu² a²)`` (``a0 = (k1+k2)/2``, ``d = (k1-k2)/2``) turn complex
at ``mu = d/a``, and ``λ² + cλ + s = 0`` crosses ``Re λ = 0`` where ``Im s = c sqrt(a0)``:
``mu_c = sqrt(d² + c² a0) / a``. Above it the flutter root is
``λ = (-c + sqrt(c² - 4 s))/2`` with the sign of the square root taking ``Re λ`` up.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

import modelgen
from modelgen.cli import main

K1, K2, A, C = 4.0e6, 3.0e6, 2.0e6, 20.0
MU_C = float(np.sqrt(((K1 - K2) / 2) ** 2 + C ** 2 * (K1 + K2) / 2) / A)


def flutter_root(mu: float) -> complex:
    """The pair's eigenvalue of largest real part in ``Im λ >= 0`` (closed form)."""
    a0, d = (K1 + K2) / 2, (K1 - K2) / 2
    roots = []
    for sign in (1, -1):
        s = a0 + sign * np.sqrt(complex(d * d - mu * mu * A * A))
        for branch in (1, -1):
            roots.append((-C + branch * np.sqrt(C * C - 4 * s)) / 2)
    roots = [r if r.imag >= 0 else np.conj(r) for r in roots]
    return max(roots, key=lambda r: r.real)


MECHANICS = """
[mechanics]
name = "pair"
kind = "matrices"

[parameters]
scale = {{ default = 1.0, unit = "-", description = "unused" }}

[friction]
coefficient = "mu"

[matrices]
M = "M.npy"
K0 = "K0.mtx"
KR = "KR.npz"
D = "D.mat:D"

[assembly]
M = "M"
D = "D"
K = "K0 + mu*KR"

[analysis]
region = {region}
"""

COMPOSED = """
[model]
name = "pair_coulomb"
mechanics = "pair.toml"
friction = "coulomb.toml"

[defaults]
mu = 0.3
"""


def write_pair(folder: Path, n: int, region=(-100.0, 100.0, 0.0, 5000.0), seed: int = 1, chain: float = 1e4) -> Path:
    """The flutter pair in DOFs 0, 1 of ``n`` (the rest a weakly coupled stable chain), in
    four file formats (symmetric Matrix Market triangle, save_npz, .npy, .mat)."""
    rng = np.random.default_rng(seed)
    K0 = sp.lil_matrix((n, n))
    KR = sp.lil_matrix((n, n))
    K0[0, 0], K0[1, 1] = K1, K2
    KR[0, 1], KR[1, 0] = A, -A
    for i in range(2, n):
        K0[i, i] = rng.uniform(1e6, 9e6)
    for i in range(2, n - 1):
        K0[i, i + 1] = K0[i + 1, i] = chain
    folder.mkdir(parents=True, exist_ok=True)
    scipy.io.mmwrite(str(folder / "K0.mtx"), K0.tocoo(), symmetry="symmetric")
    sp.save_npz(folder / "KR.npz", KR.tocsr())
    np.save(folder / "M.npy", np.eye(n))
    scipy.io.savemat(str(folder / "D.mat"), {"D": sp.csc_matrix(C * sp.identity(n))})
    (folder / "pair.toml").write_text(MECHANICS.format(region=list(region)))
    (folder / "pair_coulomb.toml").write_text(COMPOSED)
    return folder / "pair_coulomb.toml"


def dense_band(folder: Path, mu: float, region) -> np.ndarray:
    """Finite eigenvalues of the files' QEP in ``region`` by scipy's QZ of the companion pencil."""
    import scipy.linalg

    M = np.load(folder / "M.npy")
    D = scipy.io.loadmat(str(folder / "D.mat"))["D"].toarray()
    K = scipy.io.mmread(str(folder / "K0.mtx")).toarray() + mu * sp.load_npz(folder / "KR.npz").toarray()
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    alpha, beta = scipy.linalg.eig(A, B, right=False, homogeneous_eigvals=True)
    lam = alpha[np.abs(beta) > 1e-12 * np.abs(alpha)] / beta[np.abs(beta) > 1e-12 * np.abs(alpha)]
    re_lo, re_hi, im_lo, im_hi = region
    return lam[(lam.real > re_lo) & (lam.real < re_hi) & (lam.imag >= im_lo) & (lam.imag <= im_hi)
               & (lam.imag >= 0)]


def cea_json(capsys, path: Path, *args: str) -> tuple[int, dict]:
    status = main(["cea", str(path), "--format", "json", *args])
    return status, json.loads(capsys.readouterr().out)


def test_flutter_onset_matches_closed_form(tmp_path, capsys):
    path = write_pair(tmp_path, 10)
    for mu, expected in ((MU_C * (1 - 1e-3), "stable"), (MU_C * (1 + 1e-3), "flutter")):
        status, out = cea_json(capsys, path, "--set", f"mu={mu!r}")
        assert status == 0 and out["verdict"] == expected
        top = max(out["eigenvalues"], key=lambda e: e["re"])
        exact = flutter_root(mu)
        assert abs(complex(top["re"], top["im"]) - exact) < 1e-8 * abs(exact)


def test_eigenvalue_beyond_the_right_bound_is_reported_dense(tmp_path, capsys):
    """Re λ = 219.7 lies right of the region's Re < 100: it was filtered out and the set called
    stable. The bound limits the search, not the answer."""
    path = write_pair(tmp_path, 10)
    exact = flutter_root(0.5)
    assert exact.real > 200
    status, out = cea_json(capsys, path, "--set", "mu=0.5")
    assert status == 0 and out["verdict"] == "flutter"
    top = out["eigenvalues"][0]
    assert abs(complex(top["re"], top["im"]) - exact) < 1e-8 * abs(exact)
    ev = modelgen.load_model(path).evaluator()
    assert ev.max_real({"mu": 0.5})[0] == pytest.approx(exact.real, rel=1e-10)


@pytest.mark.slow          # 8-11 s: CI runs it with the slow suite
def test_sparse_verdict_names_its_right_bound(tmp_path, capsys):
    """300 DOF (sparse path): the shifts cover Re < 100 only, so a verdict without an unstable
    eigenvalue says so; with the bound beyond the root the flutter is found."""
    path = write_pair(tmp_path, 300)
    exact = flutter_root(0.5)
    status, out = cea_json(capsys, path, "--set", "mu=0.5")
    assert status == 0 and out["method"] == "arnoldi"
    assert out["verdict"].startswith("stable for Re λ < 100 ")
    status, out = cea_json(capsys, path, "--set", "mu=0.5", "--region", "-100", "300", "0", "5000")
    assert status == 0 and out["verdict"] == "flutter"
    top = out["eigenvalues"][0]
    assert abs(complex(top["re"], top["im"]) - exact) < 1e-8 * abs(exact)


def _edit_npy(path: Path, edit) -> None:
    array = np.load(path)
    edit(array)
    np.save(path, array)


def test_singular_mass_keeps_finite_accuracies(tmp_path, capsys):
    """A massless DOF (M[4,4] = 0) of a decoupled chain: the other modes are computed to the
    last bit, P(λ) is exactly singular in floating point and the left vector's LU met a zero
    pivot: the accuracy was inf, a stable mode 'marginal', and scipy's warning leaked out."""
    path = write_pair(tmp_path, 10)
    _edit_npy(tmp_path / "M.npy", lambda m: m.__setitem__((4, 4), 0.0))
    status, out = cea_json(capsys, path, "--set", "mu=0.2")
    assert status == 0 and out["verdict"] == "stable"
    assert "Warning" not in capsys.readouterr().err
    for e in out["eigenvalues"]:
        assert e["tolerance"] < 1e-6 and e["verdict"] == "stable"
    # the massless DOF is first order (far left of the region): 9 of the 10 pairs, as a QZ here says
    reference = dense_band(tmp_path, 0.2, (-100.0, np.inf, -5000.0, 5000.0))
    assert reference.size == len(out["eigenvalues"]) == 9
    found = np.array([complex(e["re"], e["im"]) for e in out["eigenvalues"]])
    assert np.abs(found[:, None] - reference[None, :]).min(axis=1).max() < 1e-10 * np.abs(reference).max()


def test_indefinite_stiffness_is_divergence(tmp_path, capsys):
    """K0[0,0] = -1e6: a real root λ = -c/2 + sqrt(c²/4 + 1e6) = 990.05 right of Re = 100."""
    path = write_pair(tmp_path, 10)
    lines = (tmp_path / "K0.mtx").read_text().splitlines()
    data = [i for i, line in enumerate(lines) if not line.startswith("%")][1:]
    first = next(i for i in data if lines[i].split()[:2] == ["1", "1"])
    lines[first] = "1 1 -1e6"
    (tmp_path / "K0.mtx").write_text("\n".join(lines) + "\n")
    status, out = cea_json(capsys, path, "--set", "mu=0.0")
    root = -C / 2 + np.sqrt(C * C / 4 + 1e6)
    assert status == 0 and out["verdict"] == "divergence"
    assert out["eigenvalues"][0]["im"] == 0 and out["eigenvalues"][0]["re"] == pytest.approx(root, rel=1e-12)


def test_condition_number_at_an_exactly_singular_p():
    """λ = 2i of M = I, D = 0, K = diag(4, 9): P(λ) = λ²M + K is exactly singular in floating
    point (a zero pivot). The condition number was inf (the mode 'marginal'); it is
    (|λ|²‖M‖ + ‖K‖)‖x‖‖y‖/|yᴴ 2λM x| = (4√2 + √97)/4 with x = y = e1."""
    import warnings

    from modelgen.fe import cea

    pencil = cea._Pencil(sp.identity(2, format="csr"), sp.csr_matrix((2, 2)), sp.diags([4.0, 9.0]).tocsr())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kappa = cea._condition(pencil, 2j, np.array([1.0, 0.0], dtype=complex))
    assert kappa == pytest.approx((4 * np.sqrt(2) + np.sqrt(97)) / 4, rel=1e-9)


def test_a_region_without_eigenvalues_is_not_called_stable(tmp_path, capsys):
    """1.6-3.2 kHz holds no mode of the pair's model (all below 470 Hz): the verdict was
    'stable' with 0 eigenvalues, exit 0. At mu = 0.5 it flutters below the band: the dense
    path, which has every eigenvalue, reports that growing mode (tests/test_hostile_round7_models.py)."""
    path = write_pair(tmp_path, 10)
    for mu in ("0.2", "0.5"):
        status = main(["cea", str(path), "--set", f"mu={mu}", "--region", "-100", "100", "10000", "20000"])
        captured = capsys.readouterr()
        assert "stable (" not in captured.out
        if mu == "0.5":
            assert status == 0 and "verdict: flutter" in captured.out
            continue
        assert status == 1
        assert "verdict: not determined (no eigenvalue in the region)" in captured.out
        assert "holds no eigenvalue" in captured.err


def test_reduced_model_reports_the_root_right_of_the_region(tmp_path):
    """The study's path: a reduced model of the 300-DOF pair (snapshots at mu = 0.3, 0.6, region
    Re < 30) evaluated over mu. Its max Re was that of the region only (-10 where the flutter root
    lies right of Re = 30), so the default study called those sets stable (P(stable) 0.816 instead
    of 0.545 on the synthetic procedure with mu_c moved to 0.4)."""
    path = write_pair(tmp_path, 300, region=(-100.0, 30.0, 0.0, 5000.0))
    red = modelgen.load_model(path).reduced({"mu": [0.3, 0.6]})
    mus = np.array([0.2, 0.26, 0.3, 0.45, 0.6])
    exact = np.array([max(flutter_root(m).real, -C / 2) for m in mus])
    assert exact[-1] > 30
    from modelgen.fe.reduce import ExtrapolationWarning

    with pytest.warns(ExtrapolationWarning, match="2 of 5 parameter sets"):  # mu = 0.2 and 0.26: below 0.3
        values = red.max_real({"mu": mus})
    np.testing.assert_allclose(values, exact, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("arrays, message", [
    (dict(format="csr", data=[1.0], indices=[12], indptr=[0, 1] + [1] * 9), "'indices' entry 0 is 12, outside 0..9"),
    (dict(format="csr", data=[1.0, 2.0], indices=[1, 2], indptr=[0, 2, 1] + [2] * 8), "the csr arrays do not fit"),
    (dict(format="csc", data=[1.0, 2.0], indices=[1, 2], indptr=[0, 2]), "the csc arrays do not fit"),
    (dict(format="coo", data=[1.0], row=[-1], col=[0]), "'row' entry 0 is -1, outside 0..9"),
    (dict(format="coo", data=[1.0], row=[1.5], col=[0.0]), "'row' holds float64 values, not integer indices"),
    (dict(format="coo", data=[1.0, 2.0], row=[1], col=[0]), "1 rows, 1 columns and 2 values"),
])
def test_sparse_archive_with_bad_indices_is_one_line(tmp_path, capsys, arrays, message):
    """A save_npz archive whose index arrays do not fit its shape: a traceback (index 12 of 10
    columns), or a fractional index truncated without a word."""
    path = write_pair(tmp_path, 10)
    np.savez(tmp_path / "KR.npz", shape=np.array([10, 10]), **{k: np.array(v) for k, v in arrays.items()})
    assert main(["cea", str(path), "--set", "mu=0.2"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "key 'matrices.KR'" in err and message in err


@pytest.mark.slow          # 8-11 s: CI runs it with the slow suite
def test_units_and_dof_order_do_not_change_the_answer(tmp_path, capsys):
    """The 300-DOF pair (sparse path) written again in mm, g, ms (M' = 1e3 M, D' = D, K' = 1e-3 K:
    eigenvalues in 1/ms) with the DOFs in a random order, converted back to 1/s by the assembly
    (M = 1e-6*M', D = 1e-3*D'): the same eigenvalues, the same flutter root as the closed form."""
    base = write_pair(tmp_path / "si", 300, region=(-100.0, 300.0, 0.0, 5000.0))
    folder = tmp_path / "mm_g_ms"
    write_pair(folder, 300, region=(-100.0, 300.0, 0.0, 5000.0))
    perm = np.random.default_rng(3).permutation(300)
    P = sp.identity(300, format="csr")[perm]
    K0 = P @ sp.csr_matrix(scipy.io.mmread(str(folder / "K0.mtx"))) @ P.T
    scipy.io.mmwrite(str(folder / "K0.mtx"), sp.tril(1e-3 * K0).tocoo(), symmetry="symmetric", precision=17)
    sp.save_npz(folder / "KR.npz", (P @ (1e-3 * sp.load_npz(folder / "KR.npz")) @ P.T).tocsr())
    np.save(folder / "M.npy", 1e3 * np.eye(300)[perm][:, perm])
    D = scipy.io.loadmat(str(folder / "D.mat"))["D"]
    scipy.io.savemat(str(folder / "D.mat"), {"D": (P @ D @ P.T).tocsc()})
    text = (folder / "pair.toml").read_text().replace('M = "M"', 'M = "1e-6*M"').replace('D = "D"', 'D = "1e-3*D"')
    (folder / "pair.toml").write_text(text)
    answers = []
    for path in (base, folder / "pair_coulomb.toml"):
        status, out = cea_json(capsys, path, "--set", "mu=0.5")
        assert status == 0 and out["verdict"] == "flutter" and out["method"] == "arnoldi"
        answers.append(np.array([complex(e["re"], e["im"]) for e in out["eigenvalues"]]))
    si, converted = answers
    assert si.size == converted.size == 299        # 298 stable modes and the flutter root (its partner: Re < -100)
    assert np.abs(si[:, None] - converted[None, :]).min(axis=1).max() < 1e-10 * np.abs(si).max()
    assert abs(converted[0] - flutter_root(0.5)) < 1e-8 * abs(flutter_root(0.5))


def test_a_defective_double_eigenvalue_is_counted_twice(tmp_path, capsys):
    """At mu = d/a = 0.25 the pair's stiffness eigenvalues coalesce into a Jordan block: the
    QEP has λ = -c/2 ± i sqrt(a0 - c²/4) twice each (algebraic multiplicity 2, one eigenvector).
    The merge of copies by parallel eigenvectors counted it once (9 eigenvalues, not 10)."""
    path = write_pair(tmp_path, 10, chain=0.0)
    status, out = cea_json(capsys, path, "--set", "mu=0.25")
    assert status == 0 and out["verdict"] == "stable" and len(out["eigenvalues"]) == 10
    double = complex(-C / 2, np.sqrt((K1 + K2) / 2 - C * C / 4))
    near = [e for e in out["eigenvalues"] if abs(complex(e["re"], e["im"]) - double) < 1e-5 * abs(double)]
    assert len(near) == 2
    assert all(abs(complex(e["re"], e["im"]) - double) <= max(e["tolerance"], 1e-12 * abs(double)) for e in near)
