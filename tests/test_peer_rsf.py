"""``benchmarks/peer_rsf.py``: rate-and-state against a peer's published arrays (rsfmodel).

The peer's arrays used here are those already held as data in tests/data/rsfmodel/
(reference.json, rsfmodel's test suite at commit d04d546, J. R. Leeman, MIT licence:
LICENSE.rsfmodel.md). The benchmark's own scipy spring-slider (Radau, rtol 1e-12) is checked
against them and against ``modelgen.simulate_law``; a fit of the shipped rate-and-state law
on the scipy reference must find the peer's parameters within its standard errors.
"""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from benchmark_module import benchmark

HERE = Path(__file__).parent / "data" / "rsfmodel"
REFERENCE = json.loads((HERE / "reference.json").read_text())["cases"]


def _case(name):
    """The benchmark's case layout from reference.json's parameters (one or two states)."""
    p = REFERENCE[name]["parameters"]
    cls = "DieterichState" if "Deiterich" in name else "RuinaState"
    if "b" in p:
        states = [{"class": cls, "b": p["b"], "Dc": p["D_c"]}]
    else:
        states = [{"class": cls, "b": p["b1"], "Dc": p["D_c1"]}, {"class": cls, "b": p["b2"], "Dc": p["D_c2"]}]
    return {"model": {"mu0": p["mu0"], "a": p["a"], "k": p["k"], "vref": p["v_ref"]}, "states": states}


@pytest.mark.parametrize("name", ["TestDeiterichOneStateVar", "TestRuinaOneStateVar", "TestDeiterichTwoStateVar",
                                  "TestRuinaTwoStateVar"])
def test_own_reference_matches_the_peer_and_modelgen(name):
    bench = benchmark("peer_rsf")
    case = _case(name)
    t = np.arange(0.0, 40.5, 1.0)
    own = bench.reference(case, t)
    peer_mu = np.array(REFERENCE[name]["reference"]["mu"])
    # the peer prints 8 decimals (5e-9) after odeint at 1e-12: measured 4.65e-9 ... 4.95e-9
    assert np.max(np.abs(own["mu"] - peer_mu)) < 6e-9
    # modelgen's simulate and the scipy solve agree far below the peer's rounding (measured <= 3.4e-12)
    mg = bench.modelgen_trace(case, t)
    assert np.max(np.abs(mg["mu"] - own["mu"])) < 5e-11
    if name != "TestRuinaOneStateVar":
        return
    # a wrong evolution law would be far off: the ageing solve against the slip case's array
    other = dict(case, states=[dict(s, **{"class": "DieterichState"}) for s in case["states"]])
    assert np.max(np.abs(bench.reference(other, t)["mu"] - peer_mu)) > 1e-3


def test_reader_takes_settings_and_arrays_from_the_peer_layout(tmp_path):
    """The parser reads a file of the peer's layout (written here, numbers invented)."""
    src = textwrap.dedent('''
        class TestX(object):
            def setup(self):
                self.model = rsf.Model()
                self.model.mu0 = 0.5
                self.model.a = 0.002
                self.model.k = 1e-2
                self.model.vref = 1.
                state1 = staterelations.RuinaState()
                state1.b = 0.003
                state1.Dc = 7.
                self.model.state_relations = [state1]

            def test_friction(self):
                truth = np.array([0.5, 0.51])
                np.testing.assert_almost_equal(self.model.results.friction, truth, 8)

            def test_state1(self):
                truth = np.array([7., 6.])
                np.testing.assert_almost_equal(self.model.results.states[:, 0], truth, 8)
        ''')
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "rsf_tests.py").write_text(src)
    cases = benchmark("peer_rsf").read_peer(tmp_path)
    case = cases["TestX"]
    assert case["model"] == {"mu0": 0.5, "a": 0.002, "k": 1e-2, "vref": 1.0}
    assert case["states"] == [{"class": "RuinaState", "b": 0.003, "Dc": 7.0}]
    assert case["truth"]["friction:test_friction"].tolist() == [0.5, 0.51]
    assert case["truth"]["states:test_state1"].tolist() == [7.0, 6.0]


def test_fit_finds_the_peers_parameters_within_its_standard_errors(tmp_path):
    """Ageing case of the peer (mu0 0.6, a 0.005, b 0.01, Dc 10, k 1e-3) from the scipy
    reference at 0.02 s with noise 1e-4: the shipped law's fit is within 3 standard errors
    and 1 % of every true value (measured over 8 seeds: |z| <= 2.4, errors <= 0.15 %)."""
    bench = benchmark("peer_rsf")
    case = _case("TestDeiterichOneStateVar")
    t = np.round(np.arange(0.0, 40.0 + 1e-9, 0.02), 6)
    ref = bench.reference(case, t)
    rng = np.random.default_rng(3)
    bench._write(tmp_path / "d.csv", [(t, ref["mu"] + 1e-4 * rng.standard_normal(t.size), ref["v"])])
    fit = bench._fit(tmp_path / "d.csv", tmp_path / "fit", "hoffmann_ratestate")[0]
    assert fit["status"] == "ok"
    truth = {"mu_0": 0.6, "a": 0.005, "b": 0.01, "D_c": 10.0}
    for p, value in truth.items():
        est, se = float(fit[p]), float(fit[f"se_{p}"])
        assert abs(est - value) <= 3 * se, (p, est, se)
        assert abs(est / value - 1) < 0.01, (p, est)
