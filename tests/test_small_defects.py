"""Small user-facing defects: each test fails on the code before its fix."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import modelgen
from modelgen import model as model_module
from modelgen.errors import UserError

MODELS = Path(modelgen.__file__).resolve().parent / "models"


def _copy_models(folder: Path) -> Path:
    folder.mkdir(parents=True)
    for name in ("hoffmann.toml", "coulomb.toml", "hoffmann_coulomb.toml"):
        shutil.copy(MODELS / name, folder / name)
    return folder / "hoffmann_coulomb.toml"


def test_a_cached_derivation_names_the_file_loaded_not_the_first_builders(tmp_path, monkeypatch):
    """Build the derivation from a copy in A (another process, so the disk cache is what
    is shared), load an identical copy in B: B's messages name B's law file."""
    from modelgen.identify.base import FitOptions, prepare
    from modelgen.identify.fit import choose_strategy

    first, second = _copy_models(tmp_path / "A"), _copy_models(tmp_path / "B")
    env = {**os.environ, "MODELGEN_CACHE_DIR": str(tmp_path / "cache")}
    code = "import sys, modelgen; m = modelgen.load_model(sys.argv[1]); m.symbolic; m.facts"
    subprocess.run([sys.executable, "-c", code, str(first)], check=True, env=env)
    monkeypatch.setenv("MODELGEN_CACHE_DIR", env["MODELGEN_CACHE_DIR"])
    try:
        model_module._MEMORY.clear()
        loaded = modelgen.load_model(second)
        assert model_module.cache_path(loaded.spec).is_file()
        law_file = str(tmp_path / "B" / "coulomb.toml")
        assert loaded.facts.source == law_file
        assert loaded.symbolic.friction_law.source == law_file
        with pytest.raises(UserError) as raised:
            choose_strategy(prepare(loaded.facts), FitOptions(strategy="equation-error"))
        assert str(raised.value).startswith(law_file + ": ")
        assert str(tmp_path / "A") not in str(raised.value)
        # both copies loaded in one process keep their own file names
        again = modelgen.load_model(first)
        assert again.facts.source == str(tmp_path / "A" / "coulomb.toml")
        assert loaded.facts.source == law_file
    finally:
        model_module._MEMORY.clear()


def _file_with_a_failed_application(folder: Path) -> tuple[Path, dict]:
    """A plain file of 3 applications, the 2nd failed (a repeated time stamp) and holding
    values far outside the others'; returns the path and the ok applications' truth."""
    import numpy as np
    import pandas as pd

    rng = np.random.default_rng(4)
    frames, ok_rows = [], 0
    for app, (n, mu) in enumerate(((400, 0.40), (900, 0.80), (300, 0.30)), start=1):
        t = np.arange(n) / 100.0 + 10.0 * app
        force = 5000.0 if app == 2 else 200.0 * app
        frame = pd.DataFrame({"time": t, "application": app, "mu": mu + 0.001 * rng.standard_normal(n),
                              "temperature": 100.0 + 10 * app, "normal_force": force, "velocity": 1.0})
        if app == 2:
            frame.loc[500, "time"] = frame.loc[499, "time"]
        else:
            ok_rows += n
        frames.append(frame)
    path = folder / "failed.csv"
    pd.concat(frames).to_csv(path, index=False)
    return path, {"rows": 1600, "analysed": ok_rows}


def test_data_info_describes_the_analysed_samples_of_the_ok_applications(tmp_path):
    import json

    from click.testing import CliRunner

    from modelgen.cli import cli as main

    path, truth = _file_with_a_failed_application(tmp_path)
    result = CliRunner().invoke(main, ["data", "info", str(path), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    assert (info["n_ok"], info["n_failed"]) == (2, 1)
    assert info["n_rows"] == truth["rows"] and info["n_samples"] == truth["analysed"] == 700
    assert info["ranges"]["normal_force"] == [200.0, 600.0]
    assert info["ranges"]["mu"][1] < 0.45                               # the failed application's 0.8 is left out
    assert info["ranges"]["temperature"] == [110.0, 130.0]
    assert info["duration_s"]["max"] == pytest.approx(4.0) and info["duration_s"]["min"] == pytest.approx(3.0)
    text = CliRunner().invoke(main, ["data", "info", str(path)]).output
    assert "samples       700 analysed in 2 ok applications (1,600 rows in the file)" in text


@pytest.mark.parametrize("dangling", [False, True])
def test_plot_onto_a_symlink_names_the_link_as_the_reason(tmp_path, capsys, dangling):
    """A link to a figure modelgen wrote is refused for being a link, not as a user's file."""
    from modelgen.cli import main
    from modelgen.runtime.provenance import is_modelgen_figure

    path, _ = _file_with_a_failed_application(tmp_path)
    figure = tmp_path / "overview.png"
    assert main(["data", "info", str(path), "--plot", str(figure)]) == 0
    assert is_modelgen_figure(figure)
    link = tmp_path / "link.png"
    link.symlink_to(tmp_path / "gone.png" if dangling else figure)
    before = figure.read_bytes()
    capsys.readouterr()
    assert main(["data", "info", str(path), "--plot", str(link)]) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and line.startswith(f"modelgen: {link}: --plot: is a symbolic link")
    assert "not a figure modelgen wrote" not in line
    assert ("which does not exist" in line) == dangling
    assert figure.read_bytes() == before and link.is_symlink()


