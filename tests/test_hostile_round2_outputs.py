"""Second hostile round, output side: no command ever deletes or overwrites a file of the user's.

Every case points a command at a folder or file holding something modelgen did not write
(or that is an input of the command) and checks: exit status 2, one line naming the
option and the file, no work started, and every file exactly as it was (bytes compared),
with no staging folder left behind. The last tests show that modelgen's own outputs are
still replaced (a second fit into the same folder, a second --plot onto the same figure).
"""

import hashlib
import json
import os
from pathlib import Path

import pytest

from modelgen.runtime.atomic import StagedFolder
from modelgen.cli import main
from modelgen.errors import UserError
from modelgen.runtime.provenance import MARKER, is_modelgen_figure, marker_text


def one_line(capsys, argv, status=2) -> str:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert code == status and len(err) == 1 and err[0].startswith("modelgen: "), (code, err)
    assert "Traceback" not in captured.err + captured.out
    return err[0]


def tree(folder: Path) -> dict:
    """Every file below ``folder`` (hidden ones too) -> its bytes (links: their target)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in files + [d for d in dirs if (Path(root) / d).is_symlink()]:
            path = Path(root) / name
            out[str(path.relative_to(folder))] = os.readlink(path) if path.is_symlink() else path.read_bytes()
        for name in dirs:
            out.setdefault(str((Path(root) / name).relative_to(folder)) + "/", b"")
    return out


def no_staging(parent: Path) -> bool:
    return not [p for p in parent.iterdir() if ".staging-" in p.name or ".old-" in p.name]


PNG = b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\x0dIHDR" + bytes(17) + b"a user's own figure"


def _procedure(path: Path, n_apps: int = 12, n: int = 200) -> Path:
    from tiny_models import write_procedure_csv

    return write_procedure_csv(path, n_apps, n, seed=3)


def _marked(folder: Path, command: str, files: dict) -> None:
    """A folder as modelgen ``command`` wrote it: ``files`` plus the marker listing them."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    (folder / MARKER).write_text(marker_text(folder, command))


# ----------------------------------------------------------------------------- folders

def _user_report(d):
    d.mkdir()
    (d / "report.html").write_text("<html>my thesis notes</html>")
    (d / "summary.json").write_text('{"mine": true}')


def _hidden(d):
    d.mkdir()
    (d / ".draft.tmp").write_text("unsaved work")


def _user_png(d):
    d.mkdir()
    (d / "cdf_mydata.png").write_bytes(PNG)


def _extra_file(d):
    _marked(d, "run", {"summary.json": b"{}"})
    (d / "notes.txt").write_text("added by hand")


def _edited(d):
    _marked(d, "run", {"summary.json": b"{}"})
    (d / "summary.json").write_text('{"edited": "by the user"}')


def _fit_folder(d):
    _marked(d, "fit", {"parameters.csv": b"application\n1\n"})


def _garbage_marker(d):
    d.mkdir()
    (d / MARKER).write_text("not json")
    (d / "summary.json").write_text("{}")


def _symlink(d):
    _marked(d, "run", {"summary.json": b"{}"})
    (d / "link.csv").symlink_to(d.parent / "elsewhere.csv")


def _subfolder(d):
    _marked(d, "run", {"summary.json": b"{}"})
    (d / "my_results").mkdir()


def _nested_user_file(d):
    _marked(d, "run", {"summary.json": b"{}"})
    (d / "sub").mkdir()
    (d / "sub" / "data.csv").write_text("1,2\n")


FOLDERS = {
    "user report and summary": (_user_report, "report.html"),
    "hidden draft": (_hidden, ".draft.tmp"),
    "user figure named like ours": (_user_png, "cdf_mydata.png"),
    "marker folder plus a user file": (_extra_file, "notes.txt"),
    "marker folder with an edited file": (_edited, "was changed after modelgen wrote it"),
    "output of another command": (_fit_folder, "output of `modelgen fit`"),
    "unreadable marker": (_garbage_marker, "unreadable"),
    "symbolic link inside": (_symlink, "link.csv"),
    "folder of the user's inside": (_subfolder, "my_results"),
    "nested user file": (_nested_user_file, "sub/data.csv"),
}


