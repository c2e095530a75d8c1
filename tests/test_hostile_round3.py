"""Third hostile round: inputs written from the docs' words, answers checked against the same
data read the plain way.

* The ``velocity`` column is the sliding speed (docs/data.md): a rig that records the sliding
  direction as a sign (run the other way, reciprocating strokes) must give the same fits as
  the speed itself — the shipped laws depend on the speed only (``abs(F_n*v_r)``; the
  Stribeck curve and rate-and-state are defined for ``v_r > 0``).
"""

import csv
from pathlib import Path

import numpy as np
import pytest

from modelgen.data import open_procedure, synthesize
from modelgen.identify.fit import fit_application
from modelgen.uq.tasks import prepared_law
from modelgen.workspace import Workspace

WORKSPACE = Workspace()


@pytest.fixture(scope="module")
def stops(tmp_path_factory):
    """Four applications of the default procedure (10 s each) as CSV, and the same file with
    the velocity's sign reversed in the second half of every application (strokes)."""
    folder = tmp_path_factory.mktemp("signs")
    plain = folder / "plain.csv"
    synthesize(plain, n_applications=4, seed=5, duration=10.0)
    with open(plain, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    app, vel = header.index("application"), header.index("velocity")
    ids = [r[app] for r in body]
    signed = []
    for i, r in enumerate(body):
        first = ids.index(r[app])
        count = ids.count(r[app])
        r = list(r)
        if i - first >= count // 2:
            r[vel] = "-" + r[vel]
        signed.append(r)
    strokes = folder / "strokes.csv"
    with open(strokes, "w", newline="") as fh:
        csv.writer(fh).writerows([header] + signed)
    return plain, strokes


@pytest.mark.parametrize("model", ["hoffmann_ostermeyer", "hoffmann_stribeck"])
def test_a_signed_velocity_is_read_as_the_sliding_speed(stops, model):
    plain, strokes = stops
    law = prepared_law(WORKSPACE, model)
    fits = {}
    for name, path in (("plain", plain), ("strokes", strokes)):
        proc = open_procedure(path)
        apps = list(proc.applications())
        assert len(apps) == 4 and all(a.status == "ok" for a in apps)
        if name == "strokes":
            for a in apps:
                assert np.all(a.velocity[np.isfinite(a.velocity)] > 0)
                assert "velocity negative" in a.decisions["reader_notes"]
        fits[name] = [fit_application(a, law) for a in apps]
    for a, b in zip(fits["plain"], fits["strokes"]):
        assert a.status == b.status
        for p, v in a.params.items():
            assert v == b.params[p] or (np.isnan(v) and np.isnan(b.params[p])), (p, v, b.params[p])


def test_simulate_one_input_sample_gives_the_start_state(tmp_path, capsys):
    """One input row is a trace of one sample: the start state (here the ageing law's steady
    state theta = D_c/v_r), not an AttributeError from the integrator's empty segment."""
    from modelgen.cli import main

    inputs = tmp_path / "one.csv"
    inputs.write_text("time,v_r\n0,1e-3\n")
    out = tmp_path / "trace.csv"
    assert main(["simulate", "ratestate.toml", "--inputs", str(inputs), "--out", str(out)]) == 0
    assert "Traceback" not in capsys.readouterr().err
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1
    theta, mu = float(rows[0]["theta"]), float(rows[0]["coefficient"])
    assert theta == pytest.approx(0.5 / 1e-3, rel=1e-12)
    assert mu == pytest.approx(0.4 + (0.012 - 0.018) * np.log(1e-3), rel=1e-12)


@pytest.mark.parametrize("separator", [";", "\t"])
def test_simulate_reads_a_decimal_comma_inputs_file(tmp_path, capsys, separator):
    """The inputs of ``modelgen simulate`` are "a CSV (comma, semicolon or tab)": a
    semicolon or tab file from a German-locale spreadsheet (decimal commas, BOM, CRLF) gives
    the trace of the same numbers written with decimal points; a later value with a decimal
    point in such a file is one line naming its row."""
    from modelgen.cli import main

    t = np.arange(0.0, 30.0, 0.5)
    v = np.where(t < 10.0, 1e-3, 1e-2)
    plain = tmp_path / "plain.csv"
    plain.write_text("time,v_r\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(t.tolist(), v.tolist())))
    local = tmp_path / "local.csv"
    rows = "".join(f"{a!r}{separator}{b!r}\r\n".replace(".", ",") for a, b in zip(t.tolist(), v.tolist()))
    local.write_text("\ufefftime" + separator + "velocity\r\n" + rows, encoding="utf-8")
    traces = []
    for path in (plain, local):
        out = tmp_path / f"{path.stem}.out.csv"
        assert main(["simulate", "ratestate.toml", "--inputs", str(path), "--out", str(out)]) == 0
        with open(out, newline="") as fh:
            traces.append([(float(r["theta"]), float(r["coefficient"])) for r in csv.DictReader(fh)])
    assert len(traces[0]) == t.size and traces[0] == traces[1]
    mixed = tmp_path / "mixed.csv"
    mixed.write_text(f"time{separator}v_r\n0{separator}0,001\n1{separator}0.001\n")
    assert main(["simulate", "ratestate.toml", "--inputs", str(mixed)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "row 2 holds '0.001'" in err[0] and "decimal comma" in err[0], err


@pytest.mark.parametrize("command, old, new, key", [
    ("fit", 'coefficient = "mu"', 'coefficient = "COF"', "measured.coefficient"),     # a rig's channel name
    ("run", 'coefficient = "mu"', 'coefficient = "COF"', "measured.coefficient"),
    ("fit", 'inputs = ["v_r"]', 'inputs = ["v_r", "F_n"]', "measured.F_n"),           # an input left unmapped
])
def test_a_law_column_the_reader_does_not_have_is_one_line_before_any_fit(tmp_path, capsys, stops, command, old,
                                                                        new, key):
    """A law whose [measured] names a column the measurement reader does not have is refused
    before any fit, naming the law file and the key (it failed every application on its own:
    ``fit`` without the file, ``run`` as "worker failed ×N")."""
    from modelgen import paths
    from modelgen.cli import main

    text = (paths.models_dir() / "ratestate.toml").read_text()
    assert old in text
    (tmp_path / "law.toml").write_text(text.replace(old, new, 1))
    (tmp_path / "hoffmann.toml").write_bytes((paths.models_dir() / "hoffmann.toml").read_bytes())
    model = tmp_path / "m.toml"
    model.write_text('[model]\nname = "m"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    flag = "--model" if command == "fit" else "--models"
    code = main([command, "--data", str(stops[0]), flag, str(model), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err and "Traceback" not in "\n".join(err)
    assert "law.toml" in err[-1] and f"key {key!r}" in err[-1] and "worker failed" not in err[-1], err[-1]


def test_run_stops_on_a_law_file_error_raised_inside_the_fits(tmp_path, capsys, stops):
    """A mistake of the law file found only when an application is fitted (``[fit] strategy
    = "equation-error"`` for a law with an unmeasured state) stops ``modelgen run`` with the
    law file's one line, exit 2, as ``modelgen fit`` does; it was a failed record "worker
    failed" for every application."""
    from modelgen import paths
    from modelgen.cli import main

    text = (paths.models_dir() / "ratestate.toml").read_text()
    (tmp_path / "law.toml").write_text(text.replace("[fit]\n", '[fit]\nstrategy = "equation-error"\n', 1))
    (tmp_path / "hoffmann.toml").write_bytes((paths.models_dir() / "hoffmann.toml").read_bytes())
    model = tmp_path / "m.toml"
    model.write_text('[model]\nname = "m"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    code = main(["run", "--data", str(stops[0]), "--models", str(model), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and not (tmp_path / "out").exists()
    assert "law.toml" in err[-1] and "key 'fit.strategy'" in err[-1] and "worker failed" not in err[-1], err[-1]


def test_simulate_out_never_replaces_a_file_of_yours(tmp_path, capsys):
    """``modelgen simulate --out`` wrote over any file, its own ``--inputs`` file included, and
    an unwritable destination was a traceback. Now: the inputs file, a file that is not a
    trace of this law and a destination that cannot be written are one line, exit 2, the file
    untouched; an earlier trace (CSV of the same columns, Parquet with its settings) is
    replaced."""
    from modelgen.cli import main

    inputs = tmp_path / "in.csv"
    text = "time,v_r\n0,1e-3\n1,1e-3\n2,1e-2\n"
    inputs.write_text(text)
    mine = tmp_path / "notes.csv"
    mine.write_text("my,own\n1,2\n")
    base = ["simulate", "ratestate.toml", "--inputs", str(inputs), "--out"]
    for target, needle in ((inputs, "is the inputs file"), (mine, "never overwrites"),
                           (inputs / "x.csv", "cannot write")):
        assert main(base + [str(target)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0], err
    assert inputs.read_text() == text and mine.read_text() == "my,own\n1,2\n"
    for name in ("trace.csv", "trace.parquet"):
        assert main(base + [str(tmp_path / name)]) == 0
        assert main(base + [str(tmp_path / name), "--set", "a=0.01"]) == 0
    with open(tmp_path / "trace.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["time"] for r in rows] == ["0.0", "1.0", "2.0"]


def test_a_csv_time_column_of_iso_timestamps_is_read_as_seconds(tmp_path, capsys, stops):
    """A logger that writes its clock (``2024-05-01T10:00:01.500``, with or without a zone)
    instead of seconds: the time column is read as seconds since the file's first stamp,
    the applications as in the file with seconds; a later value that is not a stamp is one
    line naming the column."""
    import datetime

    from modelgen.cli import main

    plain = stops[0]
    with open(plain, newline="") as fh:
        rows = list(csv.reader(fh))
    start = datetime.datetime(2024, 5, 1, 10, 0, 0)
    zone = datetime.timezone(datetime.timedelta(hours=2))
    t0 = float(rows[1][0])
    for name, tz in (("naive", None), ("zoned", zone)):
        out = [rows[0]] + [[(start.replace(tzinfo=tz) + datetime.timedelta(seconds=float(r[0]))).isoformat()] + r[1:]
                           for r in rows[1:]]
        path = tmp_path / f"{name}.csv"
        with open(path, "w", newline="") as fh:
            csv.writer(fh).writerows(out)
        a = list(open_procedure(plain).applications())
        b = list(open_procedure(path).applications())
        assert [x.id for x in a] == [x.id for x in b] and all(x.status == "ok" for x in b)
        for x, y in zip(a, b):
            assert np.allclose(y.time, x.time - t0, rtol=0, atol=1e-6)
            assert np.array_equal(x.mu, y.mu, equal_nan=True)
    bad = tmp_path / "bad.csv"
    text = (tmp_path / "naive.csv").read_text().splitlines()
    text[50] = "garbage" + text[50][text[50].index(","):]
    bad.write_text("\n".join(text) + "\n")
    assert main(["data", "info", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'time'" in err[0] and "garbage" in err[0], err


def test_a_profile_export_with_clock_times_names_the_column_and_line(tmp_path, capsys):
    """A rig export read through a reading profile whose time column holds clock times was
    "no data rows under the header"; it is now the column, the line and the value."""
    from modelgen.cli import main

    export = tmp_path / "run.csv"
    lines = ["Rig: XY", "Zeit;Reibwert;Kraft"] + [f"01.05.2024 10:00:{k:02d},5;0,4;100" for k in range(30)]
    export.write_text("\n".join(lines) + "\n")
    profile = tmp_path / "rig.toml"
    profile.write_text('[file]\nseparator = ";"\ndecimal = ","\n[columns]\ntime = { column = "Zeit" }\n'
                       'mu = { column = "Reibwert" }\nnormal_force = { column = "Kraft" }\n')
    assert main(["data", "info", "--profile", str(profile), str(export)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'Zeit'" in err[0] and "line 3" in err[0] and "01.05.2024" in err[0], err


def _tiny_fe(folder, k_scale: float):
    """A 3-DOF matrix model (unit masses, stiffness ``k_scale`` x 1e4 N/m, a circulatory term
    mu*KR) with the shipped Coulomb law and a region of 0 ... 1000 rad/s."""
    folder.mkdir(parents=True, exist_ok=True)
    K = np.array([[4e4, -1e4, 0], [-1e4, 5e4, -1e4], [0, -1e4, 3e4]]) * k_scale
    np.save(folder / "M.npy", np.eye(3))
    np.save(folder / "K.npy", K)
    np.save(folder / "KR.npy", np.array([[0, 5e3, 0], [-5e3, 0, 0], [0, 0, 0]]))
    np.save(folder / "D.npy", 2.0 * np.eye(3))
    (folder / "mech.toml").write_text(
        '[mechanics]\nname = "tiny"\ntitle = "tiny"\nkind = "matrices"\n\n[parameters]\n'
        'c = { default = 1.0, unit = "-", description = "damping scale" }\n\n[friction]\ncoefficient = "mu"\n\n'
        '[matrices]\nM1 = "M.npy"\nK1 = "K.npy"\nKR = "KR.npy"\nD1 = "D.npy"\n\n'
        '[assembly]\nM = "M1"\nD = "c*D1"\nK = "K1 + mu*KR"\n\n[analysis]\nregion = [-50.0, 1000.0, 0.0, 1000.0]\n')
    (folder / "tiny.toml").write_text('[model]\nname = "tiny"\nmechanics = "mech.toml"\nfriction = "coulomb.toml"\n')
    return folder / "tiny.toml"


def test_fe_study_in_other_units_is_not_determined_in_words(tmp_path, capsys, stops):
    """Stiffness in N/mm read as N/m puts every mode above the region: the study stops with
    one line saying stability is not determined and why (it asked "is the region empty?");
    no output is written."""
    from modelgen.cli import main

    wrong = _tiny_fe(tmp_path / "wrong", 1e6)
    assert main(["run", "--data", str(stops[0]), "--models", str(wrong), "--out", str(tmp_path / "o1"),
                 "--fe-map", "0", "--fe-checks", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "not determined" in err[-1] and "units" in err[-1] and not (tmp_path / "o1").exists(), err[-1]


def test_reason_kinds_keep_the_digits_of_parameter_names():
    """The grouped reasons of the one-line "no usable application" said "delta, epsilon, TN
    not determined" for T0: numbers become N, the digits of names do not."""
    from modelgen.data.reasons import no_usable, reason_kind

    assert reason_kind("delta, epsilon, T0 not determined by the data (standard error > 1 x value)") \
        == "delta, epsilon, T0 not determined by the data"
    assert reason_kind("mu_0, x2 not separable: ...") == "mu_0, x2 not separable"
    assert reason_kind("gap of 2.01 s (sampling step 0.01 s)") == "gap of N s"
    assert reason_kind("mu outside [0, 2]: 2.4 at row 3") == "mu outside [N, N]"
    text = str(no_usable(2, ["T0 not determined by the data (x)", "T0 not determined by the data (y)"]))
    assert "T0 not determined by the data ×2" in text, text


@pytest.mark.parametrize("name, column, refused", [
    ("normal_force", "Fn [kN]", True), ("time", "Zeit (ms)", True), ("temperature", "T [K]", True),
    ("mu", "COF (%)", True), ("velocity", "v [km/h]", True),
    ("normal_force", "Fn [N]", False), ("temperature", "T_disc (°C)", False), ("mu", "mu [-]", False),
    ("temperature", "T (disc)", False),            # a bracket that is not a unit is part of the name
])
def test_a_unit_in_a_mapped_column_name_is_checked(tmp_path, capsys, stops, name, column, refused):
    """Lab exports put the unit in the column name; a mapped column named ``Fn [kN]`` was read
    as newtons (1000 x off, no word). It is refused like a units row in other units; the
    reader's own units pass and the values are read as they are."""
    from modelgen.cli import main

    with open(stops[0], newline="") as fh:
        rows = list(csv.reader(fh))
    rows[0][rows[0].index(name)] = column
    path = tmp_path / "named.csv"
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    code = main(["data", "info", str(path), "--columns", f"{name}={column}"])
    err = capsys.readouterr().err.strip().splitlines()
    if refused:
        assert code == 2 and len(err) == 1 and repr(column) in err[0] and "by its name" in err[0], err
    else:
        assert code == 0 and not err, err


@pytest.mark.parametrize("p, n", [(0.9, 6), (0.7, 12), (0.95, 19)])
def test_the_sampling_interval_of_few_applications_covers_the_truth(p, n):
    """With fewer applications than the sequence model needs, the headline interval was the
    block bootstrap's alone: six applications all stable gave P(stable) 100 % with the
    "95 %" interval 100 … 100 %; over independent sequences it held the true P(stable) in
    50 % (p 0.9, n 6), 75 % (0.7, 12) and 67 % (0.95, 19) of them. The exact binomial
    interval on the effective number of applications is its floor now: coverage >= 95 %."""
    import warnings

    from modelgen.uq import bootstrap, sampling

    covered, seeds = 0, 200
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        margins = np.where(rng.random(n) < p, -1.0, 1.0)        # max Re: stable with probability p
        boot = bootstrap.bootstrap_p_stable({"nominal": margins}, seed=seed, n_boot=500)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got = sampling.interval(margins, boot["nominal"], boot["_meta"], 0.95, seed=seed)
        covered += got["lo"] <= p <= got["hi"]
        if boot["nominal"]["estimate"] == 1.0:
            assert got["from"] == "exact binomial" and got["lo"] <= (0.025 ** (1 / n)) + 1e-12
    assert covered / seeds >= 0.95, covered / seeds


def _with_holds(stops, tmp_path):
    """The stop records of the first two applications with the speed 0 in the middle sixth of
    each (a hold, the pad loaded): path and the number of held samples per application. (Two
    prove what four did: each application's fit is on its own; the rate-and-state fits of
    four took 5-6 s of CPU.)"""
    with open(stops[0], newline="") as fh:
        rows = list(csv.reader(fh))
    vel, app = rows[0].index("velocity"), rows[0].index("application")
    first_two = sorted({r[app] for r in rows[1:]}, key=int)[:2]
    rows = rows[:1] + [r for r in rows[1:] if r[app] in first_two]
    ids = [r[app] for r in rows[1:]]
    held = {}
    for i, r in enumerate(rows[1:]):
        first, count = ids.index(r[app]), ids.count(r[app])
        if count // 3 <= i - first < count // 2:
            r[vel] = "0"
            held[r[app]] = held.get(r[app], 0) + 1
    path = tmp_path / "holds.csv"
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return path, held


def test_a_fit_on_records_where_the_law_is_undefined_leaves_those_samples_out(tmp_path, stops):
    """Rate-and-state on records with a hold (v = 0, a slide-hold-slide test): every fit
    failed with "the residual is not finite at the start", then with the reason naming the
    samples where the law (``log(v_r/v_0)``) is not defined. Its state integrates through a
    hold (``theta' = 1``), so the fit now leaves the hold out of the residual and says so
    per application (``n_undefined``, ``undefined_s``, ``undefined`` in parameters.csv):
    no application fails for it, and the samples left out are exactly the held ones."""
    from modelgen.cli import main

    path, held = _with_holds(stops, tmp_path)
    main(["fit", "--data", str(path), "--model", "hoffmann_ratestate", "--out", str(tmp_path / "fit")])
    with open(tmp_path / "fit" / "parameters.csv", newline="") as fh:
        fits = list(csv.DictReader(fh))
    assert len(fits) == 2 and set(held) == {f["application"] for f in fits}
    for f in fits:
        assert f["status"] != "failed", f
        assert int(f["n_undefined"]) == held[f["application"]], f
        assert float(f["undefined_s"]) == pytest.approx(held[f["application"]] * 0.01), f
        assert "v_r = 0" in f["undefined"] and "left out of the residual" in f["undefined"], f


SLIP_LAW = """
[law]
name = "slip"
inputs = ["v_r"]
coefficient = "mu_0 + a*log(v_r/v_0) + b*log(v_0*theta/D_c)"

[parameters]
mu_0 = { default = 0.4, unit = "-", description = "level", sign = "positive" }
a = { default = 0.012, unit = "-", description = "direct effect", sign = "positive" }
b = { default = 0.018, unit = "-", description = "evolution effect" }
D_c = { default = 0.5, unit = "m", description = "slip distance", sign = "positive" }
v_0 = { default = 1.0, unit = "m/s", description = "reference speed", sign = "positive" }

[states.theta]
unit = "s"
description = "state"
rate = "-v_r*theta/D_c*log(v_r*theta/D_c)"

[measured]
v_r = "velocity"
coefficient = "mu"

[fit]
fixed = ["v_0"]
initial_state = { theta = "free" }
"""


def test_a_fit_whose_law_rate_is_undefined_in_a_hold_fails_naming_the_rate(tmp_path, stops):
    """The slip law's rate ``-v_r theta/D_c ln(v_r theta/D_c)`` is 0 * inf at ``v_r = 0``:
    its state does not integrate through the hold, so every fit fails, with the reason
    naming the rate, the number of samples and where."""
    from modelgen.cli import main
    from modelgen.models import __file__ as models_init

    path, held = _with_holds(stops, tmp_path)
    mechanics = Path(models_init).parent / "hoffmann.toml"
    (tmp_path / "hoffmann.toml").write_text(mechanics.read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "slip.toml").write_text(SLIP_LAW, encoding="utf-8")
    model = tmp_path / "hoffmann_slip.toml"
    model.write_text('[model]\nname = "hoffmann_slip"\nmechanics = "hoffmann.toml"\nfriction = "slip.toml"\n')
    main(["fit", "--data", str(path), "--model", str(model), "--out", str(tmp_path / "fit")])
    with open(tmp_path / "fit" / "parameters.csv", newline="") as fh:
        fits = list(csv.DictReader(fh))
    assert len(fits) == 2 and set(held) == {f["application"] for f in fits}
    for f in fits:
        assert f["status"] == "failed" and "the law is not defined at" in f["reason"], f
        assert "the rate of theta" in f["reason"] and "v_r = 0" in f["reason"], f
        assert f"at {held[f['application']]} of" in f["reason"], f


def test_the_jacobian_factor_of_a_far_stepped_unsigned_parameter_is_quiet():
    """An unsigned parameter stepped far (theta 800) made ``0 * exp(800)`` in dp/dtheta: a
    RuntimeWarning printed two source lines into the console of ``modelgen fit``."""
    import warnings

    from modelgen.identify.least_squares import Transform

    law = prepared_law(WORKSPACE, "hoffmann_ratestate")        # b has no declared sign
    free = tuple(p for p in law.params if p not in law.fixed)
    t = Transform(law, free, {p: law.defaults[p] for p in free})
    theta = t.to_theta({p: law.defaults[p] for p in free})
    theta[free.index("b")] = 800.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        factor = t.jacobian_factor(theta)
    assert factor[free.index("b")] == 1.0 and np.all(np.isfinite(factor))


@pytest.mark.parametrize("units, accepted", [
    ("s;Nr.;-;°C;N;m/s", True),              # "Nr." labels the id column
    ("sec;-;1;degC;N;m/s", True),            # "1": the dimensionless unit of rig software
    ("s;#;1;°C;newton;meter/second", True),  # other spellings of the reader's units
    ("s;-;-;°C;N;m s-1", True), ("s;-;-;°C;N;m·s-1", True),   # SI exponent notation
    ("s;-;-;°C;N;km h-1", False),
    ("s;-;-;°C;kN;m/s", False), ("s;-;-;K;N;m/s", False), ("ms;-;-;°C;N;m/s", False),
])
def test_units_rows_as_rig_software_writes_them(tmp_path, capsys, stops, units, accepted):
    """A units row of a real export was refused for "Nr." over the id column and not
    recognised at all when it wrote the coefficient's unit as "1" (then "time is not
    numeric: row 1 holds 'sec'"); other spellings of the same unit pass, other units do not."""
    from modelgen.cli import main

    with open(stops[0], newline="") as fh:
        rows = list(csv.reader(fh))
    path = tmp_path / "units.csv"
    text = ";".join(rows[0]) + "\n" + units + "\n" + "".join(";".join(r) + "\n" for r in rows[1:])
    path.write_text(text, encoding="utf-8")
    code = main(["data", "info", str(path)])
    err = capsys.readouterr().err.strip().splitlines()
    if accepted:
        assert code == 0 and not err, err
        a, b = list(open_procedure(stops[0]).applications()), list(open_procedure(path).applications())
        assert all(np.array_equal(x.mu, y.mu) and np.array_equal(x.time, y.time) for x, y in zip(a, b))
    else:
        assert code == 2 and len(err) == 1 and "by the units row" in err[0], err


def test_rows_of_empty_fields_are_skipped_like_blank_lines(tmp_path, stops):
    """A spreadsheet export ends with rows of separators (``;;;;;``): the file was refused
    ("application id missing at row 6001"); such rows hold nothing and are skipped like blank
    lines, and the applications are those of the file without them."""
    text = open(stops[0]).read()
    path = tmp_path / "trailing.csv"
    lines = text.splitlines()
    path.write_text("\n".join(lines[:40] + [",,,,,"] + lines[40:] + [",,,,,", ",,,,,"]) + "\n")
    a, b = list(open_procedure(stops[0]).applications()), list(open_procedure(path).applications())
    assert len(a) == len(b) == 4
    assert all(np.array_equal(x.mu, y.mu) and np.array_equal(x.time, y.time) for x, y in zip(a, b))


@pytest.mark.parametrize("bom", [False, True])
def test_a_spreadsheet_sep_line_is_read(tmp_path, stops, bom):
    """Excel writes ``sep=;`` as the first line of a CSV it exports for another locale: the
    file was "not a readable CSV file (CSV parse error: Expected 2 columns, got 6 ...)"."""
    with open(stops[0], newline="") as fh:
        rows = list(csv.reader(fh))
    text = "sep=;\r\n" + "".join(";".join(r).replace(".", ",") + "\r\n" for r in rows)
    path = tmp_path / "excel.csv"
    path.write_text(text, encoding="utf-8-sig" if bom else "utf-8")
    a, b = list(open_procedure(stops[0]).applications()), list(open_procedure(path).applications())
    assert len(a) == len(b) == 4
    assert all(np.array_equal(x.mu, y.mu) and np.array_equal(x.time, y.time) for x, y in zip(a, b))


def test_metadata_above_a_plain_header_points_to_a_reading_profile(tmp_path, capsys, stops):
    """Metadata lines above the header of a plain CSV gave only pyarrow's "Expected 1
    columns, got 6"; the message now says where the wider lines start and what reads them."""
    from modelgen.cli import main

    path = tmp_path / "meta.csv"
    path.write_text("Rig: XY-3\nOperator: A\n" + open(stops[0]).read())
    assert main(["data", "info", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "line 3 has 6" in err[0] and "reading profile" in err[0], err


@pytest.mark.parametrize("entry, needle", [
    ("v_s = -2.0", "declared sign"),                                   # bare nominal
    ("v_s = { nominal = -2.0, scatter = 0.1 }", "declared sign"),
])
def test_a_procedure_truth_outside_the_law_is_refused(tmp_path, capsys, entry, needle):
    """``data synth --procedure`` generated a Stribeck truth with v_s = -2 (a coefficient
    growing to 10 with the speed) without a word; a nominal value breaking the law's declared
    sign or its [admissible] bounds is one line naming the key."""
    from modelgen.cli import main

    (tmp_path / "p.toml").write_text(
        '[procedure]\nname = "p"\nlaw = "stribeck.toml"\nschedule = "stops"\n\n[parameters]\n'
        f'mu_s = {{ nominal = 0.55, scatter = 0.05 }}\nmu_k = 0.35\n{entry}\n')
    from modelgen import paths
    (tmp_path / "stribeck.toml").write_bytes((paths.models_dir() / "stribeck.toml").read_bytes())
    code = main(["data", "synth", "--procedure", str(tmp_path / "p.toml"), "--out", str(tmp_path / "o.parquet"),
                 "--applications", "2", "--duration", "5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "'parameters.v_s" in err[0] and needle in err[0], err
    assert not (tmp_path / "o.parquet").exists()


def test_a_folder_or_pattern_without_a_profile_says_what_reads_it(tmp_path, capsys):
    """``--data exports/`` without a profile said "unknown file type '(no suffix)'" (the docs
    promise "is a directory"); a folder and a glob pattern now name the reading profile."""
    from modelgen.cli import main

    (tmp_path / "exports").mkdir()
    for target in (tmp_path / "exports", tmp_path / "exports" / "*.csv"):
        assert main(["data", "info", str(target)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "reading profile" in err[0] and "--profile" in err[0], err
    assert main(["data", "info", str(tmp_path / "exports")]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_cea_json_is_standard_json_when_a_value_is_not_finite(tmp_path, capsys):
    """A root at λ = 0 has no damping ratio and an infinite accuracy: ``--format json`` wrote
    ``NaN`` and ``Infinity``, which strict JSON readers (jq, a browser) refuse; they are null."""
    import json

    from modelgen.cli import main

    model = _tiny_fe(tmp_path / "zero", 0.0)          # K = mu*KR: one DOF without stiffness
    assert main(["cea", str(model), "--format", "json"]) == 0
    text = capsys.readouterr().out

    def refuse(constant):
        raise ValueError(constant)

    data = json.loads(text, parse_constant=refuse)
    zero = [e for e in data["eigenvalues"] if e["re"] == 0.0 and e["im"] == 0.0]
    # its accuracy is finite: the left vector's inverse iteration is nudged on the pencil's own
    # eigenvalue scale (it was infinite, written null)
    assert zero and zero[0]["damping_ratio"] is None and 0 < zero[0]["tolerance"] < 1e-8
    assert data["verdict"].startswith("flutter")


def test_simulate_refuses_a_parameter_no_material_has(tmp_path, capsys):
    """``modelgen simulate ratestate.toml --set D_c=-1`` wrote a trace (theta running to
    -1000 with a finite coefficient); a --set value breaking the declared sign is one line, as
    for cea and run, while an undeclared sign (b < 0) stays allowed."""
    from modelgen.cli import main

    inputs = tmp_path / "in.csv"
    inputs.write_text("time,v_r\n0,1e-3\n1,1e-3\n2,1e-2\n")
    out = tmp_path / "trace.csv"
    assert main(["simulate", "ratestate.toml", "--inputs", str(inputs), "--out", str(out), "--set", "D_c=-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "D_c=-1" in err[0] and "sign" in err[0] and not out.exists(), err
    assert main(["simulate", "ratestate.toml", "--inputs", str(inputs), "--out", str(out), "--set", "b=-0.01"]) == 0


def test_no_usable_application_in_any_model_names_every_model(tmp_path, capsys):
    """When no model of a study has a usable application, the one line named the first model
    only; it now says that the others have none either."""
    from modelgen.cli import main

    rng = np.random.default_rng(3)
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    for app in (1, 2):
        for k in range(120):          # drags at one speed: neither law is determined
            lines.append(f"{app * 100 + k * 0.01:.2f},{app},{0.4 + rng.normal(0, 0.002):.5f},"
                         f"{80 + rng.normal(0, 0.3):.3f},{200 + rng.normal(0, 0.5):.3f},2.0")
    path = tmp_path / "drags.csv"
    path.write_text("\n".join(lines) + "\n")
    code = main(["run", "--data", str(path), "--models", "hoffmann_stribeck,hoffmann_ratestate", "--out",
                 str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "hoffmann_stribeck: no usable application" in err[-1], err
    assert "hoffmann_ratestate: none usable either" in err[-1], err[-1]


def test_a_profile_export_with_iso_timestamps_is_read_as_seconds(tmp_path, capsys, stops):
    """A rig export whose time column is the logger's clock in ISO 8601 is read through a
    reading profile as seconds since the file's first stamp (it was "no data rows under the
    header"); the same numbers as the plain file, and a time unit on such a column is refused."""
    import datetime

    from modelgen.cli import main

    with open(stops[0], newline="") as fh:
        rows = list(csv.DictReader(fh))
    start = datetime.datetime(2024, 5, 1, 10, 0, 0)
    lines = ["Rig: XY", "Zeit;Test;Reibwert;Temp;Kraft;v"]
    for r in rows:
        stamp = (start + datetime.timedelta(seconds=float(r["time"]))).isoformat(sep=" ")
        lines.append(";".join([stamp, r["application"], r["mu"], r["temperature"], r["normal_force"],
                               r["velocity"]]).replace(".", ",").replace(stamp.replace(".", ","), stamp))
    export = tmp_path / "run.csv"
    export.write_text("\n".join(lines) + "\n")
    profile = tmp_path / "rig.toml"
    text = ('[file]\nseparator = ";"\ndecimal = ","\n[applications]\nsplit = "column"\ncolumn = "Test"\n'
            '[columns]\ntime = { column = "Zeit" }\nmu = { column = "Reibwert" }\ntemperature = { column = "Temp" }\n'
            'normal_force = { column = "Kraft" }\nvelocity = { column = "v" }\n')
    profile.write_text(text)
    from modelgen.data import open_profiled

    a, b = list(open_procedure(stops[0]).applications()), list(open_profiled(profile, [export]).applications())
    t0 = a[0].time[0]
    assert len(a) == len(b) == 4 and all(y.status == "ok" for y in b)
    for x, y in zip(a, b):
        assert np.allclose(y.time, x.time - t0, rtol=0, atol=1e-6) and np.array_equal(x.mu, y.mu)
    profile.write_text(text.replace('time = { column = "Zeit" }', 'time = { column = "Zeit", unit = "ms" }'))
    assert main(["data", "info", "--profile", str(profile), str(export)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ISO 8601" in err[0] and "'ms'" in err[0], err


@pytest.mark.parametrize("text, same", [("m s-1", "m/s"), ("km h-1", "km/h"), ("N m-2", "N/m**2"), ("mm2", "mm**2"),
                                        ("s-1", "1/s"), ("N·m", "N*m"), ("m.s-1", "m/s")])
def test_si_exponent_spellings_of_units_are_read(text, same):
    """``m s-1`` (exponents after the symbol, as SI exports write them) was refused
    ("unknown unit"); it is pint's ``m s^-1``, and a conversion from it is the same."""
    from modelgen.data import units

    assert units.parse(text, "x") == units.parse(same, "x")
    assert units.conversion("km h-1", "velocity", "x")[:2] == units.conversion("km/h", "velocity", "x")[:2]
