"""``simulate_law`` / ``modelgen simulate``: holds, conventions, start states, errors; sign declarations."""

import math
from pathlib import Path

import numpy as np
import pytest

import modelgen
from modelgen.errors import UserError
from modelgen.lawsim import hold, steady

RSF = Path(__file__).parent / "data" / "rsfmodel"


def _slide_hold_slide(dt=0.5):
    t = np.arange(0.0, 60.0 + dt / 2, dt)
    return {"time": t, "v_lp": np.where((t >= 10.0) & (t < 40.0), 0.0, 10.0)}


def test_hold_against_an_independent_integration():
    """A 30 s hold (load point at rest, V = 0) of the spring-slider, against a hand-written
    right-hand side integrated by scipy's DOP853 over each constant-velocity segment."""
    from scipy.integrate import solve_ivp

    p = dict(mu0=0.6, a=0.005, b=0.01, D_c=10.0, v_ref=10.0, k=1e-3)
    inputs = _slide_hold_slide()
    out = modelgen.simulate_law(RSF / "spring_dieterich.toml", inputs, params=p, input_hold="zoh",
                                initial_state={"x_lp": 0.0}, rtol=1e-12, atol=1e-14)

    def rhs(t, y, vlp):
        mu, theta = y
        v = p["v_ref"] * math.exp((mu - p["mu0"] - p["b"] * math.log(p["v_ref"] * theta / p["D_c"])) / p["a"])
        return [p["k"] * (vlp - v), 1.0 - v * theta / p["D_c"]]

    t = inputs["time"]
    y, ref = [0.6, 1.0], [[0.6, 1.0]]     # steady state at 10 um/s: theta = D_c/v = 1 s
    for lo, hi, vlp in ((0.0, 10.0, 10.0), (10.0, 40.0, 0.0), (40.0, 60.0, 10.0)):
        keep = (t > lo) & (t <= hi)
        sol = solve_ivp(rhs, (lo, hi), y, method="DOP853", t_eval=t[keep], rtol=1e-12, atol=1e-14, args=(vlp,))
        ref += sol.y.T.tolist()
        y = sol.y[:, -1]
    ref = np.array(ref)
    assert out.attrs["initial_state"]["theta"] == pytest.approx(1.0, rel=1e-12)
    assert np.max(np.abs(out["mu"] - ref[:, 0])) < 1e-9
    assert np.max(np.abs(out["theta"] - ref[:, 1]) / ref[:, 1]) < 1e-9
    # during the hold the friction relaxes and the state heals (grows); it peaks on reloading
    hold_rows = (t > 10.0) & (t <= 40.0)
    assert np.all(np.diff(out["theta"][hold_rows]) > 0) and out["mu"][t == 40.0][0] < 0.6
    assert out["x_lp"][-1] == pytest.approx(10.0 * 30.0, abs=1e-9)


def test_rate_state_law_heals_at_rest():
    """The shipped ageing law at v_r = 0: theta' = 1 exactly, and the coefficient (ln 0) is
    reported as not defined rather than returned silently."""
    t = np.arange(0.0, 20.0 + 1e-9, 0.5)
    v = np.where((t >= 5.0) & (t < 15.0), 0.0, 0.5)
    out = modelgen.simulate_law("ratestate.toml", {"time": t, "velocity": v}, input_hold="zoh")
    theta = out["theta"]
    assert theta[0] == pytest.approx(0.5 / 0.5)      # D_c / v_r
    rows = (t >= 5.0) & (t <= 15.0)
    np.testing.assert_allclose(theta[rows], theta[t == 5.0][0] + (t[rows] - 5.0), rtol=1e-9)
    assert any("coefficient is not finite at 20 sample(s)" in w for w in out.attrs["warnings"])


def test_linear_hold_is_the_shared_default():
    """The generator and every fit read inputs the same way (linear between samples)."""
    from modelgen.codegen import simulate as generated
    from modelgen.data import truthlaw, truthode
    from modelgen.identify import bands, casadi_law

    assert hold.DEFAULT == "linear"
    assert {generated.INPUT_HOLD, truthlaw.INPUT_HOLD, bands.INPUT_HOLD, casadi_law.INPUT_HOLD,
            truthode._application.__defaults__[0]} == {hold.DEFAULT}
    u0, u1 = np.array([1.0]), np.array([3.0])
    assert hold.rk4_stages(u0, u1)[1] == 2.0 and hold.rk4_stages(u0, u1, "zoh")[2] == 1.0
    t = np.arange(6.0)
    assert list(hold.breakpoints(t, [[1, 1, 1, 2, 2, 2]], "zoh")) == [0, 3, 5]
    assert list(hold.breakpoints(t, [[1, 1, 1, 2, 3, 4]], "linear")) == [0, 2, 5]