@pytest.mark.parametrize("case", FOLDERS)
def test_run_never_replaces_a_folder_holding_user_files(guarded, capsys, tmp_path, case):
    make, needle = FOLDERS[case]
    out = tmp_path / "out"
    make(out)
    before = tree(out)
    line = one_line(capsys, ["run", "--out", out, "--quiet", "--models", "hoffmann_coulomb"])
    assert "--out" in line and needle in line
    assert tree(out) == before and no_staging(tmp_path)


FIT_FOLDERS = {
    "user parameters.csv": (lambda d: (d.mkdir(), (d / "parameters.csv").write_text("mine\n")), "parameters.csv"),
    "hidden file": (_hidden, ".draft.tmp"),
    "output of run": (lambda d: _marked(d, "run", {"summary.json": b"{}"}), "output of `modelgen run`"),
    "fit output plus notes": (lambda d: (_fit_folder(d), (d / "notes.md").write_text("x")), "notes.md"),
}


@pytest.mark.parametrize("case", FIT_FOLDERS)
def test_fit_never_replaces_a_folder_holding_user_files(guarded, capsys, tmp_path, case):
    make, needle = FIT_FOLDERS[case]
    out = tmp_path / "out"
    make(out)
    before = tree(out)
    line = one_line(capsys, ["fit", "--out", out, "--model", "hoffmann_coulomb"])
    assert "--out" in line and needle in line
    assert tree(out) == before and no_staging(tmp_path)


def test_run_refuses_an_output_folder_holding_its_measurement_file(guarded, capsys, tmp_path):
    out = tmp_path / "study"
    _marked(out, "run", {"applications.csv": _procedure(tmp_path / "p.csv").read_bytes()})
    before = tree(out)
    line = one_line(capsys, ["run", "--data", out / "applications.csv", "--out", out, "--models",
                             "hoffmann_coulomb"])
    assert "holds the input" in line and "--data" in line
    assert tree(out) == before and no_staging(tmp_path)


def test_run_refuses_an_output_folder_holding_a_model_file(guarded, capsys, tmp_path):
    from modelgen import paths

    out = tmp_path / "study"
    shipped = paths.models_dir()
    files = {name: (shipped / name).read_bytes() for name in ("hoffmann.toml", "coulomb.toml")}
    files["inside.toml"] = (shipped / "hoffmann_coulomb.toml").read_bytes().replace(
        b'name = "hoffmann_coulomb"', b'name = "outsafe_inside"')
    _marked(out, "run", files)
    before = tree(out)
    line = one_line(capsys, ["run", "--out", out, "--models", out / "inside.toml"])
    assert "holds the input" in line and "--models" in line
    assert tree(out) == before


def test_fit_refuses_an_output_folder_holding_its_measurement_file(guarded, capsys, tmp_path):
    out = tmp_path / "fitted"
    _marked(out, "fit", {"parameters.csv": _procedure(tmp_path / "p.csv").read_bytes()})
    before = tree(out)
    line = one_line(capsys, ["fit", "--data", out / "parameters.csv", "--out", out, "--model", "hoffmann_coulomb"])
    assert "holds the input" in line and "--data" in line
    assert tree(out) == before and no_staging(tmp_path)


def test_the_folder_holding_the_data_is_not_an_output_folder(guarded, capsys, tmp_path):
    (tmp_path / "mine").mkdir()
    data = _procedure(tmp_path / "mine" / "p.csv")
    before = tree(tmp_path / "mine")
    for command in (["run", "--models", "hoffmann_coulomb"], ["fit"]):
        line = one_line(capsys, [*command, "--data", data, "--out", tmp_path / "mine"])
        assert "p.csv" in line
    assert one_line(capsys, ["run", "--data", data, "--out", data, "--models", "hoffmann_coulomb"])
    assert tree(tmp_path / "mine") == before and no_staging(tmp_path)


# ----------------------------------------------------------------------------- single files

PLOTS = {
    "the measurement file itself": (None, "is the measurement file"),
    "a user's PNG": (lambda p: p.write_bytes(PNG), "not a figure modelgen wrote"),
    "a text file": (lambda p: p.write_text("my notes"), "not a figure modelgen wrote"),
    "a link to a user file": (lambda p: p.symlink_to(p.parent / "p.csv"), "p.csv"),
}


