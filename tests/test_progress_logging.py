"""Progress and stage lines through ``logging``: periodic lines off a terminal, ``--quiet``
shows none, ``-v`` adds the debug lines; the default lines keep their text."""

import io
import logging
import re

import pytest

from modelgen.cli import main
from modelgen.data import synthesize
from modelgen.runtime import logs, progress
from modelgen.runtime.progress import Stages


@pytest.fixture(autouse=True)
def _default_logging():
    yield
    logs.configure(0)


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("progress") / "procedure.parquet"
    synthesize(path, n_applications=40, seed=3, duration=20.0)
    return path


def _run(stream, interval, verbosity=0, quiet=False, total=20):
    logs.configure(verbosity, stream=stream)
    stages = Stages(quiet=quiet, stream=stream, interval=interval)
    with stages.stage("monte carlo", total=total) as advance:
        for _ in range(total):
            advance(1)
    return stream.getvalue().splitlines()


def test_off_a_terminal_progress_lines_follow_the_interval():
    lines = _run(io.StringIO(), interval=0.0)
    assert lines[0] == "modelgen: monte carlo: 20 tasks"
    assert lines[-1].startswith("modelgen: monte carlo: done in ")
    middle = lines[1:-1]   # one line per advance at interval 0, the last one (20/20) left to "done"
    assert middle == [f"modelgen: monte carlo: {k}/20 tasks ({100 * k / 20:.0f} %)" for k in range(1, 20)]
    lines = _run(io.StringIO(), interval=3600.0)   # a short stage: its start and end only
    assert len(lines) == 2


def test_verbose_adds_a_line_per_tenth_and_quiet_shows_nothing():
    lines = _run(io.StringIO(), interval=3600.0, verbosity=1)
    tenths = [line for line in lines if re.search(r"\d+/20 tasks", line)]
    assert tenths == [f"modelgen: monte carlo: {k}/20 tasks ({5 * k:.0f} %)" for k in range(2, 20, 2)]
    assert _run(io.StringIO(), interval=0.0, verbosity=-1) == []
    assert _run(io.StringIO(), interval=0.0, quiet=True) == []


def test_stage_lines_are_log_records(caplog):
    logs.configure(0, stream=io.StringIO())
    with caplog.at_level(logging.INFO, logger="modelgen"):
        with Stages(stream=io.StringIO()).stage("data"):
            pass
    assert [(r.name, r.levelno) for r in caplog.records] == [("modelgen.progress", logging.INFO)]
    assert caplog.records[0].getMessage().startswith("data: done in ")


def _fit(data_file, tmp_path, capsys, *flags):
    code = main(["fit", "--data", str(data_file), "--model", "hoffmann_coulomb", "--out", str(tmp_path),
                 "--jobs", "1", *flags])
    out, err = capsys.readouterr()
    assert code == 0 and out.startswith("fitted coulomb to 40 applications")
    return err.splitlines()


def test_fit_off_a_terminal(data_file, tmp_path, capsys, monkeypatch):
    # 40 applications = 3 chunks of 16; at interval 0 every chunk but the last is a line
    monkeypatch.setattr(progress, "PROGRESS_INTERVAL", 0.0)
    err = _fit(data_file, tmp_path / "a", capsys)
    assert err == ["modelgen: fit coulomb: 1/3 chunks (33 %)", "modelgen: fit coulomb: 2/3 chunks (67 %)"]
    assert _fit(data_file, tmp_path / "b", capsys, "--quiet") == []
    verbose = _fit(data_file, tmp_path / "d", capsys, "-v")
    assert verbose[0] == "modelgen: fit coulomb: 3 chunks"
    assert verbose[-1].startswith("modelgen: fit coulomb: done in ")
    assert main(["-q", "fit", "--data", str(data_file), "--model", "hoffmann_coulomb",
                 "--out", str(tmp_path / "e"), "--jobs", "1"]) == 0
    assert capsys.readouterr().err == ""


def test_short_fit_keeps_its_output(data_file, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(progress, "PROGRESS_INTERVAL", 3600.0)
    assert _fit(data_file, tmp_path, capsys) == []
