"""Evaluators over generated code: ``make_evaluator(model, backend)``.

Two implementations of the :class:`~modelgen.evaluator.Evaluator` protocol share the
generated module's names and sizes (:class:`GeneratedEvaluator`): :class:`NumpyEvaluator`
calls the generated NumPy module in chunks of sets, :class:`CEvaluator` the compiled
library whose batch loops run inside C.

The generated files come from ``paths.generated_dir()/<model>`` when the model is a
shipped one and their header hash matches the current inputs; otherwise they are
(re)generated into ``cache_dir()/generated/<model>-<hash>`` (user models always go to
the cache). The C backend compiles the generated source with the eigen kernel; with
``backend="auto"`` a failed build warns once and falls back to NumPy.

Cache entries are checked on load: a generated file whose content hash no longer
matches its text, a module that fails to import or lacks one of :data:`REQUIRED`, and a
compiled library that fails its integrity record (:mod:`.build`) are regenerated or
rebuilt with a warning, never used.

Parameters are a mapping name -> scalar or 1-D array (see
:func:`modelgen.parameters.broadcast`). Shapes: N parameter sets, ``n`` MAD
coordinates, ``n_finite`` finite eigenvalues, ``n_states`` first-order states.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np

from .. import paths, staleness
from ..errors import BuildError, UserError
from ..evaluator import Evaluator, law_growth_reason, law_grows, law_signs, sort_descending
from ..runtime.modules import UnusableModule, import_generated
from . import numeric, render
from .backend import get as get_backend

#: NumPy backend works on chunks of this many sets (bounds temporaries for 10^6 sets)
CHUNK = 1 << 16
#: the backends this module evaluates through (each a code-generation backend with ``evaluator=True``)
BACKENDS = ("auto", "c", "numpy")
_warned: set[str] = set()


def is_shipped(model) -> bool:
    """True for a model whose files live in the package's ``models`` folder."""
    return Path(model.spec.files[0]).resolve().parent == paths.models_dir().resolve()


def cache_folder(model) -> Path:
    """Where generated code of ``model`` goes in the cache (keyed by the inputs hash)."""
    digest = render.input_hash(model.spec.files)
    return paths.cache_dir() / "generated" / f"{render.c_identifier(model.name)}-{digest[:16]}"


#: names every generated NumPy module defines (checked on load)
REQUIRED = ("PARAMETERS", "DEFAULTS", "MAD_COORDS", "STATES", "N_FINITE", "REASONS", "LAW_PARAMETERS",
            "LAW_STATES", "LAW_INPUTS", "point", "equilibrium", "matrices", "state_matrix", "char_poly", "rhs",
            "jacobian")


class CorruptEntry(Exception):
    """A generated file in the cache cannot be used as it is (regenerate it)."""


def _warn_corrupt(where, why: str) -> None:
    warnings.warn(f"modelgen: cache entry {where} is corrupt ({why}); regenerating it", RuntimeWarning, stacklevel=4)


def generated_location(model) -> Path:
    """Folder with up-to-date generated files for ``model`` (generating into the cache if needed).

    A cached file with the current inputs hash whose content no longer matches its own
    hash is regenerated with a warning.
    """
    shipped = paths.generated_dir() / model.name
    if is_shipped(model) and not render.stale_files(model.name, model.spec.files, shipped):
        return shipped
    target = cache_folder(model)
    stale = render.stale_files(model.name, model.spec.files, target)
    if stale:
        current = set(render.digests(model.spec.files).values())
        corrupt = [path for path in stale if path.exists() and render.header_hash(path) in current]
        if corrupt:
            _warn_corrupt(corrupt[0], "its text does not match its content hash")
        _regenerate(model, target)
    return target


def _regenerate(model, folder: Path) -> None:
    from . import generate_model

    module = folder / render.output_names(model.name)["numpy/model.py.j2"]
    try:
        Path(importlib.util.cache_from_source(str(module))).unlink()
    except (FileNotFoundError, NotImplementedError, ValueError):
        pass
    generate_model(model, folder)


