"""Sixth hostile round: every command and every output, written from README.md, docs/*.md and
each command's --help alone. Output paths (a file of the user's is never overwritten),
nothing dropped or claimed without the data for it, degenerate but legal inputs.
"""

import json

import numpy as np
import pytest

from cli_checks import one_line_refusal

from modelgen.cli import main


# ----------------------------------------------------------------------------- data synth --out


def test_data_synth_never_overwrites_a_csv_edited_after_it_wrote_it(capsys, tmp_path):
    """A CSV carries no metadata: its truth file beside it alone said "written by modelgen",
    so a synthetic CSV the user had edited (a row added, a lab export saved under its name)
    was overwritten by the next `data synth --out` of that name. The truth file now records
    the CSV's SHA-256: the unchanged CSV is still replaced, an edited one never."""
    out = tmp_path / "proc.csv"
    argv = ["data", "synth", "--out", out, "--applications", "2", "--duration", "2", "--artefacts", "none"]
    assert main([str(a) for a in argv]) == 0
    assert main([str(a) for a in argv + ["--seed", "1"]]) == 0   # its own, unchanged: replaced
    capsys.readouterr()
    edited = out.read_text() + "99,2,0.4,100,100,1\n"
    out.write_text(edited)
    line = one_line_refusal(capsys, argv + ["--seed", "2"])
    assert "proc.csv" in line and "never overwrites a file of yours" in line
    assert out.read_text() == edited


# ----------------------------------------------------------------------------- degenerate inputs


def _rig_csv(path, apps, n=200, mu=lambda app, k: 0.4 + 0.01 * np.sin(k / 9.0)):
    rows = ["time,application,mu,temperature,normal_force,velocity"]
    for app in apps:
        for k in range(n):
            rows.append(f"{app * 100 + k * 0.01:.2f},{app},{mu(app, k):.6g},{100 + 0.02 * k:.4f},150,2")
    path.write_text("\n".join(rows) + "\n")
    return path


def test_an_application_whose_cof_is_exactly_zero_throughout_fails_naming_the_channel(capsys, tmp_path):
    """An application whose COF column reads exactly 0 at every loaded sample (a channel that
    recorded nothing) was read as a measured coefficient: the Coulomb fit gave mu = 0 with a
    model-error band [0, 0] and the application entered P(stable) as a confidently stable
    brake. It now fails in the reader, with the reason, in every command."""
    import csv

    data = _rig_csv(tmp_path / "rig.csv", (1, 2, 3), mu=lambda app, k: 0.0 if app == 2 else 0.4 + 0.01 * np.sin(k / 9))
    assert main(["data", "info", "--json", str(data)]) == 0
    reasons = [a["reason"] for a in json.loads(capsys.readouterr().out)["applications"]]
    assert reasons[0] == reasons[2] == ""
    assert reasons[1].startswith("mu is exactly 0 at every one of the 200 loaded sample(s)")
    assert main(["fit", "--data", str(data), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "fit")]) == 0
    with open(tmp_path / "fit" / "parameters.csv", newline="") as fh:
        rows = {r["application"]: r for r in csv.DictReader(fh)}
    assert rows["2"]["status"] == "failed" and "recorded nothing" in rows["2"]["reason"]
    assert rows["1"]["status"] == rows["3"]["status"] == "ok"


# ----------------------------------------------------------------------------- adequacy in words


def test_a_law_its_own_data_do_not_determine_is_not_identified_not_called_wrong():
    """Drags at constant load and speed, generated with the Ostermeyer law itself, do not
    determine its parameters: every application is non-identifiable. The verdict read "The
    Ostermeyer law does not describe these data" (verdict `not adequate`) about the law that
    made them. With only non-identifiable rejections and no residual reason it is now `not
    identified`, and the sentence says the data do not determine the law, and that whether it
    describes them is not known; P(stable) stays not determined."""
    from lawdata import law_procedure

    from modelgen import load_model
    from modelgen.identify.fit import fit_application
    from modelgen.uq import adequacy as verdicts
    from modelgen.uq.tasks import AppRecord

    law = load_model("hoffmann_ostermeyer").law
    apps, _ = law_procedure("hoffmann_ostermeyer", "steps", n_apps=3, seed=1, duration=5.0, speeds=(3.0, 3.0))
    fits = [fit_application(app, law) for app in apps]
    assert {f.status for f in fits} == {"non-identifiable"}
    records = [AppRecord("m", f.application, f.status, f.reason, strategy=f.strategy,
                         adequacy={k: v for k, v in f.diagnostics.items() if k.startswith("adequacy_")})
               for f in fits]
    result = verdicts.verdict(records, np.zeros(3, dtype=bool), "Ostermeyer", True)
    assert result["verdict"] == "not identified" and result["p_stable_determined"] is False
    assert result["sentence"].startswith("The data do not determine the Ostermeyer law: most applications are "
                                         "rejected (3 of 3: 3 non-identifiable)")
    assert "does not describe" not in result["sentence"] and "is not known" in result["sentence"]
    # an inadmissible fit among them is evidence against the law: that stays `not adequate`
    records[0].status = "inadmissible"
    assert verdicts.verdict(records, np.zeros(3, dtype=bool), "Ostermeyer", True)["verdict"] == "not adequate"


