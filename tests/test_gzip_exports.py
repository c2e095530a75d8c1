"""Rig software and archives keep exports gzip-compressed (``run.csv.gz``): the reader
refused them as an unknown file type '.gz'. A ``.csv.gz``, ``.txt.gz``, ``.tsv.gz`` is read
as the delimited text it compresses, with the same sniffing (separator, decimal comma, units
row, a ``sep=`` line): the arrays are identical to the uncompressed file's."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.data import open_procedure

N = 200


def _text(sep=",", decimal=".", units=False, sep_line=False):
    t = np.arange(N) * 0.01
    lines = ["sep=;"] if sep_line else []
    lines.append(sep.join(["time", "application", "mu", "temperature", "normal_force", "velocity"]))
    if units:
        lines.append(sep.join(["s", "-", "-", "°C", "N", "m/s"]))
    for app in (1, 2):
        for i in range(N):
            row = [f"{app * 10 + t[i]:.2f}", str(app), f"{0.4 + 0.01 * np.sin(5 * t[i] + app):.6f}",
                   f"{100 + 0.05 * i:.3f}", f"{150 + app:.1f}", f"{2 + 0.001 * i:.4f}"]
            lines.append(sep.join(v.replace(".", decimal) for v in row))
    return "\n".join(lines) + "\n"


def _arrays(path):
    proc = open_procedure(path)
    return [(a.id, a.status, {k: getattr(a, k).copy() for k in ("time", "mu", "temperature", "normal_force",
                                                               "velocity")}) for a in proc.applications()]


@pytest.mark.parametrize("suffix, layout", [
    (".csv", {}), (".txt", {"sep": ";", "decimal": ",", "units": True}),
    (".tsv", {"sep": "\t"}), (".csv", {"sep": ";", "sep_line": True}),
])
def test_a_gzip_export_reads_as_the_uncompressed_file(tmp_path, suffix, layout):
    text = _text(**layout)
    plain = tmp_path / f"rig{suffix}"
    plain.write_text(text, encoding="utf-8")
    packed = tmp_path / f"rig{suffix}.gz"
    packed.write_bytes(gzip.compress(text.encode("utf-8")))
    want, got = _arrays(plain), _arrays(packed)
    assert [(i, s) for i, s, _ in got] == [(1, "ok"), (2, "ok")] == [(i, s) for i, s, _ in want]
    for (_, _, a), (_, _, b) in zip(want, got):
        for name in a:
            assert np.array_equal(a[name], b[name], equal_nan=True), name
    # against the values as written: application 2's normal force 152 N, its first mu
    assert np.all(got[1][2]["normal_force"] == 152.0)
    assert got[0][2]["mu"][0] == pytest.approx(round(0.4 + 0.01 * np.sin(1.0), 6), abs=1e-12)


def test_data_info_and_a_broken_archive(tmp_path, capsys):
    packed = tmp_path / "rig.csv.gz"
    packed.write_bytes(gzip.compress(_text().encode()))
    assert main(["data", "info", str(packed), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_applications"] == 2
    broken = tmp_path / "cut.csv.gz"
    broken.write_bytes(packed.read_bytes()[:40])
    assert main(["data", "info", str(broken)]) == 2
    err = capsys.readouterr().err.strip()
    assert "cut.csv.gz" in err and "\n" not in err and "Traceback" not in err
    other = tmp_path / "rig.json.gz"
    other.write_bytes(gzip.compress(b"{}"))
    assert main(["data", "info", str(other)]) == 2
    assert "unknown file type '.gz'" in capsys.readouterr().err
