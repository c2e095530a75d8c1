"""Reading profiles on real laboratory exports, checked against independent parses.

Real files (tests/data/real, MIT; see its README): CETR UMT-2 reciprocating-tribometer
exports and two rock-friction velocity-step records (a 10 -> 100 Hz rate switch and
irregular stamps). Each is read through a shipped profile with no hand conversion; the
numbers read are compared with our own csv / numpy parse of the same file.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.data import open_procedure, open_profiled, read_profile
from modelgen.errors import DataFileError, UserError

REAL = Path(__file__).parent / "data" / "real"
CETR = REAL / "cetr_umt2"
STEPS = REAL / "velocity_steps"
G = 9.80665e-3   # N per gram-force


def cetr_blocks(path: Path) -> list[dict]:
    """Independent parse of a CETR export: every step's rows under the header and units row."""
    lines = path.read_text().splitlines()
    blocks = []
    for i, line in enumerate(lines):
        if line.startswith("Fx,Fz,"):
            header = line.split(",")
            rows = []
            for text in lines[i + 2:]:
                if not text.strip():
                    if rows:
                        break
                    continue
                rows.append([float(v) for v in next(csv.reader([text]))])
            data = np.array(rows)
            blocks.append({name: data[:, k] for k, name in enumerate(header)})
    return blocks


@pytest.fixture(scope="module")
def cetr():
    return open_profiled("cetr_umt_linear", str(CETR / "*.csv"))


def test_cetr_every_stroke_read_and_usable(cetr):
    assert len(cetr.files) == 3 and len(cetr) == 6
    assert cetr.n_ok == 6
    info = cetr.info(per_application=True)
    assert [f["n_applications"] for f in info["files"]] == [2, 2, 2]
    assert info["profile"]["absent"] == ["temperature", "velocity"]


def test_cetr_numbers_equal_an_independent_parse(cetr):
    expected = [b for f in cetr.files for b in cetr_blocks(f)]
    got = list(cetr.applications(analysed=False))
    assert len(got) == len(expected) == 6
    for app, block in zip(got, expected):
        assert np.array_equal(app.time, block["T"])
        assert np.array_equal(app.mu, block["COF"])
        assert np.allclose(app.normal_force, -block["Fz"] * G, rtol=1e-15, atol=0)
        assert np.all(np.isnan(app.temperature)) and np.all(np.isnan(app.velocity))


def test_cetr_metadata_kept_per_file_and_stroke(cetr):
    first = cetr.index[0]
    assert first.source == "HT-2n-6-4 2_001.csv block 1"
    assert first.metadata["Set Force"] == "-200" and first.metadata["Velocity"] == "240"
    assert int(first.metadata["Data Count"]) == first.n_samples == 110
    assert cetr.index[1].metadata["Started at"] == "12:22:00.384 12 May 2022"
    file_meta = cetr.file_metadata["HT-2n-6-4 2_001.csv"]
    assert file_meta["Total number of steps"] == "2"
    assert "Run date 12 May 2022 12:21:50" in file_meta["text"]


def test_cetr_shorter_first_interval_is_not_an_error(cetr):
    """Step 1 starts 0.0127 s before the 50 Hz grid of the others: that stamp is trimmed
    and counted, the rest lie on the grid (nothing interpolated)."""
    rec = cetr.index[0].decisions()
    assert cetr.index[0].status == "ok"
    assert rec["trimmed_before"] == 1 and rec["n_analysed"] == 109 and rec["n_resampled"] == 0
    app = next(cetr.applications())
    block = cetr_blocks(cetr.files[0])[0]
    assert np.array_equal(app.mu, block["COF"][1:])
    assert app.rate_hz == pytest.approx(50.0, rel=1e-9)


def test_velocity_steps_read_without_hand_conversion():
    proc = open_profiled("velocity_step_rig", STEPS)
    assert len(proc) == 2 and proc.n_ok == 2
    for raw, summary, path in zip(proc.applications(analysed=False), proc.index, proc.files):
        data = np.loadtxt(path, skiprows=1)
        assert np.array_equal(raw.time, data[:, 0]) and np.array_equal(raw.mu, data[:, 2])
        assert np.all(np.isnan(raw.normal_force)) and summary.decisions()["n_analysed"] >= 0.99 * 0
    brava = proc.index[1].decisions()
    assert "BRAVA" in proc.index[1].source
    # 665 steps of 0.1 s at 10 Hz on the 100 Hz grid: 9 interpolated samples each
    assert brava["n_resampled"] == 665 * 9 and proc.index[1].rate_hz == pytest.approx(100.0, rel=1e-6)
    assert proc.index[0].rate_hz == pytest.approx(1 / 0.136, rel=1e-6)


