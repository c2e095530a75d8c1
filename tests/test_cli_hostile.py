"""Hostile command-line arguments: one line, exit status 2, and no work started.

The commands' workhorses (the study, the fit, code and docs generation) are replaced by a
function that fails the test, so each case shows that its argument is refused *before*
any work: in particular an unusable ``--out`` is found before the study runs, not after.
"""

import os
import socket

import pytest

from modelgen.cli import main
from modelgen.commands.options import max_workers


def one_line(capsys, argv, status=2) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == status and len(err) == 1 and err[0].startswith("modelgen: "), (code, err)
    return err[0]


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


RUN = [
    (["--seed", "-1"], "'--seed': -1 is not in the range"),
    (["--seed", "1e3"], "not a valid integer"),
    (["--bootstrap", "100000000"], "'--bootstrap': 100000000 is not in the range 1<=x<=100000"),
    (["--bootstrap", "0"], "'--bootstrap'"),
    (["--mc", "10000000000"], "'--mc': 10000000000 is not in the range 0<=x<=10000000"),
    (["--mc", "1.5"], "not a valid integer"),
    (["--workers", "1000"], f"'--workers': 1000 is not in the range 1<=x<={max_workers()}"),
    (["--workers", "-3"], "'--workers'"),
    (["--alphas", "nan"], "--alphas expects"),
    (["--alphas", "0,1.5"], "--alphas expects"),
    (["--alphas", ""], "--alphas expects"),
    (["--alphas", ",".join(str(i / 20) for i in range(21))], "at most 11 distinct levels"),
    (["--scheduler", "garbage://x"], "unknown protocol 'garbage'"),
    (["--scheduler", "not an address"], "is not a scheduler address"),
    (["--scheduler", "tcp://127.0.0.1:99999"], "port 99999 is outside"),
    (["--scheduler-timeout", "0"], "'--scheduler-timeout'"),
    (["--models", ""], "--models needs at least one model"),
    (["--models", "hoffmann_coulomb,,hoffmann_ostermeyer"], "--models: empty entry"),
    (["--models", "hoffmann_coulomb,hoffmann_coulomb"], "'hoffmann_coulomb' is given twice"),
    (["--models", "nope"], "unknown model 'nope'"),
    (["--models", "/nonexistent/model.toml"], "model file not found"),
    (["--models", "x" * 5000 + ".toml"], "model"),
    (["--backend", "cuda"], "'--backend'"),
    (["--columns", "mu"], "expected NAME=COLUMN"),
]


@pytest.mark.parametrize("args, message", RUN, ids=[" ".join(a)[:40] for a, _ in RUN])
def test_run_refuses_bad_options_before_any_work(guarded, capsys, tmp_path, args, message):
    line = one_line(capsys, ["run", "--out", str(tmp_path / "out"), "--quiet", *args])
    assert message in line
    assert not (tmp_path / "out").exists()
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


def test_run_refuses_a_model_given_twice_by_name_and_path(guarded, capsys, tmp_path):
    from modelgen import paths

    path = paths.models_dir() / "hoffmann_coulomb.toml"
    line = one_line(capsys, ["run", "--out", str(tmp_path / "out"), "--models", f"hoffmann_coulomb,{path}"])
    assert "are both model 'hoffmann_coulomb'" in line


def _out_cases(tmp_path):
    existing_file = tmp_path / "file.txt"
    existing_file.write_text("x")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    return {
        "root": ("/", "cannot be an output folder"),
        "dev-null": ("/dev/null", "exists and is not a folder"),
        "proc": ("/proc/modelgen-study", "cannot write beside"),
        "existing-file": (str(existing_file), "is a file"),
        "foreign-files": (str(foreign), "holds 'notes.txt', which modelgen did not write"),
        "empty-name": ("", "empty folder name"),
    }


@pytest.mark.parametrize("case", ["root", "dev-null", "proc", "existing-file", "foreign-files", "empty-name"])
def test_run_refuses_an_unusable_out_before_any_work(guarded, capsys, tmp_path, case):
    out, message = _out_cases(tmp_path)[case]
    line = one_line(capsys, ["run", "--out", out, "--quiet"])
    assert message in line and "--out" in line
    if case == "foreign-files":
        assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"


