"""The library's slopes for the score covariance: differencing only the terms that contain a
variable gives the full central difference to the last bit."""

import numpy as np

from modelgen import load_model
from modelgen.identify import noise
from modelgen.identify.fit import prepare


def test_slopes_of_the_used_terms_equal_the_full_difference():
    lib = prepare(load_model("hoffmann_ostermeyer").symbolic.friction_law).library
    rng = np.random.default_rng(3)
    values = {name: rng.uniform(0.2, 3.0, 400) * (100.0 if k else 1.0) for k, name in enumerate(lib.variables)}
    smoothers = {name: None for name in lib.variables}
    levels = {name: 0.01 for name in lib.variables}
    fast = noise.library_slopes(lib, values, smoothers, levels)
    assert noise._bounded(lib, values)
    for name in lib.variables:
        x = values[name]
        h = 1e-6 * max(float(np.max(np.abs(x))), 1e-300)
        plus, minus = dict(values), dict(values)
        plus[name], minus[name] = x + h, x - h
        for j in range(len(lib.states)):
            full = (lib.evaluate(plus, j) - lib.evaluate(minus, j)) / (2.0 * h)
            assert np.array_equal(fast[name, j], full)
            assert np.signbit(fast[name, j]).tolist() == np.signbit(full).tolist()
    assert any(np.any(fast[k] == 0.0) and np.any(fast[k] != 0.0) for k in fast)   # some terms skipped
    values[lib.variables[0]] = values[lib.variables[0]] * 1e70            # could overflow: the full difference
    assert not noise._bounded(lib, values)
