"""Sixth hostile round: every command and every output, written from README.md, docs/*.md and
each command's --help alone. Output paths (a file of the user's is never overwritten),
nothing dropped or claimed without the data for it, degenerate but legal inputs.
"""


from modelgen.cli import main


def _one_line(capsys, argv) -> str:
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


# ----------------------------------------------------------------------------- data synth --out


def test_data_synth_never_overwrites_a_csv_edited_after_it_wrote_it(capsys, tmp_path):
    """A CSV carries no metadata: its truth file beside it alone said "written by modelgen",
    so a synthetic CSV the user had edited (a row added, a lab export saved under its name)
    was overwritten by the next `data synth --out` of that name. The truth file now records
    the CSV's SHA-256: the unchanged CSV is still replaced, an edited one never."""
    out = tmp_path / "proc.csv"
    argv = ["data", "synth", "--out", out, "--applications", "2", "--duration", "2", "--artefacts", "none"]
    assert main([str(a) for a in argv]) == 0
    assert main([str(a) for a in argv + ["--seed", "1"]]) == 0   # its own, unchanged: replaced
    capsys.readouterr()
    edited = out.read_text() + "99,2,0.4,100,100,1\n"
    out.write_text(edited)
    line = _one_line(capsys, argv + ["--seed", "2"])
    assert "proc.csv" in line and "never overwrites a file of yours" in line
    assert out.read_text() == edited
