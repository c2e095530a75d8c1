"""Discovery of laws whose coefficient is a function of the speed or of an unmeasured
ageing state (the coefficient library, nonlinear parameters scanned): a Stribeck truth and
a rate-and-state truth are discovered as such, with their scanned parameters near the
truth, and a truth outside the library (a friction peak at one speed) is refused."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import modelgen
from modelgen import load_model
from modelgen.errors import UserError
from modelgen.identify import coefficient_library as cl
from modelgen.identify.discovery import DiscoveryOptions, discover_procedure

MODELS = Path(modelgen.__file__).parent / "models"
CONTROL = Path(__file__).resolve().parent.parent / "benchmarks" / "laws" / "control_hump.toml"


def _procedure(tmp_path, law: Path, schedule: str, n: int, seed: int = 3, duration: float | None = None):
    from modelgen.data import open_procedure, synthesize

    path = tmp_path / f"{law.stem}_{seed}.parquet"
    synthesize(path, n_applications=n, seed=seed, law=str(law), scatter=0.1, schedule=schedule,
               artefacts="realistic", duration=duration)
    return open_procedure(path)


def test_shipped_laws_in_the_coefficient_library():
    assert cl.expected_terms(load_model("hoffmann_stribeck").law, "v_r") == ["1", "exp(-(v_r/v_c))"]
    assert cl.expected_terms(load_model("hoffmann_ratestate").law, "v_r") == ["1", "log(v_r)", "log(theta)"]
    assert cl.expected_terms(load_model("hoffmann_coulomb").law, "v_r") == ["1"]
    assert cl.expected_terms(load_model("hoffmann_ostermeyer").law, "v_r") is None      # a rate law of mu


def test_control_law_is_outside_both_libraries():
    from modelgen.symbolic.derive import friction_law
    from modelgen.symbolic.spec import read_law

    law, _ = friction_law(read_law(CONTROL))
    assert cl.expected_terms(law, "v_r") is None


def test_ageing_state_is_the_exact_solution():
    """log(theta) of the library against an ODE solver on a velocity step (a raised-cosine
    transition of 0.2 s, as the schedules have) from a start away from the steady state."""
    from scipy.integrate import solve_ivp

    def speed(tt):
        x = np.clip((np.asarray(tt) - 8.0) / 0.2, 0.0, 1.0)
        return 0.01 + 0.09 * 0.5 * (1.0 - np.cos(np.pi * x))

    t = np.linspace(0.0, 20.0, 2001)
    v = speed(t)
    slip = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    d_c = np.array([0.05, 0.5])
    log_p, S = cl._ageing_log_theta(slip, np.diff(t), d_c)
    theta0 = 7.0
    ours = np.logaddexp(np.log(theta0) - S, log_p)
    for i, dc in enumerate(d_c):
        ref = solve_ivp(lambda tt, th, dc=dc: 1.0 - speed(tt) * th / dc, (0, 20), [theta0], t_eval=t,
                        rtol=1e-10, atol=1e-12, max_step=0.005).y[0]
        assert np.max(np.abs(ours[i] - np.log(ref))) < 2e-3
        assert abs(ours[i][-1] - np.log(dc / 0.1)) < 1e-3 if dc < 0.1 else True      # steady state D_c / v


def test_stribeck_exponent_is_told_apart():
    """A clean record of a Stribeck fall with exponent 2 selects the exponent-2 term at its
    characteristic speed, not the shipped exponent 1: the scanned family decides, not the name
    (the speed is the library's placeholder ``v`` when the caller does not name it)."""
    rng = np.random.default_rng(0)
    t = np.arange(0, 30, 0.01)
    v = 1.0 - 0.9 * t / 30
    mu = 0.38 + 0.12 * np.exp(-(v / 0.5) ** 2) + 0.0025 * rng.standard_normal(t.size)
    sc = cl.scan(1, t, v, mu)
    terms, value = cl.own_selection(sc)
    assert terms == ["1", "exp(-(v/v_c)**2)"]
    assert abs(value / 0.5 - 1) < 0.06
    st = cl.select([cl.scan(i, t, v, 0.38 + 0.12 * np.exp(-(v / 0.5) ** 2) + 0.0025 * rng.standard_normal(t.size))
                    for i in range(6)], n_bootstrap=10)
    assert st.terms == ["1", "exp(-(v/v_c)**2)"] and st.unexplained < 0.05 and st.frequency == 1.0


def test_stribeck_truth_is_discovered(tmp_path):
    procedure = _procedure(tmp_path, MODELS / "stribeck.toml", "stops", 12, duration=20.0)
    found = discover_procedure(procedure, load_model("hoffmann_stribeck").law)
    assert found.discovered() == ("coefficient", ["1", "exp(-(v_r/v_c))"])
    assert found.law_matches is True
    st = found.coefficient
    assert st.parameter[0] == cl.SPEED_SCALE == "v_c" and abs(st.parameter[1] / 0.5 - 1) < 0.25     # truth 0.5 m/s
    assert st.coefficients["exp(-(v_r/v_c))"] > 0 and st.unexplained < 0.05
    assert "exp(-(v_r/0." in st.law()
    assert all(d.status == "ok" and d.law_in_pool for d in found.applications)
    few = discover_procedure(list(procedure.applications())[:3], load_model("hoffmann_stribeck").law)
    assert few.discovered()[0] == "not pooled" and few.law_matches is None     # too few to pool: no verdict


def test_ratestate_truth_is_discovered(tmp_path):
    procedure = _procedure(tmp_path, MODELS / "ratestate.toml", "velocity_steps", 8, duration=30.0)
    found = discover_procedure(procedure, load_model("hoffmann_ratestate").law)
    assert found.discovered() == ("coefficient", ["1", "log(v_r)", "log(theta)"])
    assert found.law_matches is True
    st = found.coefficient
    assert st.parameter[0] == cl.SLIP_SCALE == "L_c" and abs(st.parameter[1] / 0.5 - 1) < 0.3       # truth 0.5 m
    # a ~ 0.012, b ~ 0.018 (scatter 10 %), theta in seconds
    assert 0.008 < st.coefficients["log(v_r)"] < 0.016 and 0.012 < st.coefficients["log(theta)"] < 0.024
    assert sum(bool(d.law_matches) for d in found.applications) >= 7


def test_outside_the_library_is_refused(tmp_path):
    procedure = _procedure(tmp_path, CONTROL, "stops", 12, duration=20.0)
    found = discover_procedure(procedure, load_model("hoffmann_stribeck").law)
    kind, reason = found.discovered()
    assert kind == "outside" and "unexplained" in reason
    assert found.law_matches is False and not found.coefficient.found
    assert found.coefficient.best_terms is not None                  # the best candidate is named
    assert found.coefficient.unexplained > 0.5                       # measured 1.00 (a truth: < 0.01)
    # candidates that fit the peak partly have terms of either sign or a scanned value that
    # scatters between applications: none is admissible beyond the constant
    assert all(not c["admissible"] for c in found.coefficient.candidates if c["terms"] != "1")


def test_coefficient_options_are_checked():
    with pytest.raises(UserError, match="sign_agreement must be in"):
        DiscoveryOptions(sign_agreement=1.5)
    with pytest.raises(UserError, match="max_unexplained must be a finite number"):
        DiscoveryOptions(max_unexplained=-1.0)
    with pytest.raises(UserError, match="coefficient_library must be true or false"):
        DiscoveryOptions(coefficient_library=1)


@pytest.mark.slow
def test_fit_discover_reports_the_law(tmp_path, capsys):
    from modelgen.cli import main
    from modelgen.data import synthesize

    data = tmp_path / "stribeck.parquet"
    synthesize(data, n_applications=8, seed=4, law=str(MODELS / "stribeck.toml"), scatter=0.1, schedule="stops",
               duration=15.0)
    assert main(["fit", "--data", str(data), "--model", "hoffmann_stribeck", "--out", str(tmp_path / "out"),
                 "--discover"]) == 0
    out = capsys.readouterr().out
    assert "the coefficient as a law of the speed" in out and "exp(-(v_r/0." in out and "(the law's terms)" in out
    with open(tmp_path / "out" / "discovery_coefficient.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(cl.SUPPORTS)
    assert [r["terms"] for r in rows if r["chosen"] == "True"] == ["1 + exp(-(v_r/v_c))"]
    with open(tmp_path / "out" / "discovery.csv") as fh:
        apps = list(csv.DictReader(fh))
    assert all(r["status"] == "ok" and r["coefficient_in_pool"] == "True" for r in apps)
