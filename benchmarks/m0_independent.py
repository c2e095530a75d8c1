"""M0 against an independent assembly: eigenvalues in the band at given (Omega, mu).

The independent side reads the eight M0 matrices straight with ``scipy.io.loadmat``,
assembles the convention of ``../shared/brake-fe/m0/README.md`` (the whole friction term
scaled by kappa = mu/mu_ref)::

    D = (D1 - DR) + kappa*DR*Omega_ref/Omega + DG*Omega/Omega_ref + D4/(2 pi f_ref)
    K = K1 + kappa*KR + KGeo*((Omega/Omega_ref)**2 - 1)

and solves the first-order pencil ``A z = lam B z`` (``A = [[0, I], [-K, -D]]``,
``B = diag(I, M)``, 2n = 9338) by its own shift-invert Arnoldi (``eigs`` on
``(A - sigma B)^-1 B``, applied through ``splu`` of ``P(sigma)`` with SuperLU's default
ordering) at shifts along the band, keeping only eigenvalues inside
discs that every shift proves (the farthest of the k returned). No modelgen code is used
on that side. The modelgen side is ``modelgen.fe.m0.write_model`` + ``load_model`` +
the sparse evaluator. Prints, per point, both eigenvalue lists and the largest relative
difference (relative to the largest modulus), and the number missing on either side.

    python benchmarks/m0_independent.py [--points 12.566:0.3,12.566:0.6] [--max-real 15:0.5,15:0.6,10:0.3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse as sp
import scipy.sparse.linalg as sla

REGION = (-50.0, 1000.0, 0.0, 40000.0)
MU_REF, OMEGA_REF, F_REF = 0.4, 1.0, 1600.0
FILES = {"M1": ("BMLL00.mat", "BMLL"), "D1": ("BDLL00.mat", "BDLL"), "DG": ("BYLL00.mat", "BYLL"),
         "DR": ("BDIWLL00.mat", "BDIWLL"), "D4": ("BHLL00.mat", "BHLL"), "K1": ("BKLL00.mat", "BKLL"),
         "KR": ("BKQLL00.mat", "BKQLL"), "KG": ("BWLL00.mat", "BWLL")}


def load(folder: Path) -> dict:
    return {name: sp.csc_matrix(scipy.io.loadmat(str(folder / file))[var], dtype=float)
            for name, (file, var) in FILES.items()}


def assemble(m: dict, omega: float, mu: float):
    kappa = mu / MU_REF
    D = (m["D1"] - m["DR"]) + kappa * (OMEGA_REF / omega) * m["DR"] + (omega / OMEGA_REF) * m["DG"] \
        + m["D4"] / (2 * np.pi * F_REF)
    K = m["K1"] + kappa * m["KR"] + ((omega / OMEGA_REF) ** 2 - 1) * m["KG"]
    return m["M1"], D, K


def band_eigenvalues(M, D, K, region=REGION, shifts=(7000, 20000, 33000), k=30):
    """Eigenvalues in the region from shift-invert on the first-order pencil; returns (values, proven).

    ``(A - sigma B)^-1 B w`` for ``A = [[0, I], [-K, -D]]``, ``B = diag(I, M)`` and
    ``w = (w1, w2)`` is ``(y1, w1 + sigma y1)`` with ``P(sigma) y1 = -(M w2 + (D + sigma M) w1)``,
    ``P(sigma) = sigma^2 M + sigma D + K``: one LU of the n x n matrix per shift (SuperLU's
    default COLAMD ordering)."""
    n = M.shape[0]
    found, discs = [], []
    rng = np.random.default_rng(1)
    for im in shifts:
        sigma = complex(0.5 * (region[0] + region[1]), im)
        lu = sla.splu((sigma ** 2 * M + sigma * D + K).tocsc().astype(complex))
        DsM = (D + sigma * M).tocsr()

        def apply(w, lu=lu, DsM=DsM, sigma=sigma):
            w1, w2 = w[:n], w[n:]
            y1 = -lu.solve(M @ w2 + DsM @ w1)
            return np.concatenate([y1, w1 + sigma * y1])

        op = sla.LinearOperator((2 * n, 2 * n), matvec=apply, dtype=complex)
        theta = sla.eigs(op, k=k, which="LM", tol=1e-13, v0=rng.standard_normal(2 * n) + 0j,
                         return_eigenvectors=False)
        lam = sigma + 1.0 / theta
        radius = np.abs(lam - sigma).max()
        discs.append((sigma, radius))
        found.append(lam[np.abs(lam - sigma) < radius * (1 - 1e-9)])
    lam = np.concatenate(found)
    inside = (lam.real > region[0]) & (lam.real < region[1]) & (lam.imag > region[2]) & (lam.imag < region[3])
    lam = lam[inside]
    merged = []
    for v in lam[np.argsort(-lam.real)]:
        if not any(abs(v - w) <= 1e-8 * abs(w) for w in merged):
            merged.append(v)
    # is the region's upper half covered by the proven discs? (a dense sample)
    re, im = np.meshgrid(np.linspace(region[0], region[1], 60), np.linspace(max(region[2], 0), region[3], 600))
    pts = re + 1j * im
    covered = np.zeros(pts.shape, dtype=bool)
    for sigma, radius in discs:
        covered |= np.abs(pts - sigma) < radius
    return np.array(sorted(merged, key=lambda v: -v.real)), bool(covered.all())


def match(a: np.ndarray, b: np.ndarray) -> tuple[float, int, int]:
    """(max relative distance of each of a to the nearest of b and back, missing in b, missing in a)."""
    scale = max(np.abs(a).max(initial=0), np.abs(b).max(initial=0), 1.0)
    if not a.size or not b.size:
        return (0.0 if a.size == b.size else np.inf), a.size, b.size
    d_ab = np.abs(a[:, None] - b[None, :]).min(axis=1) / scale
    d_ba = np.abs(b[:, None] - a[None, :]).min(axis=1) / scale
    return float(max(d_ab.max(), d_ba.max())), int(np.sum(d_ab > 1e-6)), int(np.sum(d_ba > 1e-6))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", default="12.566370614359172:0.3,12.566370614359172:0.6")
    parser.add_argument("--max-real", default="15:0.5,15:0.6,10:0.3")
    args = parser.parse_args(argv)
    import modelgen
    from modelgen.fe import m0

    folder = m0.locate()
    if folder is None:
        print("M0 matrices not found (set MODELGEN_M0_DIR)")
        return 1
    mats = load(folder)
    model = modelgen.load_model(m0.write_model(folder, Path(tempfile.mkdtemp())))
    ev = model.evaluator()
    for text in args.points.split(","):
        omega, mu = map(float, text.split(":"))
        t = time.perf_counter()
        mine, proven = band_eigenvalues(*assemble(mats, omega, mu))
        t_mine = time.perf_counter() - t
        theirs = ev.solve({"Omega": omega, "mu": mu})[0]
        err, miss_b, miss_a = match(mine, theirs.eigenvalues)
        print(f"Omega={omega:.6g} mu={mu:g}: independent {mine.size} eigenvalues (cover proven: {proven}, "
              f"{t_mine:.1f} s), modelgen {theirs.eigenvalues.size} (complete {theirs.complete}); max relative "
              f"difference {err:.2e}; missing in modelgen {miss_b}, missing in independent {miss_a}")
        for v in mine:
            print(f"    {v.real:+.6f} {v.imag:+.4f}i  ({abs(v.imag) / (2 * np.pi):.2f} Hz)")
        print(f"  max Re: independent {mine.real.max():.6f}, modelgen {theirs.eigenvalues.real.max():.6f}")
    for text in args.max_real.split(","):
        omega, mu = map(float, text.split(":"))
        res = ev.solve({"Omega": omega, "mu": mu})[0]
        top = res.eigenvalues[0]
        print(f"full max Re at (Omega, mu) = ({omega:g}, {mu:g}): {top.real:.4f} 1/s at {top.imag:.1f} rad/s "
              f"({top.imag / (2 * np.pi):.1f} Hz); {int(np.sum(res.eigenvalues.real > 0))} with Re > 0")
    return 0


if __name__ == "__main__":
    sys.exit(main())
