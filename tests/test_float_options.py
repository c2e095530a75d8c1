"""Every float option refuses nan and inf in one line with exit status 2, before any work
(click's FloatRange lets nan through: every comparison with nan is false)."""

import pytest

from modelgen.cli import main

CASES = [
    (["run", "--brake-frequency", "nan"], "--brake-frequency"),
    (["run", "--brake-frequency", "inf"], "--brake-frequency"),
    (["run", "--max-gap", "nan"], "--max-gap"),
    (["run", "--max-gap", "inf"], "--max-gap"),
    (["run", "--contact-threshold", "nan"], "--contact-threshold"),
    (["fit", "--model", "hoffmann_coulomb", "--max-gap", "nan"], "--max-gap"),
    (["simulate", "coulomb", "--inputs", "x.csv", "--rtol", "nan"], "--rtol"),
    (["simulate", "coulomb", "--inputs", "x.csv", "--atol", "inf"], "--atol"),
]


@pytest.mark.parametrize("argv, option", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_nan_and_inf_are_refused_in_one_line(guarded, capsys, tmp_path, argv, option):
    code = main([*argv, *(["--out", str(tmp_path / "out")] if argv[0] in ("run", "fit") else [])])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and option in err[0]
    assert not (tmp_path / "out").exists()