def test_cea_default_batch_of_a_large_cluster_is_clamped_to_the_option_maximum(monkeypatch, capsys):
    """A Dask cluster of 100 workers: the default --batch is 64 (the option's documented
    maximum), not 100; a given --batch still counts."""
    import modelgen.fe.cea as fe_cea
    import modelgen.runtime.executor as executor_module
    from modelgen.cli import main

    class Cluster(executor_module.Executor):
        workers = 100

    seen = []

    class Recorded(fe_cea.CEAOptions):
        def __init__(self, *args, **kwargs):
            seen.append(kwargs["batch"])
            raise UserError("options recorded")

    monkeypatch.setattr(executor_module, "make_executor", lambda workers, scheduler: Cluster())
    monkeypatch.setattr(fe_cea, "CEAOptions", Recorded)
    model = str(Path(__file__).parent / "data" / "fe_hoffmann" / "hoffmann_matrix_coulomb.toml")
    assert main(["cea", model]) == 2
    assert main(["cea", model, "--batch", "3"]) == 2
    assert seen == [64, 3]
    assert main(["cea", model, "--batch", "65"]) == 2 and "1<=x<=64" in capsys.readouterr().err
    help_text = capsys.readouterr().out if main(["cea", "--help"]) == 0 else ""
    assert "at most 64" in " ".join(help_text.split())


@pytest.mark.parametrize("command", ["docs", "generate"])
def test_docs_and_generate_refuse_one_model_given_twice_as_run_does(tmp_path, capsys, command):
    from modelgen.cli import main

    out = tmp_path / "out"
    model_file = str(MODELS / "hoffmann_coulomb.toml")
    for args, needle in ((["hoffmann_coulomb", "hoffmann_coulomb"], "MODEL: 'hoffmann_coulomb' is given twice"),
                         (["hoffmann_coulomb", model_file],
                          f"MODEL: {model_file!r} and 'hoffmann_coulomb' are both model 'hoffmann_coulomb'")):
        capsys.readouterr()
        assert main([command, *args, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err == f"modelgen: {needle}"
        assert not out.exists()
    capsys.readouterr()
    assert main(["run", "--models", "hoffmann_coulomb,hoffmann_coulomb", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == "modelgen: --models: 'hoffmann_coulomb' is given twice"


@pytest.mark.parametrize("command", ["run", "fit"])
def test_subcommands_take_the_short_verbosity_options_the_group_takes(tmp_path, capsys, command):
    """`-q` where `--quiet` works, `-v` where `--verbose` works: the group and run / fit alike."""
    from modelgen.cli import main
    from modelgen.runtime import logs

    assert main([command, "--help"]) == 0
    text = capsys.readouterr().out
    assert "-q, --quiet" in text and "-v, --verbose" in text
    missing = str(tmp_path / "missing.csv")
    try:
        for flag, level in (("-q", -1), ("--quiet", -1), ("-v", 1), ("--verbose", 1)):
            logs.configure(0)
            args = ["--models" if command == "run" else "--model", "hoffmann_coulomb", "--data", missing,
                    "--out", str(tmp_path / "out")]
            status = main([command, flag, *args])
            err = capsys.readouterr().err
            assert status == 2 and "No such option" not in err, err
            assert logs.verbosity() == level, (flag, err)
    finally:
        logs.configure(0)


def test_counts_in_console_messages_agree_with_their_number(tmp_path, capsys):
    """"1 application", "1 task", "1 row": no "1 applications"."""
    import io

    from modelgen.cli import main
    from modelgen.runtime import logs
    from modelgen.runtime.progress import Stages
    from modelgen.runtime.wording import count, plural

    assert [count(n, "application") for n in (0, 1, 2, 12961)] == \
        ["0 applications", "1 application", "2 applications", "12,961 applications"]
    assert plural(1, "analysis") == "analysis" and plural(3, "analysis") == "analyses"
    assert plural(2, "eigenvalue") == "eigenvalues" and plural(2, "factorization") == "factorizations"

    stream = io.StringIO()
    try:
        logs.configure(0, stream=stream)
        with Stages(stream=stream, interval=0.0).stage("monte carlo", total=1) as advance:
            advance(1)
    finally:
        logs.configure(0)
    assert stream.getvalue().splitlines()[0] == "modelgen: monte carlo: 1 task"

    out = tmp_path / "one.csv"
    assert main(["data", "synth", "--out", str(out), "--applications", "1", "--duration", "10"]) == 0
    text = capsys.readouterr().out
    assert "(1 application, " in text and "1 applications" not in text
    assert main(["data", "info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "analysed in 1 ok application (" in text and "of the 1 ok application)" in text
    assert "1 applications" not in text and "application(s)" not in text
