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


def write_pair(folder: Path, n: int, region=(-100.0, 100.0, 0.0, 5000.0), seed: int = 1) -> Path:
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
        K0[i, i + 1] = K0[i + 1, i] = 1e4
    folder.mkdir(parents=True, exist_ok=True)
    scipy.io.mmwrite(str(folder / "K0.mtx"), K0.tocoo(), symmetry="symmetric")
    sp.save_npz(folder / "KR.npz", KR.tocsr())
    np.save(folder / "M.npy", np.eye(n))
    scipy.io.savemat(str(folder / "D.mat"), {"D": sp.csc_matrix(C * sp.identity(n))})
    (folder / "pair.toml").write_text(MECHANICS.format(region=list(region)))
    (folder / "pair_coulomb.toml").write_text(COMPOSED)
    return folder / "pair_coulomb.toml"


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
