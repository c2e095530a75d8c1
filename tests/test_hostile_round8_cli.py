"""Eighth hostile round, the command line: links, a full disk, and what the outputs claim.

Each case is one a user meets: an output path that is a loop of symbolic links or a link
of theirs, a disk that fills while the outputs are written. The answer is one line, the
right exit status, and every file of the user's as it was.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from modelgen.cli import main
from modelgen.runtime import atomic
from modelgen.runtime.atomic import StagedFolder, public_path
from modelgen.runtime.provenance import MARKER, marker_text


def one_line(capsys, argv, status=2) -> str:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert code == status and len(err) == 1 and err[0].startswith("modelgen: "), (code, captured.err)
    assert "Traceback" not in captured.err + captured.out
    return err[0]


def _loop(tmp_path: Path) -> Path:
    (tmp_path / "loop1").symlink_to("loop2")
    (tmp_path / "loop2").symlink_to("loop1")
    return tmp_path / "loop1"


def _procedure(path: Path) -> Path:
    from tiny_models import write_procedure_csv

    return write_procedure_csv(path, 6, 150, seed=3)


# ----------------------------------------------------------------------------- links


@pytest.mark.parametrize("command", ["run", "fit"])
@pytest.mark.parametrize("below", [False, True], ids=["the-loop", "a-folder-inside-it"])
def test_an_out_that_is_a_loop_of_symbolic_links_is_one_line(guarded, capsys, tmp_path, command, below):
    """``--out loop1`` with loop1 -> loop2 -> loop1 ended in a traceback (RuntimeError:
    Symlink loop) from resolving the path, before any check."""
    data = _procedure(tmp_path / "p.csv")
    out = _loop(tmp_path) / "sub" if below else _loop(tmp_path)
    argv = [command, "--data", data, "--out", out] + (["--models", "hoffmann_coulomb"] if command == "run"
                                                      else ["--model", "hoffmann_coulomb"])
    line = one_line(capsys, argv)
    assert "--out" in line and "loop of symbolic links" in line and str(out) in line
    assert os.readlink(tmp_path / "loop1") == "loop2" and os.readlink(tmp_path / "loop2") == "loop1"


@pytest.mark.parametrize("case", ["points-nowhere", "a-loop", "to-an-earlier-output"])
def test_data_synth_never_replaces_a_symbolic_link(capsys, tmp_path, case):
    """A link where the procedure goes was replaced by a regular file when it pointed
    nowhere (the link deleted; `exists()` is false for it), and when it pointed at an
    earlier output of ``data synth``, the link was replaced, not the file it names. A link
    is the user's: it is refused in one line and stays as it was."""
    link = tmp_path / "procedure.csv"
    if case == "points-nowhere":
        link.symlink_to(tmp_path / "nowhere.csv")
    elif case == "a-loop":
        link.symlink_to("procedure.csv")
    else:
        earlier = tmp_path / "earlier" / "procedure.csv"
        assert main(["data", "synth", "--out", str(earlier), "--applications", "2", "--duration", "2"]) == 0
        capsys.readouterr()
        link.symlink_to(earlier)
    pointed = os.readlink(link)
    line = one_line(capsys, ["data", "synth", "--out", link, "--applications", "2", "--duration", "2"])
    assert "symbolic link" in line and str(link) in line
    assert link.is_symlink() and os.readlink(link) == pointed
    assert not (tmp_path / "nowhere.csv").exists() and not (tmp_path / "procedure.truth.parquet").exists()


# ----------------------------------------------------------------------------- a full disk


def test_staging_and_temporary_names_are_shown_as_the_path_they_stand_for():
    host = atomic._host()
    assert public_path(f"/a/.study.staging-{host}-123-x1y2/applications.csv") == "/a/study/applications.csv"
    assert public_path(f"/a/.study.old-{host}-123-abc") == "/a/study"
    assert public_path(f"/a/.p.csv.tmp-{host}-77-0a1b2c3d") == "/a/p.csv"
    assert public_path("/a/.report.html.k2j_x9za.tmp") == "/a/report.html"
    assert public_path("/a/.hidden/plain.csv") == "/a/.hidden/plain.csv"