@pytest.mark.skipif(os.geteuid() == 0, reason="permission bits do not bind root")
def test_run_refuses_a_folder_whose_files_cannot_be_replaced(guarded, capsys, tmp_path):
    out = tmp_path / "study"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    out.chmod(0o555)
    try:
        assert "cannot be replaced" in one_line(capsys, ["run", "--out", str(out)])
    finally:
        out.chmod(0o755)


def test_unreachable_scheduler_is_one_line(guarded, capsys, tmp_path):
    line = one_line(capsys, ["run", "--out", str(tmp_path / "out"), "--scheduler",
                             f"tcp://127.0.0.1:{_closed_port()}", "--scheduler-timeout", "0.3"])
    assert "cannot connect to the Dask scheduler within 0.3 s" in line and "tcp://127.0.0.1:" in line
    assert not list(tmp_path.iterdir())  # the staging folder went away with the error


FIT = [
    (["--jobs", "1000"], "'--jobs': 1000 is not in the range 0<="),
    (["--jobs", "-1"], "'--jobs'"),
    (["--alpha-mu", "nan"], "'--alpha-mu': 'nan' is not a finite number"),
    (["--alpha-mu", "inf"], "'--alpha-mu'"),
    (["--alpha-T", "0"], "'--alpha-T'"),
    (["--model", "nope"], "unknown model 'nope'"),
    (["--columns", "time"], "expected NAME=COLUMN"),
]


@pytest.mark.parametrize("args, message", FIT, ids=[" ".join(a) for a, _ in FIT])
def test_fit_refuses_bad_options_before_any_work(guarded, capsys, tmp_path, args, message):
    assert message in one_line(capsys, ["fit", "--out", str(tmp_path / "out"), *args])


@pytest.mark.parametrize("command", [["fit", "--out"], ["docs", "hoffmann_coulomb", "--out"],
                                     ["generate", "hoffmann_coulomb", "--out"],
                                     ["generate", "hoffmann_coulomb", "--docs-out"]])
@pytest.mark.parametrize("case", ["dev-null", "proc", "existing-file"])
def test_output_folders_of_fit_docs_generate_are_checked_first(guarded, capsys, tmp_path, command, case):
    out, _ = _out_cases(tmp_path)[case]
    line = one_line(capsys, [*command, out])
    assert command[-1] in line and any(text in line for text in (
        "not a folder", "cannot write into", "cannot write beside", "is a file"))


@pytest.mark.parametrize("argv", [["--bogus"], ["frobnicate"], ["run", "--bogus"], ["data", "synth"]])
def test_usage_errors_are_one_line(capsys, argv):
    one_line(capsys, argv)


# --------------------------------------------------------------------------- executors


def test_a_dying_worker_is_a_recorded_reason_or_one_line():
    from modelgen.errors import ExecutionError
    from modelgen.runtime.executor import ProcessExecutor

    with ProcessExecutor(2) as executor:
        out = executor.map(os._exit, [3, 4], on_error=lambda item, exc: f"failed {item}: {type(exc).__name__}")
    assert out == ["failed 3: BrokenProcessPool", "failed 4: BrokenProcessPool"]
    with ProcessExecutor(1) as executor, pytest.raises(ExecutionError, match="BrokenProcessPool") as info:
        executor.map(os._exit, [3])
    assert info.value.exit_code == 1 and "\n" not in str(info.value)


def test_a_failed_identification_chunk_becomes_failed_records():
    from types import SimpleNamespace

    from modelgen.uq.tasks import failed_chunk

    task = ({"hoffmann_coulomb": None, "hoffmann_ostermeyer": None}, [SimpleNamespace(id=7), SimpleNamespace(id=8)],
            (0.0, 1.0), None)
    records = failed_chunk(task, MemoryError("worker ran out of memory"))
    assert [(r.model, r.application, r.status) for r in records] == [
        ("hoffmann_coulomb", 7, "failed"), ("hoffmann_ostermeyer", 7, "failed"),
        ("hoffmann_coulomb", 8, "failed"), ("hoffmann_ostermeyer", 8, "failed")]
    assert records[0].reason == "worker failed: MemoryError: worker ran out of memory"


def test_no_command_prints_the_help(capsys):
    assert main([]) == 0
    out = capsys.readouterr()
    assert out.out.startswith("Usage: modelgen") and "run" in out.out and out.err == ""