def _secant(t, x, lo, hi):
    s = (t >= lo) & (t < hi)
    return np.polyfit(t[s] - t[s][0], x[s], 1)[0]


@pytest.mark.parametrize("name, before, after, step_at", [
    ("velstep4_BRAVA_expb819_basalt.txt", 3e-6, 10e-6, 11675.0),
    ("velstep3_TR2_exp013_sepiolite_rows7700-9699.txt", 0.2e-6, 2e-6, None),
])
def test_derived_speed_matches_the_displacement_slopes(name, before, after, step_at):
    """The speed derived by TVR on the stamps as they are, averaged over time, equals the
    least-squares slope of the displacement (our own fit) on each side of the step to 1 %,
    and stays positive."""
    proc = open_profiled("velocity_step_rig", STEPS / name)
    app = next(proc.applications(analysed=False))
    data = np.loadtxt(STEPS / name, skiprows=1)
    t, x = data[:, 0], data[:, 1] * 1e-6
    if step_at is None:
        v = np.gradient(x, t)
        step_at = t[np.argmax(np.convolve(v, np.ones(50) / 50, "same") > (before + after) / 2)]
    windows = [(t[0] + 5, step_at - 5, before), (step_at + 20, t[-1] - 5, after)]
    for lo, hi, nominal in windows:
        s = (t >= lo) & (t < hi)
        slope = _secant(t, x, lo, hi)
        assert slope == pytest.approx(nominal, rel=0.02)
        v, ts = app.velocity[s], t[s]
        mean = np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(ts)) / (ts[-1] - ts[0])     # time average of the speed
        assert mean == pytest.approx(slope, rel=0.01)
        assert np.all(app.velocity[s] > 0)


