"""Second hostile round, input side: model-file tables, strategies, float options, measured
ranges and decimal-comma rows.

A refused input is one line naming the file and key (or option) with the bad value, exit
status 2, no traceback. Where an input is legitimate the answer is checked against an
independent computation: ``[fit]`` bounds, fixed and shared parameters of a Coulomb law
against the per-application means of the coefficient column computed here with numpy.
"""

import csv
from pathlib import Path

import numpy as np
import pytest

from modelgen import paths
from modelgen.workspace import Workspace
from modelgen.cli import main

N_APPS, N_SAMPLES = 12, 200
#: the shipped laws prepared for fitting once for this module
WORKSPACE = Workspace()


def one_line(capsys, argv, status=2) -> str:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert code == status and len(err) == 1 and err[0].startswith("modelgen: "), (code, err)
    assert "Traceback" not in captured.err + captured.out
    return err[0]


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    """12 applications of 200 samples at t = 10 app + (0 … 2 s): COF 0.4 + 0.02 sin + noise,
    temperature 60 + 2 t °C."""
    from tiny_models import write_procedure_csv

    return write_procedure_csv(tmp_path_factory.mktemp("procedure") / "p.csv", N_APPS, N_SAMPLES, seed=11)


def _model(folder: Path, name: str, law_text: str, defaults: str = "") -> Path:
    """A composed model of the shipped Hoffmann mechanics and ``law_text`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "hoffmann.toml").write_bytes((paths.models_dir() / "hoffmann.toml").read_bytes())
    (folder / f"{name}_law.toml").write_text(law_text.replace('name = "', f'name = "{name}_', 1))
    path = folder / f"{name}.toml"
    path.write_text(f'[model]\nname = "{name}"\nmechanics = "hoffmann.toml"\nfriction = "{name}_law.toml"\n'
                    + (f"\n[defaults]\n{defaults}\n" if defaults else ""))
    return path


def _law(name: str) -> str:
    return (paths.models_dir() / f"{name}.toml").read_text()


COULOMB_FIT = _law("coulomb") + "\n[fit]\n"
OSTERMEYER = _law("ostermeyer")


def _fit_table(text: str, table: str) -> str:
    """``text`` with ``table`` (lines of a [fit] table) appended to its [fit] table."""
    return text.replace("[fit]\n", f"[fit]\n{table}\n") if "[fit]\n" in text else text + f"\n[fit]\n{table}\n"


# (model law text, [defaults] lines, needle naming the key and the value)
MODEL_FILES = {
    "similarity time exponent -1e300": (OSTERMEYER.replace("delta = { time = -1 }", "delta = { time = -1e300 }"),
                                        "", "similarity.exponents.delta.time': exponent -1e+300"),
    "similarity quantity exponent 1e300": (OSTERMEYER.replace("beta = { quantity = 1 }", "beta = { quantity = 1e300 }"),
                                           "", "similarity.exponents.beta.quantity': exponent 1e+300"),
    "similarity exponent 11": (OSTERMEYER.replace("gamma = { quantity = 1 }", "gamma = { quantity = 11 }"),
                               "", "similarity.exponents.gamma.quantity': exponent 11"),
    "similarity exponent nan": (OSTERMEYER.replace("delta = { time = -1 }", "delta = { time = nan }"),
                                "", "similarity.exponents.delta.time': expected a finite number"),
    "parameter default -1e300": (_law("coulomb").replace("default = 0.4", "default = -1e300"), "",
                                 "parameters.mu.default': -1e+300 is outside"),
    "parameter default 1e-300": (_law("coulomb").replace("default = 0.4", "default = 1e-300"), "",
                                 "parameters.mu.default': 1e-300 is outside"),
    "[defaults] override 1e300": (_law("coulomb"), "k1 = 1e300", "defaults.k1': 1e+300 is outside"),
    "[defaults] override -inf": (_law("coulomb"), "k1 = -inf", "defaults.k1': expected a finite number"),
    "[fit] bounds nan": (_fit_table(COULOMB_FIT, "bounds = {mu = [nan, 1]}"), "", "fit.bounds.mu"),
    "[fit] bounds inverted": (_fit_table(COULOMB_FIT, "bounds = {mu = [0.6, 0.3]}"), "",
                              "fit.bounds.mu': lower bound 0.6 is not below"),
    "[fit] bounds exclude the default": (_fit_table(COULOMB_FIT, "bounds = {mu = [0.5, 0.6]}"), "",
                                         "fit.bounds.mu': the default 0.4 lies outside"),
    "[fit] ranges unknown name": (_fit_table(COULOMB_FIT, "ranges = {temperature = [0, 1]}"), "",
                                  "fit.ranges.temperature': unknown name"),
    "[fit] ranges inverted": (_fit_table(COULOMB_FIT, "ranges = {coefficient = [2, 0]}"), "",
                              "fit.ranges.coefficient': lower bound 2 is not below"),
    "[fit] ranges inf": (_fit_table(COULOMB_FIT, "ranges = {coefficient = [0, inf]}"), "",
                         "fit.ranges.coefficient': expected a finite number"),
    "fixed coefficient outside [0, 2]": (_fit_table(COULOMB_FIT.replace("default = 0.4", "default = 5.0"),
                                                    'fixed = ["mu"]'), "",
                                         "fit.fixed': the coefficient 'mu' is held at its default 5"),
}


@pytest.mark.parametrize("case", MODEL_FILES)
def test_absurd_model_file_fields_are_one_line(capsys, tmp_path, data, case):
    law, defaults, needle = MODEL_FILES[case]
    model = _model(tmp_path, "hostile", law, defaults)
    line = one_line(capsys, ["fit", "--data", data, "--model", model, "--out", tmp_path / "out"])
    assert needle in line and ".toml" in line, line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, needle", [
    (["fit", "--model", "hoffmann_coulomb", "--strategy", "equation-error"], "strategy 'equation-error'"),
    (["fit", "--model", "hoffmann_coulomb", "--strategy", "output-error"], "strategy 'output-error'"),
    (["fit", "--model", "hoffmann_stribeck", "--strategy", "output-error"], "law 'stribeck' has no states"),
    (["fit", "--model", "hoffmann_ostermeyer", "--strategy", "algebraic"], "'algebraic' fits laws without states"),
    (["run", "--models", "hoffmann_coulomb", "--fit-strategy", "equation-error", "--quiet"],
     "law 'coulomb' has no states"),
])
def test_a_strategy_the_law_cannot_meet_is_refused(capsys, tmp_path, data, argv, needle):
    line = one_line(capsys, [*argv, "--data", data, "--out", tmp_path / "out"])
    assert needle in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv", [
    ["run", "--block-length", "nan"], ["run", "--block-length", "inf"], ["run", "--block-length", "-1"],
    ["run", "--block-length", "1e309"], ["run", "--block-length", "1e300"], ["run", "--scheduler-timeout", "nan"],
    ["run", "--scheduler-timeout", "inf"], ["fit", "--alpha-T", "nan"], ["fit", "--alpha-mu", "-inf"],
    ["fit", "--discover-consistency", "nan"], ["fit", "--discover-consistency", "inf"],
    ["run", "--max-gap", "nan"], ["fit", "--contact-threshold", "nan"], ["run", "--force-offset", "inf"],
    ["data", "synth", "--rate", "nan"], ["data", "synth", "--duration", "inf"], ["data", "synth", "--scatter", "nan"],
])
def test_float_options_refuse_nan_inf_and_huge_values(capsys, tmp_path, argv):
    option = next(a for a in argv if a.startswith("--"))
    out = ["--out", tmp_path / ("o.csv" if argv[0] == "data" else "out")]
    line = one_line(capsys, [*argv, *out])
    assert option.lstrip("-").replace("-", " ") in line.replace("-", " ")
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------- correct answers

def _rows(folder: Path) -> list[dict]:
    with open(folder / "parameters.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def free_means(data, tmp_path_factory) -> np.ndarray:
    """Per-application mean of the smoothed coefficient by a fit without [fit] (the reference)."""
    out = tmp_path_factory.mktemp("free") / "out"
    assert main(["fit", "--data", str(data), "--model", "hoffmann_coulomb", "--out", str(out)]) == 0
    rows = _rows(out)
    means = np.array([float(r["mu_mean"]) for r in rows])
    assert np.allclose(means, [float(r["mu"]) for r in rows])  # free: the estimate is the mean
    return means


def _fit(tmp_path, data, table: str) -> list[dict]:
    model = _model(tmp_path, "fitted", _fit_table(COULOMB_FIT, table))
    assert main(["fit", "--data", str(data), "--model", str(model), "--out", str(tmp_path / "out")]) == 0
    return _rows(tmp_path / "out")


def test_bounds_hold_every_fitted_coefficient_and_flag_the_bound(tmp_path, data, free_means):
    lo, hi = 0.397, 0.6
    assert (free_means < lo).any() and (free_means > lo).any()   # the bound binds for some applications
    rows = _fit(tmp_path, data, f"bounds = {{mu = [{lo}, {hi}]}}")
    mu = np.array([float(r["mu"]) for r in rows])
    clipped = free_means < lo
    # inside: the free estimate; on the bound: not a value the data determine (NaN, flagged)
    assert np.allclose(mu[~clipped], free_means[~clipped], rtol=0, atol=1e-12) and np.isnan(mu[clipped]).all()
    assert [r["status"] for r in rows] == ["non-identifiable" if c else "ok" for c in clipped]
    assert all("on its lower [fit] bound 0.397: a boundary solution" in r["reason"] for r, c in zip(rows, clipped) if c)
    assert [r["at_bound"] for r in rows] == [f"mu={lo:g} (lower bound)" if m < lo else "" for m in free_means]


def _coulomb(**changes):
    """The shipped Coulomb law prepared for fitting with ``changes`` to its [fit] settings."""
    from dataclasses import replace

    from modelgen.uq.tasks import prepared_law

    return replace(prepared_law(WORKSPACE, "hoffmann_coulomb"), **changes)


def _api_rows(data, law) -> list[dict]:
    from modelgen.data import open_procedure
    from modelgen.identify.fit import fit_procedure, parameter_rows

    return [{k: (f"{v:.10g}" if isinstance(v, float) else str(v)) for k, v in row.items()}
            for row in parameter_rows(fit_procedure(open_procedure(data), law))]


def test_fixed_holds_the_default_in_every_row(data):
    rows = _api_rows(data, _coulomb(fixed=("mu",)))
    assert len(rows) == N_APPS and {r["mu"] for r in rows} == {"0.4"} and {r["status"] for r in rows} == {"ok"}


def test_shared_gives_one_value_the_pooled_mean(data, free_means):
    rows = _api_rows(data, _coulomb(shared=("mu",)))
    mu = {float(r["mu"]) for r in rows}
    assert len(mu) == 1 and abs(mu.pop() - free_means.mean()) < 1e-9   # equal sample counts: the mean
    se = float(rows[0]["se_shared_mu"])
    assert abs(se - free_means.std(ddof=1) / np.sqrt(N_APPS)) < 1e-9


MEASURED = {
    "coefficient mapped to temperature": (_law("coulomb").replace('mu = "mu"', 'mu = "temperature"'),
                                          "column 'temperature' holds the coefficient of friction"),
    "coefficient mapped to the force": (_law("coulomb").replace('mu = "mu"', 'coefficient = "normal_force"'),
                                        "column 'normal_force' holds the coefficient of friction, but 1000"),
}


@pytest.mark.parametrize("case", MEASURED)
def test_measured_values_are_checked_whichever_column_they_come_from(capsys, tmp_path, data, case):
    law, needle = MEASURED[case]
    model = _model(tmp_path, "measured", law)
    line = one_line(capsys, ["fit", "--data", data, "--model", model, "--out", tmp_path / "out"])
    assert f"no usable application out of {N_APPS}" in line and "column" in line
    rows = _rows(tmp_path / "out")   # the reasons are carried to every application's row
    assert {r["status"] for r in rows} == {"failed"} and all(needle in r["reason"] for r in rows)


def _ostermeyer(**changes):
    """The shipped Ostermeyer law prepared for fitting, with ``changes`` to its [fit] settings
    (no new derivation: the law of the shipped model, already derived in the session)."""
    from dataclasses import replace

    from modelgen.uq.tasks import prepared_law

    return replace(prepared_law(WORKSPACE, "hoffmann_ostermeyer"), **changes)


def test_a_declared_coefficient_range_fails_every_application_outside_it(data):
    rows = _api_rows(data, _coulomb(ranges={"coefficient": (0.0, 0.3)}))
    assert {r["status"] for r in rows} == {"failed"}
    assert all("column 'mu' holds the coefficient of friction" in r["reason"] and "[0, 0.3]" in r["reason"]
               for r in rows)


@pytest.mark.parametrize("strategy", ["equation-error", "output-error"])
def test_a_law_file_strategy_the_law_cannot_meet_is_refused(data, strategy):
    from modelgen.data import open_procedure
    from modelgen.errors import UserError
    from modelgen.identify.fit import fit_procedure

    with pytest.raises(UserError, match=f"strategy '{strategy}' .*law 'coulomb' has no states"):
        fit_procedure(open_procedure(data), _coulomb(strategy=strategy))


def test_a_declared_state_range_fails_every_application_outside_it(data):
    from modelgen.data import open_procedure
    from modelgen.identify.fit import fit_procedure

    fits = fit_procedure(open_procedure(data), _ostermeyer(ranges={"T_p": (0.0, 50.0)}))
    assert len(fits) == N_APPS and {f.status for f in fits} == {"failed"}
    first = {f.application: 60 + 2 * 10.0 * f.application for f in fits}   # the first temperature sample
    assert all(f"column 'temperature' holds state 'T_p', but {first[f.application]:g} at t = "
               f"{10.0 * f.application:g} s" in f.reason and "[0, 50]" in f.reason for f in fits), fits[0].reason


def test_equation_error_with_a_fixed_parameter_is_refused():
    from modelgen.errors import UserError
    from modelgen.identify.fit import FitOptions, choose_strategy

    with pytest.raises(UserError, match="equation error fits every parameter per application, but T0 is"):
        choose_strategy(_ostermeyer(fixed=("T0",)), FitOptions(strategy="equation-error"))
    assert choose_strategy(_ostermeyer(fixed=("T0",)), FitOptions()) == "output-error"


# ----------------------------------------------------------------------------- decimal comma

def _decimal_comma(path: Path, edit) -> Path:
    lines = ["time;application;mu;temperature;normal_force;velocity"]
    for i in range(600):
        fields = [f"{i / 100:.2f}".replace(".", ","), str(1 + i // 300), "0,41", "60,5", "1000,0", "1,0"]
        lines.append(";".join(edit(i, fields)))
    path.write_text("\n".join(lines) + "\n")
    return path


DECIMAL = {
    "decimal points in rows 301-320": (lambda i, f: [f[0].replace(",", ".")] + f[1:] if 300 <= i < 320 else f,
                                       "column 'time' is not numeric: row 301 holds '3.00'"),
    # a thousands separator between groups of three is read now (tests/test_thousands_separators.py);
    # one that is not such a grouping is still named
    "bad thousands grouping in row 411": (lambda i, f: f[:4] + ["1.23,5"] + f[5:] if i == 410 else f,
                                          "column 'normal_force' is not numeric: row 411 holds '1.23,5'"),
}


@pytest.mark.parametrize("row, text, value", [(410, "1.234,5", 1234.5), (0, "1.000,0", 1000.0)])
def test_decimal_comma_files_read_a_thousands_separator(capsys, tmp_path, row, text, value):
    """These two were refused ('row 411 holds 1.234,5'), the decimal comma file's thousands
    separator: read now as the number it groups."""
    import json

    path = _decimal_comma(tmp_path / "p.csv", lambda i, f: f[:4] + [text] + f[5:] if i == row else f)
    assert main(["data", "info", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_ok"] == 2 and max(summary["ranges"]["normal_force"]) == value


@pytest.mark.parametrize("case", DECIMAL)
def test_decimal_comma_files_name_the_first_bad_row(capsys, tmp_path, case):
    edit, needle = DECIMAL[case]
    path = _decimal_comma(tmp_path / "p.csv", edit)
    line = one_line(capsys, ["data", "info", path])
    assert needle in line and "decimal comma" in line


def test_a_clean_decimal_comma_file_is_read(capsys, tmp_path):
    path = _decimal_comma(tmp_path / "p.csv", lambda i, f: f)
    assert main(["data", "info", str(path), "--json"]) == 0
    import json

    summary = json.loads(capsys.readouterr().out)
    assert summary["n_applications"] == 2 and summary["ranges"]["normal_force"] == [1000.0, 1000.0]


def test_bounds_hold_equation_error_estimates_too(tmp_path):
    """A law with states fitted by equation error: an estimate outside [fit] bounds is refitted
    by (bounded) output error, so every reported value lies within them."""
    from modelgen.data import open_procedure, synthesize
    from modelgen.identify.fit import fit_procedure

    path = tmp_path / "s.parquet"
    synthesize(path, 3, duration=10.0, artefacts="none", seed=2)
    free = fit_procedure(open_procedure(path), _ostermeyer())
    assert {f.strategy for f in free} == {"equation-error"}
    alphas = sorted(f.params["alpha"] for f in free)
    lo, hi = (alphas[0] + alphas[1]) / 2, 2 * alphas[-1]          # the smallest estimate lies below
    fits = fit_procedure(open_procedure(path), _ostermeyer(bounds={"alpha": (lo, hi)}))
    for before, after in zip(free, fits):
        value = after.params["alpha"]
        assert np.isnan(value) or lo <= value <= hi
        if before.params["alpha"] < lo:
            assert after.strategy == "output-error" and "outside [fit] bounds" in after.diagnostics["bounded_refit"]
            # output error's own optimum may lie inside; on the bound the fit is not determined
            # (flag_bounds: every fitted parameter NaN, at_bound names the bound)
            at_bound = after.diagnostics.get("at_bound")
            assert at_bound in (None, f"alpha={lo:g} (lower bound)")
            if at_bound is not None:
                assert after.status == "non-identifiable" and np.isnan(value)
        else:
            assert after.strategy == "equation-error" and after.params["alpha"] == before.params["alpha"]
