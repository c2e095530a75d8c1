"""Every fit is the same law whatever the units of the measurement file's columns.

A file whose speed is in km/h (or force in kN) read without a unit is the same physics in
other numbers: each parameter must come out scaled by ``c ** e`` (``c`` the unit factor of
the law's matched ``[similarity]`` quantity, ``e`` its exponent), with the same status and
standard errors scaled alike (for every fit that does not reach a ``[fit]`` bound, which is
a physical statement in the data's units). The nonlinear fits used to start at the law
file's defaults read as if in the data's units, and to test convergence in coordinates
that moved with the units: on 30 applications of ``modelgen data synth --seed 7`` with the
speed in km/h, 2 of the 8 Stribeck fits ``ok`` in m/s ended non-identifiable, the others
agreed to 1e-4..2e-3 only.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lawdata import law_procedure
from modelgen import load_model
from modelgen.identify.base import with_values
from modelgen.identify.fit import fit_procedure, prepare

RATE_STATE_SPEEDS = (0.3, 0.6, 1.0, 1.6, 2.5)
#: the built-in generator's tribometer-unit law, the states starting below their steady state
OSTERMEYER = {"speeds": (3.0, 8.0), "start_scale": 0.2, "noise_scale": 0.3,
              "nominal": {"alpha": 1e-4, "beta": 3000.0, "gamma": 10.7, "delta": 0.08, "epsilon": 0.04, "T0": 110.0}}
#: (model, profile, generator settings, fit strategy, shared parameters)
CASES = {
    "stribeck-algebraic": ("hoffmann_stribeck", "stop", {"speeds": (1.0, 3.0)}, "auto", ()),
    "stribeck-shared": ("hoffmann_stribeck", "stop", {"speeds": (1.0, 3.0)}, "auto", ("v_s",)),
    "ratestate-output-error": ("hoffmann_ratestate", "steps", {"speeds": RATE_STATE_SPEEDS, "fixed": ("v_0",)},
                               "auto", ()),
    "ratestate-shared": ("hoffmann_ratestate", "steps", {"speeds": RATE_STATE_SPEEDS, "fixed": ("v_0", "D_c")},
                         "auto", ("D_c",)),
    "ostermeyer-equation-error": ("hoffmann_ostermeyer", "stop", OSTERMEYER, "equation-error", ()),
    "ostermeyer-output-error": ("hoffmann_ostermeyer", "stop", OSTERMEYER, "output-error", ()),
}
SLOW = {"ostermeyer-output-error"}
#: (force factor, speed factor): kN instead of N, km/h instead of m/s
UNITS = {"kN": (1e-3, 1.0), "km/h": (1.0, 3.6)}


def _converted(apps, force: float, speed: float):
    return [dataclasses.replace(a, normal_force=a.normal_force * force, velocity=a.velocity * speed) for a in apps]


def _quantity_factor(law, force: float, speed: float) -> float:
    """The matched quantity's unit factor: the law's ``[similarity]`` quantity at unit inputs."""
    from modelgen.data import scaling

    q = scaling.matched_quantity(law)
    return float(q({"F_n": np.array([force]), "v_r": np.array([speed])})[0] / q({"F_n": np.array([1.0]),
                                                                                   "v_r": np.array([1.0])})[0])


def _fits(case: str, unit: str | None):
    model, kind, settings, strategy, shared = CASES[case]
    apps, _ = law_procedure(model, kind, n_apps=3, seed=5, duration=10.0, **settings)
    law = load_model(model).law
    prepared = prepare(law)
    if shared:
        prepared = dataclasses.replace(prepared, shared=shared)
    factor = 1.0
    if unit is not None:
        force, speed = UNITS[unit]
        apps = _converted(apps, force, speed)
        factor = _quantity_factor(law, force, speed)
        exps = law.similarity["exponents"]
        # a [fit] fixed value is part of the law as the user states it: in the data's units
        stated = {p: law.defaults[p] * factor ** exps[p]["quantity"] for p in prepared.fixed}
        if stated:
            prepared = with_values(prepared, stated)
    return fit_procedure(apps, prepared, options={"strategy": strategy}), factor, law


@pytest.mark.parametrize("unit", list(UNITS))
@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in CASES])
def test_fits_transform_by_the_similarity_exponents(case, unit):
    base, _, law = _fits(case, None)
    other, c, _ = _fits(case, unit)
    exps = law.similarity["exponents"]
    names = [p.name for p in law.params]
    scale = np.array([c ** exps[p]["quantity"] for p in names])
    assert [f.status for f in other] == [f.status for f in base]
    assert sum(f.status == "ok" for f in base) >= 2            # the comparison is about fits
    for a, b in zip(base, other):
        if a.status != "ok":
            continue
        pa = np.array([a.params[p] for p in names])
        pb = np.array([b.params[p] for p in names])
        np.testing.assert_allclose(pb, pa * scale, rtol=1e-9)
        se_a, se_b = np.sqrt(np.diag(a.covariance)), np.sqrt(np.diag(b.covariance))
        np.testing.assert_allclose(se_b, se_a * scale, rtol=5e-9)
        for p in CASES[case][4]:
            assert b.diagnostics[f"se_shared_{p}"] == pytest.approx(a.diagnostics[f"se_shared_{p}"] * c ** exps[p][
                "quantity"], rel=5e-9)


def test_the_start_moves_with_the_data_and_the_bounds_do_not():
    """The Stribeck fit's start at the data's scale (mean |v_r|); its ``[fit] bounds`` are a
    physical statement and stay as written."""
    from modelgen.identify.data_scale import to_data
    from modelgen.identify.base import Signals

    apps, _ = law_procedure("hoffmann_stribeck", "stop", n_apps=1, seed=5, duration=10.0, speeds=(1.0, 3.0))
    law = prepare(load_model("hoffmann_stribeck").law)
    for speed in (1.0, 3.6):
        signals = Signals(_converted(apps, 1.0, speed)[0])
        mapped = to_data(law, signals)
        v = apps[0].velocity * speed
        q = float(np.mean(np.abs(v[np.isfinite(v)])))
        assert mapped.data_scale == pytest.approx(q, rel=1e-12)
        assert mapped.defaults["v_s"] == pytest.approx(0.5 * q, rel=1e-12)
        assert mapped.defaults["mu_s"] == 0.5 and mapped.defaults["mu_k"] == 0.38
        assert mapped.bounds["v_s"] == law.bounds["v_s"] == (1e-3, 100.0)   # physical: as written
    stated = with_values(law, {"v_s": 0.7})
    assert to_data(stated, signals).defaults["v_s"] == 0.7          # a stated start is the user's


@pytest.mark.slow
def test_stribeck_on_the_synthetic_procedure_in_km_per_h(tmp_path):
    """The measured case: 30 applications of ``modelgen data synth --seed 7``, the speed column
    converted to km/h; 2 of the 8 applications ``ok`` in m/s were non-identifiable in km/h."""
    import pandas as pd
    from click.testing import CliRunner

    from modelgen.cli import cli
    from modelgen.data import open_procedure

    path = tmp_path / "synth.parquet"
    result = CliRunner().invoke(cli, ["data", "synth", "--seed", "7", "--applications", "30", "--out", str(path)])
    assert result.exit_code == 0, result.output
    table = pd.read_parquet(path)
    table["velocity"] = table["velocity"] * 3.6
    table.to_parquet(tmp_path / "kmh.parquet")
    law = prepare(load_model("hoffmann_stribeck").law)
    fits = [fit_procedure(list(open_procedure(p).applications()), law) for p in (path, tmp_path / "kmh.parquet")]
    assert [f.status for f in fits[1]] == [f.status for f in fits[0]]
    assert sum(f.status == "ok" for f in fits[0]) == 8
    for a, b in zip(*fits):
        if a.status == "ok":
            assert b.params["v_s"] == pytest.approx(3.6 * a.params["v_s"], rel=1e-8)
            assert b.params["mu_s"] == pytest.approx(a.params["mu_s"], rel=1e-8)