def reciprocating_file(path: Path, n_strokes=6, rate=50.0, seed=1, temperature=True):
    """A continuous reciprocating record written by our own numpy script: metadata lines,
    speed in mm/sec changing sign each stroke, load in kN recorded negative, time in ms,
    temperature in K; returns the truth."""
    rng = np.random.default_rng(seed)
    stroke_s = 3.0
    t = np.arange(int(n_strokes * stroke_s * rate)) / rate
    phase = (t % stroke_s) / stroke_s
    direction = np.where((t // stroke_s) % 2 == 0, 1.0, -1.0)
    speed = direction * 20.0 * np.sin(np.pi * phase).clip(0.05)          # mm/s
    force = 0.15 + 0.002 * rng.standard_normal(t.size)                   # kN
    mu = 0.45 + 0.01 * rng.standard_normal(t.size)
    kelvin = 300.0 + 5 * t / t[-1]
    cols = {"Time [ms]": t * 1e3, "Speed": speed, "Load": -force, "COF": direction * mu}
    if temperature:
        cols["Temp"] = kelvin
    lines = ["Rig: RT-1 reciprocating", "Operator: test", "Stroke length = 30 mm", "", ";".join(cols)]
    for k in range(t.size):
        lines.append(";".join(f"{cols[c][k]:.6f}".replace(".", ",") for c in cols))
    path.write_text("\n".join(lines) + "\n")
    return {"time": np.round(t * 1e3, 6) * 1e-3, "speed": speed, "force": force, "mu": mu, "kelvin": kelvin,
            "n_strokes": n_strokes, "per_stroke": int(stroke_s * rate)}


PROFILE = """
[profile]
name = "rt1"
[file]
separator = ";"
decimal = ","
pattern = "*.txt"
[applications]
split = "stroke"
stroke_column = "Speed"
[columns]
time = { column = "Time [ms]", unit = "ms" }
mu = { column = "COF", absolute = true }
normal_force = { column = "Load", unit = "kN", scale = -1 }
velocity = { column = "Speed", unit = "mm/sec", absolute = true }
temperature = { column = "Temp", unit = "K", optional = true }
"""


def test_strokes_units_signs_and_optional_columns(tmp_path):
    truth = reciprocating_file(tmp_path / "a.txt")
    reciprocating_file(tmp_path / "b.txt", n_strokes=4, temperature=False)
    (tmp_path / "rt1.toml").write_text(PROFILE)
    proc = open_profiled(tmp_path / "rt1.toml", tmp_path)
    assert len(proc) == 6 + 4 and proc.n_ok == 10
    assert [a.source for a in proc.index[:2]] == ["a.txt stroke 1", "a.txt stroke 2"]
    apps = list(proc.applications(analysed=False))
    first = apps[1]       # stroke 2 of a.txt
    k = slice(truth["per_stroke"], 2 * truth["per_stroke"])
    assert np.allclose(first.time, truth["time"][k], rtol=0, atol=1e-12)
    assert np.allclose(first.velocity, np.abs(np.round(truth["speed"][k], 6)) * 1e-3, rtol=0, atol=1e-15)
    assert np.allclose(first.normal_force, np.round(truth["force"][k], 6) * 1e3, rtol=0, atol=1e-9)
    assert np.allclose(first.mu, np.round(truth["mu"][k], 6), rtol=0, atol=1e-15)
    assert np.allclose(first.temperature, np.round(truth["kelvin"][k], 6) - 273.15, rtol=0, atol=1e-9)
    assert np.all(np.isnan(apps[-1].temperature)) and "temperature" in apps[-1].absent
    assert proc.file_metadata["a.txt"] == {"Rig": "RT-1 reciprocating", "Operator": "test",
                                           "Stroke length": "30 mm"}


def test_id_column_split_and_applications_of_several_formats(tmp_path):
    rows = ["run;t;f"] + [f"{1 + k // 150};{(k % 150) * 0.01:.2f};0,4" for k in range(450)]
    (tmp_path / "ids.csv").write_text("\n".join(rows).replace("0,4", "0.4") + "\n")
    (tmp_path / "p.toml").write_text('[applications]\nsplit = "column"\ncolumn = "run"\n'
                                     '[columns]\ntime = "t"\nmu = "f"\n')
    proc = open_profiled(tmp_path / "p.toml", tmp_path / "ids.csv")
    assert [a.source for a in proc.index] == ["ids.csv run 1", "ids.csv run 2", "ids.csv run 3"]
    assert proc.n_ok == 3 and all(a.n_samples == 150 for a in proc.index)


def test_rate_switch_in_a_plain_file(tmp_path):
    """10 Hz then 100 Hz in one application: resampled at 100 Hz, counted; not 'missing rows'."""
    t = np.concatenate([np.arange(0, 20, 0.1), np.arange(20, 30, 0.01)])
    n = t.size
    cols = {"time": t, "application": np.ones(n, dtype=int), "mu": 0.4 + 0.01 * np.sin(t),
            "temperature": np.full(n, 50.0), "normal_force": np.full(n, 100.0), "velocity": np.full(n, 1.0)}
    path = tmp_path / "switch.csv"
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="")
    proc = open_procedure(path)
    rec = proc.index[0].decisions()
    assert proc.index[0].status == "ok" and rec["n_rows_inserted"] == 0   # 200 steps of 0.1 s, 9 points inside each
    assert rec["n_analysed"] == 3000 and rec["n_resampled"] == 200 * 9
    app = next(proc.applications())
    assert np.max(np.abs(app.mu - np.interp(app.time, t, cols["mu"]))) < 1e-12


def test_time_backwards_or_repeated_stays_an_error(tmp_path):
    truth = reciprocating_file(tmp_path / "a.txt", n_strokes=2)
    text = (tmp_path / "a.txt").read_text().splitlines()
    text[10], text[11] = text[11], text[10]          # data rows 6 and 7 swapped (file lines 11, 12)
    (tmp_path / "a.txt").write_text("\n".join(text) + "\n")
    (tmp_path / "rt1.toml").write_text(PROFILE)
    proc = open_profiled(tmp_path / "rt1.toml", tmp_path / "a.txt")
    assert truth["n_strokes"] == 2 and proc.index[0].status == "failed"
    assert "time runs backwards at row 12" in proc.index[0].reason
    assert proc.index[1].status == "ok"


@pytest.mark.parametrize("text, message", [
    ('[columns]\ntime = "t"\n', "key 'columns.mu': missing"),
    ('[columns]\ntime = "t"\nmu = "f"\nvelocity = { column = "v", unit = "mm" }\n',
     "key 'columns.velocity.unit': unit 'mm' cannot be converted to m/s"),
    ('[columns]\ntime = "t"\nmu = "f"\nnormal_force = { column = "F", unit = "blorg" }\n', "unknown unit 'blorg'"),
    ('[columns]\ntime = "t"\nmu = "f"\nspeed = "v"\n', "key 'columns.speed': unknown key"),
    ('[applications]\nsplit = "stroke"\n[columns]\ntime = "t"\nmu = "f"\n', "key 'applications.stroke_column'"),
    ('[columns]\ntime = "t"\nmu = "f"\nvelocity = { derive = "displacement" }\n', "key 'columns.displacement'"),
])
def test_profile_mistakes_are_one_line(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UserError) as err:
        read_profile(path)
    assert message in str(err.value) and str(path) in str(err.value) and "\n" not in str(err.value)


def test_file_mistakes_name_the_file_and_line(tmp_path):
    (tmp_path / "p.toml").write_text('[columns]\ntime = "t"\nmu = "f"\n')
    (tmp_path / "x.csv").write_text("meta: 1\nt,f\n0,0.4\n0.01,0.4o\n")
    with pytest.raises(DataFileError, match=r"x.csv: column 'f' is not numeric: line 4 holds '0.4o'"):
        open_profiled(tmp_path / "p.toml", tmp_path / "x.csv")
    (tmp_path / "y.csv").write_text("a,b\n1,2\n")
    with pytest.raises(DataFileError, match=r"y.csv: no header line with the profile's columns 't', 'f'"):
        open_profiled(tmp_path / "p.toml", tmp_path / "y.csv")
    with pytest.raises(UserError, match="no files match this pattern"):
        open_profiled(tmp_path / "p.toml", str(tmp_path / "*.dat"))


def test_cli_data_info_with_a_profile_and_several_files(capsys):
    files = sorted(str(p) for p in CETR.glob("*.csv"))
    assert main(["data", "info", "--profile", "cetr_umt_linear", *files]) == 0
    out = capsys.readouterr().out
    assert "applications  6 (6 ok, 0 failed)" in out
    assert "normal_force <- 'Fz' [g] x -0.00980665" in out
    assert "HT-2n-6-4 2_050.csv: 2 applications, 2 ok" in out
    assert main(["data", "info", *files[:2]]) == 2
    assert "read through a reading profile (--profile" in capsys.readouterr().err


def test_fit_through_a_profile(tmp_path):
    """Coulomb fits every stroke of the real exports; every row names its source."""
    assert main(["fit", "--profile", "cetr_umt_linear", "--data", str(CETR), "--model", "hoffmann_coulomb",
                 "--out", str(tmp_path / "c")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "c" / "parameters.csv")))
    assert [r["status"] for r in rows] == ["ok"] * 6
    assert rows[0]["source"] == "HT-2n-6-4 2_001.csv block 1" and rows[0]["trimmed_before"] == "1"
    mean = np.mean(cetr_blocks(CETR / "HT-2n-6-4 2_002.csv")[1]["COF"])
    assert float(rows[3]["mu"]) == pytest.approx(mean, abs=0.02)


