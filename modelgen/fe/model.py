"""A loaded matrix model: ``modelgen.load_model(path)`` for a model whose mechanics are matrices.

:class:`FEModel` offers what :class:`modelgen.model.Model` offers (``name``, ``title``,
``path``, ``spec``, ``parameters``, ``parameter_info``, ``law``, ``evaluator``) plus
``system`` (the parametric QEP, :mod:`modelgen.fe.system`), ``region`` (the file's
default region or None) and :meth:`reduced` (a POD-reduced evaluator).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ModelFileError, UserError
from .spec import KIND, read_fe_model

BACKENDS = ("auto", "sparse")


class FEModel:
    """A composed model with matrix mechanics (see module doc)."""

    #: the mechanics this implementation reads (``kind = "matrices"`` in the mechanics file)
    kind = KIND

    @classmethod
    def load(cls, path) -> FEModel:
        """The model of the composed model file at ``path`` (its files read and checked, its
        matrices read)."""
        return cls(read_fe_model(path))

    def __init__(self, spec):
        from .system import MatrixSystem

        self.spec = spec
        self.name = spec.name
        self.title = spec.title
        self.path = spec.path
        self.parameter_info = dict(spec.parameters)
        self.parameters = {name: p.default for name, p in spec.parameters.items()}
        self.system = MatrixSystem(spec)
        _check_default_coefficient(spec, self.system)
        self.region = spec.mechanics.region
        #: ``loader(path)`` -> this model again, in a worker process (picklable by reference):
        #: reads the files; a workspace replaces it by its own (:class:`modelgen.workspace.Loader`), which
        #: reads them once per worker process
        self.loader = load_fe_model
        self._content_hash = None

    def __repr__(self) -> str:
        return f"FEModel({self.name!r}, {self.path}, n={self.system.n})"

    @property
    def source_files(self) -> tuple[Path, ...]:
        """Every file the model was read from: the composed model file, its mechanics and law
        files and the matrix files the mechanics name."""
        from .matrices import split_reference

        base = Path(self.spec.mechanics.path).parent
        matrices = sorted({(base / split_reference(str(ref))[0]).expanduser()
                           for ref in self.spec.mechanics.matrices.values()})
        return (*(Path(f) for f in self.spec.files), *matrices)

    @property
    def content_hash(self) -> str:
        """sha256 hex over the bytes of :attr:`source_files` (length-prefixed, in order), the
        matrix files included (read once per model)."""
        if self._content_hash is None:
            from ..symbolic.spec import spec_hash

            self._content_hash = spec_hash(self.source_files)
        return self._content_hash

    @property
    def law(self):
        """The friction law (:class:`~modelgen.symbolic.derive.FrictionLaw`)."""
        return self.system.law.symbolic

    def evaluator(self, backend: str = "auto", options=None):
        """The sparse CEA evaluator (:class:`~modelgen.fe.evaluator.SparseEvaluator`);
        ``options``: :class:`~modelgen.fe.cea.CEAOptions`."""
        if backend not in BACKENDS:
            raise UserError(f"backend {backend!r} is not available for matrix model {self.name!r} "
                            f"(choose from {', '.join(BACKENDS)})", source="evaluator")
        from .evaluator import SparseEvaluator

        return SparseEvaluator(self, options)

    def start_build(self, backend: str = "auto") -> None:
        """Nothing to compile ahead: a matrix model builds its evaluators per parameter set."""

    def reduced(self, snapshots, region=None, **kwargs):
        """A POD-reduced evaluator built from eigenvectors at the snapshot points
        (:func:`modelgen.fe.reduce.reduce`)."""
        from .reduce import reduce

        return reduce(self, snapshots, region=region, **kwargs)


def _check_default_coefficient(spec, system) -> None:
    """Refuse at load a law whose coefficient of friction at the operating point at the
    default parameters is not finite or lies outside the law's coefficient range (``[fit]
    ranges coefficient``, else [0, 2]), as for a law-based model (docs/model-files.md). A
    default set that violates a validity condition is left to the evaluator (an invalid set
    with its reason)."""
    from ..symbolic.spec import COEFFICIENT_KEY, COEFFICIENT_RANGE

    P = np.array([[float(p.default)] for p in spec.parameters.values()], dtype=np.float64)
    pm, q = P[system.mech_rows], P[system.law_rows]
    with np.errstate(all="ignore"):
        if system.coupled:
            mu, converged = system._fixed_point(pm, q)
            if not converged[0]:
                return
        else:
            mu = system.law.coefficient(q, np.zeros((system.law.n_inputs, 1)))
        if not all(holds[0] for _, holds in system.scalars.validity(pm, mu)):
            return
    value = float(mu[0])
    lo, hi = spec.law.fit.ranges.get(COEFFICIENT_KEY, COEFFICIENT_RANGE)
    if np.isfinite(value) and lo <= value <= hi:
        from .friction_sign import check_friction_sign

        check_friction_sign(spec, system, value)
        return
    overrides = ", ".join(f"{k} = {v:g}" for k, v in getattr(spec, "overrides", {}).items())
    taken = f" (with the [defaults] of {spec.path}: {overrides})" if overrides else ""
    raise ModelFileError(f"key 'law.coefficient': the steady coefficient of friction is {value:.6g} at the operating "
                         f"point of matrix model {spec.name!r} at the default parameters{taken}, outside "
                         f"[{lo:g}, {hi:g}] where a coefficient of friction lies", source=str(spec.law.path))


def load_fe_model(path) -> FEModel:
    """Load a composed model file whose mechanics file has ``kind = "matrices"``."""
    return FEModel.load(path)


def is_matrix_model(model) -> bool:
    """Whether a loaded ``model`` has matrix mechanics (is studied by the FE step)."""
    return isinstance(model, FEModel)
