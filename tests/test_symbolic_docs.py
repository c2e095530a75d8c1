"""The generated model pages: header, content, paper comparison and staleness."""

import re

import pytest

import modelgen
from modelgen.modeldocs import docs_hash, latex_name, paper_comparison, render_docs, write_docs


@pytest.fixture(scope="module")
def ostermeyer():
    return modelgen.load_model("hoffmann_ostermeyer")


def test_latex_names():
    assert latex_name("x1_dot") == r"\dot{x}_{1}"
    assert latex_name("T_p_0") == "T_{p,0}"
    assert latex_name("mu_0") == r"\mu_{0}"
    assert latex_name("K11") == "K_{11}"
    assert latex_name("v_belt") == r"v_{\mathrm{belt}}"
    assert latex_name("epsilon") == r"\varepsilon"


def test_page_has_header_matrices_and_files(ostermeyer):
    text = render_docs(ostermeyer)
    first = text.splitlines()[0]
    assert first.startswith("<!-- DO NOT EDIT") and "docs/model.md.j2" in first
    assert re.search(r"inputs sha256: ([0-9a-f]{64})", text).group(1) == docs_hash(ostermeyer)
    for needle in ("$$\nM = \\begin{bmatrix}", "$$\nD = \\begin{bmatrix}", "$$\nK = \\begin{bmatrix}",
                   "missing eq. (5)", "df_mu_dxdot", "df_x_dmu", 'rate = "-alpha*((beta + abs(r))*mu - gamma*T_p)"'):
        assert needle in text
    # the default steady state is printed with its numbers
    assert "| $\\mu_{0}$ | 0.3998837 |" in text
    # no stray '|' inside table-cell math (it would split the cell)
    for line in text.splitlines():
        if line.startswith("| $"):
            for math in re.findall(r"\$[^$]*\$", line):
                assert "|" not in math, line


def test_paper_comparison_statuses(ostermeyer):
    rows = {row["eq"]: row["status"] for row in paper_comparison(ostermeyer)}
    assert rows["4"] == "agrees for $m = 1$ kg; differs for $m \\neq 1$"
    for eq in ("6", "7", "8", "9"):
        assert rows[eq] == "magnitude agrees, sign differs"
    for eq in ("10", "11", "12", "13", "14", "17"):
        assert rows[eq] == "agrees", eq
    assert rows["15"] == "differs" and rows["16"] == "differs"
    coulomb = paper_comparison(modelgen.load_model("hoffmann_coulomb"))
    assert [row["eq"] for row in coulomb] == ["4"]


def test_write_and_check(tmp_path, ostermeyer):
    written = write_docs([ostermeyer], tmp_path)
    assert written == [tmp_path / "hoffmann_ostermeyer.md"]
    assert write_docs([ostermeyer], tmp_path, check=True) == []
    page = written[0]
    page.write_text(page.read_text().replace("inputs sha256: ", "inputs sha256: 0", 1))
    assert write_docs([ostermeyer], tmp_path, check=True) == [page]


def test_committed_pages_are_current():
    from modelgen import paths

    out = paths.docs_models_dir()
    if out is None:
        pytest.skip("installed copy without docs/")
    models = [modelgen.load_model(name) for name in ("hoffmann_coulomb", "hoffmann_ostermeyer")]
    assert write_docs(models, out, check=True) == []


def test_cli_docs_for_a_user_model(tmp_path):
    import shutil

    from modelgen import paths
    from modelgen.cli import main

    for name in ("hoffmann.toml", "coulomb.toml", "hoffmann_coulomb.toml"):
        shutil.copy(paths.models_dir() / name, tmp_path / name)
    assert main(["docs", str(tmp_path / "hoffmann_coulomb.toml"), "--out", str(tmp_path / "out")]) == 0
    assert "paper's eq. (4)" in (tmp_path / "out" / "hoffmann_coulomb.md").read_text()
    assert main(["docs", "--check", str(tmp_path / "hoffmann_coulomb.toml"), "--out", str(tmp_path / "out")]) == 0


def test_accents():
    assert latex_name("x1", "ddot") == r"\ddot{x}_{1}"
    assert latex_name("T_p", "dot") == r"\dot{T}_{p}"
    assert latex_name("mu", "dot") == r"\dot{\mu}"
