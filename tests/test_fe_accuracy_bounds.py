"""The accuracy `modelgen cea` prints beside an eigenvalue must bound its error.

A 300-DOF mass-spring chain (sparse path) with a circulatory friction coupling, written in SI
and again in the tonne-millimetre system of Abaqus and Nastran (every matrix times 1e-3: the
same eigenvalues). On the sparse path the condition number was computed only where the sign of
Re λ could be in doubt; elsewhere κ(λ) was taken as |λ| and the accuracy printed was
10 |λ| η: 8.5e-14 1/s for the chain's top mode, whose two solves differ by 1.0e-12 (six times
the sum of their printed accuracies; the dense QZ of the chain agrees with the accuracy once
the condition number is computed, 1.4e-8). An accuracy that is not computed is now not
printed (JSON null, CSV nan, '-' in the table); the eigenvalues that decide the verdict, from
the largest real part down to the first whose sign its accuracy settles, always have one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from modelgen.cli import main

MECHANICS = """
[mechanics]
name = "chain"
kind = "matrices"

[parameters]
scale = { default = 1.0, unit = "-", description = "unused" }

[friction]
coefficient = "mu"

[matrices]
M = "M.npz"
D = "D.npz"
K0 = "K0.npz"
KR = "KR.npz"

[assembly]
M = "M"
D = "D"
K = "K0 + mu*KR"

[analysis]
region = [-100.0, 100.0, 0.0, 2500.0]
"""

COMPOSED = """
[model]
name = "chain_coulomb"
mechanics = "chain.toml"
friction = "coulomb.toml"

[defaults]
mu = 0.3
"""


def chain(n: int = 300, seed: int = 7):
    """Masses 0.5-2 kg, springs 1e5-1e6 N/m, free at both ends (a rigid-body translation that
    the friction coupling KR, [[0, a], [-a, 0]] on every 7th pair, turns into slow flutter),
    stiffness-proportional damping."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.5, 2.0, n)
    k = rng.uniform(1e5, 1e6, n + 1)
    k[0] = k[-1] = 0.0
    K0 = sp.diags([k[:-1] + k[1:], -k[1:-1], -k[1:-1]], [0, 1, -1]).tocsr()
    KR = sp.lil_matrix((n, n))
    for i in range(0, n - 1, 7):
        a = rng.uniform(1e4, 1e5)
        KR[i, i + 1] += a
        KR[i + 1, i] -= a
    return sp.diags(m).tocsr(), (1e-5 * K0).tocsr(), K0, KR.tocsr()


def write(folder: Path, scale: float) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, matrix in zip(("M", "D", "K0", "KR"), chain()):
        sp.save_npz(folder / f"{name}.npz", (scale * matrix).tocsr())
    (folder / "chain.toml").write_text(MECHANICS)
    (folder / "chain_coulomb.toml").write_text(COMPOSED)
    return folder / "chain_coulomb.toml"


def solve(capsys, path: Path) -> dict:
    assert main(["cea", str(path), "--format", "json"]) == 0
    return json.loads(capsys.readouterr().out)


def reference_top() -> complex:
    """The chain's eigenvalue of largest real part by scipy's QZ of the companion pencil."""
    M, D, K0, KR = (A.toarray() for A in chain())
    n = M.shape[0]
    K = K0 + 0.3 * KR
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    lam = scipy.linalg.eigvals(A, B)
    lam = lam[np.isfinite(lam) & (lam.imag >= 0)]
    return complex(lam[np.argmax(lam.real)])


@pytest.mark.slow          # two sparse solves of 600 states and a dense QZ of 600: 6-9 s
def test_printed_accuracies_bound_a_consistent_unit_change(tmp_path, capsys):
    si = solve(capsys, write(tmp_path / "si", 1.0))
    tmm = solve(capsys, write(tmp_path / "t_mm_s", 1e-3))
    assert si["method"] == tmm["method"] == "arnoldi" and si["verdict"] == tmm["verdict"] == "flutter"
    a = np.array([complex(e["re"], e["im"]) for e in si["eigenvalues"]])
    b = np.array([complex(e["re"], e["im"]) for e in tmm["eigenvalues"]])
    assert a.size == b.size == 300
    ta = np.array([math.nan if e["tolerance"] is None else e["tolerance"] for e in si["eigenvalues"]])
    tb = np.array([math.nan if e["tolerance"] is None else e["tolerance"] for e in tmm["eigenvalues"]])
    match = np.abs(a[:, None] - b[None, :]).argmin(axis=1)
    gap = np.abs(a - b[match])
    known = np.isfinite(ta) & np.isfinite(tb[match])
    # the top mode, +3.3e-4 1/s at 1.36 Hz, decides the verdict: its accuracy is computed in both
    assert known[0] and a[0].real == pytest.approx(3.346e-4, rel=1e-3) and si["eigenvalues"][0]["verdict"] == "flutter"
    assert np.all(gap[known] <= ta[known] + tb[match][known])      # 1.0e-12 <= 2.9e-8 (was 1.0e-12 > 1.7e-13)
    assert ta[0] > 1e-9                                             # 10 κ η with κ = 1.7e5 |λ|, not 10 |λ| η
    assert abs(a[0] - reference_top()) <= ta[0]
    # what is not computed is not printed as a number
    assert np.isnan(ta).sum() > 200


def test_the_table_marks_an_accuracy_not_computed(tmp_path, capsys):
    path = write(tmp_path / "si", 1.0)
    assert main(["cea", str(path), "--region", "-100", "100", "0", "60"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.strip().endswith(("stable", "flutter"))
            and not line.startswith("verdict")]
    assert rows and not any("nan" in line for line in rows)
    assert rows[0].split()[-2] != "-"                               # the top mode's accuracy is shown
    if any(line.split()[-2] == "-" for line in rows):
        assert "(accuracy -: not computed" in out
