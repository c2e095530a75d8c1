"""A study's options resolved once (modelgen/uq/plan.py) and a model file's kind decided in
one place (modelgen/model.py): the plan the command runs and the one ``run_study`` builds
are the same; bad input is one line before anything is built."""

from pathlib import Path

import pytest
import tiny_models

import modelgen
from modelgen import paths
from modelgen.errors import UserError
from modelgen.fe.model import FEModel
from modelgen.model import Model, load_model, mechanics_kind, model_kinds
from modelgen.uq.plan import StudyPlan, plan_study
from modelgen.uq.study import StudyOptions, run_study
from modelgen.workspace import Workspace, source_stamp

ROOT = Path(__file__).resolve().parents[1]
FE_COULOMB = ROOT / "tests" / "data" / "fe_hoffmann" / "hoffmann_matrix_coulomb.toml"


def test_the_plan_holds_the_loaded_models_by_name_in_the_order_given(tmp_path):
    path = tiny_models.write(tmp_path)
    workspace = Workspace(("hoffmann_ostermeyer", str(path)), "auto")
    plan = plan_study(StudyOptions(models=("hoffmann_ostermeyer", str(path))), workspace)
    assert isinstance(plan, StudyPlan) and plan.workspace is workspace
    assert plan.options.models == ("hoffmann_ostermeyer", "block_coulomb")       # by model name
    assert [(p.name, p.source) for p in plan.models.values()] == [("hoffmann_ostermeyer", "hoffmann_ostermeyer"),
                                                                  ("block_coulomb", str(path))]
    assert plan.loaded()["block_coulomb"] is workspace.model(path)              # loaded once, in its workspace
    assert plan.options.fe is None                                              # no matrix model: no FE options


def test_one_model_given_twice_is_refused_in_one_line_by_the_api_as_by_the_command(tmp_path):
    shipped = paths.models_dir() / "hoffmann_coulomb.toml"
    with pytest.raises(UserError, match=r"--models: .* and 'hoffmann_coulomb' are both model 'hoffmann_coulomb'") \
            as info:
        run_study(options=StudyOptions(models=("hoffmann_coulomb", str(shipped))))
    assert "\n" not in str(info.value)


def test_a_matrix_model_gets_the_fe_defaults_and_its_options_are_checked_at_planning():
    plan = plan_study(StudyOptions(models=(str(FE_COULOMB),)))
    assert isinstance(next(iter(plan.loaded().values())), FEModel) and plan.options.fe is not None
    with pytest.raises(UserError, match="--mc: Monte Carlo is not available for matrix model"):
        plan_study(StudyOptions(models=(str(FE_COULOMB),), mc=100))


def test_run_study_resolves_its_options_before_it_reads_any_data(tmp_path):
    """A law with inputs and no [similarity] is refused by the plan, naming the law file,
    before the (here missing) measurement file is opened: the API checks as the command does."""
    text = (paths.models_dir() / "stribeck.toml").read_text()
    (tmp_path / "law.toml").write_text(text[:text.index("[similarity]")])
    (tmp_path / "hoffmann.toml").write_text((paths.models_dir() / "hoffmann.toml").read_text())
    (tmp_path / "m.toml").write_text('[model]\nname = "m"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    with pytest.raises(UserError, match=r"--operating-point median: friction law 'stribeck' has inputs") as info:
        run_study(tmp_path / "missing.csv", options=StudyOptions(models=(str(tmp_path / "m.toml"),)))
    assert "law.toml" in str(info.value) and "missing.csv" not in str(info.value)
    plan = plan_study(StudyOptions(models=(str(tmp_path / "m.toml"),), operating_point="model"))   # needs none
    assert plan.options.models == ("m",)


def test_the_model_kind_is_decided_in_one_place_and_each_implementation_lists_its_files():
    assert model_kinds() == {"symbolic": Model, "matrices": FEModel}
    assert mechanics_kind(FE_COULOMB) == "matrices"
    assert mechanics_kind(paths.models_dir() / "hoffmann_coulomb.toml") == "symbolic"
    fe = load_model(FE_COULOMB)
    assert type(fe) is FEModel and type(modelgen.load_model("hoffmann_coulomb")) is Model
    files = [Path(f).name for f, _, _ in source_stamp(fe)]
    mechanics = fe.spec.mechanics
    assert files[:len(fe.spec.files)] == [Path(f).name for f in fe.spec.files]
    assert {Path(ref.split(":")[0]).name for ref in mechanics.matrices.values()} <= set(files)   # matrix files too
    assert all(mtime is not None for _, mtime, _ in source_stamp(fe))
