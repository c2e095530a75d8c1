"""A peer's test suite in ours: rsfmodel's reference arrays through law files and ``simulate``.

rsfmodel (J. R. Leeman, MIT licence; tests/data/rsfmodel/LICENSE.rsfmodel.md) integrates a
spring-slider with rate-and-state friction (odeint, rtol = atol = 1e-12) and publishes its
results to 8 decimals. Here the spring-slider is a law file written from
docs/model-files.md (tests/data/rsfmodel/spring_*.toml), simulated with its load-point
velocity held between samples (``zoh``: rsfmodel uses the last velocity at or before t)
from the steady state at the first input; only the reference arrays are copied (JSON).
"""

import json
from pathlib import Path

import numpy as np
import pytest

import modelgen

HERE = Path(__file__).parent / "data" / "rsfmodel"
REFERENCE = json.loads((HERE / "reference.json").read_text())
CASES = REFERENCE["cases"]


def _inputs(case):
    t = np.array(case["reference"]["time"])
    return {"time": t, "v_lp": np.where(t < 10.0, 1.0, 10.0)}


def _simulate(case, hold="zoh"):
    initial = {"x_lp": 0.0} if "x_lp" in case["reference"] and case["law"] == "spring_dieterich.toml" else None
    return modelgen.simulate_law(HERE / case["law"], _inputs(case), params=case["parameters"], input_hold=hold,
                                 initial_state=initial, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", list(CASES))
def test_reference_arrays_reproduced(name):
    case = CASES[name]
    out = _simulate(case)
    compared = [k for k in case["reference"] if k in out]
    assert {"mu", "v"} <= set(compared) and any(k.startswith("theta") for k in compared)
    for key in compared:
        ref = np.array(case["reference"][key])
        # the arrays are printed to 8 decimals: 5e-9 of rounding; the criterion is 1e-7
        assert np.max(np.abs(out[key] - ref)) <= 1e-7, (name, key, np.max(np.abs(out[key] - ref)))
    # the start is rsfmodel's: the steady state at the first input, found without being given
    assert all(m != "given" for s, m in out.attrs["start_method"].items() if s != "x_lp")


def test_the_convention_matters():
    """With linear interpolation the step at t = 10 s becomes a ramp from t = 9 s: the arrays
    then differ by far more than their precision (measured 4e-3 ... 2e-2 in mu over the cases)."""
    case = CASES["TestDeiterichOneStateVar"]
    out = _simulate(case, hold="linear")
    assert np.max(np.abs(out["mu"] - np.array(case["reference"]["mu"]))) > 1e-3
    # the displacement of the load point is the ZOH sum in rsfmodel, the trapezoid under linear
    assert out["x_lp"][10] == pytest.approx(14.5, abs=1e-9)


def test_generator_finds_every_start_state(tmp_path):
    """``data synth --law`` with a spring-slider law (mapped to the rig's velocity) starts at
    the steady state of the first input: theta_i = D_c_i / v (times 2 for Perrin-Rice-Zheng).
    The previous relaxation alone found none for this law (nor for the nagata, perrin and
    ruina2 laws, measured once by hand)."""
    from modelgen.data import synth

    for source in (HERE / "spring_perrin2.toml",):
        text = source.read_text().replace('[states.x_lp]\nunit = "um"\ndescription = "load-point displacement"\n'
                                          'rate = "v_lp"\n', "")
        law = tmp_path / source.name
        law.write_text(text + '\n[measured]\nv_lp = "velocity"\ncoefficient = "mu"\n')
        proc = synth.generate(1, duration=5.0, law=law, schedule="velocity_steps")
        v0 = proc.truth["velocity"][0, 0]
        factor = 2.0 if "perrin" in source.name else 1.0
        for name in [k for k in proc.truth if k.startswith("state_theta")]:
            d_c = proc.params["D_c" + name[len("state_theta"):]][0]
            assert proc.truth[name][0, 0] == pytest.approx(factor * d_c / v0, rel=1e-9), (source.name, name)
