"""Matrix files read strictly: every token a number, symmetric storage checked, sizes
checked before allocation, every legitimate dtype read with its values, corrupt files one line."""

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from modelgen.cli import main
from modelgen.errors import ModelFileError
from modelgen.fe.matrices import read_matrix


def read(folder, reference):
    return read_matrix(reference, folder, source="brake.toml", key="matrices.A")


def refused(folder, reference) -> str:
    with pytest.raises(ModelFileError) as info:
        read(folder, reference)
    message = str(info.value)
    assert "\n" not in message and message.startswith("brake.toml: key 'matrices.A': ")
    return message


def mtx(folder, name, text):
    (folder / name).write_text(text)
    return name


GENERAL = "%%MatrixMarket matrix coordinate real general\n% a comment\n2 2 3\n1 1 4.0\n2 1 {v}\n2 2 1e-3\n"


@pytest.mark.parametrize("token", ["0x10", "1.5.3", "1,5", "1_000", "--1", "1e", "e5", "one"])
def test_a_value_that_is_not_a_number_names_file_line_and_token(tmp_path, token):
    message = refused(tmp_path, mtx(tmp_path, "a.mtx", GENERAL.format(v=token)))
    assert f"'a.mtx' line 5: '{token}' is not a number" in message


@pytest.mark.parametrize("token, value", [("-2.5", -2.5), ("+.5E+2", 50.0), ("7", 7.0), ("3.", 3.0)])
def test_decimal_numbers_of_every_spelling_are_read(tmp_path, token, value):
    A = read(tmp_path, mtx(tmp_path, "a.mtx", GENERAL.format(v=token))).toarray()
    np.testing.assert_array_equal(A, [[4.0, 0.0], [value, 1e-3]])


def test_an_integer_field_refuses_a_decimal_value(tmp_path):
    text = "%%MatrixMarket matrix coordinate integer general\n2 2 1\n1 2 1.5\n"
    assert "line 3: '1.5' is not a number" in refused(tmp_path, mtx(tmp_path, "a.mtx", text))


def test_a_symmetric_file_storing_both_triangles_is_refused_naming_the_entry(tmp_path):
    text = "%%MatrixMarket matrix coordinate real symmetric\n3 3 4\n1 1 2\n2 1 -1\n1 2 -1\n2 2 2\n"
    message = refused(tmp_path, mtx(tmp_path, "s.mtx", text))
    assert "'s.mtx' line 5: entry (1, 2) lies above the diagonal" in message and "declare it general" in message


def test_symmetric_and_skew_files_are_mirrored_from_their_lower_triangle(tmp_path):
    text = "%%MatrixMarket matrix coordinate real symmetric\n3 3 3\n1 1 2\n3 1 -1.5\n2 2 5\n"
    np.testing.assert_array_equal(read(tmp_path, mtx(tmp_path, "s.mtx", text)).toarray(),
                                  [[2, 0, -1.5], [0, 5, 0], [-1.5, 0, 0]])
    text = "%%MatrixMarket matrix coordinate real skew-symmetric\n2 2 1\n2 1 3\n"
    np.testing.assert_array_equal(read(tmp_path, mtx(tmp_path, "k.mtx", text)).toarray(), [[0, -3], [3, 0]])
    text = "%%MatrixMarket matrix coordinate real skew-symmetric\n2 2 1\n1 1 3\n"
    assert "entry (1, 1) lies on the diagonal" in refused(tmp_path, mtx(tmp_path, "k0.mtx", text))
    text = "%%MatrixMarket matrix array real symmetric\n2 2\n1\n2\n3\n"
    np.testing.assert_array_equal(read(tmp_path, mtx(tmp_path, "a.mtx", text)).toarray(), [[1, 2], [2, 3]])
    text = "%%MatrixMarket matrix array real symmetric\n2 2\n1\n2\n2\n3\n"   # the full matrix stored
    assert "4 data lines, more than the 3" in refused(tmp_path, mtx(tmp_path, "a4.mtx", text))


def test_scipy_written_files_read_back_exactly(tmp_path):
    rng = np.random.default_rng(3)
    A = sp.random(30, 30, density=0.2, random_state=4, format="csr")
    S = (A + A.T).tocsr()
    scipy.io.mmwrite(str(tmp_path / "g.mtx"), A)
    scipy.io.mmwrite(str(tmp_path / "s.mtx"), S, symmetry="symmetric")
    scipy.io.mmwrite(str(tmp_path / "d.mtx"), rng.standard_normal((4, 3)))
    assert abs(read(tmp_path, "g.mtx") - A).max() == 0
    assert abs(read(tmp_path, "s.mtx") - S).max() == 0
    assert "symmetric" in (tmp_path / "s.mtx").read_text().splitlines()[0]