def test_a_full_disk_inside_a_staged_folder_leaves_the_earlier_output_as_it_was(tmp_path):
    out = tmp_path / "study"
    out.mkdir()
    (out / "summary.json").write_text('{"earlier": 1}')
    (out / MARKER).write_text(marker_text(out, "run"))
    with pytest.raises(OSError) as err:
        with StagedFolder(out, "run") as staging:
            (staging.path / "summary.json").write_text('{"new": 1}')
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(staging.path / "applications.csv"))
    assert (out / "summary.json").read_text() == '{"earlier": 1}'
    assert [p.name for p in tmp_path.iterdir()] == ["study"]
    line = atomic.environment_failure(err.value)
    assert line.startswith(f"cannot write {str(out / 'applications.csv')!r}: No space left on device")


def test_a_permission_error_is_not_called_a_write():
    line = atomic.environment_failure(PermissionError(errno.EACCES, "Permission denied", "/x/cache/index.json"))
    assert line.startswith("cannot use '/x/cache/index.json': Permission denied")


def test_an_error_that_is_not_the_machines_is_not_reworded():
    assert atomic.environment_failure(FileNotFoundError(errno.ENOENT, "No such file or directory", "x")) is None


def test_a_full_disk_while_data_synth_writes_is_one_line_status_1(capsys, tmp_path, monkeypatch):
    """ENOSPC when the finished file is flushed ended in a traceback; now one line naming the
    file the user asked for or its truth file (not the hidden temporary one), status 1, nothing left behind."""
    def full(self):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.name or self.target))

    monkeypatch.setattr(atomic._Staged, "link", full)
    target = tmp_path / "p.csv"
    line = one_line(capsys, ["data", "synth", "--out", target, "--applications", "2", "--duration", "2"], status=1)
    named = {f"{str(tmp_path / name)!r}" for name in ("p.csv", "p.truth.parquet")}
    assert "No space left on device" in line and any(n in line for n in named) and ".tmp-" not in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_full_disk_while_run_writes_its_outputs_is_one_line_and_the_folder_stays(capsys, tmp_path, monkeypatch):
    data = _procedure(tmp_path / "p.csv")
    out = tmp_path / "study"
    argv = ["run", "--data", str(data), "--models", "hoffmann_coulomb", "--out", str(out), "--bootstrap", "20",
            "--no-sweeps", "--quiet"]
    assert main(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    import modelgen.report.write as write

    real = write.write_text

    def full(path, text, fsync=True):
        if Path(path).name == "applications.csv":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, text, fsync=fsync)

    monkeypatch.setattr(write, "write_text", full)
    line = one_line(capsys, argv, status=1)
    assert line == (f"modelgen: cannot write {str(out / 'applications.csv')!r}: No space left on device; outputs "
                    "are replaced only when complete, so the earlier ones are as they were")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv", "study"]


