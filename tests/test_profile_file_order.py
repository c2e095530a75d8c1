"""Files of a folder or a glob pattern are read in natural order: a rig that numbers its
exports without leading zeros (``Bremsung_1.csv`` … ``Bremsung_12.csv``) wrote them in the
order 1, 2, …, 12, and the applications are numbered (and the procedure ordered) that way.
By name, ``Bremsung_10.csv`` came second: application 2 was the tenth braking, and every
order-dependent result (the bootstrap blocks, the sequence model) read a shuffled procedure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from modelgen.data import open_profiled
from modelgen.data.profiled import resolve_files

PROFILE = """
[file]
separator = ";"
pattern = "*.csv"
[applications]
split = "file"
[columns]
time = { column = "t" }
mu = { column = "f" }
normal_force = { column = "Fn" }
"""


def _write(folder: Path, k: int) -> None:
    t = np.arange(200) * 0.01 + 100.0 * k
    mu = np.full(200, 0.3) + 0.001 * k + 0.0001 * np.sin(np.arange(200))
    rows = "\n".join(f"{a:.2f};{b:.6f};100" for a, b in zip(t, mu))
    (folder / f"Bremsung_{k}.csv").write_text(f"t;f;Fn\n{rows}\n")


def test_folder_read_in_natural_order(tmp_path):
    data = tmp_path / "exports"
    data.mkdir()
    for k in (10, 2, 1, 12, 11, 3):
        _write(data, k)
    (tmp_path / "rig.toml").write_text(PROFILE)
    proc = open_profiled(str(tmp_path / "rig.toml"), str(data))
    assert [a.source for a in proc.index] == [f"Bremsung_{k}.csv" for k in (1, 2, 3, 10, 11, 12)]
    means = [float(np.mean(a.mu)) for a in proc.applications()]
    assert np.allclose(means, [0.3 + 0.001 * k for k in (1, 2, 3, 10, 11, 12)], atol=1e-5)
    by_pattern = resolve_files(str(data / "*.csv"))
    assert [p.name for p in by_pattern] == [f"Bremsung_{k}.csv" for k in (1, 2, 3, 10, 11, 12)]


def test_natural_key_keeps_padded_names_in_name_order():
    from modelgen.data.profiled import natural_key

    names = ["HT-2n-6-4 2_001.csv", "HT-2n-6-4 2_002.csv", "HT-2n-6-4 2_050.csv", "a01.csv", "a1.csv", "b.csv"]
    assert sorted(names, key=lambda n: natural_key(Path(n))) == sorted(names)
    assert sorted(["r10", "r9", "r100", "r1"], key=lambda n: natural_key(Path(n))) == ["r1", "r9", "r10", "r100"]


def test_a_folder_leaves_hidden_files_out_as_a_pattern_does(tmp_path):
    """A folder copied from a Mac holds an AppleDouble file ``._Bremsung_1.csv`` beside each
    export (binary resource data). The folder read took it as an export and stopped ("no
    header line with the profile's columns"), where the pattern ``exports/*.csv`` skipped it."""
    data = tmp_path / "exports"
    data.mkdir()
    for k in (1, 2):
        _write(data, k)
        (data / f"._Bremsung_{k}.csv").write_bytes(b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        ")
    (tmp_path / "rig.toml").write_text(PROFILE)
    by_folder = open_profiled(str(tmp_path / "rig.toml"), str(data))
    by_pattern = open_profiled(str(tmp_path / "rig.toml"), str(data / "*.csv"))
    assert [a.source for a in by_folder.index] == [a.source for a in by_pattern.index] \
        == ["Bremsung_1.csv", "Bremsung_2.csv"]
