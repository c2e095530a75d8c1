"""A single-valued option given twice is refused in one line, exit 2: click keeps the last
value silently, so ``run --models a --models b`` ran ``b`` alone."""

import pytest

from modelgen.cli import main


@pytest.mark.parametrize("argv, option", [
    (["run", "--models", "hoffmann_coulomb", "--models", "hoffmann_ostermeyer"], "--models"),
    (["run", "--seed", "1", "--seed=2"], "--seed"),
    (["data", "synth", "--out", "x.parquet", "--seed", "1", "--seed", "2"], "--seed"),
    (["fit", "d.csv", "--strategy", "auto", "--strategy", "output-error"], "--strategy"),
])
def test_a_repeated_single_option_is_refused(capsys, tmp_path, monkeypatch, argv, option):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"option {option} is given more than once" in err
    assert not any(tmp_path.iterdir())                    # refused before any work


def test_options_that_take_several_values_may_repeat(tmp_path, capsys):
    inputs = tmp_path / "inputs.csv"
    inputs.write_text("time,v_r\n0,0.1\n1,0.1\n2,0.2\n")
    out = tmp_path / "trace.csv"
    assert main(["simulate", "ratestate.toml", "--inputs", str(inputs), "--set", "a=0.011", "--set", "b=0.02",
                 "--out", str(out)]) == 0
    assert out.is_file() and len(out.read_text().splitlines()) == 4