def _load_module(folder: Path, name: str):
    """Import the generated NumPy module of ``name`` from ``folder``; :class:`CorruptEntry` if unusable."""
    path = folder / render.output_names(name)["numpy/model.py.j2"]
    digest = staleness.content_hash(path)
    if digest is None:
        raise CorruptEntry(f"{path}: missing, or its text does not match its content hash")
    module_name = f"modelgen_generated.{render.c_identifier(name)}_{digest[:16]}"
    try:
        return import_generated(module_name, path, REQUIRED)
    except UnusableModule as exc:  # garbled text or bytecode: regenerate, never a traceback
        raise CorruptEntry(str(exc)) from None


def load_generated(model) -> tuple[Path, object]:
    """``(folder, module)`` of the model's generated code, regenerating a corrupt cache entry once."""
    folder = generated_location(model)
    try:
        return folder, _load_module(folder, model.name)
    except CorruptEntry as exc:
        _warn_corrupt(folder, str(exc))
    folder = cache_folder(model)
    _regenerate(model, folder)
    try:
        return folder, _load_module(folder, model.name)
    except CorruptEntry as exc:
        raise BuildError(f"freshly generated code cannot be loaded: {exc}") from None


class CLibrary:
    """The compiled model library with its entry points declared (raw-pointer ctypes calls)."""

    def __init__(self, folder: Path, name: str):
        from . import build

        prefix = render.c_prefix(name)
        # only the kernel's folder is an include path: a model named like a system header
        # (math.h) cannot shadow it; the generated header is found beside its source
        interface = get_backend("c").interface     # the description the header is rendered from
        symbols = {f"{prefix}_{f.name}": f.argtypes() for f in interface}
        library, sources, include, shared = _build_arguments(folder, name)
        self.path, self.lib, functions = build.load_checked(library, sources, include, symbols, shared=shared)
        self.fn = {f.name: functions[f"{prefix}_{f.name}"] for f in interface}


def _build_arguments(folder: Path, name: str) -> tuple:
    """``(library name, sources, include folders, shared sources)`` of a model's C library:
    its generated source; the eigen kernel (``csrc/mg_eig.c``) is linked in as a shared object."""
    return render.c_identifier(name), [folder / f"{name}.c"], [paths.csrc_dir()], [paths.csrc_dir() / "mg_eig.c"]


def prefetch_library(model, backend: str = "auto") -> None:
    """Start compiling the model's C library in the background (:func:`.build.prefetch`)
    when ``backend`` uses it, so the compiler runs while the caller derives or reads data;
    :func:`make_evaluator` then waits for it. Problems are left for that call to report."""
    from . import build

    if backend not in ("auto", "c"):
        return
    try:
        folder = generated_location(model)
    except Exception:  # noqa: BLE001 - make_evaluator reports it
        return
    library, sources, include, shared = _build_arguments(folder, model.name)
    build.prefetch(library, sources, include, shared=shared)


def _ptr(array: np.ndarray) -> int:
    return array.ctypes.data