def test_linear_inputs_are_integrated_exactly():
    """theta' = 1 - v theta / D_c with v ramping linearly, sampled irregularly: against the closed form."""
    t = np.array([0.0, 0.3, 0.35, 1.2, 2.0, 2.05, 3.1, 4.0])     # irregular stamps
    v = 0.5 + 0.25 * t
    out = modelgen.simulate_law("ratestate.toml", {"time": t, "velocity": v}, initial_state={"theta": 2.0},
                                rtol=1e-12, atol=1e-14)
    from scipy.integrate import quad

    D = 0.5
    phase = lambda s: (0.5 * s + 0.125 * s * s) / D        # noqa: E731 - integral of v/D_c
    exact = [math.exp(-phase(T)) * (2.0 + quad(lambda s: math.exp(phase(s)), 0.0, T, epsabs=1e-14)[0]) for T in t]
    np.testing.assert_allclose(out["theta"], exact, rtol=1e-9)


def test_steady_state_methods():
    # Newton alone diverges from 0 on atan (|guess - root| > 1.39); the line search or the
    # continuation from the shifted problem reaches it
    x, how = steady.steady_state(lambda x: np.arctan(x - 3.0), lambda x: np.diag(1 / (1 + (x - 3.0) ** 2)), [0.0])
    assert x[0] == pytest.approx(3.0, abs=1e-12) and how in ("newton", "pseudo-transient", "continuation")
    P = steady._Problem(lambda x: np.arctan(x - 3.0), lambda x: np.diag(1 / (1 + (x - 3.0) ** 2)), [0.0], {})
    assert not steady._newton(P, np.array([0.0]), line_search=False)[1]     # plain Newton diverges
    z, ok = steady._continuation(P, np.array([0.0]))                       # the continuation does not
    assert ok and z[0] == pytest.approx(3.0, abs=1e-10)
    with pytest.raises(steady.NoSteadyState, match="newton: .*pseudo-transient: .*continuation"):
        steady.steady_state(lambda x: x * x + 1.0, lambda x: np.diag(2 * x), [1.0])


def test_cli_simulate(tmp_path, capsys):
    from modelgen.cli import main

    t = np.arange(0.0, 3.01, 0.5)
    (tmp_path / "in.csv").write_text("time;V\n" + "".join(f"{a};{b}\n" for a, b in zip(t, [1, 1, 0, 0, 2, 2, 2])))
    out = tmp_path / "out.parquet"
    assert main(["simulate", str(RSF / "spring_dieterich.toml"), "--inputs", str(tmp_path / "in.csv"),
                 "--columns", "v_lp=V", "--initial-state", "x_lp=0", "--input-hold", "zoh", "--set", "k=0.01",
                 "--out", str(out)]) == 0
    import pyarrow.parquet as pq

    table = pq.read_table(out)
    assert table.column_names == ["time", "v_lp", "mu", "theta", "x_lp", "v"]
    assert table.column("x_lp").to_pylist()[-1] == pytest.approx(0.5 * (1 + 1 + 0 + 0 + 2 + 2), abs=1e-9)
    assert "x_lp = 0 (given)" in capsys.readouterr().out
    for args, message in (
            (["--set", "kk=1"], "unknown parameter 'kk'"),
            (["--set", "k=x"], "--set: k='x' is not a number"),
            (["--initial-state", "nope=1"], "'nope' is not a state"),
            ([], "no steady state of x_lp: its rate does not depend on the states"),
            (["--columns", "v_lp=W"], "missing column 'W'"),
            (["--input-hold", "cubic"], "Invalid value for '--input-hold'")):
        extra = [] if any(a in ("--initial-state",) for a in args) or message.startswith("no steady") else \
            ["--initial-state", "x_lp=0"]
        columns = [] if "--columns" in args else ["--columns", "v_lp=V"]
        status = main(["simulate", str(RSF / "spring_dieterich.toml"), "--inputs", str(tmp_path / "in.csv"),
                       *columns, *extra, *args])
        err = capsys.readouterr().err
        assert status == 2 and message in err and "Traceback" not in err, (args, err)
    (tmp_path / "text.csv").write_text("time,velocity\n0,1\n0.3,x\n")
    assert main(["simulate", "ratestate.toml", "--inputs", str(tmp_path / "text.csv")]) == 2
    assert "column 'velocity' is not numeric: row 2 holds 'x'" in capsys.readouterr().err
    assert main(["simulate", "nolaw.toml", "--inputs", str(tmp_path / "text.csv")]) == 2
    assert "nolaw.toml: no such law file (shipped laws: coulomb.toml" in capsys.readouterr().err
    (tmp_path / "back.csv").write_text("time,velocity\n0,1\n1,1\n0.5,1\n")
    assert main(["simulate", "ratestate.toml", "--inputs", str(tmp_path / "back.csv")]) == 2
    assert "time does not increase at row 3" in capsys.readouterr().err


