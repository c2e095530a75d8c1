"""A loaded matrix model: ``modelgen.load_model(path)`` for a model whose mechanics are matrices.

:class:`FEModel` offers what :class:`modelgen.model.Model` offers (``name``, ``title``,
``path``, ``spec``, ``parameters``, ``parameter_info``, ``law``, ``evaluator``) plus
``system`` (the parametric QEP, :mod:`modelgen.fe.system`), ``region`` (the file's
default region or None) and :meth:`reduced` (a POD-reduced evaluator).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import UserError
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
        self.region = spec.mechanics.region
        #: ``loader(path)`` -> this model again, in a worker process (picklable by reference):
        #: reads the files; a workspace replaces it by its own (:class:`modelgen.workspace.Loader`), which
        #: reads them once per worker process
        self.loader = load_fe_model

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


def load_fe_model(path) -> FEModel:
    """Load a composed model file whose mechanics file has ``kind = "matrices"``."""
    return FEModel.load(path)


def is_matrix_model(model) -> bool:
    """Whether a loaded ``model`` has matrix mechanics (is studied by the FE step)."""
    return isinstance(model, FEModel)
