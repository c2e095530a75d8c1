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


def test_console_gives_p_stable_given_data_where_identification_uncertainty_was_propagated(capsys):
    from modelgen.commands.run import _echo_results

    sampling = {"level": 0.95, "lo": 0.19, "hi": 0.45, "from": "sequence model", "model": {"memory": 45.8}}
    base = {"p_stable": {"nominal": 0.321, "min": 0.286, "max": 0.386}, "sampling": sampling,
            "bootstrap": {"block_length": 35}, "n_applications": 461, "n_failed": 0}
    pooled = {**base, "pooling": {"p_stable": {"expected": 0.3263, "level": 0.95, "lo": 0.3147, "hi": 0.3378}}}
    _echo_results({"results": {"rich": pooled, "plain": base}, "data": {}}, "out", 7.0)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("rich: P(stable) = 0.3210  [0.2860, 0.3860] (alpha = 0), 95 % CI 0.1900..0.4500")
    assert lines[1].startswith("rich: P(stable | data) = 0.3263, 95 % 0.3147..0.3378 (each application's")
    assert lines[2].startswith("plain: P(stable) = ")
    assert not any(x.startswith("plain: P(stable | data)") for x in lines)
    assert lines[-1] == "report: out/report.html  (7.0 s)"