@pytest.mark.slow
def test_a_p_stable_from_a_minority_is_printed_nowhere_in_the_report(tmp_path):
    """20 five-second applications of the built-in procedure, fitted by equation error: 4 of 20
    Ostermeyer fits are usable, so its P(stable) is not determined (the card says so). The report still printed
    that minority's P(stable) = 0.75 in eight places: the key numbers (nominal, band, sampling
    interval, bootstrap), every alpha-cut, the identification intervals, the operating-point and
    time-scale sweeps and their figures. Each now reads "not determined"; summary.json keeps
    the values beside ``determined: false``."""
    import re

    data = tmp_path / "d20.csv"
    assert main(["data", "synth", "--out", str(data), "--applications", "20", "--duration", "5", "--seed", "2"]) == 0
    out = tmp_path / "study"
    # equation error named: auto would refit the rejected stops by output error and determine it
    assert main(["run", "--data", str(data), "--out", str(out), "--models", "hoffmann_ostermeyer",
                 "--fit-strategy", "equation-error", "--bootstrap", "100", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    p = summary["results"]["hoffmann_ostermeyer"]["p_stable"]
    assert p["determined"] is False and p["nominal"] is not None
    html = (out / "report.html").read_text()
    text = re.sub(r"<[^>]+>", " ", re.sub(r"<(script|style)[^>]*>.*?</\1>|<img[^>]*>", "", html, flags=re.S))
    minority = f"{p['nominal']:.3g}".rstrip("0").rstrip(".")
    cells = re.findall(r"<td[^>]*>([^<]*)</td>", html)
    alphas = {f"{a:.3g}" for a in summary["results"]["hoffmann_ostermeyer"]["fuzzy"]["alpha"]}
    # every row of a P(stable) (its label names it) and every alpha-cut row (its label is an
    # alpha level): no value cell holds the minority's P(stable); counts and ids elsewhere may
    rows = [[re.sub(r"<[^>]+>", "", c).strip() for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", r, flags=re.S)]
            for r in re.findall(r"<tr[^>]*>(.*?)</tr>", html, flags=re.S)]
    judged = [r for r in rows if r and ("P(stable" in r[0] or r[0] in alphas)]
    assert len(judged) >= 9 and not [r for r in judged if minority in r[1:]]
    # nor as a percentage in a sentence or row about stability (other shares, e.g. of the
    # identification's linearised sd agreeing with the sampled one, may read 100.0 %)
    percent = f"{100 * p['nominal']:.1f} %"
    about = [t for t in re.split(r"(?<=[.!?])\s|\s{3,}", text) if "stable" in t]   # sentences, cells
    assert about and not [t for t in about if percent in t]
    assert not [r for r in rows if r and "stable" in r[0] and any(percent in c for c in r[1:])]
    assert cells.count("not determined") >= 9
    assert "no operating-point or time-scale sweep: its P(stable) is not determined" in text
    assert not (out / "time_scale_hoffmann_ostermeyer.png").exists()
    assert not (out / "fuzzy_p_stable.png").exists() and "time_scale_hoffmann_ostermeyer.png" not in summary["outputs"]


# ----------------------------------------------------------------------------- options


def test_cea_workers_beyond_the_usable_cpus_isone_line_refusal(capsys):
    """`cea --workers` had no upper bound (run's and fit's stop at the usable CPUs): 1000 would
    start up to 1000 solver processes, and its default --batch (the number of workers) placed
    1000 shifts per round, though --batch itself stops at 64."""
    from pathlib import Path

    from modelgen.commands.options import max_workers

    model = Path(__file__).parent / "data" / "fe_hoffmann" / "hoffmann_matrix_coulomb.toml"
    line = one_line_refusal(capsys, ["cea", model, "--workers", max_workers() + 1])
    assert f"'--workers': {max_workers() + 1} is not in the range 1<=x<={max_workers()}" in line


@pytest.mark.slow
def test_monte_carlo_on_a_model_without_a_usable_distribution_is_said_not_a_traceback(tmp_path, capsys):
    """`run --mc N` on three short applications: the Ostermeyer law has no usable application,
    and the joint normal fitted to none (or to identical ones, or fewer than its parameters)
    has a covariance Cholesky refuses: the study ended in a LinAlgError traceback after all its
    work. A model without two usable applications, or whose P(stable) is not determined, now
    reports its Monte Carlo as not available with the reason; a singular covariance is drawn
    from by its eigendecomposition."""
    data = tmp_path / "d3.csv"
    assert main(["data", "synth", "--out", str(data), "--applications", "3", "--duration", "5", "--seed", "1"]) == 0
    rows = data.read_text().splitlines()
    first = [r for r in rows[1:] if r.split(",")[1] == "1"]
    same = [rows[0]] + [",".join([f"{float(r.split(',')[0]) + 1000 * k:.2f}", str(k + 1), *r.split(",")[2:]])
                        for k in range(3) for r in first]
    (tmp_path / "same.csv").write_text("\n".join(same) + "\n")   # three identical applications
    for name in ("d3.csv", "same.csv"):
        out = tmp_path / f"study-{name}"
        assert main(["run", "--data", str(tmp_path / name), "--out", str(out), "--mc", "50", "--bootstrap", "50",
                     "--identification-draws", "0", "--no-sweeps", "--quiet"]) == 0, capsys.readouterr().err
        results = json.loads((out / "summary.json").read_text())["results"]
        coulomb, ostermeyer = results["hoffmann_coulomb"]["monte_carlo"], results["hoffmann_ostermeyer"]["monte_carlo"]
        assert coulomb["n_valid"] == 50 and 0.0 <= coulomb["p_stable"] <= 1.0
        assert ostermeyer["available"] is False and ostermeyer["p_stable"] is None and ostermeyer["reason"]
        assert ostermeyer["reason"] in (out / "report.html").read_text()


@pytest.mark.parametrize("argv", [
    ["run", "--out", "{tmp}/o", "--data", "{data}"],
    ["fit", "--out", "{tmp}/o", "--data", "{data}"],
    ["data", "info", "{data}"],
])
@pytest.mark.parametrize("option, value, needle", [
    ("--profile", "", "--profile: empty value"),
    ("--columns", "", "--columns: empty mapping"),
    ("--columns", " , ", "--columns: empty mapping"),
])
def test_an_empty_profile_or_column_mapping_is_one_line_not_ignored(guarded, capsys, tmp_path, argv, option,
                                                                    value, needle):
    """`--profile "$PROFILE"` with the variable unset: the empty value was taken as no
    profile, and the file was read plainly, without the decimal comma, units or mapping the
    user meant (with --columns: without the mapping)."""
    data = _rig_csv(tmp_path / "rig.csv", (1,))
    argv = [a.format(tmp=tmp_path, data=data) for a in argv] + [option, value]
    assert needle in one_line_refusal(capsys, argv)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("option", ["--set", "--initial-state", "--columns"])
def test_simulate_options_with_an_empty_value_areone_line_refusal(capsys, tmp_path, option):
    """`simulate --set ''` (and --initial-state, --columns) simulated at the defaults as if the
    option were not given, where `run --set ''` and `cea --set ''` refuse."""
    inputs = tmp_path / "in.csv"
    inputs.write_text("time,v_r\n0,1\n1,1.5\n2,2\n")
    line = one_line_refusal(capsys, ["simulate", "ratestate.toml", "--inputs", inputs, option, ""])
    assert line.endswith(f"{option}: expected NAME=VALUE, got ''")


def test_fit_set_with_an_empty_value_isone_line_refusal(guarded, capsys, tmp_path):
    data = _rig_csv(tmp_path / "rig.csv", (1,))
    line = one_line_refusal(capsys, ["fit", "--data", data, "--out", tmp_path / "o", "--set", ""])
    assert line.endswith("--set: expected NAME=VALUE, got ''") and not (tmp_path / "o").exists()


def test_a_time_scale_sweep_without_a_usable_application_is_not_available():
    """With no usable application the sweep was `available` with P(stable) null at every f
    and its "largest departure" placed at f = 0.001, a location no data gave."""
    from types import SimpleNamespace

    from modelgen import load_model
    from modelgen.uq import operating

    ms = SimpleNamespace(model=load_model("hoffmann_ostermeyer"), nominal=np.full(3, np.nan))
    sweep = operating.time_scale_sweep(ms, np.ones(3), frozen=np.full(3, np.nan))
    assert sweep == {"available": False, "reason": "no usable application: no law to scale"}
