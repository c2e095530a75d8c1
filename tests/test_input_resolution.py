"""Output error's check that the sampling resolves the inputs (:mod:`modelgen.identify.input_resolution`).

The peer's ageing spring-slider (rsfmodel, tests/data/rsfmodel/reference.json: a load-point
step 1 -> 10 at t = 10, the slider speed 1 -> 6.0 -> 29.1 -> 13.9 in 3 s, 41 samples of 1 s)
with its friction + noise 1e-4 was fitted ``ok`` with a and b 10-20 % off (z +10 to +13):
the slider speed linear between the samples is not the speed that drove the friction."""

import json
from pathlib import Path

import numpy as np
import pytest
from benchmark_module import benchmark
from scipy.interpolate import PchipInterpolator

from modelgen.identify import input_resolution

HERE = Path(__file__).parent / "data" / "rsfmodel"
PEER = json.loads((HERE / "reference.json").read_text())["cases"]["TestDeiterichOneStateVar"]
TRUTH = {"mu_0": 0.6, "a": 0.005, "b": 0.01, "D_c": 10.0}


def test_monotone_cubic_is_scipys_pchip():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.2, 1.5, 12))
    for y in (rng.standard_normal(12), np.cumsum(rng.uniform(0, 1, 12)), np.array(PEER["reference"]["v"][:12])):
        assert np.allclose(input_resolution.monotone_cubic(t, y), PchipInterpolator(t, y).derivative()(t),
                           rtol=1e-12, atol=1e-12)


def test_refined_inputs_line_cubic_and_ramp():
    """Nodes 0, 1, 2 s, a jump (two nodes at 2 s), then 3, 4 s; sample step 0.5 s."""
    steps = np.array([1.0, 1.0, 0.0, 1.0, 1.0])
    U = np.array([[1.0, 2.0, 4.0, 10.0, 10.0, 10.0]])
    sub, linear, cubic, ramp, node = input_resolution.refined_inputs(steps, U, m=4, dt=0.5)
    t = np.concatenate([[0.0], np.cumsum(sub)])
    assert np.array_equal(linear[:, node], U) and np.array_equal(cubic[:, node], U)
    before = t <= 2.0 + 1e-12
    before[node[3]:] = False
    assert np.allclose(linear[0, before], np.interp(t[before], [0, 1, 2], [1, 2, 4]))
    assert np.allclose(cubic[0, before], PchipInterpolator([0, 1, 2], [1, 2, 4])(t[before]))
    # the ramp: 4 at 1.75 s, 7 at the jump (both nodes), 10 at 2.25 s; the line elsewhere
    for time, value in ((1.75, 4.0), (2.0, 7.0), (2.25, 10.0), (1.5, 3.0), (3.5, 10.0)):
        at = np.flatnonzero(np.isclose(t, time))
        assert at.size and np.allclose(ramp[0, at], value), (time, ramp[0, at])
    assert linear[0, node[2]] == 4.0 and linear[0, node[3]] == 10.0     # the fit's step


def _peer_fits(seeds: int, api):
    t = np.arange(0.0, 40.5, 1.0)
    mu, v = np.array(PEER["reference"]["mu"]), np.array(PEER["reference"]["v"])
    rng = np.random.default_rng(0)
    return api([(t, mu + 1e-4 * rng.standard_normal(t.size), v) for _ in range(seeds)], "hoffmann_ratestate")


def _z(fit: dict) -> dict:
    return {p: (float(fit[p]) - value) / float(fit[f"se_{p}"]) for p, value in TRUTH.items()}


@pytest.mark.slow
def test_the_peers_one_second_record_is_not_ok(monkeypatch):
    """Before: 8/8 ``ok`` with z of a and b +7.7 to +16. The fitted law driven by the monotone
    cubic of the slider speed moves b by 3.1-5.4 standard errors: not resolved, NaN, the reason
    saying so. With the check off the same fits are ``ok`` many standard errors off."""
    bench = benchmark("peer_rsf")
    fits = _peer_fits(1, bench._fit_api)
    for fit in fits:
        assert fit["status"] == "non-identifiable", fit["status"]
        assert fit["reason"].startswith("inputs not resolved by the sampling: with the inputs' monotone cubic")
        assert "sample faster" in fit["reason"]
        assert all(np.isnan(float(fit[p])) for p in TRUTH)
    monkeypatch.setattr(input_resolution, "INPUT_SHIFT_SE", np.inf)
    for fit in _peer_fits(1, bench._fit_api):
        assert fit["status"] == "ok"
        assert max(abs(z) for z in _z(fit).values()) > 5.0


