"""The compiled pentadiagonal kernels (csrc/mg_band.c: vectorised loops, the stored
reciprocals of the factor's diagonal, the one-right-hand-side sweeps in registers) give the
numbers of the band Cholesky written out operation by operation in Python, to the last bit:
the factor, the substitutions for one and several right-hand sides, the shared quadratic
factor, and the lagged-diffusivity steps of TV smoothing."""

import math

import numpy as np
import pytest

from modelgen.identify import tvr


def _cholesky_reference(ab: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A x = b`` (``ab`` (3, n) lower band form) by the band Cholesky sweep, row by row:
    ``s = a0 - p1 p1 - p2 p2``, ``d = sqrt(s)``, ``l1 = (a1 - q p1) / d``, ``l2 = a2 / d``;
    each substitution row ``(x_j - c1 x_j-1 - c2 x_j-2) * (1.0 / d_j)``."""
    a0, a1, a2 = (row.tolist() for row in ab)
    n = len(a0)
    d, l1, l2 = [0.0] * n, [0.0] * n, [0.0] * n
    for j in range(n):
        p1 = l1[j - 1] if j >= 1 else 0.0
        p2 = l2[j - 2] if j >= 2 else 0.0
        s = a0[j] - p1 * p1 - p2 * p2
        assert s > 0.0
        r = math.sqrt(s)
        d[j] = r
        q = l2[j - 1] if j >= 1 else 0.0
        l1[j] = (a1[j] - q * p1) / r if j + 1 < n else 0.0
        l2[j] = a2[j] / r if j + 2 < n else 0.0
    x = np.array(b, dtype=np.float64).reshape(n, -1)
    for j in range(n):
        v = x[j].copy()
        if j >= 1:
            v -= l1[j - 1] * x[j - 1]
        if j >= 2:
            v -= l2[j - 2] * x[j - 2]
        x[j] = v * (1.0 / d[j])
    for j in range(n - 1, -1, -1):
        v = x[j].copy()
        if j + 1 < n:
            v -= l1[j] * x[j + 1]
        if j + 2 < n:
            v -= l2[j] * x[j + 2]
        x[j] = v * (1.0 / d[j])
    return x.reshape(np.shape(b))


def _system(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return tvr._system(rng.uniform(0.05, 3.0, n - 2), n, 40.0, rng.uniform(0.0, 1.0, n))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 17, 641])
def test_compiled_solve_is_the_cholesky_sweep_to_the_last_bit(n):
    assert tvr._pentadiagonal() is not None        # the test machine has a C compiler
    ab = _system(n, n) if n >= 3 else np.array([[2.0, 3.0], [0.5, 0.0], [0.0, 0.0]])
    rng = np.random.default_rng(n)
    for b in (rng.normal(size=n), rng.normal(size=(n, 1)), rng.normal(size=(n, 6))):
        got = tvr.solve_banded(ab, b)
        assert got.shape == b.shape
        assert got.tobytes() == _cholesky_reference(ab, b).tobytes()


def test_shared_quadratic_factor_substitutes_to_the_last_bit():
    n = 733
    ab = tvr._quadratic_system(n, 0.37 ** 4 / 0.01 ** 4, None)
    assert id(ab) in tvr._FACTORS                   # the stored factor is used, not a fresh one
    rng = np.random.default_rng(3)
    for b in (rng.normal(size=n), rng.normal(size=(n, 4))):
        assert tvr.solve_banded(ab, b).tobytes() == _cholesky_reference(ab, b).tobytes()


def test_compiled_steps_are_the_python_steps_to_the_last_bit(monkeypatch):
    rng = np.random.default_rng(5)
    jobs = []
    for k, n in enumerate([5, 64, 301, 302, 517]):
        t = np.arange(n) * 0.01
        f = np.sin(3.0 * t) + 0.2 * (t > t[n // 2]) + 0.03 * rng.standard_normal(n)
        w = None if k % 2 else (rng.random(n) > 0.1).astype(float)
        if w is not None:
            w[:3] = 1.0
        jobs.append((f, 0.01, [1e-3, 0.05][k % 2], {"weights": w, "return_info": True}))
    compiled = tvr.smooth_many(jobs)
    library = {k: v for k, v in tvr._band_library().items() if k != "mg_tvr_steps"}
    monkeypatch.setattr(tvr, "_band_library", lambda: library)
    monkeypatch.setattr(tvr, "solve_banded", _cholesky_reference)
    python = tvr.smooth_many(jobs)
    assert sum(p[2].iterations for p in python) > 10
    for c, p in zip(compiled, python):
        assert c[0].tobytes() == p[0].tobytes() and c[1].tobytes() == p[1].tobytes() and c[2] == p[2]