@pytest.mark.parametrize("command", ["run", "fit"])
@pytest.mark.parametrize("spelling", [".", "absolute", "./"])
def test_the_current_folder_is_not_an_output_folder(guarded, capsys, tmp_path, monkeypatch, command, spelling):
    """``--out .`` in an empty folder (or an earlier output one has cd'd into) was swapped
    away at the end: the results appeared under the same name, but the shell stayed in the
    deleted folder (``ls`` showed nothing, a file saved there next was lost). Refused in one
    line before any work."""
    data = _procedure(tmp_path / "p.csv")
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    out = {"absolute": str(here), ".": ".", "./": "./"}[spelling]
    argv = [command, "--data", data, "--out", out] + (["--models", "hoffmann_coulomb"] if command == "run"
                                                      else ["--model", "hoffmann_coulomb"])
    line = one_line(capsys, argv)
    assert "--out" in line and "is the current folder" in line
    assert here.is_dir() and os.path.samefile(os.getcwd(), here) and list(here.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here", "p.csv"]


def test_a_folder_beside_or_inside_the_current_one_is_still_an_output_folder(capsys, tmp_path, monkeypatch):
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    for out in ("study", "../beside"):           # inside the current folder, beside it: fine
        StagedFolder(out, "run").discard()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here"] and list((tmp_path / "here").iterdir()) == []


# ----------------------------------------------------------------------------- file names


def _latin1_folder(tmp_path: Path) -> Path:
    """A folder whose name holds a byte that is not UTF-8 (a Latin-1 'ÿ' on a mounted share)."""
    folder = tmp_path / os.fsdecode(b"M\xffssung")
    try:
        folder.mkdir()
    except (OSError, UnicodeEncodeError):
        pytest.skip("this file system takes UTF-8 names only")
    return folder


@pytest.mark.parametrize("what", ["run --data", "data info", "run --models", "simulate LAW"])
def test_a_file_name_that_is_not_utf8_is_one_line(guarded, capsys, tmp_path, what):
    """Such a name ended in a traceback: UnicodeEncodeError (surrogates not allowed) from the
    Parquet/CSV reader for a measurement file, from the content hash for a model file, from
    the generated module's seal for a law. Now one line showing the bytes escaped."""
    import shutil

    from modelgen.paths import models_dir

    folder = _latin1_folder(tmp_path)
    data = _procedure(folder / "p.csv")
    for name in ("hoffmann_coulomb.toml", "hoffmann.toml", "coulomb.toml"):
        shutil.copy(models_dir() / name, folder / name)
    plain = _procedure(tmp_path / "plain.csv")
    argv = {"run --data": ["run", "--data", data, "--models", "hoffmann_coulomb", "--out", tmp_path / "out", "-q"],
            "data info": ["data", "info", data],
            "run --models": ["run", "--data", plain, "--models", folder / "hoffmann_coulomb.toml",
                             "--out", tmp_path / "out", "-q"],
            "simulate LAW": ["simulate", folder / "coulomb.toml", "--inputs", plain]}[what]
    line = one_line(capsys, argv)
    assert "not UTF-8 text" in line and "M\\xffssung" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("mode", [0o700, 0o2770, 0o750, 0o300])
def test_a_replaced_output_folder_keeps_the_mode_of_the_folder_it_replaces(tmp_path, mode):
    """The folder is replaced as a whole, and the new one had the mode a plain mkdir gives:
    an empty folder made private (0700) came back 0755, readable by every user of the
    machine; one shared with its group (setgid 2770) lost the group's access."""
    import stat

    out = tmp_path / "study"
    out.mkdir()
    os.chmod(out, mode)
    with StagedFolder(out, "run") as staging:
        (staging.path / "summary.json").write_text("{}")
    assert stat.S_IMODE(out.stat().st_mode) == mode and (out / "summary.json").read_text() == "{}"
    with StagedFolder(out, "run") as staging:             # the next run into the same folder, too
        (staging.path / "summary.json").write_text('{"again": 1}')
    assert stat.S_IMODE(out.stat().st_mode) == mode


def test_a_new_output_folder_has_the_mode_of_a_plain_mkdir(tmp_path):
    import stat

    mask = os.umask(0o022)
    try:
        with StagedFolder(tmp_path / "new", "run") as staging:
            (staging.path / "summary.json").write_text("{}")
    finally:
        os.umask(mask)
    assert stat.S_IMODE((tmp_path / "new").stat().st_mode) == 0o755


def test_data_info_says_its_trimmed_count_is_of_the_ok_applications(tmp_path, capsys):
    """The reader's totals are the ok applications' (a failed one is not analysed), but the
    line read 'trimmed ... (in 16 of 20 applications)' on a file of 20 of which 4 failed, as
    if 4 had not been trimmed."""
    import numpy as np
    from test_hostile_round7_data import _csv, _procedure as _stops

    rows, _ = _stops(n_app=3)
    i = int(np.flatnonzero(rows[:, 1] == 2)[100])
    rows[i:i + 100, 3] = np.nan                     # 1 s without temperature: application 2 fails
    path = _csv(tmp_path / "g.csv", rows)
    assert main(["data", "info", str(path)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("trimmed"))
    assert "(in 2 of the 2 ok applications)" in line, line


@pytest.mark.parametrize("length", [240, 256])
@pytest.mark.skipif(not hasattr(os, "pathconf"), reason="POSIX name limits")
def test_an_output_folder_name_too_long_for_its_staging_folder_is_one_line(guarded, capsys, tmp_path, length):
    """A name of 256 bytes (over NAME_MAX) ended in a traceback (OSError: File name too long)
    from the first look at the folder; one of 240 was refused only when the staging folder
    beside it could not be made ('the output folder's parent must be writable', which it was)."""
    data = _procedure(tmp_path / "p.csv")
    out = tmp_path / ("x" * length)
    line = one_line(capsys, ["run", "--data", data, "--models", "hoffmann_coulomb", "--out", out])
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    assert "--out" in line and "is too long" in line and f"the file system takes {limit}" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv"]
