"""An FE study says when DOFs with mass are decoupled, and when a matrix file was read
otherwise than its standard says (issue 16): ``modelgen cea`` noted the DOFs on stderr, the
study (``modelgen run`` with a matrix model) said nothing in its summary, its report or its
console. The ring with one constraint row left in with a unit diagonal in M and
K: that DOF is an undamped oscillator of its own, λ = ±i (0.159155 Hz)."""

from __future__ import annotations

import html
import json
import re
import shutil

import numpy as np
import pytest

import modelgen
from modelgen.cli import main
from modelgen.data import synthesize
from modelgen.fe.system import decoupled_note
from test_fe_constraint_rows import with_rows
from test_fe_triangle_storage import ring, write_ring


def test_the_note_is_the_first_decoupled_dofs_own_oscillator():
    import scipy.sparse as sp

    M, D, K = (sp.diags(v, format="csr") for v in ([2.0, 1.0, 4.0], [0.0, 0.0, 0.4], [8.0, 1.0, 1.0]))
    note = decoupled_note([2, 1], ([M], [D], [K]))
    lam = np.roots([4.0, 0.4, 1.0])                   # 4 λ² + 0.4 λ + 1 = 0, by numpy
    lam = lam[np.argmax(lam.imag)]
    assert note["dofs"] == [3, 2] and note["n"] == 2 and note["first"] == 3
    assert note["eigenvalue"]["re"] == pytest.approx(lam.real, rel=1e-12)
    assert note["eigenvalue"]["im"] == pytest.approx(lam.imag, rel=1e-12)
    assert note["hz"] == pytest.approx(lam.imag / (2 * np.pi), rel=1e-12)
    assert note["sentence"].startswith("2 DOFs with mass (first: DOF 3, 1-based) are decoupled")
    assert decoupled_note([], ([M], [D], [K])) is None


@pytest.mark.slow
def test_a_study_of_a_matrix_model_reports_its_decoupled_dofs(tmp_path, capsys):
    M, D, K, E = ring()
    n = M.shape[0]
    model = write_ring(tmp_path, with_rows(M, [1.0]), with_rows(D, [0.0]), with_rows(K, [1.0]), with_rows(E, [0.0]))
    # K as a Matrix Market file declared symmetric that stores its upper triangle: read mirrored, with a note
    from test_fe_matrix_market_upper import _upper_file

    _upper_file(tmp_path / "K.mtx", with_rows(K, [1.0]).toarray())
    mech = tmp_path / "ring_mechanics.toml"
    mech.write_text(mech.read_text().replace('K0 = "K.npz"', 'K0 = "K.mtx"'))
    shutil.copy(modelgen.paths.models_dir() / "coulomb.toml", tmp_path / "coulomb.toml")
    data = tmp_path / "procedure.csv"
    synthesize(data, n_applications=6, seed=3, duration=5.0)
    out = tmp_path / "out"
    code = main(["run", "--data", str(data), "--models", str(model), "--fe-checks", "1", "--fe-map", "0",
                 "--bootstrap", "50", "--no-sweeps", "--identification-draws", "0", "--no-extremes-check",
                 "--out", str(out)])
    console, err = capsys.readouterr()
    assert code == 0, err
    note = json.loads((out / "summary.json").read_text())["results"]["ring_coulomb"]["fe"]["decoupled"]
    assert note["dofs"] == [n + 1] and note["first"] == n + 1
    assert note["eigenvalue"]["re"] == pytest.approx(0.0, abs=1e-12) and note["eigenvalue"]["im"] == pytest.approx(1.0)
    assert note["hz"] == pytest.approx(1 / (2 * np.pi), rel=1e-12)
    assert f"ring_coulomb: note: {note['sentence']}" in console
    assert "λ = 0 + 1i, 0.159155 Hz" in note["sentence"]
    text = re.sub(r"\s+", " ", html.unescape(re.sub(r"<[^>]+>", " ", (out / "report.html").read_text())))
    assert "Decoupled DOFs." in text and note["sentence"] in text
    notes = json.loads((out / "summary.json").read_text())["results"]["ring_coulomb"]["fe"]["notes"]
    assert notes == ["'K.mtx' is declared symmetric but stores its upper triangle (the standard stores the lower "
                     "one): read mirrored, as scipy.io.mmread reads it"]
    assert f"ring_coulomb: note: {notes[0]}" in console and f"Matrix file. {notes[0]}." in text
