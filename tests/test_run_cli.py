"""``modelgen run`` user mistakes: one line, exit status 2, nothing half-written."""

import pytest

from modelgen.cli import main


@pytest.mark.parametrize("args, message", [
    (["--models", "nope"], "unknown model 'nope'"),
    (["--data", "/nonexistent/procedure.parquet"], "no such file"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "either --workers or --scheduler"),
    (["--workers", "0"], "'--workers': 0 is not in the range"),
    (["--alphas", "0,2"], "--alphas expects"),
    (["--columns", "mu"], "expected NAME=COLUMN"),
    (["--mc", "-1"], "'--mc': -1 is not in the range"),
])
def test_user_mistakes_exit_2(args, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--out", str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("modelgen: ") and message in err[0]
    assert not out.exists() or not any(out.iterdir())


def test_progress_lines_without_tty():
    import io

    from modelgen.runtime import logs
    from modelgen.runtime.progress import Stages

    stream = io.StringIO()
    logs.configure(stream=stream)
    stages = Stages(stream=stream)
    with stages.stage("identification", total=3) as advance:
        for _ in range(3):
            advance(1)
    text = stream.getvalue().splitlines()
    assert text[0] == "modelgen: identification: 3 tasks"
    assert text[1].startswith("modelgen: identification: done in ")
    assert set(stages.timings) == {"identification"}
    quiet = Stages(quiet=True, stream=io.StringIO())
    with quiet.stage("x", total=2):
        pass
    assert quiet.stream.getvalue() == ""
    logs.configure()


def test_progress_bar_on_a_terminal():
    import io

    from modelgen.runtime.progress import Stages

    class Tty(io.StringIO):
        def isatty(self):
            return True

    from modelgen.runtime import logs

    stream = Tty()
    logs.configure(stream=stream)
    stages = Stages(stream=stream)
    with stages.stage("identification", total=4) as advance:
        for _ in range(4):
            advance(1)
    text = stream.getvalue()
    assert "identification:   0%" in text and "0/4" in text    # the tqdm bar
    assert "identification: 4 tasks" not in text               # no plain line on a terminal
    assert text.rstrip().splitlines()[-1].startswith("modelgen: identification: done in ")
    logs.configure()
