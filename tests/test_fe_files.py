"""Matrix mechanics files: every mistake is one line naming the file, the key and the piece."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

import modelgen
from modelgen import paths
from modelgen.cli import main
from modelgen.errors import ModelFileError
from tiny_models import model_file_error, patch

DATA = Path(__file__).parent / "data" / "fe_hoffmann"


@pytest.fixture
def files(tmp_path):
    """A copy of the Hoffmann matrix model; edit(old, new) patches the mechanics file."""
    for path in DATA.iterdir():
        if path.suffix != ".py":
            shutil.copy(path, tmp_path / path.name)
    for law in ("coulomb", "ostermeyer"):
        model = tmp_path / f"hoffmann_matrix_{law}.toml"
        model.write_text(model.read_text().replace(f"../../../modelgen/models/{law}.toml",
                                                   (paths.models_dir() / f"{law}.toml").as_posix()))

    def edit(old, new, law="coulomb"):
        patch(tmp_path, "hoffmann_matrices.toml", old, new)
        return tmp_path / f"hoffmann_matrix_{law}.toml"

    edit.dir = tmp_path
    return edit


def error_of(path) -> str:
    message = model_file_error(path)
    assert "hoffmann_matrices.toml: key '" in message
    return message


@pytest.mark.parametrize("expression, piece", [
    ("k1*E11 + E22*E11", "product of two matrix expressions"),
    ("k1*E11 + exp(E22)", "inside exp()"),
    ("k1*E11 + k2/E22", "in a denominator"),
    ("k1*E11 + E22**2", "in a power"),
    ("k1*E11 + 1", "scalar '1' is added to a matrix"),
    ("k1*E11 + (E22 - k2)", "scalar 'k2' is added to a matrix"),
    ("k1 + k2", "names no matrix"),
])
def test_non_affine_assembly_is_refused(files, expression, piece):
    message = error_of(files('K = "k1*E11 + k2*E22 + k*Kk + mu*k2*E12"', f'K = "{expression}"'))
    assert "assembly.K" in message and piece in message


def test_unsafe_expression_is_refused_without_running(files):
    message = error_of(files('K = "k1*E11 + k2*E22 + k*Kk + mu*k2*E12"', 'K = "__import__(\'os\')*E11"'))
    assert "assembly.K" in message and "__import__" in message


def test_matrix_file_problems(files):
    message = error_of(files('Kk = "spring45.mat:Kk"', 'Kk = "spring45.mat:Kx"'))
    assert "matrices.Kk" in message and "'Kx' not in 'spring45.mat'" in message and "variables: Kk" in message
    message = error_of(files('Kk = "spring45.mat:Kx"', 'Kk = "units.npz:E33"'))
    assert "'E33' not in 'units.npz'" in message and "E11, E22, E12" in message
    message = error_of(files('Kk = "units.npz:E33"', 'Kk = "missing.mtx"'))
    assert "matrices.Kk" in message and "not found" in message
    (files.dir / "garbage.mat").write_bytes(b"\x00not a mat file at all" * 10)
    message = error_of(files('Kk = "missing.mtx"', 'Kk = "garbage.mat:Kk"'))
    assert "matrices.Kk" in message and "garbage.mat" in message
    message = error_of(files('Kk = "garbage.mat:Kk"', 'Kk = "spring45.xls:Kk"'))
    assert "unknown format" in message


@pytest.mark.parametrize("header", ["array real general\n100000 100000", "array real symmetric\n3000 3000",
                                    "coordinate real general\n2 2 100000000000"])
def test_a_matrix_market_header_declaring_more_than_the_file_holds_is_refused_before_reading(files, header):
    (files.dir / "big.mtx").write_text(f"%%MatrixMarket matrix {header}\n1.0\n")
    message = error_of(files('Kk = "spring45.mat:Kk"', 'Kk = "big.mtx"'))
    assert "matrices.Kk" in message and "'big.mtx' declares" in message and "bytes can hold" in message


def test_a_matlab_73_file_is_named_as_such(files):
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(116) + b"\0" * 8 + b"\x00\x02IM"
    (files.dir / "v73.mat").write_bytes(header + b"\0" * (512 - 128) + b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    message = error_of(files('Kk = "spring45.mat:Kk"', 'Kk = "v73.mat:Kk"'))
    assert "matrices.Kk" in message and "MATLAB v7.3 (HDF5)" in message and "-v7" in message


def test_a_matrix_market_file_of_exactly_its_declared_size_is_read(files):
    (files.dir / "small.mtx").write_text("%%MatrixMarket matrix array real general\n2 2\n1\n0\n0\n1\n")
    from modelgen.fe.matrices import read_matrix

    matrix = read_matrix("small.mtx", files.dir, source="x.toml", key="matrices.E")
    np.testing.assert_array_equal(matrix.toarray(), np.eye(2))


def test_bad_values_and_shapes(files):
    scipy.io.savemat(files.dir / "nan.mat", {"A": np.array([[1.0, np.nan], [0.0, 1.0]]), "B": np.ones((3, 3)),
                                              "C": np.ones((2, 3)), "S": np.array([["a", "b"]])})
    message = error_of(files('Kk = "spring45.mat:Kk"', 'Kk = "nan.mat:A"'))
    assert "non-finite" in message and "NaN at row 1, column 2" in message
    message = error_of(files('Kk = "nan.mat:A"', 'Kk = "nan.mat:B"'))
    assert "assembly.K" in message and "'Kk' is 3 x 3" in message
    message = error_of(files('Kk = "nan.mat:B"', 'Kk = "nan.mat:C"'))
    assert "'Kk' is declared symmetric but has shape (2, 3)" in message
    message = error_of(files('Kk = "nan.mat:C"', 'Kk = "nan.mat:S"'))
    assert "not a numeric array" in message or "not numeric" in message


def test_declared_symmetry_is_checked(files):
    message = error_of(files('symmetric = ["I2", "E11", "E22", "Kk"]', 'symmetric = ["I2", "E12"]'))
    assert "'E12' is declared symmetric" in message and "tolerance" in message
    message = error_of(files('symmetric = ["I2", "E12"]', 'symmetric = ["I2"]\nskew = ["Kk"]'))
    assert "'Kk' is declared skew-symmetric" in message


def test_coupling_requirements(files):
    message = error_of(files('force = "F_n*t1"\n', "", law="ostermeyer"))
    assert "friction.force" in message and "has states (mu, T_p)" in message
    files('coefficient = "mu"\n', 'coefficient = "mu"\nforce = "F_n*t1"\n')
    message = error_of(files('velocity = "-e1"\n', "", law="ostermeyer"))
    assert "contact.v_r" in message and "displacement or velocity" in message


def test_vector_shapes_and_names(files):
    message = error_of(files('force = "F_n*t1"', 'force = "F_n*E11"', law="ostermeyer"))
    assert "friction.force" in message and "must be a vector of length 2" in message
    message = error_of(files('[contact.v_r]', '[contact.k1]'))
    assert "contact.k1" in message and "already declared" in message


def test_cli_exit_status_and_one_line(files, capsys):
    path = files('K = "k1*E11 + k2*E22 + k*Kk + mu*k2*E12"', 'K = "k1*E11*E22"')
    assert main(["cea", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "assembly.K" in err and "product of two matrix expressions" in err


def test_cli_lists_the_region_eigenvalues(capsys):
    assert main(["cea", str(DATA / "hoffmann_matrix_coulomb.toml"), "--set", "mu=0.6"]) == 0
    out = capsys.readouterr().out
    assert "4 eigenvalues in the region" in out and "0.226128" in out
    assert main(["cea", str(DATA / "hoffmann_matrix_coulomb.toml"), "--region", "1", "0", "0", "1"]) == 2


def test_sparse_npz_and_matrix_market_vectors_read(tmp_path):
    from modelgen.fe.matrices import read_matrix

    sp.save_npz(tmp_path / "a.npz", sp.random(5, 5, density=0.5, random_state=0, format="csr"))
    A = read_matrix("a.npz", tmp_path, source="x.toml", key="matrices.A")
    assert A.shape == (5, 5) and A.nnz > 0
    with pytest.raises(ModelFileError, match="Matrix Market file holds one matrix"):
        scipy.io.mmwrite(str(tmp_path / "v.mtx"), np.ones((3, 1)))
        read_matrix("v.mtx:X", tmp_path, source="x.toml", key="matrices.v")


@pytest.mark.parametrize("entry, words", [
    ('ranges = { nope = [1.0, 2.0] }', "analysis.ranges.nope"),
    ('ranges = { k1 = [2.0, 1.0] }', "is not below the upper bound"),
    ('ranges = { k1 = 3.0 }', "expected [lo, hi]"),
    ('assumptions = "one"', "analysis.assumptions"),
    ('assumptions = [""]', "non-empty strings"),
])
def test_analysis_ranges_and_assumptions_are_checked(files, entry, words):
    message = error_of(files("region = [-1000.0, 1000.0, -1000.0, 1000.0]",
                             f"region = [-1000.0, 1000.0, -1000.0, 1000.0]\n{entry}"))
    assert words in message


def test_analysis_ranges_and_assumptions_are_read(files):
    model = modelgen.load_model(files("region = [-1000.0, 1000.0, -1000.0, 1000.0]",
                                      'region = [-1000.0, 1000.0, -1000.0, 1000.0]\nranges = { k1 = [5.0, 20.0] }\n'
                                      'assumptions = ["k1 spans the pad supports"]'))
    assert model.spec.mechanics.ranges == {"k1": (5.0, 20.0)}
    assert model.spec.mechanics.assumptions == ("k1 spans the pad supports",)