class GeneratedEvaluator(Evaluator):
    """What both generated backends share: the generated module's names, sizes, checks."""

    def __init__(self, model, folder: Path, module=None):
        self.model = model
        self.folder = folder
        self.module = module if module is not None else _load_module(folder, model.name)
        m = self.module
        self.parameter_names = tuple(m.PARAMETERS)
        defaults = getattr(model, "parameters", None) or dict(zip(m.PARAMETERS, m.DEFAULTS))
        self.defaults = {name: float(defaults[name]) for name in self.parameter_names}
        self.mad_names = tuple(m.MAD_COORDS)
        self.state_names = tuple(m.STATES)
        self.n_finite = int(m.N_FINITE)
        self.reasons = tuple(m.REASONS)
        self.law_parameter_names = tuple(m.LAW_PARAMETERS)
        self.law_state_names = tuple(m.LAW_STATES)
        self.law_input_names = tuple(m.LAW_INPUTS)
        self.law_signs = law_signs(model, self.parameter_names)

    @property
    def compiled(self) -> bool:
        """True when the batch loops run in compiled code."""
        return False

    def _checked(self, params):
        """``(p, why)``: the parameter sets (n_parameters, N) with those that have a parameter
        problem (:meth:`~modelgen.evaluator.Evaluator.parameter_problems`, ``why`` != "")
        replaced by the defaults, so the generated code only sees sets it can evaluate."""
        p = self.parameter_array(params)
        why = self.parameter_problems(p)
        bad = why != ""
        if bad.any():
            p = p.copy()
            p[:, bad] = np.array([self.defaults[name] for name in self.parameter_names])[:, None]
        if self._tracks_law_branch():
            grows = law_grows(self._set_major("state_matrix", p, (self.n_finite, self.n_finite)), self._law_index)
            hit = np.isfinite(grows) & ~bad
            if hit.any():
                why = why.copy()
                template = law_growth_reason(bool(getattr(self.module, "NEWTON", False)))
                why[hit] = [template.format(value=v) for v in grows[hit]]
                p = p.copy()
                p[:, hit] = np.array([self.defaults[name] for name in self.parameter_names])[:, None]
        return p, why

    def _tracks_law_branch(self) -> bool:
        """Whether each set's steady state is checked for a root where the friction law's own
        dynamics grow (:func:`~modelgen.evaluator.law_grows`): a model whose steady state at the
        default parameters is a root where the law's states relax -- Newton's (which follows the
        root nearest that start) or the closed form's branch (one expression for every set).
        Where the parameters move the roots so that it is one where the law grows, the set is
        invalid with the reason :data:`~modelgen.evaluator.LAW_GROWS` (Newton) or
        :data:`~modelgen.evaluator.LAW_GROWS_CLOSED` instead of the law's own growth read as squeal."""
        tracks = getattr(self, "_tracks", None)
        if tracks is None:
            tracks = False
            self._law_index = [self.state_names.index(name) for name in self.law_state_names]
            if self._law_index:
                d = np.array([[self.defaults[name]] for name in self.parameter_names])
                A = self._set_major("state_matrix", d, (self.n_finite, self.n_finite))
                tracks = bool(np.isfinite(A).all() and np.isnan(law_grows(A, self._law_index)[0]))
            self._tracks = tracks
        return tracks

    def _masked(self, params, compute, fill):
        """``compute(p)`` on the :meth:`_checked` sets, the problem sets' outputs overwritten
        by ``fill`` along the first (set) axis of every output."""
        p, why = self._checked(params)
        bad = why != ""
        out = compute(p)
        if bad.any():
            for array in out.values() if isinstance(out, dict) else (out,):
                array[bad] = fill
        return out

    def validity(self, params):
        """``(valid bool (N,), reason str array (N,))``, reason "" where valid."""
        p, why = self._checked(params)
        bad = why != ""
        code = self._codes(p)
        table = np.array(("",) + self.reasons, dtype=object)
        reason = np.where(bad, why, table[code])
        return (code == 0) & ~bad, reason.astype(str)

    def matrices(self, params):
        """MAD matrices ``(M, D, K)`` of eq. (1), each (N, n, n)."""
        nm = len(self.mad_names)
        out = self._masked(params, lambda p: self._set_major("matrices", p, (3, nm, nm)), np.nan)
        return out[:, 0], out[:, 1], out[:, 2]

    def state_matrix(self, params) -> np.ndarray:
        """First-order state matrix at the steady state, (N, n_finite, n_finite)."""
        return self._masked(params, lambda p: self._set_major("state_matrix", p, (self.n_finite, self.n_finite)),
                            np.nan)

    def char_poly(self, params) -> np.ndarray:
        """Monic characteristic-polynomial coefficients ``det(λI - A)``, (N, n_finite + 1), descending."""
        return self._masked(params, lambda p: self._set_major("char_poly", p, (self.n_finite + 1,)), np.nan)

    def equilibrium(self, params) -> dict:
        """Steady state: MAD coordinate name -> (N,) array (NaN for invalid sets)."""
        return self._masked(params, lambda p: dict(zip(self.mad_names, self._equilibrium(p))), np.nan)

    def eigenvalues(self, params) -> np.ndarray:
        """Finite eigenvalues, complex (N, n_finite), sorted by descending real part."""
        return self._masked(params, self._eigenvalues_of, np.nan)

    def max_real(self, params, neutral: bool = True) -> np.ndarray:
        """Largest real part of the finite eigenvalues, (N,) (NaN for invalid sets; with
        ``neutral`` a :meth:`~modelgen.evaluator.Evaluator.neutral` (marginal) set enters as
        minus its round-off bound)."""
        values = self._masked(params, self._max_real_of, np.nan)
        return self._marginal_as_stable(params, values) if neutral else values

    def is_stable(self, params) -> np.ndarray:
        """Sign-only stability (Routh-Hurwitz on the characteristic polynomial), bool (N,),
        with the marginal rule of :meth:`max_real`: it agrees with ``max_real(params) < 0``.

        Invalid sets are reported as not stable (see :meth:`validity` for the reason). A set
        Routh-Hurwitz finds not stable whose roots all lie left of the marginal screen
        (:meth:`~modelgen.evaluator.Evaluator._neutral_screen`; the polynomial shifted by it
        passes) may be marginal: only those have their eigenvalues computed, and a marginal
        one is stable (an undamped brake below its flutter boundary, max Re +-3e-16); so do
        the sets whose polynomial coefficients overflow (eigenvalues beyond ~1e77 1/s).
        """
        p, why = self._checked(params)
        stable = self._is_stable_of(p) & (why == "")
        maybe = np.flatnonzero(~stable & (why == ""))
        if maybe.size:
            q = np.ascontiguousarray(np.broadcast_to(p, (p.shape[0], stable.size))[:, maybe])
            poly = self._set_major("char_poly", q, (self.n_finite + 1,))
            # coefficients that overflow (a model in extreme units: the constant term is the product
            # of the eigenvalues) say nothing: those sets are decided by their eigenvalues too
            with np.errstate(over="ignore", invalid="ignore"):
                near = numeric.hurwitz_stable(numeric.shifted(poly, -self._neutral_screen())) | \
                    ~np.isfinite(poly).all(axis=-1)
            if near.any():
                sub = dict(zip(self.parameter_names, q[:, near]))
                with np.errstate(invalid="ignore"):
                    stable[maybe[near]] = self.max_real(sub) < 0
        return stable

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
        y, p, one = self._states(states, self.parameter_array(params))
        out = np.empty_like(y)
        self._rhs(y, p, out)
        return out[:, 0] if one else out

    def jacobian(self, states, params=None) -> np.ndarray:
        """Jacobian df/dy, (N, n_states, n_states) (or (n_states, n_states) for 1-D states)."""
        y, p, one = self._states(states, self.parameter_array(params))
        ns = len(self.state_names)
        out = np.empty((y.shape[1], ns, ns))
        self._jacobian(y, p, out)
        return out[0] if one else out


