"""The joint fit's covariance of a shared parameter against a known truth.

A linear joint problem with the structure of the shared-parameter fit
(:mod:`modelgen.identify.shared`): four applications, one shared slope and an offset and a
trend per application, each application's noise AR(1) (lag-1 correlation 0.4) at its own
level (0.5 to 1.7, 1.5x apart), the rows weighted by the level assumed known (as output
error weights each output by its measured noise). 160 noise realisations: the estimate's
z from :func:`shared_covariance` (per application the noise meat, local unknowns profiled
out) has SD 1 and covers 95 % (over 800 realisations SD 1.045 and 94.3 %: the VAR(1)
coefficient estimated from 300 residuals is biased low); the pooled white σ²(JᵀJ)⁻¹ is far
too small (SD(z) 1.58, the AR(1) noise's long-run variance).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from modelgen.identify.shared import shared_covariance

N_APPS, N, PHI, SLOPE = 4, 300, 0.4, 0.7


class _Application:
    """The two layouts shared_covariance reads from an estimator: one output per sample."""

    def _time_index(self, r):
        return np.arange(r.size)

    def _noise_layout(self, r):
        return {"outputs": 1, "valid": np.ones(r.size, dtype=bool)}


def _design():
    t = np.linspace(-1.0, 1.0, N)
    blocks = []
    for i in range(N_APPS):
        x = np.sin(np.pi * (i + 1) * t) + 0.3 * t
        blocks.append(np.column_stack([x, np.ones(N), t]))
    return t, blocks


def _joint(rng, t, blocks):
    """(error of the shared slope, its variance from shared_covariance, the pooled white one)."""
    k = 1 + 2 * N_APPS
    A = np.zeros((N * N_APPS, k))
    b = np.empty(N * N_APPS)
    for i, X in enumerate(blocks):
        sigma = 0.5 * 1.5 ** i
        e = sigma * lfilter([np.sqrt(1 - PHI ** 2)], [1.0, -PHI], rng.standard_normal(N + 50))[50:]
        rows = slice(i * N, (i + 1) * N)
        A[rows, 0] = X[:, 0] / sigma
        A[rows, 1 + 2 * i:3 + 2 * i] = X[:, 1:] / sigma
        b[rows] = (SLOPE * X[:, 0] + 0.2 * i + 0.1 * t + e) / sigma
    theta = np.linalg.solve(A.T @ A, A.T @ b)
    r = A @ theta - b
    parts = {i: (r[i * N:(i + 1) * N], np.column_stack([A[i * N:(i + 1) * N, 0],
                                                        A[i * N:(i + 1) * N, 1 + 2 * i:3 + 2 * i]]))
             for i in range(N_APPS)}
    cov = shared_covariance({i: _Application() for i in range(N_APPS)}, parts, [0])
    pooled = np.linalg.inv(A.T @ A)[0, 0] * (r @ r) / (r.size - k)
    return theta[0] - SLOPE, cov[0, 0], pooled


def test_the_shared_parameters_covariance_is_calibrated_under_correlated_heteroscedastic_noise():
    rng = np.random.default_rng(5)
    t, blocks = _design()
    out = np.array([_joint(rng, t, blocks) for _ in range(160)])
    z = out[:, 0] / np.sqrt(out[:, 1])
    assert 0.85 < np.std(z) < 1.2, np.std(z)
    assert 0.92 <= np.mean(np.abs(z) <= 1.96) <= 0.98
    white = out[:, 0] / np.sqrt(out[:, 2])
    assert np.std(white) > 1.35                        # the AR(1) noise's long-run variance
