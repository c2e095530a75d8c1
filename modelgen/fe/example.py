"""A small FE-like brake written as matrix model files: a pad on an elastic disc strip.

The structure (a few hundred DOF, lumped like a coarse FE mesh):

* **disc strip**: ``n_disc`` nodes along the sliding direction, each with a tangential
  (``u``) and a normal (``w``) displacement; neighbouring ``u`` and ``w`` are joined by
  springs, every node is supported by ground springs (free ends);
* **pad**: ``n_pad`` nodes above the middle of the strip, chained like the disc and held
  by the caliper (support springs to ground);
* **contact**: pad node j presses on disc node ``c_j`` through a normal contact spring
  ``k_c``; the normal force ``F_n = F_pre + n·x`` with ``n`` the row summing ``k_c (w_d - w_p)``
  over the contact pairs;
* **friction**: the friction force ``mu F_n`` acts along ``+u`` on the pad nodes and
  ``-u`` on the disc nodes under them, spread evenly by the vector ``t``. Its
  linearisation about steady sliding gives the circulatory stiffness
  ``mu*KR`` with ``KR = -t n`` (rank one, not symmetric: mode-coupling flutter above a
  critical ``mu``) and, for a dynamic law, the force column ``g = F_n t``;
* **speed**: a gyroscopic coupling ``Omega*DG`` (skew-symmetric, between ``u`` and ``w`` of
  each disc node) and a centrifugal softening ``Omega**2*KG`` (symmetric, negative
  semi-definite, on the disc's ``u``); sliding speed ``v_r = Omega*R`` with
  ``δv_r = s·ẋ``, ``s = -t``;
* **damping**: Rayleigh ``alpha_R*M + beta_R*K0``;
* ``kappa_R`` (default 1) scales the circulatory term, ``kappa_R*mu*KR``: a composed file's
  ``[defaults]`` or ``modelgen run --set kappa_R=...`` moves the flutter onset.

Known properties (checked by the tests): with ``mu = 0`` every eigenvalue has a negative
real part for every speed (M, K0 - Omega² KG positive definite, symmetric damping
positive definite, DG skew: the energy decays); above a critical ``mu`` a pair crosses
into ``Re > 0``.

:func:`write_example` writes the matrices (sparse ``.npz``, Matrix Market vectors) and
three TOML files: the mechanics, a Coulomb model and an Ostermeyer model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse as sp

from . import files


def matrices(n_disc: int = 100, n_pad: int = 10):
    """The example's matrices: dict name -> sparse (n, n) or dense vector (n,)."""
    if n_disc < 4 or not 1 <= n_pad <= n_disc - 2:
        raise ValueError("need n_disc >= 4 and 1 <= n_pad <= n_disc - 2")
    n = 2 * (n_disc + n_pad)
    u_d, w_d = 2 * np.arange(n_disc), 2 * np.arange(n_disc) + 1
    u_p, w_p = 2 * (n_disc + np.arange(n_pad)), 2 * (n_disc + np.arange(n_pad)) + 1
    contact = n_disc // 2 - n_pad // 2 + np.arange(n_pad)

    masses = np.concatenate([np.full(2 * n_disc, 0.05), np.full(2 * n_pad, 0.02)])
    rows, cols, vals = [], [], []

    def springs(i, j, k):
        """Springs of stiffness k (N/m) between DOFs i[a] and j[a] (arrays): k on both
        diagonals, -k off the diagonal (assembled by summing duplicates, vectorised)."""
        i, j = np.atleast_1d(i), np.atleast_1d(j)
        k = np.broadcast_to(np.asarray(k, dtype=float), i.shape)
        rows.extend((i, j, i, j))
        cols.extend((i, j, j, i))
        vals.extend((k, k, -k, -k))

    def ground(i, k):
        i = np.atleast_1d(i)
        rows.append(i)
        cols.append(i)
        vals.append(np.broadcast_to(np.asarray(k, dtype=float), i.shape))

    def chain(u, w, links, grounds):
        """A body of nodes in a row: springs N/m between neighbours (in-plane u, normal w)
        and springs N/m from every node to the ground."""
        springs(u[:-1], u[1:], links[0])
        springs(w[:-1], w[1:], links[1])
        ground(u, grounds[0])
        ground(w, grounds[1])

    chain(u_d, w_d, links=(4e6, 1e6), grounds=(1e5, 2e5))   # disc strip
    chain(u_p, w_p, links=(3e6, 1e6), grounds=(5e5, 2e6))   # pad
    k_contact = 1e6
    springs(w_p, w_d[contact], k_contact)
    normal = np.zeros(n)
    np.add.at(normal, w_d[contact], k_contact)  # pad pressed down onto the disc: F_n grows with w_d - w_p
    np.add.at(normal, w_p, -k_contact)
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    K.sum_duplicates()
    t = np.zeros(n)
    t[u_p] = 1.0 / n_pad
    t[u_d[contact]] = -1.0 / n_pad
    g = 2 * masses[u_d]
    G = sp.coo_matrix((np.concatenate([g, -g]), (np.concatenate([u_d, w_d]), np.concatenate([w_d, u_d]))),
                      shape=(n, n)).tocsr()
    KG = sp.diags(np.where(np.isin(np.arange(n), u_d), -0.5 * masses, 0.0))
    ti, nj = np.flatnonzero(t), np.flatnonzero(normal)  # KR = -t n: rank one, on those rows and columns
    KR = sp.csr_matrix((-np.outer(t[ti], normal[nj]).reshape(-1), (np.repeat(ti, nj.size), np.tile(nj, ti.size))),
                       shape=(n, n))
    return {"M": sp.diags(masses).tocsr(), "K0": K, "KR": KR,
            "DG": G.tocsr(), "KG": sp.csr_matrix(KG), "n": normal, "t": t}


def write_example(folder, n_disc: int = 100, n_pad: int = 10) -> dict[str, Path]:
    """Write the example into ``folder``; returns ``{"coulomb": path, "ostermeyer": path,
    "mechanics": path}`` of the model files."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    mats = matrices(n_disc, n_pad)
    scipy.io.savemat(folder / "structure.mat", {key: mats[key].tocsc() for key in ("M", "K0", "DG", "KG")})
    sp.save_npz(folder / "KR.npz", mats["KR"])
    for key in ("n", "t"):
        scipy.io.mmwrite(str(folder / f"{key}.mtx"), mats[key].reshape(1, -1) if key == "n" else
                         mats[key].reshape(-1, 1))
    n = mats["M"].shape[0]
    mechanics = folder / "pad_on_strip.toml"
    mechanics.write_text(files.render("pad_on_strip.toml.j2", n=n, n_disc=n_disc, n_pad=n_pad, im_hi=5000.0))
    out = {"mechanics": mechanics}
    # Ostermeyer's defaults are tuned to this contact (friction power r = F_n v_r = 1.8e4 W): steady
    # temperature T0 + epsilon*r = 200 C, coefficient gamma*T_p/(beta + r) = 0.4, coefficient time
    # constant 1/(alpha*(beta + r)) = 0.05 s, thermal time constant 0.5 s
    for law in ("coulomb", "ostermeyer"):
        path = folder / f"pad_on_strip_{law}.toml"
        path.write_text(files.render("pad_on_strip_model.toml.j2", law=law, path=f"{law}.toml",
                                     defaults=files.text(f"pad_on_strip_{law}_defaults.toml")))
        out[law] = path
    return out
