"""The study's workspace (modelgen/workspace.py): models, evaluators and prepared laws kept
by the content of the model's files; a changed file is read again; two models of one name
are refused by bare name; a worker builds its own workspace from the description."""

import os

import numpy as np
import pytest
import tiny_models

from modelgen.errors import UserError
from modelgen.uq.tasks import mc_chunk, prepared_law
from modelgen.workspace import Description, Workspace, in_worker


def _touch(path):
    status = path.stat()
    os.utime(path, ns=(status.st_atime_ns, status.st_mtime_ns + 10**9))


def test_what_is_built_from_a_model_follows_the_content_of_its_files(tmp_path):
    path = tiny_models.write(tmp_path)
    workspace = Workspace((str(path),), "numpy")
    model = workspace.model(path)
    ev, law = workspace.evaluator(model), prepared_law(workspace, model)
    assert workspace.model(str(path)) is model and workspace.model("block_coulomb") is model
    assert workspace.evaluator(path) is ev and prepared_law(workspace, "block_coulomb") is law
    assert ev.backend == "numpy" and workspace.evaluator(model, "reference") is not ev
    np.testing.assert_allclose(ev.max_real({"mu": [0.0]}), [-0.05], atol=1e-12)     # m x'' + c x' + k x = 0
    _touch(tmp_path / "block.toml")                            # touched, same content: nothing is rebuilt
    assert workspace.model(path) is model and workspace.evaluator(path) is ev
    tiny_models.patch(tmp_path, "block.toml", "c = { default = 0.1", "c = { default = 0.3")
    again = workspace.model("block_coulomb")
    assert again is not model and again.parameters["c"] == 0.3 and model.parameters["c"] == 0.1
    assert workspace.evaluator(again) is not ev and prepared_law(workspace, again) is not law
    np.testing.assert_allclose(workspace.evaluator(path).max_real({"mu": [0.0]}), [-0.15], atol=1e-12)
    assert Workspace().model(path) is not again                # another study's workspace reads its own


def test_a_bare_name_two_different_models_share_is_refused_in_one_line(tmp_path):
    tiny_models.write(tmp_path / "a")
    tiny_models.write(tmp_path / "b")
    tiny_models.patch(tmp_path / "b", "block.toml", "k = { default = 4.0", "k = { default = 5.0")
    workspace = Workspace()
    a, b = workspace.model(tmp_path / "a" / "model.toml"), workspace.model(tmp_path / "b" / "model.toml")
    assert a is not b and a.name == b.name == "block_coulomb"
    with pytest.raises(UserError, match="two different models named 'block_coulomb'") as info:
        workspace.model("block_coulomb")
    assert "\n" not in str(info.value) and "refer to them by path" in str(info.value)
    assert workspace.model(tmp_path / "b" / "model.toml") is b   # by path: never ambiguous


def test_a_worker_builds_its_own_workspace_from_the_description(tmp_path):
    """A task carries the description: in the study's process it finds the study's own
    workspace, in a worker process one built from it (the user's file found by its model
    name, as the study found it); the numbers are the same wherever the task ran."""
    from modelgen.runtime.executor import make_executor

    path = tiny_models.write(tmp_path)
    workspace = Workspace((str(path),), "numpy")
    assert in_worker(workspace.description) is workspace
    fresh = in_worker(Description((str(path),), "reference"))
    assert fresh is not workspace and fresh.model("block_coulomb").path == path
    task = (workspace.description, "block_coulomb", "numpy", ("mu",), np.array([0.0]), np.array([[0.01]]),
            np.array([False]), 64, (7, 1))
    here = mc_chunk(task)
    with make_executor(2) as executor:
        there = executor.map(mc_chunk, [task, task])
    assert np.isfinite(here).all() and all(np.array_equal(here, t) for t in there)
    mu = np.random.default_rng(np.random.SeedSequence([7, 1])).multivariate_normal([0.0], [[0.01]], 64)[:, 0]
    np.testing.assert_allclose(here, workspace.evaluator(path).max_real({"mu": mu}), rtol=0, atol=0)
