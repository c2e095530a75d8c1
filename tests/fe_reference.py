"""Independent references for the FE tests: scipy on the dense matrices, nothing of modelgen's solvers."""

import numpy as np
import scipy.linalg


def qz(M, D, K):
    """Every finite eigenvalue of λ²M + λD + K (QZ of the companion pencil)."""
    M, D, K = (np.asarray(X.todense()) for X in (M, D, K))
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    lam = scipy.linalg.eigvals(A, B)
    return lam[np.isfinite(lam)]
