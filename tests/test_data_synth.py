"""Synthetic procedure: schedule, truth of any law, integration accuracy, artefacts, files,
bad input, interrupted writes and the calibration of the default procedure."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from modelgen.cli import main
from modelgen.data import read_truth, synth, synthesize
from modelgen.data.artefacts import CHANNELS
from modelgen.data.procfile import load_procedure
from modelgen.data.schedule import make_plan, profiles
from modelgen.data.truthlaw import compiled, simulate
from modelgen.errors import UserError
from modelgen.paths import models_dir

LAWS = Path(__file__).parent / "data" / "procedures"
COULOMB_CRITICAL_MU = 0.39


@pytest.fixture(scope="module")
def pair():
    """The default procedure scaled to 8 applications of 6 s, without and with artefacts."""
    return (synth.generate(8, seed=4, duration=6.0, artefacts="none"),
            synth.generate(8, seed=4, duration=6.0, artefacts="realistic"))


def _equal(a, b):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_deterministic_and_seeded(pair):
    again = synth.generate(8, seed=4, duration=6.0, artefacts="realistic")
    for col in synth.COLUMNS:
        _equal(again.measured[col].values, pair[1].measured[col].values)
    other = synth.generate(8, seed=5, duration=6.0, artefacts="realistic")
    assert not np.allclose(other.measured["mu"].values[:500], again.measured["mu"].values[:500])


def test_switches_keep_truth_parameters_and_noise(pair):
    clean, real = pair
    loaded = real.truth["phase"].values == 1
    for name in clean.params:
        _equal(clean.params[name], real.params[name])
    for col in ("mu", "mu_law", "temperature", "normal_force", "velocity", "patch"):
        _equal(clean.truth[col].values, real.truth[col].values[loaded])
    spiked = real.truth["spike"].values[loaded] != 0
    for col in ("time", "mu", "temperature", "velocity"):
        got = real.measured[col].values[loaded]
        keep = np.isfinite(got) & ~spiked
        _equal(got[keep], clean.measured[col].values[keep])
    force = real.measured["normal_force"].values[loaded]
    keep = np.isfinite(force) & ~spiked
    np.testing.assert_allclose(force[keep] - clean.measured["normal_force"].values[keep], -0.8, atol=1e-9)
    # the model error off: same parameters and noise, the difference is exactly the patch term
    off = synth.generate(8, seed=4, duration=6.0, model_error_on=False)
    _equal(off.truth["mu"].values, off.truth["mu_law"].values)
    _equal(off.params["alpha"], clean.params["alpha"])
    assert np.abs(clean.truth["patch"].values).max() > 0.003
    np.testing.assert_allclose(clean.measured["mu"].values - off.measured["mu"].values,
                               clean.truth["mu_law"].values * clean.truth["patch"].values, atol=1e-15)


def test_artefacts_are_realistic_and_recorded(tmp_path):
    """Unloaded lead-in/out, offset, three dropouts per application, spikes: all in the truth file."""
    proc = tmp_path / "spiky.toml"
    proc.write_text((LAWS / "stribeck_stops.toml").read_text().replace('law = "stribeck.toml"',
                                                                      f'law = "{LAWS / "stribeck.toml"}"')
                    + "\n[artefacts]\nspike_rate = 0.002\n")
    path = tmp_path / "r.parquet"
    synthesize(path, 10, seed=2, duration=8.0, procedure=proc, artefacts="realistic")
    measured = pq.read_table(path).to_pydict()
    truth = pq.read_table(synth.truth_path(path), columns=["application", "phase", "dropout", "spike"]).to_pydict()
    phase, app = np.array(truth["phase"]), np.array(measured["application"])
    assert len(phase) == len(app)
    art = synth.read_artefacts(path)
    assert art["force_offset"] == -0.8
    unloaded = phase != 1
    force = np.array(measured["normal_force"])[unloaded]
    cof = np.array(measured["mu"])[unloaded]
    assert unloaded.sum() == art["lead_in"].sum() + art["lead_out"].sum()
    assert np.all((art["lead_in"] >= 50) & (art["lead_in"] <= 150) & (art["lead_out"] >= 30))
    assert abs(np.nanmean(force) + 0.8) < 0.05 and 0.2 < np.nanstd(force) < 0.3   # ±0.5 N around -0.8 N
    assert np.mean((cof < 0) | (cof > 2)) > 0.3          # F_t / F_n of sensor noise
    for k in range(10):                                   # lead-in rows come first in every application
        rows = phase[app == k + 1]
        assert np.all(rows[:art["lead_in"][k]] == 0) and rows[art["lead_in"][k]] == 1
    # every NaN of the file is a recorded dropout, and every dropout is NaN
    d = art["dropouts"]
    assert np.all((d["length"] >= 1) & (d["length"] <= 20))
    counts = np.bincount(np.array(read_truth(path)["n_dropouts"]))
    assert counts.nonzero()[0].tolist() == [3]
    mask = np.array(truth["dropout"])
    for bit, channel in enumerate(CHANNELS):
        _equal(np.isnan(np.array(measured[channel])), (mask >> bit) & 1 == 1)
    s = art["spikes"]
    assert len(s["application"]) >= 5
    first_row = np.searchsorted(app, s["application"])
    for a, channel, start, row in zip(s["application"], s["channel"], s["start"], first_row + s["start"]):
        assert truth["phase"][row] == 1 and row - np.searchsorted(app, a) == start
        value = measured[channel][row]
        if np.isfinite(value):
            neighbours = np.array(measured[channel][row - 2:row] + measured[channel][row + 1:row + 3])
            ratio = value / np.nanmedian(neighbours)
            assert 0.0 <= ratio < 0.85 or 1.15 < ratio <= 2.05, (channel, ratio)
    assert read_truth(path)["n_spikes"].sum() == len(s["application"])


def test_truth_file_round_trip(tmp_path, pair):
    _, real = pair
    path = tmp_path / "p.csv"
    truth_file = synthesize(path, 8, seed=4, duration=6.0, artefacts="realistic")
    assert truth_file == tmp_path / "p.truth.parquet"
    import pyarrow.csv as pcsv

    measured = pcsv.read_csv(path)
    for col in synth.COLUMNS:
        np.testing.assert_allclose(measured.column(col).to_numpy(), real.measured[col].values, rtol=1e-15)
    t = read_truth(path)
    _equal(t["application"], np.arange(1, 9))
    for name in real.params:
        _equal(t[name], real.params[name])
    assert list(t["type"]) == list(real.per_application["type"])
    meta = t["metadata"]
    assert meta["seed"] == 4 and meta["artefacts"] == "realistic" and meta["law"] == "ostermeyer"
    assert meta["nominal_parameters"]["beta"] == 3000.0
    signals = pq.read_table(truth_file, columns=["mu_law", "temperature"])
    _equal(signals.column("mu_law").to_numpy(), real.truth["mu_law"].values)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv", "p.truth.parquet"]


# --- schedule ----------------------------------------------------------------------------

def test_ak_master_schedule_blocks_and_profiles():
    spec = load_procedure()
    plan = make_plan(spec.schedule, spec.rig, 461, 50.0, 100.0)
    names = [spec.schedule.blocks[b].name for b in plan.block]
    assert [names.count(b.name) for b in spec.schedule.blocks] == [40, 27, 60, 180, 36, 15, 18, 45, 40]
    assert abs(plan.n_samples.mean() / 100.0 - 50.0) < 0.01 and 2.2e6 < plan.n_samples.sum() < 2.4e6
    types = set(plan.type_names())
    assert types == {"stop", "drag", "pressure-steps"}
    stop = int(np.flatnonzero(plan.type_names() == "stop")[0])
    force, speed = profiles(plan, np.array([stop]), np.arange(plan.n_samples[stop]))
    assert speed[0, 0] == plan.set_velocity[stop] and speed[0, -1] == pytest.approx(plan.final_velocity[stop])
    assert plan.final_velocity[stop] <= 0.25 * plan.set_velocity[stop]      # the speed varies 4x or more
    np.testing.assert_allclose(np.diff(speed[0], 2), 0.0, atol=1e-12)       # linear deceleration
    steps = int(np.flatnonzero(plan.type_names() == "pressure-steps")[0])
    force, speed = profiles(plan, np.array([steps]), np.arange(plan.n_samples[steps]))
    quarter = plan.n_samples[steps] // 4
    np.testing.assert_allclose(force[0, [quarter - 1, 2 * quarter - 1, 3 * quarter - 1, -1]],
                               [100.0, 200.0, 300.0, 200.0])
    assert np.ptp(speed) == 0.0
    fade = np.flatnonzero(np.array(names) == "fade")
    assert np.all(plan.pause[fade] == 10.0) and np.all(plan.pause[plan.block == 6] == 120.0)
    # scaled to another size: order kept, counts proportional, total exact
    small = make_plan(spec.schedule, spec.rig, 100, 50.0, 100.0)
    assert small.n == 100 and np.all(np.diff(small.block) >= 0) and np.sum(small.block == 3) == 39
    with pytest.raises(UserError, match="block 'bedding'.*need at least 100"):
        make_plan(spec.schedule, spec.rig, 461, 5.0, 10.0)


# --- integration -------------------------------------------------------------------------

def _reference(law, params, inputs, dt, x0):
    """scipy DOP853 at rtol 1e-10 on the linearly interpolated inputs."""
    from scipy.integrate import solve_ivp

    n = len(inputs[0])
    t = np.arange(n) * dt

    def rates(tt, x):
        u = [np.interp(tt, t, ui) for ui in inputs]
        with np.errstate(invalid="ignore"):    # trial stages may leave the law's domain; the solver retries
            return [float(r) for r in law.rates(list(x), u, [params[k] for k in law.params])]

    return solve_ivp(rates, (0.0, t[-1]), x0, t_eval=t, rtol=1e-10, atol=1e-13, method="DOP853").y


OSTERMEYER = {"alpha": 1e-4, "beta": 3000.0, "gamma": 10.7, "delta": 0.08, "epsilon": 0.04, "T0": 110.0}


def test_linear_law_exact_at_constant_input_and_accurate_on_a_stop():
    law = compiled(models_dir() / "ostermeyer.toml")
    assert law.linear
    n, dt, P = 3001, 0.01, 900.0
    out = simulate(law, OSTERMEYER, {"F_n": np.full((1, n), 300.0), "v_r": np.full((1, n), P / 300.0)}, dt,
                   {"mu": [0.3], "T_p": [90.0]})
    t = np.arange(n) * dt
    p = OSTERMEYER
    a, d = p["alpha"] * (p["beta"] + P), p["delta"]
    T_inf = p["T0"] + p["epsilon"] * P
    b = p["alpha"] * p["gamma"]
    mu = (0.3 * np.exp(-a * t) + b * T_inf * (1 - np.exp(-a * t)) / a
          + b * (90.0 - T_inf) * (np.exp(-d * t) - np.exp(-a * t)) / (a - d))
    np.testing.assert_allclose(out["T_p"][0], T_inf + (90.0 - T_inf) * np.exp(-d * t), rtol=1e-12)
    np.testing.assert_allclose(out["mu"][0], mu, rtol=1e-11)
    # a fade stop: ramp-in and speed falling 14 -> 2.8 m/s; measured 9e-7 (mu), 3e-8 (T)
    t = t[:800]
    force = 300.0 * (0.1 + 0.9 * (0.5 - 0.5 * np.cos(np.pi * np.clip(t / 3.0, 0.0, 1.0))))
    speed = 14.0 + (2.8 - 14.0) * t / t[-1]
    out = simulate(law, OSTERMEYER, {"F_n": force[None], "v_r": speed[None]}, dt, {"mu": [0.3], "T_p": [120.0]})
    ref = _reference(law, OSTERMEYER, [force, speed], dt, [0.3, 120.0])
    assert np.max(np.abs(out["mu"][0] / ref[0] - 1)) < 2e-6
    assert np.max(np.abs(out["T_p"][0] / ref[1] - 1)) < 1e-7


def test_nonlinear_law_substeps_to_the_reference():
    """Slip law on velocity steps: exponential Rosenbrock-Euler with step doubling (measured 1e-8);
    the ageing law (linear in theta, exact per step for midpoint inputs) within 3e-4 at the steps."""
    spec = load_procedure(law=LAWS / "ratestate_slip.toml", schedule="velocity_steps")
    plan = make_plan(spec.schedule, spec.rig, 3, 20.0, 100.0)
    _, speed = profiles(plan, np.array([0]), np.arange(250, 1050))       # the first two steps
    params = {"mu_0": 0.4, "a": 0.012, "b": 0.018, "v_0": 0.03, "L": 0.02}
    start = {"theta": [0.02 / speed[0, 0]]}
    for name, bound in (("ratestate_slip.toml", 1e-6), ("ratestate.toml", 3e-4)):
        law = compiled(LAWS / name)
        assert law.linear == (name == "ratestate.toml")
        out = simulate(law, params, {"v_r": speed}, 0.01, start)
        ref = _reference(law, params, [speed[0]], 0.01, start["theta"])
        assert np.max(np.abs(out["theta"][0] / ref[0] - 1)) < bound, name


def test_states_carry_over_and_the_temperature_cools(pair):
    clean, _ = pair
    spec = clean.spec
    mu, T = clean.truth["mu_law"], clean.truth["temperature"]
    cool = np.exp(-spec.rig.pause_cooling_rate * clean.plan.pause[:-1])
    np.testing.assert_allclose(mu[1:, 0], mu[:-1, -1], rtol=1e-12)       # frozen in the pause
    amb = spec.rig.ambient
    np.testing.assert_allclose(T[1:, 0], amb + (T[:-1, -1] - amb) * cool, rtol=1e-12)
    assert T[0, 0] == 107.0                                               # [initial] of the procedure
    p0 = {k: v[0] for k, v in clean.params.items()}
    r0 = clean.truth["normal_force"][0, 0] * clean.truth["velocity"][0, 0]
    assert mu[0, 0] == pytest.approx(p0["gamma"] * 107.0 / (p0["beta"] + r0), rel=1e-10)   # steady start


def test_any_law_is_the_truth():
    """A law without states (Stribeck, thermal model for the temperature) and one with an
    unmeasured state (rate-and-state on velocity steps)."""
    proc = synth.generate(procedure=LAWS / "stribeck_stops.toml", n_applications=6, duration=5.0)
    p = {k: np.repeat(v, proc.truth["velocity"].lengths) for k, v in proc.params.items()}
    v = proc.truth["velocity"].values
    np.testing.assert_allclose(proc.truth["mu_law"].values, p["mu_k"] + (p["mu_s"] - p["mu_k"]) * np.exp(-v / p["v_s"]),
                               rtol=1e-13)
    T = proc.truth["temperature"]
    assert T[0, 0] == 25.0 and T.max() > 30.0                             # disc thermal model heats up
    assert proc.metadata["temperature_from"] == "disc thermal model"
    rs = synth.generate(procedure=LAWS / "ratestate_steps.toml", n_applications=6, duration=10.0)
    theta = rs.truth["state_theta"]
    L0, v0 = rs.params["L"][0], rs.truth["velocity"][0, 0]
    assert theta[0, 0] == pytest.approx(L0 / v0, rel=1e-9)                # at rest with the first speed
    np.testing.assert_allclose(theta[1:, 0], theta[:-1, -1], rtol=1e-12)
    assert np.all(rs.params["v_0"] == 0.03) and np.std(rs.params["L"]) > 0  # fixed and scattered
    assert np.ptp(rs.truth["mu_law"][0]) > 0.01                           # the steps move the coefficient


# --- procedure files: bad input is one line naming file and key ----------------------------

GOOD = f'''[procedure]
law = "{LAWS / 'stribeck.toml'}"

[parameters]
mu_s = 0.5
mu_k = {{ nominal = 0.35, scatter = 0.05 }}
v_s = 2.0

[[block]]
name = "s"
type = "stop"
count = 4
pressure = 1.0
speed = 5.0
final_fraction = 0.2
duration = 10.0
pause = 30.0
'''

BAD = [
    ("v_s = 2.0\n", "", "parameters.v_s"),
    ("v_s = 2.0\n", "v_s = 2.0\nzz = 1.0\n", "parameters.zz"),
    ('type = "stop"', 'type = "brake"', "block[0].type"),
    ("count = 4", "count = 0", "block[0].count"),
    ("speed = 5.0", "speed = 5.0\npower = 100.0", "exactly one of 'speed'"),
    ("final_fraction = 0.2\n", "", "block[0].final_fraction"),
    ("final_fraction = 0.2", "final_fraction = 1.5", "block[0].final_fraction"),
    ("pressure = 1.0", "pressure = -1.0", "block[0].pressure[0]"),
    ("duration = 10.0", 'duration = "long"', "block[0].duration"),
    ("duration = 10.0", 'duration = 10.0\norder = "random"', "block[0].order"),
    ("stribeck.toml", "missing.toml", "procedure.law"),
    ("[procedure]", '[procedure]\nschedule = "drags"', "either a schedule or [[block]] tables"),
    ("[parameters]", "[noise]\nmu = -1.0\n\n[parameters]", "noise.mu"),
    ("[parameters]", "[artefacts]\ndropout_min = 30\n\n[parameters]", "artefacts.dropout_min"),
    ("[parameters]", "[inputs]\nv_r = \"pressure\"\n\n[parameters]", "inputs.v_r"),
    ("[parameters]", "[initial]\nT_p = 100.0\n\n[parameters]", "initial.T_p"),
    ("[procedure]", "[procedure\n", "malformed TOML"),
]


@pytest.mark.parametrize("old, new, key", BAD, ids=[b[2] for b in BAD])
def test_bad_procedure_file_is_one_line(tmp_path, old, new, key):
    assert old in GOOD
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(UserError) as err:
        load_procedure(path)
    message = str(err.value)
    assert key in message and "\n" not in message and str(path) in message


def test_law_wiring_errors_name_the_law_file(tmp_path):
    law = tmp_path / "law.toml"
    law.write_text((LAWS / "stribeck.toml").read_text().replace('[measured]\nv_r = "velocity"\n', ""))
    path = tmp_path / "p.toml"
    path.write_text(GOOD.replace(str(LAWS / "stribeck.toml"), str(law)))
    with pytest.raises(UserError, match=r"p.toml: key 'inputs.v_r': law input 'v_r' has no column"):
        load_procedure(path)
    law.write_text((LAWS / "stribeck.toml").read_text().replace("v_s", "block"))
    with pytest.raises(UserError, match=r"law.toml: key 'parameters.block': parameter name 'block' clashes"):
        load_procedure(path)
    schedule = models_dir() / "procedures" / "ak_master.toml"
    with pytest.raises(UserError, match="this is a schedule file"):
        load_procedure(schedule)
    assert load_procedure(GOOD_FILE(tmp_path)).parameters["mu_k"].scatter == 0.05


def GOOD_FILE(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    return path


# --- command line ------------------------------------------------------------------------

@pytest.mark.parametrize("args, fragment", [
    (["--seed", "-1"], "--seed"),
    (["--applications", "0"], "--applications"),
    (["--applications", str(10**20)], "--applications"),
    (["--duration", "nan"], "--duration"),
    (["--duration", "inf"], "--duration"),
    (["--duration", "1e9"], "--duration"),
    (["--rate", "nan"], "--rate"),
    (["--rate", "inf"], "--rate"),
    (["--rate", "0"], "--rate"),
    (["--scatter", "0.1"], "scatter applies to a law"),
    (["--law", str(LAWS / "stribeck.toml"), "--procedure", "ostermeyer_ak_master"], "either a procedure or a law"),
    (["--applications", "100000", "--duration", "3600"], "at most 50,000,000"),
    (["--artefacts", "some"], "--artefacts"),
    (["--procedure", "nope"], "unknown procedure 'nope'"),
])
def test_cli_options_checked_before_work(tmp_path, capsys, args, fragment):
    out = tmp_path / "x.parquet"
    assert main(["data", "synth", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("target, fragment", [
    ("{tmp}", "is a directory"),
    ("/dev/null", "not a regular file"),
    ("/proc/x.parquet", "cannot write here"),
    ("{tmp}/x.txt", "unknown file type '.txt'"),
    ("{tmp}/" + "x" * 240 + ".parquet", "file name too long"),
])
def test_cli_refuses_unusable_outputs(tmp_path, capsys, target, fragment):
    assert main(["data", "synth", "--out", target.format(tmp=tmp_path), "--applications", "2"]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_cli_writes_a_law_procedure(tmp_path, capsys):
    out = tmp_path / "s.parquet"
    assert main(["data", "synth", "--out", str(out), "--law", str(LAWS / "stribeck.toml"), "--scatter", "0.05",
                 "--schedule", "stops", "--applications", "4", "--duration", "5", "--artefacts", "none"]) == 0
    assert "4 applications" in capsys.readouterr().out
    t = read_truth(out)
    assert t["metadata"]["law"] == "stribeck" and t["metadata"]["schedule"] == "stops"
    assert set(t["type"]) == {"stop"} and abs(np.mean(t["mu_s"]) / 0.55 - 1) < 0.1 and np.std(t["mu_s"]) > 0


# --- interrupted runs --------------------------------------------------------------------

_SLOW_WRITER = """
import sys, time
from modelgen.data import synth
write = synth._Writers.write
def slow(self, *args):
    write(self, *args)
    print("chunk", flush=True)
    time.sleep(60)
