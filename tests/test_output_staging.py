"""Output folders survive faults: a run writes into a staging folder and swaps it in at the end.

A run killed part-way (SIGKILL: no clean-up at all; SIGTERM: clean-up runs) leaves the
output folder exactly as it was; the next run removes the dead run's staging folder.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from modelgen.runtime.atomic import StagedFolder, recover_stale
from modelgen.errors import UserError
from modelgen.runtime.provenance import MARKER, marker_text

PREVIOUS = {"summary.json": '{"previous": true}\n', "applications.csv": "model,application\n",
            "cdf_old_model.png": "png of a model no longer studied"}


def previous_run(folder: Path) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in PREVIOUS.items():
        (folder / name).write_text(text)
    (folder / MARKER).write_text(marker_text(folder, "run"))
    return snapshot(folder)


def snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def staging_left(parent: Path) -> list:
    return [p.name for p in parent.iterdir() if ".staging-" in p.name or ".old-" in p.name]


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_commit_replaces_the_folder_as_a_whole(tmp_path):
    out = tmp_path / "study"
    previous_run(out)
    with StagedFolder(out, "run") as staging:
        (staging.path / "summary.json").write_text("new")
        assert {k: v for k, v in snapshot(out).items() if k != MARKER} == {k: v.encode() for k, v in PREVIOUS.items()}
    assert set(snapshot(out)) == {"summary.json", MARKER}  # the stale figure went with the old folder
    assert (out / "summary.json").read_text() == "new"
    assert staging_left(tmp_path) == []


def test_a_failure_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "study"
    before = previous_run(out)
    with pytest.raises(RuntimeError), StagedFolder(out, "run") as staging:
        (staging.path / "summary.json").write_text("half")
        raise RuntimeError("the study failed")
    assert snapshot(out) == before and staging_left(tmp_path) == []


def test_stale_staging_of_a_dead_run_is_removed_and_a_moved_folder_restored(tmp_path):
    from modelgen.runtime.atomic import _host

    pid = _dead_pid()
    out = tmp_path / "study"
    dead = tmp_path / f".study.staging-{_host()}-{pid}-abc123"
    dead.mkdir()
    (dead / "summary.json").write_text("half-written")
    alive = tmp_path / f".study.staging-{_host()}-{os.getpid()}-def456"  # a live run: left alone
    alive.mkdir()
    aside = tmp_path / f".study.old-{_host()}-{pid}-ghi789"  # a dead run moved the old folder aside
    aside.mkdir()
    (aside / "summary.json").write_text("previous")
    recover_stale(out)
    assert not dead.exists() and alive.exists()
    assert (out / "summary.json").read_text() == "previous" and not aside.exists()


def test_a_folder_with_foreign_files_is_refused(tmp_path):
    out = tmp_path / "home"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    with pytest.raises(UserError, match="holds 'thesis.tex', which modelgen did not write"):
        StagedFolder(out, "run")
    assert (out / "thesis.tex").read_text() == "years of work" and staging_left(tmp_path) == []


def _procedure_csv(path: Path, n_apps: int = 48, n_samples: int = 400, rate: float = 100.0) -> Path:
    """A small rig-like CSV (COF around 0.4, constant load and speed) for a Coulomb study."""
    rng = np.random.default_rng(5)
    rows = ["time,application,mu,temperature,normal_force,velocity"]
    t = np.arange(n_samples) / rate
    for app in range(1, n_apps + 1):
        mu = 0.4 + 0.02 * np.sin(t + app) + 0.002 * rng.standard_normal(n_samples)
        temp = 60.0 + 2.0 * t
        rows += [f"{ti:.3f},{app},{m:.5f},{T:.3f},1000,1.0" for ti, m, T in zip(t + 10.0 * app, mu, temp)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_run_killed_part_way_leaves_the_folder_as_it_was(tmp_path, sig):
    data = _procedure_csv(tmp_path / "procedure.csv")
    out = tmp_path / "study"
    before = previous_run(out)
    command = [sys.executable, "-m", "modelgen", "run", "--data", str(data), "--models", "hoffmann_coulomb",
               "--out", str(out), "--bootstrap", "20"]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                               env={**os.environ, "MPLBACKEND": "Agg"})
    killed_running = False
    deadline = time.monotonic() + 120
    for line in process.stderr:  # progress lines: kill as the report stage starts writing figures
        if "bias example: done" in line or time.monotonic() > deadline:
            killed_running = process.poll() is None
            process.send_signal(sig)
            break
    process.wait(timeout=60)
    if killed_running:
        assert process.returncode in (-sig, 128 + sig)
        assert snapshot(out) == before
        left = staging_left(tmp_path)
        assert left == [] if sig == signal.SIGTERM else len(left) == 1  # SIGTERM cleans up, SIGKILL cannot
    else:  # the machine was fast enough to finish first: then the folder is complete
        assert process.returncode == 0 and "report.html" in snapshot(out)
    StagedFolder(out, "run").discard()  # the next run cleans the dead run's staging
    assert staging_left(tmp_path) == []
