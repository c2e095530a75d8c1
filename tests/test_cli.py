"""The command line as a user meets it: help, docs, one-line errors with exit status 2."""

from __future__ import annotations

import subprocess
import sys

import pytest


def modelgen(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "modelgen", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_help_lists_every_command():
    result = modelgen("--help")
    assert result.returncode == 0, result.stderr
    for name in ("generate", "docs", "data", "fit", "run"):
        assert f"  {name}" in result.stdout


@pytest.mark.slow
def test_docs_writes_the_derived_equation_pages(tmp_path):
    result = modelgen("docs", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    page = (tmp_path / "hoffmann_ostermeyer.md").read_text()
    assert page.startswith("<!-- DO NOT EDIT")
    assert "## MAD form" in page and "$$" in page
    assert (tmp_path / "hoffmann_coulomb.md").is_file()
    from modelgen.cli import main

    assert main(["docs", "hoffmann_coulomb", "--check", "--out", str(tmp_path)]) == 0
    (tmp_path / "hoffmann_coulomb.md").write_text("edited by hand\n")
    assert main(["docs", "hoffmann_coulomb", "--check", "--out", str(tmp_path)]) == 1  # stale: a failing status


def test_generate_into_a_folder_emits_both_backends(tmp_path):
    result = modelgen("generate", "hoffmann_coulomb", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    folder = tmp_path / "hoffmann_coulomb"
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["hoffmann_coulomb.c", "hoffmann_coulomb.h", "hoffmann_coulomb_numpy.py"]


@pytest.mark.parametrize("args, words", [
    (("run", "--seed", "abc"), "--seed"),
    (("no-such-command",), "no-such-command"),
    (("data", "synth", "--out", "x.parquet", "--applications", "0"), "--applications"),
    (("run", "--columns", "mu", "--out", "unused"), "--columns"),
])
def test_usage_errors_are_one_line_with_status_2(args, words, tmp_path):
    result = modelgen(*args, cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("modelgen: ") and words in lines[0]
    assert "Traceback" not in result.stderr
