"""The similarity map does not depend on the units the brake model is written in.

The Hoffmann mechanics written in SI, in (t, mm, s) and in (g, mm, s) (every parameter
converted, docs/model-files.md) are one brake: the same eigenvalues in 1/s, a load-speed
product |F_n v_r| 10^3 (N mm/s) or 10^9 ((g mm/s^2) mm/s) times the SI value. The
Ostermeyer law's defaults are in tribometer units, so the model's operating point is the
fixed point s = q_model(s) / q_ref with the law mapped by s: its s must scale by exactly
the unit factor, and every application's max Re must be the same number.
"""

from __future__ import annotations

import numpy as np
import pytest

import modelgen
from modelgen import paths
from modelgen.data import scaling
from modelgen.errors import UserError
from modelgen.uq import operating

#: (mass, length) of each variant per SI unit: kg -> t is 1e-3, m -> mm is 1e3; seconds throughout
UNITS = {"si": (1.0, 1.0), "tmm": (1e-3, 1e3), "gmm": (1e3, 1e3)}
#: SI defaults of the Hoffmann mechanics (modelgen/models/hoffmann.toml)
SI = {"m": 1.0, "k1": 17.5, "k2": 18.0, "k": 10.0, "c1": 0.7471, "c2": 0.5985, "v_belt": 1.0, "g": 9.81}
#: each parameter's dimension as (mass exponent, length exponent): N/m = kg/s^2, N s/m = kg/s
DIMENSION = {"m": (1, 0), "k1": (1, 0), "k2": (1, 0), "k": (1, 0), "c1": (1, 0), "c2": (1, 0),
             "v_belt": (0, 1), "g": (0, 1)}
#: tribometer load-speed levels (W) of a few applications, the median among them
Q_APPS = np.array([120.0, 350.0, 697.0, 1500.0, 4200.0])


def _force_factor(variant: str) -> float:
    mass, length = UNITS[variant]
    return mass * length                       # N = kg m / s^2


def _mechanics(variant: str) -> str:
    """The shipped Hoffmann mechanics with every default converted to the variant's units."""
    text = (paths.models_dir() / "hoffmann.toml").read_text()
    mass, length = UNITS[variant]
    for name, si in SI.items():
        e_mass, e_length = DIMENSION[name]
        value = si * mass ** e_mass * length ** e_length
        old = f"{name} = {{ default = {si!r},"
        assert old in text, old
        text = text.replace(old, f"{name} = {{ default = {value!r},")
    return text.replace('name = "hoffmann"', f'name = "hoffmann_{variant}"', 1)


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    folder = tmp_path_factory.mktemp("units")
    (folder / "ostermeyer.toml").write_text((paths.models_dir() / "ostermeyer.toml").read_text())
    out = {}
    for variant in UNITS:
        (folder / f"hoffmann_{variant}.toml").write_text(_mechanics(variant))
        (folder / f"m_{variant}.toml").write_text(f'[model]\nname = "m_{variant}"\nmechanics = '
                                                  f'"hoffmann_{variant}.toml"\nfriction = "ostermeyer.toml"\n')
        model = modelgen.load_model(folder / f"m_{variant}.toml")
        out[variant] = (model, model.evaluator("reference"))
    return out


def _independent_fixed_point(q_ref: float) -> float:
    """s from the Hoffmann statics in SI (numpy, from the model file and the law's steady state):
    at the fixed point the model's coefficient is the tribometer law's steady value at q_ref,
    gamma (T0 + epsilon q_ref) / (beta + q_ref) with the law's defaults."""
    alpha, beta, gamma, delta, epsilon, T0 = 0.1, 10.0, 0.0736, 0.5, 10.0, 20.0   # noqa: F841 (the defaults)
    mu = gamma * (T0 + epsilon * q_ref) / (beta + q_ref)
    m, k1, k2, k, g, v = SI["m"], SI["k1"], SI["k2"], SI["k"], SI["g"], SI["v_belt"]
    # K11 x1 + K12 x2 + F_r = 0, K21 x1 + K22 x2 + m g = 0, F_r = -mu F_n, F_n = -k2 x2
    a = np.array([[k1 + k / 2, -k / 2 + mu * k2], [-k / 2, k2 + k / 2]])
    x1, x2 = np.linalg.solve(a, [0.0, -m * g])
    return -k2 * x2 * v / q_ref