class NumpyEvaluator(GeneratedEvaluator):
    """The generated NumPy module, over chunks of :data:`CHUNK` sets."""

    backend = "numpy"

    def _chunks(self, p: np.ndarray, fn, out_shape, dtype=np.float64, axis=0):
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
        return self._chunks(p, lambda q: self.module.point(q)[1], (p.shape[1],), dtype=np.int32)

    def _set_major(self, key: str, p: np.ndarray, shape: tuple) -> np.ndarray:
        def block(q):
            o = np.empty((q.shape[1], *shape))
            getattr(self.module, key)(q, o)
            return o
        return self._chunks(p, block, (p.shape[1], *shape))

    def _equilibrium(self, p: np.ndarray) -> np.ndarray:
        nm = len(self.mad_names)

        def block(q):
            o = np.empty((nm, q.shape[1]))
            self.module.equilibrium(q, o)
            return o
        return self._chunks(p, block, (nm, p.shape[1]), axis=1)

    def _eigenvalues(self, q: np.ndarray) -> np.ndarray:
        a = np.empty((q.shape[1], self.n_finite, self.n_finite))
        code = self.module.state_matrix(q, a)
        lam = np.full((q.shape[1], self.n_finite), np.nan + 0j)
        good = (code == 0) & np.all(np.isfinite(a), axis=(1, 2))
        if good.any():
            lam[good] = sort_descending(np.linalg.eigvals(a[good]))
        return lam

    def _eigenvalues_of(self, p: np.ndarray) -> np.ndarray:
        return self._chunks(p, self._eigenvalues, (p.shape[1], self.n_finite), dtype=np.complex128)

    def _max_real_of(self, p: np.ndarray) -> np.ndarray:
        return self._chunks(p, lambda q: self._eigenvalues(q)[:, 0].real, (p.shape[1],))

    def _is_stable_of(self, p: np.ndarray) -> np.ndarray:
        def block(q):
            c = np.empty((q.shape[1], self.n_finite + 1))
            self.module.char_poly(q, c)
            return numeric.hurwitz_stable(c)
        return self._chunks(p, block, (p.shape[1],), dtype=bool)

    def _rhs(self, y, p, out):
        self.module.rhs(y, p, out)

    def _jacobian(self, y, p, out):
        self.module.jacobian(y, p, out)


