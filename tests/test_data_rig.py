"""Rig exports as they are: contact phase, offsets, dropouts, spikes, missing rows and time
stamps, every decision reported; whole-file failures are one line.

The files are written by hand here (pyarrow / CSV text), not by modelgen's generator, so
the reader meets files this repository did not write.
"""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from lawdata import write_columns
from modelgen.cli import main
from modelgen.data import open_procedure
from modelgen.errors import DataFileError, UserError

RATE = 100.0
LEAD_IN, RAMP, HOLD, LEAD_OUT = 80, 100, 400, 40   # samples
OFFSET = -0.8


def application(app_id, plateau=200.0, seed=0, t0=0.0, offset=OFFSET, noise=0.5):
    """One rig application (dict of columns): unloaded lead-in with force noise of ±0.5 N
    around the sensor offset and a COF of noise over noise, a raised-cosine ramp to the
    plateau, a hold, and an unloaded lead-out."""
    rng = np.random.default_rng(seed)
    n = LEAD_IN + RAMP + HOLD + LEAD_OUT
    k = np.arange(n)
    force = np.zeros(n)
    ramp = 0.5 * (1 - np.cos(np.pi * np.arange(1, RAMP + 1) / RAMP))
    force[LEAD_IN:LEAD_IN + RAMP] = plateau * ramp
    force[LEAD_IN + RAMP:LEAD_IN + RAMP + HOLD] = plateau
    measured = force + offset + rng.uniform(-noise, noise, n)
    mu = 0.4 + 0.02 * np.exp(-k / 150.0) + 0.002 * rng.standard_normal(n)
    unloaded = force < 1e-9
    mu[unloaded] = rng.uniform(-0.5, 0.5, unloaded.sum()) / measured[unloaded]   # F_t / F_n of noise
    return {"time": t0 + k / RATE, "application": np.full(n, app_id, dtype=np.int64), "mu": mu,
            "temperature": 100.0 + 0.05 * k + 0.1 * rng.standard_normal(n),
            "normal_force": measured, "velocity": np.full(n, 3.0) + 0.005 * rng.standard_normal(n)}


def procedure(n_apps=3, **kw):
    apps = [application(a, seed=a, t0=10.0 * a, **kw) for a in range(1, n_apps + 1)]
    return {c: np.concatenate([a[c] for a in apps]) for c in apps[0]}


def first_loaded(force, threshold, hold=5):
    above = force > threshold
    for i in range(force.size - hold):
        if above[i:i + hold].all():
            return i
    raise AssertionError("no loaded phase")


# --- contact phase --------------------------------------------------------------------

def test_unloaded_lead_in_and_lead_out_are_trimmed_not_rejected(tmp_path):
    cols = procedure()
    proc = open_procedure(write_columns(tmp_path / "rig.parquet", cols))
    assert proc.n_ok == 3
    n = LEAD_IN + RAMP + HOLD + LEAD_OUT
    for i, (summary, app) in enumerate(zip(proc.index, proc.applications())):
        raw = cols["normal_force"][i * n:(i + 1) * n]
        plateau = np.quantile(np.abs(raw), 0.95)
        threshold = 0.05 * plateau
        start = first_loaded(raw, threshold)
        stop = n - first_loaded(raw[::-1], threshold)
        rec = summary.decisions()
        assert rec["contact_threshold_n"] == pytest.approx(threshold)
        assert (rec["trimmed_before"], rec["trimmed_after"], rec["n_analysed"]) == (start, n - stop, stop - start)
        assert LEAD_IN < start < LEAD_IN + 20 and n - LEAD_OUT - 20 < stop <= n - LEAD_OUT + 1
        assert app.n_samples == stop - start and app.time[0] == cols["time"][i * n + start]
        assert np.all(app.normal_force > threshold - 1e-9) and 0.38 < np.nanmean(app.mu) < 0.43
        assert summary.mean["mu"] == pytest.approx(np.mean(app.mu))   # statistics of the analysed phase only
    info = proc.info()
    assert info["preparation"]["trimmed_before"] == sum(a.decisions()["trimmed_before"] for a in proc.index)
    assert info["preparation"]["applications_trimmed"] == 3


def test_a_spike_in_the_lead_in_does_not_open_the_phase(tmp_path):
    cols = application(1)
    cols["normal_force"][20:22] = 150.0          # two samples above the threshold, then noise again
    proc = open_procedure(write_columns(tmp_path / "spike.csv", cols))
    rec = proc.index[0].decisions()
    assert proc.n_ok == 1 and rec["trimmed_before"] > LEAD_IN
    # held for 5 samples it does open it (and the noise after it then fails the application)
    cols["normal_force"][20:25] = 150.0
    proc = open_procedure(write_columns(tmp_path / "spike5.csv", cols))
    assert proc.index[0].decisions()["trimmed_before"] == 20
    assert proc.index[0].status == "failed" and "negative normal force" in proc.index[0].reason