synth._Writers.write = slow
synth.synthesize(sys.argv[1], 3, duration=5.0, artefacts="realistic")
"""


@pytest.mark.parametrize("how", ["SIGTERM", "Ctrl-C"])
def test_interrupted_synth_leaves_the_folder_as_it_was(tmp_path, monkeypatch, how):
    synthesize(tmp_path / "p.parquet", 3, duration=5.0, artefacts="realistic", seed=1)  # an earlier result
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}          # stays as it was
    write = synth._Writers.write

    def interrupted(self, *args):
        write(self, *args)
        if how == "SIGTERM":
            os.kill(os.getpid(), signal.SIGTERM)
        raise KeyboardInterrupt

    monkeypatch.setattr(synth._Writers, "write", interrupted)
    with pytest.raises(SystemExit if how == "SIGTERM" else KeyboardInterrupt) as err:
        synthesize(tmp_path / "p.parquet", 3, duration=5.0, artefacts="realistic")
    if how == "SIGTERM":
        assert err.value.code == 143
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL or callable(signal.getsignal(signal.SIGTERM))


def test_killed_synth_leaves_nothing(tmp_path):
    """SIGKILL cannot be caught: the files being written are unnamed (O_TMPFILE) and vanish."""
    child = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, str(tmp_path / "p.parquet")],
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "chunk"
    child.kill()
    child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    assert list(tmp_path.iterdir()) == []


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path, monkeypatch):
    from modelgen.runtime import atomic

    monkeypatch.setattr(atomic, "_can_link_unnamed", lambda folder: False)     # named temporaries
    target = tmp_path / "p.parquet"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f"{atomic._temp_prefix(target)}{dead}-0000"
    alive = tmp_path / f"{atomic._temp_prefix(target)}{os.getpid()}-1111"
    stale.write_bytes(b"x")
    alive.write_bytes(b"x")
    synthesize(target, 2, duration=2.0)
    assert not stale.exists() and alive.exists()
    assert target.is_file() and synth.truth_path(target).is_file()


# --- calibration of the default procedure ------------------------------------------------

@pytest.fixture(scope="module")
def default():
    """The default procedure at 20 Hz (the law is integrated exactly per step, so its
    per-application numbers are those of the 100 Hz file to ~1e-4; five times cheaper)."""
    return synth.generate(rate=20.0)


def test_mean_cof_spread_and_temperature(default):
    means = default.measured["mu"].mean(axis=1)
    assert 0.39 < means.mean() < 0.41                    # measured 0.401
    assert 0.02 < means.std() < 0.04                     # spread of the paper's Fig. 8a; measured 0.030
    assert 0.2 < np.mean(means < COULOMB_CRITICAL_MU) < 0.8
    T = default.truth["temperature"]
    assert 95.0 < T.min() and T.max() < 300.0
    names = default.per_application["block_name"]
    fade = np.flatnonzero(names == "fade")
    starts = T[:, 0][fade]
    assert starts[0] < np.median(starts[1:]) - 20.0              # fade: short pauses, the contact heats up
    recovery = T[:, 0][np.flatnonzero(names == "recovery")]
    assert recovery[-1] < recovery[0] - 50.0                     # recovery: long pauses, it cools back


def test_nominal_stability_probability_both_models(default):
    """P(stable) between 0.2 and 0.8 for Coulomb (mean COF) and Ostermeyer (true parameters)."""
    import modelgen
    from modelgen.data.scaling import reference_power, scale_factor, to_model_units

    def steady_state(p, power):     # the Ostermeyer law's steady state at |r| = power
        T = p["T0"] + p["epsilon"] * power
        return p["gamma"] * T / (p["beta"] + power), T

    coulomb = modelgen.load_model("hoffmann_coulomb").evaluator("numpy")
    means = default.measured["mu"].mean(axis=1)
    p_coulomb = np.mean(coulomb.max_real({"mu": means}) < 0)
    model = modelgen.load_model("hoffmann_ostermeyer")
    x2 = coulomb.equilibrium({"mu": COULOMB_CRITICAL_MU})["x2"][0]
    r_ref = float(abs(model.parameters["k2"] * x2 * model.parameters["v_belt"]))
    p_ref = reference_power(default.per_application["mean_power"])
    assert 600.0 < p_ref < 800.0
    mu_ref, _ = steady_state(default.params, p_ref)
    assert 0.2 < np.mean(mu_ref < COULOMB_CRITICAL_MU) < 0.8
    s = scale_factor(r_ref, p_ref)
    p_oster = np.mean(model.evaluator("numpy").max_real(to_model_units(default.params, s, model.law)) < 0)
    assert 0.2 < p_coulomb < 0.8 and 0.2 < p_oster < 0.8  # measured 0.40 and 0.43


def test_a_measured_wear_state_becomes_a_column(tmp_path):
    """A law state mapped to a column of its own: written with its noise; a state without a
    steady state (wear integrates the friction power) starts from [initial]."""
    (tmp_path / "wear.toml").write_text('''[law]
name = "wear"
inputs = ["F_n", "v_r"]
coefficient = "mu_0 - c*w"
[parameters]
mu_0 = { default = 0.45, unit = "-", description = "" }
c = { default = 1.0, unit = "1/um", description = "" }
k = { default = 1e-6, unit = "um/J", description = "" }
[states.w]
rate = "k*abs(F_n*v_r)"
[measured]
F_n = "normal_force"
v_r = "velocity"
w = "wear_depth"
''')
    proc = tmp_path / "wear_proc.toml"
    proc.write_text('[procedure]\nlaw = "wear.toml"\nschedule = "drags"\n[parameters]\nmu_0 = 0.45\nc = 1.0\n'
                    'k = 1e-6\n[extra_noise]\nwear_depth = 1e-4\n')
    with pytest.raises(UserError, match=r"no steady state of w .*\[initial\]"):
        synth.generate(4, duration=5.0, procedure=proc)
    proc.write_text(proc.read_text() + "[initial]\nw = 0.0\n")
    out = tmp_path / "w.parquet"
    synthesize(out, 4, duration=5.0, procedure=proc)
    table = pq.read_table(out)
    assert "wear_depth" in table.column_names
    wear = table.column("wear_depth").to_numpy()
    truth = pq.read_table(synth.truth_path(out), columns=["state_w", "mu_law"]).to_pydict()
    assert 0 < truth["state_w"][-1] < 1 and np.all(np.diff(truth["state_w"]) >= 0)   # carried over, growing
    assert 0.5e-4 < np.std(wear - np.array(truth["state_w"])) < 2e-4
    np.testing.assert_allclose(truth["mu_law"], 0.45 - np.array(truth["state_w"]), rtol=1e-12)