def test_declared_signs(tmp_path):
    from modelgen.identify.base import prepare
    from modelgen.identify.least_squares import Transform
    from modelgen.symbolic.derive import friction_law
    from modelgen.symbolic.spec import read_law

    law = prepare(friction_law(read_law(Path(modelgen.__file__).parent / "models" / "ratestate.toml"))[0])
    tr = Transform(law, ("mu_0", "a", "b", "D_c"), {"b": -0.004})
    signs = dict(zip(tr.names, tr.signs))
    assert signs == {"mu_0": 1.0, "a": 1.0, "b": 0.0, "D_c": 1.0}
    # b is fitted as it is: a negative start stays negative, a positive parameter in logarithms
    theta = tr.to_theta({"mu_0": 0.4, "a": 0.01, "b": -0.004, "D_c": 0.5})
    full = dict(zip(law.params, tr.full(theta)))
    assert full["b"] == -0.004 and full["a"] == pytest.approx(0.01) and theta[1] == pytest.approx(math.log(0.01))
    text = (RSF / "spring_ruina.toml").read_text()
    for change, message in (('description = "direct-effect coefficient", sign = "positive"',
                             'parameters.a.sign'),):
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace('a = { default = 0.01', 'a = { default = -0.01'))
        with pytest.raises(UserError, match=r"parameters\.a\.sign.*-0\.01 is not positive"):
            read_law(bad)
        assert change in text and message
    bad.write_text(text.replace('sign = "positive" }\nb', 'sign = "up" }\nb'))
    with pytest.raises(UserError, match=r"parameters\.a\.sign.*expected one of positive, negative, any"):
        read_law(bad)
    bad.write_text(text + '\n[fit]\nbounds = { a = [-1.0, 1.0] }\n')
    with pytest.raises(UserError, match=r"fit\.bounds\.a.*leave the declared sign \(positive\)"):
        read_law(bad)


def test_generator_truth_is_the_simulated_law(tmp_path):
    """The synthetic generator (one stiff integration per application for a nonlinear law)
    and ``simulate_law`` use the same input convention: the truth of a velocity-step
    application is the law simulated along its own inputs (measured 7e-9 in mu)."""
    from modelgen.data import synth

    law = tmp_path / "spring2.toml"
    law.write_text((RSF / "spring_dieterich2.toml").read_text() + '\n[measured]\nv_lp = "velocity"\n'
                                                                  'coefficient = "mu"\n')
    proc = synth.generate(2, duration=10.0, law=law, schedule="velocity_steps")
    tr = proc.truth
    app = 1
    mu = tr["mu_law"][app]
    loaded = np.isfinite(mu)
    theta = {s: tr[f"state_{s}"][app][loaded] for s in ("theta1", "theta2")}
    v = tr["velocity"][app][loaded]
    assert np.ptp(v) > 0.05 and np.ptp(mu[loaded]) > 5e-4                # steps, and a response
    out = modelgen.simulate_law(law, {"time": np.arange(v.size) * 0.01, "v_lp": v},
                                params={k: float(x[app]) for k, x in proc.params.items()},
                                initial_state={"mu": mu[loaded][0], **{s: x[0] for s, x in theta.items()}},
                                input_hold="linear", rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(out["mu"] - mu[loaded])) < 1e-7
    assert np.max(np.abs(out["theta2"] / theta["theta2"] - 1)) < 1e-6
    # the start of application 1 is the steady state at its first input (found by the shared solver)
    v0 = tr["velocity"][0][np.isfinite(tr["mu_law"][0])][0]
    assert tr["state_theta1"][0][np.isfinite(tr["mu_law"][0])][0] == pytest.approx(proc.params["D_c1"][0] / v0,
                                                                                    rel=1e-9)


def test_undeclared_sign_is_fitted_through_zero():
    """Velocity-strengthening rate-and-state data (b = -0.006 < 0) fitted from the law's
    positive default b = 0.018: b has no declared sign, so it is fitted as it is and found
    negative (a log transform kept it positive whatever the data)."""
    from lawdata import law_procedure

    from modelgen import load_model
    from modelgen.identify.fit import fit_application, prepare

    apps, truth = law_procedure("hoffmann_ratestate", "steps", n_apps=3, seed=21, duration=12.0,
                                nominal={"b": -0.006}, speeds=(0.3, 0.6, 1.0, 1.6, 2.5), fixed=("v_0",),
                                scatter=0.05)
    law = prepare(load_model("hoffmann_ratestate").law)
    assert law.defaults["b"] > 0 and "b" not in law.signs and law.signs["a"] == 1
    fits = [fit_application(a, law) for a in apps]
    assert all(f.status == "ok" for f in fits)
    b = np.array([f.params["b"] for f in fits])
    se = np.array([np.sqrt(np.diag(f.covariance))[law.params.index("b")] for f in fits])
    assert np.all(b < 0)
    # measured: within 0.5, 1.9 and 2.3 standard errors of the truth
    assert np.all(np.abs(b - truth["b"]) < 4 * se), (b, truth["b"], se)
