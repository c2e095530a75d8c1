"""Evaluators over generated code: ``make_evaluator(model, backend)``.

The generated files come from ``paths.generated_dir()/<model>`` when the model is a
shipped one and their header hash matches the current inputs; otherwise they are
(re)generated into ``cache_dir()/generated/<model>-<hash>`` (user models always go to
the cache). The C backend compiles the generated source with the eigen kernel; with
``backend="auto"`` a failed build warns once and falls back to NumPy.

Parameters are a mapping name -> scalar or 1-D array (see
:func:`modelgen.parameters.broadcast`). Shapes: N parameter sets, ``n`` MAD
coordinates, ``n_finite`` finite eigenvalues, ``n_states`` first-order states.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import sys
import warnings
from pathlib import Path

import numpy as np

from .. import paths
from ..errors import BuildError, UserError
from ..parameters import broadcast
from . import numeric, render

#: NumPy backend works on chunks of this many sets (bounds temporaries for 10^6 sets)
CHUNK = 1 << 16
BACKENDS = ("auto", "c", "numpy")
_warned: set[str] = set()


def is_shipped(model) -> bool:
    """True for a model whose files live in the package's ``models`` folder."""
    return Path(model.spec.files[0]).resolve().parent == paths.models_dir().resolve()


def cache_folder(model) -> Path:
    """Where generated code of ``model`` goes in the cache (keyed by the inputs hash)."""
    digest = render.input_hash(model.spec.files)
    return paths.cache_dir() / "generated" / f"{render.c_identifier(model.name)}-{digest[:16]}"


def generated_location(model) -> Path:
    """Folder with up-to-date generated files for ``model`` (generating into the cache if needed)."""
    shipped = paths.generated_dir() / model.name
    if is_shipped(model) and not render.stale_files(model.name, model.spec.files, shipped):
        return shipped
    target = cache_folder(model)
    if render.stale_files(model.name, model.spec.files, target):
        from . import generate_model

        generate_model(model, target)
    return target


def _load_module(folder: Path, name: str):
    path = folder / render.output_names(name)["numpy/model.py.j2"]
    key = hashlib.sha256(f"{path.resolve()}:{render.header_hash(path)}".encode()).hexdigest()[:16]
    module_name = f"modelgen_generated.{render.c_identifier(name)}_{key}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[module_name] = module
    return module


_P = ctypes.c_void_p
_L = ctypes.c_long
_SIGNATURES = {
    "validity": [_P, _P, _L], "equilibrium": [_P, _P, _L], "matrices": [_P, _P, _L],
    "state_matrix": [_P, _P, _L], "char_poly": [_P, _P, _L], "eigenvalues": [_P, _P, _P, _L],
    "max_real": [_P, _P, _L], "is_stable": [_P, _P, _L], "rhs": [_P, _P, _P, _L],
    "jacobian": [_P, _P, _P, _L], "law_simulate": [_P, _P, _P, _L, ctypes.c_double, _P, _L],
    "set_threads": [ctypes.c_int],
}


class CLibrary:
    """The compiled model library with its entry points declared (raw-pointer ctypes calls)."""

    def __init__(self, folder: Path, name: str):
        from . import build

        ident = render.c_identifier(name)
        csrc = paths.csrc_dir()
        self.path = build.build(ident, [folder / f"{name}.c", csrc / "mg_eig.c"], [folder, csrc])
        lib = build.load(self.path)
        self.fn = {key: build.declare(lib, f"{ident}_{key}", argtypes) for key, argtypes in _SIGNATURES.items()}
        self.lib = lib


def _ptr(array: np.ndarray) -> int:
    return array.ctypes.data