@pytest.mark.parametrize("case", PLOTS)
def test_data_info_plot_never_overwrites_a_user_file(capsys, tmp_path, case):
    make, needle = PLOTS[case]
    data = _procedure(tmp_path / "p.csv")
    target = data if make is None else tmp_path / "overview.png"
    if make is not None:
        make(target)
    before = tree(tmp_path)
    line = one_line(capsys, ["data", "info", data, "--plot", target])
    assert "--plot" in line and needle in line
    assert tree(tmp_path) == before


def _user_parquet(path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"x": [1.0, 2.0]}), path)


SYNTH = {
    "a user's CSV": ("p.csv", lambda d: (d / "p.csv").write_text("my,measurement\n1,2\n"), "not written by"),
    "a user's Parquet": ("p.parquet", lambda d: _user_parquet(d / "p.parquet"), "not written by"),
    "a user's file where the truth goes": ("p.csv", lambda d: (d / "p.truth.parquet").write_text("mine"),
                                           "ground truth would overwrite"),
}


@pytest.mark.parametrize("case", SYNTH)
def test_data_synth_never_overwrites_a_user_file(capsys, tmp_path, case):
    name, make, needle = SYNTH[case]
    make(tmp_path)
    before = tree(tmp_path)
    line = one_line(capsys, ["data", "synth", "--out", tmp_path / name, "--applications", "2", "--duration", "2"])
    assert needle in line and name in line
    assert tree(tmp_path) == before


@pytest.mark.parametrize("argv, relative", [
    (["docs", "hoffmann_coulomb", "--out"], "hoffmann_coulomb.md"),
    (["generate", "hoffmann_coulomb", "--out"], "hoffmann_coulomb/hoffmann_coulomb.c"),
    (["generate", "hoffmann_coulomb", "--docs-out"], "hoffmann_coulomb.md"),
])
def test_docs_and_generate_never_overwrite_a_user_file(guarded, capsys, tmp_path, argv, relative):
    out = tmp_path / "mine"
    (out / relative).parent.mkdir(parents=True, exist_ok=True)
    (out / relative).write_text("my own page, not generated\n")
    before = tree(out)
    line = one_line(capsys, [*argv, out])
    assert relative.split("/")[-1] in line and "not generated by modelgen" in line
    assert tree(out) == before


# ----------------------------------------------------------------------------- modelgen's own files

def test_a_fit_folder_is_replaced_by_the_next_fit_and_its_marker_lists_every_file(capsys, tmp_path):
    data = _procedure(tmp_path / "p.csv")
    out = tmp_path / "fitted"
    assert main(["fit", "--data", str(data), "--model", "hoffmann_coulomb", "--out", str(out)]) == 0
    marker = json.loads((out / MARKER).read_text())
    assert marker["command"] == "fit" and set(marker["files"]) == {"parameters.csv"}
    assert marker["files"]["parameters.csv"] == hashlib.sha256((out / "parameters.csv").read_bytes()).hexdigest()
    assert main(["fit", "--data", str(data), "--model", "hoffmann_coulomb", "--out", str(out)]) == 0
    (out / "my_notes.txt").write_text("keep me")
    capsys.readouterr()
    line = one_line(capsys, ["fit", "--data", data, "--model", "hoffmann_coulomb", "--out", out])
    assert "my_notes.txt" in line and (out / "my_notes.txt").read_text() == "keep me"


def test_a_plot_of_modelgen_is_replaced_and_recognised(capsys, tmp_path):
    data = _procedure(tmp_path / "p.csv", n_apps=3)
    target = tmp_path / "overview.png"
    for _ in range(2):
        assert main(["data", "info", str(data), "--plot", str(target)]) == 0
        assert is_modelgen_figure(target)
    assert not is_modelgen_figure(data)


def test_a_file_saved_into_the_folder_during_the_run_is_kept(tmp_path):
    """The check is repeated at the end: a file the user saved meanwhile is not swapped away;
    the results go to a new folder beside it, named in the message."""
    out = tmp_path / "study"
    _marked(out, "run", {"summary.json": b"{}"})
    with pytest.raises(UserError, match="changed while modelgen ran; the new results are in") as err:
        with StagedFolder(out, "run") as staging:
            (staging.path / "summary.json").write_text('{"new": 1}')
            (out / "saved_meanwhile.txt").write_text("the user's")
    assert (out / "saved_meanwhile.txt").read_text() == "the user's"
    kept = tmp_path / "study-new"
    assert kept.name in str(err.value) and json.loads((kept / "summary.json").read_text()) == {"new": 1}
    assert no_staging(tmp_path)
