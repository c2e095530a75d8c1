"""Every mode counted unstable has its sign settled by its own accuracy.

The 300-DOF chain of ``test_fe_accuracy_bounds`` (sparse path) with three DOFs of its own: one
oscillator with negative damping (+1 1/s at 101 Hz, the set's max Re and well conditioned) and a
one-way coupled pair, ``K = [[1e6, 1e8], [0, 1e6 + 100]]`` with damping -4e-4 and 0.02: a mode
at +2.0e-4 1/s, 159 Hz, whose condition number is 6e7 |λ|. Its sign is below its accuracy
(5.9e-4 1/s): it is marginal. On the sparse path the accuracy was computed only for the max Re
and for |Re λ| <= 1e8 η |λ| (here 1.0e-4 1/s); this mode, below the max Re and beyond that,
had none and was counted as flutter: 4 flutter modes printed where 3 are known.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
from test_fe_accuracy_bounds import COMPOSED, MECHANICS, chain

from modelgen.cli import main


def matrices():
    M, D, K0, KR = chain()
    d = np.array([-2.0, -4e-4, 0.02])
    k = np.diag([4e5, 1e6, 1e6 + 100.0])
    k[1, 2] = 1e8
    return (sp.block_diag([M, sp.eye(3)]).tocsr(), sp.block_diag([D, sp.diags(d)]).tocsr(),
            sp.block_diag([K0, sp.csr_matrix(k)]).tocsr(), sp.block_diag([KR, sp.csr_matrix((3, 3))]).tocsr())


def write(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, matrix in zip(("M", "D", "K0", "KR"), matrices()):
        sp.save_npz(folder / f"{name}.npz", matrix)
    (folder / "chain.toml").write_text(MECHANICS)
    (folder / "chain_coulomb.toml").write_text(COMPOSED)
    return folder / "chain_coulomb.toml"


def reference(target: complex) -> tuple[complex, float]:
    """The eigenvalue nearest ``target`` and its condition number (|λ|²‖M‖ + |λ|‖D‖ + ‖K‖)
    ‖x‖‖y‖ / |yᴴP′(λ)x| (Frobenius norms), from scipy's QZ with left and right vectors of the
    companion pencil in μ = λ/γ, γ² = ‖K‖/‖M‖."""
    M, D, K0, KR = (A.toarray() for A in matrices())
    K = K0 + 0.3 * KR
    n = M.shape[0]
    nm, nd, nk = (np.linalg.norm(A) for A in (M, D, K))
    g = np.sqrt(nk / nm)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K / g**2, -D / g]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    mu, left, right = scipy.linalg.eig(A, B, left=True, right=True)
    i = np.argmin(np.abs(g * mu - target))
    lam, x, y = g * mu[i], right[:n, i], left[n:, i]
    weight = abs(lam) ** 2 * nm + abs(lam) * nd + nk
    return complex(lam), float(weight * np.linalg.norm(x) * np.linalg.norm(y) / abs(np.vdot(y, (2 * lam * M + D) @ x)))


@pytest.mark.slow          # a sparse solve of 606 states and a dense QZ of 606 with both vectors: 6-10 s
def test_a_mode_below_the_max_re_is_not_counted_on_trust(tmp_path, capsys):
    assert main(["cea", str(write(tmp_path)), "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "arnoldi" and out["verdict"] == "flutter"
    rows = out["eigenvalues"]
    assert rows[0]["re"] == pytest.approx(1.0, rel=1e-9) and rows[0]["verdict"] == "flutter"
    positive = [row for row in rows if row["re"] > 0]
    assert len(positive) == 4 and all(row["tolerance"] is not None for row in positive)     # was: 2 of 4 None
    odd = next(row for row in positive if abs(row["im"] - 1000.0) < 1.0)
    lam, kappa = reference(complex(odd["re"], odd["im"]))
    tau = 10 * kappa * max(odd["backward_error"], 1e-15)
    assert 1.5e-4 < odd["re"] < tau                               # +2.0e-4 within its accuracy, 5.9e-4
    assert odd["tolerance"] == pytest.approx(tau, rel=0.5)
    assert abs(complex(odd["re"], odd["im"]) - lam) <= odd["tolerance"]
    assert odd["verdict"] == "marginal"                           # was flutter
    assert out["counts"]["flutter"] == 3 and out["counts"]["marginal"] == 1