class CEvaluator(GeneratedEvaluator):
    """The compiled library: every batch loop runs inside C (OpenMP where available)."""

    backend = "c"

    def __init__(self, model, folder: Path, library: CLibrary, module=None):
        super().__init__(model, folder, module)
        self.library = library
        self._fn = library.fn

    @property
    def compiled(self) -> bool:
        return True

    def set_threads(self, n_threads: int) -> None:
        """Threads for the C batch loops (0: the OpenMP default, ``OMP_NUM_THREADS``).

        Results do not depend on it: each set is computed by one thread.
        """
        self._fn["set_threads"](int(n_threads))

    def _codes(self, p: np.ndarray) -> np.ndarray:
        code = np.empty(p.shape[1], dtype=np.intc)
        self._fn["validity"](_ptr(p), _ptr(code), p.shape[1])
        return code

    def _set_major(self, key: str, p: np.ndarray, shape: tuple) -> np.ndarray:
        out = np.empty((p.shape[1], *shape))
        self._fn[key](_ptr(p), _ptr(out), p.shape[1])
        return out

    def _equilibrium(self, p: np.ndarray) -> np.ndarray:
        out = np.empty((len(self.mad_names), p.shape[1]))
        self._fn["equilibrium"](_ptr(p), _ptr(out), p.shape[1])
        return out

    def _eigenvalues_of(self, p: np.ndarray) -> np.ndarray:
        n, nf = p.shape[1], self.n_finite
        wr, wi = np.empty((n, nf)), np.empty((n, nf))
        self._fn["eigenvalues"](_ptr(p), _ptr(wr), _ptr(wi), n)
        return wr + 1j * wi

    def _max_real_of(self, p: np.ndarray) -> np.ndarray:
        out = np.empty(p.shape[1])
        self._fn["max_real"](_ptr(p), _ptr(out), p.shape[1])
        return out

    def _is_stable_of(self, p: np.ndarray) -> np.ndarray:
        out = np.empty(p.shape[1], dtype=np.int8)
        self._fn["is_stable"](_ptr(p), _ptr(out), p.shape[1])
        return out == 1

    def _rhs(self, y, p, out):
        self._fn["rhs"](_ptr(y), _ptr(p), _ptr(out), y.shape[1])

    def _jacobian(self, y, p, out):
        self._fn["jacobian"](_ptr(y), _ptr(p), _ptr(out), y.shape[1])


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


def make_evaluator(model, backend: str = "auto") -> GeneratedEvaluator:
    """Evaluator for ``model`` on ``backend`` ("auto" | "c" | "numpy")."""
    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    folder, module = load_generated(model)
    library = _library(model, folder, backend)
    return CEvaluator(model, folder, library, module) if library else NumpyEvaluator(model, folder, module)
