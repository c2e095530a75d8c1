"""A CSV file whose only data row is empty (``,,,,,,``) under a header with a column the study
does not read ended in a traceback (IndexError in the application split: the batch of its
empty rows, dropped, held no row); it is refused in one line, 'no data rows', exit 2."""

from __future__ import annotations

import pytest

from modelgen.cli import main
from modelgen.data import open_procedure
from modelgen.errors import DataFileError

HEADER = "time,application,mu,temperature,normal_force,velocity"


@pytest.mark.parametrize("extra", [",COF", ""])
def test_only_empty_rows_is_no_data_rows(tmp_path, capsys, extra):
    path = tmp_path / "empty.csv"
    fields = HEADER.count(",") + 1 + extra.count(",")
    path.write_text(HEADER + extra + "\n" + "," * (fields - 1) + "\n")
    with pytest.raises(DataFileError, match=r"empty\.csv: no data rows$"):
        open_procedure(path)
    assert main(["data", "info", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith("no data rows"), err
