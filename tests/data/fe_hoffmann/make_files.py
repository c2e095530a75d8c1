"""Writes the matrix files of the Hoffmann minimal model in matrix form (run from this folder).

The model's parameters stay symbolic in the assembly (hoffmann_matrices.toml), so the
matrices are unit patterns: identity, E11, E22, E12, the 45-degree spring pattern and the
contact vectors. Several formats on purpose (.mtx, .npz archive, .mat, .npy, sparse .npz).
"""

import numpy as np
import scipy.io
import scipy.sparse as sp

scipy.io.mmwrite("mass.mtx", sp.identity(2, format="coo"))
np.savez("units.npz", E11=np.array([[1.0, 0.0], [0.0, 0.0]]), E22=np.array([[0.0, 0.0], [0.0, 1.0]]),
         E12=np.array([[0.0, 1.0], [0.0, 0.0]]))
scipy.io.savemat("spring45.mat", {"Kk": sp.csc_matrix(np.array([[0.5, -0.5], [-0.5, 0.5]]))})
np.save("e1.npy", np.array([[1.0, 0.0]]))
sp.save_npz("e2.npz", sp.csr_matrix(np.array([[0.0, 1.0]])))
scipy.io.mmwrite("t1.mtx", np.array([[1.0], [0.0]]))
