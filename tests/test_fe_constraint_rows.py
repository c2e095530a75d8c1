"""Constraint rows left in FE matrices (a Dirichlet condition applied as an identity row): a
massless one adds no eigenvalue; one with a unit diagonal in M and K adds an oscillator of its
own at λ = i, which `cea` reports and names in a note. Numbers against scipy's QZ."""

import json

import numpy as np
import scipy.sparse as sp

from modelgen.cli import main
from fe_reference import qz
from test_fe_triangle_storage import ring, write_ring


def with_rows(A, diagonal):
    """``A`` bordered by one row and column per entry of ``diagonal`` (zero but the diagonal)."""
    return sp.block_diag([A, sp.diags(diagonal)], format="csr")


def test_a_constraint_row_with_mass_is_named_and_a_massless_one_adds_nothing(tmp_path, capsys):
    M, D, K, E = ring()
    truth = qz(M, D, K + 0.5 * E)
    truth = truth[truth.imag >= 0]
    model = write_ring(tmp_path, with_rows(M, [1.0, 0.0]), with_rows(D, [0.0, 0.0]), with_rows(K, [1.0, 1.0]),
                       with_rows(E, [0.0, 0.0]))
    assert main(["cea", str(model), "--set", "mu=0.5", "--format", "json"]) == 0
    out = capsys.readouterr()
    result = json.loads(out.out)
    lam = np.array([e["re"] + 1j * e["im"] for e in result["eigenvalues"]])
    spurious = np.abs(lam - 1j) < 1e-9
    assert spurious.sum() == 1 and lam.size == truth.size + 1   # the massless row adds nothing
    assert max(np.abs(lam[~spurious] - t).min() / abs(t) for t in truth) < 1e-9
    assert [e["verdict"] for e in result["eigenvalues"]][int(np.flatnonzero(spurious)[0])] == "marginal"
    n = M.shape[0]
    note = [line for line in out.err.splitlines() if line.startswith("note:")]
    assert len(note) == 1 and f"first: DOF {n + 1}, 1-based" in note[0] and "1 DOF with mass" in note[0]
    assert "λ = 0 + 1i, 0.159155 Hz" in note[0]
