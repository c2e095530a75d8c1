"""FE matrices as other tools write them: a symmetric matrix stored as one triangle (sparse
exports, Harwell-Boeing and Matrix Market files store the upper or the lower one). Every
number is checked against scipy's QZ of the companion pencil written here."""

import json

import numpy as np
import scipy.sparse as sp

from fe_reference import qz

from modelgen.cli import main


def ring(N=8, k=1e6, kg=2e5, kn=3e5, m=0.05, mp=0.2, beta=1e-6):
    """A cyclic ring of N nodes (tangential u and normal w per node, exact doublets) with a pad
    pressed on node 0 by a contact spring kn, a diagonal spring kn coupling u0 and w0, and the
    friction force mu*kn*(w0 - w_pad) on u0 (K carries it on the left: + mu*E)."""
    L = sp.diags([2 * np.ones(N), -np.ones(N - 1), -np.ones(N - 1)], [0, 1, -1], format="lil")
    L[0, N - 1] = L[N - 1, 0] = -1
    K = sp.block_diag([k * L + kg * sp.eye(N), k * L + kg * sp.eye(N), sp.csr_matrix((1, 1))]).tolil()
    w0, pad = N, 2 * N
    for i, j, v in [(w0, w0, kn), (pad, pad, kn + kg), (w0, pad, -kn), (pad, w0, -kn),
                    (0, 0, kn), (w0, w0, kn), (0, w0, -kn), (w0, 0, -kn)]:
        K[i, j] += v
    K = K.tocsr()
    M = sp.diags(np.r_[m * np.ones(2 * N), mp], format="csr")
    E = sp.csr_matrix(([kn, -kn], ([0, 0], [w0, pad])), shape=K.shape)
    return M, beta * K, K, E


def write_ring(folder, M, D, K, E, symmetry=""):
    for name, A in {"M": M, "D": D, "K": K, "E": E}.items():
        sp.save_npz(str(folder / f"{name}.npz"), sp.csr_matrix(A))
    (folder / "ring_mechanics.toml").write_text(f"""[mechanics]
name = "ring"
title = "pad on a cyclic ring"
kind = "matrices"

[parameters]
R = {{ default = 1.0, unit = "m", description = "radius (unused)" }}

[friction]
coefficient = "mu"

[matrices]
M0 = "M.npz"
D0 = "D.npz"
K0 = "K.npz"
E = "E.npz"
{symmetry}
[assembly]
M = "M0"
D = "D0"
K = "K0 + mu*E"

[analysis]
region = [-1000.0, 1000.0, 0.0, 30000.0]
""")
    (folder / "ring_coulomb.toml").write_text('[model]\nname = "ring_coulomb"\nmechanics = "ring_mechanics.toml"\n'
                                              'friction = "coulomb.toml"\n')
    return folder / "ring_coulomb.toml"


def cea_json(path, capsys, *args):
    code = main(["cea", str(path), "--format", "json", *args])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if out.out.strip() else None), out.err


def test_a_symmetric_matrix_stored_as_one_triangle_is_refused_or_mirrored_never_read_as_written(tmp_path, capsys):
    M, D, K, E = ring()
    truth = qz(M, D, K + 1.2 * E)
    truth = truth[truth.imag >= 0]
    assert truth.real.max() > 40  # flutter at mu = 1.2 (the whole-matrix brake)
    triangular = qz(sp.triu(M), sp.triu(D), sp.triu(K) + 1.2 * E)
    assert triangular.real.max() < 0  # read as written, the upper triangle is a 'stable' brake
    # undeclared: refused in one line naming the file's key, the matrix and the triangle
    model = write_ring(tmp_path, M, sp.triu(D), sp.triu(K), E)
    code, _, err = cea_json(model, capsys, "--set", "mu=1.2")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "key 'matrices.D0'" in err and "'D.npz'" in err and "upper triangle" in err and "[symmetry] triangle" in err
    # declared one triangle: mirrored, the whole matrix's eigenvalues
    (tmp_path / "tri").mkdir()
    model = write_ring(tmp_path / "tri", M, sp.triu(D), sp.tril(K), E,
                       '\n[symmetry]\ntriangle = ["D0", "K0"]\nsymmetric = ["D0", "K0"]\n')
    code, result, _ = cea_json(model, capsys, "--set", "mu=1.2")
    lam = np.array([e["re"] + 1j * e["im"] for e in result["eigenvalues"]])
    assert code == 0 and result["verdict"] == "flutter" and lam.size == truth.size
    assert max(np.abs(lam - t).min() / abs(t) for t in truth) < 1e-9
    # triangular as written: taken as written
    (tmp_path / "as_written").mkdir()
    model = write_ring(tmp_path / "as_written", M, sp.triu(D), sp.triu(K), E,
                       '\n[symmetry]\ntriangular = ["D0", "K0"]\n')
    code, result, _ = cea_json(model, capsys, "--set", "mu=1.2")
    lam = np.array([e["re"] + 1j * e["im"] for e in result["eigenvalues"]])
    assert code == 0 and abs(lam.real.max() - triangular.real.max()) < 1e-9
    # a file said to hold one triangle that holds both is refused
    (tmp_path / "both").mkdir()
    model = write_ring(tmp_path / "both", M, D, K, E, '\n[symmetry]\ntriangle = ["K0"]\n')
    code, _, err = cea_json(model, capsys)
    assert code == 2 and "key 'matrices.K0'" in err and "both" in err and len(err.strip().splitlines()) == 1


def test_conflicting_triangle_declarations_are_one_line(tmp_path, capsys):
    M, D, K, E = ring()
    model = write_ring(tmp_path, M, D, K, E, '\n[symmetry]\ntriangle = ["K0"]\ntriangular = ["K0"]\n')
    code, _, err = cea_json(model, capsys)
    assert code == 2 and "'K0' is declared both" in err
