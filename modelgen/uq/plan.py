"""What a study runs on: its options resolved once into loaded, checked models.

The command (``modelgen run``) builds the study's :class:`~modelgen.workspace.Workspace`
and resolves the options with :func:`plan_study` before any work (nothing is derived,
generated or compiled here):

1. every model is loaded into the workspace (two entries that are one model are refused);
2. the operating-point choice is checked against the laws' ``[similarity]`` declarations;
3. the options of matrix (FE) models are checked against the loaded models
   (:func:`check_matrix_options`).

The result, a :class:`StudyPlan`, is what :func:`modelgen.uq.study.run_plan` runs: the
checked options and, per model, a :class:`PlannedModel` (the loaded model and the source
it was given as). The study's first stage builds each model's evaluator and prepared law
in the plan's workspace, and every later stage receives those objects instead of turning
a name back into one. ``run_study(options, ...)`` resolves the same plan when it is
called without one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import UserError
from ..fe.model import is_matrix_model
from ..workspace import Workspace


@dataclass(frozen=True)
class PlannedModel:
    """One model of a study, resolved: its ``name``, its ``source`` as given (shipped name or
    path) and the loaded ``model`` (:class:`~modelgen.model.Model` or
    :class:`~modelgen.fe.model.FEModel`)."""

    name: str
    source: str
    model: object


@dataclass(frozen=True)
class StudyPlan:
    """A study's checked ``options`` (models by name, the FE defaults filled in for a matrix
    model), its models by name in the order given and the ``workspace`` they were built in."""

    options: object
    models: dict
    workspace: Workspace

    def loaded(self) -> dict:
        """Model name -> the loaded model."""
        return {name: planned.model for name, planned in self.models.items()}


def plan_study(options, workspace: Workspace | None = None) -> StudyPlan:
    """Resolve a study's :class:`~modelgen.uq.study.StudyOptions` into a :class:`StudyPlan`
    (see the module doc); ``workspace`` None: a new one of ``options.models``. Every
    refusal is one line (:class:`~modelgen.errors.UserError`)."""
    from .operating import check_declarations

    workspace = workspace or Workspace(options.models, options.backend)
    planned = _load(options.models, workspace)
    models = {name: p.model for name, p in planned.items()}
    check_declarations(list(models.values()), options.operating_point)
    options = check_matrix_options(models, replace(options, models=tuple(planned)))
    return StudyPlan(options, planned, workspace)


def _load(given_models, workspace: Workspace) -> dict:
    """Every model loaded into ``workspace``: model name -> :class:`PlannedModel`, in the order
    given; two entries that are the same model (a name and a path, or two files with one
    model name) are refused."""
    planned: dict[str, PlannedModel] = {}
    for given in given_models:
        model = workspace.model(given)
        if model.name in planned:
            raise UserError(f"--models: {str(given)!r} and {planned[model.name].source!r} are both model "
                            f"{model.name!r}")
        planned[model.name] = PlannedModel(model.name, str(given), model)
    return planned


def check_matrix_options(models: dict, options):
    """The options of matrix (FE) models checked against the loaded ``models`` (name ->
    model): the fixed and ranged names exist, Monte Carlo is off; returns the options with
    the FE defaults filled in when a matrix model is studied."""
    matrix = [n for n, m in models.items() if is_matrix_model(m)]
    if matrix:
        from ..fe.study import FEStudyOptions

        options = replace(options, fe=options.fe or FEStudyOptions())
        if options.mc:
            raise UserError(f"--mc: Monte Carlo is not available for matrix model {matrix[0]!r} (its reduced model "
                            "is built and checked over the applications' own parameter sets)")
    if options.fe is not None:
        from ..fe.study import check_operating, check_options

        check_options(models, options.fe)
        for name in matrix:
            check_operating(models[name], options.fe)
    return options