class Evaluator:
    """Generated evaluator of one model; ``backend`` is "c" or "numpy" (see module docs)."""

    def __init__(self, model, folder: Path, backend: str, library: CLibrary | None):
        self.model = model
        self.backend = backend
        self.folder = folder
        self.module = _load_module(folder, model.name)
        self.library = library
        m = self.module
        self.parameter_names = tuple(m.PARAMETERS)
        defaults = getattr(model, "parameters", None) or dict(zip(m.PARAMETERS, m.DEFAULTS))
        self.defaults = {name: float(defaults[name]) for name in self.parameter_names}
        self.mad_names = tuple(m.MAD_COORDS)
        self.state_names = tuple(m.STATES)
        self.n_finite = int(m.N_FINITE)
        self.reasons = tuple(m.REASONS)

    def __repr__(self):
        return f"<modelgen evaluator {self.model.name!r} backend={self.backend!r}>"

    def set_threads(self, n_threads: int) -> None:
        """Threads for the C batch loops (0: the OpenMP default, ``OMP_NUM_THREADS``).

        Results do not depend on it: each set is computed by one thread. No-op for NumPy.
        """
        if self.library:
            self.library.fn["set_threads"](int(n_threads))

    # ------------------------------------------------------------------ helpers
    def _p(self, params) -> np.ndarray:
        return broadcast(self.parameter_names, self.defaults, params)

    def _numpy_chunks(self, p: np.ndarray, fn, out_shape, dtype=np.float64, axis=0):
        """Run ``fn(p_chunk) -> array`` over chunks of sets, concatenated along ``axis``."""
        n = p.shape[1]
        out = np.empty(out_shape, dtype=dtype)
        for start in range(0, n, CHUNK):
            stop = min(start + CHUNK, n)
            block = fn(np.ascontiguousarray(p[:, start:stop]))
            index = [slice(None)] * out.ndim
            index[axis] = slice(start, stop)
            out[tuple(index)] = block
        return out

    def _codes(self, p: np.ndarray) -> np.ndarray:
        n = p.shape[1]
        if self.library:
            code = np.empty(n, dtype=np.intc)
            self.library.fn["validity"](_ptr(p), _ptr(code), n)
            return code
        return self._numpy_chunks(p, lambda q: self.module.point(q)[1], (n,), dtype=np.int32)

    # ------------------------------------------------------------------ API
    def validity(self, params):
        """``(valid bool (N,), reason str array (N,))``, reason "" where valid."""
        code = self._codes(self._p(params))
        table = np.array(("",) + self.reasons, dtype=object)
        return code == 0, table[code].astype(str)

    def equilibrium(self, params) -> dict:
        """Steady state: MAD coordinate name -> (N,) array (NaN for invalid sets)."""
        p = self._p(params)
        n, nm = p.shape[1], len(self.mad_names)
        if self.library:
            out = np.empty((nm, n))
            self.library.fn["equilibrium"](_ptr(p), _ptr(out), n)
        else:
            def block(q):
                o = np.empty((nm, q.shape[1]))
                self.module.equilibrium(q, o)
                return o
            out = self._numpy_chunks(p, block, (nm, n), axis=1)
        return dict(zip(self.mad_names, out))

    def _set_major(self, key: str, params, shape: tuple) -> np.ndarray:
        p = self._p(params)
        n = p.shape[1]
        if self.library:
            out = np.empty((n, *shape))
            self.library.fn[key](_ptr(p), _ptr(out), n)
            return out

        def block(q):
            o = np.empty((q.shape[1], *shape))
            getattr(self.module, key)(q, o)
            return o
        return self._numpy_chunks(p, block, (n, *shape))

    def matrices(self, params):
        """MAD matrices ``(M, D, K)`` of eq. (1), each (N, n, n)."""
        nm = len(self.mad_names)
        out = self._set_major("matrices", params, (3, nm, nm))
        return out[:, 0], out[:, 1], out[:, 2]

    def state_matrix(self, params) -> np.ndarray:
        """First-order state matrix at the steady state, (N, n_finite, n_finite)."""
        return self._set_major("state_matrix", params, (self.n_finite, self.n_finite))

    def char_poly(self, params) -> np.ndarray:
        """Monic characteristic-polynomial coefficients ``det(λI - A)``, (N, n_finite + 1), descending."""
        return self._set_major("char_poly", params, (self.n_finite + 1,))

    def eigenvalues(self, params) -> np.ndarray:
        """Finite eigenvalues, complex (N, n_finite), sorted by descending real part."""
        p = self._p(params)
        n, nf = p.shape[1], self.n_finite
        if self.library:
            wr, wi = np.empty((n, nf)), np.empty((n, nf))
            self.library.fn["eigenvalues"](_ptr(p), _ptr(wr), _ptr(wi), n)
            return wr + 1j * wi
        return self._numpy_chunks(p, self._numpy_eigenvalues, (n, nf), dtype=np.complex128)

    def _numpy_eigenvalues(self, q: np.ndarray) -> np.ndarray:
        a = np.empty((q.shape[1], self.n_finite, self.n_finite))
        code = self.module.state_matrix(q, a)
        lam = np.full((q.shape[1], self.n_finite), np.nan + 0j)
        good = code == 0
        if good.any():
            lam[good] = numeric.sort_descending(np.linalg.eigvals(a[good]))
        return lam

    def max_real(self, params) -> np.ndarray:
        """Largest real part of the finite eigenvalues, (N,) (NaN for invalid sets)."""
        p = self._p(params)
        n = p.shape[1]
        if self.library:
            out = np.empty(n)
            self.library.fn["max_real"](_ptr(p), _ptr(out), n)
            return out
        return self._numpy_chunks(p, lambda q: self._numpy_eigenvalues(q)[:, 0].real, (n,))

    def is_stable(self, params) -> np.ndarray:
        """Sign-only stability (Routh-Hurwitz on the characteristic polynomial), bool (N,).

        Invalid sets are reported as not stable (see :meth:`validity` for the reason).
        """
        p = self._p(params)
        n = p.shape[1]
        if self.library:
            out = np.empty(n, dtype=np.int8)
            self.library.fn["is_stable"](_ptr(p), _ptr(out), n)
            return out == 1

        def block(q):
            c = np.empty((q.shape[1], self.n_finite + 1))
            self.module.char_poly(q, c)
            return numeric.hurwitz_stable(c)
        return self._numpy_chunks(p, block, (n,), dtype=bool)

    def modes(self, params):
        """``(freq_hz, damping_ratio)`` per eigenvalue, each (N, n_finite), eigenvalue order."""
        return numeric.modes(self.eigenvalues(params))

    def _states(self, states, p):
        y = np.asarray(states, dtype=np.float64)
        one = y.ndim == 1
        y = y.reshape(len(self.state_names), -1)
        if y.shape[0] != len(self.state_names):
            raise UserError(f"states must have {len(self.state_names)} rows ({', '.join(self.state_names)}), "
                            f"got shape {np.shape(states)}")
        n = max(y.shape[1], p.shape[1])
        if y.shape[1] not in (1, n) or p.shape[1] not in (1, n):
            raise UserError(f"states have {y.shape[1]} columns but parameters have {p.shape[1]} sets")
        y = np.ascontiguousarray(np.broadcast_to(y, (y.shape[0], n)))
        p = np.ascontiguousarray(np.broadcast_to(p, (p.shape[0], n)))
        return y, p, one

    def rhs(self, states, params=None) -> np.ndarray:
        """Nonlinear right-hand side y' = f(y, p); ``states`` (n_states,) or (n_states, N)."""
        y, p, one = self._states(states, self._p(params))
        out = np.empty_like(y)
        if self.library:
            self.library.fn["rhs"](_ptr(y), _ptr(p), _ptr(out), y.shape[1])
        else:
            self.module.rhs(y, p, out)
        return out[:, 0] if one else out

    def jacobian(self, states, params=None) -> np.ndarray:
        """Jacobian df/dy, (N, n_states, n_states) (or (n_states, n_states) for 1-D states)."""
        y, p, one = self._states(states, self._p(params))
        ns = len(self.state_names)
        out = np.empty((y.shape[1], ns, ns))
        if self.library:
            self.library.fn["jacobian"](_ptr(y), _ptr(p), _ptr(out), y.shape[1])
        else:
            self.module.jacobian(y, p, out)
        return out[0] if one else out


def _library(model, folder: Path, backend: str) -> CLibrary | None:
    if backend == "numpy":
        return None
    try:
        return CLibrary(folder, model.name)
    except BuildError as exc:
        if backend == "c":
            raise
        key = f"{model.name}:{folder}"
        if key not in _warned:
            _warned.add(key)
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "unknown error"
            warnings.warn(f"modelgen: C backend unavailable for {model.name!r} ({first}); using NumPy",
                          RuntimeWarning, stacklevel=3)
        return None


def make_evaluator(model, backend: str = "auto") -> Evaluator:
    """Evaluator for ``model`` on ``backend`` ("auto" | "c" | "numpy")."""
    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    folder = generated_location(model)
    library = _library(model, folder, backend)
    return Evaluator(model, folder, "c" if library else "numpy", library)
