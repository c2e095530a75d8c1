"""A sparse ``.npz`` written with indices from 1 whose largest index is below n is read shifted by
one DOF without an error (every index is in range). The tell-tale is noted in one line naming
the file: row and column 0 empty while every other diagonal entry is nonzero (a mass or stiffness
matrix so written). The 300-DOF chain of ``test_fe_accuracy_bounds`` with its mass written as
COO with the rows and columns of DOFs 0..298 counted from 1 (DOF 299 left out): ``cea`` analysed
it without a word.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from test_fe_accuracy_bounds import COMPOSED, MECHANICS, chain

from modelgen.cli import main
from modelgen.fe.matrices import one_based_tell


def write(folder, one_based: bool):
    folder.mkdir(parents=True, exist_ok=True)
    M, D, K0, KR = chain()
    for name, matrix in zip(("D", "K0", "KR"), (D, K0, KR)):
        sp.save_npz(folder / f"{name}.npz", matrix)
    if one_based:
        coo = M.tocoo()
        keep = (coo.row < 299) & (coo.col < 299)
        M = sp.coo_matrix((coo.data[keep], (coo.row[keep] + 1, coo.col[keep] + 1)), shape=(300, 300))
    sp.save_npz(folder / "M.npz", sp.coo_matrix(M))
    (folder / "chain.toml").write_text(MECHANICS.replace("[-100.0, 100.0, 0.0, 2500.0]", "[-100.0, 100.0, 0.0, 60.0]"))
    (folder / "chain_coulomb.toml").write_text(COMPOSED)
    return folder / "chain_coulomb.toml"


def test_a_one_based_mass_is_noted(tmp_path, capsys):
    assert main(["cea", str(write(tmp_path / "zero", False)), "--format", "json"]) == 0
    assert "note:" not in capsys.readouterr().err
    main(["cea", str(write(tmp_path / "one", True)), "--format", "json"])
    err = capsys.readouterr().err
    notes = [line for line in err.splitlines() if "row and column 0 hold no entry" in line]
    assert len(notes) == 1 and "'M.npz'" in notes[0] and "1..299" in notes[0]


def test_the_tell_tale():
    A = sp.diags(np.arange(1.0, 6.0)).tocsr()
    assert not one_based_tell(A)
    shifted = sp.coo_matrix((np.arange(1.0, 5.0), (np.arange(1, 5), np.arange(1, 5))), shape=(5, 5))
    assert one_based_tell(shifted)
    friction = sp.coo_matrix(([1.0, -1.0], ([1, 2], [2, 1])), shape=(5, 5))   # no full diagonal: not marked
    assert not one_based_tell(friction)
    coupled = shifted.tolil()
    coupled[0, 1] = 0.5                                        # DOF 0 coupled: a massless DOF, not a shift
    assert not one_based_tell(coupled.tocsr())