@pytest.mark.parametrize("size_line, words", [
    ("1000000000 1000000000 1", "declares 1000000000 x 1000000000, more than 1e+08"),
    ("2 2 1000000000000000000000000", "size '1000000000000000000000000' is not a non-negative integer"),
    ("1000000000000000000000000 2 1", "is not a non-negative integer of at most 12 digits"),
    ("2 -2 1", "size '-2'"),
    ("2 2", "the size line needs 3 integers"),
    ("100 100 50", "more than its"),
])
def test_sizes_are_checked_before_any_allocation(tmp_path, size_line, words):
    message = refused(tmp_path, mtx(tmp_path, "big.mtx", f"%%MatrixMarket matrix coordinate real general\n"
                                                         f"{size_line}\n1 1 1.0\n"))
    assert "'big.mtx'" in message and words in message


@pytest.mark.parametrize("body, words", [
    ("1 1 1.0\n", "1 data lines, fewer than the 2"),
    ("1 1 1.0\n3 1 2.0\n", "line 4: row index '3' is not an integer in 1..2"),
    ("1 1 1.0\n1 0x2 2.0\n", "line 4: column index '0x2'"),
    ("1 1 1.0\n2 2\n", "line 4: expected 3 fields"),
])
def test_data_lines_are_checked(tmp_path, body, words):
    message = refused(tmp_path, mtx(tmp_path, "a.mtx", f"%%MatrixMarket matrix coordinate real general\n2 2 2\n{body}"))
    assert words in message


@pytest.mark.parametrize("dtype", ["<f2", "<f4", ">f4", ">f8", "<i4", ">i8", "|u1", "?"])
def test_npy_of_every_real_dtype_is_read_with_its_values(tmp_path, dtype):
    values = np.array([[1.5, 0.0, -2.0], [0.25, 3.0, 0.0]]) if np.dtype(dtype).kind == "f" else \
        np.array([[1, 0, 2], [0, 3, 1]])
    if dtype == "?":
        values = values > 0
    if np.dtype(dtype).kind == "u":
        values = np.abs(values)
    np.save(tmp_path / "a.npy", values.astype(dtype))
    A = read(tmp_path, "a.npy")
    assert A.dtype == np.float64 and A.dtype.isnative
    np.testing.assert_array_equal(A.toarray(), values.astype(np.float64))


def test_sparse_npz_of_float32_and_big_endian_members_are_read(tmp_path):
    A = sp.csr_matrix(np.array([[0.5, 0.0], [-1.25, 2.0]], dtype=np.float32))
    sp.save_npz(tmp_path / "s.npz", A)
    np.testing.assert_array_equal(read(tmp_path, "s.npz").toarray(), A.toarray().astype(float))
    np.savez(tmp_path / "m.npz", B=np.array([[1.0, 2.0], [3.0, 4.0]], dtype=">f8"))
    np.testing.assert_array_equal(read(tmp_path, "m.npz:B").toarray(), [[1, 2], [3, 4]])


@pytest.mark.parametrize("name, content", [
    ("z.mat", b""), ("z.npy", b""), ("z.npz", b""), ("z.mtx", b""),
    ("g.mat", b"MATLAB 5.0 MAT-file" + b"\x00" * 40), ("g.npy", b"\x93NUMPY\x01\x00garbage"),
    ("g.npz", b"PK\x03\x04 not really a zip"), ("g.mtx", b"\xff\xfe binary"),
])
def test_corrupt_and_empty_files_are_one_line_naming_the_file(tmp_path, name, content):
    (tmp_path / name).write_bytes(content)
    reference = name + (":A" if name.endswith((".mat",)) else "")
    message = refused(tmp_path, reference)
    assert repr(name) in message


def test_a_npy_declaring_more_than_it_holds_is_refused_before_reading(tmp_path):
    header = {"descr": "<f8", "fortran_order": False, "shape": (50000, 50000)}
    with open(tmp_path / "h.npy", "wb") as handle:
        np.lib.format.write_array_header_1_0(handle, header)
    assert "GiB limit" in refused(tmp_path, "h.npy")
    header["shape"] = (1000, 1000)
    with open(tmp_path / "t.npy", "wb") as handle:
        np.lib.format.write_array_header_1_0(handle, header)
    assert "bytes can hold" in refused(tmp_path, "t.npy")


def test_cli_one_line_exit_2_for_a_bad_matrix_file(tmp_path, capsys):
    from modelgen.fe.example import write_example

    files = write_example(tmp_path, n_disc=6, n_pad=2)
    lines = (tmp_path / "n.mtx").read_text().rstrip("\n").split("\n")
    (tmp_path / "n.mtx").write_text("\n".join(lines[:-1] + ["0x10"]) + "\n")
    assert main(["cea", str(files["coulomb"])]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "matrices.n" in err and "'0x10' is not a number" in err
