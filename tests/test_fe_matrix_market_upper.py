"""A Matrix Market file declared symmetric (skew-symmetric, hermitian) that stores its upper
triangle — not the standard, which stores the lower one, but what some exporters write — is
read mirrored, as ``scipy.io.mmread`` reads it, with a note (issue 16); it was refused.
Checked against a dense matrix built here and against ``mmread``; a file with entries on both
sides of the diagonal is still refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from modelgen.cli import main
from modelgen.errors import ModelFileError
from modelgen.fe.matrices import read_matrix
from test_fe_triangle_storage import ring, write_ring


def _upper_file(path, A, symmetry="symmetric", field="real"):
    """``A``'s upper triangle (diagonal included but for skew) as a coordinate file, by hand."""
    first = 1 if symmetry == "skew-symmetric" else 0
    entries = [(i, j, A[i, j]) for i in range(A.shape[0]) for j in range(i + first, A.shape[1]) if A[i, j] != 0]
    lines = [f"%%MatrixMarket matrix coordinate {field} {symmetry}", f"{A.shape[0]} {A.shape[1]} {len(entries)}"]
    for i, j, v in entries:
        v = complex(v)
        lines.append(f"{i + 1} {j + 1} {v.real!r} {v.imag!r}" if field == "complex" else f"{i + 1} {j + 1} {v.real!r}")
    path.write_text("\n".join(lines) + "\n")


def _dense(kind, n=6, seed=0):
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((n, n)) * (rng.random((n, n)) < 0.5)
    if kind == "symmetric":
        return B + B.T + n * np.eye(n)
    if kind == "skew-symmetric":
        return B - B.T
    C = B + 1j * rng.standard_normal((n, n)) * (B != 0)
    return C + C.conj().T + n * np.eye(n)


@pytest.mark.parametrize("kind", ["symmetric", "skew-symmetric", "hermitian"])
def test_an_upper_triangle_is_read_mirrored_with_a_note(tmp_path, kind):
    A = _dense(kind)
    field = "complex" if kind == "hermitian" else "real"
    _upper_file(tmp_path / "A.mtx", A, kind, field)
    if kind == "hermitian":           # the reader keeps real matrices: a complex one is refused after reading
        from modelgen.fe.matrixmarket import read_matrix_market

        notes = []
        got = read_matrix_market(tmp_path / "A.mtx", ValueError, 10 ** 6, notes).toarray()
    else:
        notes = []
        got = read_matrix("A.mtx", tmp_path, source="brake.toml", key="matrices.A", notes=notes).toarray()
    np.testing.assert_array_equal(got, A)
    np.testing.assert_array_equal(got, scipy.io.mmread(str(tmp_path / "A.mtx")).toarray())
    assert notes == [f"'A.mtx' is declared {kind} but stores its upper triangle (the standard stores the lower "
                     "one): read mirrored, as scipy.io.mmread reads it"]


def test_the_lower_triangle_gives_no_note_and_both_sides_are_refused(tmp_path):
    A = _dense("symmetric")
    scipy.io.mmwrite(str(tmp_path / "L.mtx"), sp.coo_matrix(np.tril(A)), symmetry="symmetric")
    notes = []
    np.testing.assert_array_equal(read_matrix("L.mtx", tmp_path, source="b.toml", key="k", notes=notes).toarray(), A)
    assert notes == []
    text = "%%MatrixMarket matrix coordinate real symmetric\n3 3 3\n1 2 -1\n2 2 2\n3 1 4\n"
    (tmp_path / "both.mtx").write_text(text)
    with pytest.raises(ModelFileError, match=r"'both.mtx' line 5: entry \(3, 1\) lies below the diagonal of a file "
                                             r"declared symmetric whose entries before it lie above it"):
        read_matrix("both.mtx", tmp_path, source="b.toml", key="k")


def test_a_model_with_upper_triangle_files_has_the_eigenvalues_of_its_dense_matrices(tmp_path, capsys):
    """The pad-on-ring brake with K stored as a symmetric upper-triangle .mtx: the same
    eigenvalues as with K as written (.npz), and cea's note on stderr."""
    M, D, K, E = ring()
    plain = tmp_path / "plain"
    plain.mkdir()
    write_ring(plain, M, D, K, E)
    upper = tmp_path / "upper"
    upper.mkdir()
    model = write_ring(upper, M, D, K, E)
    _upper_file(upper / "K.mtx", K.toarray())
    mech = upper / "ring_mechanics.toml"
    mech.write_text(mech.read_text().replace('K0 = "K.npz"', 'K0 = "K.mtx"'))
    out = {}
    for key, path in (("plain", plain / "ring_coulomb.toml"), ("upper", model)):
        assert main(["cea", str(path), "--set", "mu=0.5", "--format", "json"]) == 0
        captured = capsys.readouterr()
        out[key] = (json.loads(captured.out), captured.err)
    a, b = ([complex(e["re"], e["im"]) for e in out[k][0]["eigenvalues"]] for k in ("plain", "upper"))
    assert len(a) == len(b) > 0
    assert max(min(abs(x - y) for y in b) / abs(x) for x in a) < 1e-9
    assert "note: 'K.mtx' is declared symmetric but stores its upper triangle" in out["upper"][1]
    assert "upper triangle" not in out["plain"][1]
