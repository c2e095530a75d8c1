"""The overview plot (``data info --plot``) shades grey the rows of each application outside
its analysed phase, drawn over the rows of the file. The reader's trimmed counts leave out the
rows dropped as exact duplicates, so a file with rows written twice had its grey spans shifted
by the number of copies before them. The spans must lie where the clean file's lie, in time."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.data import open_procedure, synthesize
from modelgen.data.plot import plot_procedure
from test_duplicate_rows import copy_with

#: data rows (0-based, of the whole file) written twice: in application 1 two in the rows
#: trimmed before (10, 11), one analysed (300) and one trimmed after (690); in application 2
#: one trimmed before (760)
DUPLICATED = (10, 11, 300, 690, 760)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("shade")
    clean = folder / "clean.csv"
    synthesize(str(clean), n_applications=3, seed=4, duration=6.0, artefacts="realistic")
    return clean, copy_with(clean, folder / "dup.csv", DUPLICATED)


def _grey_spans(path, out, monkeypatch):
    """The grey spans the overview plot draws (in sample numbers of the file), from its axes."""
    from matplotlib.axes import Axes

    drawn = []
    original = Axes.axvspan

    def record(self, a, b, **kw):
        if kw.get("color") == "0.6":
            drawn.append((a, b))
        return original(self, a, b, **kw)

    monkeypatch.setattr(Axes, "axvspan", record)
    plot_procedure(open_procedure(path), out)
    monkeypatch.undo()
    return drawn[: len(drawn) // 3]          # the same spans on each of the three panels


def _file_times(path) -> np.ndarray:
    """The time column of every data row, read independently of the reader."""
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=0)


def _in_time(spans, times):
    """A span of rows [a, b) as the time of its first row and of the row after its last."""
    at = lambda k: times[k] if k < times.size else np.inf  # noqa: E731
    return [(float(times[a]), float(at(b))) for a, b in spans]


def test_the_file_has_trimmed_rows_and_the_copies_are_dropped(files):
    clean, dup = files
    a, b = open_procedure(clean).index, open_procedure(dup).index
    assert [s.decisions()["trimmed_before"] for s in a] == [106, 144, 89]
    assert [s.decisions()["trimmed_after"] for s in a] == [97, 38, 68]
    assert [s.preparation.n_duplicates for s in b] == [4, 1, 0]
    # the counts are of the rows without the copies: the same as the clean file's
    assert [s.decisions()["trimmed_before"] for s in b] == [106, 144, 89]


def test_grey_spans_cover_the_clean_files_spans_in_time(files, tmp_path, monkeypatch):
    clean, dup = files
    spans_clean = _grey_spans(clean, tmp_path / "clean.png", monkeypatch)
    spans_dup = _grey_spans(dup, tmp_path / "dup.png", monkeypatch)
    assert len(spans_clean) == len(spans_dup) == 6
    # the clean file: application 1 rows 0..105 and 620..716, application 2 from row 717 ...
    assert spans_clean[:2] == [(0, 106), (620, 717)]
    t_clean, t_dup = _file_times(clean), _file_times(dup)
    assert _in_time(spans_dup, t_dup) == _in_time(spans_clean, t_clean)
    # in rows of the file: application 1's before span takes its two copies (108 rows), its
    # after span starts after the analysed copy (row 620 + 3) and takes the copy of row 690
    assert spans_dup[:2] == [(0, 108), (623, 721)]
    assert spans_dup[2] == (721, 721 + 144 + 1)


def test_not_analysed_rows_of_the_preparation(files):
    _, dup = files
    prep = open_procedure(dup).index[0].preparation
    assert prep.n_rows == 717 + 4
    assert prep.not_analysed_rows() == [(0, 108), (623, 721)]
    # every row outside the spans is analysed or a copy of an analysed row
    inside = np.zeros(prep.n_rows, dtype=bool)
    for a, b in prep.not_analysed_rows():
        inside[a:b] = True
    assert int((~inside).sum()) == prep.n_analysed + 1         # + the copy of data row 300
