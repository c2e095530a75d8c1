"""Rig software writes delimited text as .txt, .tsv or .dat as often as .csv; a plain file
with such a suffix is read as the CSV it is (the separator, decimal comma and units row are
sniffed the same way), where it was refused as "unknown file type".
"""

import numpy as np
import pytest
from cli_checks import one_line_refusal
from test_hostile_round8_data import _lines, _procedure

from modelgen.data import open_procedure

HEADER = "time\tapplication\tmu\ttemperature\tnormal_force\tvelocity"
UNITS = "s\t-\t-\t°C\tN\tm/s"


def _export(path, rows):
    lines = [line.replace(".", ",") for line in _lines(rows, sep="\t")]
    path.write_text("\n".join([HEADER, UNITS, *lines]) + "\n", encoding="utf-8-sig")
    return path


@pytest.mark.parametrize("suffix", [".txt", ".tsv", ".dat", ".TXT"])
def test_a_tab_separated_export_reads_the_same_under_every_text_suffix(tmp_path, suffix):
    rows, means = _procedure(n_app=3)
    reference = list(open_procedure(_export(tmp_path / "a.csv", rows)).applications())
    other = list(open_procedure(_export(tmp_path / f"a{suffix}", rows)).applications())
    assert [a.status for a in other] == ["ok"] * 3
    for a, b in zip(reference, other):
        for column in ("time", "mu", "temperature", "normal_force", "velocity"):
            np.testing.assert_array_equal(getattr(a, column), getattr(b, column))
    np.testing.assert_allclose([np.mean(a.mu) for a in other], means, atol=2e-3)


def test_other_suffixes_are_still_refused_in_one_line(tmp_path, capsys):
    path = tmp_path / "a.xlsx"
    path.write_bytes(b"PK\x03\x04")
    err = one_line_refusal(capsys, ["data", "info", path])
    assert ("unknown file type '.xlsx' (expected .parquet or .pq, or delimited text: .csv, .txt, .tsv, .dat, "
            "also gzip-compressed: .csv.gz, ...)") in err