def test_contact_threshold_is_configurable(tmp_path, capsys):
    path = write_columns(tmp_path / "rig.parquet", procedure(n_apps=1))
    low = open_procedure(path).index[0].decisions()
    high = open_procedure(path, contact=0.5).index[0].decisions()
    # half the plateau is reached half-way up the raised-cosine ramp
    assert high["trimmed_before"] == pytest.approx(LEAD_IN + RAMP // 2, abs=2)
    assert high["trimmed_before"] > low["trimmed_before"] and high["contact_threshold_n"] == pytest.approx(
        10 * low["contact_threshold_n"])
    assert main(["data", "info", str(path), "--json", "--contact-threshold", "0.5"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["applications"][0]["trimmed_before"] == high["trimmed_before"]
    assert summary["preparation"]["options"]["contact"] == 0.5
    for bad in ("0", "1", "nan", "-0.1", "x"):
        assert main(["data", "info", str(path), "--contact-threshold", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "contact" in err[0]
    with pytest.raises(UserError, match="contact threshold"):
        open_procedure(path, contact=2.0)


def test_no_loaded_phase_is_a_recorded_reason(tmp_path):
    cols = procedure(n_apps=3)
    n = LEAD_IN + RAMP + HOLD + LEAD_OUT
    cols["normal_force"][:n] = OFFSET + np.random.default_rng(1).uniform(-0.5, 0.5, n)   # never loaded
    cols["normal_force"][n:2 * n] = -cols["normal_force"][n:2 * n]                       # sign flipped
    proc = open_procedure(write_columns(tmp_path / "none.parquet", cols))
    got = [(a.status, a.reason) for a in proc.index]
    assert got[0][0] == "failed" and got[0][1].startswith("no loaded phase") or "negative normal force" in got[0][1]
    assert got[1] == ("failed", got[1][1]) and "sign of the force channel" in got[1][1]
    assert got[2] == ("ok", "")


# --- offsets --------------------------------------------------------------------------

def test_force_offset_is_estimated_reported_and_applied_only_when_asked(tmp_path, capsys):
    path = write_columns(tmp_path / "rig.parquet", procedure())
    raw = [a.normal_force for a in open_procedure(path).applications()]
    noise = [np.median(f[f < 0.5]) for f in np.split(procedure()["normal_force"], 3)]   # the offset + noise samples
    for policy, expect in (("none", 0.0), ("auto", None), (2.5, 2.5), ("-1.5", -1.5)):
        proc = open_procedure(path, force_offset=policy)
        for summary, app, before, truth in zip(proc.index, proc.applications(), raw, noise):
            rec = summary.decisions()
            # the median of the unloaded noise, not pulled up by the foot of the ramp
            assert rec["force_offset_n"] == pytest.approx(truth, abs=0.02)
            assert rec["force_offset_n"] == pytest.approx(OFFSET, abs=0.15)
            applied = rec["force_offset_n"] if expect is None else expect
            assert rec["force_offset_applied_n"] == pytest.approx(applied)
            np.testing.assert_allclose(app.normal_force, before - applied, rtol=0, atol=1e-12)
            assert ("subtracted" in rec["reader_notes"]) == (policy != "none")
    assert main(["data", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "F_n offset    estimated in 3 applications: median -0.7" in out and "not subtracted" in out
    # auto without unloaded samples: says so, subtracts nothing
    n = LEAD_IN + RAMP + HOLD + LEAD_OUT
    loaded = {k: v[LEAD_IN + RAMP:LEAD_IN + RAMP + HOLD] for k, v in application(1).items()}
    assert n > HOLD
    proc = open_procedure(write_columns(tmp_path / "loaded.csv", loaded), force_offset="auto")
    rec = proc.index[0].decisions()
    assert np.isnan(rec["force_offset_n"]) and rec["force_offset_applied_n"] == 0.0
    assert "not estimated" in rec["reader_notes"] and "nothing subtracted" in rec["reader_notes"]
    for bad in ("nan", "inf", "automatic"):
        assert main(["data", "info", str(path), "--force-offset", bad]) == 2
        assert "--force-offset" in capsys.readouterr().err


# --- missing samples ------------------------------------------------------------------

def test_dropouts_spikes_and_excursions_are_missing_samples_and_counted(tmp_path):
    cols = application(1)
    base = LEAD_IN + RAMP + 50
    for name in ("mu", "temperature", "normal_force", "velocity"):
        cols[name][base:base + 15] = np.nan                 # a 15-sample dropout in every channel
    cols["mu"][base + 100] = 0.9                            # spikes (inside the physical range)
    cols["temperature"][base + 150] += 30.0
    cols["velocity"][base + 200] = 0.0
    cols["normal_force"][base + 250] = -3.0                 # one non-physical sample: an excursion
    cols["mu"][base + 300:base + 302] = -0.2                # two: still an excursion
    proc = open_procedure(write_columns(tmp_path / "holes.parquet", cols))
    summary, app = proc.index[0], next(proc.applications())
    rec = summary.decisions()
    assert summary.status == "ok", summary.reason
    assert rec["n_nonfinite"] == 60 and rec["n_spikes"] == 3 and rec["n_excursions"] == 3
    assert rec["n_bridged"] == 15 + 3 + 1 + 2
    start = rec["trimmed_before"]
    for name, k in (("mu", base + 100), ("temperature", base + 150), ("velocity", base + 200),
                    ("normal_force", base + 250), ("mu", base + 300)):
        assert np.isnan(getattr(app, name)[k - start])
    assert app.missing.sum() == rec["n_bridged"]
    # nothing else was touched: every other analysed value is the file's
    keep = ~app.missing
    np.testing.assert_array_equal(app.mu[keep], cols["mu"][start:start + app.n_samples][keep])


def test_steps_ramps_and_quantised_signals_are_not_spikes(tmp_path):
    cols = application(1)
    n = cols["time"].size
    loaded = slice(LEAD_IN + RAMP, LEAD_IN + RAMP + HOLD)
    cols["normal_force"][LEAD_IN + RAMP + 200:LEAD_IN + RAMP + HOLD] = 350.0   # a pressure step
    cols["velocity"] = np.round(np.linspace(5.0, 2.0, n), 1)                   # stop braking, 0.1 m/s steps
    cols["temperature"] = np.round(cols["temperature"], 1)
    cols["mu"][loaded] = 0.4 + 0.01 * np.sin(np.arange(HOLD) / 10.0)           # smooth, noise-free
    proc = open_procedure(write_columns(tmp_path / "steps.csv", cols))
    rec = proc.index[0].decisions()
    assert proc.index[0].status == "ok" and rec["n_spikes"] == 0 and rec["n_bridged"] == 0


def test_sustained_non_physical_values_and_long_gaps_fail_with_row_and_time(tmp_path):
    cols = procedure(n_apps=3)
    n = LEAD_IN + RAMP + HOLD + LEAD_OUT
    k = LEAD_IN + RAMP + 100
    cols["mu"][k:k + 4] = 2.5                         # 4 > 3 samples: fails
    cols["temperature"][n + k:n + k + 51] = np.nan    # 0.51 s > 0.5 s: fails
    proc = open_procedure(write_columns(tmp_path / "bad.parquet", cols))
    a, b, c = proc.index
    assert a.status == "failed" and a.reason.startswith(
        f"mu outside [0, 2]: 2.5 at row {k + 1} (t=12.8 s) (4 consecutive sample(s), more than 3")
    assert b.status == "failed" and b.reason == (
        f"missing samples: 51 in a row (0.51 s; NaN/inf in temperature) from row {n + k + 1} (t=22.8 s), "
        f"longer than the longest bridged gap (0.5 s)")
    assert c.status == "ok"
    # both are bridged when the user allows longer runs
    proc = open_procedure(tmp_path / "bad.parquet", max_gap=0.6, max_excursion=4)
    assert proc.n_ok == 3


def test_missing_rows_are_inserted_on_the_grid_and_bridged(tmp_path):
    cols = application(1)
    k = LEAD_IN + RAMP + 100
    short = {c: np.delete(v, np.r_[k:k + 3]) for c, v in cols.items()}   # three rows lost by the logger
    proc = open_procedure(write_columns(tmp_path / "rows.csv", short))
    rec, app = proc.index[0].decisions(), next(proc.applications())
    assert proc.index[0].status == "ok"
    assert rec["n_rows_inserted"] == 3 and rec["n_bridged"] == 3 and rec["n_rows"] == cols["time"].size - 3
    np.testing.assert_allclose(np.diff(app.time), 1 / RATE, rtol=1e-9)
    j = k - rec["trimmed_before"]
    assert np.all(np.isnan(app.mu[j:j + 3])) and np.isfinite(app.mu[j - 1]) and np.isfinite(app.mu[j + 3])
    np.testing.assert_array_equal(app.mu[j + 3:j + 10], cols["mu"][k + 3:k + 10])
    # a gap of 0.6 s is longer than the bridged maximum
    long = {c: np.delete(v, np.r_[k:k + 60]) for c, v in cols.items()}
    proc = open_procedure(write_columns(tmp_path / "gap.csv", long))
    assert proc.index[0].status == "failed"
    assert proc.index[0].reason.startswith(f"gap of 0.61 s (sampling step 0.01 s) before row {k + 1} (t=3.4 s)")


def test_missing_time_stamps_come_from_the_grid(tmp_path):
    cols = application(1)
    k = LEAD_IN + RAMP + 10
    time = cols["time"].copy()
    cols["time"][[k, k + 1, k + 7]] = np.nan
    proc = open_procedure(write_columns(tmp_path / "stamps.parquet", cols))
    rec, app = proc.index[0].decisions(), next(proc.applications())
    assert proc.index[0].status == "ok" and rec["n_time_filled"] == 3 and rec["n_bridged"] == 0
    start = rec["trimmed_before"]
    np.testing.assert_allclose(app.time, time[start:start + app.n_samples], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(app.mu[k - start:k - start + 8], cols["mu"][k:k + 8])   # values kept


# --- the fit sees the same application ------------------------------------------------

@pytest.fixture(scope="module")
def clean_and_rig(tmp_path_factory):
    """Six applications of the Ostermeyer law (modelgen's generator, 20 s each) and the same
    file with rig artefacts added by hand: lead-in/lead-out of force noise ±0.5 N around a
    -0.8 N offset with a wild COF, the offset on every sample, three dropouts of 1-20
    samples per application, one spike."""
    from modelgen.data import synthesize

    folder = tmp_path_factory.mktemp("rig")
    clean = folder / "clean.parquet"
    synthesize(clean, n_applications=6, seed=2, duration=20.0)
    cols = {k: np.asarray(v) for k, v in pq.read_table(clean).to_pydict().items()}
    rng = np.random.default_rng(7)
    parts = []
    for a in range(1, 7):
        c = {k: v[cols["application"] == a].astype(np.float64) for k, v in cols.items()}
        m = c["time"].size
        c["normal_force"] = c["normal_force"] + OFFSET
        for _ in range(3):
            length, at = int(rng.integers(1, 21)), int(rng.integers(20, m - 40))
            for name in ("mu", "temperature", "normal_force", "velocity"):
                c[name][at:at + length] = np.nan
        c["mu"][int(rng.integers(20, m - 20))] += 0.2
        nb, na = 100, 50
        fb, fa = OFFSET + rng.uniform(-0.5, 0.5, nb), OFFSET + rng.uniform(-0.5, 0.5, na)
        parts.append({
            "time": np.r_[c["time"][0] - 0.01 * np.arange(nb, 0, -1), c["time"],
                          c["time"][-1] + 0.01 * np.arange(1, na + 1)],
            "application": np.full(nb + m + na, a, dtype=np.int64),
            "mu": np.r_[rng.uniform(-0.5, 0.5, nb) / fb, c["mu"], rng.uniform(-0.5, 0.5, na) / fa],
            "temperature": np.r_[np.full(nb, c["temperature"][0]), c["temperature"], np.full(na, c["temperature"][-1])],
            "normal_force": np.r_[fb, c["normal_force"], fa],
            "velocity": np.r_[np.zeros(nb), c["velocity"], np.zeros(na)]})
    rig = write_columns(folder / "rig.csv", {k: np.concatenate([p[k] for p in parts]) for k in parts[0]})
    return clean, rig


def test_rig_file_reproduces_the_clean_fit_within_its_scatter(clean_and_rig):
    import modelgen
    from modelgen.identify.fit import fit_procedure, prepare

    clean, rig = clean_and_rig
    law = prepare(modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law)
    names = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
    fits = {name: fit_procedure(open_procedure(path, **kw), law)
            for name, path, kw in (("clean", clean, {}), ("rig", rig, {}), ("auto", rig, {"force_offset": "auto"}))}
    assert [f.status for f in fits["rig"]] == [f.status for f in fits["clean"]] == ["ok"] * 6   # nothing lost
    rel = {k: np.array([[f.params[p] / c.params[p] - 1 for p in names] for f, c in zip(fits[k], fits["clean"])])
           for k in ("rig", "auto")}
    se = np.array([[c.diagnostics[f"rel_se_{p}"] for p in names] for c in fits["clean"]])
    # each parameter within its own standard error (measured: at most 0.5 se, median 0.05 se)
    assert np.all(np.abs(rel["rig"]) < se) and np.median(np.abs(rel["rig"]) / se) < 0.2
    # subtracting the offset removes most of what is left in T0 (the friction power carries it)
    t0 = names.index("T0")
    assert np.median(np.abs(rel["auto"][:, t0])) < np.median(np.abs(rel["rig"][:, t0]))
    for f in fits["rig"]:
        assert f.diagnostics["trimmed_before"] == 100 and f.diagnostics["trimmed_after"] == 50
        assert 3 <= f.diagnostics["n_missing"] <= 61 and f.diagnostics["n_missing"] == f.diagnostics["n_bridged"]


def test_fit_command_reports_the_reader_decisions(clean_and_rig, tmp_path):
    import csv

    _, rig = clean_and_rig
    assert main(["fit", "--data", str(rig), "--model", "hoffmann_coulomb", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "parameters.csv")))
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert {r["trimmed_before"] for r in rows} == {"100"} and {r["trimmed_after"] for r in rows} == {"50"}
    assert all(-0.9 < float(r["force_offset_n"]) < -0.7 and float(r["force_offset_applied_n"]) == 0 for r in rows)
    assert all(int(r["n_bridged"]) >= 3 for r in rows)


# --- whole-file failures --------------------------------------------------------------

@pytest.fixture
def unusable(tmp_path):
    cols = procedure(n_apps=4)
    n = LEAD_IN + RAMP + HOLD + LEAD_OUT
    k = LEAD_IN + RAMP + 50
    for a in range(3):
        cols["mu"][a * n + k:a * n + k + 80] = np.nan
    cols["normal_force"][3 * n + k:3 * n + k + 20] = -5.0
    return write_columns(tmp_path / "unusable.parquet", cols)


EXPECTED = ("no usable application out of 4 (reasons: missing samples ×3; negative normal force ×1)")


def test_data_info_strict(unusable, capsys):
    assert main(["data", "info", str(unusable)]) == 0
    assert "applications  4 (0 ok, 4 failed)" in capsys.readouterr().out
    assert main(["data", "info", str(unusable), "--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"modelgen: {unusable}: {EXPECTED}"]


@pytest.mark.parametrize("command", [["run", "--quiet"], ["fit", "--model", "hoffmann_ostermeyer"],
                                     ["fit", "--model", "hoffmann_coulomb"]])
def test_run_and_fit_stop_with_one_line(unusable, tmp_path, capsys, command):
    """run stops before any output; fit writes parameters.csv with every reason first
    (docs/data.md), and its line names the model and that file."""
    out = tmp_path / "out"
    assert main([command[0], "--data", str(unusable), "--out", str(out), *command[1:]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    if command[0] == "run":
        assert err == [f"modelgen: {unusable}: {EXPECTED}"]
        assert not out.exists() or not any(out.iterdir())
    else:
        assert err == [f"modelgen: {unusable}: {command[2]}: {EXPECTED}; per application in {out}/parameters.csv"]
        rows = (out / "parameters.csv").read_text().splitlines()
        assert len(rows) == 5 and all(",failed," in r for r in rows[1:])


def test_scaling_paths_raise_the_same_line(unusable):
    from modelgen.data import scaling

    with pytest.raises(DataFileError) as exc:
        scaling.reference_power(open_procedure(unusable))
    assert str(exc.value) == f"{unusable}: {EXPECTED}"
    with pytest.raises(DataFileError, match="no usable application out of 4"):
        scaling.reference_power(unusable)
    with pytest.raises(UserError, match="no reference power"):
        scaling.reference_power(np.array([np.nan, np.inf]))
    with pytest.raises(UserError, match="matched quantities must be positive"):
        scaling.scale_factor(7.5, float("nan"))


def test_fit_failing_every_application_writes_the_table_then_stops(tmp_path, capsys):
    """Every application passes the reader but none can be fitted: parameters.csv with the
    reasons is written, then one line and exit 2."""
    from unittest import mock

    from modelgen.identify import fit as fit_module

    path = write_columns(tmp_path / "ok.parquet", procedure(n_apps=2))
    real = fit_module._checked      # the last stage of every application's fit (estimate's too)

    def failing(*args, **kwargs):
        est = real(*args, **kwargs)
        est.status_, est.reason_ = "failed", "the fitted law diverges when simulated over the application"
        return est

    with mock.patch.object(fit_module, "_checked", failing):
        assert main(["fit", "--data", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hoffmann_ostermeyer: no usable application out of 2 (reasons: the fitted law " \
                             "diverges when simulated over the application ×2)" in err[0]
    assert "parameters.csv" in err[0] and (tmp_path / "out" / "parameters.csv").exists()
