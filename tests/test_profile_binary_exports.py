"""A folder of exports that holds binary files (one Parquet file per braking, an Excel
workbook, a gzip-compressed CSV) read through a reading profile. A Parquet file was read as
text and refused with "not utf-8 text (byte 0xa0 at offset 7); set [file] encoding in the
profile" -- advice that cannot help: with encoding = "latin-1" the bytes decode to something
and the message became a missing header. Each is named for what it is now, in one line."""

from __future__ import annotations

import gzip

import numpy as np
import pandas as pd
import pytest

from modelgen.cli import main

PROFILE = """
[file]
pattern = "{pattern}"
{encoding}
[applications]
split = "file"
[columns]
time = {{ column = "time" }}
mu = {{ column = "mu" }}
"""

TABLE = pd.DataFrame({"time": np.arange(200) * 0.01, "mu": np.full(200, 0.4)})


def _write(folder, kind):
    folder.mkdir()
    if kind == "parquet":
        TABLE.to_parquet(folder / "b1.parquet")
        return "*.parquet", "Parquet file"
    if kind == "gzip":
        (folder / "b1.csv").write_bytes(gzip.compress(TABLE.to_csv(index=False).encode()))
        return "*.csv", "gzip-compressed"
    (folder / "b1.csv").write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)      # a zip archive's head
    return "*.csv", "zip archive"


@pytest.mark.parametrize("encoding", ["", 'encoding = "latin-1"'])
@pytest.mark.parametrize("kind", ["parquet", "gzip", "zip"])
def test_a_binary_file_in_a_folder_of_exports_is_named_for_what_it_is(tmp_path, capsys, kind, encoding):
    pattern, what = _write(tmp_path / "exports", kind)
    (tmp_path / "rig.toml").write_text(PROFILE.format(pattern=pattern, encoding=encoding))
    code = main(["data", "info", "--profile", str(tmp_path / "rig.toml"), str(tmp_path / "exports")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and what in err[0] and "encoding" not in err[0], err
    assert "b1." in err[0], err