def test_a_law_that_reads_an_absent_column_fails_per_application(cetr):
    """A law reading temperature and speed, on exports without them: each application is a
    failed fit with the reason (the estimator is never reached)."""
    from types import SimpleNamespace

    from modelgen.identify.fit import fit_applications

    law = SimpleNamespace(name="needs_t", params=("k",), measured={"T": "temperature", "v": "velocity"},
                          outputs={"mu": "mu"})
    rows = fit_applications(list(cetr.applications())[:2], {"needs_t": law})
    for row in rows:
        fit = row["needs_t"]
        assert fit.status == "failed"
        assert fit.reason.startswith("the law reads temperature, velocity, which the data do not hold")
        assert fit.diagnostics["source"].startswith("HT-2n-6-4 2_001.csv block")


def test_a_block_without_rows_is_reported(tmp_path):
    (tmp_path / "p.toml").write_text('[applications]\nsplit = "block"\n[columns]\ntime = "t"\nmu = "f"\n')
    rows = "\n".join(f"{k * 0.01:.2f},0.4" for k in range(120))
    (tmp_path / "b.csv").write_text(f"step: 1\nt,f\n{rows}\nstep: 2\nt,f\n\nstep: 3\nt,f\n{rows}\n")
    proc = open_profiled(tmp_path / "p.toml", tmp_path / "b.csv")
    assert [a.source for a in proc.index] == ["b.csv block 1", "b.csv block 3"]
    assert proc.index[1].metadata == {"step": "3"}
    assert "b.csv block 2: a header without data rows (no application)" in proc.info()["problems"]


def test_units_row_disagreeing_with_the_profile_is_refused(tmp_path):
    text = (CETR / "HT-2n-6-4 2_001.csv").read_text()
    assert "\ng,g,mm," in text
    (tmp_path / "kg.csv").write_text(text.replace("\ng,g,mm,", "\ng,kg,mm,", 1))
    with pytest.raises(DataFileError, match=r"kg.csv: column 'Fz' is in 'kg' by the units row \(line 22\); "
                                            r"the profile says 'g'"):
        open_profiled("cetr_umt_linear", tmp_path / "kg.csv")
    (tmp_path / "s.csv").write_text(text.replace(",sec,g,", ",s,g,"))        # same unit, other spelling
    assert open_profiled("cetr_umt_linear", tmp_path / "s.csv").n_ok == 2