def test_the_fixed_point_is_the_law_at_the_reference_in_si(variants):
    model, ev = variants["si"]
    for q_ref in (697.0, 120.0, 4200.0):
        point = scaling.mapped_operating_point(model, ev, q_ref)
        assert point["s"] == pytest.approx(_independent_fixed_point(q_ref), rel=1e-11)
        assert point["q"] == pytest.approx(point["s"] * q_ref, rel=1e-12)
        assert point["inputs"]["v_r"] == pytest.approx(1.0, rel=1e-14)
    # at q_ref = 697 W the law unmapped (the old operating point) gives |r| = 7.518, s = 0.010786;
    # with the law mapped by s the model sits at |r| = 7.120, s = 0.010216
    assert scaling.operating_point(model, ev)["q"] == pytest.approx(7.517745867788992, rel=1e-12)
    assert scaling.mapped_operating_point(model, ev, 697.0)["s"] == pytest.approx(0.0102156140, rel=1e-8)


@pytest.mark.parametrize("variant", ["tmm", "gmm"])
def test_scale_factor_and_max_real_do_not_depend_on_the_units(variants, variant):
    model_si, ev_si = variants["si"]
    model, ev = variants[variant]
    unit = _force_factor(variant) * UNITS[variant][1]          # |F_n v_r|: force x length per second
    assert unit == {"tmm": 1e3, "gmm": 1e9}[variant]
    q_median = float(np.median(Q_APPS))
    si, other = (scaling.mapped_operating_point(m, e, q_median)["s"] for m, e in ((model_si, ev_si), (model, ev)))
    assert other == pytest.approx(unit * si, rel=1e-9)
    per_si, per_other = (scaling.median_and_application_points(m, e, q_median, Q_APPS)[1]
                         for m, e in ((model_si, ev_si), (model, ev)))
    np.testing.assert_allclose(per_other, unit * per_si, rtol=1e-9)
    # one law per application (tribometer units), mapped by each choice's factors: the same max Re (1/s)
    rng = np.random.default_rng(3)
    defaults = {k: float(model_si.parameters[k]) for k in model_si.law.parameter_names}
    laws = {k: v * np.exp(0.2 * rng.standard_normal(Q_APPS.size)) for k, v in defaults.items()}
    for s_si, s_other in ((np.full(Q_APPS.size, si), np.full(Q_APPS.size, other)), (per_si, per_other)):
        re_si = ev_si.max_real(scaling.to_model_units(laws, s_si, model_si.law))
        re_other = ev.max_real(scaling.to_model_units(laws, s_other, model.law))
        assert np.all(np.isfinite(re_si)) and np.ptp(re_si) > 1e-3     # applications that differ
        np.testing.assert_allclose(re_other, re_si, rtol=1e-9, atol=1e-12)


def test_the_similarity_of_a_study_scales_with_the_units(variants):
    """``operating.similarity`` (what the study reports) under all three choices."""
    apps = [type("A", (), {"status": "ok", "normal_force": np.array([q, q]), "velocity": np.array([1.0, 1.0])})()
            for q in Q_APPS]
    for choice, factor in (("median", 1e3), ("per-application", 1e3), ("model", 1.0)):
        a = operating.similarity(apps, variants["si"][0], variants["si"][1], choice)
        b = operating.similarity(apps, variants["tmm"][0], variants["tmm"][1], choice)
        np.testing.assert_allclose(b.s, factor * a.s, rtol=1e-9)
        assert b.entry["s"] == pytest.approx(factor * a.entry["s"], rel=1e-9)
        if choice != "model":             # ``model`` uses the law's defaults as model units: q at s = 1
            assert b.q_model == pytest.approx(1e3 * a.q_model, rel=1e-9)