def test_the_shared_shift_is_the_shared_block_of_the_joint_gauss_newton_step():
    """shared_shift against the least squares of the assembled block-arrow Jacobian (the shared
    columns of every application side by side, each application's local columns its own)."""
    rng = np.random.default_rng(3)
    shared_idx, parts, changes, rows = [1, 3], {}, {}, []
    for i, m in enumerate((30, 25, 40)):
        J = rng.standard_normal((m, 5))
        parts[i] = (rng.standard_normal(m), J)
        changes[i] = {"cubic": rng.standard_normal(m)}
        rows.append(J)
    n_local = [J.shape[1] - len(shared_idx) for J in rows]
    big = np.zeros((sum(J.shape[0] for J in rows), len(shared_idx) + sum(n_local)))
    r0, c0 = 0, len(shared_idx)
    for J, nl in zip(rows, n_local):
        big[r0:r0 + J.shape[0], :len(shared_idx)] = J[:, shared_idx]
        big[r0:r0 + J.shape[0], c0:c0 + nl] = J[:, [c for c in range(5) if c not in shared_idx]]
        r0, c0 = r0 + J.shape[0], c0 + nl
    dr = np.concatenate([changes[i]["cubic"] for i in parts])
    expected = np.abs(np.linalg.lstsq(big, dr, rcond=None)[0][:len(shared_idx)])
    se = np.array([0.5, 2.0])
    got = input_resolution.shared_shift(parts, changes, shared_idx, se)["cubic"]
    assert np.allclose(got, expected / se, rtol=1e-10)


def _shared_ratestate():
    from modelgen import load_model
    from modelgen.identify.fit import prepare

    law = prepare(load_model("hoffmann_ratestate").law)
    return type(law)(**{**law.__dict__, "shared": ("D_c",)})


@pytest.mark.slow
def test_a_shared_estimate_from_the_peers_one_second_records_is_not_ok(monkeypatch):
    """Eight of the peer's 1 s records at noise 1e-3, D_c shared: each application's own check
    passes (shifts 0.40-0.85 of its standard errors) but their biases add in the joint fit
    while its standard error falls (D_c 10.18, se 0.30): the cubic moves the shared D_c by 1.30
    joint standard errors. Before: 8/8 ``ok`` with that D_c and no word."""
    from modelgen.data import Application
    from modelgen.identify import shared as shared_fit
    from modelgen.identify.fit import fit_procedure

    t = np.arange(0.0, 40.5, 1.0)
    mu, v = np.array(PEER["reference"]["mu"]), np.array(PEER["reference"]["v"])
    rng = np.random.default_rng(0)
    apps = [Application(id=i, time=t, mu=mu + 1e-3 * rng.standard_normal(t.size), temperature=np.full(t.size, 25.0),
                        normal_force=np.full(t.size, 200.0), velocity=v, rate_hz=1.0) for i in range(1, 9)]
    law = _shared_ratestate()
    fits = fit_procedure(apps, law)
    assert all(f.diagnostics["input_shift_se"] < 1.0 for f in fits)       # each alone passes
    for f in fits:
        assert f.status == "non-identifiable", f.status
        assert f.reason.startswith("joint fit of the shared parameters: inputs not resolved by the sampling: "
                                   "with the inputs' monotone cubic"), f.reason
        assert "shared D_c by 1.3" in f.reason and "sample faster" in f.reason
        assert 1.2 < f.diagnostics["input_shift_se_shared"] < 1.4
        assert all(np.isnan(f.params[p]) for p in TRUTH)
    monkeypatch.setattr(shared_fit, "_inputs_not_resolved", lambda *args: None)
    before = fit_procedure(apps, law)
    assert all(f.status == "ok" for f in before) and len({f.params["D_c"] for f in before}) == 1


@pytest.mark.slow
def test_dense_velocity_steps_keep_their_shared_estimate():
    """Rate-and-state velocity steps at the generator's 100 Hz (tests/test_shared_fit.py's
    procedure): the jumps' ramps move the shared D_c by far less than its joint standard error."""
    from lawdata import law_procedure

    from modelgen.identify.fit import fit_procedure

    apps, truth = law_procedure("hoffmann_ratestate", "steps", n_apps=4, seed=13, duration=10.0,
                                speeds=(0.3, 0.6, 1.0, 1.6, 2.5), fixed=("v_0", "D_c"))
    fits = fit_procedure(apps, _shared_ratestate())
    assert all(f.status == "ok" for f in fits)
    assert all(0.0 <= f.diagnostics["input_shift_se_shared"] < 0.1 for f in fits)
    assert abs(fits[0].params["D_c"] / truth["D_c"][0] - 1) < 0.05
