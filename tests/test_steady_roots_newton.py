"""Steady states of friction laws without a closed form (solved by Newton per parameter set):
the per-set solve across a flat tail. Law files written from docs/model-files.md; roots and
eigenvalues checked against independent scipy computations (brentq on the law's rate, the
Hoffmann brake linearised by hand)."""

from __future__ import annotations

import pytest

import modelgen


@pytest.mark.slow
def test_the_per_set_steady_state_is_found_across_a_flat_tail(tmp_path):
    """z' = -a (z + tanh(z)/2 - z2 v_r)/(1 + (z - z2 v_r)^4) loads at z2 = 5 (root 4.50012);
    at z2 = 20 and 50 every evaluator said 'steady state not found (Newton did not converge)':
    Newton's basin around the root is about 0.7 wide (the rate's slope vanishes where
    (1 + y^4) = 4 y^3 (y + tanh/2 ...)), beyond it the residual falls along the flat tail,
    and the continuation from the defaults fails on its first step. A set where both fail now
    follows the limited relaxation of the law states from the guess (mechanics held), then
    Newton: z = 19.5 and 49.5 (brentq) in every evaluator, and at z2 = 20 the brake's max Re
    of the hand linearisation."""
    from test_hostile_round9_models import _unmeasured_law
    from test_hostile_round10_models import TAIL_RATE, _tail_hoffmann

    _unmeasured_law(tmp_path, TAIL_RATE, z2=5.0)
    model = modelgen.load_model(tmp_path / "m.toml")
    assert model.symbolic.equilibrium is None
    sets = {"z2": [5.0, 20.0, 50.0]}
    truth = [_tail_hoffmann(z2) for z2 in sets["z2"]]
    for backend in ("reference", "numpy", "c"):
        ev = model.evaluator(backend)
        assert ev.validity(sets)[0].tolist() == [True, True, True], backend
        assert ev.equilibrium(sets)["z"] == pytest.approx([z for _, z in truth], rel=1e-12), backend
        assert ev.max_real(sets)[:2] == pytest.approx([e for e, _ in truth[:2]], rel=1e-7), backend