def test_a_fixed_point_that_is_not_found_is_refused_in_one_line(variants, monkeypatch):
    model, ev = variants["si"]
    monkeypatch.setattr(scaling, "FIXED_POINT_ITERATIONS", 2)
    with pytest.raises(UserError, match=r"no operating point of 'm_si' under the similarity map at q_ref = 697: "
                                        r"the fixed point s = q_model\(s\) / q_ref did not converge in 2 "
                                        r"iterations") as info:
        scaling.mapped_operating_point(model, ev, 697.0)
    assert "\n" not in str(info.value) and "hoffmann_si.toml" in str(info.value)
    point = scaling.mapped_operating_point(model, ev, np.array([697.0, 100.0]), strict=False)
    assert np.isnan(point["s"]).all() and all("did not converge" in r for r in point["reason"])
    with pytest.raises(UserError, match=r"hoffmann_si.toml: no operating point of 'm_si' under the similarity map at "
                                        r"the median q_ref = 697: the fixed point .* did not converge"):
        scaling.median_and_application_points(model, ev, 697.0, np.array([697.0]))
    monkeypatch.setattr(scaling, "FIXED_POINT_ITERATIONS", 50)
    apps = [type("A", (), {"status": "ok", "normal_force": np.array([q]), "velocity": np.array([1.0])})()
            for q in (697.0, 300.0)]
    sim = operating.similarity(apps, model, ev, "model")        # s = 1: the law's defaults as model units
    assert np.all(sim.s == 1.0) and sim.q_model == pytest.approx(7.517745867788992, rel=1e-12)
    assert sim.s_median == pytest.approx(_independent_fixed_point(498.5), rel=1e-11)
    np.testing.assert_allclose(sim.s_applications, [_independent_fixed_point(697.0),
                                                    _independent_fixed_point(300.0)], rtol=1e-11)


def test_a_matrix_model_has_the_same_fixed_point():
    """The Hoffmann model written as matrices (tests/data/fe_hoffmann) with the Ostermeyer law:
    the same fixed point as the statics by hand, with its evaluator or without one."""
    from pathlib import Path

    model = modelgen.load_model(Path(__file__).parent / "data" / "fe_hoffmann" / "hoffmann_matrix_ostermeyer.toml")
    expected = [_independent_fixed_point(q) for q in Q_APPS]
    for ev in (model.evaluator(), None):
        point, s = scaling.median_and_application_points(model, ev, 697.0, Q_APPS)
        assert point["s"][0] == pytest.approx(_independent_fixed_point(697.0), rel=1e-11)
        np.testing.assert_allclose(s, expected, rtol=1e-11)
        assert point["unmapped"]["q"] == pytest.approx(7.517745867788992, rel=1e-12)


@pytest.mark.parametrize("variant", ["si", "tmm", "gmm"])
def test_a_mapped_start_converges_in_fewer_steps_to_the_same_fixed_point(variants, variant):
    """Every reference value after the first (the applications' own levels, the reference
    sweep) starts the fixed point from the first's, the mapped estimate ``s_1 q_1 / q_ref``,
    instead of from the law unmapped (``s = 1``): 4 evaluations of the steady state instead
    of 5 in every unit system, the same ``s`` to 1e-9, and ``s`` scales with the units."""
    model, ev = variants[variant]
    unit = {"si": 1.0, "tmm": 1e3, "gmm": 1e9}[variant]
    q_median = float(np.median(Q_APPS))
    grid = np.geomspace(Q_APPS.min(), Q_APPS.max(), 13)
    by_hand = unit * np.array([_independent_fixed_point(q) for q in grid])
    unmapped = scaling.mapped_operating_point(model, ev, grid, start="unmapped")
    chained = scaling.mapped_operating_point(model, ev, grid)
    median = scaling.mapped_operating_point(model, ev, q_median)
    sweep = scaling.mapped_operating_point(model, ev, grid, start=median["s"] * q_median / grid)
    assert unmapped["iterations"] == 5 and chained["iterations"] == 5 and sweep["iterations"] == 4
    assert sweep["unmapped"] is None and chained["unmapped"] == unmapped["unmapped"] == median["unmapped"]
    for point in (unmapped, chained, sweep):
        np.testing.assert_allclose(point["s"], by_hand, rtol=1e-9)
    np.testing.assert_allclose(sweep["s"], unmapped["s"], rtol=1e-9)
    np.testing.assert_allclose(chained["s"], unmapped["s"], rtol=1e-9)
    # the rows after the first, alone: 4 evaluations from the first's fixed point
    rest = scaling.mapped_operating_point(model, ev, grid[1:], start=chained["s"][0] * grid[0] / grid[1:])
    assert rest["iterations"] == 4
    # the applications' own levels, as the study solves them
    point, s_apps = scaling.median_and_application_points(model, ev, q_median, Q_APPS)
    np.testing.assert_allclose(s_apps, unit * np.array([_independent_fixed_point(q) for q in Q_APPS]), rtol=1e-9)
    assert point["s"][0] == pytest.approx(median["s"], rel=1e-15) and point["unmapped"] == median["unmapped"]
