"""A file that no application of survives the reader because its time column is in
milliseconds: the one-line refusal of ``run`` says so, not only "missing samples" (``fit``
prints the reader's note before its refusal).

At 100 Hz in ms the sampling step reads as 10 s; a logger's dropout of a few samples is then
longer than the 0.5 s gap rule and fails every application as "missing samples", and the
refusal said nothing more, while ``data info``
already noted the step and the reading profile's time unit (docs/data.md).
"""

import numpy as np
from cli_checks import one_line_refusal
from test_hostile_round8_data import _csv, _procedure


def test_a_millisecond_time_column_is_named_in_the_refusal(tmp_path, capsys):
    rows, _ = _procedure(n_app=3)
    for k in (1, 2, 3):                                 # a dropout of 3 samples in each loaded phase
        first = np.flatnonzero(rows[:, 1] == k)[200]
        rows[first:first + 3, 2] = np.nan
    path = _csv(tmp_path / "ms.csv", rows, time_factor=1000.0)
    err = one_line_refusal(capsys, ["run", "--quiet", "--data", path, "--out", tmp_path / "out"])
    assert "ms.csv" in err and "no usable application out of 3" in err
    assert "sampling step 10 s (0.1 Hz), the time column read in seconds" in err
    assert 'a reading profile with the time unit "ms"' in err
    assert not (tmp_path / "out").exists()


def test_a_file_refused_for_another_reason_gets_no_time_unit_note(tmp_path, capsys):
    rows, _ = _procedure(n_app=2, seconds=0.5)          # 50 samples each: too short, in seconds
    err = one_line_refusal(capsys, ["run", "--quiet", "--data", _csv(tmp_path / "short.csv", rows),
                                    "--out", tmp_path / "o"])
    assert "too short" in err and "time unit" not in err and "sampling step" not in err
